"""The stability sweep's summary for readers: table, figure and every row of a sweep folder."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pdgc_core.publish import plotting
from pdgc_core.publish.plotting.common import write_figure
from pdgc_core.publish.tables import latex_table, write_csv
from pdgc_core.study.sweeps.stability import load_sweep, summarise
from pdgc_core.utils.files import atomic_write

__all__ = ["summarise_folder", "write_summary"]


def summarise_folder(
    folder: str | Path, figures: str | Path | None = None, name: str = ""
) -> tuple[Any, dict[str, str]]:
    """Table and figure of the rows in ``folder`` that belong to its sweep, written by
    :func:`write_summary` to ``figures`` (default: the folder itself); returns the summary
    and the rows left out (file name -> why)."""
    rows = load_sweep(folder)
    return write_summary(rows.table, Path(figures) if figures else Path(folder), name), rows.left_out


def write_summary(table: Any, out: str | Path, name: str = "") -> Any:
    """Summarise a sweep's rows into ``out``: ``table_stability[_NAME].{csv,tex}``,
    ``fig_model4_stability[_NAME].{png,pdf}`` and every row in ``stability_rows[_NAME].csv``;
    returns the summary."""
    summary = summarise(table)
    out = Path(out)
    suffix = f"_{name}" if name else ""
    low, high = int(summary["sets"].min()), int(summary["sets"].max())
    sets = f"{low}" if low == high else f"{low}-{high}"
    caption = (
        f"Reward difference DRL - CEsc on perturbed Model 4: mean and standard deviation over "
        f"{sets} parameter sets per strength."
    )
    # not the notebooks' registered outputs (pdgc_core.publish.outputs): any folder, any name
    name = f"table_stability{suffix}"
    latex = latex_table(summary, caption=caption, label=f"tab:{name}")
    write_csv(summary, out / f"{name}.csv")
    atomic_write(out / f"{name}.tex", lambda p: p.write_text(latex))
    fig = plotting.plot_stability(summary)
    for ext in ("png", "pdf"):
        target = out / f"fig_model4_stability{suffix}.{ext}"
        write_figure(fig, target, ext)
    write_csv(table, out / f"stability_rows{suffix}.csv")
    return summary
