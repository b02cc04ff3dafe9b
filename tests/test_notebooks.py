"""Every notebook runs headless at the smoke profile and writes the files it promises."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from notebook_tables import TABLE_CHECKS, check_table

from pdgc_core.publish.reproduce import EXPECTED_OUTPUTS, expected_files, notebook_paths, run_notebook
from pdgc_core.study.agents import rl_ready
from pdgc_core.study.profiles import get_profile

FIGURES = Path(__file__).resolve().parents[1] / "figures"  # the paper profile's run
PAPER = get_profile("paper")


def test_every_notebook_has_an_expected_output_list():
    assert {p.stem for p in notebook_paths()} == set(EXPECTED_OUTPUTS)


@pytest.mark.slow  # still part of the default run (CI runs it)
@pytest.mark.parametrize("notebook", sorted(EXPECTED_OUTPUTS))
def test_notebook_runs_and_writes_its_outputs(notebook, tmp_path, capfd):
    # each notebook gets its own empty figures folder: it must run standalone
    figures, build = tmp_path / "figures", tmp_path / "build"
    (path,) = notebook_paths([notebook])
    executed = run_notebook(
        path, build / "notebooks", profile="smoke", seed=0, figures_dir=figures, runs_dir=build / "runs"
    )
    assert executed.stat().st_size > 0
    # the kernel's own log lines reach this process's stderr; a good run has no error line
    errors = [line for line in capfd.readouterr().err.splitlines() if "] ERROR |" in line]
    assert not errors, f"{notebook}: the kernel logged {errors}"
    rl = rl_ready("smoke")
    wanted = expected_files(notebook, rl=rl)
    missing = [f for f in wanted if not (figures / f).exists()]
    assert not missing, f"{notebook} did not write {missing}"
    empty = [f for f in wanted if (figures / f).stat().st_size == 0]
    assert not empty, f"{notebook} wrote empty files {empty}"
    leftovers = [p.name for p in figures.iterdir() if ".tmp" in p.name]
    assert not leftovers, f"temporary files left behind: {leftovers}"
    for name in sorted(f for f in wanted if f.endswith(".csv")):
        check_table(name, pd.read_csv(figures / name), get_profile("smoke"), rl)


def test_every_table_a_notebook_writes_has_a_value_check():
    tables = {
        f
        for entry in EXPECTED_OUTPUTS.values()
        for part in entry.values()
        for f in part
        if f.endswith(".csv")
    }
    assert tables == set(TABLE_CHECKS)


@pytest.mark.parametrize("name", sorted(TABLE_CHECKS))
def test_the_committed_tables_pass_the_value_checks(name):
    check_table(name, pd.read_csv(FIGURES / name), PAPER, rl=True)


def _damage(table: pd.DataFrame) -> list[pd.DataFrame]:
    """Copies of a good table, each wrong in one way the checks must see: a row or a column
    missing, a number or a name gone, a survival above 1."""
    first = table.index == 0
    copies = [table.iloc[1:], table.drop(columns=table.columns[-1])]
    numbers = [c for c in table.columns if table[c].dtype.kind == "f" and table[c].notna().all()]
    copies += [table.assign(**{c: table[c].where(~first, float("nan"))}) for c in numbers[:1]]
    copies.append(table.assign(**{table.columns[0]: table[table.columns[0]].where(~first, None)}))
    survival = [c for c in table.columns if c.lower() == "survival"]
    copies += [table.assign(**{c: table[c].where(~first, 1.5)}) for c in survival]
    return copies


@pytest.mark.parametrize("name", sorted(TABLE_CHECKS))
def test_the_value_checks_refuse_a_damaged_table(name):
    good = pd.read_csv(FIGURES / name)
    for bad in _damage(good):
        with pytest.raises(AssertionError):
            check_table(name, bad.reset_index(drop=True), PAPER, rl=True)


def test_a_strategy_above_the_optimum_beyond_its_sampling_error_is_refused():
    table = pd.read_csv(FIGURES / "table_optimal_gap.csv")
    opt = table[(table["Model"] == "Model 1") & (table["policy"] == "Optimal (DP)")].iloc[0]
    cesc = (table["Model"] == "Model 1") & (table["policy"] == "CEsc")
    shift = 1.5 * opt["mean_reward"] - table.loc[cesc, "mean_reward"]
    for column in ("mean_reward", "ci_low", "ci_high", "mean_harvest"):
        table.loc[cesc, column] += shift
    table.loc[cesc, "fraction_of_optimum"] = 1.5
    with pytest.raises(AssertionError, match="beat the optimum"):
        check_table("table_optimal_gap.csv", table, PAPER, rl=True)


def _status(root: Path) -> str:
    import subprocess

    done = subprocess.run(["git", "-C", str(root), "status", "--porcelain"], capture_output=True, text=True)
    return done.stdout


@pytest.mark.parametrize("profile", ["smoke"])
def test_a_notebook_run_by_hand_leaves_the_checkout_as_it_was(profile, tmp_path):
    """As Lab runs it: the notebook's own defaults (no figures_dir), run from notebooks/. Its
    figures go to build/lab/figures (ignored by git), never to the committed figures/."""
    from pdgc_core.publish.outputs import LAB, absolute_paths

    root = FIGURES.parent
    before = _status(root)
    (path,) = notebook_paths(["02"])
    executed = run_notebook(path, tmp_path, profile=profile, seed=0, figures_dir=None, runs_dir=None)
    assert _status(root) == before
    assert (root / LAB / "fig_unharvested_trajectories.png").is_file()
    # the page names its folders relative to the project ("build/lab/figures")
    assert absolute_paths(executed, [root, tmp_path]) == []
    assert "build/lab/figures" in executed.read_text()


def test_only_the_paper_profiles_of_reproduce_write_the_committed_figures(tmp_path):
    from pdgc_core.publish.outputs import profile_figures

    assert profile_figures("paper") == FIGURES and profile_figures("paper-retrain") == FIGURES
    assert profile_figures("smoke", build=tmp_path) == tmp_path / "smoke" / "figures"
    assert profile_figures("quick") == Path("build") / "quick" / "figures"
    assert profile_figures("quick", tmp_path / "f") == tmp_path / "f"


def test_a_chapter_without_the_rl_part_says_so_once_and_keeps_the_classical_rules(monkeypatch, capsys):
    from pdgc_core.study import course

    monkeypatch.setattr(course, "rl_status", lambda: "torch is not installed")
    tuned = {"model1": {"cmort": [0.1], "cesc": [0.5]}, "model3": {"cmort": [0.2, 0.2], "cesc": [0.4, 0.4]}}
    got = course.course_strategies("smoke", tuned, models=["model1", "model3"])
    assert {k: sorted(v) for k, v in got.policies.items()} == {
        "model1": ["CEsc", "CMort"],
        "model3": ["CEsc", "CMort"],
    }
    assert got.missing == {"model1": "torch is not installed", "model3": "torch is not installed"}
    assert got.available("model1", "CEsc") == {"CEsc": got.policies["model1"]["CEsc"]}
    assert (
        got.available("model3", "PPO") == {} and "no PPO (torch is not installed)" in capsys.readouterr().out
    )
