"""Command-line misuse that used to give a silent wrong answer or a traceback (issue 11)."""

from __future__ import annotations

import argparse
import os

import pytest
from test_reliability import cli_error  # pytest puts tests/ on the path

from pdgc_core import cli


def test_cli_refuses_the_same_policy_twice(capsys):
    err = cli_error(
        capsys, "evaluate", "1", "--policy", "cmort:0.1", "--policy", "cmort:0.1", "--episodes", 3
    )
    assert "cmort:0.1" in err and "more than once" in err


# --- output paths: checked before any work, messages name the path given --------------------------
@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: tmp, "is a folder"),
        (lambda tmp: "/proc/pdgc-test.csv", "cannot write --out '/proc/pdgc-test.csv'"),
        # a FIFO, not /dev/null: code without this check, run as root, replaces /dev/null by a file
        (lambda tmp: _fifo(tmp), "is not a regular file"),
        (lambda tmp: tmp / "no" / "such" / "x.csv", "does not exist"),
    ],
)
def test_bad_out_paths_are_refused_before_work(capsys, tmp_path, make, needle):
    path = make(tmp_path)
    err = cli_error(capsys, "simulate", "1", "--policy", "cmort:0.1", "--episodes", 3, "--out", path)
    assert needle in err and str(path) in err
    assert ".tmp" not in err


def _fifo(folder):
    os.mkfifo(folder / "fifo")
    return folder / "fifo"


@pytest.mark.skipif(os.geteuid() == 0, reason="permissions do not stop root")
def test_unwritable_out_folder(capsys, tmp_path):
    tmp_path.chmod(0o500)
    try:
        err = cli_error(
            capsys, "simulate", "1", "--policy", "cmort:0.1", "--episodes", 3, "--out", tmp_path / "x.csv"
        )
    finally:
        tmp_path.chmod(0o700)
    assert "cannot write --out" in err and str(tmp_path / "x.csv") in err


def test_output_files_follow_the_umask(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        assert (
            cli.main(
                [
                    "simulate",
                    "1",
                    "--policy",
                    "cmort:0.1",
                    "--episodes",
                    "3",
                    "--out",
                    str(tmp_path / "e.csv"),
                ]
            )
            == 0
        )
    finally:
        os.umask(old)
    assert (tmp_path / "e.csv").stat().st_mode & 0o777 == 0o644


# --- train and smooth ----------------------------------------------------------------------------
def test_cli_resume_errors_use_the_command_line_words(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    base = ["train", "model1", "--steps", "512", "--out", str(out), "--quiet", "--eval-episodes", "5"]
    assert cli.main(base) == 0
    capsys.readouterr()
    err = cli_error(capsys, *base)
    assert "--resume" in err and "resume=True" not in err
    err = cli_error(capsys, *base[:1], "model2", *base[2:], "--resume")
    assert "model model1, not model2" in err


def test_train_announces_how_steps_are_rounded(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    assert (
        cli.main(["train", "model1", "--steps", "100", "--out", str(tmp_path / "r"), "--eval-episodes", "3"])
        == 0
    )
    err = capsys.readouterr().err
    assert "--steps 100 trains 8192 steps" in err


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: tmp / "file", "exists and is not a folder"),
        (lambda tmp: "/proc/pdgc-run", "cannot write --out"),
    ],
)
def test_train_and_smooth_check_out_before_work(capsys, tmp_path, make, needle):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "file").write_text("x")
    out = make(tmp_path)
    err = cli_error(capsys, "train", "model1", "--steps", "100", "--out", out, "--quiet")
    assert needle in err and str(out) in err
    err = cli_error(capsys, "smooth", "model1", "--ppo", tmp_path / "ppo", "--out", out, "--quiet")
    assert needle in err and str(out) in err


def test_smooth_refuses_to_overwrite_and_runs_quietly(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl.pretrained import pretrained_dir

    ppo = pretrained_dir("model1", "ppo")
    out = tmp_path / "gp"
    assert (
        cli.main(["smooth", "model1", "--ppo", str(ppo), "--out", str(out), "--quiet", "--episodes", "5"])
        == 0
    )
    text = capsys.readouterr()
    assert "GP fitted" in text.out and text.err == ""
    before = (out / "gp.json").read_text()
    err = cli_error(capsys, "smooth", "model1", "--ppo", ppo, "--out", out, "--quiet", "--episodes", "5")
    assert "already holds a saved GP policy" in err and str(out) in err
    assert (out / "gp.json").read_text() == before
    assert (out / "gp.npz").stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_every_option_has_help():
    missing = []
    for name in cli.COMMANDS:
        try:
            parser = cli.build_parser(name)
        except ValueError:  # an optional dependency is missing
            continue
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        for action in sub.choices[name]._actions:
            if action.option_strings and action.dest != "help" and not action.help:
                missing.append(f"{name} {action.option_strings[0]}")
    assert not missing, f"options without help: {missing}"


def test_reproduce_only_matches_exact_names():
    from pdgc_core.publish.reproduce import notebook_paths

    assert [p.stem for p in notebook_paths(["05"])] == ["05_results"]
    assert [p.stem for p in notebook_paths(["results"])] == ["05_results"]
    assert [p.stem for p in notebook_paths(["05_results"])] == ["05_results"]
    for partial in ("result", "0", "s"):
        with pytest.raises(ValueError, match="no notebook matches"):
            notebook_paths([partial])
