"""Every training flag of ``pdgc train`` with every algorithm: it changes what is trained
and what the saved folder says, or it is refused in one line naming the pair (exit code 2)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("sb3_contrib")
import torch

from pdgc_core import cli
from pdgc_core.rl.algos.registry import ALGORITHMS

# tiny settings per algorithm: updates from the first transitions on
TINY = {
    "ppo": ["--n-envs", "8", "--n-steps", "8", "--batch-size", "32", "--net-arch", "8"],
    "recurrent-ppo": ["--n-envs", "8", "--n-steps", "8", "--batch-size", "32", "--net-arch", "8"],
    "sac": ["--n-envs", "8", "--learning-starts", "16", "--batch-size", "16", "--net-arch", "8"],
}
TINY["td3"] = TINY["tqc"] = TINY["sac"] + ["--buffer-size", "1000"]
TINY["sac"] = TINY["sac"] + ["--buffer-size", "1000"]
TINY["recurrent-ppo"] += ["--lstm-hidden-size", "4"]
FLAGS = {
    "--randomise": ["--randomise", "0.12"],
    "--curriculum": ["--randomise", "0.12", "--curriculum"],
    "--stack": ["--stack", "3"],
    "--time-feature": ["--time-feature"],
    "--truncate": ["--truncate"],
    "--tensorboard": ["--tensorboard", "TB"],
    "--seeds": ["--seeds", "0,1"],
    "--resume": ["--resume"],
    "--converge": ["--converge"],
}
# the pairs refused (with the words the one line must hold); every other pair trains
REFUSED = {("recurrent-ppo", "--stack"): "keeps its own history"}


def _argv(algo, out, extra=()):
    argv = ["train", "model4", "--algo", algo, "--steps", "48", "--eval-episodes", "2"]
    return [*argv, "--eval-every", "100000", "--quiet", "--out", str(out), *TINY[algo], *extra]


def _train(tmp_path, capsys, algo, extra, name):
    out = tmp_path / name
    extra = [str(tmp_path / a) if a == "TB" else a for a in extra]
    code = cli.main(_argv(algo, out, extra))
    return code, capsys.readouterr().err, out


def _weights_and_meta(folder):
    meta = json.loads((folder / "agent.json").read_text())
    return (folder / "agent.pt").read_bytes(), meta


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """The plain run of each algorithm, to compare each flag's run with."""
    root = tmp_path_factory.mktemp("plain")
    found = {}
    for algo in ALGORITHMS:
        assert cli.main(_argv(algo, root / algo)) == 0
        found[algo] = _weights_and_meta(root / algo)
    return found


@pytest.fixture(autouse=True)
def one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.mark.parametrize("flag", list(FLAGS))
@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_each_training_flag_works_with_each_algorithm_or_is_refused_naming_the_pair(
    algo, flag, plain, tmp_path, capsys
):
    code, err, out = _train(tmp_path, capsys, algo, FLAGS[flag], "run")
    if (algo, flag) in REFUSED:
        assert code == 2 and err.count("\n") == 1, err
        assert f"--algo {algo}" in err and flag in err and REFUSED[(algo, flag)] in err, err
        return
    if flag == "--resume":  # a finished run resumes to itself: nothing left to train
        code, err, out = _train(tmp_path, capsys, algo, [], "run")
        assert code == 0, err
        before = _weights_and_meta(out)
        code, err, _ = _train(tmp_path, capsys, algo, FLAGS[flag], "run")
        assert code == 0, err
        assert _weights_and_meta(out) == before
        return
    assert code == 0, err
    if flag == "--seeds":
        for s in (0, 1):
            assert _weights_and_meta(out / f"seed{s}")[1]["seed"] == s
        return
    weights, meta = _weights_and_meta(out)
    base_weights, base_meta = plain[algo]
    if flag == "--tensorboard":
        assert any(p.name.startswith("events.") for p in (tmp_path / "TB").rglob("*")), "no TensorBoard log"
        return
    recorded = {
        "--randomise": ("randomise", {"sigma": 0.12, "ramp_steps": 0}),
        "--curriculum": ("randomise", {"sigma": 0.12, "ramp_steps": 24}),
        "--stack": ("stack", 3),
        "--time-feature": ("time_feature", True),
        "--truncate": ("truncate", True),
        "--converge": ("converged", False),  # one held-out score: too few to have plateaued
    }[flag]
    assert meta.get(recorded[0]) == recorded[1] and base_meta.get(recorded[0]) != recorded[1]
    if flag not in ("--curriculum", "--truncate", "--converge"):  # 48 steps: no late start, no end
        assert weights != base_weights, f"{flag} trained the same {algo} agent as the plain run"
