"""Saved PPO policies, GPs and checkpoints: crash at every file operation of a save, and one
schema check per field at load (each message names the file and what is wrong)."""

from __future__ import annotations

import ast
import hashlib
import io
import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from test_artifacts import crash_everywhere  # pytest puts tests/ on the path
from test_rl_agent_format import write_first_format

from pdgc_core.core.artifacts import MANIFEST, write_folder
from pdgc_core.core.models import make_model
from pdgc_core.rl import AgentPolicy, GPPolicy, get_preset
from pdgc_core.rl.algos.agent import ppo_layers, save_agent
from pdgc_core.rl.algos.models import build_model
from pdgc_core.rl.checkpoints import checkpoints, read_checkpoint, save_checkpoint
from pdgc_core.rl.train import TrainSettings, train

SPEC1 = make_model("model1")
POP = np.linspace(0.0, 1.2, 9)[:, None]


def actor_state(seed: int, n_in: int = 1, n_out: int = 1, width: int = 8) -> dict[str, torch.Tensor]:
    """Weights shaped like SB3's actor (two hidden layers) with random values."""
    g = torch.Generator().manual_seed(seed)
    shapes = {
        "mlp_extractor.policy_net.0.weight": (width, n_in),
        "mlp_extractor.policy_net.0.bias": (width,),
        "mlp_extractor.policy_net.2.weight": (width, width),
        "mlp_extractor.policy_net.2.bias": (width,),
        "action_net.weight": (n_out, width),
        "action_net.bias": (n_out,),
    }
    return {k: torch.randn(s, generator=g) for k, s in shapes.items()}


def torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


# --- crashes ------------------------------------------------------------------------------------
def test_crash_while_saving_a_policy_into_a_training_folder(tmp_path):
    out = tmp_path / "run"

    def save(seed):
        def do():
            out.mkdir(exist_ok=True)
            (out / "progress.csv").write_text("steps\n")
            save_agent(out, ppo_layers(actor_state(seed)), SPEC1, algo="ppo", seed=seed)

        return do

    def read():
        ppo = AgentPolicy.load(out)
        assert ppo.metadata["seed"] in (1, 2)
        return (ppo.metadata["seed"], ppo(POP).tobytes())

    old, new = (save(1)(), read())[1], None
    save(2)()
    new = read()
    assert old != new
    ops = crash_everywhere(lambda: out, save(1), save(2), read, old, new, may_refuse=False)
    assert ops >= 6


def test_crash_while_saving_a_gp(tmp_path):
    x = np.linspace(0, 1, 15)[:, None]
    gps = {v: GPPolicy.fit(SPEC1, x, v * x * (1 - x), restarts=0, version=v) for v in (1, 2)}
    dest = tmp_path / "gp"

    def read():
        gp = GPPolicy.load(dest)
        return (gp.metadata["version"], gp(POP).tobytes())

    expected = {}
    for v, gp in gps.items():
        gp.save(dest, scatter=None)
        expected[v] = read()
    assert expected[1] != expected[2]
    for fresh in (True, False):
        ops = crash_everywhere(
            lambda: dest, None if fresh else (lambda: gps[1].save(dest)), lambda: gps[2].save(dest), read,
            None if fresh else expected[1], expected[2], may_refuse=fresh,
        )  # fmt: skip
        assert ops >= 5


def test_crash_while_checkpointing_leaves_a_whole_newest_checkpoint(tmp_path):
    small = get_preset("default", n_envs=4, n_steps=16, batch_size=64, n_epochs=1)
    model = build_model("ppo", SPEC1, small, 0)
    out = tmp_path / "run"
    extra = {"best": 0.5, "best_steps": 64, "last_eval": 64}

    def save(steps):
        def do():
            model.num_timesteps = steps
            save_checkpoint(model, out, extra)

        return do

    def old_ones():
        save(64)()
        save(128)()

    def read():
        state = read_checkpoint(checkpoints(out)[-1])[0]
        return state["num_timesteps"]

    ops = crash_everywhere(lambda: out, old_ones, save(192), read, 128, 192, may_refuse=False)
    assert ops >= 6
    assert [p.name for p in checkpoints(out)] == ["ckpt_0000000128", "ckpt_0000000192"]


# --- schema checks: policy.json and policy.pt (the first PPO format), agent.json and agent.pt ----
def good_policy_files(**meta_changes):
    meta = {"format": "pdgc-ppo-1", "label": "PPO", "model": "model1"}
    meta["model_spec"] = {"model": "model1", "variant": None}
    meta["activation"] = "tanh"
    meta["obs_norm"] = {"mean": [0.1], "var": [0.01], "count": 5.0, "clip": 10.0, "epsilon": 1e-8}
    for key, value in meta_changes.items():
        if value is KeyError:
            meta.pop(key)
        else:
            meta[key] = value
    return meta


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"format": KeyError}, "not a pdgc-ppo-1 policy file"),
        ({"model_spec": KeyError, "model": KeyError}, "field 'model' is missing"),
        ({"model_spec": "model1"}, "field 'model_spec' should be an object"),
        ({"model_spec": {"variant": None}}, r"\(model_spec\): field 'model' is missing"),
        ({"model_spec": {"model": "model9"}}, "model_spec does not describe a model"),
        ({"activation": "sigmoid"}, "field 'activation' should be one of tanh, relu"),
        ({"obs_norm": {"mean": [0.1], "clip": 10.0, "epsilon": 1e-8}}, "field 'var' is missing"),
        ({"obs_norm": {"mean": ["a"], "var": [1.0], "clip": 10.0, "epsilon": 1e-8}}, "list of numbers"),
        ({"obs_norm": {"mean": [0.1, 0.2], "var": [1.0, 1.0], "clip": 10.0, "epsilon": 1e-8}}, "1 means"),
        ({"obs_norm": [1]}, "field 'obs_norm' should be an object"),
    ],
)
def test_policy_json_schema(tmp_path, changes, message):
    meta = good_policy_files(**changes)
    write_folder(tmp_path / "p", {"policy.pt": torch_bytes(actor_state(0)), "policy.json": json.dumps(meta)})
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(tmp_path / "p")
    assert "policy.json" in str(err.value) or "policy.pt" in str(err.value)


def _bad_weights():
    state = actor_state(0)
    shapes = dict(state)
    shapes["mlp_extractor.policy_net.2.weight"] = torch.zeros(8, 5)
    nan = dict(state)
    nan["action_net.bias"] = torch.tensor([float("nan")])
    wrong_head = dict(state)
    wrong_head["action_net.weight"] = torch.zeros(1, 3)
    return [
        ([1, 2, 3], "does not hold a state_dict"),
        ({"a": 1}, "does not hold a state_dict"),
        ({k: v for k, v in state.items() if k != "action_net.weight"}, "'action_net.weight' is missing"),
        (shapes, "policy_net.2 has inconsistent shapes"),
        (wrong_head, r"action_net has shape \(1, 3\)"),
        (nan, "NaN or infinite"),
        (actor_state(0, n_in=3, n_out=2), "maps 3 populations to 2 mortalities"),
    ]


@pytest.mark.parametrize(("state", "message"), _bad_weights())
def test_policy_weights_schema(tmp_path, state, message):
    files = {"policy.pt": torch_bytes(state), "policy.json": json.dumps(good_policy_files())}
    write_folder(tmp_path / "p", files)
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(tmp_path / "p")
    assert "policy.pt" in str(err.value)


def _agent_bad_weights():
    good = ppo_layers(actor_state(0))
    nan = {**good, "layer2.bias": torch.tensor([float("nan")])}
    gap = {**good, "layer1.weight": torch.zeros(8, 5)}
    return [
        ([1, 2, 3], "does not hold named tensors"),
        ({"a": 1}, "does not hold named tensors"),
        ({}, "hold no layers"),
        (nan, "NaN or infinite"),
        (gap, "layer1 takes 5 inputs, not the 8 of layer0"),
        (ppo_layers(actor_state(0, n_in=3, n_out=2)), "maps 3 populations to 2 mortalities"),
    ]


@pytest.mark.parametrize(("state", "message"), _agent_bad_weights())
def test_agent_weights_schema(tmp_path, state, message):
    save_agent(tmp_path / "a", ppo_layers(actor_state(0)), SPEC1, algo="ppo")
    meta = json.loads((tmp_path / "a" / "agent.json").read_text())
    data = torch_bytes(state)
    meta["weights_sha256"] = hashlib.sha256(data).hexdigest()
    write_folder(tmp_path / "p", {"agent.pt": data, "agent.json": json.dumps(meta)})
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(tmp_path / "p")
    assert "agent.pt" in str(err.value)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"algo": "a2c"}, "field 'algo' should be one of ppo, sac"),
        ({"format": "pdgc-ppo-1"}, "not a pdgc-agent-1 policy file"),
        ({"activation": "sigmoid"}, "field 'activation' should be one of tanh, relu"),
        ({"obs_norm": {"mean": [0.1], "clip": 10.0, "epsilon": 1e-8}}, "field 'var' is missing"),
        ({"weights_sha256": None}, "checksum differs"),
    ],
)
def test_agent_json_schema(tmp_path, changes, message):
    save_agent(tmp_path / "a", ppo_layers(actor_state(0)), SPEC1, algo="ppo")
    meta = {**json.loads((tmp_path / "a" / "agent.json").read_text()), **changes}
    files = {"agent.pt": (tmp_path / "a" / "agent.pt").read_bytes(), "agent.json": json.dumps(meta)}
    write_folder(tmp_path / "p", files)
    with pytest.raises(ValueError, match=message) as err:
        AgentPolicy.load(tmp_path / "p")
    assert "agent.json" in str(err.value) or "agent.pt" in str(err.value)


@pytest.mark.parametrize("first_format", [True, False])
def test_agent_files_changed_after_saving_are_refused(tmp_path, first_format):
    if first_format:
        write_first_format(tmp_path, actor_state(0), {"model": "model1", "seed": 0})
    else:
        save_agent(tmp_path, ppo_layers(actor_state(0)), SPEC1, algo="ppo", seed=0)
    name = "policy.json" if first_format else "agent.json"
    assert AgentPolicy.load(tmp_path).metadata["seed"] == 0
    meta = json.loads((tmp_path / name).read_text())
    meta["seed"] = 7
    (tmp_path / name).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=rf"{name.replace('.', '[.]')} was changed or damaged after saving"):
        AgentPolicy.load(tmp_path)
    (tmp_path / MANIFEST).unlink()  # the way out the message offers: load unchecked
    assert AgentPolicy.load(tmp_path).metadata["seed"] == 7


# --- schema checks: gp.json and gp.npz ----------------------------------------------------------
def gp_files(meta_changes=None, arrays=None, raw_npz=None):
    x = np.linspace(0, 1, 6)[:, None]
    good = {"inputs": x, "targets": 0.2 * x, "alphas": x.copy(), "y_mean": np.zeros(1), "y_std": np.ones(1)}
    good.update(arrays or {})
    good = {k: v for k, v in good.items() if v is not None}
    buf = io.BytesIO()
    np.savez(buf, **good)
    meta = {"format": "pdgc-gp-2", "model": "model1", "model_spec": {"model": "model1", "variant": None}}
    meta["thetas"] = [[0.0, -1.0, -5.0]]
    for key, value in (meta_changes or {}).items():
        if value is KeyError:
            meta.pop(key)
        else:
            meta[key] = value
    return {"gp.npz": raw_npz if raw_npz is not None else buf.getvalue(), "gp.json": json.dumps(meta)}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, None),
        ({"meta_changes": {"thetas": KeyError}}, r"gp\.json: field 'thetas' is missing"),
        ({"meta_changes": {"thetas": "x"}}, r"gp\.json: field 'thetas' should be a list"),
        ({"meta_changes": {"thetas": [[0.0, 1.0]]}}, r"gp\.json: field 'thetas' should hold 1 kernel"),
        ({"meta_changes": {"thetas": [[0.0, 1.0, "a"]]}}, "3 finite numbers"),
        ({"meta_changes": {"thetas": [[0.0, -1.0, -5.0]] * 2}}, "should hold 1 kernel"),
        ({"meta_changes": {"model_spec": KeyError, "model": KeyError}}, "field 'model' is missing"),
        ({"meta_changes": {"format": "pdgc-gp-9"}}, "not a pdgc-gp-1 or pdgc-gp-2"),
        ({"raw_npz": b"PK\x03\x04 truncated"}, r"cannot read .*gp\.npz"),
        ({"arrays": {"alphas": None}}, r"gp\.npz has no array 'alphas'"),
        ({"arrays": {"inputs": np.zeros((6, 3))}}, r"array 'inputs' has shape \(6, 3\), expected \(N, 1\)"),
        ({"arrays": {"targets": np.zeros((5, 1))}}, "targets has 5 rows, inputs 6"),
        ({"arrays": {"alphas": np.full((6, 1), np.nan)}}, "'alphas' must hold finite floats"),
        ({"arrays": {"y_std": np.ones(2)}}, r"'y_std' has shape \(2,\), expected \(1\)"),
        ({"arrays": {"inputs": np.array([["a"]] * 6)}}, "'inputs' must hold finite floats"),
    ],
)
def test_gp_files_schema(tmp_path, kwargs, message):
    write_folder(tmp_path / "gp", gp_files(**kwargs))
    if message is None:
        assert GPPolicy.load(tmp_path / "gp")(POP).shape == (9, 1)
        return
    with pytest.raises(ValueError, match=message):
        GPPolicy.load(tmp_path / "gp")


def test_truncated_npz_without_manifest_is_refused_by_name(tmp_path):
    files = gp_files()
    (tmp_path / "gp.json").write_text(files["gp.json"])
    (tmp_path / "gp.npz").write_bytes(files["gp.npz"][:100])
    with pytest.raises(ValueError, match=r"cannot read .*gp\.npz"):
        GPPolicy.load(tmp_path)


# --- schema checks: checkpoints -----------------------------------------------------------------
@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt")
    small = get_preset("default", n_envs=4, n_steps=16, batch_size=64, n_epochs=1)
    model = build_model("ppo", SPEC1, small, 0)
    model.num_timesteps = 64
    folder = save_checkpoint(model, out, {"best": 0.5, "best_steps": 64, "last_eval": 64})
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.name != MANIFEST}


def _damaged(checkpoint, tmp_path, name, content):
    files = dict(checkpoint)
    files[name] = content
    write_folder(tmp_path / "ckpt_0000000064", files)
    return tmp_path / "ckpt_0000000064"


@pytest.mark.parametrize(
    "field",
    ["num_timesteps", "n_updates", "numpy_pos", "numpy_has_gauss", "numpy_cached_gaussian", "vecenv"]
    + ["best", "best_steps", "last_eval"],
)
def test_checkpoint_state_fields(checkpoint, tmp_path, field):
    state = json.loads(checkpoint["state.json"])
    state.pop(field)
    ckpt = _damaged(checkpoint, tmp_path, "state.json", json.dumps(state).encode())
    with pytest.raises(
        ValueError, match=rf"state\.json: field '{field}' is missing.*delete .*ckpt_0000000064"
    ):
        read_checkpoint(ckpt)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("state.json", b"{not json", r"state\.json is not valid JSON"),
        ("state.json", b'{"num_timesteps": "many"}', "field 'num_timesteps' should be an integer"),
        ("rng.pt", b"junk", r"cannot read .*rng\.pt"),
        ("rng.pt", "torch:{'torch': 1}", r"rng\.pt does not hold the random states"),
        ("optimizer.pt", "torch:[1, 2]", r"optimizer\.pt does not hold an optimizer state_dict"),
        ("policy.pt", "torch:{'a': 1}", r"policy\.pt does not hold a state_dict"),
    ],
)
def test_damaged_checkpoint_files(checkpoint, tmp_path, name, content, message):
    if isinstance(content, str):
        content = torch_bytes(ast.literal_eval(content.removeprefix("torch:")))
    ckpt = _damaged(checkpoint, tmp_path, name, content)
    with pytest.raises(ValueError, match=message):
        read_checkpoint(ckpt)


def test_state_json_vecenv_fields(checkpoint, tmp_path):
    state = json.loads(checkpoint["state.json"])
    state["vecenv"].pop("base_seed")
    ckpt = _damaged(checkpoint, tmp_path, "state.json", json.dumps(state).encode())
    with pytest.raises(ValueError, match=r"\(vecenv\): field 'base_seed' is missing"):
        read_checkpoint(ckpt)


def test_resume_from_a_checkpoint_changed_after_saving_is_refused(tmp_path):
    small = get_preset("default", n_envs=16, n_steps=64, batch_size=256, n_epochs=1)
    out = tmp_path / "run"
    train("model1", TrainSettings(1024, 0, small, eval_every=1024, eval_episodes=5), out)
    (ckpt,) = checkpoints(out)
    (ckpt / "rng.pt").write_bytes(b"changed")
    with pytest.raises(ValueError, match=r"rng\.pt was changed or damaged.*delete"):
        train("model1", TrainSettings(2048, 0, small, eval_every=1024, eval_episodes=5), out, resume=True)
