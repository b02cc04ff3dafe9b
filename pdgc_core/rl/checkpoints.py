"""The full training state of any algorithm as one all-or-nothing folder, for an exact resume.

``checkpoints/ckpt_<steps>/`` holds, as torch tensors and JSON (no pickles):

* ``policy.pt``: every network of the SB3 policy (for SAC, TD3 and TQC the critics and
  target networks too); ``optimizer.pt``: PPO's optimizer state, or for the off-policy
  algorithms one state per optimizer (``actor``, ``critic``, ``ent_coef``);
* ``rng.pt``: the random states of torch and numpy (SB3 shuffles and samples with numpy's
  global generator); ``state.json``: counters, the VecEnv's seed sequences, the normalisers,
  the run's identity and best score;
* ``episodes.pt``: the episodes in flight (populations, noise, generator states, SB3's last
  observation; RecurrentPPO's LSTM states);
* ``replay.pt`` (SAC, TD3, TQC): the replay buffer, its position, and SAC's entropy weight.

A resumed run continues as the uninterrupted one would have (same kept agent, same curve).
What defines a run (:func:`run_identity`: model, seed, algorithm, preset ...) is recorded in
each checkpoint and compared on resume (:func:`check_same_run`).
"""

from __future__ import annotations

import io
import json
import shutil
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecNormalize

from pdgc_core.core.artifacts import read_json, read_manifest, require, write_folder
from pdgc_core.core.clock import clock_setting
from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.algos.agent import check_ppo_state_dict
from pdgc_core.rl.presets import complete_hyperparameters
from pdgc_core.rl.randomise import Randomisation
from pdgc_core.rl.vecenv import FisheryVecEnv

__all__ = ["EPISODES_FILE", "checkpoints", "fisher_env", "load_checkpoint", "obs_norm", "read_checkpoint"]
__all__ += ["IDENTITY", "ResumeError", "check_same_run", "run_identity", "save_checkpoint"]

CKPT_FILES = ("policy.pt", "optimizer.pt", "rng.pt", "state.json")
# the episodes in flight; checkpoints written before it existed resume with fresh episodes
EPISODES_FILE = "episodes.pt"
REPLAY_FILE = "replay.pt"
EPISODE_ARRAYS = ("last_obs", "last_episode_starts", "pop", "t", "noise", "block_start", "returns", "lengths")
NORM_ARRAYS = ("norm_returns", "norm_old_obs", "norm_old_reward")  # VecNormalize's own
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
LSTM_KEYS = ("lstm_pi_h", "lstm_pi_c", "lstm_vf_h", "lstm_vf_c")
STATE_FIELDS: dict[str, Any] = {
    "num_timesteps": int,
    "n_updates": int,
    "numpy_pos": int,
    "numpy_has_gauss": int,
    "numpy_cached_gaussian": float,
    "vecenv": dict,
    "best": float,
    "best_steps": int,
    "last_eval": int,
}


def checkpoints(out: Path) -> list[Path]:
    """The checkpoints of run folder ``out``, oldest first."""
    folder = out / "checkpoints"
    return sorted(folder.glob("ckpt_*")) if folder.is_dir() else []


def fisher_env(model: Any) -> FisheryVecEnv:
    """The :class:`FisheryVecEnv` under any wrappers of ``model``'s env."""
    env = model.get_env()
    while not isinstance(env, FisheryVecEnv):
        env = env.venv
    return env


def obs_norm(model: Any) -> dict[str, Any] | None:
    """The observation standardisation the agent sees (None without ``normalize_obs``)."""
    env = model.get_env()
    if not isinstance(env, VecNormalize) or not env.norm_obs:
        return None
    rms = env.obs_rms
    return {
        "mean": rms.mean.tolist(),
        "var": rms.var.tolist(),
        "count": float(rms.count),
        "clip": float(env.clip_obs),
        "epsilon": float(env.epsilon),
    }


def _optimizers(model: Any) -> dict[str, Any]:
    """Every optimizer of an off-policy model by name (PPO's one is saved by itself)."""
    found = {"actor": model.actor.optimizer, "critic": model.critic.optimizer}
    if getattr(model, "ent_coef_optimizer", None) is not None:
        found["ent_coef"] = model.ent_coef_optimizer
    return found


def _on_policy(model: Any) -> bool:
    return not hasattr(model, "replay_buffer")


def _tensor_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _tensors(arrays: dict[str, Any]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.array(v, copy=True)) for k, v in arrays.items()}


def _episode_state(model: Any) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """What SB3 and the envs hold between rollouts: JSON and tensors (see ``_set_episode_state``)."""
    fisher, env = fisher_env(model), model.get_env()
    episodes, arrays = fisher.get_episodes()
    arrays.update(last_obs=model._last_obs, last_episode_starts=model._last_episode_starts)
    if getattr(model, "_last_original_obs", None) is not None:
        arrays["last_original_obs"] = model._last_original_obs
    if isinstance(env, VecNormalize):
        arrays.update(norm_returns=env.returns, norm_old_obs=env.old_obs, norm_old_reward=env.old_reward)
    tensors = _tensors(arrays)
    lstm = getattr(model, "_last_lstm_states", None)
    if lstm is not None:
        for key, t in zip(LSTM_KEYS, (*lstm.pi, *lstm.vf), strict=True):
            tensors[key] = t.detach().clone()
    episodes["ep_info"] = list(model.ep_info_buffer or [])
    episodes["episode_num"] = int(getattr(model, "_episode_num", 0))
    return episodes, tensors


def _set_episode_state(model: Any, episodes: dict[str, Any], tensors: dict[str, torch.Tensor]) -> None:
    arrays = {k: v.numpy() for k, v in tensors.items() if not k.startswith("lstm_")}
    fisher_env(model).set_episodes(episodes, arrays)
    env = model.get_env()
    if isinstance(env, VecNormalize):
        if not set(NORM_ARRAYS) <= set(arrays):
            raise ValueError("it holds no state of the observation and reward normaliser")
        env.returns, env.old_obs = arrays["norm_returns"], arrays["norm_old_obs"]
        env.old_reward = arrays["norm_old_reward"]
    if arrays["last_obs"].shape != (env.num_envs, *env.observation_space.shape):
        raise ValueError(f"saved observations have shape {list(arrays['last_obs'].shape)}")
    # with _last_obs set, learn() continues the episodes instead of resetting the envs
    model._last_obs = arrays["last_obs"]
    model._last_episode_starts = arrays["last_episode_starts"]
    if "last_original_obs" in arrays:
        model._last_original_obs = arrays["last_original_obs"]
    if getattr(model, "_last_lstm_states", None) is not None:
        from sb3_contrib.common.recurrent.type_aliases import RNNStates

        pi_h, pi_c, vf_h, vf_c = (tensors[k] for k in LSTM_KEYS)
        model._last_lstm_states = RNNStates((pi_h, pi_c), (vf_h, vf_c))
    model._episode_num = int(episodes.get("episode_num", 0))
    model.ep_info_buffer = deque(episodes["ep_info"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)


def _learner_files(model: Any) -> dict[str, bytes]:
    """``optimizer.pt`` and, off-policy, ``replay.pt`` (the replay buffer, SAC's entropy weight)."""
    if _on_policy(model):
        return {"optimizer.pt": _tensor_bytes(model.policy.optimizer.state_dict())}
    optim = {name: opt.state_dict() for name, opt in _optimizers(model).items()}
    buf = model.replay_buffer
    replay = _tensors({k: getattr(buf, k) for k in BUFFER_ARRAYS if hasattr(buf, k)})
    replay["pos_full"] = torch.tensor([int(buf.pos), int(buf.full)])
    if getattr(model, "log_ent_coef", None) is not None:
        replay["log_ent_coef"] = model.log_ent_coef.detach().clone()
    return {"optimizer.pt": _tensor_bytes(optim), REPLAY_FILE: _tensor_bytes(replay)}


def save_checkpoint(model: Any, out: Path, extra: dict[str, Any], keep: int = 2) -> Path:
    """Write the full training state as one all-or-nothing folder ``ckpt_<steps>``."""
    folder = out / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"ckpt_{model.num_timesteps:010d}"
    np_state = np.random.get_state()  # noqa: NPY002
    rng = {"torch": torch.get_rng_state(), "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64))}
    env = model.get_env()
    state = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "numpy_pos": int(np_state[2]),
        "numpy_has_gauss": int(np_state[3]),
        "numpy_cached_gaussian": float(np_state[4]),
        "vecenv": fisher_env(model).get_state(),
        **extra,
    }
    if isinstance(env, VecNormalize):
        rms = env.ret_rms
        state["ret_rms"] = {"mean": float(rms.mean), "var": float(rms.var), "count": float(rms.count)}
        state["obs_rms"] = obs_norm(model)
    files = {"policy.pt": _tensor_bytes(model.policy.state_dict()), "rng.pt": _tensor_bytes(rng)}
    files.update(_learner_files(model))
    if model._last_obs is not None:  # episodes in flight: always once learn() has begun
        state["episodes"], episode_arrays = _episode_state(model)
        files[EPISODES_FILE] = _tensor_bytes(episode_arrays)
    files["state.json"] = json.dumps(state, indent=2)
    write_folder(final, files)
    for old in checkpoints(out)[:-keep]:
        # renamed first, so that a stop while deleting leaves no half checkpoint under ckpt_*
        trash = old.with_name(f".{old.name}.old")
        old.rename(trash)
        shutil.rmtree(trash, ignore_errors=True)
    for trash in folder.glob(".ckpt_*.old"):
        shutil.rmtree(trash, ignore_errors=True)
    return final


def _check_state(state: dict[str, Any], ckpt: Path, has_episodes: bool) -> None:
    where = ckpt / "state.json"
    require(state, STATE_FIELDS, where)
    require(state["vecenv"], {"base_seed": int, "episodes_started": list}, f"{where} (vecenv)")
    for key in ("ret_rms", "obs_rms"):
        if state.get(key) is not None:
            fields = {"mean": (float, list), "var": (float, list), "count": float}
            require(state[key], fields, f"{where} ({key})")
    if has_episodes:
        require(state, {"episodes": dict}, where)
        fields = {"rngs": list, "current_seeds": list, "ep_info": list}
        require(state["episodes"], fields, f"{where} (episodes)")
        for info in state["episodes"]["ep_info"]:
            require(info, {"r": float, "l": int}, f"{where} (episodes: ep_info)")


def _torch_files(ckpt: Path, paths: dict[str, Path]) -> dict[str, Any]:
    loaded = {}
    for name in ("policy.pt", "optimizer.pt", "rng.pt", EPISODES_FILE, REPLAY_FILE):
        if name in paths:
            try:
                loaded[name] = torch.load(paths[name], map_location="cpu", weights_only=True)
            except Exception as err:  # torch raises several types for foreign or broken files
                raise ValueError(f"cannot read {ckpt / name}: {' '.join(str(err).split())[:200]}") from None
    return loaded


def _check_tensors(loaded: dict[str, Any], ckpt: Path, on_policy: bool) -> None:
    rng = loaded["rng.pt"]
    if not (
        isinstance(rng, dict)
        and isinstance(rng.get("torch"), torch.Tensor)
        and rng["torch"].dtype == torch.uint8
        and isinstance(rng.get("numpy_keys"), torch.Tensor)
        and tuple(rng["numpy_keys"].shape) == (624,)
    ):
        raise ValueError(f"{ckpt / 'rng.pt'} does not hold the random states (torch, numpy_keys[624])")
    optim = loaded["optimizer.pt"]
    states = [optim] if on_policy else list(optim.values()) if isinstance(optim, dict) else [None]
    if not states or not all(isinstance(s, dict) and "state" in s for s in states):
        raise ValueError(f"{ckpt / 'optimizer.pt'} does not hold an optimizer state_dict")
    if on_policy:
        check_ppo_state_dict(loaded["policy.pt"], ckpt / "policy.pt")
    elif not isinstance(loaded["policy.pt"], dict) or not all(
        isinstance(v, torch.Tensor) for v in loaded["policy.pt"].values()
    ):
        raise ValueError(f"{ckpt / 'policy.pt'} does not hold a state_dict (names -> tensors)")
    episodes = loaded.get(EPISODES_FILE)
    if episodes is not None and not (
        isinstance(episodes, dict)
        and set(EPISODE_ARRAYS) <= set(episodes)
        and all(isinstance(v, torch.Tensor) for v in episodes.values())
    ):
        wanted = ", ".join(EPISODE_ARRAYS)
        raise ValueError(f"{ckpt / EPISODES_FILE} does not hold the episodes in flight ({wanted})")
    replay = loaded.get(REPLAY_FILE)
    if not on_policy and not (isinstance(replay, dict) and {"actions", "rewards", "pos_full"} <= set(replay)):
        raise ValueError(f"{ckpt / REPLAY_FILE} does not hold the replay buffer")


def read_checkpoint(ckpt: Path, on_policy: bool = True) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read and check every file of a checkpoint (its JSON state and its tensor files by
    name); a damaged one is refused by name."""
    hint = f"; delete {ckpt} to resume from the checkpoint before it"
    optional = (EPISODES_FILE,) if on_policy else (EPISODES_FILE, REPLAY_FILE)
    try:
        paths = read_manifest(ckpt, CKPT_FILES, optional=optional)
        state = read_json(paths["state.json"])
        _check_state(state, ckpt, EPISODES_FILE in paths)
        loaded = _torch_files(ckpt, paths)
        _check_tensors(loaded, ckpt, on_policy)
    except (OSError, ValueError) as err:
        raise ValueError(f"cannot resume from checkpoint: {err}{hint}") from None
    return state, loaded


def _load_learner(model: Any, loaded: dict[str, Any]) -> None:
    model.policy.load_state_dict(loaded["policy.pt"])
    if _on_policy(model):
        model.policy.optimizer.load_state_dict(loaded["optimizer.pt"])
        return
    optimizers = _optimizers(model)
    if set(optimizers) != set(loaded["optimizer.pt"]):
        raise ValueError(
            f"it holds the optimizers {sorted(loaded['optimizer.pt'])}, not {sorted(optimizers)}"
        )
    for name, opt in optimizers.items():
        opt.load_state_dict(loaded["optimizer.pt"][name])
    replay, buf = loaded[REPLAY_FILE], model.replay_buffer
    for key in BUFFER_ARRAYS:
        if hasattr(buf, key):
            array = replay[key].numpy()
            if array.shape != getattr(buf, key).shape:
                raise ValueError(f"its replay buffer's {key} have shape {list(array.shape)}")
            setattr(buf, key, array.copy())
    buf.pos, buf.full = int(replay["pos_full"][0]), bool(replay["pos_full"][1])
    if "log_ent_coef" in replay and getattr(model, "log_ent_coef", None) is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(replay["log_ent_coef"])


def load_checkpoint(model: Any, ckpt: Path) -> dict[str, Any]:
    """Continue ``model`` from checkpoint ``ckpt``; returns its JSON state."""
    state, loaded = read_checkpoint(ckpt, _on_policy(model))
    try:
        _load_learner(model, loaded)
        fisher_env(model).set_state(state["vecenv"])
        torch.set_rng_state(loaded["rng.pt"]["torch"])
        if EPISODES_FILE in loaded:
            _set_episode_state(model, state["episodes"], loaded[EPISODES_FILE])
    except (RuntimeError, ValueError, KeyError, TypeError) as err:
        raise ValueError(
            f"checkpoint {ckpt} does not fit this run: {' '.join(str(err).split())[:200]}"
        ) from None
    model.num_timesteps = int(state["num_timesteps"])
    model._n_updates = int(state["n_updates"])
    keys = loaded["rng.pt"]["numpy_keys"].numpy().astype(np.uint32)
    np.random.set_state(  # noqa: NPY002
        ("MT19937", keys, state["numpy_pos"], state["numpy_has_gauss"], state["numpy_cached_gaussian"])
    )
    env = model.get_env()
    if isinstance(env, VecNormalize) and "ret_rms" in state:
        env.ret_rms.mean = np.float64(state["ret_rms"]["mean"])
        env.ret_rms.var = np.float64(state["ret_rms"]["var"])
        env.ret_rms.count = state["ret_rms"]["count"]
        if state.get("obs_rms"):
            env.obs_rms.mean = np.asarray(state["obs_rms"]["mean"], dtype=float)
            env.obs_rms.var = np.asarray(state["obs_rms"]["var"], dtype=float)
            env.obs_rms.count = state["obs_rms"]["count"]
    return state


# -- the run's identity ------------------------------------------------------------------------
class ResumeError(ValueError):
    """A training folder that cannot be (re)used as asked; ``cli`` is the same message in
    the command line's words (``--resume`` instead of ``resume=True``)."""

    def __init__(self, message: str, cli: str | None = None) -> None:
        super().__init__(message)
        self.cli = cli or message


# what must stay the same for a resumed run to be one training: field -> words for messages
IDENTITY = {
    "model_spec": "model",
    "seed": "seed",
    "preset": "preset",
    "hyperparameters": "preset hyperparameters",
    "truncate": "truncation",
    "eval_episodes": "held-out episodes",
    "time_feature": "time feature",
    "stack": "stacked observations",
    "randomise": "randomisation",
    "algo": "algorithm",
}


def run_identity(
    spec: ModelSpec,
    cfg: Any,
    seed: int,
    truncate: bool,
    eval_episodes: int,
    time_feature: bool | str = False,
    stack: int = 1,
    randomise: Randomisation | None = None,
    algo: str = "ppo",
) -> dict[str, Any]:
    """The settings that define a training run, as JSON values (compared on resume); a run
    across models records its ``randomise``, a run of another algorithm than PPO its ``algo``."""
    ident = {
        "model_spec": spec.to_dict(),
        "seed": int(seed),
        "preset": cfg.name,
        "hyperparameters": cfg.to_dict(),
        "truncate": bool(truncate),
        "eval_episodes": int(eval_episodes),
        "time_feature": clock_setting(time_feature),
    }
    if stack > 1:  # recorded only when used: earlier runs' identities stay as they were
        ident["stack"] = int(stack)
    if randomise is not None:
        ident["randomise"] = randomise.to_dict()
    if algo != "ppo":
        ident["algo"] = algo
    return json.loads(json.dumps(ident))


def _recorded_identity(out: Path, ckpt: Path, meta_name: str) -> dict[str, Any]:
    """The run's settings from its newest checkpoint, else from its saved agent's metadata."""
    state = ckpt / "state.json"
    if state.is_file():
        try:
            run = json.loads(state.read_text()).get("run")
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            run = None  # reported when the checkpoint is read
        if isinstance(run, dict):
            return run
    meta = out / meta_name
    if meta.is_file():
        try:
            data = json.loads(meta.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise ValueError(f"cannot resume: {meta} is not valid JSON") from None
        if isinstance(data, dict):
            found = {k: data[k] for k in IDENTITY if k in data}
            if "model_spec" not in found and "model" in data:
                found["model_spec"] = {"model": data["model"], "variant": None}
            return found
    return {}


def _describe(field: str, value: Any) -> str:
    if field == "model_spec" and isinstance(value, dict):
        extra = {k: v for k, v in value.items() if k not in ("model", "variant")}
        text = str(value.get("model"))
        text += f" variant {value['variant']}" if value.get("variant") else ""
        return text + (" " + ", ".join(f"{k}={v}" for k, v in extra.items()) if extra else "")
    if field == "hyperparameters" and isinstance(value, dict):
        return "{...}"
    return json.dumps(value)


def check_same_run(out: Path, ckpt: Path, identity: dict[str, Any], meta_name: str) -> None:
    """Refuse to resume when any setting that defines the run differs from the recorded one."""
    recorded = _recorded_identity(out, ckpt, meta_name)
    if not recorded:
        raise ValueError(f"cannot resume {out}: it records neither its model nor its seed")
    diffs = []
    for key, words in IDENTITY.items():
        if key not in recorded and key not in identity:
            continue
        ppo = identity.get("algo", "ppo") == "ppo"
        if key == "hyperparameters" and ppo and complete_hyperparameters(recorded[key]) == identity[key]:
            continue  # the same, apart from fields added since (at their defaults)
        if recorded.get(key) != identity.get(key):
            if key == "hyperparameters":
                old, new = recorded[key], identity[key]
                keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
                diffs.append(f"{words} {', '.join(keys)} differ")
            else:
                diffs.append(
                    f"{words} {_describe(key, recorded.get(key))}, not {_describe(key, identity.get(key))}"
                )
    if diffs:
        raise ResumeError(
            f"cannot resume {out}: it was trained with other settings ({'; '.join(diffs)}); "
            "resume with the same ones or train into a new folder"
        )
