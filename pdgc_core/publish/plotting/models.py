"""Figures of notebook 2: the models without fishing (fixed points, unharvested runs)."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pdgc_core.core.models import make_model
from pdgc_core.publish.plotting.common import SPECIES_COLOURS

__all__ = ["plot_fixed_points", "plot_unharvested"]


def plot_fixed_points(table: pd.DataFrame, mark: float | None = None) -> Figure:
    """Fixed points of Model 1 against beta*H: stable solid, unstable dotted."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    for _, part in table.groupby("branch", sort=False):
        part = part.sort_values("beta_h")
        for stable, seg in _runs(part, "stable"):
            ax.plot(
                seg["beta_h"],
                seg["X"],
                color="black",
                ls="-" if stable else ":",
                lw=2 if stable else 1.6,
            )
    if mark is not None:
        ax.axvline(mark, color="tab:red", lw=1, ls="--")
        ax.text(mark, ax.get_ylim()[1] * 0.97, f"  Model 1: $\\beta H$ = {mark:g}", color="tab:red", va="top")
    handles = [
        Line2D([], [], color="black", lw=2, label="stable fixed point"),
        Line2D([], [], color="black", lw=1.6, ls=":", label="unstable fixed point"),
    ]
    ax.legend(handles=handles, frameon=False, loc="lower left")
    ax.set(xlabel=r"predation pressure $\beta H$", ylabel=r"fixed point $X^*$", title="Model 1 without noise")
    return fig


def _runs(part: pd.DataFrame, col: str):
    """Consecutive rows with the same value of ``col``."""
    ids = (part[col] != part[col].shift()).cumsum()
    for _, seg in part.groupby(ids):
        yield bool(seg[col].iloc[0]), seg


def plot_unharvested(trajectories: Mapping[str, pd.DataFrame]) -> Figure:
    """One panel per model: every species over time without fishing."""
    n = len(trajectories)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.4), sharey=True, constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, (key, traj) in zip(axes, trajectories.items(), strict=True):
        spec = make_model(key)
        for s in spec.species:
            for j, (_, ep) in enumerate(traj.groupby("episode")):
                kw = {"label": s} if j == 0 else {}
                ax.plot(ep["t"], ep[s], color=SPECIES_COLOURS[s], lw=1, alpha=0.8, **kw)
        ax.axhline(spec.threshold, color="0.5", ls=":", lw=1)
        ax.set(title=f"{spec.name}", xlabel="year t")
        ax.legend(frameon=False, fontsize=9, loc="upper right")
    axes[0].set_ylabel("population (natural units)")
    axes[0].text(1, 0.06, "near-extinction threshold", fontsize=8, color="0.4", va="bottom")
    return fig
