"""A sweep folder's settings changed on purpose: the rows that depend on what changed are
redone, the others kept as committed; a learned row over several training seeds is their mean."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pdgc_core.study.sweeps.base import SWEEP_FILE
from pdgc_core.study.sweeps.noise import NOISE, NoiseSettings, load_noise, noise_sweep

FIGURES = Path(__file__).resolve().parents[1] / "figures"
ROWS = ("model1_m0.00_i0.00_cesc", "model1_m0.00_i0.00_ppo")


def _copy(tmp_path: Path) -> Path:
    out = tmp_path / "noise"
    out.mkdir()
    for name in (SWEEP_FILE, *(f"{r}.json" for r in ROWS)):
        shutil.copy(FIGURES / "noise" / name, out)
    return out


def test_committed_rows_are_rows_of_the_settings_with_the_added_fields_at_their_defaults(tmp_path):
    out = _copy(tmp_path)
    settings = NOISE.read_settings(out)
    assert settings.converge is False and settings.train_seeds == 1
    assert NOISE.settings_dict(settings) == json.loads((out / SWEEP_FILE).read_text())["settings"]
    assert len(load_noise(out).table) == 2 and load_noise(out).left_out == {}


def test_an_update_redoes_only_the_rows_that_depend_on_what_changed(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = _copy(tmp_path)
    committed = {r: (out / f"{r}.json").read_text() for r in ROWS}
    new = NoiseSettings(train_steps=4096, train_eval_episodes=10, converge=True, train_seeds=2)
    run = {"models": ["model1"], "levels": [(0.0, 0.0)], "strategies": ["cesc", "ppo"], "progress": False}
    with pytest.raises(ValueError, match="--update-settings"):
        noise_sweep(out, settings=new, **run)
    report = noise_sweep(out, settings=new, update=True, **run)
    assert report.skipped == [ROWS[0]] and list(report.redone) == [ROWS[1]]
    assert "converge" in report.redone[ROWS[1]] and "train_steps" in report.redone[ROWS[1]]
    assert (out / f"{ROWS[0]}.json").read_text() == committed[ROWS[0]]  # the classical row kept
    saved = json.loads((out / SWEEP_FILE).read_text())
    assert saved["settings"]["train_seeds"] == 2 and saved["replaced"]["train_steps"] == 300_000
    row = json.loads((out / f"{ROWS[1]}.json").read_text())
    assert len(row["seed_means"]) == 2 and len(row["seed_converged"]) == 2
    assert np.isclose(row["mean_reward"], np.mean(row["seed_means"]), rtol=0, atol=1e-12)
    assert row["ci_low"] <= row["mean_reward"] <= row["ci_high"] and "converged" in row
    again = noise_sweep(out, settings=new, **run)  # the folder's settings now: nothing to redo
    assert sorted(again.skipped) == sorted(ROWS) and not again.done
