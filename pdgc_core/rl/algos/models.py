"""The SB3 model of each algorithm of the registry on the batched VecEnv, and its actor as a
policy: plain tensors to save (:func:`actor_weights`), the agent they make
(:func:`live_agent`) and the live model itself (:class:`LivePolicy`, to check a saved agent)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import nn

from pdgc_core.core.clock import clock_inputs
from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.algos.agent import AgentPolicy
from pdgc_core.rl.algos.registry import _algorithm
from pdgc_core.rl.checkpoints import fisher_env, obs_norm
from pdgc_core.rl.presets import ACTIVATIONS
from pdgc_core.rl.randomise import Randomisation
from pdgc_core.rl.vecenv import FisheryVecEnv, action_to_mortality

__all__ = ["LivePolicy", "actor_weights", "build_model", "live_agent"]


def _env(
    spec: ModelSpec,
    preset: Any,
    seed: int,
    truncate: bool,
    time_feature: bool | str,
    env: Any = None,
    **how: Any,
) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    if env is None:
        env = FisheryVecEnv(
            spec, preset.n_envs, seed=seed, truncate=truncate, time_feature=time_feature, **how
        )
    if preset.normalize_reward or preset.normalize_obs:
        env = VecNormalize(
            env, norm_obs=preset.normalize_obs, norm_reward=preset.normalize_reward, gamma=preset.gamma
        )
    return env


def build_model(
    algo: str,
    spec: ModelSpec,
    preset: Any,
    seed: int,
    *,
    truncate: bool = False,
    time_feature: bool | str = False,
    vec_env: Any = None,
    stack: int = 1,
    randomise: Randomisation | None = None,
    tensorboard: str | None = None,
) -> Any:
    """The untrained SB3 model of ``algo`` on a :class:`FisheryVecEnv` (normalised as the
    preset says; ``stack`` and ``randomise`` as there); ``vec_env``: another VecEnv instead
    (the speed benchmark's DummyVecEnv); ``tensorboard``: SB3's log folder."""
    row = _algorithm(algo)
    env = _env(spec, preset, seed, truncate, time_feature, vec_env, stack=stack, randomise=randomise)
    if algo in ("ppo", "recurrent-ppo"):
        kwargs = preset.ppo_kwargs()
    else:
        kwargs = preset.sb3_kwargs(algo)
        if algo == "td3" and preset.action_noise > 0:
            from stable_baselines3.common.noise import NormalActionNoise

            k = spec.n_harvested
            kwargs["action_noise"] = NormalActionNoise(np.zeros(k), np.full(k, preset.action_noise))
    model = row.cls()(
        row.policy, env, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard, **kwargs
    )
    if preset.init_mortality is not None:
        a = 2.0 * preset.init_mortality - 1.0
        with torch.no_grad():
            head = _head(algo, model)
            # squashed actors output tanh(head): start the head at atanh of the wanted action
            head.bias.fill_(a if algo in ("ppo", "recurrent-ppo") else math.atanh(max(min(a, 0.999), -0.999)))
    return model


def _head(algo: str, model: Any) -> nn.Linear:
    if algo in ("ppo", "recurrent-ppo"):
        return model.policy.action_net
    if algo == "td3":
        return [m for m in model.policy.actor.mu if isinstance(m, nn.Linear)][-1]
    return model.policy.actor.mu


# -- the actor as plain tensors, and the live model as a policy ------------------------------
def _linears(seq: nn.Module) -> list[nn.Linear]:
    return [m for m in seq.modules() if isinstance(m, nn.Linear)]


def actor_weights(algo: str, model: Any) -> dict[str, torch.Tensor]:
    """The deterministic actor of a trained model as ``layer<i>.weight/bias`` (hidden layers,
    then the head) and, for RecurrentPPO, ``lstm.*``: SB3's own names are not kept."""
    if algo in ("ppo", "recurrent-ppo"):
        layers = _linears(model.policy.mlp_extractor.policy_net) + [model.policy.action_net]
    elif algo == "td3":
        layers = _linears(model.policy.actor.mu)
    else:  # sac, tqc: latent_pi, then the mean head mu (log_std is not needed to act)
        layers = _linears(model.policy.actor.latent_pi) + [model.policy.actor.mu]
    out = {}
    for i, lin in enumerate(layers):
        out[f"layer{i}.weight"] = lin.weight.detach().clone()
        out[f"layer{i}.bias"] = lin.bias.detach().clone()
    if algo == "recurrent-ppo":
        for k, v in model.policy.lstm_actor.state_dict().items():
            out[f"lstm.{k}"] = v.detach().clone()
    return out


def live_agent(algo: str, model: Any, spec: ModelSpec, **metadata: Any) -> AgentPolicy:
    """The current actor of ``model`` as an :class:`AgentPolicy` (what would be saved)."""
    act = (model.policy_kwargs or {}).get("activation_fn")
    name = next((k for k, v in ACTIVATIONS.items() if act is not None and act.__name__ == v), "tanh")
    norm = obs_norm(model)
    fisher = fisher_env(model)
    meta = {
        "algo": algo,
        "activation": name,
        "time_feature": fisher.time_feature,
        **({"stack": fisher.stack} if fisher.stack > 1 else {}),
        "obs_norm": None if norm is None else {k: norm[k] for k in ("mean", "var", "clip", "epsilon")},
        **metadata,
    }
    return AgentPolicy(actor_weights(algo, model), spec, meta)


class LivePolicy:
    """The SB3 model itself as a batch policy (``model.predict(deterministic=True)`` on the
    observations the VecEnv would give), to check a saved agent against; RecurrentPPO's
    state is carried and reset at ``t == 0`` as in :class:`AgentPolicy`."""

    def __init__(self, algo: str, model: Any, spec: ModelSpec) -> None:
        self.algo, self.model, self.spec = algo, model, spec
        self.time_feature = fisher_env(model).time_feature
        self.time_aware = bool(self.time_feature) or algo == "recurrent-ppo"
        self._state: Any = None

    def __call__(self, pop: np.ndarray, t: Any = None) -> np.ndarray:
        obs = np.clip(pop.reshape(-1, pop.shape[-1]) / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)
        if self.time_feature:
            steps = np.broadcast_to(np.asarray(t), pop.shape[:-1]).reshape(-1)
            obs = np.concatenate([obs, clock_inputs(steps, self.spec.max_steps, self.time_feature)], axis=1)
        env = self.model.get_env()
        if getattr(env, "norm_obs", False):
            obs = env.normalize_obs(obs)
        if self.algo == "recurrent-ppo":
            starts = np.asarray(np.broadcast_to(np.asarray(t) == 0, (obs.shape[0],)))
            if self._state is not None and self._state[0].shape[1] != obs.shape[0]:
                self._state, starts = None, np.ones(obs.shape[0], dtype=bool)
            a, self._state = self.model.predict(
                obs, state=self._state, episode_start=starts, deterministic=True
            )
        else:
            a, _ = self.model.predict(obs, deterministic=True)
        m = np.clip(action_to_mortality(np.clip(a, -1.0, 1.0)), 0.0, 1.0)
        return m.reshape(pop.shape[:-1] + (self.spec.n_harvested,))
