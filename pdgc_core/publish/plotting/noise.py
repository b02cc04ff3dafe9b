"""Figure of notebook 8: each strategy's mean reward against measurement and implementation error."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import strategy_colour

__all__ = ["plot_noise"]  # the figure; its names are read by notebook 8 from here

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


def legend_labels(table: pd.DataFrame, stack: int) -> dict[str, str]:
    """:func:`strategy_names`, with the models that have rows where a strategy lacks some
    (the DP of Models 3-4)."""
    labels = strategy_names(stack)
    models = sorted(table["model"].unique())
    for key in labels:
        have = sorted(table.loc[table["strategy"] == key, "model"].unique())
        if have and have != models:
            names = " and ".join(m.replace("model", "") for m in have)
            labels[key] += f", Model{'s' * (len(have) > 1)} {names} only"
    return labels


def plot_noise(table: pd.DataFrame, stack: int = 4) -> Figure:
    """Rows: models; left column against measurement error s_m (s_i = 0), right against
    implementation error s_i (s_m = 0); one line per strategy with its 95 % interval.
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
