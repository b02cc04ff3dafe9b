"""The one sweep base under its three kinds: committed rows load to the same tables, folders
know their kind, rows are sealed and exact, robust rows know their stability row, and every
bad input is one line before anything is written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from pdgc_core.cli import main
from pdgc_core.publish.sweeps.noise import noise_table
from pdgc_core.publish.tables import csv_text
from pdgc_core.study.sweeps.base import SEAL_FIELDS, SWEEP_FILE
from pdgc_core.study.sweeps.convert import convert_folder
from pdgc_core.study.sweeps.noise import (
    NOISE,
    NoiseSettings,
    load_noise_table,
    noise_levels,
    noise_sweep,
    noise_tasks,
    summarise_noise,
)
from pdgc_core.study.sweeps.robust import ROBUST, load_robust, robust_sweep, set_row_digest, summarise_robust
from pdgc_core.study.sweeps.stability import (
    STABILITY,
    load_sweep,
    stability_sweep,
    stability_tasks,
    summarise,
)
from pdgc_core.utils.runner import run_tasks

FIGURES = Path(__file__).resolve().parents[1] / "figures"
ROW = {
    "stability-full": "sigma0.0400_set000",
    "noise": "model1_m0.00_i0.00_cesc",
    "robust-full": "sigma0.0400_set000",
}


def _csv(table: pd.DataFrame) -> str:
    return csv_text(table)  # as the summaries write it


def test_committed_rows_load_to_the_tables_made_from_them_before():
    """The CSVs committed before the rows were sealed anew, rebuilt byte for byte."""
    rows = load_sweep(FIGURES / "stability-full")
    assert rows.left_out == {} and len(rows.table) == 500
    assert _csv(rows.table) == (FIGURES / "stability_rows_full.csv").read_text()
    assert _csv(summarise(rows.table)) == (FIGURES / "table_stability_full.csv").read_text()
    table, left_out = load_robust(FIGURES / "robust-full")
    assert left_out == {} and len(table) == 500
    assert _csv(summarise_robust(table)) == (FIGURES / "table_robust.csv").read_text()
    noise = load_noise_table(FIGURES / "noise")
    assert len(noise) == len(list((FIGURES / "noise").glob("[!_]*.json")))
    assert _csv(noise_table(summarise_noise(noise))) == (FIGURES / "table_noise.csv").read_text()


def test_each_committed_folder_names_its_kind_and_its_conversion():
    for folder, kind in (("stability-full", "stability"), ("noise", "noise"), ("robust-full", "robust")):
        data = json.loads((FIGURES / folder / SWEEP_FILE).read_text())
        assert data["kind"] == kind and data["converted"]["rows"] == len(
            list((FIGURES / folder).glob("[!_]*.json"))
        )


def _copy(tmp_path: Path, folder: str, name: str | None = None) -> Path:
    """The committed settings file of ``folder`` and its first row."""
    out = tmp_path / (name or folder)
    out.mkdir()
    shutil.copy(FIGURES / folder / SWEEP_FILE, out)
    shutil.copy(FIGURES / folder / f"{ROW[folder]}.json", out)
    return out


def _one_line(capsys, argv: list[str]) -> str:
    try:
        code = main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("pdgc: error:") and len(err.splitlines()) == 1, err
    return err


NOISE_RUN = [
    "noise",
    "--models",
    "model1",
    "--levels",
    "0",
    "--strategies",
    "cmort",
    "--episodes",
    "5",
    "--quiet",
]


def test_a_folder_of_another_kind_is_refused_in_one_line(tmp_path, capsys):
    noise, robust = _copy(tmp_path, "noise"), _copy(tmp_path, "robust-full")
    before = sorted(p.name for p in noise.iterdir())
    err = _one_line(capsys, ["robust", "--out", noise, "--strengths", "0.04", "--sets", "1", "--quiet"])
    assert "names a noise sweep, not a robust sweep" in err
    err = _one_line(capsys, [*NOISE_RUN, "--out", robust])
    assert "names a robust sweep, not a noise sweep" in err
    err = _one_line(capsys, ["stability", "--strengths", "0.04", "--sets", "1", "--out", noise, "--quiet"])
    assert "names a noise sweep, not a stability sweep" in err
    assert sorted(p.name for p in noise.iterdir()) == before
    with pytest.raises(ValueError, match="names a robust sweep"):
        stability_sweep(robust, sigmas=(0.04,), n_sets=1, progress=False)
    err = _one_line(capsys, ["noise", "--summarise", robust])
    assert "names a robust sweep" in err


def test_a_folder_of_rows_without_a_settings_file_or_of_the_old_format_is_refused(tmp_path):
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "notes.json").write_text("{}")
    with pytest.raises(ValueError, match=r"no _sweep\.json: not a sweep folder"):
        noise_sweep(stray, models=["model1"], levels=[(0.0, 0.0)], strategies=["cmort"], progress=False)
    old = tmp_path / "old"
    old.mkdir()
    (old / "_noise_sweep.json").write_text("{}")
    with pytest.raises(ValueError, match="older format"):
        noise_sweep(old, models=["model1"], levels=[(0.0, 0.0)], strategies=["cmort"], progress=False)


def test_an_edited_noise_row_is_redone_named_and_made_again_as_it_was(tmp_path):
    out = _copy(tmp_path, "noise")
    path = out / f"{ROW['noise']}.json"
    committed = json.loads(path.read_text())
    path.write_text(json.dumps({**committed, "mean_reward": 99.0}))
    assert "checksum" in NOISE.row_problem(json.loads(path.read_text()), ROW["noise"], NoiseSettings())
    report = noise_sweep(out, models=["model1"], levels=[(0.0, 0.0)], strategies=["cesc"], progress=False)
    assert list(report.redone) == [ROW["noise"]] and "checksum" in report.redone[ROW["noise"]]
    again = json.loads(path.read_text())
    for name in ("mean_reward", "ci_low", "ci_high", "survival", "param_E_X"):
        assert again[name] == committed[name], name  # the same seeds make the same row


def test_noise_keys_are_exact_and_repeats_are_refused_before_anything_is_written(tmp_path, capsys):
    with pytest.raises(ValueError, match="finer than the sweep's 2 decimals"):
        noise_levels([0.1, 0.101])
    with pytest.raises(ValueError, match="--levels repeat"):
        noise_tasks(["model1"], [(0.1, 0.0), (0.10, 0.0)], ["cmort"])
    with pytest.raises(ValueError, match="--models repeat"):
        noise_tasks(["model1", "1"], [(0.0, 0.0)], ["cmort"])
    out = tmp_path / "n"
    for extra, word in (
        (["--levels", "0.1", "0.10"], "--levels repeat"),
        (["--levels", "0.101"], "finer"),
        (["--models", "model1", "1"], "--models repeat"),
        (["--strategies", "cmort", "cmort"], "--strategies repeat"),
    ):
        assert word in _one_line(capsys, [*NOISE_RUN, *extra, "--out", out])
        assert not out.exists()


def test_stability_strengths_finer_than_their_keys_and_huge_task_lists_are_refused():
    with pytest.raises(ValueError, match="finer than the sweep's 4 decimals"):
        stability_tasks(sigmas=(0.12341,), n_sets=1)
    with pytest.raises(ValueError, match="memory"):
        stability_tasks(sigmas=(0.1,), n_sets=10**12)  # refused before the list is built


def test_robust_rows_record_the_stability_row_they_were_made_against(tmp_path):
    committed = json.loads((FIGURES / "robust-full" / f"{ROW['robust-full']}.json").read_text())
    stab = _copy(tmp_path, "stability-full", "stab")
    out = _copy(tmp_path, "robust-full", "rob")
    report = robust_sweep(out, stab, sigmas=(0.04,), n_sets=1, workers=1, progress=False)
    assert report.skipped == [ROW["robust-full"]]  # made against this stability row
    path = stab / f"{ROW['stability-full']}.json"
    row = json.loads(path.read_text())
    other = STABILITY.seal({**row, "CEsc": row["CEsc"] + 1.0}, STABILITY.read_settings(stab))
    path.write_text(json.dumps(other))
    report = robust_sweep(out, stab, sigmas=(0.04,), n_sets=1, workers=1, progress=False)
    assert "another stability sweep" in report.redone[ROW["robust-full"]]
    again = json.loads((out / f"{ROW['robust-full']}.json").read_text())
    assert again["set_CEsc"] == committed["set_CEsc"] + 1.0
    assert again["robust"] == pytest.approx(committed["robust"], rel=1e-6)  # torch on another machine
    assert again["stability_row"] != committed["stability_row"]
    assert ROBUST.row_problem(again, ROW["robust-full"], ROBUST.read_settings(out)) is None
    assert set_row_digest({"a": 1}) != set_row_digest({"a": 2})


def test_damaged_settings_and_figures_under_a_file_are_named(tmp_path, capsys):
    noise = _copy(tmp_path, "noise")
    (noise / SWEEP_FILE).write_text("{")
    err = _one_line(capsys, [*NOISE_RUN, "--out", noise])
    assert str(noise / SWEEP_FILE) in err and "damaged" in err
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    err = _one_line(
        capsys, ["robust", "--summarise", _copy(tmp_path, "robust-full"), "--figures", blocker / "f"]
    )
    assert "--figures" in err and "not a folder" in err and "File exists" not in err


def test_no_output_file_lands_inside_a_sweep_or_run_folder(tmp_path, capsys):
    noise = _copy(tmp_path, "noise")
    row = noise / f"{ROW['noise']}.json"
    text = row.read_text()
    evaluate = ["evaluate", "model1", "--policy", "cmort:0.1", "--episodes", "5", "--out"]
    for target in (row, noise / SWEEP_FILE, noise / "new.csv"):
        assert "is a file of a noise sweep's folder" in _one_line(capsys, [*evaluate, target])
    assert row.read_text() == text
    run = tmp_path / "run"
    shutil.copytree(FIGURES.parent / "pdgc_core/pretrained/model4/robust/sigma0.04/ppo", run)
    assert "is a file of a saved" in _one_line(capsys, [*evaluate, run / "progress.csv"])
    (run / "logs").mkdir()
    assert "lies inside" in _one_line(capsys, [*evaluate, run / "logs" / "x.csv"])


def test_a_summary_over_a_row_lacking_a_result_names_it(tmp_path, capsys):
    out = _copy(tmp_path, "noise")
    path = out / f"{ROW['noise']}.json"
    row = json.loads(path.read_text())
    path.write_text(
        json.dumps(NOISE.seal({k: v for k, v in row.items() if k != "survival"}, NoiseSettings()))
    )
    shutil.copy(FIGURES / "noise" / "model1_m0.00_i0.00_cmort.json", out)
    assert main(["noise", "--summarise", str(out), "--figures", str(tmp_path / "figs")]) == 0
    err = capsys.readouterr().err
    assert f"{path.name}: no finite survival" in err
    assert (tmp_path / "figs" / "table_noise.csv").is_file()


def test_summarise_refuses_run_options_and_bad_names(tmp_path, capsys):
    noise = _copy(tmp_path, "noise")
    assert "drop --levels, --episodes" in _one_line(
        capsys, ["noise", "--summarise", noise, "--levels", "0.1", "--episodes", "3"]
    )
    assert "--name" in _one_line(
        capsys, ["stability", "--summarise", FIGURES / "stability-full", "--name", "a/b"]
    )


def test_the_runner_refuses_an_address_without_ray_before_writing(tmp_path, capsys):
    out = tmp_path / "rows"
    with pytest.raises(ValueError, match="--address is for --backend ray"):
        run_tasks([], out, address="auto")
    assert not out.exists()
    assert "--address is for --backend ray" in _one_line(
        capsys, [*NOISE_RUN, "--out", out, "--address", "auto"]
    )
    assert not out.exists()


def test_conversion_seals_old_rows_once_and_refuses_an_edited_one(tmp_path):
    old = tmp_path / "old"
    # the rows of Model 1's classical rules and DP, all sealed with one folder's settings (the
    # learned rows were made anew since, with other training settings)
    shutil.copytree(
        FIGURES / "noise", old, ignore=shutil.ignore_patterns("model[34]*", "*_i0.[1-9]*", "*_ppo*")
    )
    settings = json.loads(next(old.glob("model*.json")).read_text())["settings"]
    (old / SWEEP_FILE).unlink()
    (old / "_noise_sweep.json").write_text(
        json.dumps({"kind": "pdgc noise sweep", "schema": 1, "settings": settings})
    )
    import hashlib

    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    for path in sorted(old.glob("model*.json")):
        row = {k: v for k, v in json.loads(path.read_text()).items() if k not in SEAL_FIELDS}
        path.write_text(json.dumps({**row, "schema": 1, "settings_digest": digest}))
    edited = tmp_path / "edited"
    shutil.copytree(old, edited)
    first = sorted(edited.glob("model*.json"))[0]
    first.write_text(json.dumps({**json.loads(first.read_text()), "settings_digest": "0" * 16}))
    with pytest.raises(ValueError, match="nothing converted"):
        convert_folder(edited, NOISE)
    assert (edited / "_noise_sweep.json").is_file()
    n = convert_folder(old, NOISE)
    assert n == len(list(old.glob("model*.json"))) and not (old / "_noise_sweep.json").exists()
    for path in old.glob("model*.json"):
        assert path.read_text() == (FIGURES / "noise" / path.name).read_text()  # as committed


def test_the_robust_conversion_finds_each_rows_stability_row(tmp_path):
    """Robust rows of the old format, sealed anew against the committed stability rows,
    are the committed robust rows."""
    import hashlib

    from pdgc_core.study.sweeps.convert import robust_made_from

    def old_sha(data: object) -> str:
        return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()

    old = tmp_path / "old"
    shutil.copytree(
        FIGURES / "robust-full", old, ignore=shutil.ignore_patterns("sigma0.[1-2]*", "*_set0[1-9]*")
    )
    settings = json.loads((old / SWEEP_FILE).read_text())["settings"]
    (old / SWEEP_FILE).unlink()
    (old / "_robust.json").write_text(json.dumps({"task": "robust", "settings": settings}))
    for path in sorted(old.glob("sigma*.json")):
        row = {
            k: v for k, v in json.loads(path.read_text()).items() if k not in (*SEAL_FIELDS, "stability_row")
        }
        row.update(key=path.stem, schema="pdgc-robust-row-1", settings_digest=old_sha(settings)[:16])
        path.write_text(json.dumps({**row, "checksum": old_sha(row)}))
    assert convert_folder(old, ROBUST, made_from=robust_made_from(FIGURES / "stability-full")) == 20
    for path in old.glob("sigma*.json"):
        assert path.read_text() == (FIGURES / "robust-full" / path.name).read_text()
