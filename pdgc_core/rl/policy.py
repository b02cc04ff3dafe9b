"""The trained PPO policy as a plain vectorised policy, saved without pickles.

A saved policy is a folder with ``policy.pt`` (a torch ``state_dict`` of the SB3 actor-critic,
loaded with ``torch.load(weights_only=True)``), ``policy.json`` (metadata: model, preset,
seed, steps, score, command) and ``manifest.json`` (checksums of both), written with
:func:`pdgc_core.core.artifacts.write_folder` so that a folder never holds the weights of one
save with the metadata of another. :class:`PPOPolicy` rebuilds only the actor from the
weights; SB3 is not needed.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pdgc_core.core.artifacts import (
    MANIFEST,
    jsonable,
    read_manifest,
    read_metadata,
    require,
    spec_from_metadata,
    write_folder,
)
from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.filenames import PPO_META, PPO_WEIGHTS
from pdgc_core.rl.presets import ACTIVATIONS, activation_class
from pdgc_core.rl.vecenv import action_to_mortality
from pdgc_core.utils.files import sha256_bytes, sha256_file

__all__ = [
    "FORMAT",
    "PPOPolicy",
    "check_weights",
    "save_policy",
    "stack_observations",
]

FORMAT = "pdgc-ppo-1"


def _check_obs_norm(obs_norm: Any, path: Path) -> None:
    if obs_norm is None:
        return
    where = f"{path} (obs_norm)"
    require({"obs_norm": obs_norm}, {"obs_norm": dict}, path)
    require(obs_norm, {"mean": list, "var": list, "clip": float, "epsilon": float}, where)
    for key in ("mean", "var"):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obs_norm[key]):
            raise ValueError(f"{where}: field {key!r} should be a list of numbers")


def check_weights(state: Any, path: Path) -> dict[str, torch.Tensor]:
    """Refuse a torch file that is not an SB3 actor-critic ``state_dict``."""
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise ValueError(f"{path} does not hold a state_dict (names -> tensors)")
    needed = ("mlp_extractor.policy_net.0.weight", "action_net.weight", "action_net.bias")
    missing = [k for k in needed if k not in state]
    if missing:
        raise ValueError(f"{path} is not an SB3 actor-critic policy: tensor {missing[0]!r} is missing")
    i, width = 0, None
    while f"mlp_extractor.policy_net.{i}.weight" in state:
        w, b = state[f"mlp_extractor.policy_net.{i}.weight"], state.get(f"mlp_extractor.policy_net.{i}.bias")
        if (
            w.ndim != 2
            or b is None
            or b.shape != (w.shape[0],)
            or (width is not None and w.shape[1] != width)
        ):
            raise ValueError(f"{path}: layer mlp_extractor.policy_net.{i} has inconsistent shapes")
        width, i = w.shape[0], i + 2
    w, b = state["action_net.weight"], state["action_net.bias"]
    if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
        raise ValueError(f"{path}: action_net has shape {tuple(w.shape)}, not (actions, {width})")
    if not all(torch.isfinite(t).all() for t in state.values() if t.is_floating_point()):
        raise ValueError(f"{path} holds NaN or infinite weights")
    return state


def _actor(state: dict[str, torch.Tensor], activation: str) -> nn.Sequential:
    """Rebuild SB3's actor (``mlp_extractor.policy_net`` then ``action_net``) from weights."""
    layers: list[nn.Module] = []
    i = 0
    while f"mlp_extractor.policy_net.{i}.weight" in state:
        w = state[f"mlp_extractor.policy_net.{i}.weight"]
        lin = nn.Linear(w.shape[1], w.shape[0])
        lin.load_state_dict({"weight": w, "bias": state[f"mlp_extractor.policy_net.{i}.bias"]})
        layers += [lin, activation_class(activation)()]
        i += 2
    w = state["action_net.weight"]
    head = nn.Linear(w.shape[1], w.shape[0])
    head.load_state_dict({"weight": w, "bias": state["action_net.bias"]})
    layers.append(head)
    return nn.Sequential(*layers).eval()


class PPOPolicy:
    """Deterministic PPO policy: populations (natural units) -> mortalities.

    ``obs = clip(pop / 4, 0, 1)`` as float32, ``a`` = the actor's mean action clipped to
    [-1, 1], ``M = (a + 1) / 2``: exactly what SB3's ``predict(deterministic=True)`` does
    through :class:`~pdgc_core.rl.vecenv.FisheryVecEnv`. A policy trained with the time
    feature (``metadata["time_feature"]``) is time-aware: it is called as ``policy(pop, t)``
    and sees ``min(t/200, 1)`` after the populations. A policy trained on stacked
    observations (``metadata["stack"] = k``) sees its last ``k`` observations: it keeps them
    between calls, is time-aware too, and starts an episode's history where ``t == 0``.
    """

    label = "PPO"
    time_aware = False

    def __init__(
        self,
        state_dict: dict[str, torch.Tensor],
        spec: ModelSpec,
        *,
        activation: str = "tanh",
        metadata: dict[str, Any] | None = None,
        obs_norm: dict[str, Any] | None = None,
    ) -> None:
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; known: {', '.join(ACTIVATIONS)}")
        self.spec = spec
        try:
            self.net = _actor(state_dict, activation)
        except (KeyError, RuntimeError) as err:
            raise ValueError(f"weights do not hold an SB3 actor-critic policy: {err}") from None
        self.metadata = dict(metadata or {})
        self.sees_time = bool(self.metadata.get("time_feature", False))
        self.stack = int(self.metadata.get("stack", 1))
        self.time_aware = self.sees_time or self.stack > 1
        if self.sees_time:
            self.label = "PPO (time-aware)"
        if self.stack > 1:
            self.label = f"PPO (last {self.stack} observations)"
        self._history: np.ndarray | None = None
        n_in, n_out = self.net[0].in_features, self.net[-1].out_features
        n_obs = (self.spec.n_species + int(self.sees_time)) * self.stack
        if (n_in, n_out) != (n_obs, self.spec.n_harvested):
            what = "inputs" if self.time_aware else "populations"
            raise ValueError(
                f"policy maps {n_in} {what} to {n_out} mortalities; {self.spec.name} needs "
                f"{n_obs} -> {self.spec.n_harvested}" + (" (populations and time)" if self.sees_time else "")
            )
        self.obs_norm = obs_norm
        if obs_norm is not None:
            self._mean = np.asarray(obs_norm["mean"], dtype=float)
            self._scale = np.sqrt(np.asarray(obs_norm["var"], dtype=float) + float(obs_norm["epsilon"]))
            if self._mean.shape != (n_in,) or self._scale.shape != (n_in,):
                raise ValueError(f"observation normalisation needs {n_in} means and variances")

    def __call__(self, pop: np.ndarray, t: np.ndarray | int | None = None) -> np.ndarray:
        pop = np.asarray(pop, dtype=float)
        if pop.shape[-1:] != (self.spec.n_species,):
            raise ValueError(f"populations have shape {pop.shape}; last axis must be {self.spec.n_species}")
        obs = np.clip(pop.reshape(-1, pop.shape[-1]) / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)
        if self.time_aware and t is None:
            raise ValueError("this PPO policy sees the time or its history: call it as policy(pop, t)")
        steps = (
            None if t is None else np.broadcast_to(np.asarray(t, dtype=float), pop.shape[:-1]).reshape(-1, 1)
        )
        if self.sees_time:
            clock = np.minimum(steps / self.spec.max_steps, 1.0).astype(np.float32)
            obs = np.concatenate([obs, clock], axis=1)
        if self.stack > 1:
            obs = self._stacked(obs, steps[:, 0] == 0)
        if self.obs_norm is not None:  # as SB3's VecNormalize: float64 arithmetic, then float32
            clip = float(self.obs_norm["clip"])
            obs = np.clip((obs - self._mean) / self._scale, -clip, clip).astype(np.float32)
        with torch.no_grad():
            a = self.net(torch.from_numpy(obs)).numpy()
        m = action_to_mortality(np.clip(a, -1.0, 1.0)).astype(float)
        return np.clip(m, 0.0, 1.0).reshape(pop.shape[:-1] + (self.spec.n_harvested,))

    def _stacked(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        self._history, flat = stack_observations(self._history, obs, starts, self.stack)
        return flat

    @classmethod
    def load(cls, folder: str | Path, spec: ModelSpec | None = None) -> PPOPolicy:
        """Load a policy saved by :func:`pdgc_core.rl.train` (or :meth:`save`); ``spec``, the
        model the caller holds, must be the recorded one (default: resolved from the file)."""
        folder = Path(folder)
        if not folder.is_dir() or not ((folder / PPO_META).is_file() or (folder / MANIFEST).is_file()):
            raise FileNotFoundError(f"no saved policy in {folder}: {PPO_META} is missing")
        paths = read_manifest(folder, [PPO_META, PPO_WEIGHTS])
        meta = read_metadata(folder, FORMAT, PPO_META, path=paths[PPO_META])
        weights = paths[PPO_WEIGHTS]
        if meta.get("weights_sha256") and sha256_file(weights) != meta["weights_sha256"]:
            raise ValueError(f"{weights} does not match {folder / PPO_META} (checksum differs)")
        spec = spec_from_metadata(meta, folder / PPO_META, spec)
        act = meta.get("activation", "tanh")
        if act not in ACTIVATIONS:
            known = ", ".join(ACTIVATIONS)
            raise ValueError(f"{folder / PPO_META}: field 'activation' should be one of {known}")
        _check_obs_norm(meta.get("obs_norm"), folder / PPO_META)
        try:
            state = torch.load(weights, map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for foreign or broken files
            raise ValueError(f"cannot read policy weights {folder / PPO_WEIGHTS}: {err}") from None
        state = check_weights(state, folder / PPO_WEIGHTS)
        try:
            return cls(state, spec, activation=act, metadata=meta, obs_norm=meta.get("obs_norm"))
        except ValueError as err:
            raise ValueError(f"{folder / PPO_WEIGHTS}: {err}") from None

    def save(self, folder: str | Path, state_dict: dict[str, torch.Tensor], **metadata: Any) -> Path:
        """Write ``state_dict`` and metadata to ``folder`` (each file written atomically)."""
        return save_policy(folder, state_dict, self.spec, **{**self.metadata, **metadata})


def stack_observations(
    history: np.ndarray | None, obs: np.ndarray, starts: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """``obs`` appended to the kept ``history`` of the last ``k`` observations (rows at
    ``t == 0`` start afresh, as the VecEnv does): the new history and its flattened rows."""
    h = history
    if h is None or h.shape[0] != obs.shape[0]:
        if not starts.all():
            raise ValueError("a policy on stacked observations must see every episode from t = 0")
        h = np.empty((obs.shape[0], k, obs.shape[1]), dtype=np.float32)
    else:
        h[:, :-1] = h[:, 1:]
    h[:, -1] = obs
    h[starts] = obs[starts, None, :]
    return h, h.reshape(obs.shape[0], -1).copy()


def save_policy(
    folder: str | Path, state_dict: dict[str, torch.Tensor], spec: ModelSpec, **metadata: Any
) -> Path:
    """Save weights and metadata into ``folder``, all or nothing (with a manifest)."""
    state = {k: v.detach().cpu().clone() for k, v in state_dict.items()}
    buf = io.BytesIO()
    torch.save(state, buf)
    weights = buf.getvalue()
    meta = {
        "format": FORMAT,
        "label": "PPO",
        "model": spec.key,
        "model_spec": spec.to_dict(),
        "activation": "tanh",
        **metadata,
        "weights_sha256": sha256_bytes(weights),
    }
    text = json.dumps(meta, indent=2, default=jsonable)
    return write_folder(folder, {PPO_WEIGHTS: weights, PPO_META: text})
