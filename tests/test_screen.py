"""The algorithm screen: a run stops at its CPU budget, its row keeps the curve its agent was
chosen on, the score at a smaller budget is the best of the curve within it, a finished row
is kept on resume and an edited one is redone, and bad input is one line."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from pdgc_core.cli import main
from pdgc_core.publish.sweeps import dp_values
from pdgc_core.publish.sweeps.screen import budgets_of, screen_table, summarise_screen_folder
from pdgc_core.study.sweeps.screen import SCREEN, ScreenSettings, budget_scores, load_screen, screen_sweep
from pdgc_core.utils.runner import Runner

pytest.importorskip("stable_baselines3")

TINY = ScreenSettings(budget=3, evals=3, eval_episodes=20)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("screen") / "rows"
    report = screen_sweep(out, models=["model1"], variants=["ppo"], settings=TINY, runner=Runner("local", 1))
    assert report.done == ["model1_ppo"] and report.ok
    return out


def test_a_run_stops_at_its_cpu_budget_and_keeps_its_curve(folder):
    row = load_screen(folder).table.iloc[0]
    cpu = row["curve_cpu_s"]
    assert cpu[-1] >= TINY.budget > max(cpu[:-1], default=0)  # the first check past it ends the run
    assert row["budget_reached"] and row["cpu_s"] >= cpu[-1]
    assert list(np.diff(row["curve_steps"]) > 0) == [True] * (len(cpu) - 1)
    assert row["best"] == max(row["curve_reward"])  # the kept agent is the curve's best
    assert row["steps"] >= row["curve_steps"][-1]


def test_the_score_at_a_budget_is_the_best_of_the_curve_within_it():
    row = {"model": "model1", "variant": "ppo", "algo": "ppo", "curve_steps": [10, 20, 30, 40]}
    row |= {"curve_cpu_s": [1.0, 2.0, 3.0, 4.0], "curve_reward": [0.5, 1.5, 1.0, 2.0]}
    scores = budget_scores(pd.DataFrame([row]), [0.5, 2.5, 3.5, 9.0]).set_index("budget")
    assert math.isnan(scores.loc[0.5, "best"]) and scores.loc[0.5, "steps_in_budget"] == 0
    assert scores.loc[2.5, "best"] == 1.5 and scores.loc[2.5, "best_steps"] == 20
    assert scores.loc[3.5, "best"] == 1.5 and scores.loc[3.5, "steps_in_budget"] == 30
    assert scores.loc[9.0, "best"] == 2.0 and not scores.loc[9.0, "reached"]
    assert budgets_of(400) == (100.0, 400.0)


def test_a_finished_row_is_kept_and_an_edited_one_redone_and_named(folder, tmp_path):
    again = screen_sweep(
        folder, models=["model1"], variants=["ppo"], settings=TINY, runner=Runner("local", 1)
    )
    assert again.skipped == ["model1_ppo"] and not again.done
    path = folder / "model1_ppo.json"
    row = json.loads(path.read_text())
    path.write_text(json.dumps({**row, "best": row["best"] + 1}))
    assert "checksum" in SCREEN.row_problem(json.loads(path.read_text()), "model1_ppo", TINY)
    other = ScreenSettings(budget=4, evals=3, eval_episodes=20)
    with pytest.raises(ValueError, match="other settings"):
        screen_sweep(folder, models=["model1"], variants=["ppo"], settings=other)
    path.write_text(json.dumps(row))  # back as it was: the module's other tests read it


def test_the_summary_gives_each_budget_as_a_fraction_of_the_dp_value(folder, tmp_path):
    _summary, left_out = summarise_screen_folder(folder, tmp_path / "summary")
    assert left_out == {}
    assert (tmp_path / "summary" / "table_screen.csv").is_file()
    assert (tmp_path / "summary" / "fig_screen.png").stat().st_size > 0
    value = dp_values()["model1"]
    assert value > 2.0  # the DP's expected value of Model 1 (about 2.07)
    table = load_screen(folder).table
    direct = screen_table(table, {"model1": value}, (1.0, 3.0))
    assert np.allclose(direct["fraction_of_optimum"], direct["best"] / value, equal_nan=True)


@pytest.mark.parametrize(
    "argv, said",
    [
        (["--variants", "dqn"], "invalid choice"),
        (["--budget", "0"], "--budget"),
        (["--models", "model1", "1"], "--models repeat 'model1' and '1' (both model1)"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, argv, said):
    out = tmp_path / "rows"
    try:
        code = main(["screen", "--out", str(out), "--quiet", *argv])
    except SystemExit as stop:  # argparse's usage errors
        code = stop.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0]
    assert not out.exists()
