"""A trained agent of any algorithm as a plain batch policy, saved without pickles.

``agent.pt`` holds the deterministic actor as named tensors (``layer<i>.weight/bias``, and
``lstm.*`` for RecurrentPPO; loaded with ``torch.load(weights_only=True)``), ``agent.json``
what they mean (algorithm, activation, time feature, observation standardisation, model,
preset, score, command), ``manifest.json`` the checksums: one all-or-nothing save
(:func:`pdgc_core.core.artifacts.write_folder`). Loading needs neither SB3 nor sb3-contrib.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pdgc_core.core.artifacts import jsonable, read_manifest, read_metadata, spec_from_metadata, write_folder
from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.algos.registry import AGENT_FORMAT, AGENT_META, AGENT_WEIGHTS, ALGORITHMS
from pdgc_core.rl.policy import stack_observations
from pdgc_core.rl.presets import activation_class
from pdgc_core.rl.vecenv import action_to_mortality
from pdgc_core.utils.files import sha256_bytes, sha256_file

__all__ = ["AgentPolicy", "build_agent", "load_agent", "save_agent"]


class AgentPolicy:
    """A trained agent of any algorithm as a batch policy: populations -> mortalities.

    ``obs = clip(pop / 4, 0, 1)`` (then ``min(t/200, 1)`` for a time-feature agent, then the
    saved standardisation), the actor's hidden layers and head, ``tanh`` for SAC, TD3 and TQC
    (squashed actors) or a clip to [-1, 1] for PPO and RecurrentPPO, then ``M = (a + 1) / 2``:
    what SB3's ``predict(deterministic=True)`` does on :class:`FisheryVecEnv`.

    RecurrentPPO's actor has a hidden state: the policy is ``time_aware`` so that the
    simulator calls it as ``policy(pop, t)``, keeps one LSTM state per row of the batch and
    resets a row's state to zero where ``t == 0`` (an episode starts), as SB3 does at
    ``episode_start``; a call with a batch of another size starts every row afresh. Called
    without ``t`` (e.g. on the GP's grid points) every row is read as the first step of an
    episode, from a zero state, and no state is kept.
    """

    time_aware = False

    def __init__(
        self, weights: dict[str, torch.Tensor], spec: ModelSpec, metadata: Mapping[str, Any]
    ) -> None:
        self.spec, self.metadata = spec, dict(metadata)
        self.algo = str(self.metadata["algo"])
        act = activation_class(self.metadata.get("activation", "tanh"))
        self.squashed = self.algo in ("sac", "td3", "tqc")
        self.time_feature = bool(self.metadata.get("time_feature", False))
        self.stack = int(self.metadata.get("stack", 1))
        self.recurrent = self.algo == "recurrent-ppo"
        self.time_aware = self.time_feature or self.recurrent or self.stack > 1
        self._history: np.ndarray | None = None
        self.label = {
            "ppo": "PPO",
            "sac": "SAC",
            "td3": "TD3",
            "tqc": "TQC",
            "recurrent-ppo": "RecurrentPPO",
        }[self.algo]
        n = 0
        while f"layer{n}.weight" in weights:
            n += 1
        if n == 0:
            raise ValueError("the agent's weights hold no layers")
        mods: list[nn.Module] = []
        for i in range(n):
            w = weights[f"layer{i}.weight"]
            lin = nn.Linear(w.shape[1], w.shape[0])
            lin.load_state_dict({"weight": w, "bias": weights[f"layer{i}.bias"]})
            mods += [lin] if i == n - 1 else [lin, act()]
        if self.squashed:  # torch's tanh, as SB3's squashed actors: numpy's differs in the last bit
            mods.append(nn.Tanh())
        self.net = nn.Sequential(*mods).eval()
        self._head = lin
        self.lstm: nn.LSTM | None = None
        n_in = (self.spec.n_species + int(self.time_feature)) * self.stack
        if self.recurrent:
            lw = {k.removeprefix("lstm."): v for k, v in weights.items() if k.startswith("lstm.")}
            layers = sum(1 for k in lw if k.startswith("weight_ih_l"))
            hidden = lw["weight_hh_l0"].shape[1]
            self.lstm = nn.LSTM(lw["weight_ih_l0"].shape[1], hidden, num_layers=layers)
            self.lstm.load_state_dict(lw)
            self.lstm.eval()
            first_in = self.lstm.input_size
        else:
            first_in = self.net[0].in_features
        if first_in != n_in or self._head.out_features != self.spec.n_harvested:
            raise ValueError(
                f"agent maps {first_in} inputs to {self._head.out_features} mortalities; "
                f"{self.spec.name} needs {n_in} -> {self.spec.n_harvested}"
            )
        norm = self.metadata.get("obs_norm")
        self.obs_norm = norm
        if norm is not None:
            self._mean = np.asarray(norm["mean"], dtype=float)
            self._scale = np.sqrt(np.asarray(norm["var"], dtype=float) + float(norm["epsilon"]))
        self._state: tuple[torch.Tensor, torch.Tensor] | None = None

    def observe(self, pop: np.ndarray, t: Any = None) -> np.ndarray:
        """The (normalised) observations the actor sees, float32, one row per state."""
        obs = np.clip(pop.reshape(-1, pop.shape[-1]) / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)
        if (self.time_feature or self.stack > 1) and t is None:
            raise ValueError(
                f"this {self.label} agent sees the time or its history: call it as policy(pop, t)"
            )
        steps = (
            None if t is None else np.broadcast_to(np.asarray(t, dtype=float), pop.shape[:-1]).reshape(-1, 1)
        )
        if self.time_feature:
            obs = np.concatenate(
                [obs, np.minimum(steps / self.spec.max_steps, 1.0).astype(np.float32)], axis=1
            )
        if self.stack > 1:
            self._history, obs = stack_observations(self._history, obs, steps[:, 0] == 0, self.stack)
        if self.obs_norm is not None:  # as SB3's VecNormalize: float64 arithmetic, then float32
            clip = float(self.obs_norm["clip"])
            obs = np.clip((obs - self._mean) / self._scale, -clip, clip).astype(np.float32)
        return obs

    def __call__(self, pop: np.ndarray, t: Any = None) -> np.ndarray:
        pop = np.asarray(pop, dtype=float)
        if pop.shape[-1:] != (self.spec.n_species,):
            raise ValueError(f"populations have shape {pop.shape}; last axis must be {self.spec.n_species}")
        x = torch.from_numpy(self.observe(pop, t))
        with torch.no_grad():
            if self.lstm is not None:
                x = self._recurrent(x, t)
            a = self.net(x).numpy()
        a = np.clip(a, -1.0, 1.0)
        m = action_to_mortality(a).astype(float)
        return np.clip(m, 0.0, 1.0).reshape(pop.shape[:-1] + (self.spec.n_harvested,))

    def _recurrent(self, x: torch.Tensor, t: Any) -> torch.Tensor:
        assert self.lstm is not None
        size = (self.lstm.num_layers, x.shape[0], self.lstm.hidden_size)
        state = self._state
        if t is None or state is None or state[0].shape != size:
            state = (torch.zeros(size), torch.zeros(size))
        if t is not None:
            keep = torch.from_numpy((np.broadcast_to(np.asarray(t), (x.shape[0],)) != 0).astype(np.float32))
            state = (state[0] * keep[None, :, None], state[1] * keep[None, :, None])
        out, new = self.lstm(x[None], state)
        self._state = new if t is not None else None
        return out[0]

    @classmethod
    def load(cls, folder: str | Path, spec: ModelSpec | None = None) -> AgentPolicy:
        folder = Path(folder)
        paths = read_manifest(folder, [AGENT_META, AGENT_WEIGHTS])
        meta = read_metadata(folder, AGENT_FORMAT, AGENT_META, path=paths[AGENT_META])
        if sha256_file(paths[AGENT_WEIGHTS]) != meta.get("weights_sha256"):
            raise ValueError(
                f"{paths[AGENT_WEIGHTS]} does not match {folder / AGENT_META} (checksum differs)"
            )
        if meta.get("algo") not in ALGORITHMS:
            raise ValueError(f"{folder / AGENT_META}: field 'algo' should be one of {', '.join(ALGORITHMS)}")
        spec = spec_from_metadata(meta, folder / AGENT_META, spec)
        try:
            weights = torch.load(paths[AGENT_WEIGHTS], map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for foreign or broken files
            raise ValueError(f"cannot read agent weights {paths[AGENT_WEIGHTS]}: {err}") from None
        if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
            raise ValueError(f"{paths[AGENT_WEIGHTS]} does not hold named tensors")
        try:
            return cls(weights, spec, meta)
        except (KeyError, RuntimeError, ValueError) as err:
            raise ValueError(f"{paths[AGENT_WEIGHTS]}: {err}") from None


def save_agent(
    folder: str | Path, weights: dict[str, torch.Tensor], spec: ModelSpec, **metadata: Any
) -> Path:
    """Save an agent's actor and metadata into ``folder``, all or nothing (with a manifest)."""
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().clone() for k, v in weights.items()}, buf)
    data = buf.getvalue()
    meta = {"format": AGENT_FORMAT, "model": spec.key, "model_spec": spec.to_dict(), **metadata}
    meta["weights_sha256"] = sha256_bytes(data)
    return write_folder(
        folder, {AGENT_WEIGHTS: data, AGENT_META: json.dumps(meta, indent=2, default=jsonable)}
    )


def load_agent(folder: str | Path, spec: ModelSpec | None = None) -> Any:
    """Any saved agent: a ``pdgc train --algo A`` folder (:class:`AgentPolicy`) or a PPO
    folder of ``pdgc train`` (:class:`~pdgc_core.rl.policy.PPOPolicy`)."""
    from pdgc_core.rl.filenames import PPO_META
    from pdgc_core.rl.policy import PPOPolicy

    folder = Path(folder)
    if (folder / AGENT_META).is_file():
        return AgentPolicy.load(folder, spec)
    if (folder / PPO_META).is_file():
        return PPOPolicy.load(folder, spec)
    raise FileNotFoundError(f"no saved agent in {folder}: neither {AGENT_META} nor {PPO_META} is there")


def build_agent(args: str, spec: ModelSpec) -> Any:
    """Builder of the ``agent:DIR`` policy kind (any algorithm)."""
    if not args:
        raise ValueError("policy 'agent:' needs a folder written by 'pdgc train' (any --algo)")
    if args == "pretrained" or args.startswith("pretrained@"):
        raise ValueError("no agents of other algorithms are shipped yet; use ppo:pretrained or agent:DIR")
    policy = load_agent(args)
    if (policy.spec.key, policy.spec.variant) != (spec.key, spec.variant):
        raise ValueError(f"policy in {args} was trained on {policy.spec.name}, not {spec.name}")
    return policy
