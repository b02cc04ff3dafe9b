"""The convergence rule of the training loop: a held-out curve that has stopped rising ends a
run before its cap; one that still rises goes on; the saved folder says which, with its steps
and CPU seconds."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.rl import TrainSettings, get_preset, train
from pdgc_core.rl.train import MIN_EVALS, plateaued


def test_a_flat_curve_has_plateaued_and_a_rising_one_has_not():
    rng = np.random.default_rng(0)
    flat = list(10 + rng.normal(0, 0.05, size=12))
    assert plateaued(flat, [0.5] * 12)
    rising = [float(v) for v in np.linspace(0, 10, 12)]
    assert not plateaued(rising, [0.5] * 12)
    # a rise in the last third smaller than the earlier best's interval is noise: plateaued
    late = [5.0] * 8 + [5.2] * 4
    assert plateaued(late, [0.5] * 12) and not plateaued(late, [0.1] * 12)


def test_the_rule_waits_for_its_minimum_of_evaluations():
    flat = [1.0] * (MIN_EVALS - 1)
    assert not plateaued(flat, [0.1] * len(flat))
    assert plateaued([*flat, 1.0], [0.1] * MIN_EVALS)


def test_a_run_that_cannot_learn_stops_converged_before_its_cap(tmp_path):
    # a learning rate too small to move the weights: the held-out curve is flat
    frozen = get_preset("default", n_envs=4, n_steps=8, batch_size=16, n_epochs=1, learning_rate=1e-12)
    result = train(
        "model1",
        TrainSettings(4096, 0, frozen, eval_every=32, eval_episodes=20, converge=True),
        tmp_path / "r",
    )
    meta = json.loads((tmp_path / "r" / "agent.json").read_text())
    assert result.converged and meta["converged"] is True
    assert result.steps < 4096 and meta["total_steps"] == result.steps
    assert meta["train_cpu_s"] > 0 and len(result.curve) >= MIN_EVALS
    assert "converged" in meta["converge"]  # the rule's words in the identity
