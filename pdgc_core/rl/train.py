"""Train PPO (stable-baselines3) on a fishery model, keep the best policy, resume after a stop.

``train(model, steps, seed, out_dir)`` writes into ``out_dir``:

* ``policy.pt`` + ``policy.json``: the best policy seen so far (see below), loadable with
  :meth:`PPOPolicy.load`;
* ``progress.csv``: the learning curve, one row per evaluation (``steps``,
  ``mean_episode_reward`` of recent training episodes, ``eval_mean_reward`` ...);
* ``checkpoints/ckpt_<steps>/``: the full training state (weights, optimizer, random
  states of torch, numpy and every episode in flight, the episodes' populations and noise,
  SB3's last observation and episode statistics, the normalisers) as torch tensors and
  JSON, so that ``resume=True`` continues after an interruption exactly as the
  uninterrupted run would have (same ``policy.pt``, same ``progress.csv`` but for
  ``wall_s``). No pickles anywhere.

PPO's score can fall late in training, so every ``eval_every`` steps the deterministic
policy is scored by its honest mean reward on ``eval_episodes`` held-out episodes (seed
stream 2, disjoint from training, stream 1, and from evaluation, stream 0) and the best
one is kept as the result.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from pdgc_core.core.artifacts import (
    MANIFEST,
    format_kind,
    read_json,
    read_manifest,
    refuse_other_kind,
    require,
    write_folder,
)
from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.core.streams import Stream
from pdgc_core.rl.filenames import PPO_META, PPO_WEIGHTS
from pdgc_core.rl.policy import FORMAT as POLICY_FORMAT
from pdgc_core.rl.policy import PPOPolicy, check_weights, save_policy
from pdgc_core.rl.presets import Preset, complete_hyperparameters, get_preset
from pdgc_core.rl.randomise import CURRICULUM_SHARE, Randomisation, episode_params
from pdgc_core.rl.vecenv import FisheryVecEnv
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.progress import progress_bar

__all__ = ["HELD_OUT_STREAM", "ResumeError", "TrainResult", "evaluate_held_out", "run_identity", "train"]
__all__ += ["check_memory", "discard_unfinished_start", "has_tensorboard", "unfinished_start"]

HELD_OUT_STREAM = Stream.HELD_OUT
CURVE_COLUMNS = [
    "steps",
    "mean_episode_reward",
    "mean_episode_length",
    "eval_mean_reward",
    "eval_survival",
    "eval_mean_length",
    "best_eval_reward",
    "wall_s",
]


@dataclass
class TrainResult:
    out_dir: Path
    steps: int  # environment steps trained in total
    best_eval_reward: float
    best_steps: int  # steps at which the kept policy was taken
    seconds: float  # wall time of this call
    curve: pd.DataFrame = field(repr=False)
    spec: ModelSpec | None = field(default=None, repr=False)  # the model trained on

    @property
    def policy(self) -> PPOPolicy:
        return PPOPolicy.load(self.out_dir, self.spec)


def evaluate_held_out(
    spec: ModelSpec, policy: Any, seed: int, n_episodes: int, randomise: Randomisation | None = None
) -> dict[str, float]:
    """Honest mean reward, survival and length on held-out episodes (seed stream 2); with
    ``randomise``, each on its own model perturbed at the target strength."""
    seeds = episode_seeds(seed, n_episodes, stream=HELD_OUT_STREAM)
    params = None if randomise is None else episode_params(spec, randomise.sigma, seeds)
    r = rollout(spec, policy, seeds, params=params)
    return {
        "eval_mean_reward": float(r.reward.mean()),
        "eval_survival": float(r.survived.mean()),
        "eval_mean_length": float(r.length.mean()),
    }


def _build(
    spec: ModelSpec,
    preset: Preset,
    seed: int,
    truncate: bool,
    tb: str | None,
    time_feature: bool = False,
    stack: int = 1,
    randomise: Randomisation | None = None,
) -> PPO:
    env: VecEnv = FisheryVecEnv(
        spec,
        preset.n_envs,
        seed=seed,
        truncate=truncate,
        time_feature=time_feature,
        stack=stack,
        randomise=randomise,
    )
    if preset.normalize_reward or preset.normalize_obs:
        env = VecNormalize(
            env, norm_obs=preset.normalize_obs, norm_reward=preset.normalize_reward, gamma=preset.gamma
        )
    model = PPO(
        "MlpPolicy", env, seed=seed, device="cpu", verbose=0, tensorboard_log=tb, **preset.ppo_kwargs()
    )
    if preset.init_mortality is not None:
        with torch.no_grad():
            model.policy.action_net.bias.fill_(2.0 * preset.init_mortality - 1.0)
    return model


def _obs_norm(model: PPO) -> dict[str, Any] | None:
    """The observation standardisation PPO sees (None without ``normalize_obs``)."""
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


def _live_policy(model: PPO, spec: ModelSpec) -> PPOPolicy:
    fisher = _fisher_env(model)
    meta = {"time_feature": fisher.time_feature, **({"stack": fisher.stack} if fisher.stack > 1 else {})}
    return PPOPolicy(model.policy.state_dict(), spec, obs_norm=_obs_norm(model), metadata=meta)


def _fisher_env(model: PPO) -> FisheryVecEnv:
    env = model.get_env()
    while not isinstance(env, FisheryVecEnv):
        env = env.venv  # type: ignore[union-attr]
    return env


# -- checkpoints -------------------------------------------------------------------------------
def _checkpoints(out: Path) -> list[Path]:
    folder = out / "checkpoints"
    return sorted(folder.glob("ckpt_*")) if folder.is_dir() else []


CKPT_FILES = ("policy.pt", "optimizer.pt", "rng.pt", "state.json")
# the episodes in flight; checkpoints written before it existed resume with fresh episodes
EPISODES_FILE = "episodes.pt"
EPISODE_ARRAYS = ("last_obs", "last_episode_starts", "pop", "t", "noise", "block_start", "returns", "lengths")
NORM_ARRAYS = ("norm_returns", "norm_old_obs", "norm_old_reward")  # VecNormalize's own
_clock = time.perf_counter  # the wall clock of progress.csv (tests replace it)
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


def _tensor_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _episode_state(model: PPO) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """What SB3 and the envs hold between rollouts: JSON and tensors (see ``_set_episode_state``)."""
    fisher, env = _fisher_env(model), model.get_env()
    episodes, arrays = fisher.get_episodes()
    arrays.update(last_obs=model._last_obs, last_episode_starts=model._last_episode_starts)
    if isinstance(env, VecNormalize):
        arrays.update(norm_returns=env.returns, norm_old_obs=env.old_obs, norm_old_reward=env.old_reward)
    tensors = {k: torch.from_numpy(np.array(v, copy=True)) for k, v in arrays.items()}
    episodes["ep_info"] = list(model.ep_info_buffer or [])
    return episodes, tensors


def _set_episode_state(model: PPO, episodes: dict[str, Any], tensors: dict[str, torch.Tensor]) -> None:
    arrays = {k: v.numpy() for k, v in tensors.items()}
    _fisher_env(model).set_episodes(episodes, arrays)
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
    model.ep_info_buffer = deque(episodes["ep_info"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(maxlen=model._stats_window_size)


def _save_checkpoint(model: PPO, out: Path, extra: dict[str, Any], keep: int = 2) -> Path:
    """Write the full training state as one all-or-nothing folder ``ckpt_<steps>``."""
    folder = out / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"ckpt_{model.num_timesteps:010d}"
    # SB3 shuffles minibatches with numpy's global generator: save it for a faithful resume
    np_state = np.random.get_state()  # noqa: NPY002
    rng = {"torch": torch.get_rng_state(), "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64))}
    env = model.get_env()
    state = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "numpy_pos": int(np_state[2]),
        "numpy_has_gauss": int(np_state[3]),
        "numpy_cached_gaussian": float(np_state[4]),
        "vecenv": _fisher_env(model).get_state(),
        **extra,
    }
    if isinstance(env, VecNormalize):
        rms = env.ret_rms
        state["ret_rms"] = {"mean": float(rms.mean), "var": float(rms.var), "count": float(rms.count)}
        state["obs_rms"] = _obs_norm(model)
    files = {
        "policy.pt": _tensor_bytes(model.policy.state_dict()),
        "optimizer.pt": _tensor_bytes(model.policy.optimizer.state_dict()),
        "rng.pt": _tensor_bytes(rng),
    }
    if model._last_obs is not None:  # episodes in flight: always once learn() has begun
        state["episodes"], episode_arrays = _episode_state(model)
        files[EPISODES_FILE] = _tensor_bytes(episode_arrays)
    files["state.json"] = json.dumps(state, indent=2)
    write_folder(final, files)
    for old in _checkpoints(out)[:-keep]:
        # renamed first, so that a stop while deleting leaves no half checkpoint under ckpt_*
        trash = old.with_name(f".{old.name}.old")
        old.rename(trash)
        shutil.rmtree(trash, ignore_errors=True)
    for trash in folder.glob(".ckpt_*.old"):
        shutil.rmtree(trash, ignore_errors=True)
    return final


def _read_checkpoint(ckpt: Path) -> tuple[dict[str, Any], Any, Any, dict[str, Any], dict[str, Any] | None]:
    """Read and check every file of a checkpoint; a damaged one is refused by name."""
    hint = f"; delete {ckpt} to resume from the checkpoint before it"
    try:
        paths = read_manifest(ckpt, CKPT_FILES, optional=(EPISODES_FILE,))
        state = read_json(paths["state.json"])
        require(state, STATE_FIELDS, ckpt / "state.json")
        require(
            state["vecenv"], {"base_seed": int, "episodes_started": list}, f"{ckpt / 'state.json'} (vecenv)"
        )
        for key in ("ret_rms", "obs_rms"):
            if state.get(key) is not None:
                require(
                    state[key],
                    {"mean": (float, list), "var": (float, list), "count": float},
                    f"{ckpt / 'state.json'} ({key})",
                )
        if EPISODES_FILE in paths:
            require(state, {"episodes": dict}, ckpt / "state.json")
            require(
                state["episodes"],
                {"rngs": list, "current_seeds": list, "ep_info": list},
                f"{ckpt / 'state.json'} (episodes)",
            )
            for info in state["episodes"]["ep_info"]:
                require(info, {"r": float, "l": int}, f"{ckpt / 'state.json'} (episodes: ep_info)")
        loaded = {}
        for name in ("policy.pt", "optimizer.pt", "rng.pt", EPISODES_FILE):
            if name not in paths:
                continue
            try:
                loaded[name] = torch.load(paths[name], map_location="cpu", weights_only=True)
            except Exception as err:  # torch raises several types for foreign or broken files
                raise ValueError(f"cannot read {ckpt / name}: {' '.join(str(err).split())[:200]}") from None
        rng = loaded["rng.pt"]
        if not (
            isinstance(rng, dict)
            and isinstance(rng.get("torch"), torch.Tensor)
            and rng["torch"].dtype == torch.uint8
            and isinstance(rng.get("numpy_keys"), torch.Tensor)
            and tuple(rng["numpy_keys"].shape) == (624,)
        ):
            raise ValueError(f"{ckpt / 'rng.pt'} does not hold the random states (torch, numpy_keys[624])")
        if not isinstance(loaded["optimizer.pt"], dict) or "state" not in loaded["optimizer.pt"]:
            raise ValueError(f"{ckpt / 'optimizer.pt'} does not hold an optimizer state_dict")
        check_weights(loaded["policy.pt"], ckpt / "policy.pt")
        episodes = loaded.get(EPISODES_FILE)
        if episodes is not None and not (
            isinstance(episodes, dict)
            and set(EPISODE_ARRAYS) <= set(episodes)
            and all(isinstance(v, torch.Tensor) for v in episodes.values())
        ):
            wanted = ", ".join(EPISODE_ARRAYS)
            raise ValueError(f"{ckpt / EPISODES_FILE} does not hold the episodes in flight ({wanted})")
    except (OSError, ValueError) as err:
        raise ValueError(f"cannot resume from checkpoint: {err}{hint}") from None
    return state, loaded["policy.pt"], loaded["optimizer.pt"], rng, episodes


def _load_checkpoint(model: PPO, ckpt: Path) -> dict[str, Any]:
    state, weights, optim, rng, episodes = _read_checkpoint(ckpt)
    try:
        model.policy.load_state_dict(weights)
        model.policy.optimizer.load_state_dict(optim)
        _fisher_env(model).set_state(state["vecenv"])
        torch.set_rng_state(rng["torch"])
        if episodes is not None:
            _set_episode_state(model, state["episodes"], episodes)
    except (RuntimeError, ValueError, KeyError, TypeError) as err:
        raise ValueError(
            f"checkpoint {ckpt} does not fit this run: {' '.join(str(err).split())[:200]}"
        ) from None
    model.num_timesteps = int(state["num_timesteps"])
    model._n_updates = int(state["n_updates"])
    keys = rng["numpy_keys"].numpy().astype(np.uint32)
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


# -- the learning curve ------------------------------------------------------------------------
def _read_curve(out: Path) -> list[dict[str, Any]]:
    path = out / "progress.csv"
    if not path.is_file():
        return []
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            columns = reader.fieldnames or []
        for row in rows:
            int(float(row["steps"]))
    except (OSError, UnicodeDecodeError, csv.Error, KeyError, TypeError, ValueError):
        columns = []
    if columns != CURVE_COLUMNS:
        raise ValueError(
            f"cannot resume: {path} is not this run's learning curve (columns {', '.join(CURVE_COLUMNS)}); "
            "restore it or train into a new folder"
        )
    return rows


def _write_curve(out: Path, rows: list[dict[str, Any]]) -> None:
    def write(p: Path) -> None:
        with p.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
            w.writeheader()
            w.writerows(rows)

    atomic_write(out / "progress.csv", write)


class _Trainer(BaseCallback):
    """Evaluates, logs, checkpoints and keeps the best policy at each rollout start."""

    def __init__(self, run: dict[str, Any], rows: list[dict[str, Any]], bar: Any) -> None:
        super().__init__()
        self.run, self.rows, self.bar = run, rows, bar
        self.last_eval = run["last_eval"]
        self.t0 = _clock()

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_rollout_start(self) -> None:
        if self.num_timesteps - self.last_eval >= self.run["eval_every"]:
            self.checkpoint()

    def checkpoint(self) -> None:
        run, model = self.run, self.model
        self.last_eval = model.num_timesteps
        spec = run["spec"]
        policy = _live_policy(model, spec)
        scores = evaluate_held_out(spec, policy, run["seed"], run["eval_episodes"], run["randomise"])
        eps = [e["r"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        lens = [e["l"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        if scores["eval_mean_reward"] > run["best"]:
            run["best"], run["best_steps"] = scores["eval_mean_reward"], int(model.num_timesteps)
            save_policy(
                run["out"],
                model.policy.state_dict(),
                spec,
                **run["meta"],
                steps=int(model.num_timesteps),
                best_eval_reward=run["best"],
                obs_norm=policy.obs_norm,
            )
        self.rows.append(
            {
                "steps": int(model.num_timesteps),
                "mean_episode_reward": float(np.mean(eps)) if eps else math.nan,
                "mean_episode_length": float(np.mean(lens)) if lens else math.nan,
                **scores,
                "best_eval_reward": run["best"],
                "wall_s": round(run["wall_before"] + _clock() - self.t0, 3),
            }
        )
        for key in ("eval_mean_reward", "eval_survival"):
            self.logger.record(f"eval/{key}", scores[key])
        _write_curve(run["out"], self.rows)
        extra = {"best": run["best"], "best_steps": run["best_steps"], "last_eval": self.last_eval}
        extra["run"] = run["identity"]
        extra["wall_s"] = self.rows[-1]["wall_s"]
        _save_checkpoint(model, run["out"], extra)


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
}


def run_identity(
    spec: ModelSpec,
    cfg: Preset,
    seed: int,
    truncate: bool,
    eval_episodes: int,
    time_feature: bool = False,
    stack: int = 1,
    randomise: Randomisation | None = None,
) -> dict[str, Any]:
    """The settings that define a training run, as JSON values (compared on resume); a run
    across models records its ``randomise``."""
    ident = {
        "model_spec": spec.to_dict(),
        "seed": int(seed),
        "preset": cfg.name,
        "hyperparameters": cfg.to_dict(),
        "truncate": bool(truncate),
        "eval_episodes": int(eval_episodes),
        "time_feature": bool(time_feature),
    }
    if stack > 1:  # recorded only when used: earlier runs' identities stay as they were
        ident["stack"] = int(stack)
    if randomise is not None:
        ident["randomise"] = randomise.to_dict()
    return json.loads(json.dumps(ident))


def _recorded_identity(out: Path, ckpt: Path) -> dict[str, Any]:
    """The run's settings from its newest checkpoint, else from its policy.json."""
    state = ckpt / "state.json"
    if state.is_file():
        try:
            run = json.loads(state.read_text()).get("run")
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            run = None  # reported when the checkpoint is read
        if isinstance(run, dict):
            return run
    meta = out / PPO_META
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


def _check_same_run(out: Path, ckpt: Path, identity: dict[str, Any]) -> None:
    """Refuse to resume when any setting that defines the run differs from the recorded one."""
    recorded = _recorded_identity(out, ckpt)
    if not recorded:
        raise ValueError(f"cannot resume {out}: it records neither its model nor its seed")
    diffs = []
    for key, words in IDENTITY.items():
        if key not in recorded and key not in identity:
            continue
        if key == "hyperparameters" and complete_hyperparameters(recorded[key]) == identity[key]:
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


def train(
    model: str | ModelSpec,
    steps: int,
    seed: int,
    out_dir: str | Path,
    preset: str | Preset = "default",
    *,
    resume: bool = False,
    truncate: bool = False,
    time_feature: bool = False,
    stack: int = 1,
    randomise: float | None = None,
    curriculum: bool = False,
    progress: bool = False,
    eval_every: int | None = None,
    eval_episodes: int = 500,
    command: str | None = None,
    n_threads: int = 1,
    callback: BaseCallback | None = None,
    tensorboard: str | Path | None = None,
) -> TrainResult:
    """Train PPO on ``model`` for ``steps`` environment steps; see the module docstring.

    ``eval_every`` defaults to about 1/40 of ``steps`` (at least one rollout). With
    ``resume=True`` training continues from the newest checkpoint in ``out_dir`` until ``steps``
    in total; the preset, truncation and time feature must be the ones recorded there.
    ``time_feature=True`` shows the agent ``min(t/200, 1)`` besides the populations (a
    time-aware policy, see :mod:`pdgc_core.rl.vecenv`); ``stack=k`` shows it its last ``k``
    observations (the filtering learner under measurement error). ``callback`` is an extra SB3
    callback (tests use it to interrupt a run). ``tensorboard``: a folder for SB3's
    TensorBoard logs (``tensorboard --logdir DIR``; needs the ``tensorboard`` package).
    ``randomise=sigma`` trains across models: every episode on its own model perturbed at
    strength ``sigma``, and the kept policy is the best on held-out episodes perturbed alike;
    ``curriculum`` raises the strength from 0 to ``sigma`` over the first half of ``steps``
    (:mod:`pdgc_core.rl.randomise`).
    """
    spec = make_model(model)
    steps = check_int(steps, "steps", 1)
    seed = check_int(seed, "seed")
    eval_episodes = check_int(eval_episodes, "eval_episodes", 1)
    cfg = get_preset(preset)
    across = _randomisation(randomise, curriculum, steps)
    stack = check_int(stack, "stack", 1)
    check_memory(spec, cfg, stack, time_feature, eval_episodes)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    if tensorboard is not None and not has_tensorboard():
        raise ValueError("TensorBoard logs need the tensorboard package (the rl extra: pip install '.[rl]')")
    refuse_other_kind(out, format_kind(POLICY_FORMAT))  # before training: saving would delete its files
    ckpts = _checkpoints(out)
    if not ckpts and unfinished_start(out, PPO_META):
        discard_unfinished_start(out, (PPO_META, PPO_WEIGHTS))  # nothing of it can be continued
        resume = False
    if resume and not ckpts:
        raise ResumeError(f"nothing to resume: no checkpoint in {out / 'checkpoints'}")
    if not resume and ((out / PPO_META).exists() or ckpts):
        raise ResumeError(
            f"{out} already holds a training run; continue it with resume=True or use a new folder",
            f"{out} already holds a training run; continue it with --resume or use a new folder",
        )
    stack = check_int(stack, "stack", 1)
    identity = run_identity(spec, cfg, seed, truncate, eval_episodes, time_feature, stack, across)
    if resume:
        _check_same_run(out, ckpts[-1], identity)
    eval_every = check_int(eval_every, "eval_every", 1) if eval_every is not None else None
    eval_every = eval_every or max(cfg.rollout_size, steps // 40)
    meta = {
        **identity,
        "target_steps": steps,
        "eval_stream": HELD_OUT_STREAM,
        "command": command
        or f"pdgc train {spec.key} --steps {steps} --seed {seed} --out {out} --preset {cfg.name}"
        + (" --truncate" if truncate else "")
        + (" --time-feature" if time_feature else "")
        + (f" --stack {stack}" if stack > 1 else "")
        + (f" --randomise {across.sigma:g}" if across is not None else "")
        + (" --curriculum" if curriculum else ""),
    }
    out.mkdir(parents=True, exist_ok=True)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(n_threads)
    t0 = time.perf_counter()
    try:
        tb = str(tensorboard) if tensorboard is not None else None
        ppo = _build(spec, cfg, seed, truncate, tb, time_feature, stack, across)
        rows: list[dict[str, Any]] = []
        run = {"spec": spec, "seed": seed, "out": out, "meta": meta, "eval_every": eval_every}
        run["identity"], run["randomise"] = identity, across
        run.update(eval_episodes=eval_episodes, best=-math.inf, best_steps=0, last_eval=0, wall_before=0.0)
        if resume:
            state = _load_checkpoint(ppo, ckpts[-1])
            run.update(best=state["best"], best_steps=state["best_steps"], last_eval=state["last_eval"])
            run["wall_before"] = state.get("wall_s", 0.0)
            rows = [r for r in _read_curve(out) if int(float(r["steps"])) <= ppo.num_timesteps]
        done = int(ppo.num_timesteps)
        bar = progress_bar(steps, "PPO steps", enabled=progress, unit="step", unit_scale=True, initial=done)
        trainer = _Trainer(run, rows, bar)
        try:
            if done < steps:
                cbs = [trainer] + ([callback] if callback is not None else [])
                ppo.learn(steps - done, callback=cbs, reset_num_timesteps=not resume, tb_log_name="ppo")
            if trainer.last_eval < ppo.num_timesteps or not rows:
                trainer.checkpoint()
        finally:
            bar.close()
    finally:
        torch.set_num_threads(old_threads)
    seconds = time.perf_counter() - t0
    _finish_metadata(out, int(ppo.num_timesteps), rows)
    curve = pd.DataFrame(rows, columns=CURVE_COLUMNS).astype(float)
    return TrainResult(out, int(ppo.num_timesteps), run["best"], run["best_steps"], seconds, curve, spec)


def unfinished_start(out: Path, meta_name: str) -> bool:
    """Whether ``out`` holds a run stopped before its first checkpoint: a kept policy whose
    metadata has no ``total_steps`` (written when a run ends), or only a learning curve."""
    meta = out / meta_name
    if not meta.is_file():
        return (out / "progress.csv").is_file()
    try:
        data = json.loads(meta.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False  # damaged: refused by name where the folder is read
    return isinstance(data, dict) and "target_steps" in data and "total_steps" not in data


def discard_unfinished_start(out: Path, names: tuple[str, ...]) -> None:
    """Remove what a run stopped before its first checkpoint left, so it starts again cleanly."""
    for name in (*names, MANIFEST, "progress.csv"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "checkpoints", ignore_errors=True)


def _randomisation(sigma: float | None, curriculum: bool, steps: int) -> Randomisation | None:
    """The run's :class:`Randomisation` (None: the nominal model only)."""
    if sigma is None:
        if curriculum:
            raise ValueError("a curriculum needs a randomisation strength (randomise=sigma)")
        return None
    return Randomisation(sigma, int(CURRICULUM_SHARE * steps) if curriculum else 0)


def _finish_metadata(
    out: Path, total: int, rows: list[dict[str, Any]], names: tuple[str, str] = (PPO_META, PPO_WEIGHTS)
) -> None:
    """Record the total steps in the metadata (rewritten with its weights, all or nothing)."""
    meta_name, weights_name = names
    paths = read_manifest(out, [meta_name, weights_name])
    meta = read_json(paths[meta_name])
    meta["total_steps"] = total
    meta["train_wall_s"] = float(rows[-1]["wall_s"]) if rows else None
    write_folder(out, {weights_name: paths[weights_name].read_bytes(), meta_name: json.dumps(meta, indent=2)})


def check_memory(
    spec: ModelSpec, preset: Any, stack: int, time_feature: bool, eval_episodes: int, algo: str = "ppo"
) -> None:
    """Refuse, before anything is allocated, a run whose environments, buffer (the replay
    buffer of an off-policy algorithm, PPO's rollout) or held-out batch cannot fit in memory."""
    from pdgc_core.core.memory import check_fits, training_bytes

    n_obs = (spec.n_species + int(time_feature)) * stack
    if hasattr(preset, "buffer_size"):
        transitions = preset.buffer_size  # SB3 allocates the whole buffer at the start
        what = f"{preset.n_envs} environments and a replay buffer of {preset.buffer_size} transitions"
    else:
        transitions = preset.n_envs * preset.n_steps
        what = f"{preset.n_envs} environments x {preset.n_steps} steps a rollout"
    need = training_bytes(spec, preset.n_envs, transitions, n_obs, eval_episodes)
    check_fits(need, f"training {algo} with {what}")


def has_tensorboard() -> bool:
    """Whether SB3 can write TensorBoard logs here (the tensorboard package is importable)."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True
