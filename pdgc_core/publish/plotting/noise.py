"""Figure of notebook 9: each strategy's mean reward against measurement and implementation error."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["plot_noise"]

# strategy key of the sweep -> (colour, line style)
STYLE = {
    "cesc": ("#1b9e77", "-"),
    "cesc_fixed": ("#1b9e77", ":"),
    "cmort": ("#d95f02", "-"),
    "precautionary": ("#66a61e", "-"),
    "ppo": ("#7570b3", "-"),
    "ppo_stack": ("#7570b3", "--"),
    "optimal": ("black", "-"),
}


def plot_noise(table: pd.DataFrame) -> Figure:
    """Rows: models; left column against measurement error s_m (s_i = 0), right against
    implementation error s_i (s_m = 0); one line per strategy with its 95 % interval.
    ``table`` from :func:`pdgc_core.study.sweeps.noise.load_noise_table`."""
    models = sorted(table["model"].unique())
    height = 3.1 * len(models) + 0.7  # the last 0.7 inch holds the legend
    fig, axes = plt.subplots(len(models), 2, figsize=(10, height), squeeze=False, sharex="col")
    for r, model in enumerate(models):
        part = table[table["model"] == model]
        for c, (axis, other, name) in enumerate(
            (("obs_noise", "impl_noise", "measurement"), ("impl_noise", "obs_noise", "implementation"))
        ):
            ax = axes[r, c]
            for key, (colour, style) in STYLE.items():
                rows = part[(part["strategy"] == key) & (part[other] == 0)].sort_values(axis)
                if rows.empty:
                    continue
                x = rows[axis].to_numpy()
                ax.plot(
                    x, rows["mean_reward"], style, marker="o", ms=3, color=colour, label=rows["label"].iloc[0]
                )
                ax.fill_between(x, rows["ci_low"], rows["ci_high"], color=colour, alpha=0.12, lw=0)
            ax.set_title(f"{model.replace('model', 'Model ')}: {name} error", fontsize=10)
            if c == 0:
                ax.set_ylabel("mean reward")
            if r == len(models) - 1:
                ax.set_xlabel(
                    r"$s_m$ (lognormal sd of the estimate)" if c == 0 else r"$s_i$ (of the mortality)"
                )
            ax.set_xticks(np.unique(table[axis]))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="lower center", ncol=4, frameon=False, fontsize=8, bbox_to_anchor=(0.5, 0.0)
    )
    fig.tight_layout(rect=(0, 0.7 / height, 1, 1))
    return fig
