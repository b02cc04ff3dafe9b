"""PPO training throughput: our batched VecEnv against SB3's DummyVecEnv of gymnasium envs."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from pdgc_core.core.envs import make_env
from pdgc_core.rl.presets import Preset, get_preset
from pdgc_core.rl.vecenv import FisheryVecEnv

__all__ = ["algorithm_throughput", "ppo_throughput"]


def _rate(env: VecEnv, steps: int, seed: int, preset: Preset) -> float:
    if preset.normalize_reward or preset.normalize_obs:
        env = VecNormalize(env, norm_obs=preset.normalize_obs, norm_reward=preset.normalize_reward)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", **preset.ppo_kwargs())
    start = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - start)


def _step_rate(env: VecEnv, steps: int) -> float:
    """Environment steps per second of the VecEnv alone (fixed actions, no learning)."""
    env.reset()
    actions = np.full((env.num_envs, *env.action_space.shape), -0.5, dtype=np.float32)
    n = max(1, steps // env.num_envs)
    start = time.perf_counter()
    for _ in range(n):
        env.step(actions)
    return n * env.num_envs / (time.perf_counter() - start)


def ppo_throughput(
    model: str = "model3",
    steps: int = 65_536,
    n_envs: int | None = None,
    *,
    preset: str = "default",
    seed: int = 0,
    quick: bool = False,
) -> dict[str, Any]:
    """Environment steps per second of PPO training (updates included), same hyperparameters
    and seed, with :class:`FisheryVecEnv` and with ``DummyVecEnv`` over
    ``RescaleAction(FisheryEnv)``; one torch thread each. Target: speed-up >= 5. Also the
    step rates of the two VecEnvs alone, without learning. ``n_envs`` defaults to the
    preset's."""
    cfg = get_preset(preset) if n_envs is None else get_preset(preset, n_envs=n_envs)
    n_envs = cfg.n_envs
    if quick:
        steps = min(steps, 16_384)
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        ours = _rate(FisheryVecEnv(model, n_envs, seed=seed), steps, seed, cfg)
        fns = [lambda: make_env(model, symmetric=True, truncate=False) for _ in range(n_envs)]
        dummy = _rate(DummyVecEnv(fns), steps, seed, cfg)
        env_ours = _step_rate(FisheryVecEnv(model, n_envs, seed=seed), steps)
        env_dummy = _step_rate(DummyVecEnv(fns), steps)
    finally:
        torch.set_num_threads(old)
    return {
        "model": model,
        "preset": preset,
        "n_envs": n_envs,
        "steps": steps,
        "vecenv_steps_per_s": round(ours, 1),
        "dummyvecenv_steps_per_s": round(dummy, 1),
        "speedup": round(ours / dummy, 2),
        "target_speedup": 5.0,
        # the VecEnvs alone: PPO's own update (SB3, the same in both runs) caps the speed-up above
        "env_only_vecenv_steps_per_s": round(env_ours, 1),
        "env_only_dummyvecenv_steps_per_s": round(env_dummy, 1),
        "env_only_speedup": round(env_ours / env_dummy, 2),
    }


def algorithm_throughput(
    model: str = "model3",
    steps: int = 8_192,
    n_envs: int = 64,
    *,
    algos: tuple[str, ...] = ("ppo", "sac", "td3", "tqc", "recurrent-ppo"),
    seed: int = 0,
    quick: bool = False,
) -> dict[str, dict[str, float]]:
    """Training steps per second of each algorithm of :mod:`pdgc_core.rl.algos` (its default
    preset with ``n_envs`` environments; off-policy ones with ``learning_starts=0``, so that
    their updates are timed too) on :class:`FisheryVecEnv` and on SB3's ``DummyVecEnv`` of
    the gymnasium env, one after the other in this run, one torch thread."""
    from pdgc_core.core.models import make_model
    from pdgc_core.rl.algos.models import build_model
    from pdgc_core.rl.algos.registry import algorithm_preset

    spec = make_model(model)
    steps = min(steps, 2_048) if quick else steps
    out: dict[str, dict[str, float]] = {}
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for algo in algos:
            extra = {} if algo in ("ppo", "recurrent-ppo") else {"learning_starts": 0}
            cfg = algorithm_preset(algo, "default", n_envs=n_envs, **extra)
            rates = {}
            for name in ("vecenv", "dummyvecenv"):
                env = None
                if name == "dummyvecenv":
                    env = DummyVecEnv([lambda: make_env(model, symmetric=True, truncate=False)] * n_envs)
                sb3 = build_model(algo, spec, cfg, seed, vec_env=env)
                start = time.perf_counter()
                sb3.learn(steps)
                rates[name] = sb3.num_timesteps / (time.perf_counter() - start)
            out[algo] = {
                "vecenv_steps_per_s": round(rates["vecenv"], 1),
                "dummyvecenv_steps_per_s": round(rates["dummyvecenv"], 1),
                "speedup": round(rates["vecenv"] / rates["dummyvecenv"], 2),
                "n_envs": n_envs,
                "steps": steps,
            }
    finally:
        torch.set_num_threads(old)
    return out
