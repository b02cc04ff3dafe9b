"""The pdgc command line: JSON shapes, files, one-line errors with exit code 2, plug-ins."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from pdgc_core import VARIANTS, cli
from pdgc_core.strategies.evaluate import EVALUATION_COLUMNS

TUNE_KEYS = ["model", "strategy", "best", "mean_reward", "survival", "seconds"]


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_python_m_entry_point_and_tune_json():
    proc = subprocess.run(
        [sys.executable, "-m", "pdgc_core", "tune", "model3", "--strategy", "cesc", "--grid", "3",
         "--episodes", "5", "--json"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert list(data) == TUNE_KEYS
    assert data["model"] == "model3" and data["strategy"] == "cesc"
    assert len(data["best"]) == 2 and all(isinstance(v, float) for v in data["best"])
    assert 0 <= data["survival"] <= 1 and data["seconds"] > 0
    assert proc.stderr == ""  # no progress bar when stderr is not a terminal


def test_error_from_a_subprocess_is_one_line_without_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "pdgc_core", "simulate", "model9", "--policy", "cmort:0.1"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.startswith("pdgc: error:") and proc.stderr.count("\n") == 1
    assert "Traceback" not in proc.stderr and "model9" in proc.stderr


def test_models_json_and_table(capsys):
    data = run_json(capsys, "models")
    assert [m["model"] for m in data["models"]] == ["model1", "model2", "model3", "model4"]
    assert [v["variant"] for v in data["variants"]] == list(VARIANTS)
    assert all(v["description"] for v in data["variants"])
    code, out, _ = run(capsys, "models")
    assert code == 0 and "Model 3" in out and "KLIMIT_RXDRIFT" in out


def test_tune_json_matches_the_library_and_writes_the_grid(capsys, tmp_path):
    from pdgc_core import tune

    out = tmp_path / "grid.csv"
    data = run_json(
        capsys, "tune", "1", "--strategy", "cmort", "--grid", "5", "--episodes", "4", "--out", out
    )
    expected = tune("model1", "cmort", grid=5, episodes=4, seed=0)
    assert data["best"] == expected.best
    assert data["mean_reward"] == pytest.approx(float(expected.best_row["mean_reward"]))
    assert len(pd.read_csv(out)) == 5


def test_evaluate_json(capsys):
    rows = run_json(
        capsys, "evaluate", "model3", "--policy", "cmort:0.26,0.26", "--policy", "cesc:0.38,0.52",
        "--episodes", "6", "--seed", "1",
    )  # fmt: skip
    assert [r["policy"] for r in rows] == ["cmort:0.26,0.26", "cesc:0.38,0.52"]
    for row in rows:
        assert tuple(row)[: len(EVALUATION_COLUMNS)] == EVALUATION_COLUMNS
        assert row["ci_low"] <= row["mean_reward"] <= row["ci_high"]


def test_evaluate_per_policy_equals_one_joint_call(capsys):
    from pdgc_core import evaluate, parse_policy

    rows = run_json(capsys, "evaluate", "3", "--policy", "cmort:0.2,0.2", "--policy", "cesc:0.4,0.4",
                    "--episodes", "8", "--seed", "3", "--counting", "study")  # fmt: skip
    joint = evaluate(
        "model3", [parse_policy("cmort:0.2,0.2", "model3"), parse_policy("cesc:0.4,0.4", "model3")], 8, 3,
        counting="study",
    )  # fmt: skip
    for row, (_, expected) in zip(rows, joint.summary.iterrows(), strict=True):
        for key in ("mean_reward", "ci_low", "ci_high", "survival"):
            assert row[key] == pytest.approx(expected[key], rel=1e-12)


def test_simulate_writes_tables_atomically(capsys, tmp_path):
    out, traj = tmp_path / "episodes.csv", tmp_path / "traj.csv"
    code, text, _ = run(capsys, "simulate", "model2", "--policy", "cesc:0.5", "--episodes", "7",
                        "--seed", "2", "--out", out, "--trajectories", traj)  # fmt: skip
    assert code == 0 and "reward" in text
    episodes, steps = pd.read_csv(out), pd.read_csv(traj)
    assert len(episodes) == 7 and list(episodes["episode"]) == list(range(7))
    assert len(steps) == episodes["length"].sum()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.csv", "traj.csv"]  # no temp files


def test_params_and_noise_reach_the_model(capsys):
    args = ["simulate", "3", "--policy", "cmort:0.2,0.2", "--episodes", "5", "--param", "sigma_X=0",
            "--param", "sigma_Y=0", "--param", "sigma_Z=0", "--param", "init_sd=0"]  # fmt: skip
    a = run_json(capsys, *args, "--seed", "1")
    b = run_json(capsys, *args, "--seed", "2")
    assert a["mean_reward"] == b["mean_reward"]  # without noise the seed cannot matter
    noisy = run_json(
        capsys, "simulate", "3", "--policy", "cmort:0.2,0.2", "--episodes", "5", "--noise", "additive"
    )
    assert noisy["mean_reward"] != a["mean_reward"]
    kfluc = run_json(capsys, *args, "--seed", "1", "--variant", "kfluc", "--param", "x0=0.5,0.5,0.7")
    assert kfluc["variant"] == "KFLUC" and kfluc["mean_reward"] != a["mean_reward"]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "model9", "--policy", "cmort:0.1"], "model9"),
        (["simulate", "3", "--policy", "nope:1"], "nope"),
        (["simulate", "3", "--policy", "cmort:0.1"], "2 value"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--param", "zeta=1"], "zeta"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--param", "beta=-1"], "beta"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--param", "beta=nan"], "beta"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--param", "beta=x"], "beta"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--param", "beta"], "NAME=VALUE"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--variant", "NOPE"], "NOPE"),
        (["simulate", "1", "--policy", "cmort:0.1", "--variant", "KFLUC"], "Model 1"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--episodes", "0"], "--episodes"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--seed", "-4"], "seed"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--seed", "abc"], "seed"),
        (["simulate", "3", "--policy", "cmort:0.1,0.1", "--out", "/no/such/folder/x.csv"], "does not exist"),
        (["tune", "3", "--strategy", "greedy"], "strategy"),
        (["tune", "3", "--strategy", "cesc", "--grid", "1"], "grid"),
        (["evaluate", "3", "--episodes", "3"], "--policy"),
        (["frobnicate"], "frobnicate"),
        ([], "COMMAND"),
    ],
)
def test_errors_are_one_line_with_exit_code_2(capsys, argv, needle):
    try:
        code = cli.main(argv)
    except SystemExit as stop:  # argparse's own usage errors
        code = stop.code
    _, err = capsys.readouterr()
    assert code == 2
    assert err.startswith("pdgc: error:") and err.count("\n") == 1, err
    assert needle in err


def test_commands_come_from_the_table_and_load_only_when_chosen(monkeypatch, tmp_path, capsys):
    (tmp_path / "pdgc_cmd_ok.py").write_text(
        "def setup(p):\n    p.set_defaults(func=lambda args: print('hi') or 0)\n"
    )
    (tmp_path / "pdgc_cmd_broken.py").write_text("raise RuntimeError('command bug')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    table = {
        **cli.COMMANDS,
        "hello": cli.Command("say hi", "pdgc_cmd_ok:setup"),
        "broken": cli.Command("a bug", "pdgc_cmd_broken:setup"),
    }
    monkeypatch.setattr(cli, "COMMANDS", table)
    assert cli.main(["hello"]) == 0 and capsys.readouterr().out == "hi\n"
    with pytest.raises(SystemExit):
        cli.main(["--help"])  # lists every command, imports none
    assert "a bug" in capsys.readouterr().out
    with pytest.raises(RuntimeError, match="command bug"):  # a real error is not hidden
        cli.main(["broken"])


def test_bench_quick_json(capsys, monkeypatch):
    from pdgc_core.study import speed as bench

    monkeypatch.setattr(bench, "_ppo_throughput", lambda quick: None)
    data = run_json(capsys, "bench", "--quick")
    assert data["simulator"]["speedup_per_core"] > 1
    assert data["grids"]["points"] == 21 * 21 and data["grids"]["total_seconds"] > 0
    assert "Grid tuning" in bench.format_report(data)


def test_preset_fields_are_train_flags():
    from pdgc_core.cli.rl import train_settings_from_args
    from pdgc_core.rl.presets import FLAG_FIELDS, get_preset

    def preset_from_args(args):
        return train_settings_from_args(args).preset

    assert all(f.metadata.get("help") for f in FLAG_FIELDS)
    argv = ["train", "model1", "--steps", "10", "--out", "x", "--preset", "paper"]
    flags = ["--n-envs", "8", "--learning-rate", "3e-4", "--no-normalize-obs", "--net-arch", "32,16"]
    args = cli.build_parser("train").parse_args(
        [*argv, *flags, "--target-kl", "none", "--clip-range-vf", "0.1"]
    )
    preset = preset_from_args(args)
    paper = get_preset("paper")
    assert (preset.n_envs, preset.learning_rate, preset.net_arch) == (8, 3e-4, (32, 16))
    assert not preset.normalize_obs and preset.target_kl is None and preset.clip_range_vf == 0.1
    assert preset.n_steps == paper.n_steps and preset.gamma == paper.gamma  # the rest: the preset's
    assert preset_from_args(cli.build_parser("train").parse_args(argv)) == paper
