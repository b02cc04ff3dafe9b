"""What every chapter's figures share: the colours, the house style, and the writers
:func:`save_figure` (PNG and PDF) and :func:`save_table` (CSV and LaTeX), each through a
temporary file so that nothing half-written is left behind."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.text import Text

from pdgc_core.publish.outputs import MIN_PRINTED_PT, check_output, printed_widths, shown
from pdgc_core.publish.tables import latex_table, write_csv
from pdgc_core.utils.files import atomic_write

__all__ = [
    "READOUT_COLOURS",
    "SPECIES_COLOURS",
    "STRATEGIES",
    "STRATEGY_COLOURS",
    "SUMMARY_CORNERS",
    "legible",
    "save_figure",
    "save_table",
    "strategy_colour",
    "write_figure",
]

# the one palette: one colour per strategy, in every figure of every chapter (a strategy's
# variants, e.g. CEsc tuned without noise or PPO on its last estimates, keep its colour and
# differ by line or marker)
STRATEGY_COLOURS: Mapping[str, str] = MappingProxyType(
    {
        "CEsc": "#1b9e77",
        "CMort": "#d95f02",
        "PPO": "#7570b3",
        "PPO+GP": "#e7298a",
        "Optimal (DP)": "#000000",
        "Precautionary": "#66a61e",
        "PPO (time-aware)": "#a6761d",
        "robust PPO": "#666666",
        "robust PPO+GP": "#e6ab02",
        "best agent": "#386cb0",
        "best agent + end game": "#bf5b17",
    }
)
SPECIES_COLOURS: Mapping[str, str] = MappingProxyType({"X": "#1f77b4", "Y": "#ff7f0e", "Z": "#2ca02c"})
STRATEGIES = ("CEsc", "CMort", "PPO", "PPO+GP")  # the study's four, in its order
# colours that are no strategy's: the corners of the summary figure's two-dimensional key
# (reward, survival: 0 low, 1 high) and the live widgets' histogram and reference line
SUMMARY_CORNERS: Mapping[str, str] = MappingProxyType(
    {"00": "#d9d9d9", "10": "#f28e2b", "01": "#4e79a7", "11": "#2ca02c"}
)
READOUT_COLOURS: Mapping[str, str] = MappingProxyType({"episodes": "#4c72b0", "reference": "#c44e52"})

plt.rcParams.update(
    {"figure.dpi": 110, "savefig.dpi": 150, "axes.spines.top": False, "axes.spines.right": False}
)


def strategy_colour(label: str) -> str:
    """The colour of a strategy in every figure; a strategy without a colour in
    :data:`STRATEGY_COLOURS` is an error, not one of matplotlib's default colours."""
    if label not in STRATEGY_COLOURS:
        known = ", ".join(STRATEGY_COLOURS)
        raise ValueError(f"strategy {label!r} has no colour; add it to STRATEGY_COLOURS ({known})")
    return STRATEGY_COLOURS[label]


def save_figure(fig: Figure, name: str, figures_dir: str | os.PathLike[str], *, verbose: bool = True) -> None:
    """Write ``name.png`` and ``name.pdf`` to ``figures_dir``; ``name`` must be a figure of
    :data:`pdgc_core.publish.outputs.OUTPUTS`."""
    check_output(name, "figure")
    folder = Path(figures_dir)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "pdf"):
        path = folder / f"{name}.{ext}"
        write_figure(fig, path, ext)
        paths.append(path)
    _report(paths, verbose)


# no date in a written figure: the same figure, the same bytes (a PNG holds none anyway)
METADATA = {"pdf": {"CreationDate": None}, "png": {}}


def legible(fig: Figure, width_in: float, min_pt: float = MIN_PRINTED_PT) -> float:
    """Enlarge every text of ``fig`` that would print below ``min_pt`` when the figure is
    printed ``width_in`` inches wide; returns the smallest printed size after."""
    fig.draw_without_rendering()  # tick labels exist once the figure is drawn
    scale = width_in / max(fig.get_figwidth(), fig.get_tightbbox().width)
    for _ in range(3):  # larger text can widen what is saved (bbox_inches="tight"): again
        for ax in fig.axes:  # ticks made at the next draw take the axis' size, not a label's
            for which, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
                labels = axis.get_ticklabels(which="both")
                if labels and min(t.get_fontsize() for t in labels) * scale < min_pt:
                    ax.tick_params(axis=which, which="both", labelsize=min_pt / scale)
        texts = [t for t in fig.findobj(Text) if t.get_text()]
        for t in texts:
            if t.get_fontsize() * scale < min_pt:
                t.set_fontsize(min_pt / scale)
        fig.draw_without_rendering()  # lays out again (constrained layout) at the new sizes
        saved = max(fig.get_figwidth(), fig.get_tightbbox().width)  # inches, as written
        if width_in / saved >= scale * 0.99:
            break
        scale = width_in / saved
    return min((t.get_fontsize() * scale for t in texts), default=min_pt)


def write_figure(fig: Figure, path: str | os.PathLike[str], ext: str) -> None:
    """Write ``fig`` to ``path`` as ``ext`` (``png`` or ``pdf``) through a temporary file,
    without a creation date (:data:`METADATA`); a figure the paper prints has no text under
    :data:`~pdgc_core.publish.outputs.MIN_PRINTED_PT` at its printed width (:func:`legible`)."""
    width = printed_widths().get(Path(path).stem)
    if width:
        legible(fig, width)
    atomic_write(
        Path(path), lambda p: fig.savefig(p, format=ext, bbox_inches="tight", metadata=METADATA[ext])
    )


def _report(paths: list[Path], verbose: bool) -> None:
    if verbose:
        print(f"wrote {', '.join(p.name for p in paths)} in {shown(paths[0].parent)}")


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
    """Write ``name.csv`` (the data's column names) and ``name.tex`` (booktabs, our caption,
    printed headers: :func:`pdgc_core.publish.tables.latex_table`) to ``figures_dir``; cell
    text is LaTeX-escaped unless ``escape=False`` (cells already written in LaTeX);
    ``name`` must be a table of :data:`pdgc_core.publish.outputs.OUTPUTS`."""
    check_output(name, "table")
    folder = Path(figures_dir)
    folder.mkdir(parents=True, exist_ok=True)
    csv, tex = folder / f"{name}.csv", folder / f"{name}.tex"
    write_csv(table, csv)
    latex = latex_table(table, caption=caption, label=f"tab:{name}", float_format=float_format, escape=escape)
    atomic_write(tex, lambda p: p.write_text(latex))
    _report([csv, tex], verbose)
