"""Harvest policies: vectorised maps from populations to mortalities.

A policy is any callable ``policy(pop) -> mortality`` where ``pop`` has shape
``(..., n_species)`` in natural units and the result has shape ``(..., n_harvested)``.
Parameters may carry leading axes (one policy per grid point) that broadcast against
the batch, which is how grid tuning scores thousands of policies in one pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .models import ModelSpec, make_model

__all__ = ["CEsc", "CMort", "Policy", "Precautionary", "parse_policy", "register_policy_kind"]


@runtime_checkable
class Policy(Protocol):
    label: str

    def __call__(self, pop: np.ndarray) -> np.ndarray: ...


def _params(values: object, name: str, k: int) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim == 0:
        a = np.full(k, float(a))
    if a.shape[-1] != k:
        raise ValueError(f"{name} needs {k} value(s), one per harvested species; got {a.shape[-1]}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and non-negative, got {values!r}")
    return a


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
        e = _params(self.escapement, "CEsc escapement", len(self.harvested))
        object.__setattr__(self, "escapement", e)

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        x = pop[..., list(self.harvested)]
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
        x = pop[..., list(self.harvested)]
        width = self.upper - self.lower
        with np.errstate(divide="ignore", invalid="ignore"):
            ramp = np.where(width > 0, (x - self.lower) / width, (x > self.lower) * 1.0)
        return self.fmax * np.clip(ramp, 0.0, 1.0)


# Further policy kinds (ppo, gp) register themselves here: kind -> builder(args, spec).
_KINDS: dict[str, Callable[[str, ModelSpec], Policy]] = {}


def register_policy_kind(kind: str, builder: Callable[[str, ModelSpec], Policy]) -> None:
    """Make ``kind:ARGS`` usable in :func:`parse_policy` and on the command line."""
    _KINDS[kind] = builder


def _numbers(args: str, kind: str) -> list[float]:
    try:
        return [float(v) for v in args.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"policy '{kind}:{args}': values must be comma-separated numbers") from None


def _build_cmort(args: str, spec: ModelSpec) -> Policy:
    body, _, frac = args.partition("@")
    policy = CMort(_params(_numbers(body, "cmort"), "CMort mortality", spec.n_harvested))
    return policy.scaled(float(frac)) if frac else policy


def _build_cesc(args: str, spec: ModelSpec) -> Policy:
    e = _params(_numbers(args, "cesc"), "CEsc escapement", spec.n_harvested)
    return CEsc(e, harvested=spec.harvested)


def _build_precautionary(args: str, spec: ModelSpec) -> Policy:
    v = _numbers(args, "precautionary")
    if len(v) != 3:
        raise ValueError(f"policy 'precautionary:{args}' needs three numbers: LOWER,UPPER,FMAX")
    return Precautionary(*v, harvested=spec.harvested)


_KINDS.update({"cmort": _build_cmort, "cesc": _build_cesc, "precautionary": _build_precautionary})


def _load_rl() -> None:
    try:
        import pdgc_core.rl  # noqa: F401  (registers the ppo and gp kinds)
    except ImportError as err:
        raise ValueError(f"ppo/gp policies need the RL extra (pip install 'pdgc[rl]'): {err}") from None


def parse_policy(spec_text: str, model: str | ModelSpec) -> Policy:
    """Build a policy from text: ``cmort:0.26,0.26``, ``cmort:0.26,0.26@0.8`` (80 %),
    ``cesc:0.38,0.52``, ``precautionary:LOWER,UPPER,FMAX``, and kinds registered later
    (``ppo:DIR``, ``gp:DIR``, ``ppo:pretrained``)."""
    spec = make_model(model)
    kind, sep, args = str(spec_text).partition(":")
    kind = kind.strip().lower()
    if kind in ("ppo", "gp") and kind not in _KINDS:
        _load_rl()
    if not sep or kind not in _KINDS:
        known = ", ".join(f"{k}:..." for k in _KINDS)
        raise ValueError(f"bad policy {spec_text!r}; expected one of {known}")
    return _KINDS[kind](args.strip(), spec)
