"""The random streams: one place for the numbers that keep uses of a seed apart.

Every generator is ``np.random.SeedSequence(seed, spawn_key=(stream, ...))``, so that the
episodes an agent trains on are never the ones it is scored on.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["STABILITY_EVAL_OFFSET", "STABILITY_SEED_STRIDE", "STABILITY_SIGMA_STRIDE", "Stream"]


class Stream(IntEnum):
    """Spawn keys of the episode seeds (:func:`pdgc_core.batch.episode_seeds`) and other draws."""

    EVALUATION = 0  # evaluation and tuning episodes, the same for every strategy
    TRAINING = 1  # training episodes (FisheryVecEnv)
    HELD_OUT = 2  # held-out scores during training
    WINDOWS = 2  # the GP's popular windows (PPO-managed episodes): held-out, never scored
    PERTURBATION = 7  # stability: parameter sets, spawn key (7, index of the strength)
    BOOTSTRAP = 99  # bootstrap resamples of an evaluation


# stability: the seed of set j at strength i is seed * STRIDE + i * SIGMA_STRIDE + j; its
# evaluation episodes use that seed + EVAL_OFFSET (its tuning and training use the seed)
STABILITY_SEED_STRIDE = 1_000_003
STABILITY_SIGMA_STRIDE = 1000
STABILITY_EVAL_OFFSET = 1
