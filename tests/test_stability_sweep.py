"""The stability sweep on the task runner: rows depend on (strength, set) alone, the same
on one worker, two workers and a two-node Ray cluster; the command line and its summary."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.cli import main
from pdgc_core.study.sweeps.stability import (
    DYNAMIC_PARAMS,
    load_table,
    run_set,
    set_seeds,
    stability_sweep,
    stability_tasks,
    summarise,
)
from pdgc_core.utils.runner import load_rows

HERE = Path(__file__).parent
TINY = {
    "train_steps": 8192,
    "eval_episodes": 12,
    "tune_grid": 5,
    "tune_episodes": 8,
    "gp_axis": 9,
    "gp_window": 2,
}
STRENGTHS = (0.04, 0.2)


def _stable(rows: list[dict]) -> list[dict]:
    """Rows without what may differ between runs: timings, the host name and so the checksum."""
    return [
        {k: v for k, v in r.items() if "seconds" not in k and k not in ("host", "checksum")} for r in rows
    ]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    report = stability_sweep(out, sigmas=STRENGTHS, n_sets=2, workers=2, progress=False, **TINY)
    assert report.ok and len(report.done) == 4
    return out


def test_seeds_depend_on_strength_and_set_only():
    rng_a, seed_a = set_seeds(0.12, 3)
    rng_b, seed_b = set_seeds(0.12, 3)
    assert seed_a == seed_b and rng_a.random() == rng_b.random()
    assert set_seeds(0.12, 4)[1] != seed_a and set_seeds(0.16, 3)[1] != seed_a
    # a task's arguments do not depend on which other strengths or sets are in the sweep
    one = {t.key: t.kwargs for t in stability_tasks(sigmas=(0.2, 0.04), n_sets=1, **TINY)}
    two = {t.key: t.kwargs for t in stability_tasks(sigmas=(0.04, 0.12, 0.2), n_sets=3, **TINY)}
    assert all(two[k] == v for k, v in one.items())


def test_sweep_rows_hold_the_design_and_match_an_in_process_run(local_sweep):
    rows = load_rows(local_sweep)
    assert [(r["sigma_param"], r["set"]) for r in rows] == [(s, j) for s in STRENGTHS for j in (0, 1)]
    for r in rows:
        for name in DYNAMIC_PARAMS["three_species"]:
            assert r[f"param_{name}"] > 0
        for label in ("CEsc", "PPO", "PPO+GP"):
            assert r[f"{label}_ci_low"] <= r[label] <= r[f"{label}_ci_high"]
            assert 0 <= r[f"{label}_survival"] <= 1
        assert r["diff_PPO"] == pytest.approx(r["PPO"] - r["CEsc"])
        assert r["diff_PPO+GP"] == pytest.approx(r["PPO+GP"] - r["CEsc"])
        assert r["seconds"] > 0 and r["host"]
    # the row of one task computed here, in this process, is the sweep's row
    again = run_set(sigma_param=0.2, set=1, **TINY)
    assert _stable([again]) == _stable([rows[3]])


def test_ray_cluster_rows_equal_local_rows(local_sweep, tmp_path):
    from raycluster import run_on_cluster

    out = tmp_path / "ray"
    run_on_cluster(
        f"""
        from pdgc_core.study.sweeps.stability import stability_sweep
        report = stability_sweep({str(out)!r}, sigmas={STRENGTHS!r}, n_sets=2, backend="ray",
                                 address=ADDRESS, progress=False, **{TINY!r})
        assert report.ok, report.failed
        """,
        tmp_path,
        extra_path=str(HERE),
    )
    assert _stable(load_rows(out)) == _stable(load_rows(local_sweep))


def test_resume_refuses_other_settings_and_summary_uses_any_subset(local_sweep, tmp_path, capsys):
    with pytest.raises(ValueError, match="train_steps"):
        stability_sweep(
            local_sweep, sigmas=STRENGTHS, n_sets=2, progress=False, **{**TINY, "train_steps": 9000}
        )
    # a rerun of the finished sweep does nothing
    report = stability_sweep(local_sweep, sigmas=STRENGTHS, n_sets=2, progress=False, **TINY)
    assert report.done == [] and len(report.skipped) == 4
    # a subset of the rows summarises as well
    part = tmp_path / "part"
    part.mkdir()
    for p in [local_sweep / "_sweep.json", *sorted(local_sweep.glob("sigma*.json"))[:3]]:
        (part / p.name).write_text(p.read_text())
    figures = tmp_path / "figs"
    assert main(["stability", "--summarise", str(part), "--figures", str(figures), "--name", "full"]) == 0
    table = json.loads(json.dumps(summarise(load_table(part)).to_dict("list")))
    assert table["sets"] == [2, 1]
    assert (figures / "table_stability_full.csv").exists()
    assert (figures / "fig_model4_stability_full.png").exists()
    assert "PPO_mean" in capsys.readouterr().out


def test_rows_that_do_not_belong_are_reported_and_redone(local_sweep, tmp_path, capsys):
    out = tmp_path / "edited"
    shutil.copytree(local_sweep, out)
    paths = sorted(out.glob("sigma*.json"))
    original = [json.loads(p.read_text()) for p in paths]
    edits = {"train_steps": 9000, "seed": 5}
    for path, (name, value) in zip(paths, edits.items(), strict=False):
        path.write_text(json.dumps({**json.loads(path.read_text()), name: value}))
    paths[2].write_text(json.dumps({k: v for k, v in original[2].items() if k != "diff_PPO"}))
    figures = tmp_path / "figs"
    assert main(["stability", "--summarise", str(out), "--figures", str(figures)]) == 0
    err = capsys.readouterr().err
    assert "left out 3 row(s)" in err
    for path in paths[:3]:  # edited after they were sealed: the checksum shows it
        assert any(path.name in line and "checksum" in line for line in err.splitlines()), err
    paths[3].write_text(json.dumps(original[0]))  # another task's row under this key
    args = ["stability", "--strengths", *map(str, STRENGTHS), "--sets", "2", "--out", str(out), "--quiet"]
    args += [f"--{k.replace('_', '-')}={v}".replace("--eval-episodes", "--episodes") for k, v in TINY.items()]
    assert main(args) == 0
    captured = capsys.readouterr()
    assert "4 done (4 redone" in captured.out
    for path, word in zip(paths, ("checksum", "checksum", "checksum", paths[0].stem), strict=True):
        assert any(f"redone {path.stem}" in line and word in line for line in captured.err.splitlines())
    assert _stable(load_rows(out)) == _stable(original)
    assert main(["stability", "--summarise", str(out), "--figures", str(figures)]) == 0
    assert "left out" not in capsys.readouterr().err


def test_cli_refuses_bad_input(tmp_path, capsys):
    assert (
        main(["stability", "--strengths", "0.1", "--sets", "1", "--out", str(tmp_path), "--address", "auto"])
        == 2
    )
    assert "--address" in capsys.readouterr().err
    assert main(["stability", "--sets", "1", "--out", str(tmp_path)]) == 2
    assert "--strengths" in capsys.readouterr().err
    with pytest.raises(SystemExit) as err:
        main(["stability", "--strengths", "-0.1", "--sets", "1", "--out", str(tmp_path)])
    assert err.value.code == 2
    assert main(["stability", "--summarise", str(tmp_path / "nothing")]) == 2
    assert "not a stability sweep folder" in capsys.readouterr().err
