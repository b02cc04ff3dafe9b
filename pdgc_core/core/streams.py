"""The random streams: one place for the numbers that keep uses of a seed apart.

Every generator is ``np.random.SeedSequence(seed, spawn_key=(stream, ...))``, so that the
episodes an agent trains on are never the ones it is scored on.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Stream"]


class Stream(IntEnum):
    """Spawn keys of the episode seeds (:func:`pdgc_core.core.batch.episode_seeds`) and other draws."""

    EVALUATION = 0  # evaluation and tuning episodes, the same for every strategy
    TRAINING = 1  # training episodes (FisheryVecEnv)
    HELD_OUT = 2  # held-out scores during training
    WINDOWS = 2  # the GP's popular windows (PPO-managed episodes): held-out, never scored
    OBSERVATION = 3  # measurement error: spawn key (3,) under a child of each episode's seed
    IMPLEMENTATION = 4  # implementation error: spawn key (4,) under the same child
    RANDOMISE = 6  # training across models: spawn key of a training episode's parameter set
    PERTURBATION = 7  # stability: spawn key (7, strength in millionths, set) of one set's seeds
    STABILITY_BOOTSTRAP = 98  # stability: paired resamples of the DRL - CEsc differences
    BOOTSTRAP = 99  # bootstrap resamples of an evaluation
