"""The algorithm screen's summary for readers: scores at each CPU budget, and the curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from pdgc_core.publish.plotting.screen import plot_screen
from pdgc_core.publish.sweeps import dp_values, write_summary
from pdgc_core.study.sweeps.screen import VARIANTS, budget_scores, load_screen

__all__ = ["budgets_of", "screen_table", "summarise_screen_folder", "write_screen_summary"]


def budgets_of(budget: float) -> tuple[float, float]:
    """The equal CPU budgets a screen compares at: a quarter of its budget, and all of it."""
    return (budget / 4, float(budget))


def screen_table(table: pd.DataFrame, optimum: dict[str, float], budgets: tuple[float, ...]) -> pd.DataFrame:
    """One line per (model, variant, budget): best held-out score within the budget, its
    fraction of the DP value, the steps it took, the run's speed, and what the variant is."""
    scores = budget_scores(table, budgets)
    speed = table.set_index(["model", "variant"]).eval("steps / cpu_s")
    scores["fraction_of_optimum"] = scores["best"] / scores["model"].map(optimum)
    scores["steps_per_cpu_s"] = [
        speed[(m, v)] for m, v in zip(scores["model"], scores["variant"], strict=True)
    ]
    scores["what"] = scores["variant"].map(lambda v: VARIANTS[v].why)
    scores["Model"] = scores["model"].str.replace("model", "Model ")
    cols = ["Model", "variant", "budget", "best", "fraction_of_optimum", "best_steps", "steps_per_cpu_s"]
    return scores[cols + ["reached", "what"]]


def write_screen_summary(
    table: pd.DataFrame,
    out: str | Path,
    budgets: tuple[float, ...],
    name: str = "",
    optimum: dict[str, float] | None = None,
) -> pd.DataFrame:
    """``table_screen[_NAME].csv`` and ``fig_screen[_NAME].{png,pdf}`` in ``out``."""
    optimum = optimum or dp_values()
    shown = screen_table(table, optimum, budgets)
    write_summary(out, name, {"table_screen": shown}, {"fig_screen": plot_screen(table, optimum, budgets)})
    return shown


def summarise_screen_folder(
    folder: str | Path, figures: str | Path | None = None, name: str = ""
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Table and figure of the rows in ``folder`` that belong to its screen (written to
    ``figures``, default the folder itself); returns the table and the rows left out."""
    rows = load_screen(folder)
    out = Path(figures) if figures else Path(folder)
    return write_screen_summary(rows.table, out, budgets_of(rows.settings.budget), name), rows.left_out
