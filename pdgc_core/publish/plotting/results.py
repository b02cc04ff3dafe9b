"""Figures of notebook 5: every strategy on every model (rewards, seeds, policy shapes)."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.publish.plotting.common import SPECIES_COLOURS, STRATEGIES, SUMMARY_CORNERS, strategy_colour

__all__ = [
    "plot_cmort_tradeoff",
    "plot_episode_histograms",
    "plot_managed_timeseries",
    "plot_model1_policies",
    "plot_policy_projections",
    "plot_reward_distributions",
    "plot_seed_means",
    "plot_summary",
]


def plot_reward_distributions(episodes: pd.DataFrame, title: str = "", value: str = "reward") -> Figure:
    """Distribution of episode reward per strategy: violin, the episodes as dots, the
    mean as a black bar."""
    labels = [p for p in episodes["policy"].unique()]
    fig, ax = plt.subplots(figsize=(1.8 * len(labels) + 2.5, 4.2), constrained_layout=True)
    data = [episodes.loc[episodes["policy"] == p, value].to_numpy() for p in labels]
    rng = np.random.default_rng(0)  # jitter only; fixed so figures are reproducible
    for i, (label, d) in enumerate(zip(labels, data, strict=True)):
        if len(d) > 1 and np.ptp(d) > 0:
            parts = ax.violinplot(d, positions=[i], widths=0.8, showextrema=False)
            for b in parts["bodies"]:
                b.set_facecolor(strategy_colour(label))
                b.set_alpha(0.35)
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(d)), d, s=8, color=strategy_colour(label), alpha=0.8)
        ax.hlines(d.mean(), i - 0.3, i + 0.3, color="black", lw=2)
        ax.text(i + 0.32, d.mean(), f"{d.mean():.1f}", va="center", fontsize=9)
    ax.set_xticks(range(len(labels)), labels)
    ax.set(ylabel="episode reward (harvest + penalty)", title=title)
    ax.legend(handles=[Line2D([], [], color="black", lw=2, label="mean")], frameon=False, loc="lower right")
    return fig


def plot_episode_histograms(
    episodes: pd.DataFrame, n_first: int = 50, max_steps: int = 200, title: str = ""
) -> Figure:
    """Top row: episode length; bottom row: episode reward; one column per strategy,
    the first ``n_first`` episodes of each."""
    labels = list(episodes["policy"].unique())
    first = episodes[episodes["episode"] < n_first]
    fig, axes = plt.subplots(
        2, len(labels), figsize=(3.2 * len(labels), 5.4), sharey="row", constrained_layout=True, squeeze=False
    )
    r_lo, r_hi = first["reward"].min(), first["reward"].max()
    r_bins = np.linspace(r_lo, r_hi if r_hi > r_lo else r_lo + 1, 21)
    l_bins = np.linspace(0, max_steps, 21)
    for i, label in enumerate(labels):
        part = first[first["policy"] == label]
        c = strategy_colour(label)
        axes[0, i].hist(part["length"], bins=l_bins, color=c)
        axes[1, i].hist(part["reward"], bins=r_bins, color=c)
        axes[0, i].set(title=label, xlabel="episode length (years)")
        axes[1, i].set(xlabel="episode reward")
    axes[0, 0].set_ylabel("episodes")
    axes[1, 0].set_ylabel("episodes")
    if title:
        fig.suptitle(title)
    return fig


def plot_cmort_tradeoff(table: pd.DataFrame, title: str = "") -> Figure:
    """Left: share of episodes with no near-extinction; right: mean reward +- sd; both
    against the fraction of the tuned CMort mortality."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.8), constrained_layout=True)
    names = [f"{100 * f:g}%" for f in table["fraction"]]
    x = np.arange(len(names))
    c = strategy_colour("CMort")
    a.bar(x, 100 * table["survival"], color=c, alpha=0.8)
    err = [
        100 * (table["survival"] - table["survival_ci_low"]),
        100 * (table["survival_ci_high"] - table["survival"]),
    ]
    a.errorbar(x, 100 * table["survival"], yerr=err, fmt="none", color="black", capsize=3)
    a.set(ylabel="episodes without near-extinction (%)", ylim=(0, 105), title="Sustainability")
    b.errorbar(x, table["mean_reward"], yerr=table["sd_reward"], fmt="o", color=c, capsize=4, ms=7)
    b.set(ylabel="mean episode reward (bar: sd)", title="Profit")
    for ax in (a, b):
        ax.set_xticks(x, names)
        ax.set_xlabel("fraction of the tuned CMort mortality")
    if title:
        fig.suptitle(title)
    return fig


PANELS = (  # (axis species, action, colour species)
    ("X", "M_X", "Z"),
    ("X", "M_Y", "Y"),
    ("Y", "M_X", "X"),
    ("Y", "M_Y", "Z"),
)


def plot_policy_projections(
    values: pd.DataFrame,
    reference: pd.DataFrame | None = None,
    title: str = "",
    label: str = "policy",
    reference_label: str = "tuned CEsc",
) -> Figure:
    """A two-fishery policy along the paper's axes: M_X and M_Y against X (rows of the
    G_X grid) and against Y (G_Y), coloured by a third species; ``reference`` (the same
    grid under CEsc) is drawn in grey for comparison."""
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 7.5), constrained_layout=True)
    for ax, (axis, action, colour) in zip(axes.flat, PANELS, strict=True):
        part = values[values["axis"] == axis]
        if reference is not None:
            ref = reference[reference["axis"] == axis].sort_values(axis)
            ax.scatter(ref[axis], ref[action], s=6, color="0.75", label=reference_label, zorder=1)
        sc = ax.scatter(part[axis], part[action], c=part[colour], s=9, cmap="plasma", zorder=2, label=label)
        fig.colorbar(sc, ax=ax, label=f"{colour} (natural units)")
        ax.set(
            xlabel=f"{axis} (natural units)", ylabel=f"${action.replace('_', '_{')}}}$", ylim=(-0.03, 1.03)
        )
        ax.legend(frameon=False, fontsize=8, loc="upper left")
    if title:
        fig.suptitle(title)
    return fig


def plot_managed_timeseries(traj: pd.DataFrame, spec: ModelSpec | str, title: str = "") -> Figure:
    """One managed episode: actions (mortalities) above, populations below."""
    spec = make_model(spec)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, constrained_layout=True)
    for s in spec.harvested_names:
        top.plot(traj["t"], traj[f"M_{s}"], color=SPECIES_COLOURS[s], label=f"$M_{s}$")
    for s in spec.species:
        bottom.plot(traj["t"], traj[s], color=SPECIES_COLOURS[s], label=s)
    bottom.axhline(spec.threshold, color="0.5", ls=":", lw=1, label="threshold")
    top.set(ylabel="mortality (action)", title=title)
    top.set_ylim(bottom=0)
    bottom.set(xlabel="year t", ylabel="population (natural units)")
    for ax in (top, bottom):
        ax.legend(frameon=False, ncol=4, fontsize=9)
    return fig


def plot_model1_policies(grid: pd.DataFrame, cesc_escapement: float | None = None) -> Figure:
    """Model 1: PPO (left) and PPO+GP (right) mortality on a grid of X, with the tuned
    CEsc shape for comparison. ``grid`` has columns X, PPO, PPO+GP."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True, constrained_layout=True)
    for ax, label in zip(axes, ("PPO", "PPO+GP"), strict=True):
        if cesc_escapement is not None:
            x = np.linspace(0, 1, 401)
            ax.plot(
                x,
                np.where(x > cesc_escapement, 1 - cesc_escapement / np.maximum(x, 1e-12), 0),
                color="0.6",
                lw=1.5,
                label="tuned CEsc",
            )
        ax.scatter(grid["X"], grid[label], s=14, color=strategy_colour(label), label=label, zorder=3)
        ax.set(xlabel="stock X (natural units)", title=f"Model 1: {label}")
        ax.legend(frameon=False, fontsize=9)
    axes[0].set_ylabel("mortality $M_X$")
    return fig


def _bilinear_colours(reward: np.ndarray, survival: np.ndarray) -> np.ndarray:
    """Two-dimensional colour: corners (low reward, low survival) grey, (high, low) orange,
    (low, high) blue, (high, high) green."""
    corners = {k: np.array(to_rgb(v)) for k, v in SUMMARY_CORNERS.items()}
    r, s = np.clip(reward, 0, 1)[..., None], np.clip(survival, 0, 1)[..., None]
    return (
        (1 - r) * (1 - s) * corners["00"]
        + r * (1 - s) * corners["10"]
        + (1 - r) * s * corners["01"]
        + r * s * corners["11"]
    )


def plot_summary(table: pd.DataFrame, strategies: Sequence[str] = STRATEGIES) -> Figure:
    """Models (columns) x strategies (rows): each cell's colour says normalised mean reward
    (reward / best reward of that model, clipped to [0, 1]) and survival fraction, with the
    two-dimensional legend at the left."""
    models = list(dict.fromkeys(table["Model"]))
    strategies = [s for s in strategies if s in set(table["policy"])]
    fig = plt.figure(figsize=(2.0 * len(models) + 3.6, 1.0 * len(strategies) + 1.6))
    grid = fig.add_gridspec(1, 2, width_ratios=[1.1, len(models)], wspace=0.25)
    ax = fig.add_subplot(grid[1])
    for j, m in enumerate(models):
        for i, s in enumerate(strategies):
            row = table[(table["Model"] == m) & (table["policy"] == s)]
            if row.empty:
                ax.text(j, i, "n/a", ha="center", va="center", color="0.4")
                continue
            r, sv = float(row["normalised_reward"].iloc[0]), float(row["survival"].iloc[0])
            col = _bilinear_colours(np.array(r), np.array(sv))
            ax.add_patch(plt.Rectangle((j - 0.48, i - 0.45), 0.96, 0.9, color=col))
            ax.text(j, i, f"reward {r:.2f}\nsurvival {100 * sv:.0f}%", ha="center", va="center", fontsize=9)
    ax.set_xlim(-0.5, len(models) - 0.5)
    ax.set_ylim(-0.5, len(strategies) - 0.5)
    ax.set_xticks(range(len(models)), models)
    ax.set_yticks(range(len(strategies)), strategies)
    ax.tick_params(length=0)
    for side in ("left", "bottom"):
        ax.spines[side].set_visible(False)
    ax.set_title("Mean reward (normalised per model) and survival fraction")
    leg = fig.add_subplot(grid[0])
    u = np.linspace(0, 1, 50)
    rr, ss = np.meshgrid(u, u)
    leg.imshow(_bilinear_colours(rr, ss), origin="lower", extent=(0, 1, 0, 1))
    leg.set(
        xlabel="normalised reward",
        ylabel="survival fraction",
        title="colour key",
        xticks=[0, 1],
        yticks=[0, 1],
    )
    leg.set_aspect("equal")
    return fig


def plot_seed_means(
    per_seed: pd.DataFrame, across: pd.DataFrame, strategies: Sequence[str] = STRATEGIES, title: str = ""
) -> Figure:
    """One panel per model: each training seed's mean reward as a point, and per strategy
    the across-seed mean with its bootstrap interval (over seeds and episodes) as a bar.
    Both tables need a ``Model`` column (``per_seed``: ``policy``, ``mean_reward``;
    ``across``: ``policy``, ``mean``, ``mean_ci_low``, ``mean_ci_high``, ``runs``)."""
    models = list(dict.fromkeys(across["Model"]))
    fig, axes = plt.subplots(
        1, len(models), figsize=(3.3 * len(models), 3.8), constrained_layout=True, squeeze=False
    )
    for ax, model in zip(axes[0], models, strict=True):
        a = across[across["Model"] == model].set_index("policy")
        p = per_seed[per_seed["Model"] == model]
        names = [s for s in strategies if s in a.index]
        for i, name in enumerate(names):
            col = strategy_colour(name)
            pts = p.loc[p["policy"] == name, "mean_reward"].to_numpy(dtype=float)
            offsets = np.linspace(-0.12, 0.12, len(pts)) if len(pts) > 1 else np.zeros(1)
            ax.scatter(i + 0.18 + offsets, pts, s=18, color=col, alpha=0.8, zorder=3)
            r = a.loc[name]
            err = [[r["mean"] - r["mean_ci_low"]], [r["mean_ci_high"] - r["mean"]]]
            ax.errorbar(i - 0.12, r["mean"], yerr=err, fmt="s", color=col, ms=6, capsize=4, zorder=4)
        ax.set_xticks(range(len(names)), names, rotation=30)
        ax.set_title(model)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("mean honest reward")
    handles = [
        Line2D([], [], marker="o", ls="", color="0.3", label="one training seed (classical: one tuning)"),
        Line2D([], [], marker="s", ls="-", color="0.3", label="across-seed mean, 95 % bootstrap interval"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, frameon=False)
    if title:
        fig.suptitle(title)
    return fig
