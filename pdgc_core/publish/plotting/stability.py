"""Figures of notebook 6: the DRL advantage over CEsc under perturbed parameters."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import STRATEGY_COLOURS

__all__ = ["plot_stability"]


def sets_label(summary: pd.DataFrame) -> str:
    """``100 sets per strength`` (``1 set``, ``16-20 sets``) from a summary's ``sets`` column."""
    lo, hi = int(summary["sets"].min()), int(summary["sets"].max())
    n = f"{lo}" if lo == hi else f"{lo}-{hi}"
    return f"{n} set{'' if hi == 1 else 's'} per strength"


def plot_stability(summary: pd.DataFrame, title: str = "") -> Figure:
    """Mean (marker) and standard deviation (bar) over parameter sets of DRL minus CEsc
    against the perturbation strength; ``summary`` from :func:`pdgc_core.study.sweeps.stability.summarise`."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    x = summary["sigma_param"].to_numpy()
    for k, label in enumerate(("PPO", "PPO+GP")):
        ax.errorbar(
            x + (k - 0.5) * 0.004,
            summary[f"{label}_mean"],
            yerr=summary[f"{label}_sd"].fillna(0.0),
            fmt="o",
            capsize=4,
            color=STRATEGY_COLOURS[label],
            label=f"{label} - CEsc",
        )
    ax.axhline(0.0, color="grey", lw=1, ls=":")
    ax.set_xticks(x, [f"{v:g}" for v in x])  # one tick per strength, under its dodged pair
    ax.set(
        xlabel=r"perturbation strength $\sigma_{param}$",
        ylabel="mean reward difference to CEsc",
        title=title or f"DRL advantage over CEsc under perturbed parameters ({sets_label(summary)})",
    )
    ax.legend(frameon=False)
    return fig
