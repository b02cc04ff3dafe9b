"""Several DRL algorithms: each trains a few hundred steps on the batched VecEnv,
its saved folder loads without unpickling and scores exactly as the live SB3 model."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")
import torch

from pdgc_core import cli
from pdgc_core.core.models import make_model
from pdgc_core.rl.algos.agent import load_agent
from pdgc_core.rl.algos.models import LivePolicy
from pdgc_core.rl.algos.registry import ALGORITHMS, algorithm_preset
from pdgc_core.rl.train import TrainSettings, evaluate_held_out, train
from pdgc_core.strategies.policies import parse_policy

# tiny settings: a few hundred steps, small nets, updates from the first transitions on
TINY = {
    "ppo": {"n_envs": 8, "n_steps": 16, "batch_size": 64, "net_arch": (16, 16)},
    "recurrent-ppo": {"n_envs": 8, "n_steps": 16, "batch_size": 64, "net_arch": (16,), "lstm_hidden_size": 8},
    "sac": {"n_envs": 8, "learning_starts": 64, "batch_size": 32, "net_arch": (16, 16), "buffer_size": 2000},
}
TINY["td3"] = TINY["tqc"] = TINY["sac"]


@pytest.fixture
def one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)  # training evaluates on one thread: the same sums here
    yield
    torch.set_num_threads(old)


@pytest.mark.parametrize("algo", list(ALGORITHMS))
def test_each_algorithm_trains_and_its_saved_agent_scores_as_the_live_model(algo, tmp_path, one_thread):
    spec = make_model("model3")
    preset = algorithm_preset(algo, "default", **TINY[algo])
    # one held-out score, at the end: the saved agent is the live model's final actor
    result = train(
        spec, TrainSettings(300, 0, preset, algo=algo, eval_every=10_000, eval_episodes=4), tmp_path / "a"
    )
    assert result.steps >= 300 and result.best_steps == result.steps
    meta = json.loads((tmp_path / "a" / "agent.json").read_text())  # one format for every algorithm
    assert meta.get("algo", "ppo") == algo and meta["hyperparameters"] == preset.to_dict()
    assert meta["eval_stream"] == 2
    loaded = load_agent(tmp_path / "a")
    live = LivePolicy(algo, result.model, spec)
    rng = np.random.default_rng(0)
    pops = rng.uniform(0.0, 2.0, size=(3, 50, 3))
    for t, pop in enumerate(pops):  # three steps of 50 episodes: a recurrent state is carried
        np.testing.assert_array_equal(loaded(pop, np.full(50, t)), live(pop, np.full(50, t)))
    scores = [evaluate_held_out(spec, p, 0, 4)["eval_mean_reward"] for p in (loaded, live)]
    assert scores[0] == scores[1] == result.best_eval_reward
    # the policy-spec form for any algorithm
    policy = parse_policy(f"agent:{tmp_path / 'a'}", spec)
    np.testing.assert_array_equal(policy(pops[0], np.zeros(50)), loaded(pops[0], np.zeros(50)))


def test_the_recurrent_agent_carries_its_state_within_an_episode_and_resets_it_at_t0(tmp_path, one_thread):
    spec = make_model("model3")
    preset = algorithm_preset("recurrent-ppo", "default", **TINY["recurrent-ppo"])
    train(
        spec,
        TrainSettings(200, 0, preset, algo="recurrent-ppo", eval_every=10_000, eval_episodes=2),
        tmp_path / "r",
    )
    policy = load_agent(tmp_path / "r")
    pop = np.random.default_rng(1).uniform(0.2, 1.5, size=(20, 3))
    first = policy(pop, np.zeros(20))
    later = policy(pop, np.ones(20))  # the same states one step later, after a remembered step
    again = policy(pop, np.zeros(20))  # a new episode: the state starts from zero again
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, later)
    np.testing.assert_array_equal(policy(pop), first)  # no t (the GP's grid): first steps


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    return code, *capsys.readouterr()


def test_pdgc_train_algo_agent_spec_and_smooth(tmp_path, capsys):
    out = tmp_path / "td3"
    flags = ["--n-envs", 8, "--learning-starts", 64, "--batch-size", 32, "--net-arch", "16,16"]
    code, text, err = run(
        capsys, "train", "model1", "--algo", "td3", "--steps", 200, "--out", out, "--quiet",
        "--eval-episodes", 3, *flags,
    )  # fmt: skip
    assert code == 0, err
    assert "twin delayed DDPG" in text and (out / "agent.pt").is_file()
    code, text, err = run(capsys, "evaluate", "model1", "--policy", f"agent:{out}", "--episodes", 3)
    assert code == 0, err
    code, text, err = run(capsys, "smooth", "model1", "--ppo", out, "--out", tmp_path / "gp", "--episodes", 3)
    assert code == 0, err
    assert (tmp_path / "gp" / "gp.json").is_file()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--algo", "sac", "--n-steps", "8"], "--algo sac takes no --n-steps"),
        (["--buffer-size", "8"], "--algo ppo takes no --buffer-size"),
        (["--algo", "sac", "--preset", "paper"], "unknown sac preset 'paper'"),
    ],
)
def test_pdgc_train_refuses_another_algorithms_settings_in_one_line(argv, words, tmp_path, capsys):
    code, _, err = run(capsys, "train", "model1", "--steps", 100, "--out", tmp_path / "x", *argv)
    assert code == 2 and err.count("\n") == 1 and words in err, err


def test_the_bench_reports_each_algorithms_training_rate_on_both_vecenvs():
    from pdgc_core.rl.throughput import algorithm_throughput
    from pdgc_core.study.speed import _algorithm_lines

    rates = algorithm_throughput("model1", steps=64, n_envs=4, algos=("sac", "recurrent-ppo"))
    for algo in ("sac", "recurrent-ppo"):
        r = rates[algo]
        assert r["vecenv_steps_per_s"] > 0 and r["dummyvecenv_steps_per_s"] > 0 and r["n_envs"] == 4
    text = "\n".join(_algorithm_lines(rates))
    assert "VecEnv" in text and "DummyVecEnv" in text and "recurrent-ppo" in text


def test_agent_spec_reads_a_ppo_folder_too_and_refuses_a_damaged_agent(tmp_path, capsys, one_thread):
    from pdgc_core.rl.presets import get_preset

    spec = make_model("model3")
    train(
        spec,
        TrainSettings(128, 0, get_preset("default", n_envs=8, n_steps=16), eval_episodes=2),
        tmp_path / "ppo",
    )
    pop = np.random.default_rng(2).uniform(0.0, 2.0, size=(10, 3))
    as_agent = parse_policy(f"agent:{tmp_path / 'ppo'}", spec)
    np.testing.assert_array_equal(as_agent(pop), parse_policy(f"ppo:{tmp_path / 'ppo'}", spec)(pop))
    preset = algorithm_preset("td3", "default", **TINY["td3"])
    train(spec, TrainSettings(64, 0, preset, algo="td3", eval_episodes=2), tmp_path / "td3")
    weights = tmp_path / "td3" / "agent.pt"
    weights.write_bytes(weights.read_bytes()[:-8] + b"\0" * 8)
    capsys.readouterr()  # what training wrote (SB3's warnings) is not the command's
    code, _, err = run(capsys, "evaluate", "model3", "--policy", f"agent:{tmp_path / 'td3'}", "--episodes", 2)
    assert code == 2 and err.startswith("pdgc: error:") and err.count("\n") == 1
    assert "agent.pt" in err
