"""Train PPO (stable-baselines3) on a fishery model, keep the best policy, resume after a stop.

``train(model, steps, seed, out_dir)`` writes into ``out_dir``:

* ``policy.pt`` + ``policy.json``: the best policy seen so far (see below), loadable with
  :meth:`PPOPolicy.load`;
* ``progress.csv``: the learning curve, one row per evaluation (``steps``,
  ``mean_episode_reward`` of recent training episodes, ``eval_mean_reward`` ...);
* ``checkpoints/ckpt_<steps>/``: the full training state (weights, optimizer, random
  states, seed-sequence position, reward normaliser) as torch tensors and JSON, so that
  ``resume=True`` continues after an interruption. No pickles anywhere.

PPO's score can fall late in training, so every ``eval_every`` steps the deterministic
policy is scored by its honest mean reward on ``eval_episodes`` held-out episodes (seed
stream 2, disjoint from training, stream 1, and from evaluation, stream 0) and the best
one is kept as the result.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from ..batch import episode_seeds
from ..files import atomic_write
from ..models import ModelSpec, make_model
from ..simulate import rollout
from .policy import PPOPolicy, save_policy
from .presets import Preset, get_preset
from .vecenv import FisheryVecEnv

__all__ = ["HELD_OUT_STREAM", "TrainResult", "evaluate_held_out", "train"]

HELD_OUT_STREAM = 2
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

    @property
    def policy(self) -> PPOPolicy:
        return PPOPolicy.load(self.out_dir)


def evaluate_held_out(spec: ModelSpec, policy: Any, seed: int, n_episodes: int) -> dict[str, float]:
    """Honest mean reward, survival and length on held-out episodes (seed stream 2)."""
    r = rollout(spec, policy, episode_seeds(seed, n_episodes, stream=HELD_OUT_STREAM))
    return {
        "eval_mean_reward": float(r.reward.mean()),
        "eval_survival": float(r.survived.mean()),
        "eval_mean_length": float(r.length.mean()),
    }


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _build(spec: ModelSpec, preset: Preset, seed: int, truncate: bool, tb: str | None) -> PPO:
    env: VecEnv = FisheryVecEnv(spec, preset.n_envs, seed=seed, truncate=truncate)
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
    return PPOPolicy(model.policy.state_dict(), spec, obs_norm=_obs_norm(model))


def _fisher_env(model: PPO) -> FisheryVecEnv:
    env = model.get_env()
    while not isinstance(env, FisheryVecEnv):
        env = env.venv  # type: ignore[union-attr]
    return env


# -- checkpoints -------------------------------------------------------------------------------
def _checkpoints(out: Path) -> list[Path]:
    folder = out / "checkpoints"
    return sorted(folder.glob("ckpt_*")) if folder.is_dir() else []


def _save_checkpoint(model: PPO, out: Path, extra: dict[str, Any], keep: int = 2) -> Path:
    folder = out / "checkpoints"
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / f"ckpt_{model.num_timesteps:010d}"
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=".tmp_ckpt_"))
    try:
        torch.save(model.policy.state_dict(), tmp / "policy.pt")
        torch.save(model.policy.optimizer.state_dict(), tmp / "optimizer.pt")
        # SB3 shuffles minibatches with numpy's global generator: save it for a faithful resume
        np_state = np.random.get_state()  # noqa: NPY002
        rng = {
            "torch": torch.get_rng_state(),
            "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64)),
        }
        torch.save(rng, tmp / "rng.pt")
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
        (tmp / "state.json").write_text(json.dumps(state, indent=2))
        if final.exists():
            shutil.rmtree(final)
        os.rename(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for old in _checkpoints(out)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _load_checkpoint(model: PPO, ckpt: Path) -> dict[str, Any]:
    try:
        state = json.loads((ckpt / "state.json").read_text())
        weights = torch.load(ckpt / "policy.pt", map_location="cpu", weights_only=True)
        optim = torch.load(ckpt / "optimizer.pt", map_location="cpu", weights_only=True)
        rng = torch.load(ckpt / "rng.pt", map_location="cpu", weights_only=True)
    except (OSError, json.JSONDecodeError, RuntimeError) as err:
        raise ValueError(f"cannot read checkpoint {ckpt}: {err}") from None
    model.policy.load_state_dict(weights)
    model.policy.optimizer.load_state_dict(optim)
    model.num_timesteps = int(state["num_timesteps"])
    model._n_updates = int(state["n_updates"])
    torch.set_rng_state(rng["torch"])
    keys = rng["numpy_keys"].numpy().astype(np.uint32)
    np.random.set_state(  # noqa: NPY002
        ("MT19937", keys, state["numpy_pos"], state["numpy_has_gauss"], state["numpy_cached_gaussian"])
    )
    _fisher_env(model).set_state(state["vecenv"])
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
    with path.open() as f:
        return list(csv.DictReader(f))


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
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if self.bar is not None:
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
        scores = evaluate_held_out(spec, policy, run["seed"], run["eval_episodes"])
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
                "wall_s": round(run["wall_before"] + time.perf_counter() - self.t0, 3),
            }
        )
        for key in ("eval_mean_reward", "eval_survival"):
            self.logger.record(f"eval/{key}", scores[key])
        _write_curve(run["out"], self.rows)
        extra = {"best": run["best"], "best_steps": run["best_steps"], "last_eval": self.last_eval}
        extra["wall_s"] = self.rows[-1]["wall_s"]
        _save_checkpoint(model, run["out"], extra)


def _progress_bar(total: int, initial: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="PPO steps", unit="step", unit_scale=True)


def train(
    model: str | ModelSpec,
    steps: int,
    seed: int,
    out_dir: str | Path,
    preset: str | Preset = "default",
    *,
    resume: bool = False,
    truncate: bool = False,
    progress: bool = False,
    eval_every: int | None = None,
    eval_episodes: int = 500,
    command: str | None = None,
    n_threads: int = 1,
    callback: BaseCallback | None = None,
) -> TrainResult:
    """Train PPO on ``model`` for ``steps`` environment steps; see the module docstring.

    ``eval_every`` defaults to about 1/40 of ``steps`` (at least one rollout). With
    ``resume=True`` training continues from the newest checkpoint in ``out_dir`` until ``steps``
    in total; the preset and truncation must be the ones recorded there. ``callback`` is an
    extra SB3 callback (tests use it to interrupt a run).
    """
    spec = make_model(model)
    steps = _check_int("steps", steps, 1)
    seed = _check_int("seed", seed, 0)
    eval_episodes = _check_int("eval_episodes", eval_episodes, 1)
    cfg = get_preset(preset)
    out = Path(out_dir)
    ckpts = _checkpoints(out)
    if resume and not ckpts:
        raise ValueError(f"nothing to resume: no checkpoint in {out / 'checkpoints'}")
    if not resume and (out / "policy.json").exists():
        raise ValueError(f"{out} already holds a trained policy; use resume=True or a new folder")
    if resume and (out / "policy.json").exists():
        recorded = json.loads((out / "policy.json").read_text())
        same = recorded.get("hyperparameters") == json.loads(json.dumps(cfg.to_dict()))
        if not same or bool(recorded.get("truncate")) != bool(truncate):
            raise ValueError(
                f"{out} was trained with other settings (preset {recorded.get('preset')!r}, "
                f"truncate={recorded.get('truncate')}); resume with the same ones or use a new folder"
            )
    eval_every = _check_int("eval_every", eval_every, 1) if eval_every is not None else None
    eval_every = eval_every or max(cfg.rollout_size, steps // 40)
    meta = {
        "preset": cfg.name,
        "hyperparameters": cfg.to_dict(),
        "seed": seed,
        "target_steps": steps,
        "truncate": bool(truncate),
        "eval_episodes": eval_episodes,
        "eval_stream": HELD_OUT_STREAM,
        "command": command
        or f"pdgc train {spec.key} --steps {steps} --seed {seed} --out {out} --preset {cfg.name}"
        + (" --truncate" if truncate else ""),
    }
    out.mkdir(parents=True, exist_ok=True)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(n_threads)
    t0 = time.perf_counter()
    try:
        ppo = _build(spec, cfg, seed, truncate, str(out / "tb") if _has_tensorboard() else None)
        rows: list[dict[str, Any]] = []
        run = {"spec": spec, "seed": seed, "out": out, "meta": meta, "eval_every": eval_every}
        run.update(eval_episodes=eval_episodes, best=-math.inf, best_steps=0, last_eval=0, wall_before=0.0)
        if resume:
            state = _load_checkpoint(ppo, ckpts[-1])
            run.update(best=state["best"], best_steps=state["best_steps"], last_eval=state["last_eval"])
            run["wall_before"] = state.get("wall_s", 0.0)
            rows = [r for r in _read_curve(out) if int(float(r["steps"])) <= ppo.num_timesteps]
        done = int(ppo.num_timesteps)
        bar = _progress_bar(steps, done, progress)
        trainer = _Trainer(run, rows, bar)
        try:
            if done < steps:
                cbs = [trainer] + ([callback] if callback is not None else [])
                ppo.learn(steps - done, callback=cbs, reset_num_timesteps=not resume, tb_log_name="ppo")
            if trainer.last_eval < ppo.num_timesteps or not rows:
                trainer.checkpoint()
        finally:
            if bar is not None:
                bar.close()
    finally:
        torch.set_num_threads(old_threads)
    seconds = time.perf_counter() - t0
    _finish_metadata(out, int(ppo.num_timesteps), rows)
    curve = pd.DataFrame(rows, columns=CURVE_COLUMNS).astype(float)
    return TrainResult(out, int(ppo.num_timesteps), run["best"], run["best_steps"], seconds, curve)


def _finish_metadata(out: Path, total: int, rows: list[dict[str, Any]]) -> None:
    path = out / "policy.json"
    meta = json.loads(path.read_text())
    meta["total_steps"] = total
    meta["train_wall_s"] = float(rows[-1]["wall_s"]) if rows else None
    atomic_write(path, lambda p: p.write_text(json.dumps(meta, indent=2)))


def _has_tensorboard() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True
