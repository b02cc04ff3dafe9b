"""Training across models (domain randomisation): a perturbed parameter set per training episode.

Each training episode of :class:`~pdgc_core.rl.vecenv.FisheryVecEnv` with ``randomise`` runs
on its own perturbed model: the stability analysis's perturbation
(:func:`pdgc_core.core.perturb.perturb`) at strength ``sigma``, drawn from a generator that the
episode's seed alone determines (:func:`pdgc_core.core.perturb.episode_rng`), so that a resumed
or repeated run sees the same models. The agent observes populations (and, optionally, t),
never the parameters. With a curriculum the strength rises linearly from 0 to ``sigma`` over
the first ``ramp_steps`` environment steps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdgc_core.core.batch import param_row
from pdgc_core.core.models import ModelSpec
from pdgc_core.core.perturb import episode_rng, perturb
from pdgc_core.utils.checks import check_int

__all__ = ["CURRICULUM_SHARE", "Randomisation", "episode_params"]

CURRICULUM_SHARE = 0.5  # with --curriculum, sigma reaches its target half-way through training


@dataclass(frozen=True)
class Randomisation:
    """How strongly training episodes are perturbed: ``sigma``, reached after ``ramp_steps``
    environment steps (0: from the start)."""

    sigma: float
    ramp_steps: int = 0

    def __post_init__(self) -> None:
        sigma = self.sigma
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not 0 <= sigma < 1:
            raise ValueError(f"the randomisation strength must be a number in [0, 1), got {sigma!r}")
        object.__setattr__(self, "sigma", float(sigma))
        object.__setattr__(self, "ramp_steps", check_int(self.ramp_steps, "ramp_steps", 0))

    def sigma_at(self, steps: int) -> float:
        """The strength of an episode that starts after ``steps`` environment steps."""
        if self.ramp_steps == 0 or steps >= self.ramp_steps:
            return self.sigma
        return self.sigma * steps / self.ramp_steps

    def to_dict(self) -> dict[str, Any]:
        return {"sigma": self.sigma, "ramp_steps": self.ramp_steps}


def episode_params(spec: ModelSpec, sigma: float, seeds: Sequence[int]) -> np.ndarray:
    """The parameter rows (``FisheryBatch.set_params``) of the episodes with ``seeds``, each
    perturbed at strength ``sigma`` by its own generator."""
    rows = [param_row(spec, perturb(spec, sigma, episode_rng(s))) for s in seeds]
    return np.concatenate(rows, axis=0) if rows else np.zeros((0, param_row(spec).shape[1]))
