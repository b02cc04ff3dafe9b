"""The noise sweep's summary for readers: its table, figure and rows from a sweep folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.publish import plotting
from pdgc_core.publish.plotting.noise import LEARNED, strategy_names
from pdgc_core.publish.sweeps import write_summary
from pdgc_core.study.sweeps.noise import load_noise, summarise_noise

__all__ = ["noise_table", "summarise_noise_folder", "write_noise_summary"]

TABLE_COLUMNS = {
    "Model": "Model",
    "label": "strategy",
    "obs_noise": "s_m",
    "impl_noise": "s_i",
    **{c: c for c in ("mean_reward", "ci_low", "ci_high", "survival", "loss", "rank")},
    **{c: c for c in ("steps", "seeds", "converged")},  # a learner's budget; empty for the others
}


def noise_table(summary: pd.DataFrame, stack: int = 4) -> pd.DataFrame:
    """The readers' table of a :func:`summarise_noise` summary (the paper's ``table_noise``),
    each strategy by its printed name (``stack``: the estimates the filtering PPO sees)."""
    names = strategy_names(stack)
    shown = summary.assign(
        Model=summary["model"].str.replace("model", "Model "), label=summary["strategy"].map(names)
    )
    learned = shown["strategy"].isin(LEARNED)
    shown["steps"] = shown["train_steps"].where(learned) if "train_steps" in shown else np.nan
    seeds = shown["seed_means"].map(len, na_action="ignore") if "seed_means" in shown else np.nan
    shown["seeds"] = pd.Series(seeds, index=shown.index).fillna(1).where(learned)
    shown["converged"] = shown["converged"].where(learned) if "converged" in shown else np.nan
    return shown[list(TABLE_COLUMNS)].rename(columns=TABLE_COLUMNS)


def write_noise_summary(table: pd.DataFrame, out: str | Path, name: str = "", stack: int = 4) -> pd.DataFrame:
    """``table_noise[_NAME].csv``, ``fig_noise[_NAME].{png,pdf}`` and every row in
    ``noise_rows[_NAME].csv`` in ``out``; returns the readers' table."""
    summary = summarise_noise(table)
    shown = noise_table(summary, stack)
    figures = {"fig_noise": plotting.plot_noise(summary, stack)}
    write_summary(out, name, {"table_noise": shown, "noise_rows": table}, figures)
    return shown


def summarise_noise_folder(
    folder: str | Path, figures: str | Path | None = None, name: str = ""
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Table and figure of the rows in ``folder`` that belong to its sweep (written to
    ``figures``, default the folder itself); returns the table and the rows left out."""
    rows = load_noise(folder)
    out = Path(figures) if figures else Path(folder)
    return write_noise_summary(rows.table, out, name, rows.settings.stack), rows.left_out
