"""The algorithm screen's figure: held-out score against CPU seconds, one panel per model."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.core.models import make_model

__all__ = ["plot_screen"]

_STYLE = {"ppo": "-", "sac": "--", "td3": "-.", "tqc": ":", "recurrent-ppo": (0, (5, 1, 1, 1))}


def plot_screen(table: pd.DataFrame, optimum: Mapping[str, float], budgets: tuple[float, ...]) -> Figure:
    """Each variant's best held-out score so far as a fraction of the DP value of its model,
    against the CPU seconds of its run; the budgets as dotted verticals."""
    models = list(dict.fromkeys(table["model"]))
    fig, axes = plt.subplots(1, len(models), figsize=(4.2 * len(models), 3.4), constrained_layout=True)
    axes = np.atleast_1d(axes)
    colours = plt.get_cmap("tab10")
    variants = list(dict.fromkeys(table["variant"]))
    for ax, key in zip(axes, models, strict=True):
        for _, row in table[table["model"] == key].iterrows():
            best = np.maximum.accumulate(np.asarray(row["curve_reward"], float)) / optimum[key]
            ax.plot(
                row["curve_cpu_s"], best, color=colours(variants.index(row["variant"])),
                linestyle=_STYLE.get(row["algo"], "-"), label=row["variant"],
            )  # fmt: skip
        for b in budgets:
            ax.axvline(b, color="0.6", linestyle=":", linewidth=0.8)
        ax.set_xscale("log")
        ax.set_ylim(0, 1.05)
        ax.set_xlabel("CPU seconds of training")
        ax.set_title(make_model(key).name)
    axes[0].set_ylabel("best held-out score / DP value")
    axes[-1].legend(fontsize=8, loc="lower right")
    return fig
