"""When the model is wrong, for readers: the figure and table of a robust evaluation folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import STRATEGY_COLOURS
from pdgc_core.publish.plotting.stability import sets_label
from pdgc_core.publish.sweeps import write_summary
from pdgc_core.study.sweeps.robust import load_robust, summarise_robust

__all__ = ["PLOTTED", "plot_robust", "summarise_robust_folder", "write_robust_summary"]

# label in the rows -> (legend, colour, marker, filled): nominal ("0") ones open, per-set ones filled
PLOTTED = {
    "CEsc": ("CEsc, tuned per set", STRATEGY_COLOURS["CEsc"], "o", True),
    "set_PPO": ("PPO, trained per set", STRATEGY_COLOURS["PPO"], "o", True),
    "CEsc0": ("CEsc, nominal", STRATEGY_COLOURS["CEsc"], "s", False),
    "CMort0": ("CMort, nominal", STRATEGY_COLOURS["CMort"], "s", False),
    "PPO0": ("PPO, nominal", STRATEGY_COLOURS["PPO"], "s", False),
    "PPO0+GP": ("PPO+GP, nominal", STRATEGY_COLOURS["PPO+GP"], "s", False),
    "robust": ("robust PPO", STRATEGY_COLOURS["robust PPO"], "D", True),
    "robust+GP": ("robust PPO+GP", STRATEGY_COLOURS["robust PPO+GP"], "D", True),
}


def plot_robust(summary: pd.DataFrame) -> Figure:
    """Left: each strategy's mean reward over sets (bar: standard deviation) against the
    strength; right: its difference to per-set CEsc, as in the stability figure."""
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.4), sharex=True, layout="constrained")
    x = summary["sigma_param"].to_numpy()
    step = 0.0035
    for k, (label, (legend, colour, marker, filled)) in enumerate(PLOTTED.items()):
        dx = (k - (len(PLOTTED) - 1) / 2) * step
        style = {"fmt": marker, "capsize": 3, "color": colour, "ms": 6, "label": legend}
        style["mfc"] = colour if filled else "white"
        axes[0].errorbar(x + dx, summary[f"{label}_mean"], yerr=summary[f"{label}_sd"].fillna(0.0), **style)
        if label != "CEsc":
            d, sd = summary[f"{label}_minus_CEsc_mean"], summary[f"{label}_minus_CEsc_sd"].fillna(0.0)
            axes[1].errorbar(x + dx, d, yerr=sd, **style)
    axes[1].axhline(0.0, color=STRATEGY_COLOURS["CEsc"], lw=1, ls=":")
    for ax in axes:
        ax.set_xticks(x, [f"{v:g}" for v in x])  # one tick per strength, under its dodged cluster
    axes[0].set(xlabel=r"perturbation strength $\sigma_{param}$", ylabel="mean reward on the true model")
    axes[0].set_title(f"Reward on the perturbed model ({sets_label(summary)})")
    axes[1].set(xlabel=r"perturbation strength $\sigma_{param}$", ylabel="difference to per-set CEsc")
    axes[1].set_title("Difference to the CEsc tuned on the true model")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, frameon=False)
    return fig


def write_robust_summary(table: pd.DataFrame, out: str | Path, name: str = "") -> pd.DataFrame:
    """``table_robust[_NAME].csv``, ``fig_model4_robust[_NAME].{png,pdf}`` and every row in
    ``robust_rows[_NAME].csv`` in ``out``; returns the summary."""
    summary = summarise_robust(table)
    tables = {"table_robust": summary, "robust_rows": table}
    write_summary(out, name, tables, {"fig_model4_robust": plot_robust(summary)})
    return summary


def summarise_robust_folder(
    folder: str | Path, figures: str | Path | None = None, name: str = ""
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Summary, table and figure of the rows in ``folder`` (written to ``figures``, default
    the folder itself); returns the summary and the rows left out (file name -> why)."""
    table, left_out = load_robust(folder)
    return write_robust_summary(table, Path(figures) if figures else Path(folder), name), left_out
