"""One saved agent: PPO trains into the one folder format, and a PPO folder of the first
format (SB3's names in ``policy.pt``, ``policy.json``) loads into the same actor class; both
act as the live SB3 model's ``predict(deterministic=True)``."""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch

from pdgc_core.core.artifacts import write_folder
from pdgc_core.core.models import make_model
from pdgc_core.rl import TrainSettings, get_preset, train
from pdgc_core.rl.algos.agent import AgentPolicy, load_agent
from pdgc_core.rl.algos.models import LivePolicy
from pdgc_core.rl.checkpoints import obs_norm
from pdgc_core.strategies.policies import parse_policy
from pdgc_core.utils.files import sha256_bytes

ONE_ROLLOUT = get_preset("default", n_envs=8, n_steps=32, batch_size=64, n_epochs=2)  # 256 steps


def torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def write_first_format(folder: Path, state: dict, meta: dict) -> Path:
    """A PPO folder as the first format wrote it: SB3's actor-critic ``state_dict`` in
    ``policy.pt``, ``policy.json`` with its checksum (the top-level activation always tanh)."""
    data = torch_bytes({k: v.detach().clone() for k, v in state.items()})
    meta = {"format": "pdgc-ppo-1", "label": "PPO", "activation": "tanh", **meta}
    meta["weights_sha256"] = sha256_bytes(data)
    return write_folder(folder, {"policy.pt": data, "policy.json": json.dumps(meta)})


def _tiny_run(out: Path, **preset_changes):
    """One rollout and one held-out score at its end: the kept agent is the final model's."""
    preset = replace(ONE_ROLLOUT, **preset_changes)
    result = train("model3", TrainSettings(256, 0, preset, eval_every=10_000, eval_episodes=4), out)
    assert result.best_steps == result.steps
    return result


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    old = torch.get_num_threads()
    torch.set_num_threads(1)  # training scores on one thread: the same sums here
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="module")
def run(tmp_path_factory, one_thread):
    return _tiny_run(tmp_path_factory.mktemp("ppo") / "run")


BATCH = np.random.default_rng(3).uniform(0.0, 2.0, size=(64, 3))


def test_a_trained_ppo_folder_has_the_one_format(run):
    out = run.out_dir
    assert {p.name for p in out.iterdir()} >= {"agent.pt", "agent.json", "manifest.json"}
    assert not (out / "policy.json").exists() and not (out / "policy.pt").exists()
    meta = json.loads((out / "agent.json").read_text())
    assert meta["format"] == "pdgc-agent-1" and meta["algo"] == "ppo" and meta["label"] == "PPO"
    names = set(torch.load(out / "agent.pt", weights_only=True))
    assert names == {f"layer{i}.{p}" for i in range(3) for p in ("weight", "bias")}  # the actor only


def test_a_trained_ppo_folder_acts_as_the_live_model(run):
    policy = load_agent(run.out_dir)
    assert type(policy) is AgentPolicy and policy.label == "PPO"
    np.testing.assert_array_equal(policy(BATCH), LivePolicy("ppo", run.model, run.spec)(BATCH))
    kind = parse_policy(f"ppo:{run.out_dir}", "model3")
    np.testing.assert_array_equal(kind(BATCH), policy(BATCH))


def test_a_first_format_folder_loads_into_the_one_class_and_acts_as_the_live_model(run, tmp_path):
    meta = json.loads((run.out_dir / "agent.json").read_text())
    meta = {k: v for k, v in meta.items() if k not in ("format", "algo", "label", "weights_sha256")}
    meta["obs_norm"] = obs_norm(run.model)  # with its count, as the first format saved it
    old = write_first_format(tmp_path / "old", run.model.policy.state_dict(), meta)
    policy = load_agent(old)
    assert type(policy) is AgentPolicy and policy.algo == "ppo" and policy.label == "PPO"
    np.testing.assert_array_equal(policy(BATCH), LivePolicy("ppo", run.model, run.spec)(BATCH))
    np.testing.assert_array_equal(parse_policy(f"ppo:{old}", "model3")(BATCH), policy(BATCH))


def test_a_relu_ppo_agent_is_saved_with_its_activation(tmp_path):
    """The first format wrote ``activation: tanh`` whatever the preset said, so a PPO agent
    trained with ReLU hidden layers was read (and scored while training) with tanh."""
    result = _tiny_run(tmp_path / "relu", activation="relu")
    policy = load_agent(result.out_dir)
    assert policy.metadata["activation"] == "relu"
    np.testing.assert_array_equal(policy(BATCH), LivePolicy("ppo", result.model, result.spec)(BATCH))


def test_a_ppo_policy_kind_refuses_another_algorithms_agent(run, tmp_path):
    meta = json.loads((run.out_dir / "agent.json").read_text())
    weights = torch.load(run.out_dir / "agent.pt", weights_only=True)
    from pdgc_core.rl.algos.agent import save_agent

    meta = {k: v for k, v in meta.items() if k not in ("format", "label", "weights_sha256", "model")}
    save_agent(tmp_path / "td3", weights, make_model("model3"), **{**meta, "algo": "td3"})
    assert parse_policy(f"agent:{tmp_path / 'td3'}", "model3").label == "TD3"
    with pytest.raises(ValueError, match="TD3 agent, not PPO: use --policy agent:"):
        parse_policy(f"ppo:{tmp_path / 'td3'}", "model3")


@pytest.mark.parametrize(
    ("time_feature", "stack", "label"),
    [(False, 1, "PPO"), (True, 1, "PPO (time-aware)"), (False, 3, "PPO (last 3 observations)")],
)
def test_labels_are_the_tables_names(time_feature, stack, label):
    spec = make_model("model1")
    n_in = (1 + int(time_feature)) * stack
    weights = {"layer0.weight": torch.zeros(4, n_in), "layer0.bias": torch.zeros(4)}
    weights.update({"layer1.weight": torch.zeros(1, 4), "layer1.bias": torch.zeros(1)})
    meta = {"algo": "ppo", "time_feature": time_feature, "stack": stack}
    assert AgentPolicy(weights, spec, meta).label == label
