"""``pdgc train/smooth --seeds``: one agent per seed on the runner, resumable per seed."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pdgc_core.cli import main
from pdgc_core.rl import AgentPolicy, GPPolicy, TrainSettings
from pdgc_core.study.seed_tasks import train_seed

pytestmark = pytest.mark.slow


def test_train_and_smooth_seeds(tmp_path, capsys):
    runs = tmp_path / "ppo"
    train = ["train", "model1", "--steps", "8192", "--seeds", "0-1", "--out", str(runs)]
    train += ["--workers", "1", "--eval-episodes", "10", "--quiet"]
    assert main(train) == 0
    out = capsys.readouterr().out
    assert "seed 0:" in out and "seed 1:" in out and "2 done" in out
    w0, w1 = (AgentPolicy.load(runs / f"seed{s}") for s in (0, 1))
    assert (w0.metadata["seed"], w1.metadata["seed"]) == (0, 1)
    assert not np.array_equal(_weights(w0), _weights(w1))  # the seeds differ

    assert main(train) == 0  # nothing left to do
    assert "2 already there" in capsys.readouterr().out

    shutil.rmtree(runs / "seed1")  # removed to train again: retrained, identically
    assert main(train) == 0
    assert "1 done, 1 already there" in capsys.readouterr().out
    np.testing.assert_array_equal(_weights(AgentPolicy.load(runs / "seed1")), _weights(w1))

    gps = tmp_path / "gp"
    smooth = ["smooth", "model1", "--ppo", str(runs), "--seeds", "0,1", "--out", str(gps)]
    assert main([*smooth, "--workers", "1", "--episodes", "5", "--quiet"]) == 0
    for s in (0, 1):
        gp = GPPolicy.load(gps / f"seed{s}")
        assert gp.metadata["window_seed"] == s


def _weights(policy: AgentPolicy) -> np.ndarray:
    return np.concatenate([p.detach().numpy().ravel() for p in policy.net.parameters()])


def test_train_seed_finishes_an_interrupted_run(tmp_path):
    folder = tmp_path / "seed3"
    first = train_seed("model1", TrainSettings(8192, 3, eval_episodes=10).to_dict(), str(folder))
    assert not first["skipped"] and first["steps"] >= 8192
    again = train_seed("model1", TrainSettings(8192, 3, eval_episodes=10).to_dict(), str(folder))
    assert again["skipped"] and again["best_eval_reward"] == first["best_eval_reward"]
    longer = train_seed("model1", TrainSettings(16384, 3, eval_episodes=10).to_dict(), str(folder))
    assert longer["resumed"] and longer["steps"] >= 16384
    assert json.loads((folder / "agent.json").read_text())["total_steps"] >= 16384


def test_seed_options_are_checked(capsys):
    for bad in (["--seeds", "3-1"], ["--seeds", "x"], ["--seed", "1", "--seeds", "0-4"]):
        with pytest.raises(SystemExit) as err:
            main(["train", "model1", "--steps", "10", "--out", "x", *bad])
        assert err.value.code == 2
    assert "pdgc: error" in capsys.readouterr().err
    assert main(["train", "model1", "--steps", "10", "--out", "x", "--seeds", "0", "--resume"]) == 2
