"""A trained agent of any algorithm as a plain batch policy, saved without pickles: the one
actor class and the one folder format.

``agent.pt`` holds the deterministic actor as named tensors (``layer<i>.weight/bias``, and
``lstm.*`` for RecurrentPPO; loaded with ``torch.load(weights_only=True)``), ``agent.json``
what they mean (algorithm, activation, time feature, stack, observation standardisation,
model, preset, score, command), ``manifest.json`` the checksums: one all-or-nothing save
(:func:`pdgc_core.core.artifacts.write_folder`). Loading needs neither SB3 nor sb3-contrib.

PPO folders of the first format (``policy.pt``: SB3's actor-critic ``state_dict``,
``policy.json``: format ``pdgc-ppo-1``; the agents shipped with the package) load into the
same :class:`AgentPolicy`: SB3's names are read as layers (:func:`ppo_layers`) and the
algorithm is PPO. Nothing writes that format any more.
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

from pdgc_core.core.artifacts import (
    format_kind,
    jsonable,
    read_manifest,
    read_metadata,
    require,
    saved_kind,
    spec_from_metadata,
    write_folder,
)
from pdgc_core.core.clock import clock_inputs, clock_setting, clock_width
from pdgc_core.core.models import ModelSpec
from pdgc_core.core.simulate import batch_mortalities, batch_populations
from pdgc_core.rl.algos.registry import ALGORITHMS
from pdgc_core.rl.filenames import AGENT_FORMAT, AGENT_META, AGENT_WEIGHTS, PPO_FORMAT, PPO_META, PPO_WEIGHTS
from pdgc_core.rl.presets import ACTIVATIONS, activation_class
from pdgc_core.rl.vecenv import action_to_mortality
from pdgc_core.utils.files import sha256_bytes, sha256_file

__all__ = ["AgentPolicy", "agent_label", "build_agent", "check_ppo_state_dict", "load_agent"]
__all__ += ["ppo_layers", "save_agent", "stack_observations"]

SQUASHED = ("sac", "td3", "tqc")  # actors that end in tanh


def agent_label(algo: str, time_feature: bool | str = False, stack: int = 1) -> str:
    """The agent's name in tables and figures: ``PPO``, ``PPO (time-aware)`` (the clock t/T),
    ``PPO (time-aware, left)`` (another clock), ``SAC (last 4 observations)`` ..."""
    base = ALGORITHMS[algo].label
    if stack > 1:
        return f"{base} (last {stack} observations)"
    kind = clock_setting(time_feature)
    if kind is False:
        return base
    return f"{base} (time-aware)" if kind is True else f"{base} (time-aware, {kind})"


class AgentPolicy:
    """A trained agent of any algorithm as a batch policy: populations -> mortalities.

    ``obs = clip(pop / 4, 0, 1)`` as float32 (then ``min(t/200, 1)`` for a time-feature
    agent, then the last ``k`` observations for a stacked one, then the saved
    standardisation), the actor's hidden layers and head, ``tanh`` for SAC, TD3 and TQC
    (squashed actors), a clip to [-1, 1], then ``M = (a + 1) / 2``: what SB3's
    ``predict(deterministic=True)`` does on :class:`~pdgc_core.rl.vecenv.FisheryVecEnv`.

    A time-feature, stacked or RecurrentPPO agent is ``time_aware``: the simulator calls it
    as ``policy(pop, t)``. A stacked agent keeps its last ``k`` observations between calls,
    starting an episode's history where ``t == 0``. RecurrentPPO's actor keeps one LSTM
    state per row of the batch, reset to zero where ``t == 0`` (as SB3 does at
    ``episode_start``); a call with a batch of another size starts every row afresh, and a
    call without ``t`` (e.g. on the GP's grid points) reads every row as an episode's first
    step from a zero state and keeps no state.
    """

    time_aware = False

    def __init__(
        self, weights: Mapping[str, torch.Tensor], spec: ModelSpec, metadata: Mapping[str, Any]
    ) -> None:
        self.spec, self.metadata = spec, dict(metadata)
        self.algo = str(self.metadata["algo"])
        self.time_feature = clock_setting(self.metadata.get("time_feature", False))
        self.stack = int(self.metadata.get("stack", 1))
        self.recurrent = self.algo == "recurrent-ppo"
        self.time_aware = bool(self.time_feature) or self.recurrent or self.stack > 1
        self.label = agent_label(self.algo, self.time_feature, self.stack)
        self._history: np.ndarray | None = None
        self._state: tuple[torch.Tensor, torch.Tensor] | None = None
        self.net, head = _network(weights, self.metadata.get("activation", "tanh"), self.algo in SQUASHED)
        self.lstm = _lstm(weights) if self.recurrent else None
        n_in = self.lstm.input_size if self.lstm is not None else self.net[0].in_features
        n_obs = (self.spec.n_species + clock_width(self.time_feature)) * self.stack
        if (n_in, head.out_features) != (n_obs, self.spec.n_harvested):
            what = "inputs" if self.time_aware else "populations"
            raise ValueError(
                f"{self.label} agent maps {n_in} {what} to {head.out_features} mortalities; "
                f"{self.spec.name} needs {n_obs} -> {self.spec.n_harvested}"
                + (" (populations and time)" if self.time_feature else "")
            )
        self.obs_norm = self.metadata.get("obs_norm")
        if self.obs_norm is not None:
            self._mean = np.asarray(self.obs_norm["mean"], dtype=float)
            self._scale = np.sqrt(
                np.asarray(self.obs_norm["var"], dtype=float) + float(self.obs_norm["epsilon"])
            )
            if self._mean.shape != (n_obs,) or self._scale.shape != (n_obs,):
                raise ValueError(f"observation normalisation needs {n_obs} means and variances")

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
                [obs, clock_inputs(steps[:, 0], self.spec.max_steps, self.time_feature)], axis=1
            )
        if self.stack > 1:
            self._history, obs = stack_observations(self._history, obs, steps[:, 0] == 0, self.stack)
        if self.obs_norm is not None:  # as SB3's VecNormalize: float64 arithmetic, then float32
            clip = float(self.obs_norm["clip"])
            obs = np.clip((obs - self._mean) / self._scale, -clip, clip).astype(np.float32)
        return obs

    def __call__(self, pop: np.ndarray, t: Any = None) -> np.ndarray:
        pop = batch_populations(self.spec, pop)
        x = torch.from_numpy(self.observe(pop, t))
        with torch.no_grad():
            if self.lstm is not None:
                x = self._recurrent(x, t)
            a = self.net(x).numpy()
        return batch_mortalities(self.spec, pop, action_to_mortality(np.clip(a, -1.0, 1.0)).astype(float))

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
        """The agent saved in ``folder`` (either format); ``spec``, the model the caller
        holds, must be the recorded one (default: resolved from the file)."""
        weights, meta, where, path = _read(Path(folder))
        spec = spec_from_metadata(meta, where, spec)
        try:
            return cls(weights, spec, meta)
        except (KeyError, RuntimeError, ValueError) as err:
            raise ValueError(f"{path}: {err}") from None


def _network(
    weights: Mapping[str, torch.Tensor], activation: str, squashed: bool
) -> tuple[nn.Sequential, nn.Linear]:
    """The actor's feed-forward part (hidden layers with ``activation``, the head and, for a
    squashed actor, torch's tanh: numpy's differs in the last bit) and its head."""
    act = activation_class(activation)
    n = 0
    while f"layer{n}.weight" in weights:
        n += 1
    if n == 0:
        raise ValueError("the agent's weights hold no layers")
    mods: list[nn.Module] = []
    lin: nn.Linear | None = None
    for i in range(n):
        w = weights[f"layer{i}.weight"]
        if lin is not None and w.shape[1] != lin.out_features:
            raise ValueError(
                f"layer{i} takes {w.shape[1]} inputs, not the {lin.out_features} of layer{i - 1}"
            )
        lin = nn.Linear(w.shape[1], w.shape[0])
        lin.load_state_dict({"weight": w, "bias": weights[f"layer{i}.bias"]})
        mods += [lin] if i == n - 1 else [lin, act()]
    if squashed:
        mods.append(nn.Tanh())
    assert lin is not None
    return nn.Sequential(*mods).eval(), lin


def _lstm(weights: Mapping[str, torch.Tensor]) -> nn.LSTM:
    """RecurrentPPO's actor LSTM from its ``lstm.*`` tensors."""
    lw = {k.removeprefix("lstm."): v for k, v in weights.items() if k.startswith("lstm.")}
    layers = sum(1 for k in lw if k.startswith("weight_ih_l"))
    lstm = nn.LSTM(lw["weight_ih_l0"].shape[1], lw["weight_hh_l0"].shape[1], num_layers=layers)
    lstm.load_state_dict(lw)
    return lstm.eval()


# -- reading a folder ----------------------------------------------------------------------------
_FILES = {AGENT_FORMAT: (AGENT_META, AGENT_WEIGHTS), PPO_FORMAT: (PPO_META, PPO_WEIGHTS)}


def _saved_format(folder: Path) -> str:
    """The format of the agent in ``folder``: by its metadata file, else (a save interrupted
    after its manifest) by the kind its manifest names."""
    for fmt, (meta, _) in _FILES.items():
        if (folder / meta).is_file():
            return fmt
    kind = saved_kind(folder)
    for fmt in _FILES:
        if kind == format_kind(fmt):
            return fmt
    raise FileNotFoundError(f"no saved agent in {folder}: neither {AGENT_META} nor {PPO_META} is there")


def _read(folder: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any], Path, Path]:
    """The checked weights (as layers) and metadata (with its ``algo``) of the agent saved in
    ``folder``, and the paths of its metadata and weights files."""
    fmt = _saved_format(folder)
    meta_name, weights_name = _FILES[fmt]
    paths = read_manifest(folder, [meta_name, weights_name])
    meta = read_metadata(folder, fmt, meta_name, path=paths[meta_name])
    where, path = folder / meta_name, paths[weights_name]
    # a first-format folder from before checksums were recorded has none to compare
    if (fmt == AGENT_FORMAT or meta.get("weights_sha256")) and sha256_file(path) != meta.get(
        "weights_sha256"
    ):
        raise ValueError(f"{path} does not match {where} (checksum differs)")
    if fmt == PPO_FORMAT:
        meta["algo"] = "ppo"
        hyper = meta.get("hyperparameters")
        if isinstance(hyper, dict) and "activation" in hyper:  # the top level always said tanh
            meta["activation"] = hyper["activation"]
    if meta.get("algo") not in ALGORITHMS:
        raise ValueError(f"{where}: field 'algo' should be one of {', '.join(ALGORITHMS)}")
    if meta.get("activation", "tanh") not in ACTIVATIONS:
        raise ValueError(f"{where}: field 'activation' should be one of {', '.join(ACTIVATIONS)}")
    _check_obs_norm(meta.get("obs_norm"), where)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for foreign or broken files
        raise ValueError(
            f"cannot read {'agent' if fmt == AGENT_FORMAT else 'policy'} weights {path}: {err}"
        ) from None
    if fmt == PPO_FORMAT:
        return ppo_layers(check_ppo_state_dict(state, path)), meta, where, path
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path} does not hold named tensors")
    _check_finite(state, path)
    return state, meta, where, path


def _check_obs_norm(obs_norm: Any, path: Path) -> None:
    if obs_norm is None:
        return
    where = f"{path} (obs_norm)"
    require({"obs_norm": obs_norm}, {"obs_norm": dict}, path)
    require(obs_norm, {"mean": list, "var": list, "clip": float, "epsilon": float}, where)
    for key in ("mean", "var"):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obs_norm[key]):
            raise ValueError(f"{where}: field {key!r} should be a list of numbers")


def _check_finite(state: Mapping[str, torch.Tensor], path: Path) -> None:
    if not all(torch.isfinite(t).all() for t in state.values() if t.is_floating_point()):
        raise ValueError(f"{path} holds NaN or infinite weights")


def check_ppo_state_dict(state: Any, path: Path) -> dict[str, torch.Tensor]:
    """Refuse a torch file that is not an SB3 actor-critic ``state_dict`` (a first-format
    PPO folder's weights, a PPO checkpoint's policy)."""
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
    _check_finite(state, path)
    return state


def ppo_layers(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """SB3's PPO actor (``mlp_extractor.policy_net.<2i>`` then ``action_net``) as the layers
    ``layer<i>`` of :class:`AgentPolicy`; the critic is dropped."""
    out, i = {}, 0
    while f"mlp_extractor.policy_net.{2 * i}.weight" in state:
        for part in ("weight", "bias"):
            out[f"layer{i}.{part}"] = state[f"mlp_extractor.policy_net.{2 * i}.{part}"]
        i += 1
    out[f"layer{i}.weight"], out[f"layer{i}.bias"] = state["action_net.weight"], state["action_net.bias"]
    return out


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


# -- saving, loading, the policy kind -----------------------------------------------------------
def save_agent(
    folder: str | Path, weights: Mapping[str, torch.Tensor], spec: ModelSpec, **metadata: Any
) -> Path:
    """Save an agent's actor and metadata into ``folder``, all or nothing (with a manifest);
    ``metadata`` names its ``algo`` (and its ``time_feature``, ``stack``, ``activation``,
    ``obs_norm`` ...); the label is written from them."""
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().clone() for k, v in weights.items()}, buf)
    data = buf.getvalue()
    label = agent_label(metadata["algo"], metadata.get("time_feature", False), int(metadata.get("stack", 1)))
    meta = {
        "format": AGENT_FORMAT,
        "label": label,
        "model": spec.key,
        "model_spec": spec.to_dict(),
        **metadata,
    }
    meta["weights_sha256"] = sha256_bytes(data)
    return write_folder(
        folder, {AGENT_WEIGHTS: data, AGENT_META: json.dumps(meta, indent=2, default=jsonable)}
    )


def load_agent(folder: str | Path, spec: ModelSpec | None = None) -> AgentPolicy:
    """Any saved agent: a folder of ``pdgc train`` (any ``--algo``) or a first-format PPO one."""
    return AgentPolicy.load(folder, spec)


def build_agent(args: str, spec: ModelSpec) -> AgentPolicy:
    """Builder of the ``agent:DIR`` policy kind (any algorithm)."""
    if not args:
        raise ValueError("policy 'agent:' needs a folder written by 'pdgc train' (any --algo)")
    policy = load_agent(args)
    if (policy.spec.key, policy.spec.variant) != (spec.key, spec.variant):
        raise ValueError(f"policy in {args} was trained on {policy.spec.name}, not {spec.name}")
    return policy
