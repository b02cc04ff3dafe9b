"""One evaluator for every strategy: same episode seeds, honest reward, uncertainty."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.memory import check_fits, simulate_bytes
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import simulate_seeds
from pdgc_core.core.streams import Stream
from pdgc_core.strategies.policies import Policy
from pdgc_core.utils.checks import check_int

__all__ = ["EVALUATION_COLUMNS", "Evaluation", "bootstrap_ci", "evaluate", "paired_bootstrap"]

# the columns every evaluation summary leads with, in this order: what the command line
# prints first and what the notebooks' tables show
EVALUATION_COLUMNS = (
    "policy",
    "mean_reward",
    "ci_low",
    "ci_high",
    "mean_harvest",
    "mean_penalty",
    "mean_length",
    "survival",
)

COUNTINGS = ("honest", "study")
SIMULATE_CHUNK = 20_000  # episodes simulated at once (simulate's default)


BOOT_CHUNK = 1 << 22  # resampled indices held at once (32 MiB): memory does not grow with n_boot


def bootstrap_ci(values: np.ndarray, idx: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean, resampling with index matrix ``idx``."""
    means = np.asarray(values, dtype=float)[idx].mean(axis=1)
    return _interval(means, level)


def paired_bootstrap(
    diffs: Mapping[str, np.ndarray], seed: int, n_boot: int = 2000, level: float = 0.95
) -> dict[str, tuple[float, float, float]]:
    """Mean and percentile bootstrap interval of each paired difference in ``diffs`` (equal
    lengths: per episode, or per set), every one resampled with the same ``n_boot`` index
    rows, drawn from the stream :attr:`Stream.STABILITY_BOOTSTRAP` of ``seed``."""
    arrays = {name: np.asarray(d, dtype=float) for name, d in diffs.items()}
    n = len(next(iter(arrays.values())))
    boot = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(Stream.STABILITY_BOOTSTRAP,)))
    idx = boot.integers(0, n, size=(n_boot, n))
    return {name: (float(d.mean()), *bootstrap_ci(d, idx, level)) for name, d in arrays.items()}


def _interval(means: np.ndarray, level: float) -> tuple[float, float]:
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _bootstrap_means(columns: Sequence[np.ndarray], n_boot: int, seed: int) -> np.ndarray:
    """Means of each column over the same ``n_boot`` resamples, shape ``(len(columns), n_boot)``.

    The resample indices are drawn in blocks of rows (at most :data:`BOOT_CHUNK` indices at a
    time) from one generator, so that a million episodes do not need 2000 x 1e6 indices; the
    blocks continue one stream, and a single block is the whole matrix.
    """
    n = len(columns[0])
    boot = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(Stream.BOOTSTRAP,)))
    rows = max(1, BOOT_CHUNK // n)
    data = [np.asarray(c, dtype=float) for c in columns]
    means = np.empty((len(data), n_boot))
    for start in range(0, n_boot, rows):
        idx = boot.integers(0, n, size=(min(rows, n_boot - start), n))
        for i, values in enumerate(data):
            means[i, start : start + len(idx)] = values[idx].mean(axis=1)
    return means


def _named(policies: object) -> dict[str, Policy]:
    """``{label: policy}`` from a mapping or a sequence of policies; clashing labels refused."""
    if isinstance(policies, Mapping):
        named = dict(policies)
        bad = [k for k in named if not isinstance(k, str)]
        if bad:
            raise TypeError(f"policy labels must be strings, got {bad[0]!r}")
    elif isinstance(policies, (str, bytes)) or not isinstance(policies, Sequence):
        raise TypeError(
            "policies must be a mapping {label: policy} or a list of policies, got "
            f"{type(policies).__name__} {policies!r}"
            + ("; build them from text with parse_policy(text, model)" if isinstance(policies, str) else "")
        )
    else:
        labels = []
        for p in policies:
            if isinstance(p, str):
                raise TypeError(f"got the text {p!r} where a policy belongs; use parse_policy({p!r}, model)")
            labels.append(getattr(p, "label", None))
        clash = sorted({str(x) for x in labels if labels.count(x) > 1})
        if clash:
            raise ValueError(
                f"policies share the label{'s' if len(clash) > 1 else ''} {', '.join(map(repr, clash))}; "
                "each policy needs its own row: pass a mapping {label: policy} with distinct labels"
            )
        named = dict(zip(labels, policies, strict=True))
    for label, p in named.items():
        if isinstance(p, str) or not callable(p):
            raise TypeError(f"policy {label!r} is {type(p).__name__} {p!r}, not a policy (a callable)")
    return named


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
    n_boot = check_int(n_boot, "n_boot (bootstrap resamples)", 1)
    if not isinstance(level, (int, float)) or not 0 < level < 1:
        raise ValueError(f"level must be a number between 0 and 1, got {level!r}")
    spec = make_model(model)
    named = _named(policies)
    if not named:
        raise ValueError("evaluate needs at least one policy")
    episode_seeds(seed, 1)  # checks seed; then the size, before anything large is made
    n = check_int(n_episodes, "number of episodes", 1)
    need = simulate_bytes(spec, int(n), chunk=SIMULATE_CHUNK, policies=len(named))
    check_fits(need, f"{n} episodes for {len(named)} polic{'y' if len(named) == 1 else 'ies'}")
    seeds = episode_seeds(seed, n_episodes)
    tables = []
    for label, policy in named.items():
        ep = simulate_seeds(spec, policy, seeds, chunk=SIMULATE_CHUNK).episodes
        ep.insert(0, "policy", label)
        ep["score"] = ep["reward"] if counting == "honest" else ep["study_reward"]
        tables.append(ep)
    # paired intervals: every policy's score and survival on the same resampled episodes
    columns = [c for ep in tables for c in (ep["score"].to_numpy(), ep["survived"].to_numpy())]
    means = _bootstrap_means(columns, int(n_boot), seed)
    rows = []
    for i, (label, ep) in enumerate(zip(named, tables, strict=True)):
        score = ep["score"]
        lo, hi = _interval(means[2 * i], level)
        s_lo, s_hi = _interval(means[2 * i + 1], level)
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
