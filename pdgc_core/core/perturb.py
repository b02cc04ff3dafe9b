"""The perturbation of a model's dynamic parameters (paper Sec. 4), in one place.

Every dynamic parameter P becomes ``(1 + g_P) P`` with ``g_P ~ N(0, sigma^2)``. The stability
sweep draws one such set per task (:mod:`pdgc_core.study.sweeps.stability`); training across models
(:mod:`pdgc_core.rl.vecenv`, ``randomise``) draws one per training episode, from a generator
that the episode's seed alone determines (:func:`episode_rng`). The perturbed model keeps the
base model's schedules: in Model 4 the perturbed ``r_X`` still drifts as
``r_X max(1 - t/200, 1/2)`` (:func:`perturbed_model`).
"""

from __future__ import annotations

import numpy as np

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.streams import Stream

__all__ = ["DYNAMIC_PARAMS", "episode_rng", "perturb", "perturbed_model"]

# The parameters of the paper's equations; noise strengths and alpha stay fixed.
DYNAMIC_PARAMS = {
    "may": ("r", "K", "beta", "c"),
    "three_species": ("r_X", "K_X", "r_Y", "K_Y", "beta", "c", "c_XY", "b", "D", "d_Z"),
}


def perturb(spec: ModelSpec, sigma_param: float, rng: np.random.Generator) -> dict[str, float]:
    """One perturbed parameter set. A factor ``1 + g`` at or below zero (a 5-sigma event
    at sigma 0.2) is redrawn, since a negative rate or capacity is no model at all."""
    if not np.isfinite(sigma_param) or sigma_param < 0:
        raise ValueError(f"sigma_param must be a finite number >= 0, got {sigma_param!r}")
    out = {}
    for name in DYNAMIC_PARAMS[spec.growth]:
        factor = 0.0
        while factor <= 0.0:
            factor = 1.0 + sigma_param * rng.standard_normal()
        out[name] = spec.params[name] * factor
    return out


def perturbed_model(spec: ModelSpec, params: dict[str, float]) -> ModelSpec:
    """``spec`` with the parameter values ``params`` (its schedules apply to them)."""
    return make_model(spec, **params)


def episode_rng(episode_seed: int) -> np.random.Generator:
    """The perturbation generator of the training episode with seed ``episode_seed``
    (its own stream: the episode's noise and start jitter are drawn from the seed itself)."""
    return np.random.default_rng(np.random.SeedSequence(int(episode_seed), spawn_key=(Stream.RANDOMISE,)))
