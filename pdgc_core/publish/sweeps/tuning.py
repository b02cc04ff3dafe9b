"""The tuning studies for readers: each model's study in one line, and its trials in a figure."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.core.models import make_model

__all__ = ["plot_tuning", "study_trials", "tuning_table"]

# the searched settings a reader looks at first, in this order
SHOWN = ("net", "activation", "learning_rate", "lr_schedule", "n_steps", "n_epochs", "gamma", "ent_coef")


def study_trials(storage: str | Path) -> pd.DataFrame:
    """Every finished trial of the study in ``storage``: number, state, held-out value (the best
    of its checks, pruned trials too), CPU seconds and parameters."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    (name,) = optuna.get_all_study_names(f"sqlite:///{storage}")
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{storage}")
    rows = []
    for t in study.trials:
        if t.state.name == "RUNNING" or t.state.name == "WAITING":
            continue
        checks = list(t.intermediate_values.values())
        value = t.value if t.value is not None else (max(checks) if checks else np.nan)
        rows.append(
            {
                "number": t.number,
                "state": t.state.name,
                "value": value,
                "cpu_s": t.user_attrs.get("cpu_s", 0.0),
            }
            | {f"p_{k}": v for k, v in t.params.items()}
        )
    return pd.DataFrame(rows)


def tuning_table(studies: Mapping[str, str | Path], optimum: Mapping[str, float]) -> pd.DataFrame:
    """One line per model's study (``studies``: model -> its file): trials, complete and pruned,
    CPU hours, the best trial, its held-out mean and fraction of the DP value, and its settings."""
    from pdgc_core.rl.algos.tuned import tuned_from_study

    lines = []
    for model, path in studies.items():
        trials = study_trials(path)
        best = tuned_from_study(path)
        params = trials.set_index("number").loc[best.trial]
        lines.append(
            {
                "Model": make_model(model).name,
                "trials": len(trials),
                "complete": int((trials["state"] == "COMPLETE").sum()),
                "pruned": int((trials["state"] == "PRUNED").sum()),
                "steps_per_trial": best.steps,
                "cpu_h": trials["cpu_s"].sum() / 3600,
                "best_trial": best.trial,
                "best_held_out": best.value,
                "fraction_of_optimum": best.value / optimum[model],
                "clock": best.flags.get("time_feature", "none"),
                **{k: params.get(f"p_{k}") for k in SHOWN},
            }
        )
    return pd.DataFrame(lines)


def plot_tuning(studies: Mapping[str, str | Path], optimum: Mapping[str, float]) -> Figure:
    """Per model, each trial's held-out score as a fraction of the DP value (pruned hollow) and
    the best so far against the trial number."""
    fig, axes = plt.subplots(
        1, len(studies), figsize=(3.6 * len(studies), 3.2), squeeze=False, layout="constrained"
    )
    for ax, (model, path) in zip(axes[0], studies.items(), strict=True):
        trials = study_trials(path).sort_values("number")
        frac = trials["value"] / optimum[model]
        done = trials["state"] == "COMPLETE"
        ax.plot(trials["number"][done], frac[done], "o", ms=4, label="complete")
        ax.plot(trials["number"][~done], frac[~done], "o", ms=4, mfc="white", label="pruned")
        best = frac.where(done).cummax().ffill()
        ax.step(trials["number"], best, where="post", color="k", lw=1, label="best so far")
        low = max(0.5, float(np.nanmin(frac)) - 0.02) if np.isfinite(frac).any() else 0.5
        ax.set_ylim(low, 1.01)
        ax.set_title(make_model(model).name)
        ax.set_xlabel("trial")
    axes[0][0].set_ylabel("held-out mean / DP value")
    axes[0][-1].legend(fontsize=7)
    return fig
