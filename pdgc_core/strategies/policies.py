"""Harvest policies: vectorised maps from populations to mortalities.

A policy is any callable ``policy(pop) -> mortality`` where ``pop`` has shape
``(..., n_species)`` in natural units and the result has shape ``(..., n_harvested)``.
Parameters may carry leading axes (one policy per grid point) that broadcast against
the batch, which is how grid tuning scores thousands of policies in one pass.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import Policy
from pdgc_core.utils.lazy import needs_extras, resolve

__all__ = ["POLICY_KINDS", "CEsc", "CMort", "Policy", "PolicyKind", "Precautionary", "parse_policy"]


def _params(values: object, name: str, k: int) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim == 0:
        a = np.full(k, float(a))
    if a.shape[-1] != k:
        raise ValueError(f"{name} needs {k} value(s), one per harvested species; got {a.shape[-1]}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and non-negative, got {values!r}")
    return a


def _harvested(value: object, name: str) -> tuple[int, ...]:
    """Species indices of the harvested stocks: distinct non-negative integers."""
    try:
        h = tuple(value)  # type: ignore[call-overload]
    except TypeError:
        raise TypeError(f"{name} harvested must be a tuple of species indices, got {value!r}") from None
    if not h or not all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and i >= 0 for i in h):
        raise ValueError(f"{name} harvested must be non-negative species indices, got {value!r}")
    if len(set(h)) != len(h):
        raise ValueError(f"{name} harvested names a species twice: {value!r}")
    return tuple(int(i) for i in h)


def _harvested_pop(pop: np.ndarray, harvested: tuple[int, ...], name: str) -> np.ndarray:
    if pop.ndim == 0 or max(harvested) >= pop.shape[-1]:
        raise ValueError(
            f"{name} harvests species index {max(harvested)}, but the populations have "
            f"{pop.shape[-1] if pop.ndim else 0} species"
        )
    return pop[..., list(harvested)]


@dataclass(frozen=True, eq=False)
class CMort:
    """Constant mortality: ``M = mortality`` whatever the state."""

    mortality: np.ndarray
    label: str = "CMort"

    def __post_init__(self) -> None:
        m = np.asarray(self.mortality, dtype=float)
        _params(m, "CMort mortality", np.atleast_1d(m).shape[-1])
        if np.any(m > 1):
            raise ValueError(f"CMort mortality must lie in [0, 1], got {self.mortality!r}")
        object.__setattr__(self, "mortality", np.atleast_1d(m))

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        m = self.mortality
        return np.broadcast_to(m, np.broadcast_shapes(pop.shape[:-1], m.shape[:-1]) + m.shape[-1:])

    def scaled(self, fraction: float) -> CMort:
        """Fractional CMort: ``fraction`` times this mortality (e.g. 0.8 of the optimum)."""
        return CMort(self.mortality * float(fraction), label=f"{fraction:g} x CMort")


@dataclass(frozen=True, eq=False)
class CEsc:
    """Constant escapement: fish down to ``escapement``, ``M = max(1 - E/X, 0)``."""

    escapement: np.ndarray
    harvested: tuple[int, ...] = (0,)
    label: str = "CEsc"

    def __post_init__(self) -> None:
        object.__setattr__(self, "harvested", _harvested(self.harvested, "CEsc"))
        e = _params(self.escapement, "CEsc escapement", len(self.harvested))
        object.__setattr__(self, "escapement", e)

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        x = _harvested_pop(pop, self.harvested, "CEsc")
        shape = np.broadcast_shapes(x.shape, self.escapement.shape)
        ratio = np.divide(self.escapement, x, out=np.ones(shape), where=x > self.escapement)
        return np.subtract(1.0, ratio, out=ratio)


@dataclass(frozen=True, eq=False)
class Precautionary:
    """Piecewise-linear harvest control rule (the "hockey stick" of US fisheries).

    ``M = 0`` below ``lower`` biomass, rises linearly to ``fmax`` at ``upper``, and stays
    at ``fmax`` above; one rule per harvested species (scalars apply to all).
    """

    lower: np.ndarray
    upper: np.ndarray
    fmax: np.ndarray
    harvested: tuple[int, ...] = (0,)
    label: str = "Precautionary"

    def __post_init__(self) -> None:
        object.__setattr__(self, "harvested", _harvested(self.harvested, "Precautionary"))
        k = len(self.harvested)
        lo = _params(self.lower, "precautionary lower biomass", k)
        hi = _params(self.upper, "precautionary upper biomass", k)
        f = _params(self.fmax, "precautionary maximum mortality", k)
        if np.any(hi < lo):
            raise ValueError("precautionary upper biomass must be >= lower biomass")
        if np.any(f > 1):
            raise ValueError("precautionary maximum mortality must lie in [0, 1]")
        for name, v in (("lower", lo), ("upper", hi), ("fmax", f)):
            object.__setattr__(self, name, v)

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        x = _harvested_pop(pop, self.harvested, "Precautionary")
        width = self.upper - self.lower
        with np.errstate(divide="ignore", invalid="ignore"):
            ramp = np.where(width > 0, (x - self.lower) / width, (x > self.lower) * 1.0)
        return self.fmax * np.clip(ramp, 0.0, 1.0)


def _numbers(args: str, kind: str) -> list[float]:
    try:
        return [float(v) for v in args.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"policy '{kind}:{args}': values must be comma-separated numbers") from None


def _build_cmort(args: str, spec: ModelSpec) -> Policy:
    body, _, frac = args.partition("@")
    policy = CMort(_params(_numbers(body, "cmort"), "CMort mortality", spec.n_harvested))
    if not frac:
        return policy
    try:
        fraction = float(frac)
    except ValueError:
        raise ValueError(f"policy 'cmort:{args}': the fraction after @ must be a number") from None
    return policy.scaled(fraction)


def _build_cesc(args: str, spec: ModelSpec) -> Policy:
    e = _params(_numbers(args, "cesc"), "CEsc escapement", spec.n_harvested)
    return CEsc(e, harvested=spec.harvested)


def _build_precautionary(args: str, spec: ModelSpec) -> Policy:
    v = _numbers(args, "precautionary")
    if len(v) != 3:
        raise ValueError(f"policy 'precautionary:{args}' needs three numbers: LOWER,UPPER,FMAX")
    return Precautionary(*v, harvested=spec.harvested)


Builder = Callable[[str, ModelSpec], Policy]


@dataclass(frozen=True)
class PolicyKind:
    """One row of :data:`POLICY_KINDS`: how ``KIND:ARGS`` is written and what builds it."""

    usage: str  # the text form, e.g. "cmort:M[,M][@FRACTION]"
    builder: Builder | str  # builder(args, spec) -> Policy, or "module:attr" of one (lazy)
    summary: str = ""

    def build(self, kind: str, args: str, spec: ModelSpec) -> Policy:
        what = f"policy kind {kind!r}"
        builder = resolve(self.builder, what) if isinstance(self.builder, str) else self.builder
        with needs_extras(what):
            return builder(args, spec)


# Every policy kind that parse_policy and the command line know. The RL kinds name their
# builder as "module:attr", imported on first use, so that torch loads only when such a
# policy is asked for. To add a kind: write ``build(args: str, spec: ModelSpec) -> Policy``
# (raise ValueError with a one-line message on bad ARGS) in its own module and add one
# row here, e.g. ``"optimal": PolicyKind("optimal:pretrained|DIR", "pdgc_core.optimal.policy:build_optimal",
# "...")``; nothing registers itself anywhere else.
POLICY_KINDS: Mapping[str, PolicyKind] = MappingProxyType(
    {
        "cmort": PolicyKind("cmort:M[,M][@FRACTION]", _build_cmort, "constant mortality"),
        "cesc": PolicyKind("cesc:E[,E]", _build_cesc, "constant escapement"),
        "precautionary": PolicyKind(
            "precautionary:LOWER,UPPER,FMAX", _build_precautionary, "piecewise-linear control rule"
        ),
        "ppo": PolicyKind("ppo:DIR|pretrained[@S]", "pdgc_core.rl.pretrained:build_ppo", "trained PPO agent"),
        "gp": PolicyKind("gp:DIR|pretrained[@S]", "pdgc_core.rl.pretrained:build_gp", "PPO smoothed by a GP"),
        "ppo-t": PolicyKind(
            "ppo-t:DIR|pretrained", "pdgc_core.rl.pretrained:build_ppo_t", "PPO that also sees the step t/200"
        ),
        "agent": PolicyKind(
            "agent:DIR|pretrained[@S]",
            "pdgc_core.rl.shipped:build_agent_policy",
            "a trained agent of any algorithm (pdgc train --algo ppo|sac|td3|tqc|recurrent-ppo); "
            "pretrained: the best learned agent shipped for the model",
        ),
        "optimal": PolicyKind(
            "optimal:DIR|pretrained",
            "pdgc_core.optimal.policy:load_optimal",
            "the optimal policy by dynamic programming (pdgc optimal)",
        ),
    }
)


def parse_policy(spec_text: str, model: str | ModelSpec) -> Policy:
    """Build a policy from text ``KIND:ARGS``, one of :data:`POLICY_KINDS`: ``cmort:0.26,0.26``,
    ``cmort:0.26,0.26@0.8`` (80 %), ``cesc:0.38,0.52``, ``precautionary:LOWER,UPPER,FMAX``,
    ``ppo:DIR``, ``ppo:pretrained``, ``gp:DIR``, ``gp:pretrained``, ``ppo-t:pretrained``
    (time-aware PPO), ``agent:DIR`` (any algorithm's agent), ``optimal:DIR`` (a ``pdgc
    optimal`` folder), ``optimal:pretrained``."""
    spec = make_model(model)
    kind, sep, args = str(spec_text).partition(":")
    kind = kind.strip().lower()
    if not sep or kind not in POLICY_KINDS:
        known = ", ".join(k.usage for k in POLICY_KINDS.values())
        raise ValueError(f"bad policy {spec_text!r}; expected one of {known}")
    return POLICY_KINDS[kind].build(kind, args.strip(), spec)
