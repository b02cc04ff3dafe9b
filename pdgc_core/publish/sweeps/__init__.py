"""The sweeps' summaries for readers, one module per kind of ``pdgc_core.study.sweeps``:
the table, the figure and every row of a sweep folder (``pdgc stability|noise|robust|screen
--summarise``), each written by :func:`write_summary`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure

from pdgc_core.publish.plotting.common import write_figure
from pdgc_core.publish.tables import write_csv
from pdgc_core.utils.paths import repo_root

__all__ = ["dp_values", "write_summary"]

DP_VALUES = "figures/table_optimal_gap.csv"  # the DP's expected value of each model


def write_summary(
    out: str | Path, name: str, tables: Mapping[str, pd.DataFrame], figures: Mapping[str, Figure]
) -> None:
    """Each table as ``<stem>[_NAME].csv`` and each figure as ``<stem>[_NAME].{png,pdf}`` in
    ``out`` (not the notebooks' registered outputs: any folder, any name); figures closed."""
    out, suffix = Path(out), f"_{name}" if name else ""
    for stem, table in tables.items():
        write_csv(table, out / f"{stem}{suffix}.csv")
    for stem, fig in figures.items():
        for ext in ("png", "pdf"):
            write_figure(fig, out / f"{stem}{suffix}.{ext}", ext)
        plt.close(fig)


def dp_values(path: str | Path | None = None) -> dict[str, float]:
    """``model1`` ... -> the DP's expected value (the optimum's row of the optimality table)."""
    table = pd.read_csv(path or repo_root() / DP_VALUES).dropna(subset=["dp_value"])
    return {
        m.replace("Model ", "model"): float(v) for m, v in zip(table["Model"], table["dp_value"], strict=True)
    }
