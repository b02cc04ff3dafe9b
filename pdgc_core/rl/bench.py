"""PPO training throughput: our batched VecEnv against SB3's DummyVecEnv of gymnasium envs."""

from __future__ import annotations

import time
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from ..envs import make_env
from .presets import get_preset
from .vecenv import FisheryVecEnv

__all__ = ["ppo_throughput"]


def _rate(env: VecEnv, steps: int, seed: int, preset_name: str, n_envs: int) -> float:
    preset = get_preset(preset_name, n_envs=n_envs)
    if preset.normalize_reward or preset.normalize_obs:
        env = VecNormalize(env, norm_obs=preset.normalize_obs, norm_reward=preset.normalize_reward)
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", **preset.ppo_kwargs())
    start = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - start)


def ppo_throughput(
    model: str = "model3",
    steps: int = 65_536,
    n_envs: int = 64,
    *,
    preset: str = "default",
    seed: int = 0,
    quick: bool = False,
) -> dict[str, Any]:
    """Environment steps per second of PPO training (updates included), same hyperparameters
    and seed, with :class:`FisheryVecEnv` and with ``DummyVecEnv`` over
    ``RescaleAction(FisheryEnv)``; one torch thread each. Target: speed-up >= 5."""
    if quick:
        steps = min(steps, 16_384)
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        ours = _rate(FisheryVecEnv(model, n_envs, seed=seed), steps, seed, preset, n_envs)
        fns = [lambda: make_env(model, symmetric=True, truncate=False) for _ in range(n_envs)]
        dummy = _rate(DummyVecEnv(fns), steps, seed, preset, n_envs)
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
    }
