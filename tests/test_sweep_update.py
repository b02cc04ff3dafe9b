"""A sweep folder's settings changed on purpose: the rows that depend on what changed are
redone, the others kept as committed; a learned row over several training seeds is their mean."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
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


def test_committed_rows_are_rows_of_their_settings(tmp_path):
    out = _copy(tmp_path)
    settings = NOISE.read_settings(out)
    assert settings.converge is True and settings.train_seeds == 3 and settings == NoiseSettings()
    assert NOISE.settings_dict(settings) == json.loads((out / SWEEP_FILE).read_text())["settings"]
    assert len(load_noise(out).table) == 2 and load_noise(out).left_out == {}


def test_a_folder_from_before_the_added_fields_reads_as_it_was_made(tmp_path):
    """Folders written before ``converge`` and ``train_seeds`` existed trained one agent for
    ``train_steps`` steps: they read so, though the defaults are now convergence and 3 seeds."""
    out = _copy(tmp_path)
    data = json.loads((out / SWEEP_FILE).read_text())
    older = {k: v for k, v in data["settings"].items() if k not in ("converge", "train_seeds")}
    (out / SWEEP_FILE).write_text(json.dumps({**data, "settings": {**older, "train_steps": 300_000}}))
    settings = NOISE.read_settings(out)
    assert settings.converge is False and settings.train_seeds == 1 and settings.train_steps == 300_000
    assert NOISE.settings_dict(settings) == {**older, "train_steps": 300_000}  # written back as it was
    left = load_noise(out).left_out
    assert list(left) == [f"{ROWS[1]}.json"] and "converge True there, False here" in left[f"{ROWS[1]}.json"]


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
    assert "train_seeds" in report.redone[ROWS[1]] and "train_steps" in report.redone[ROWS[1]]
    assert (out / f"{ROWS[0]}.json").read_text() == committed[ROWS[0]]  # the classical row kept
    saved = json.loads((out / SWEEP_FILE).read_text())
    assert saved["settings"]["train_seeds"] == 2 and saved["replaced"]["train_steps"] == 20_000_000
    assert saved["converted"] == json.loads((FIGURES / "noise" / SWEEP_FILE).read_text())["converted"]
    row = json.loads((out / f"{ROWS[1]}.json").read_text())
    assert len(row["seed_means"]) == 2 and len(row["seed_converged"]) == 2
    assert np.isclose(row["mean_reward"], np.mean(row["seed_means"]), rtol=0, atol=1e-12)
    assert row["ci_low"] <= row["mean_reward"] <= row["ci_high"] and "converged" in row
    again = noise_sweep(out, settings=new, **run)  # the folder's settings now: nothing to redo
    assert sorted(again.skipped) == sorted(ROWS) and not again.done


def test_learned_rows_say_their_budget_and_the_ones_at_the_cap_are_hollow():
    from pdgc_core.publish.plotting.noise import learner_budget, plot_noise

    table = load_noise(FIGURES / "noise").table
    ppo = table[table["strategy"] == "ppo"]
    assert learner_budget(ppo) == "to convergence, 3 seeds"  # every committed run converged
    assert (
        learner_budget(ppo.drop(columns=["converged", "seed_means"]))
        == f"{ppo['train_steps'].max() / 1e6:.1f} M steps, 1 seed"
    )
    part = table[table["model"] == "model1"].copy()
    learned = part["strategy"] == "ppo"
    part["converged"] = None
    n = int(learned.sum())
    part.loc[learned, "converged"] = [True] * (n - 1) + [False]  # the last: s_m = 0.3, one panel
    part["seed_means"] = None
    part.loc[learned, "seed_means"] = pd.Series([[1.0, 2.0, 3.0]] * n, index=part.index[learned])
    assert learner_budget(part[learned]) == "to convergence, 3 seeds; 1 at the cap, hollow"
    fig = plot_noise(part)
    hollow = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_markerfacecolor() == "white"]
    assert len(hollow) == 1 and len(hollow[0].get_xdata()) == 1
