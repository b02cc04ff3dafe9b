"""The learners study's summary for readers: each variant across training seeds, with and
without its end game, as a fraction of the DP value, and which variant beats which."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.core.models import make_model
from pdgc_core.publish.sweeps import dp_values, write_summary
from pdgc_core.study.across_seeds import across_seeds
from pdgc_core.study.sweeps.learners import VARIANTS, learner_scores, load_learners

__all__ = [
    "against_study",
    "learners_table",
    "plot_learner_curves",
    "plot_learners",
    "summarise_learners_folder",
]

# every variant is compared with PPO as shipped and with the same 200-year training without a clock
BASELINES = ("ppo", "ppo-truncated")


def learners_table(
    table: pd.DataFrame, optimum: dict[str, float] | None = None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One line per (model, variant, end game or not): across-seed mean [95 % CI] (seeds and
    episodes resampled), its fraction of the DP value, survival, steps, CPU seconds and the
    share of seeds that converged; and the probabilities of improvement of each variant over
    :data:`BASELINES` and of the end game over the agent alone."""
    optimum = optimum or dp_values()
    lines, pairs = [], []
    for model, part in table.groupby("model", sort=False):
        scores = {}
        for end_game in (False, True):
            for (_, variant), runs in learner_scores(part, end_game).items():
                scores[(variant, end_game)] = runs
        names = {key: f"{key[0]}{' + end game' if key[1] else ''}" for key in scores}
        improve = [
            (names[(v, e)], names[(base, e)])
            for base in BASELINES
            for v, e in scores
            if (base, e) in scores and v != base
        ]
        improve += [(names[(v, True)], names[(v, False)]) for v, e in scores if e]
        across, better = across_seeds({names[k]: v for k, v in scores.items()}, improve=improve)
        across = across.set_index("policy")
        for (variant, end_game), name in names.items():
            rows = part[part["variant"] == variant]
            a = across.loc[name]
            prefix = "end_game_" if end_game else ""
            lines.append(
                {
                    "Model": make_model(model).name,
                    "variant": variant,
                    "end_game": end_game,
                    "seeds": int(a["runs"]),
                    "mean": a["mean"],
                    "ci_low": a["mean_ci_low"],
                    "ci_high": a["mean_ci_high"],
                    "fraction_of_optimum": a["mean"] / optimum[model],
                    "survival": float(rows[f"{prefix}survival"].mean()),
                    "steps": float(rows["steps"].mean()),
                    "train_cpu_s": float(rows["train_cpu_s"].mean()),
                    "converged": float(rows["converged"].mean()),
                }
            )
        pairs.append(better.assign(Model=make_model(model).name))
    return pd.DataFrame(lines), pd.concat(pairs, ignore_index=True)


def plot_learners(summary: pd.DataFrame) -> Figure:
    """Per model, each variant's across-seed mean as a fraction of the DP value with its
    interval, the agent alone (filled) and with its end game (hollow)."""
    models = list(dict.fromkeys(summary["Model"]))
    fig, axes = plt.subplots(1, len(models), figsize=(4.4 * len(models), 3.4), constrained_layout=True)
    for ax, model in zip(np.atleast_1d(axes), models, strict=True):
        part = summary[summary["Model"] == model]
        variants = [v for v in VARIANTS if v in set(part["variant"])]  # in the study's order
        for end_game, dx, face in ((False, -0.12, None), (True, 0.12, "white")):
            rows = part[part["end_game"] == end_game].set_index("variant").reindex(variants)
            scale = rows["fraction_of_optimum"] / rows["mean"]
            x = np.arange(len(variants)) + dx
            err = [(rows["mean"] - rows["ci_low"]) * scale, (rows["ci_high"] - rows["mean"]) * scale]
            label = "with its end game" if end_game else "agent alone"
            ax.errorbar(x, rows["fraction_of_optimum"], yerr=err, fmt="o", mfc=face, capsize=3, label=label)
        seeds = part.drop_duplicates("variant").set_index("variant")["seeds"]
        ticks = [f"{v} ({seeds[v]} seed{'s' if seeds[v] > 1 else ''})" for v in variants]
        ax.set_xticks(range(len(variants)), ticks, rotation=30, ha="right")
        ax.set_title(model)
    np.atleast_1d(axes)[0].set_ylabel("across-seed mean / DP value")
    np.atleast_1d(axes)[-1].legend(fontsize=8)
    return fig


def plot_learner_curves(table: pd.DataFrame, optimum: dict[str, float], variants: list[str]) -> Figure:
    """Per model, the held-out curve of every seed of ``variants`` as a fraction of the DP value
    against training steps (one colour per variant; a cross where a run stopped unconverged)."""
    models = list(dict.fromkeys(table["model"]))
    fig, axes = plt.subplots(
        1, len(models), figsize=(4.4 * len(models), 3.2), squeeze=False, layout="constrained"
    )
    for ax, model in zip(axes[0], models, strict=True):
        for variant in variants:
            runs = table[(table["model"] == model) & (table["variant"] == variant)]
            colour = None  # the axes' next colour for the first seed, the same for the others
            for _, run in runs.iterrows():
                steps = np.asarray(run["curve_steps"]) / 1e6
                frac = np.asarray(run["curve_reward"]) / optimum[model]
                label = variant if colour is None else None
                (line,) = ax.plot(steps, frac, color=colour, lw=1, alpha=0.8, label=label)
                colour = line.get_color()
                if not run["converged"]:
                    ax.plot(steps[-1], frac[-1], "x", color=colour)
        ax.set_ylim(max(0.0, ax.get_ylim()[0]), 1.02)
        ax.set_title(make_model(model).name)
        ax.set_xlabel("training steps (millions)")
    axes[0][0].set_ylabel("held-out mean / DP value")
    axes[0][-1].legend(fontsize=7)
    return fig


def against_study(
    table: pd.DataFrame,
    variants: dict[str, str],
    study: dict[str, np.ndarray],
    optimum: dict[str, float] | None = None,
    simulated: dict[str, float] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The best agent of each model (``variants``: model -> its variant in ``table``), alone and
    with its end game, beside the study's PPO agents (``study``: model -> their ``(seeds,
    episodes)`` rewards on the same evaluation episodes): across-seed mean [95 % CI], fraction of
    the DP value and, given ``simulated`` (model -> the optimal policy's mean reward on the
    same episodes), of that mean; and the probabilities that the best agent beats the study's PPO."""
    optimum = optimum or dp_values()
    lines, pairs = [], []
    for model, variant in variants.items():
        part = table[table["model"] == model]
        scores = {
            "study PPO": np.asarray(study[model], dtype=float),
            "best agent": learner_scores(part)[(model, variant)],
            "best agent + end game": learner_scores(part, end_game=True)[(model, variant)],
        }
        improve = [("best agent", "study PPO"), ("best agent + end game", "study PPO")]
        across, better = across_seeds(scores, improve=improve)
        for _, a in across.iterrows():
            lines.append(
                {
                    "Model": make_model(model).name,
                    "policy": a["policy"],
                    "variant": "" if a["policy"] == "study PPO" else variant,
                    "seeds": int(a["runs"]),
                    "mean": a["mean"],
                    "ci_low": a["mean_ci_low"],
                    "ci_high": a["mean_ci_high"],
                    "fraction_of_optimum": a["mean"] / optimum[model],
                    **({} if simulated is None else {"fraction_of_simulated": a["mean"] / simulated[model]}),
                }
            )
        pairs.append(better.assign(Model=make_model(model).name))
    return pd.DataFrame(lines), pd.concat(pairs, ignore_index=True) if pairs else pd.DataFrame()


def summarise_learners_folder(
    folder: str | Path, figures: str | Path | None = None, name: str = ""
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Tables and figure of the rows in ``folder`` that belong to its study (written to
    ``figures``, default the folder itself); returns the table and the rows left out."""
    rows = load_learners(folder)
    summary, better = learners_table(rows.table)
    tables = {"table_learners": summary, "table_learners_improvement": better}
    write_summary(
        Path(figures) if figures else Path(folder), name, tables, {"fig_learners": plot_learners(summary)}
    )
    return summary, rows.left_out
