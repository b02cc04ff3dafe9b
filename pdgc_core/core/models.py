"""The four fishery models of the study and their variants, as data.

A :class:`ModelSpec` says everything the dynamics need: which growth form, which species
are harvested, parameter values, time-dependent parameter schedules, noise form, start
state and episode rules. The equations themselves live once, in :mod:`pdgc_core.core.dynamics`.

Model card (defaults follow the computation behind the published numbers; where the
paper's text differs this is noted and the text's form is an option)
-----------------------------------------------------------------------------------------
Model 1, one species, one fishery (May 1977 tipping point)::

    X <- X + r X (1 - X/K) - beta X^2 / (c^2 + X^2) + sigma X xi,   X <- max(X, 0)

    r = K = 1, beta = 0.25 (the paper's beta*H), c = 0.1, sigma = 0.05, X0 = 0.7.

Models 2-4, three species (X, Y compete and are eaten by Z), simultaneous update::

    X <- X + r_X X (1 - X/K_X) - beta Z X^2/(c^2 + X^2) - c_XY X Y + sigma_X X xi_X
    Y <- Y + r_Y Y (1 - Y/K_Y) - D beta Z Y^2/(c^2 + Y^2) - c_XY X Y + sigma_Y Y xi_Y
    Z <- Z + alpha [ Z (b (X + D Y) - d_Z) + sigma_Z Z xi_Z ]

    r_X = K_X = r_Y = K_Y = 1, beta = 0.3, c = 0.3, c_XY = 0.1, b = 0.1, D = 1.1,
    d_Z = 0.1, alpha = 1, sigma_X = sigma_Y = sigma_Z = 0.1, (X0, Y0, Z0) = (0.5, 0.5, 0.7).

Model 2 harvests X; Model 3 harvests X and Y; Model 4 is Model 3 with
r_X(t) = r_X max(1 - t/200, 1/2), t the 0-based step index.

Differences from the paper's text:

* Noise is multiplicative (sigma N xi). The text states additive Gaussian noise of
  variance 0.05; ``noise="additive"`` gives that form (sigma = sqrt(0.05) for Models 2-4
  unless the sigmas are set by name).
* Model 1 uses sigma = 0.05 (the published runs), not the code's usual 0.1.
* The near-extinction penalty is -100/(t+1) with t 0-based; the text writes -100/t.
* Every species is clipped at zero after growth (the text leaves negative values open).
* Every reset jitters each species by N(0, 0.02^2) in natural units.

Measurement and implementation noise (Sethi et al. 2005; off by default): with
``obs_noise = s_m > 0`` the manager sees ``N_obs = N exp(s_m e - s_m^2/2)`` per species
(``obs_form="lognormal"``, unbiased and positive; ``"normal"`` gives ``max(N (1 + s_m e), 0)``);
with ``impl_noise = s_i > 0`` the realised mortality is ``min(M exp(s_i e' - s_i^2/2), 1)``
per harvested species. ``e`` and ``e'`` are standard normals from their own streams, so the
process noise of an episode is the same at every noise level.

Variants (the study's code; each is the three-species system with one change): see
:data:`VARIANTS`. A species forced abiotically (YABIOTIC) is not a population and is left
out of the near-extinction check.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pdgc_core.utils.checks import check_int

__all__ = [
    "MODELS",
    "MODEL_KEYS",
    "VARIANTS",
    "ModelSpec",
    "Schedule",
    "check_noise_level",
    "list_models",
    "make_model",
    "spec_from_dict",
]

STEP_LIMIT = 200
OBS_BOUND = 4.0


@dataclass(frozen=True)
class Schedule:
    """A time-dependent parameter: ``value(t) = base * factor(t)``, t the 0-based step.

    Kinds (``span``, ``floor``, ``cap``, ``amplitude``, ``period``, ``power`` as needed):

    * ``"decline"``: ``max(1 - t/span, floor)``
    * ``"growth"``: ``min(1 + t/span, cap)`` (``cap`` may be ``inf``)
    * ``"toward_one"``: ``value = base - t |base - 1| / span`` (not a factor)
    * ``"sine"``: ``(1 + amplitude sin(2 pi t / period)) ** power``
    """

    param: str
    kind: str
    span: float = 100.0
    floor: float = 0.0
    cap: float = math.inf
    amplitude: float = 0.1
    period: float = 50.0
    power: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("decline", "growth", "toward_one", "sine"):
            raise ValueError(f"unknown schedule kind {self.kind!r} for parameter {self.param!r}")

    def __call__(self, base: float, t: np.ndarray | int) -> np.ndarray | float:
        t = np.asarray(t, dtype=float)
        if self.kind == "decline":
            return base * np.maximum(1.0 - t / self.span, self.floor)
        if self.kind == "growth":
            return base * np.minimum(1.0 + t / self.span, self.cap)
        if self.kind == "toward_one":
            return base - t * abs(base - 1.0) / self.span
        return base * (1.0 + self.amplitude * np.sin(2 * np.pi * t / self.period)) ** self.power


RX_DRIFT = Schedule("r_X", "decline", span=200.0, floor=0.5)

THREE_SPECIES_PARAMS: dict[str, float] = {
    "r_X": 1.0,
    "K_X": 1.0,
    "r_Y": 1.0,
    "K_Y": 1.0,
    "beta": 0.3,
    "c": 0.3,
    "c_XY": 0.1,
    "b": 0.1,
    "D": 1.1,
    "d_Z": 0.1,
    "alpha": 1.0,
    "sigma_X": 0.1,
    "sigma_Y": 0.1,
    "sigma_Z": 0.1,
}
MAY_PARAMS: dict[str, float] = {"r": 1.0, "K": 1.0, "beta": 0.25, "c": 0.1, "sigma": 0.05}

# Parameters that divide or set a scale: zero would make the equations undefined.
POSITIVE = {"K", "K_X", "K_Y", "c"}


@dataclass(frozen=True)
class ModelSpec:
    """Everything that defines one fishery MDP; build it with :func:`make_model`."""

    key: str
    name: str
    growth: str  # "may" or "three_species"
    harvested: tuple[int, ...]
    params: Mapping[str, float]
    schedules: tuple[Schedule, ...] = ()
    variant: str | None = None
    competition: str = "lotka_volterra"  # or "carrying_capacity" (KLIMIT)
    abiotic_y: bool = False
    abiotic_z: bool = False
    noise: str = "multiplicative"
    x0: tuple[float, ...] = (0.7,)
    init_sd: float = 0.02
    threshold: float = 0.05
    penalty: float = 100.0
    max_steps: int = STEP_LIMIT
    obs_bound: float = OBS_BOUND
    stationary: bool = True
    obs_noise: float = 0.0  # s_m: lognormal measurement error of every species' estimate
    impl_noise: float = 0.0  # s_i: lognormal implementation error of every chosen mortality
    obs_form: str = "lognormal"  # or "normal": N (1 + s_m e), clipped at 0
    description: str = ""
    overrides: Mapping[str, Any] = field(default_factory=dict)

    @property
    def species(self) -> tuple[str, ...]:
        return ("X",) if self.growth == "may" else ("X", "Y", "Z")

    @property
    def n_species(self) -> int:
        return len(self.species)

    @property
    def noisy(self) -> bool:
        """Whether the manager sees estimates or the harvest misses its target."""
        return self.obs_noise > 0 or self.impl_noise > 0

    @property
    def n_harvested(self) -> int:
        return len(self.harvested)

    @property
    def harvested_names(self) -> tuple[str, ...]:
        return tuple(self.species[i] for i in self.harvested)

    @property
    def checked(self) -> tuple[int, ...]:
        """Species that take part in the near-extinction check."""
        return tuple(i for i in range(self.n_species) if not (i == 1 and self.abiotic_y))

    def params_at(self, t: np.ndarray | int) -> dict[str, Any]:
        """Parameter values at 0-based step(s) ``t`` (arrays where a schedule applies)."""
        values: dict[str, Any] = dict(self.params)
        for s in self.schedules:
            values[s.param] = s(self.params[s.param], t)
        return values

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description, enough to rebuild with :func:`spec_from_dict`."""
        return {"model": self.key, "variant": self.variant, **dict(self.overrides)}

    def describes(self, recorded: Mapping[str, Any]) -> bool:
        """Whether ``recorded`` (a saved :meth:`to_dict`) describes this model, read as JSON."""
        mine = json.loads(json.dumps(self.to_dict(), default=lambda v: v.tolist()))
        return mine == {"variant": None, **recorded}


def _model(key: str, name: str, **kw: Any) -> ModelSpec:
    return ModelSpec(key=key, name=name, **kw)


MODELS: dict[str, ModelSpec] = {
    "model1": _model(
        "model1",
        "Model 1",
        growth="may",
        harvested=(0,),
        params=MAY_PARAMS,
        x0=(0.7,),
        description="one species, one fishery (May tipping point)",
    ),
    "model2": _model(
        "model2",
        "Model 2",
        growth="three_species",
        harvested=(0,),
        params=THREE_SPECIES_PARAMS,
        x0=(0.5, 0.5, 0.7),
        description="three species, one fishery (X)",
    ),
    "model3": _model(
        "model3",
        "Model 3",
        growth="three_species",
        harvested=(0, 1),
        params=THREE_SPECIES_PARAMS,
        x0=(0.5, 0.5, 0.7),
        description="three species, two fisheries (X and Y)",
    ),
    "model4": _model(
        "model4",
        "Model 4",
        growth="three_species",
        harvested=(0, 1),
        params=THREE_SPECIES_PARAMS,
        schedules=(RX_DRIFT,),
        x0=(0.5, 0.5, 0.7),
        stationary=False,
        description="three species, two fisheries, r_X drifting down",
    ),
}
MODEL_KEYS = tuple(MODELS)  # "model1" ... "model4", in the paper's order

# Each variant: extra schedules and/or a change of growth form, applied to Models 2-4.
VARIANTS: dict[str, dict[str, Any]] = {
    "V0DRIFT": {"schedules": (Schedule("c", "decline", span=150.0, floor=1 / 3),)},
    "DDRIFT": {"schedules": (Schedule("D", "toward_one", span=100.0),)},
    "BETADRIFT": {"schedules": (Schedule("beta", "growth", span=100.0),)},
    "CVDRIFT": {"schedules": (Schedule("c_XY", "growth", span=100.0, cap=2.0),)},
    "KFLUC": {"schedules": (Schedule("K_X", "sine"),)},
    # the study made c^2 fluctuate; on c that is the square root of the same factor
    "COUPLFLUC": {"schedules": (Schedule("c", "sine", power=0.5),)},
    "COMPFLUC": {"schedules": (Schedule("c_XY", "sine"),)},
    "KLIMIT": {"competition": "carrying_capacity"},
    "KLIMIT_RXDRIFT": {"competition": "carrying_capacity", "schedules": (RX_DRIFT,)},
    "YABIOTIC": {"abiotic_y": True},
    "ZABIOTIC": {"abiotic_z": True},
}

EPISODE_SETTINGS = ("x0", "init_sd", "threshold", "penalty", "max_steps")
NOISE_DEFAULTS: dict[str, Any] = {"obs_noise": 0.0, "impl_noise": 0.0, "obs_form": "lognormal"}
NOISE_SETTINGS = tuple(NOISE_DEFAULTS)
OBS_FORMS = ("lognormal", "normal")


def list_models() -> list[dict[str, Any]]:
    """One row per model: key, name, species, harvested species, stationary, variants."""
    rows = []
    for spec in MODELS.values():
        rows.append(
            {
                "model": spec.key,
                "name": spec.name,
                "description": spec.description,
                "species": "".join(spec.species),
                "harvested": "".join(spec.harvested_names),
                "stationary": spec.stationary,
                "variants": "" if spec.growth == "may" else " ".join(VARIANTS),
            }
        )
    return rows


def _resolve_key(model: str) -> str:
    key = str(model).lower().replace(" ", "").replace("-", "").replace("_", "")
    if key.isdigit():
        key = "model" + key
    if key not in MODELS:
        raise ValueError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")
    return key


def _check_number(name: str, value: Any, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"parameter {name!r} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"parameter {name!r} must be finite, got {value}")
    if value < 0 or (positive and value == 0):
        bound = "> 0" if positive else ">= 0"
        raise ValueError(f"parameter {name!r} must be {bound}, got {value}")
    return value


def make_model(
    model: str | ModelSpec = "model1",
    variant: str | None = None,
    *,
    noise: str = "multiplicative",
    **overrides: Any,
) -> ModelSpec:
    """Build a validated :class:`ModelSpec`.

    ``model`` is ``"model1"`` ... ``"model4"`` (also ``"Model 3"`` or ``3``); ``variant``
    one of :data:`VARIANTS` (Models 2-4); ``noise`` ``"multiplicative"`` (default) or
    ``"additive"`` (the paper's text). Any dynamic parameter (``beta=0.28``) or episode
    setting (``x0``, ``init_sd``, ``threshold``, ``penalty``, ``max_steps``) is overridable
    by name; bad names and values raise :class:`ValueError` naming the parameter.

    This is the door for model names: a public function that accepts ``str | ModelSpec``
    calls it once and passes the :class:`ModelSpec` inward (``make_model(spec)`` with no
    changes returns ``spec`` itself); internal functions take a ``ModelSpec`` only.
    """
    if isinstance(model, ModelSpec):
        if variant is None and noise == "multiplicative" and not overrides:
            return model
        # a change of a resolved model: rebuilt from its key, no name looked up
        merged = {**model.overrides, **overrides}
        noise = merged.pop("noise", noise if noise != "multiplicative" else model.noise)
        return _build(MODELS[model.key], variant or model.variant, noise, merged)
    return _build(MODELS[_resolve_key(model)], variant, noise, overrides)


def _build(base: ModelSpec, variant: str | None, noise: str, overrides: Mapping[str, Any]) -> ModelSpec:
    """``base`` (a row of :data:`MODELS`) with a variant, a noise form and overrides."""
    changes: dict[str, Any] = {}
    if variant is not None:
        vkey = str(variant).upper()
        if vkey not in VARIANTS:
            raise ValueError(f"unknown variant {variant!r}; choose one of {', '.join(VARIANTS)}")
        if base.growth == "may":
            raise ValueError("variants apply to the three-species Models 2-4, not Model 1")
        v = VARIANTS[vkey]
        # KLIMIT_RXDRIFT already carries Model 4's drift; do not apply it twice.
        extra = tuple(s for s in v.get("schedules", ()) if s not in base.schedules)
        changes.update({k: val for k, val in v.items() if k != "schedules"})
        changes["schedules"] = base.schedules + extra
        changes["variant"] = vkey
        forced = v.get("abiotic_y", False) or v.get("abiotic_z", False)
        changes["stationary"] = not changes["schedules"] and not forced
        changes["name"] = f"{base.name} ({vkey})"
    if noise not in ("multiplicative", "additive"):
        raise ValueError(f"parameter 'noise' must be 'multiplicative' or 'additive', got {noise!r}")
    params = dict(base.params)
    if noise == "additive" and base.growth == "three_species":
        for s in ("sigma_X", "sigma_Y", "sigma_Z"):
            params[s] = math.sqrt(0.05)
    for name, value in overrides.items():
        if name in params:
            params[name] = _check_number(name, value, positive=name in POSITIVE)
        elif name not in EPISODE_SETTINGS + NOISE_SETTINGS:
            known = ", ".join(list(params) + list(EPISODE_SETTINGS) + list(NOISE_SETTINGS))
            raise ValueError(f"unknown parameter {name!r} for {base.name}; known: {known}")
    episode = _episode_settings(base, overrides)
    episode.update(_noise_settings(overrides))
    # a noise setting at its default is not recorded: a noiseless model describes itself as before
    recorded = {k: v for k, v in overrides.items() if not (k in NOISE_DEFAULTS and v == NOISE_DEFAULTS[k])}
    return replace(
        base,
        params=params,
        noise=noise,
        overrides=dict(recorded, **({"noise": noise} if noise != "multiplicative" else {})),
        **episode,
        **changes,
    )


def spec_from_dict(described: Mapping[str, Any]) -> ModelSpec:
    """The model that a :meth:`ModelSpec.to_dict` describes (a door: its name is looked up)."""
    d = dict(described)
    return make_model(d.pop("model"), d.pop("variant", None), **d)


def check_noise_level(name: str, value: Any) -> float:
    """A noise level ``s``: a number in [0, 1) (``ValueError`` naming ``name`` otherwise)."""
    s = _check_number(name, value)
    if s >= 1.0:
        raise ValueError(f"parameter {name!r} must be in [0, 1), got {s}")
    return s


def _noise_settings(overrides: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("obs_noise", "impl_noise"):
        if name in overrides:
            out[name] = check_noise_level(name, overrides[name])
    if "obs_form" in overrides:
        if overrides["obs_form"] not in OBS_FORMS:
            raise ValueError(
                f"parameter 'obs_form' must be one of {', '.join(OBS_FORMS)}, got {overrides['obs_form']!r}"
            )
        out["obs_form"] = overrides["obs_form"]
    return out


def _episode_settings(base: ModelSpec, overrides: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "x0" in overrides:
        x0 = np.atleast_1d(np.asarray(overrides["x0"], dtype=float))
        if x0.shape != (base.n_species,) or not np.all(np.isfinite(x0)) or np.any(x0 < 0):
            raise ValueError(
                f"parameter 'x0' must be {base.n_species} finite non-negative numbers, "
                f"got {overrides['x0']!r}"
            )
        out["x0"] = tuple(float(v) for v in x0)
    for name in ("init_sd", "threshold", "penalty"):
        if name in overrides:
            out[name] = _check_number(name, overrides[name])
    if "max_steps" in overrides:
        m = overrides["max_steps"]
        check_int(m, "parameter 'max_steps'", 1)
        out["max_steps"] = int(m)
    return out
