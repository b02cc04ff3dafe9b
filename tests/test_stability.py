"""Stability analysis: parameter perturbations, the summary of reward differences, and the
rows of a sweep folder that belong to its sweep (the committed full design's among them)."""

import dataclasses
import inspect
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pdgc_core import make_model
from pdgc_core.cli import main
from pdgc_core.study.sweeps.base import FORMAT, SEAL_FIELDS, SWEEP_FILE, SweepMismatch
from pdgc_core.study.sweeps.stability import (
    DYNAMIC_PARAMS,
    RESULT_FIELDS,
    STABILITY,
    SweepSettings,
    load_sweep,
    load_table,
    perturb,
    run_set,
    set_seeds,
    stability_sweep,
    stability_tasks,
    summarise,
    summary_numbers,
    sweep_settings,
    task_key,
)
from pdgc_core.utils.runner import load_rows

HEAD = f'"kind": "stability", "schema": "{FORMAT}"'

FULL = Path(__file__).resolve().parents[1] / "figures" / "stability-full"


def test_zero_strength_leaves_parameters_unchanged():
    spec = make_model("model4")
    out = perturb(spec, 0.0, np.random.default_rng(0))
    assert out == {k: spec.params[k] for k in DYNAMIC_PARAMS["three_species"]}


def test_perturbation_factors_have_the_requested_spread_and_stay_positive():
    spec = make_model("model4")
    rng = np.random.default_rng(1)
    factors = np.array(
        [[p[k] / spec.params[k] for k in p] for p in (perturb(spec, 0.2, rng) for _ in range(2000))]
    )
    assert np.all(factors > 0)
    assert abs(factors.std() - 0.2) < 0.01
    assert abs(factors.mean() - 1.0) < 0.01
    # noise strengths and alpha are not dynamic parameters
    assert "sigma_X" not in perturb(spec, 0.2, rng)


def test_perturbation_is_reproducible_and_rejects_bad_strength():
    spec = make_model("model1")
    a = perturb(spec, 0.1, np.random.default_rng(5))
    b = perturb(spec, 0.1, np.random.default_rng(5))
    assert a == b and set(a) == set(DYNAMIC_PARAMS["may"])
    with pytest.raises(ValueError, match="sigma_param"):
        perturb(spec, -0.1, np.random.default_rng(0))


def test_summarise_gives_mean_and_sd_per_strength():
    table = pd.DataFrame(
        {"sigma_param": [0.1, 0.1, 0.2], "diff_PPO": [1.0, 3.0, 5.0], "diff_PPO+GP": [2.0, 2.0, 4.0]}
    )
    s = summarise(table).set_index("sigma_param")
    assert s.loc[0.1, "PPO_mean"] == 2.0
    assert s.loc[0.1, "PPO_sd"] == pytest.approx(np.sqrt(2.0))
    assert s.loc[0.1, "PPO+GP_sd"] == 0.0
    assert s.loc[0.2, "sets"] == 1


def test_summary_numbers_take_the_weakest_and_strongest_strength_in_any_order():
    table = pd.DataFrame(
        {
            "sigma_param": [0.2, 0.1, 0.1, 0.3],
            "diff_PPO": [5.0, 1.0, 3.0, -1.0],
            "diff_PPO+GP": [4.0, 2.0, 2.0, 0.5],
        }
    )
    shuffled = summarise(table).sort_values("sigma_param", ascending=False)
    n = summary_numbers(shuffled, prefix="X")
    assert n["XSigmaLow"][0] == pytest.approx(10.0) and n["XSigmaHigh"][0] == pytest.approx(30.0)
    assert n["XPPOmeanLow"][0] == 2.0 and n["XPPOmeanHigh"][0] == -1.0
    assert n["XPPOGPsdLow"][0] == 0.0
    assert n["XPPOsdHigh"] == ("n/a", "{}")  # one set: no standard deviation, said so
    with pytest.raises(ValueError, match="empty"):
        summary_numbers(shuffled.iloc[:0])


def test_sweep_settings_read_back_and_refuse_a_folder_without_them(tmp_path):
    with pytest.raises(ValueError, match=r"no _sweep\.json"):
        sweep_settings(tmp_path)
    settings = {**SweepSettings().to_dict(), "train_steps": 7}
    (tmp_path / SWEEP_FILE).write_text(
        json.dumps({"kind": "stability", "schema": FORMAT, "settings": settings})
    )
    assert sweep_settings(tmp_path) == settings
    assert sweep_settings(tmp_path, checked=True) == SweepSettings(train_steps=7)
    (tmp_path / SWEEP_FILE).write_text("{" + HEAD + "}")
    with pytest.raises(ValueError, match="settings should be a JSON object"):
        sweep_settings(tmp_path)


# --- SweepSettings --------------------------------------------------------------------------


def test_sweep_settings_are_run_sets_arguments_with_its_defaults():
    params = inspect.signature(run_set).parameters
    fields = {f.name: f.default for f in dataclasses.fields(SweepSettings)}
    assert fields == {k: p.default for k, p in params.items() if k not in ("sigma_param", "set")}
    # the committed design's _sweep.json is the defaults, read as they are
    assert sweep_settings(FULL, checked=True) == SweepSettings()
    assert json.loads((FULL / SWEEP_FILE).read_text())["settings"] == SweepSettings().to_dict()


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"train_steps": 0}, "train_steps"),
        ({"train_steps": 1.5}, "train_steps"),
        ({"eval_episodes": True}, "eval_episodes"),
        ({"tune_grid": 1}, "tune_grid"),
        ({"seed": -1}, "seed"),
        ({"gp_window": "5"}, "gp_window"),
        ({"model": "Model 9"}, "model"),
        ({"preset": "fastest"}, "preset"),
    ],
)
def test_sweep_settings_refuse_bad_values_at_construction(bad, match):
    with pytest.raises(ValueError, match=match):
        SweepSettings(**bad)
    with pytest.raises(ValueError, match=match):
        stability_tasks(sigmas=(0.1,), n_sets=1, **bad)


def test_sweep_settings_are_frozen_and_equal_by_value():
    s = SweepSettings(train_steps=np.int64(10))
    assert s == SweepSettings(train_steps=10) and type(s.train_steps) is int
    assert s.to_dict() == SweepSettings(train_steps=10).to_dict() != SweepSettings().to_dict()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.train_steps = 11  # type: ignore[misc]
    with pytest.raises(ValueError, match="unknown stability settings: steps"):
        stability_tasks(sigmas=(0.1,), n_sets=1, steps=10)


# --- which rows belong to a sweep -----------------------------------------------------------


def _row(settings: SweepSettings, sigma: float = 0.1, set_index: int = 0) -> dict:
    """A sealed row of ``settings`` (made-up results), as run_set writes it."""
    row = {
        **settings.to_dict(),
        "sigma_param": sigma,
        "set": set_index,
        "run_seed": set_seeds(sigma, set_index, settings.seed)[1],
    }
    row.update({name: 1.0 + i for i, name in enumerate(RESULT_FIELDS)}, host="h", seconds=1.0)
    return STABILITY.seal(row, settings)


def test_a_sealed_row_proves_it_belongs_and_any_edit_shows():
    settings = SweepSettings(train_steps=100)
    row = _row(settings)
    key = task_key(0.1, 0)
    problem = STABILITY.row_problem
    assert problem(row, key, settings) is None
    assert row["key"] == key and row["settings"] == settings.to_dict() and row["kind"] == "stability"
    assert "train_steps 100 there, 200 here" in problem(row, key, SweepSettings(train_steps=200))
    assert "the row of" in problem(row, task_key(0.1, 1), settings)
    assert "checksum" in problem({**row, "diff_PPO": 99.0}, key, settings)
    assert "schema 'other'" in problem({**row, "schema": "other"}, key, settings)
    assert "run_seed" in problem(STABILITY.seal({**row, "run_seed": 1}, settings), key, settings)
    no_result = STABILITY.seal({k: v for k, v in row.items() if k != "diff_PPO+GP"}, settings)
    assert "diff_PPO+GP" in problem(no_result, key, settings)
    assert "not a JSON object" in problem([row], key, settings)


def _copy_full(tmp_path: Path, n: int = 6) -> Path:
    """The committed _sweep.json and the first ``n`` committed rows (at 4 %)."""
    out = tmp_path / "sweep"
    out.mkdir()
    shutil.copy(FULL / SWEEP_FILE, out / SWEEP_FILE)
    for j in range(n):
        shutil.copy(FULL / f"{task_key(0.04, j)}.json", out)
    return out


def _edit(path: Path, drop: str = "", **changes) -> None:
    row = {k: v for k, v in json.loads(path.read_text()).items() if k != drop}
    path.write_text(json.dumps({**row, **changes}))


def _edit_rows(out: Path) -> dict[str, str]:
    """Four rows made not to belong, each a different way: file name -> a word of why."""
    _edit(out / "sigma0.0400_set000.json", train_steps=8192)
    _edit(out / "sigma0.0400_set001.json", seed=3)
    _edit(out / "sigma0.0400_set002.json", drop="diff_PPO")
    (out / "sigma0.0400_set003.json").rename(out / "sigma0.0400_set009.json")  # another key's file
    (out / "sigma0.0400_set004.json").write_text('{"CEsc": 1.0,')  # truncated
    return {
        "sigma0.0400_set000.json": "checksum",
        "sigma0.0400_set001.json": "checksum",
        "sigma0.0400_set002.json": "checksum",
        "sigma0.0400_set009.json": "sigma0.0400_set003",
        "sigma0.0400_set004.json": "not readable JSON",
    }


def test_every_committed_row_belongs_and_loads_as_before():
    rows = load_sweep(FULL)
    assert rows.left_out == {} and len(rows.table) == 500
    assert rows.table.groupby("sigma_param").size().tolist() == [100] * 5
    unsealed = [{k: v for k, v in row.items() if k not in SEAL_FIELDS} for row in load_rows(FULL)]
    before = pd.DataFrame(unsealed).sort_values(["sigma_param", "set"]).reset_index(drop=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing left out, nothing said
        pd.testing.assert_frame_equal(load_table(FULL), before)


def test_edited_rows_are_left_out_and_named(tmp_path):
    out = _copy_full(tmp_path)
    expected = _edit_rows(out)
    rows = load_sweep(out)
    assert rows.table["set"].tolist() == [5]
    assert set(rows.left_out) == set(expected)
    for name, word in expected.items():
        assert word in rows.left_out[name], rows.left_out[name]
    with pytest.warns(UserWarning, match="5 row"):
        assert len(load_table(out)) == 1


def test_summarise_says_which_rows_it_left_out(tmp_path, capsys):
    out = _copy_full(tmp_path)
    expected = _edit_rows(out)
    assert main(["stability", "--summarise", str(out), "--figures", str(tmp_path / "figs")]) == 0
    captured = capsys.readouterr()
    assert "left out 5 row(s)" in captured.err
    for name, word in expected.items():
        line = next(x for x in captured.err.splitlines() if name in x)
        assert word in line
    summary = pd.read_csv(tmp_path / "figs" / "table_stability.csv")
    assert summary["sets"].tolist() == [1]


@pytest.mark.parametrize(
    "text, match",
    [
        ("{" + HEAD + ', "settings": {', "not valid JSON"),
        ("[1, 2]", "JSON object, not list"),
        ("{" + HEAD + ', "settings": [1]}', "settings should be a JSON object"),
        ("{" + HEAD + ', "settings": {"seed": 0}}', "lack model"),
        ('{"kind": "noise", "settings": {}}', "names a noise sweep, not a stability sweep"),
        ('{"kind": "stability", "settings": {}}', "schema None"),
    ],
)
def test_a_broken_sweep_file_is_one_line_naming_it(tmp_path, capsys, text, match):
    out = _copy_full(tmp_path, n=1)
    (out / SWEEP_FILE).write_text(text)
    with pytest.raises(ValueError, match=match):
        load_sweep(out)
    assert main(["stability", "--summarise", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pdgc: error:") and str(out / SWEEP_FILE) in err and match in err
    assert len(err.splitlines()) == 1
    with pytest.raises(SweepMismatch, match=r"_sweep\.json"):
        stability_sweep(out, sigmas=(0.04,), n_sets=1, progress=False)
