"""The noise sweep: tasks, resumable rows, the summary; tiny budgets."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pdgc_core.study.sweeps.noise import (
    LEVELS,
    NoiseSettings,
    load_noise,
    load_noise_table,
    noise_sweep,
    noise_tasks,
    same_as_learners,
    summarise_noise,
)

FIGURES = Path(__file__).resolve().parents[1] / "figures"

TINY = NoiseSettings(eval_episodes=40, tune_episodes=20, tune_grid=11)


def test_levels_are_the_studys_design() -> None:
    assert len(LEVELS) == 9 and LEVELS[0] == (0.0, 0.0)
    assert sorted({m for m, i in LEVELS if i == 0}) == [0.0, 0.05, 0.1, 0.2, 0.3]
    assert sorted({i for m, i in LEVELS if m == 0}) == [0.0, 0.05, 0.1, 0.2, 0.3]
    tasks = noise_tasks()
    assert len(tasks) == 3 * 9 * 7 and len({t.key for t in tasks}) == len(tasks)


def test_sweep_rows_resume_and_summarise(tmp_path) -> None:
    levels = [(0.0, 0.0), (0.2, 0.0), (0.0, 0.2)]
    kw = dict(
        models=["model1"], levels=levels, strategies=["cesc", "cesc_fixed"], settings=TINY, progress=False
    )
    report = noise_sweep(tmp_path, **kw)
    assert report.ok and len(report.done) == 6
    again = noise_sweep(tmp_path, **kw)  # resumable: nothing runs twice
    assert again.done == [] and len(again.skipped) == 6
    table = summarise_noise(load_noise_table(tmp_path))
    by = table.set_index(["strategy", "obs_noise", "impl_noise"])
    # without noise, re-tuning and not re-tuning are the same rule on the same episodes
    assert by.loc[("cesc", 0.0, 0.0), "mean_reward"] == by.loc[("cesc_fixed", 0.0, 0.0), "mean_reward"]
    assert by.loc[("cesc", 0.0, 0.0), "loss"] == 0.0
    # re-tuned under the noise it is scored in, CEsc does at least as well as the noiseless tuning
    # on the tuning episodes; on these evaluation episodes the gap is large at s_m = 0.2
    assert by.loc[("cesc", 0.2, 0.0), "mean_reward"] > by.loc[("cesc_fixed", 0.2, 0.0), "mean_reward"]
    row = json.loads((tmp_path / "model1_m0.20_i0.00_cesc.json").read_text())
    assert row["cpu_seconds"] > 0 and "param_E_X" in row


def test_sweep_refuses_a_folder_of_other_settings(tmp_path) -> None:
    noise_sweep(
        tmp_path, models=["model1"], levels=[(0.0, 0.0)], strategies=["cmort"], settings=TINY, progress=False
    )
    other = NoiseSettings(eval_episodes=41, tune_episodes=20, tune_grid=11)
    with pytest.raises(ValueError, match="other settings"):
        noise_sweep(tmp_path, models=["model1"], levels=[(0.0, 0.0)], settings=other, progress=False)


def test_pdgc_noise_refuses_bad_levels_in_one_line(capsys) -> None:
    from pdgc_core.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["noise", "--out", "x", "--levels", "0", "1.5"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdgc: error:") and "noise level" in err[0]


def test_pdgc_noise_runs_and_resumes(tmp_path, capsys) -> None:
    from pdgc_core.cli import main

    args = ["noise", "--out", str(tmp_path), "--models", "model1", "--levels", "0", "--strategies", "cmort"]
    args += ["--episodes", "20", "--tune-episodes", "10", "--quiet"]
    assert main(args) == 0 and "1 done" in capsys.readouterr().out
    assert main(args) == 0 and "1 already there" in capsys.readouterr().out


def test_a_stability_sweep_folder_is_refused(tmp_path) -> None:
    (tmp_path / "_sweep.json").write_text('{"kind": "stability"}')
    with pytest.raises(ValueError, match="names a stability sweep, not a noise sweep"):
        noise_sweep(tmp_path, models=["model1"], levels=[(0.0, 0.0)], strategies=["cmort"], settings=TINY)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["_sweep.json"]


def test_the_committed_ppo_without_noise_is_the_learners_ppo() -> None:
    """Without noise the sweep trains PPO as the learners study does (one training loop, the
    same settings and seeds): the committed rows' agents are the learners' kept agents. On
    another CPU the float32 policy's last bits move the means by about 1e-8 of their size
    (measured: 4e-10 to 3e-8); agents of two training seeds differ by more than 1e-3."""
    pytest.importorskip("torch")
    rows = load_noise(FIGURES / "noise")
    model4 = rows.table[rows.table["model"] == "model4"]
    got = same_as_learners(model4, FIGURES / "learners", rows.settings)
    assert list(got["seed"]) == list(range(rows.settings.train_seeds)) and rows.settings.train_seeds > 1
    assert (got["sweep_steps"] == got["learners_steps"]).all()
    assert got["relative_difference"].max() < 1e-6
    means = got["sweep_mean"].to_numpy()
    assert abs(means[0] - means[1]) / abs(means[0]) > 1e-3  # the tolerance separates seeds
