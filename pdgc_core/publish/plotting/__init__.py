"""Figures and tables of the study. Every function returns a matplotlib Figure (or writes
a table); :func:`save_figure` writes PNG and PDF side by side, :func:`save_table` CSV and
LaTeX, both through a temporary file so that nothing half-written is left behind."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")  # headless by default; notebooks set their own inline backend

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.publish.outputs import check_output
from pdgc_core.strategies.tuning import TuningResult
from pdgc_core.utils.files import atomic_write

__all__ = [
    "STRATEGY_COLOURS",
    "plot_classical_policies",
    "plot_cmort_tradeoff",
    "plot_episode_histograms",
    "plot_fixed_points",
    "plot_learning_curves",
    "plot_managed_timeseries",
    "plot_model1_policies",
    "plot_policy_projections",
    "plot_reward_distributions",
    "plot_seed_means",
    "plot_stability",
    "plot_summary",
    "plot_tuning_grid",
    "plot_tuning_heatmap",
    "plot_unharvested",
    "save_figure",
    "save_table",
]

STRATEGY_COLOURS = {"CEsc": "#1b9e77", "CMort": "#d95f02", "PPO": "#7570b3", "PPO+GP": "#e7298a"}
SPECIES_COLOURS = {"X": "#1f77b4", "Y": "#ff7f0e", "Z": "#2ca02c"}
STRATEGIES = tuple(STRATEGY_COLOURS)

plt.rcParams.update(
    {"figure.dpi": 110, "savefig.dpi": 150, "axes.spines.top": False, "axes.spines.right": False}
)


def _colour(label: str, i: int = 0) -> str:
    return STRATEGY_COLOURS.get(label, f"C{i % 10}")


# --- writing files -----------------------------------------------------------------------


def save_figure(fig: Figure, name: str, figures_dir: str | os.PathLike[str], *, verbose: bool = True) -> None:
    """Write ``name.png`` and ``name.pdf`` to ``figures_dir``; ``name`` must be a figure of
    :data:`pdgc_core.publish.outputs.OUTPUTS`."""
    check_output(name, "figure")
    folder = Path(figures_dir)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        path = folder / f"{name}.{ext}"
        atomic_write(path, lambda p, ext=ext: fig.savefig(p, format=ext, bbox_inches="tight"))
        paths.append(path)
    _report(paths, verbose)


def _report(paths: list[Path], verbose: bool) -> None:
    if verbose:
        print(f"wrote {', '.join(p.name for p in paths)} in {paths[0].parent}")


def save_table(
    table: pd.DataFrame,
    name: str,
    figures_dir: str | os.PathLike[str],
    *,
    caption: str = "",
    float_format: str = "{:.3f}",
    escape: bool = True,
    verbose: bool = True,
) -> None:
    """Write ``name.csv`` and ``name.tex`` (booktabs, our caption) to ``figures_dir``;
    cell text is LaTeX-escaped unless ``escape=False`` (cells already written in LaTeX);
    ``name`` must be a table of :data:`pdgc_core.publish.outputs.OUTPUTS`."""
    check_output(name, "table")
    folder = Path(figures_dir)
    folder.mkdir(parents=True, exist_ok=True)
    csv, tex = folder / f"{name}.csv", folder / f"{name}.tex"
    atomic_write(csv, lambda p: table.to_csv(p, index=False))
    # pandas right-aligns numbers; float columns stay left-aligned, as they always were here
    numeric = set(table.select_dtypes(include=["number", "bool"]).columns)
    align = "".join(
        "r" if c in numeric and not pd.api.types.is_float_dtype(table[c]) else "l" for c in table.columns
    )
    latex = table.to_latex(
        index=False,
        escape=escape,
        caption=caption or None,
        label=f"tab:{name}",
        float_format=float_format.format,
        na_rep="",
        column_format=align,
    )
    atomic_write(tex, lambda p: p.write_text(latex))
    _report([csv, tex], verbose)


# --- Notebook 1: classical management --------------------------------------------------------


def plot_classical_policies(
    policies: Mapping[str, object], trajectories: Mapping[str, pd.DataFrame], x_max: float = 1.0
) -> Figure:
    """Top: mortality and harvest against X for each (one-fishery) policy; bottom: X and
    the yearly harvest over time in managed episodes (one line per episode)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    x = np.linspace(0.0, x_max, 401)
    for i, (label, policy) in enumerate(policies.items()):
        m = np.asarray(policy(x[:, None]))[:, 0]
        c = _colour(label, i)
        axes[0, 0].plot(x, m, color=c, lw=2, label=label)
        axes[0, 1].plot(x, m * x, color=c, lw=2, label=label)
    axes[0, 1].plot(x, x, color="0.6", ls=":", lw=1, label="whole stock")
    axes[0, 0].set(xlabel="stock X before harvest", ylabel="mortality $M_X$", title="Policy shape")
    axes[0, 1].set(xlabel="stock X before harvest", ylabel="harvest $M_X X$", title="Harvest taken")
    axes[0, 1].set_ylim(0, 0.6)
    for i, (label, traj) in enumerate(trajectories.items()):
        c = _colour(label, i)
        for j, (_, ep) in enumerate(traj.groupby("episode")):
            kw = {"label": label} if j == 0 else {}
            axes[1, 0].plot(ep["t"], ep["X"], color=c, lw=1, alpha=0.7, **kw)
            axes[1, 1].plot(ep["t"], ep["harvest"], color=c, lw=1, alpha=0.7, **kw)
    axes[1, 0].set(xlabel="year t", ylabel="stock X", title="Managed stock")
    axes[1, 1].set(xlabel="year t", ylabel="harvest in year t", title="Yearly harvest")
    for ax in axes.flat:
        ax.legend(frameon=False, fontsize=9)
    return fig


# --- Notebook 2: models ----------------------------------------------------------------------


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


# --- Notebook 3: RL -------------------------------------------------------------------------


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
        for i, (_, part) in enumerate(runs):
            ev = part.dropna(subset=["eval_mean_reward"])
            label = "PPO evaluation" if i == 0 else None
            if many and i == 0:
                label = f"PPO evaluation, {len(runs)} seeds"
            top.plot(
                ev["steps"],
                ev["eval_mean_reward"],
                color=_colour("PPO"),
                marker="o" if not many else None,
                ms=3,
                lw=1.5 if not many else 1.0,
                alpha=1.0 if not many else 0.7,
                label=label,
            )
            if "mean_episode_reward" in part:
                ended = part.dropna(subset=["mean_episode_reward"])
                bottom.plot(ended["steps"], ended["mean_episode_reward"], color="0.45", lw=1.0)
                train = ended if train.empty else train
        if references and key in references:
            top.axhline(references[key], color=_colour("CEsc"), ls="--", lw=1, label="tuned CEsc")
        top.set(title=make_model(key).name, ylabel="evaluation reward (200 years)")
        top.legend(frameon=False, fontsize=8)
        bottom.set_xlim(top.get_xlim())
        if train.empty:
            msg = "no training episode has ended:\nwithout a time limit they end\nonly at a near-extinction"
            bottom.text(0.5, 0.5, msg, transform=bottom.transAxes, ha="center", va="center", color="0.4")
            bottom.set_yticks([])
        bottom.set(xlabel="environment steps", ylabel="training episode reward (no time limit)")
        for ax in (top, bottom):
            ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    return fig


# --- Notebook 4: tuning -------------------------------------------------------------------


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
                c = _colour("CMort" if strategy == "cmort" else "CEsc")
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


# --- Notebook 5: results ----------------------------------------------------------------------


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
                b.set_facecolor(_colour(label, i))
                b.set_alpha(0.35)
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(d)), d, s=8, color=_colour(label, i), alpha=0.8)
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
        c = _colour(label, i)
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
    c = _colour("CMort")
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
        ax.scatter(grid["X"], grid[label], s=14, color=_colour(label), label=label, zorder=3)
        ax.set(xlabel="stock X (natural units)", title=f"Model 1: {label}")
        ax.legend(frameon=False, fontsize=9)
    axes[0].set_ylabel("mortality $M_X$")
    return fig


def _bilinear_colours(reward: np.ndarray, survival: np.ndarray) -> np.ndarray:
    """Two-dimensional colour: corners (low reward, low survival) grey, (high, low) orange,
    (low, high) blue, (high, high) green."""
    corners = {
        k: np.array(to_rgb(v))
        for k, v in {"00": "#d9d9d9", "10": "#f28e2b", "01": "#4e79a7", "11": "#2ca02c"}.items()
    }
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
            col = _colour(name, i)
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


def plot_stability(summary: pd.DataFrame, title: str = "") -> Figure:
    """Mean (marker) and standard deviation (bar) over parameter sets of DRL minus CEsc
    against the perturbation strength; ``summary`` from :func:`pdgc_core.study.stability.summarise`."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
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
    lo, hi = int(summary["sets"].min()), int(summary["sets"].max())
    n = f"{lo}" if lo == hi else f"{lo}-{hi}"
    ax.set(
        xlabel=r"perturbation strength $\sigma_{param}$",
        ylabel="mean reward difference to CEsc",
        title=title or f"DRL advantage over CEsc under perturbed parameters ({n} set(s) per strength)",
    )
    ax.legend(frameon=False)
    return fig
