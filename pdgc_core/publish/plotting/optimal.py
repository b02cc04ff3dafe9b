"""Figures of notebook 7: distance to the optimum, and the optimal policy's shape."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import SPECIES_COLOURS, strategy_colour

__all__ = ["plot_gap", "plot_gap_by_year", "plot_policies_vs_time", "plot_shape_vs_time", "plot_shape_vs_z"]


def plot_gap(table: pd.DataFrame, order: list[str]) -> Figure:
    """Each strategy's honest mean reward as a fraction of the optimum, per model (95 % CIs)."""
    models = list(dict.fromkeys(table["Model"]))
    strategies = [s for s in order if s in set(table["policy"])]
    fig, ax = plt.subplots(figsize=(2.3 * len(models) + 1.5, 3.6), layout="constrained")
    width = 0.8 / len(strategies)
    for i, s in enumerate(strategies):
        part = table[table["policy"] == s].set_index("Model").reindex(models)
        x = np.arange(len(models)) + (i - (len(strategies) - 1) / 2) * width
        y = part["fraction_of_optimum"].to_numpy()
        err = np.vstack([y - part["fraction_low"].to_numpy(), part["fraction_high"].to_numpy() - y])
        ax.bar(x, y, width, label=s, yerr=err, capsize=2, color=strategy_colour(s))
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_xticks(np.arange(len(models)), models)
    ax.set_ylabel("mean reward / optimum")
    ax.set_ylim(0.0, 1.08)
    ax.legend(ncol=3, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    return fig


def plot_shape_vs_time(shapes: Mapping[str, pd.DataFrame], cesc: Mapping[str, list[float]]) -> Figure:
    """Optimal escapement against time (one panel per model) beside the tuned CEsc levels."""
    fig, axes = plt.subplots(
        1, len(shapes), figsize=(3.6 * len(shapes), 3.2), squeeze=False, layout="constrained"
    )
    for ax, (name, frame) in zip(axes[0], shapes.items(), strict=True):
        cols = [c for c in frame.columns if c.startswith("E_")]
        for j, col in enumerate(cols):
            sp = col[2:]
            ax.plot(frame["t"], frame[col], color=SPECIES_COLOURS[sp], label=f"optimal, {sp}")
            ax.axhline(cesc[name][j], color=SPECIES_COLOURS[sp], ls="--", lw=1, label=f"CEsc, {sp}")
        ax.set_title(name)
        ax.set_xlabel("step t")
        ax.set_ylabel("escapement (left after harvest)")
        ax.legend(fontsize=7)
    return fig


def plot_shape_vs_z(
    shapes: Mapping[str, pd.DataFrame], cesc: Mapping[str, list[float]], xy: tuple[float, float]
) -> Figure:
    """Optimal escapement of X and Y against the predator Z at a few steps, beside CEsc."""
    fig, axes = plt.subplots(
        1, len(shapes), figsize=(4.2 * len(shapes), 3.4), squeeze=False, layout="constrained"
    )
    for ax, (name, frame) in zip(axes[0], shapes.items(), strict=True):
        steps = sorted(frame["t"].unique())
        styles = ["-", "-.", ":"]
        for k, t in enumerate(steps):
            part = frame[frame["t"] == t]
            for sp in ("X", "Y"):
                style = {"color": SPECIES_COLOURS[sp], "ls": styles[k % 3]}
                ax.plot(part["Z"], part[f"E_{sp}"], **style, label=f"{sp}, t = {t}")
        for j, sp in enumerate(("X", "Y")):
            colour = SPECIES_COLOURS[sp]
            ax.axhline(cesc[name][j], color=colour, ls="--", lw=0.8, alpha=0.6, label=f"CEsc {sp}")
        ax.set_title(f"{name}: from X = {xy[0]:g}, Y = {xy[1]:g}")
        ax.set_xlabel("predator Z")
        ax.set_ylabel("escapement")
        ax.legend(fontsize=7, ncol=2)
    return fig


_STYLES = ("-", "--", ":", "-.")


def plot_policies_vs_time(shapes: Mapping[str, Mapping[str, pd.DataFrame]]) -> Figure:
    """Escapement against time from one state, per model (``shapes``: model -> policy ->
    :func:`~pdgc_core.study.optimum.shape_vs_time` frame): one colour per species, one line
    style per policy (the first, solid, is the optimum)."""
    fig, axes = plt.subplots(
        1, len(shapes), figsize=(3.8 * len(shapes), 3.2), squeeze=False, layout="constrained"
    )
    for ax, (name, by_policy) in zip(axes[0], shapes.items(), strict=True):
        for style, (label, frame) in zip(_STYLES, by_policy.items(), strict=False):
            for col in (c for c in frame.columns if c.startswith("E_")):
                sp = col[2:]
                ax.plot(
                    frame["t"],
                    frame[col],
                    ls=style,
                    color=SPECIES_COLOURS[sp],
                    lw=1.2,
                    label=f"{label}, {sp}",
                )
        ax.set_title(name)
        ax.set_xlabel("step t")
        ax.set_ylabel("escapement (left after harvest)")
        ax.legend(fontsize=6)
    return fig


def plot_gap_by_year(years: pd.DataFrame, order: list[str]) -> Figure:
    """Per model, each strategy's loss against the optimum summed from the first year to year
    ``t`` (:func:`~pdgc_core.study.optimum.gap_by_year`): the curve ends at the strategy's gap,
    and a jump in the last year is the sell-off it missed."""
    models = list(dict.fromkeys(years["model"]))
    fig, axes = plt.subplots(
        1, len(models), figsize=(3.8 * len(models), 3.2), squeeze=False, layout="constrained"
    )
    for ax, model in zip(axes[0], models, strict=True):
        part = years[years["model"] == model]
        for label in (p for p in order if p in set(part["policy"])):
            rows = part[part["policy"] == label].sort_values("t")
            ax.plot(rows["t"], rows["loss"].cumsum(), color=strategy_colour(label), lw=1.2, label=label)
        ax.set_title(model.replace("model", "Model "))
        ax.set_xlabel("step t")
        ax.set_ylabel("loss against the optimum, years 0..t")
        ax.legend(fontsize=7)
    return fig
