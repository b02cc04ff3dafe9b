"""What ``pdgc train`` refuses up front (one line, exit code 2) and the runs it must not leave
at a dead end: impossible presets, memory that is not there, a run stopped before its first
checkpoint, a learning curve replaced by another file."""

from __future__ import annotations

import json
import sys

import pytest

pytest.importorskip("sb3_contrib")

from pdgc_core import cli
from pdgc_core.rl import TrainSettings, get_preset, train
from pdgc_core.rl.algos.registry import algorithm_preset

TINY = get_preset("default", n_envs=4, n_steps=32, batch_size=64, n_epochs=2)
RUN = {"eval_every": 128, "eval_episodes": 3}
COMMAND = "pdgc train (test)"  # the same recorded command in every folder
FILES = ("agent.pt", "agent.json", "progress.csv")


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    return code, capsys.readouterr().err


@pytest.fixture
def no_wall_clock(monkeypatch):
    monkeypatch.setattr(sys.modules["pdgc_core.rl.train"], "_clock", lambda: 0.0)


def test_tqc_refuses_dropping_as_many_quantiles_as_a_critic_has(tmp_path, capsys):
    with pytest.raises(ValueError, match="top_quantiles_to_drop must be below n_quantiles"):
        algorithm_preset("tqc", "default", n_quantiles=5, top_quantiles_to_drop=5)
    argv = ["train", "model1", "--algo", "tqc", "--steps", 10, "--out", tmp_path / "t"]
    code, err = run(capsys, *argv, "--n-quantiles", 3, "--top-quantiles-to-drop", 4)
    assert code == 2 and err.count("\n") == 1 and "top_quantiles_to_drop" in err, err
    assert not (tmp_path / "t").exists()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--algo", "sac", "--buffer-size", 10**13], "replay buffer of 10000000000000 transitions"),
        (["--n-envs", 10**11], "100000000000 environments"),
    ],
)
def test_a_run_that_cannot_fit_in_memory_is_refused_before_anything_is_allocated(
    argv, words, tmp_path, capsys
):
    code, err = run(capsys, "train", "model4", "--steps", 10, "--out", tmp_path / "m", *argv)
    assert code == 2 and err.count("\n") == 1 and "memory" in err and words in err, err
    assert not (tmp_path / "m").exists()


class _Killed(BaseException):
    """Stands for a kill -9: nothing after it runs."""


@pytest.mark.parametrize("resume", [True, False])
def test_a_run_killed_before_its_first_checkpoint_starts_again_cleanly(
    resume, tmp_path, monkeypatch, no_wall_clock
):
    full = tmp_path / "full"
    train("model3", TrainSettings(256, 1, TINY, **RUN), full, command=COMMAND)
    out = tmp_path / "killed"
    module = sys.modules["pdgc_core.rl.train"]  # the loop's name of the checkpoint writer

    def killed(*args, **kwargs):  # the first agent.json and progress.csv are written: stop here
        raise _Killed

    with monkeypatch.context() as m:
        m.setattr(module, "save_checkpoint", killed)
        with pytest.raises(_Killed):
            train("model3", TrainSettings(256, 1, TINY, **RUN), out, command=COMMAND)
    assert (out / "agent.json").is_file() and not (out / "checkpoints").exists()
    train("model3", TrainSettings(256, 1, TINY, **RUN), out, resume=resume, command=COMMAND)
    for name in FILES:
        assert (out / name).read_bytes() == (full / name).read_bytes(), name


def test_a_finished_run_is_still_refused_by_a_fresh_start(tmp_path, capsys):
    argv = ["train", "model1", "--steps", 32, "--eval-episodes", 2, "--quiet", "--n-envs", 4]
    argv += ["--n-steps", 8, "--batch-size", 16, "--out", tmp_path / "r"]
    assert run(capsys, *argv)[0] == 0
    code, err = run(capsys, *argv)
    assert code == 2 and "continue it with --resume" in err, err


def test_a_learning_curve_replaced_by_another_file_is_refused_on_resume_in_one_line(tmp_path, capsys):
    argv = ["train", "model1", "--steps", 32, "--eval-episodes", 2, "--quiet", "--n-envs", 4]
    argv += ["--n-steps", 8, "--batch-size", 16, "--out", tmp_path / "r"]
    assert run(capsys, *argv)[0] == 0
    curve = tmp_path / "r" / "progress.csv"
    before = curve.read_bytes()
    # a plain command's --out onto the run's learning curve is refused, not written
    code, err = run(capsys, "simulate", "model1", "--policy", "cmort:0.1", "--episodes", 2, "--out", curve)
    assert code == 2 and "is a file of" in err and curve.read_bytes() == before, err
    curve.write_text("episode,seed,reward\n0,1,2.0\n")  # replaced by hand
    code, err = run(capsys, *argv[:3], 64, *argv[4:], "--resume")
    assert code == 2 and err.count("\n") == 1 and "progress.csv is not this run's learning curve" in err, err


def test_an_unfinished_off_policy_run_starts_again_and_a_finished_one_is_refused(tmp_path, capsys):
    argv = ["train", "model1", "--algo", "sac", "--steps", 32, "--eval-episodes", 2, "--quiet"]
    argv += ["--n-envs", 4, "--learning-starts", 8, "--batch-size", 8, "--buffer-size", 500]
    argv += ["--net-arch", 8, "--out", tmp_path / "s"]
    assert run(capsys, *argv)[0] == 0
    meta = json.loads((tmp_path / "s" / "agent.json").read_text())
    assert meta["total_steps"] == 32
    code, err = run(capsys, *argv)
    assert code == 2 and "already holds a training run" in err, err
