"""Tables as the paper prints them: a header a reader can read over every column.

The CSV keeps the data's column names (``mean_reward``, ``ci_low``, ``PPO_mean``); the LaTeX
file gets :func:`header` of each: a name from :data:`HEADERS`, or for a name built from
parts (``PPO+GP_sd``, ``robust_vs_PPO0_ci_low``) its parts in words. No header of a written
table holds an underscore (:func:`latex_table` refuses one), a lower-case column whose
capitalised twin is there too (``model`` beside ``Model``) is left out of the LaTeX, and
cells naming a species' mortality or escapement (``M_X, M_Y``) are set in math.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import pandas as pd

from pdgc_core.utils.files import atomic_write

__all__ = ["CSV_DIGITS", "HEADERS", "csv_text", "header", "latex_table", "write_csv"]

# significant digits of every number a committed CSV table holds. Floating point differs in
# the last bits across CPUs (numba's and BLAS's vector paths); 12 digits keep every number a
# table is read for and drop those bits, so that a run on another CPU that computes the same
# numbers writes the same files. Numbers that differ by more (the learned agents' rows, where
# torch's kernels differ by about 1e-16 and 200 years of dynamics amplify it to about 1e-9)
# are compared with pdgc compare --rtol 1e-6 instead.
CSV_DIGITS = 12

# data column -> printed header (LaTeX)
HEADERS: Mapping[str, str] = MappingProxyType(
    {
        "model": "Model",
        "policy": "Strategy",
        "strategy": "Strategy",
        "parameters": "Parameters",
        "values": "Values",
        "fraction": "Fraction of $M^*$",
        "mean_reward": "Mean reward",
        "sd_reward": "SD reward",
        "se_reward": "SE reward",
        "ci_low": "CI low",
        "ci_high": "CI high",
        "survival": "Survival",
        "mean_length": "Mean length",
        "mean_harvest": "Harvest",
        "mean_penalty": "Penalty",
        "grid_points": "Grid points",
        "fraction_of_optimum": "Fraction of optimum",
        "dp_value": "DP value",
        "sigma_param": r"$\sigma$",
        "sets": "Sets",
        "s_m": "$s_m$",
        "s_i": "$s_i$",
        "loss": "Loss",
        "rank": "Rank",
        "share_kept": "Share kept",
        "all_misapplied_collapse": "All misapplied collapse",
        "robust_survives_there": "Robust survives there",
    }
)
# the words of a built name's parts
_PARTS = {"mean": "mean", "sd": "SD", "ci": "CI", "low": "low", "high": "high", "minus": "-", "vs": "vs"}
_SPECIAL = str.maketrans({"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "{": r"\{", "}": r"\}"})
_MATH = re.compile(r"\$[^$]*\$")
_SYMBOL = re.compile(r"\b([A-Z])\\_([A-Z])\b")  # M\_X as pandas escapes it


def header(column: str) -> str:
    """The printed header of a data column (LaTeX, no underscore)."""
    if column in HEADERS:
        return HEADERS[column]
    words = [_PARTS.get(part, part) for part in str(column).split("_")]
    return " ".join(words).translate(_SPECIAL)


def latex_table(
    table: pd.DataFrame, *, caption: str, label: str, float_format: str = "{:.3f}", escape: bool = True
) -> str:
    """``table`` as a booktabs LaTeX table with :func:`header` over every column; cell text is
    escaped unless ``escape=False`` (cells already written in LaTeX)."""
    drop = [c for c in table.columns if c.islower() and c.capitalize() in table.columns]
    table = table.drop(columns=drop)
    # pandas right-aligns numbers; float columns stay left-aligned, as they always were here
    numeric = set(table.select_dtypes(include=["number", "bool"]).columns)
    align = "".join(
        "r" if c in numeric and not pd.api.types.is_float_dtype(table[c]) else "l" for c in table.columns
    )
    latex = table.to_latex(
        index=False,
        escape=escape,
        caption=caption or None,
        label=label,
        float_format=float_format.format,
        na_rep="",
        column_format=align,
    )
    lines = latex.splitlines()
    at = lines.index(r"\toprule") + 1  # the header line pandas wrote
    heads = [header(str(c)) for c in table.columns]
    bad = [h for h in heads if "_" in _MATH.sub("", h)]  # an underscore outside math
    if bad:
        raise ValueError(f"table {label}: headers with an underscore {bad}; add them to HEADERS")
    lines[at] = " & ".join(heads) + r" \\"
    body = "\n".join(lines[at + 1 :])
    if escape:
        body = _SYMBOL.sub(r"$\1_\2$", body)
    return "\n".join([*lines[: at + 1], body]) + "\n"


def csv_text(table: pd.DataFrame) -> str:
    """``table`` as the CSV text :func:`write_csv` writes (:data:`CSV_DIGITS` digits)."""
    return table.to_csv(index=False, float_format=f"%.{CSV_DIGITS}g")


def write_csv(table: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write ``table`` (its data's column names, :data:`CSV_DIGITS` significant digits) all
    or nothing."""
    text = csv_text(table)
    atomic_write(Path(path), lambda p: p.write_text(text))
