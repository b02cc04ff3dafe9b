"""Figures of notebook 3: how PPO learns (learning curves)."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from pdgc_core.core.models import make_model
from pdgc_core.publish.plotting.common import strategy_colour

__all__ = ["plot_learning_curves"]


def plot_learning_curves(
    curves: Mapping[str, pd.DataFrame], references: Mapping[str, float] | None = None
) -> Figure:
    """Learning curve of each model against environment steps. Top: mean reward of
    deterministic 200-year evaluation episodes (held-out seeds), with an optional dashed
    reference per model (e.g. tuned CEsc). Bottom: mean reward of recent training episodes,
    which run without the 200-year limit and so are on another scale. A ``seed`` column
    (several training seeds) gives one line per seed."""
    n = len(curves)
    fig, axes = plt.subplots(2, n, figsize=(3.8 * n, 6.0), constrained_layout=True, squeeze=False)
    for col, (key, curve) in enumerate(curves.items()):
        top, bottom = axes[0, col], axes[1, col]
        runs = list(curve.groupby("seed")) if "seed" in curve else [(None, curve)]
        many = len(runs) > 1
        train = curve.iloc[:0]
        # a training curve that never moves is one ended episode, repeated: say so instead
        ended_values = curve["mean_episode_reward"].dropna() if "mean_episode_reward" in curve else []
        moving = len(set(ended_values)) > 1
        for i, (_, part) in enumerate(runs):
            ev = part.dropna(subset=["eval_mean_reward"])
            label = "PPO" if i == 0 else None
            if many and i == 0:
                label = f"PPO, {len(runs)} seeds"
            top.plot(
                ev["steps"],
                ev["eval_mean_reward"],
                color=strategy_colour("PPO"),
                marker="o" if not many else None,
                ms=3,
                lw=1.5 if not many else 1.0,
                alpha=1.0 if not many else 0.7,
                label=label,
            )
            if moving and "mean_episode_reward" in part:
                ended = part.dropna(subset=["mean_episode_reward"])
                bottom.plot(ended["steps"], ended["mean_episode_reward"], color="0.45", lw=1.0)
                train = ended if train.empty else train
        if references and key in references:
            top.axhline(references[key], color=strategy_colour("CEsc"), ls="--", lw=1, label="tuned CEsc")
        top.set(title=make_model(key).name, ylabel="evaluation reward\n(200 years)")
        top.legend(frameon=False, fontsize=8)
        bottom.set_xlim(top.get_xlim())
        if train.empty:
            first = "almost no" if len(ended_values) else "no"
            msg = f"{first} training\nepisode ended:\n"
            msg += "without a time\nlimit, they end\nat a near-\nextinction only"
            note = bottom.text(0.5, 0.5, msg, transform=bottom.transAxes, ha="center", va="center")
            note.set_color("0.4")
            note.set_in_layout(False)  # inside the panel: no margin for it
            bottom.set_yticks([])
        bottom.set(xlabel="million environment steps", ylabel="training reward\n(no time limit)")
        for ax in (top, bottom):  # steps in millions: no offset text to collide with the label
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1e6:g}"))
    return fig
