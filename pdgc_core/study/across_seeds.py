"""Statistics across training seeds: is a learned strategy good, or was one run lucky?

A learned strategy (PPO, PPO+GP) is a *method* run once per training seed; a classical rule
is tuned once. Every run of every strategy is scored on the same evaluation episodes (common
random numbers), so a model's scores are, per strategy, a matrix ``(runs, episodes)``.

Per strategy we report the mean, standard deviation, median, interquartile mean (IQM: the
mean of the middle half of the per-run means) and worst run of the per-run mean rewards,
and the probability of improvement of one strategy over another: the chance that a run of
the first, drawn at random, has a higher mean reward than a run of the second (ties count
one half), following Agarwal et al. (2021).

Intervals come from a two-stage bootstrap stratified by strategy. Each replicate draws the
episodes with replacement, once for all strategies and runs (they share the episodes), and
then, within each strategy, its runs with replacement; strategies with the same number of
runs share that draw, so PPO+GP of seed s stays paired with PPO of seed s. A strategy with
one run (a tuned classical rule) thus varies only through the episodes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.policies import Policy

__all__ = [
    "SeedEvaluation",
    "across_seeds",
    "bootstrap_replicates",
    "evaluate_seeds",
    "improvement_table",
    "iqm",
    "parse_seeds",
    "probability_of_improvement",
    "seed_dependence_lines",
    "seed_table",
    "stacked",
    "summary_table",
]

STATISTICS = ("mean", "median", "iqm")


def parse_seeds(text: str | int | Iterable[int]) -> list[int]:
    """Training seeds from ``"0-4"``, ``"0,2,7"``, ``"0-2,9"``, an int or a list; sorted, unique."""
    if isinstance(text, (int, np.integer)) and not isinstance(text, bool):
        items: list[int] = [int(text)]
    elif isinstance(text, str):
        items = []
        for part in (p.strip() for p in text.split(",")):
            lo, sep, hi = part.partition("-")
            try:
                first = int(lo)
                last = int(hi) if sep else first
            except ValueError:
                raise ValueError(
                    f"seeds: {part!r} is not a seed or a range A-B (e.g. 0-4 or 0,2,7)"
                ) from None
            if last < first:
                raise ValueError(f"seeds: range {part!r} runs backwards")
            items += range(first, last + 1)
    else:
        items = [int(s) for s in text]
    if not items:
        raise ValueError("seeds: give at least one seed")
    if any(s < 0 for s in items):
        raise ValueError(f"seeds must be non-negative, got {text!r}")
    return sorted(set(items))


def iqm(values: np.ndarray, axis: int = -1) -> np.ndarray | float:
    """Interquartile mean: sort, drop ``floor(n / 4)`` values at each end, average the rest."""
    v = np.sort(np.asarray(values, dtype=float), axis=axis)
    n = v.shape[axis]
    if n == 0:
        raise ValueError("iqm needs at least one value")
    cut = n // 4
    middle = np.take(v, np.arange(cut, n - cut), axis=axis)
    out = middle.mean(axis=axis)
    return float(out) if np.ndim(out) == 0 else out


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray | float:
    """P(X > Y) + P(X = Y) / 2 over all pairs of runs, along the last axis.

    ``x`` (..., n) and ``y`` (..., m) are per-run scores; leading axes (bootstrap
    replicates) broadcast.
    """
    x = np.asarray(x, dtype=float)[..., :, None]
    y = np.asarray(y, dtype=float)[..., None, :]
    wins = (x > y).mean(axis=(-2, -1)) + 0.5 * (x == y).mean(axis=(-2, -1))
    return float(wins) if np.ndim(wins) == 0 else wins


def _check(scores: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = {k: np.atleast_2d(np.asarray(v, dtype=float)) for k, v in scores.items()}
    if not out:
        raise ValueError("no strategies to aggregate")
    widths = {v.shape[1] for v in out.values()}
    if len(widths) != 1 or any(v.ndim != 2 or v.shape[0] == 0 for v in out.values()):
        raise ValueError("every strategy needs a (runs, episodes) matrix over the same episodes")
    return out


def bootstrap_replicates(
    scores: Mapping[str, np.ndarray], n_boot: int = 2000, seed: int = 0
) -> dict[str, np.ndarray]:
    """Per-run mean rewards of ``n_boot`` stratified bootstrap replicates: ``(n_boot, runs)``
    per strategy (see the module docstring for the scheme)."""
    data = _check(scores)
    m = next(iter(data.values())).shape[1]
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))
    counts = rng.multinomial(m, np.full(m, 1.0 / m), size=n_boot).astype(float)
    draws: dict[int, np.ndarray] = {}
    out = {}
    for name, runs in data.items():
        n = runs.shape[0]
        if n not in draws:
            rng_n = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, n)))
            draws[n] = rng_n.integers(0, n, size=(n_boot, n))
        per_run = counts @ runs.T / m  # (n_boot, n): each run's mean over the drawn episodes
        out[name] = np.take_along_axis(per_run, draws[n], axis=1)
    return out


def _statistic(name: str, values: np.ndarray) -> np.ndarray:
    if name == "mean":
        return values.mean(axis=-1)
    if name == "median":
        return np.median(values, axis=-1)
    return np.asarray(iqm(values, axis=-1))


def across_seeds(
    scores: Mapping[str, np.ndarray],
    *,
    improve: Iterable[tuple[str, str]] = (),
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Across-run statistics per strategy and probabilities of improvement.

    ``scores`` maps a strategy to its ``(runs, episodes)`` rewards on common episodes;
    ``improve`` lists the pairs ``(strategy, over)`` to compare. Returns one row per
    strategy (runs, mean, sd, median, iqm, min, max, each of mean/median/iqm with a
    ``level`` interval) and one row per pair (probability with its interval).
    """
    data = _check(scores)
    reps = bootstrap_replicates(data, n_boot, seed)
    q = [(1 - level) / 2, (1 + level) / 2]
    rows = []
    for name, runs in data.items():
        per_run = runs.mean(axis=1)
        row: dict[str, float | int | str] = {"policy": name, "runs": len(per_run)}
        for stat in STATISTICS:
            row[stat] = float(_statistic(stat, per_run))
            lo, hi = np.quantile(_statistic(stat, reps[name]), q)
            row[f"{stat}_ci_low"], row[f"{stat}_ci_high"] = float(lo), float(hi)
        row["sd"] = float(per_run.std(ddof=1)) if len(per_run) > 1 else float("nan")
        row["min"], row["max"] = float(per_run.min()), float(per_run.max())
        rows.append(row)
    pairs = []
    for a, b in improve:
        if a not in data or b not in data:
            raise ValueError(f"probability of improvement: {a!r} or {b!r} has no scores")
        p = probability_of_improvement(data[a].mean(axis=1), data[b].mean(axis=1))
        lo, hi = np.quantile(probability_of_improvement(reps[a], reps[b]), q)
        pairs.append({"policy": a, "over": b, "probability": p, "ci_low": float(lo), "ci_high": float(hi)})
    columns = ["policy", "over", "probability", "ci_low", "ci_high"]
    return pd.DataFrame(rows), pd.DataFrame(pairs, columns=columns)


@dataclass
class SeedEvaluation:
    """Scores of one model's strategies over training seeds, on common episodes."""

    per_seed: pd.DataFrame  # one row per (policy, train_seed); classical rules: train_seed NA
    across: pd.DataFrame  # one row per policy: across-seed statistics with intervals
    improvement: pd.DataFrame  # one row per (learned policy, classical rule)
    episodes: pd.DataFrame  # one row per (policy, train_seed, episode)


def evaluate_seeds(
    model: str | ModelSpec,
    fixed: Mapping[str, Policy],
    learned: Mapping[str, Mapping[int, Policy]],
    n_episodes: int = 100,
    seed: int = 0,
    *,
    counting: str = "honest",
    n_boot: int = 2000,
    level: float = 0.95,
) -> SeedEvaluation:
    """Score ``fixed`` policies (one run each, e.g. tuned CMort and CEsc) and ``learned``
    ones (strategy -> training seed -> policy) with :func:`~pdgc_core.strategies.evaluate.evaluate` on
    the same ``n_episodes`` episodes, then aggregate over seeds (:func:`across_seeds`).
    Probabilities of improvement compare each learned strategy with each fixed one."""
    spec = make_model(model)
    kw = {"counting": counting, "n_boot": n_boot, "level": level}
    summaries, episodes, scores = [], [], {}
    groups: list[tuple[str, dict[int | None, Policy]]] = [(k, {None: p}) for k, p in fixed.items()]
    groups += [(k, dict(v)) for k, v in learned.items()]
    for label, runs in groups:
        if not runs:
            raise ValueError(f"{label}: no training seeds to evaluate")
        rows = []
        for train_seed, policy in runs.items():
            ev = evaluate(spec, {label: policy}, n_episodes, seed, **kw)
            for table in (ev.summary, ev.episodes):
                table.insert(1, "train_seed", pd.array([train_seed] * len(table), dtype="Int64"))
            summaries.append(ev.summary)
            episodes.append(ev.episodes)
            rows.append(ev.episodes["score"].to_numpy())
        scores[label] = np.stack(rows)
    improve = [(a, b) for a in learned for b in fixed]
    across, improvement = across_seeds(scores, improve=improve, n_boot=n_boot, level=level, seed=seed)
    per_seed = pd.concat(summaries, ignore_index=True)
    grouped = per_seed.groupby("policy", sort=False)
    extra = grouped[["mean_harvest", "mean_penalty", "mean_length", "survival", "mean_study_reward"]].mean()
    extra["worst_survival"] = grouped["survival"].min()
    across = across.join(extra, on="policy")
    return SeedEvaluation(per_seed, across, improvement, pd.concat(episodes, ignore_index=True))


def _model_name(key: str) -> str:
    return make_model(key).name


def seed_table(results: Mapping[str, SeedEvaluation]) -> pd.DataFrame:
    """Per model and strategy: one row per training seed (classical rules: their one tuned
    run), then the across-seed row (``seed`` = ``"all"``) with mean, sd, median, IQM and the
    interval of the mean over seeds and episodes; honest scoring columns beside."""
    rows = []
    for key, res in results.items():
        across = res.across.set_index("policy")
        for policy, part in res.per_seed.groupby("policy", sort=False):
            a = across.loc[policy]
            for r in part.itertuples():
                seed = "tuned" if pd.isna(r.train_seed) else str(int(r.train_seed))
                rows.append(
                    {
                        "model": key,
                        "Model": _model_name(key),
                        "policy": policy,
                        "seed": seed,
                        "mean_reward": r.mean_reward,
                        "ci_low": r.ci_low,
                        "ci_high": r.ci_high,
                        "mean_harvest": r.mean_harvest,
                        "mean_penalty": r.mean_penalty,
                        "mean_length": r.mean_length,
                        "survival": r.survival,
                        "mean_study_reward": r.mean_study_reward,
                    }
                )
            if a["runs"] > 1:
                rows.append(
                    {
                        "model": key,
                        "Model": _model_name(key),
                        "policy": policy,
                        "seed": "all",
                        "mean_reward": a["mean"],
                        "ci_low": a["mean_ci_low"],
                        "ci_high": a["mean_ci_high"],
                        "sd_seeds": a["sd"],
                        "median": a["median"],
                        "iqm": a["iqm"],
                        "worst": a["min"],
                        "mean_harvest": a["mean_harvest"],
                        "mean_penalty": a["mean_penalty"],
                        "mean_length": a["mean_length"],
                        "survival": a["survival"],
                        "mean_study_reward": a["mean_study_reward"],
                    }
                )
    return pd.DataFrame(rows, columns=list(SEED_TABLE_COLUMNS) + ["model"])[["model", *SEED_TABLE_COLUMNS]]


def improvement_table(results: Mapping[str, SeedEvaluation]) -> pd.DataFrame:
    """Probabilities of improvement of every model, with a ``Model`` column."""
    return stacked(results, "improvement")


def seed_dependence_lines(results: Mapping[str, SeedEvaluation], reference: str = "CMort") -> list[str]:
    """One sentence per model and learned strategy: the spread of its per-seed means, its
    across-seed mean with interval, its worst seed against ``reference`` and its probability
    of improvement over each classical rule."""
    lines = []
    for key, res in results.items():
        across = res.across.set_index("policy")
        imp = res.improvement.set_index(["policy", "over"])
        for policy in across.index[across["runs"] > 1]:
            a = across.loc[policy]
            ref = across.loc[reference, "mean"] if reference in across.index else float("nan")
            probs = ", ".join(
                f"P({policy} > {over}) = {r.probability:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}]"
                for (p, over), r in imp.iterrows()
                if p == policy
            )
            lines.append(
                f"{_model_name(key)}, {policy}: {int(a['runs'])} seeds from {a['min']:.2f} to "
                f"{a['max']:.2f} (sd {a['sd']:.2f}); mean {a['mean']:.2f} [{a['mean_ci_low']:.2f}, "
                f"{a['mean_ci_high']:.2f}], IQM {a['iqm']:.2f}; worst seed {a['min'] / ref:.3f} x "
                f"{reference}, mean {a['mean'] / ref:.3f} x {reference}; {probs}"
            )
    return lines


def stacked(results: Mapping[str, SeedEvaluation], part: str = "across") -> pd.DataFrame:
    """One of the tables (``per_seed``, ``across``, ``improvement``) of every model, stacked,
    with ``model`` and ``Model`` columns first."""
    frames = []
    for key, res in results.items():
        t = getattr(res, part).copy()
        t.insert(0, "Model", _model_name(key))
        t.insert(0, "model", key)
        frames.append(t)
    return pd.concat(frames, ignore_index=True)


def summary_table(results: Mapping[str, SeedEvaluation]) -> pd.DataFrame:
    """Per model and strategy the across-seed mean reward and survival, and the mean reward
    normalised by the best strategy of that model (for the summary figure)."""
    t = stacked(results, "across").rename(columns={"mean": "mean_reward"})
    best = t.groupby("model")["mean_reward"].transform("max")
    t["normalised_reward"] = np.where(best > 0, t["mean_reward"] / best, np.nan)
    return t


SEED_TABLE_COLUMNS = {
    "Model": "Model",
    "policy": "Strategy",
    "seed": "Seed",
    "mean_reward": "Mean reward",
    "ci_low": "CI low",
    "ci_high": "CI high",
    "sd_seeds": "SD over seeds",
    "median": "Median",
    "iqm": "IQM",
    "worst": "Worst seed",
    "mean_harvest": "Harvest",
    "mean_penalty": "Penalty",
    "mean_length": "Length",
    "survival": "Survival",
    "mean_study_reward": "Study reading",
}
