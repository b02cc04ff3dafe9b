"""Train any algorithm of the registry on the batched VecEnv and keep the best held-out agent."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pdgc_core.core.artifacts import format_kind, refuse_other_kind
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.streams import Stream
from pdgc_core.rl.algos.agent import AgentPolicy, save_agent
from pdgc_core.rl.algos.registry import AGENT_FORMAT, AGENT_META, AGENT_WEIGHTS, _algorithm, algorithm_preset
from pdgc_core.rl.presets import ACTIVATIONS
from pdgc_core.rl.randomise import Randomisation
from pdgc_core.rl.train import (
    _finish_metadata,
    _fisher_env,
    _obs_norm,
    _randomisation,
    _write_curve,
    check_memory,
    discard_unfinished_start,
    evaluate_held_out,
    has_tensorboard,
    unfinished_start,
)
from pdgc_core.rl.vecenv import FisheryVecEnv, action_to_mortality
from pdgc_core.utils.checks import check_int

__all__ = ["AgentResult", "LivePolicy", "actor_weights", "build_model", "live_agent", "train_agent"]


def _env(
    spec: ModelSpec, preset: Any, seed: int, truncate: bool, time_feature: bool, env: Any = None, **how: Any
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
    time_feature: bool = False,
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
    norm = _obs_norm(model)
    fisher = _fisher_env(model)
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
        self.time_feature = _fisher_env(model).time_feature
        self.time_aware = self.time_feature or algo == "recurrent-ppo"
        self._state: Any = None

    def __call__(self, pop: np.ndarray, t: Any = None) -> np.ndarray:
        obs = np.clip(pop.reshape(-1, pop.shape[-1]) / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)
        if self.time_feature:
            steps = np.broadcast_to(np.asarray(t, dtype=float), pop.shape[:-1]).reshape(-1, 1)
            clock = np.minimum(steps / self.spec.max_steps, 1.0).astype(np.float32)
            obs = np.concatenate([obs, clock], axis=1)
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


# -- training ----------------------------------------------------------------------------------
@dataclass
class AgentResult:
    out_dir: Path
    algo: str
    steps: int
    best_eval_reward: float
    best_steps: int
    seconds: float
    curve: list[dict[str, Any]]
    stopped_early: bool = False
    model: Any = field(default=None, repr=False)  # the SB3 model at the end of training


def _callback(run: dict[str, Any]) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Evaluate(BaseCallback):
        """Every ``eval_every`` steps: score on held-out episodes, keep the best, ask ``on_eval``."""

        def __init__(self) -> None:
            super().__init__()
            self.last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last < run["eval_every"]:
                return True
            return evaluate_now(run, self.model)

    return Evaluate()


def evaluate_now(run: dict[str, Any], model: Any) -> bool:
    """Score the current actor on held-out episodes, save it if best; False: stop training."""
    cb = run["callback"]
    if cb is not None:
        cb.last = model.num_timesteps
    spec, algo = run["spec"], run["algo"]
    policy = live_agent(algo, model, spec)
    scores = evaluate_held_out(spec, policy, run["seed"], run["eval_episodes"], run["randomise"])
    steps = int(model.num_timesteps)
    if scores["eval_mean_reward"] > run["best"]:
        run["best"], run["best_steps"] = scores["eval_mean_reward"], steps
        save_agent(
            run["out"],
            actor_weights(algo, model),
            spec,
            **{**policy.metadata, **run["meta"]},
            steps=steps,
            best_eval_reward=run["best"],
        )
    episodes = list(model.ep_info_buffer or [])
    run["rows"].append(
        {
            "steps": steps,
            "mean_episode_reward": float(np.mean([e["r"] for e in episodes])) if episodes else math.nan,
            "mean_episode_length": float(np.mean([e["l"] for e in episodes])) if episodes else math.nan,
            **scores,
            "best_eval_reward": run["best"],
            "wall_s": round(time.perf_counter() - run["t0"], 3),
        }
    )
    _write_curve(run["out"], run["rows"])
    go_on = run["on_eval"] is None or bool(run["on_eval"](len(run["rows"]) - 1, scores["eval_mean_reward"]))
    run["stopped"] = not go_on
    return go_on


def train_agent(
    model: str | ModelSpec,
    algo: str,
    steps: int,
    seed: int,
    out_dir: str | Path,
    preset: Any = "default",
    *,
    truncate: bool = False,
    time_feature: bool = False,
    stack: int = 1,
    randomise: float | None = None,
    curriculum: bool = False,
    tensorboard: str | Path | None = None,
    eval_every: int | None = None,
    eval_episodes: int = 500,
    command: str | None = None,
    n_threads: int = 1,
    on_eval: Callable[[int, float], bool] | None = None,
) -> AgentResult:
    """Train ``algo`` on ``model`` for ``steps`` environment steps into ``out_dir`` (a new
    folder): the best held-out agent (``agent.pt``, ``agent.json``) and ``progress.csv``.
    ``stack``, ``randomise``, ``curriculum`` and ``tensorboard`` as in
    :func:`pdgc_core.rl.train.train` (RecurrentPPO keeps its own history: no ``stack``).

    ``on_eval(k, value)`` is called after the ``k``-th held-out score (0-based); returning
    False stops training there (a tuning trial's pruning). No resume: a stopped run starts
    again in a new folder.
    """
    spec = make_model(model)
    steps = check_int(steps, "steps", 1)
    seed = check_int(seed, "seed")
    eval_episodes = check_int(eval_episodes, "eval_episodes", 1)
    stack = check_int(stack, "stack", 1)
    if algo == "recurrent-ppo" and stack > 1:
        raise ValueError("--algo recurrent-ppo --stack: the LSTM keeps its own history; use one or the other")
    cfg = algorithm_preset(algo, preset)
    across = _randomisation(randomise, curriculum, steps)
    if tensorboard is not None and not has_tensorboard():
        raise ValueError("TensorBoard logs need the tensorboard package (the rl extra: pip install '.[rl]')")
    check_memory(spec, cfg, stack, time_feature, eval_episodes, algo)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    refuse_other_kind(out, format_kind(AGENT_FORMAT))
    if unfinished_start(out, AGENT_META):
        discard_unfinished_start(out, (AGENT_META, AGENT_WEIGHTS))  # stopped before it ended: again
    if (out / AGENT_META).exists() or (out / "progress.csv").exists():
        raise ValueError(f"{out} already holds a training run; use a new folder")
    every = check_int(eval_every, "eval_every", 1) if eval_every is not None else max(1, steps // 40)
    hyper = cfg.to_dict()
    meta = {
        "seed": seed,
        "preset": cfg.name,
        "hyperparameters": hyper,
        "truncate": bool(truncate),
        "eval_episodes": eval_episodes,
        "eval_stream": int(Stream.HELD_OUT),
        "target_steps": steps,
        **({"randomise": across.to_dict()} if across is not None else {}),
        "command": command
        or f"pdgc train {spec.key} --algo {algo} --steps {steps} --seed {seed} --out {out}"
        + (f" --stack {stack}" if stack > 1 else "")
        + (f" --randomise {across.sigma:g}" if across is not None else "")
        + (" --curriculum" if curriculum else ""),
    }
    out.mkdir(parents=True, exist_ok=True)
    old = torch.get_num_threads()
    torch.set_num_threads(n_threads)
    t0 = time.perf_counter()
    try:
        tb = str(tensorboard) if tensorboard is not None else None
        how = {"truncate": truncate, "time_feature": time_feature, "stack": stack, "randomise": across}
        sb3 = build_model(algo, spec, cfg, seed, tensorboard=tb, **how)
        run: dict[str, Any] = {"spec": spec, "algo": algo, "seed": seed, "out": out, "meta": meta, "rows": []}
        run.update(eval_every=every, eval_episodes=eval_episodes, best=-math.inf, best_steps=0)
        run.update(t0=t0, on_eval=on_eval, stopped=False, callback=None, randomise=across)
        run["callback"] = _callback(run)
        sb3.learn(steps, callback=run["callback"], tb_log_name=algo)
        if not run["stopped"] and (not run["rows"] or run["rows"][-1]["steps"] < sb3.num_timesteps):
            evaluate_now(run, sb3)
    finally:
        torch.set_num_threads(old)
    seconds = time.perf_counter() - t0
    rows = run["rows"]
    steps_done = int(sb3.num_timesteps)
    _finish_metadata(out, steps_done, rows, (AGENT_META, AGENT_WEIGHTS))
    return AgentResult(
        out, algo, steps_done, run["best"], run["best_steps"], seconds, rows, run["stopped"], sb3
    )
