"""The results: the table of every strategy on every model, rankings with intervals, and
the CMort trade-off between reward and survival."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pandas as pd

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.strategies.evaluate import Evaluation, evaluate
from pdgc_core.strategies.policies import CMort

__all__ = [
    "RESULT_COLUMNS",
    "STRATEGY_ORDER",
    "cmort_tradeoff",
    "ranking_lines",
    "results_for_print",
    "results_table",
]

STRATEGY_ORDER = ("CEsc", "CMort", "PPO", "PPO+GP")

RESULT_COLUMNS = {
    "Model": "Model",
    "policy": "Strategy",
    "mean_reward": "Mean reward",
    "ci_low": "CI low",
    "ci_high": "CI high",
    "mean_harvest": "Harvest",
    "mean_penalty": "Penalty",
    "mean_length": "Length",
    "survival": "Survival",
    "mean_study_reward": "Study reading",
}


def cmort_tradeoff(
    model: str | ModelSpec,
    cmort: CMort,
    fractions: Iterable[float] = (0.8, 0.9, 0.95, 1.0),
    n_episodes: int = 100,
    seed: int = 0,
) -> pd.DataFrame:
    """Survival and mean reward of CMort at fractions of its tuned mortality."""
    fractions = list(fractions)
    policies = {f"{100 * f:g}% opt. CMort": cmort.scaled(f) for f in fractions}
    summary = evaluate(model, policies, n_episodes, seed).summary
    summary.insert(1, "fraction", fractions)
    return summary


def results_table(evaluations: Mapping[str, Evaluation]) -> pd.DataFrame:
    """One row per (model, strategy): mean reward with CI, harvest, penalty, length,
    survival; plus the reward normalised by the best strategy of that model."""
    frames = []
    for key, ev in evaluations.items():
        s = ev.summary.copy()
        s.insert(0, "Model", make_model(key).name)
        s.insert(0, "model", key)
        best = s["mean_reward"].max()
        s["normalised_reward"] = s["mean_reward"] / best if best > 0 else np.nan
        frames.append(s)
    table = pd.concat(frames, ignore_index=True)
    order = {name: i for i, name in enumerate(STRATEGY_ORDER)}
    table["_o"] = table["policy"].map(lambda p: order.get(p, len(order)))
    return table.sort_values(["model", "_o"]).drop(columns="_o").reset_index(drop=True)


def ranking_lines(table: pd.DataFrame) -> list[str]:
    """One line per model: strategies from best to worst mean reward, with 95 % intervals
    and survival, so that a reader sees which differences are larger than the noise."""
    lines = []
    for name, part in table.groupby("Model", sort=False):
        part = part.sort_values("mean_reward", ascending=False)
        cells = [
            f"{r.policy} {r.mean_reward:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}] "
            f"({100 * r.survival:.0f}% survive)"
            for r in part.itertuples()
        ]
        lines.append(f"{name}: " + "  >  ".join(cells))
    return lines


def results_for_print(table: pd.DataFrame) -> pd.DataFrame:
    """The results table with readable column names, rounded."""
    out = table[list(RESULT_COLUMNS)].rename(columns=RESULT_COLUMNS)
    return out.round(3)
