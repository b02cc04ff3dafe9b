"""Figures of notebooks 1 and 4: the classical rules (CMort, CEsc) and their grid tuning."""

from __future__ import annotations

from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.core.models import make_model
from pdgc_core.publish.plotting.common import strategy_colour
from pdgc_core.strategies.tuning import TuningResult

__all__ = ["plot_classical_policies", "plot_tuning_grid", "plot_tuning_heatmap"]


def plot_classical_policies(
    policies: Mapping[str, object], trajectories: Mapping[str, pd.DataFrame], x_max: float = 1.0
) -> Figure:
    """Top: mortality and harvest against X for each (one-fishery) policy; bottom: X and
    the yearly harvest over time in managed episodes (one line per episode)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    x = np.linspace(0.0, x_max, 401)
    for label, policy in policies.items():
        m = np.asarray(policy(x[:, None]))[:, 0]
        c = strategy_colour(label)
        axes[0, 0].plot(x, m, color=c, lw=2, label=label)
        axes[0, 1].plot(x, m * x, color=c, lw=2, label=label)
    axes[0, 1].plot(x, x, color="0.6", ls=":", lw=1, label="whole stock")
    axes[0, 0].set(xlabel="stock X before harvest", ylabel="mortality $M_X$", title="Policy shape")
    axes[0, 1].set(xlabel="stock X before harvest", ylabel="harvest $M_X X$", title="Harvest taken")
    axes[0, 1].set_ylim(0, 0.6)
    for label, traj in trajectories.items():
        c = strategy_colour(label)
        for j, (_, ep) in enumerate(traj.groupby("episode")):
            kw = {"label": label} if j == 0 else {}
            axes[1, 0].plot(ep["t"], ep["X"], color=c, lw=1, alpha=0.7, **kw)
            axes[1, 1].plot(ep["t"], ep["harvest"], color=c, lw=1, alpha=0.7, **kw)
    axes[1, 0].set(xlabel="year t", ylabel="stock X", title="Managed stock")
    axes[1, 1].set(xlabel="year t", ylabel="harvest in year t", title="Yearly harvest")
    for ax in axes.flat:
        ax.legend(frameon=False, fontsize=9)
    return fig


def plot_tuning_heatmap(result: TuningResult, ridge: pd.DataFrame | None = None, title: str = "") -> Figure:
    """Mean reward over a two-parameter tuning grid, best point starred, near-optimal
    points (the ridge) outlined in white."""
    fig, ax = plt.subplots(figsize=(6.2, 5.0), constrained_layout=True)
    _heatmap(ax, result, ridge)
    ax.set_title(title or f"{make_model(result.model).name}: {result.strategy.upper()} tuning")
    return fig


def _heatmap(ax, result: TuningResult, ridge: pd.DataFrame | None = None, colorbar: bool = True):
    p, q = result.params
    pivot = result.table.pivot_table(index=q, columns=p, values="mean_reward")
    xs, ys = pivot.columns.to_numpy(), pivot.index.to_numpy()
    values = pivot.to_numpy()
    # early collapses (rewards near -100) would flatten the scale: start it at zero
    vmin = 0.0 if np.nanmax(values) > 0 else None
    mesh = ax.pcolormesh(xs, ys, values, shading="nearest", cmap="viridis", vmin=vmin)
    if colorbar:
        ax.figure.colorbar(
            mesh, ax=ax, label="mean episode reward", extend="min" if vmin is not None else "neither"
        )
    if ridge is not None and len(ridge):
        ax.scatter(
            ridge[p],
            ridge[q],
            s=12,
            facecolors="none",
            edgecolors="white",
            lw=0.8,
            label="within 1 SE of best",
        )
        if len(ridge) >= 3:
            ax.plot(*_principal_line(ridge[[p, q]].to_numpy()), color="white", ls=":", lw=2, label="ridge")
    bx, by = result.best
    ax.scatter(
        [bx], [by], marker="*", s=160, color="red", edgecolors="white", label=f"best ({bx:.2f}, {by:.2f})"
    )
    ax.set(xlabel=_param_label(p), ylabel=_param_label(q))
    ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    return mesh


def _principal_line(points: np.ndarray, stretch: float = 1.6) -> tuple[np.ndarray, np.ndarray]:
    """Segment along the main axis of a point cloud, ``stretch`` times its extent."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    proj = (points - centre) @ vt[0]
    half = stretch * (proj.max() - proj.min()) / 2
    ends = centre + np.outer([-half, half], vt[0])
    return ends[:, 0], ends[:, 1]


def _param_label(name: str) -> str:
    kind, _, species = name.partition("_")
    return f"mortality $M_{species}$" if kind == "M" else f"escapement $E_{species}$"


def plot_tuning_grid(results: Mapping[str, Mapping[str, TuningResult]]) -> Figure:
    """Rows CMort, CEsc; one column per model: reward curve (one fishery, mean +- sd) or
    heatmap (two fisheries) with the best point starred."""
    keys = list(results)
    fig, axes = plt.subplots(
        2, len(keys), figsize=(3.9 * len(keys), 6.6), constrained_layout=True, squeeze=False
    )
    for col, key in enumerate(keys):
        for row, strategy in enumerate(("cmort", "cesc")):
            ax, res = axes[row, col], results[key][strategy]
            if len(res.params) == 1:
                t, p = res.table, res.params[0]
                c = strategy_colour("CMort" if strategy == "cmort" else "CEsc")
                ax.plot(t[p], t["mean_reward"], color=c)
                ax.fill_between(
                    t[p],
                    t["mean_reward"] - t["sd_reward"],
                    t["mean_reward"] + t["sd_reward"],
                    color=c,
                    alpha=0.2,
                )
                ax.axvline(res.best[0], color="red", lw=1, ls="--")
                ax.set(xlabel=_param_label(p), ylabel="mean reward (band: sd)")
            else:
                _heatmap(ax, res, colorbar=True)
            ax.set_title(f"{make_model(key).name}: {'CMort' if strategy == 'cmort' else 'CEsc'}")
    return fig
