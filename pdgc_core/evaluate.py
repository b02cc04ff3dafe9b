"""One evaluator for every strategy: same episode seeds, honest reward, uncertainty."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .batch import episode_seeds
from .models import ModelSpec, make_model
from .policies import Policy
from .simulate import simulate

__all__ = ["Evaluation", "bootstrap_ci", "evaluate"]

COUNTINGS = ("honest", "study")


def bootstrap_ci(values: np.ndarray, idx: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean, resampling with index matrix ``idx``."""
    means = np.asarray(values, dtype=float)[idx].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


@dataclass
class Evaluation:
    summary: pd.DataFrame  # one row per policy
    episodes: pd.DataFrame  # one row per (policy, episode)


def evaluate(
    model: str | ModelSpec,
    policies: Mapping[str, Policy] | Sequence[Policy],
    n_episodes: int = 100,
    seed: int = 0,
    *,
    counting: str = "honest",
    n_boot: int = 2000,
    level: float = 0.95,
) -> Evaluation:
    """Score each policy on the same ``n_episodes`` episodes (common random numbers).

    ``reward`` is harvest plus the near-extinction penalty (``counting="honest"``) or the
    study's reading, the running total before the final step (``counting="study"``); both
    readings are always in the tables. Intervals are paired percentile bootstraps (the same
    resampled episodes for every policy), so differences between policies are meaningful.
    """
    if counting not in COUNTINGS:
        raise ValueError(f"counting must be one of {', '.join(COUNTINGS)}, got {counting!r}")
    spec = make_model(model)
    named = dict(policies) if isinstance(policies, Mapping) else {p.label: p for p in policies}
    if not named:
        raise ValueError("evaluate needs at least one policy")
    seeds = episode_seeds(seed, n_episodes)
    boot = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(99,)))
    idx = boot.integers(0, n_episodes, size=(n_boot, n_episodes))
    rows, tables = [], []
    for label, policy in named.items():
        ep = simulate(spec, policy, seeds=seeds).episodes
        ep.insert(0, "policy", label)
        score = ep["reward"] if counting == "honest" else ep["study_reward"]
        ep["score"] = score
        tables.append(ep)
        lo, hi = bootstrap_ci(score.to_numpy(), idx, level)
        s_lo, s_hi = bootstrap_ci(ep["survived"].to_numpy(), idx, level)
        rows.append(
            {
                "policy": label,
                "mean_reward": float(score.mean()),
                "ci_low": lo,
                "ci_high": hi,
                "sd_reward": float(score.std(ddof=1)) if n_episodes > 1 else 0.0,
                "mean_harvest": float(ep["harvest"].mean()),
                "mean_penalty": float(ep["penalty"].mean()),
                "mean_length": float(ep["length"].mean()),
                "survival": float(ep["survived"].mean()),
                "survival_ci_low": s_lo,
                "survival_ci_high": s_hi,
                "mean_honest_reward": float(ep["reward"].mean()),
                "mean_study_reward": float(ep["study_reward"].mean()),
                "counting": counting,
                "episodes": n_episodes,
            }
        )
    return Evaluation(pd.DataFrame(rows), pd.concat(tables, ignore_index=True))
