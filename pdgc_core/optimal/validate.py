"""Checks of a DP solution: its value at the evaluation's start states, against simulation."""

from __future__ import annotations

import numpy as np

from pdgc_core.core.batch import FisheryBatch, episode_seeds, rngs_from_seeds
from pdgc_core.core.models import ModelSpec
from pdgc_core.optimal.solve import Solution

__all__ = ["start_states", "start_value"]


def start_states(spec: ModelSpec, n_episodes: int, seed: int) -> np.ndarray:
    """The jittered start populations of the evaluation's episodes ``(n_episodes, n_species)``."""
    batch = FisheryBatch(spec, n_episodes)
    batch.reset(rngs_from_seeds(episode_seeds(seed, n_episodes)))
    return batch.pop.copy()


def start_value(sol: Solution, n_episodes: int = 1000, seed: int = 0) -> float:
    """The DP's expected reward: ``V_0`` averaged over the start states of the evaluation
    episodes (``n_episodes`` from ``seed``)."""
    return float(sol.value(start_states(sol.spec, max(int(n_episodes), 1), seed)).mean())
