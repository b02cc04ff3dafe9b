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

__all__ = [
    "CONVERGED",
    "PLOTTED",
    "converged_table",
    "plot_robust",
    "plot_robust_converged",
    "summarise_robust_folder",
    "write_robust_summary",
]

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

# the agents of a learners folder, trained to convergence (robust rows made with --learners)
CONVERGED = {
    "PPOc": ("PPO, nominal, converged", STRATEGY_COLOURS["PPO"], "v", False),
    "robustc": ("robust PPO, converged", STRATEGY_COLOURS["robust PPO"], "P", True),
    "robustc_curriculum": ("robust PPO, converged, curriculum", STRATEGY_COLOURS["robust PPO"], "*", True),
}
# each paired difference of the converged figure: (summary column, legend, colour, marker, filled)
CONVERGED_PAIRS = (
    ("robustc_vs_PPOc", "robust minus nominal, converged", *CONVERGED["robustc"][1:]),
    (
        "robustc_curriculum_vs_PPOc",
        "curriculum minus nominal, converged",
        *CONVERGED["robustc_curriculum"][1:],
    ),
    ("robust_vs_PPO0", "robust minus nominal, study budget", *PLOTTED["robust"][1:3], False),
)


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


def plot_robust_converged(summary: pd.DataFrame) -> Figure:
    """Left: the converged agents' mean reward over sets (bar: standard deviation) beside the
    nominal and per-set CEsc; right: the converged robust agents' paired difference to the
    converged nominal PPO (95 % interval over sets), and the study-budget robust agent's to the
    shipped nominal PPO."""
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.4), sharex=True, layout="constrained")
    x = summary["sigma_param"].to_numpy()
    shown = {k: PLOTTED[k] for k in ("CEsc", "CEsc0")} | CONVERGED
    for k, (label, (legend, colour, marker, filled)) in enumerate(shown.items()):
        x_k = x + (k - (len(shown) - 1) / 2) * 0.004
        sd = summary[f"{label}_sd"].fillna(0.0)
        _marker(axes[0], x_k, summary[f"{label}_mean"].to_numpy(), sd, legend, colour, marker, filled)
    for k, (name, legend, colour, marker, filled) in enumerate(CONVERGED_PAIRS):
        mean = summary[name].to_numpy()
        err = [mean - summary[f"{name}_ci_low"].to_numpy(), summary[f"{name}_ci_high"].to_numpy() - mean]
        _marker(axes[1], x + (k - 1) * 0.004, mean, err, legend, colour, marker, filled)
    axes[1].axhline(0.0, color=STRATEGY_COLOURS["PPO"], lw=1, ls=":")
    for ax in axes:
        ax.set_xticks(x, [f"{v:g}" for v in x])
        ax.set_xlabel(r"perturbation strength $\sigma_{param}$")
    axes[0].set(ylabel="mean reward on the true model")
    axes[0].set_title(f"Converged agents, perturbed models ({sets_label(summary)})")
    axes[1].set(ylabel="paired difference (95 % interval)")
    axes[1].set_title("Trained across models minus trained on the nominal model")
    (h0, l0), (h1, l1) = (ax.get_legend_handles_labels() for ax in axes)
    handles, labels = h0 + h1, l0 + l1
    fig.legend(handles, labels, loc="outside lower center", ncol=3, frameon=False)
    return fig


def _marker(ax, x, y, yerr, legend: str, colour: str, marker: str, filled: bool) -> None:
    """One strategy's points with error bars, open or filled (a star drawn larger)."""
    ax.errorbar(
        x, y, yerr=yerr, fmt=marker, capsize=3, color=colour, ms=9 if marker == "*" else 6,
        mfc=colour if filled else "white", label=legend,
    )  # fmt: skip


def converged_table(summary: pd.DataFrame, converged: pd.DataFrame) -> pd.DataFrame:
    """Per strength, the converged agents' means and their paired differences to the
    converged nominal PPO and to the nominal CEsc (with intervals), beside the study-budget
    robust agent, and ``converged``'s counts of the agents that met the convergence rule
    (:func:`pdgc_core.study.sweeps.robust.learned_convergence`)."""
    cols = ["sigma_param", "sets", "CEsc_mean", "CEsc0_mean", "PPO0_mean", "robust_mean"]
    cols += [f"{label}_mean" for label in CONVERGED]
    for label in ("robustc", "robustc_curriculum"):
        for other in ("PPOc", "CEsc0"):
            cols += [f"{label}_vs_{other}{end}" for end in ("", "_ci_low", "_ci_high")]
    return summary[cols].merge(converged, on="sigma_param", how="left", validate="one_to_one")
