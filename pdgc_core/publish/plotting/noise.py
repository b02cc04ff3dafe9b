"""Figure of notebook 9: each strategy's mean reward against measurement and implementation error."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import strategy_colour

__all__ = ["plot_noise"]  # the figure; its names are read by notebook 9 from here

# strategy key of the sweep -> (strategy in the palette, line style): a variant keeps its
# strategy's colour
STYLE = {
    "cesc": ("CEsc", "-"),
    "cesc_fixed": ("CEsc", ":"),
    "cmort": ("CMort", "-"),
    "precautionary": ("Precautionary", "-"),
    "ppo": ("PPO", "-"),
    "ppo_stack": ("PPO", "--"),
    "optimal": ("Optimal (DP)", "-"),
}


def strategy_names(stack: int) -> dict[str, str]:
    """The printed name of each strategy key of the noise sweep (``stack``: the estimates the
    filtering PPO sees)."""
    return {
        "cesc": "CEsc",
        "cesc_fixed": "CEsc (tuned without noise)",
        "cmort": "CMort",
        "precautionary": "Precautionary",
        "ppo": "PPO",
        "ppo_stack": f"PPO (last {stack} estimates)",
        "optimal": "Optimal (DP; certainty-equivalent under $s_m$)",
    }


LEARNED = ("ppo", "ppo_stack")


def unconverged(rows: pd.DataFrame) -> np.ndarray:
    """Rows of learners trained to convergence that reached their step cap unconverged."""
    if "converged" not in rows:
        return np.zeros(len(rows), dtype=bool)
    return rows["converged"].map(lambda v: v is False or v == 0).to_numpy(dtype=bool)


def learner_budget(rows: pd.DataFrame) -> str:
    """How a learner's rows were trained: ``0.3 M steps, 1 seed`` (a fixed budget) or ``to
    convergence, 3 seeds``, with the number of rows that reached the cap unconverged."""
    if "train_steps" not in rows and "converged" not in rows:
        return ""  # rows that do not say how they were trained
    steps = rows["train_steps"].max() if "train_steps" in rows else np.nan
    seeds = (
        rows["seed_means"].map(len).max() if "seed_means" in rows and rows["seed_means"].notna().any() else 1
    )
    seeds_text = f"{int(seeds)} seed{'s' * (int(seeds) > 1)}"
    if "converged" in rows and rows["converged"].notna().any():
        cap = int(unconverged(rows).sum())
        return f"to convergence, {seeds_text}" + (f"; {cap} at the cap, hollow" if cap else "")
    return f"{steps / 1e6:.1f} M steps, {seeds_text}" if np.isfinite(steps) else seeds_text


def legend_labels(table: pd.DataFrame, stack: int) -> dict[str, str]:
    """:func:`strategy_names`, with each learner's budget (:func:`learner_budget`) and the
    models that have rows where a strategy lacks some (the DP of Models 3-4)."""
    labels = strategy_names(stack)
    models = sorted(table["model"].unique())
    for key in LEARNED:
        rows = table[table["strategy"] == key]
        budget = "" if rows.empty else learner_budget(rows)
        if budget:  # "PPO (0.3 M steps, 1 seed)", "PPO (last 4 estimates; 0.3 M steps, 1 seed)"
            name = labels[key]
            labels[key] = f"{name[:-1]}; {budget})" if name.endswith(")") else f"{name} ({budget})"
    for key in labels:
        have = sorted(table.loc[table["strategy"] == key, "model"].unique())
        if have and have != models:
            names = " and ".join(m.replace("model", "") for m in have)
            labels[key] += f", Model{'s' * (len(have) > 1)} {names} only"
    return labels


def plot_noise(table: pd.DataFrame, stack: int = 4) -> Figure:
    """Rows: models; left column against measurement error s_m (s_i = 0), right against
    implementation error s_i (s_m = 0); one line per strategy with its 95 % interval, a
    learner's budget in its label, a hollow marker where it reached its cap unconverged.
    ``table`` from :func:`pdgc_core.study.sweeps.noise.load_noise_table`; ``stack``: the
    estimates the filtering PPO sees."""
    labels = legend_labels(table, stack)
    models = sorted(table["model"].unique())
    height = 3.1 * len(models) + 0.7  # the last 0.7 inch holds the legend
    fig, axes = plt.subplots(
        len(models), 2, figsize=(10, height), squeeze=False, sharex="col", layout="constrained"
    )
    for r, model in enumerate(models):
        part = table[table["model"] == model]
        for c, (axis, other, name) in enumerate(
            (("obs_noise", "impl_noise", "measurement"), ("impl_noise", "obs_noise", "implementation"))
        ):
            ax = axes[r, c]
            for key, (strategy, style) in STYLE.items():
                colour = strategy_colour(strategy)
                rows = part[(part["strategy"] == key) & (part[other] == 0)].sort_values(axis)
                if rows.empty:
                    continue
                x = rows[axis].to_numpy()
                ax.plot(x, rows["mean_reward"], style, marker="o", ms=3, color=colour, label=labels[key])
                cap = unconverged(rows)
                if cap.any():  # a cap reached unconverged: a hollow marker over the point
                    ax.plot(x[cap], rows["mean_reward"][cap], "o", ms=5, mfc="white", color=colour)
                ax.fill_between(x, rows["ci_low"], rows["ci_high"], color=colour, alpha=0.12, lw=0)
            ax.set_title(f"{model.replace('model', 'Model ')}: {name} error", fontsize=10)
            if c == 0:
                ax.set_ylabel("mean reward")
            if r == len(models) - 1:
                ax.set_xlabel(
                    r"$s_m$ (lognormal sd of the estimate)" if c == 0 else r"$s_i$ (of the mortality)"
                )
            ax.set_xticks(np.unique(table[axis]))
    shown: dict[str, object] = {}  # every strategy once, whichever panel has it
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            shown.setdefault(label, handle)
    fig.legend(
        list(shown.values()), list(shown), loc="outside lower center", ncol=3, frameon=False, fontsize=8
    )
    return fig
