"""Compare the tables of two runs: is a fresh ``make`` the committed result?

``pdgc compare figures /tmp/run/figures`` reads every CSV table the
two folders share and reports, per table, the largest absolute and relative difference of
its numbers (text columns must be equal). Within one machine a rerun is bit-identical;
across processors the learned policies' numbers move in their last bits (torch and
OpenBLAS pick kernels per CPU) and a near-extinction decided by such a bit can move an
episode's reward, so the default tolerance is relative 1e-6 of each column's scale.
Exit code 0 when every shared table agrees within it, 1 otherwise, 2 for bad input.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["TableDiff", "compare_folders", "compare_tables"]

# columns that say how long or where, not what: never compared
CLOCK_COLUMNS = ("seconds", "cpu_seconds", "host", "wall_s", "cpu_s", "time")


def _clock(col: str) -> bool:
    return col in CLOCK_COLUMNS or col.startswith("seconds_")


@dataclass(frozen=True)
class TableDiff:
    """How far table ``name`` of run B is from run A's."""

    name: str
    max_abs: float  # largest |b - a| over the numbers
    max_rel: float  # largest |b - a| / column scale (the column's largest |a|, at least 1e-12)
    problem: str = ""  # a difference of shape, columns or text; empty when comparable

    def within(self, rtol: float) -> bool:
        return not self.problem and self.max_rel <= rtol


def compare_tables(name: str, a: pd.DataFrame, b: pd.DataFrame) -> TableDiff:
    """The difference of two versions of one table."""
    if list(a.columns) != list(b.columns):
        return TableDiff(name, np.inf, np.inf, f"columns differ: {sorted(set(a.columns) ^ set(b.columns))}")
    if a.shape != b.shape:
        return TableDiff(name, np.inf, np.inf, f"shape {a.shape} against {b.shape}")
    max_abs = max_rel = 0.0
    for col in a.columns:
        if _clock(col):
            continue
        x, y = a[col], b[col]
        if pd.api.types.is_numeric_dtype(x) and pd.api.types.is_numeric_dtype(y):
            xv, yv = x.to_numpy(float), y.to_numpy(float)
            if not np.array_equal(np.isnan(xv), np.isnan(yv)):
                return TableDiff(name, np.inf, np.inf, f"column {col}: missing values differ")
            ok = ~np.isnan(xv)
            if not ok.any():
                continue
            diff = np.abs(yv[ok] - xv[ok])
            scale = max(float(np.max(np.abs(xv[ok]))), 1e-12)
            max_abs = max(max_abs, float(diff.max()))
            max_rel = max(max_rel, float(diff.max()) / scale)
        elif not x.astype(str).equals(y.astype(str)):
            return TableDiff(name, np.inf, np.inf, f"column {col}: text differs")
    return TableDiff(name, max_abs, max_rel)


def compare_folders(a: str | Path, b: str | Path) -> list[TableDiff]:
    """Every CSV table found in both folders (top level), compared."""
    a, b = Path(a), Path(b)
    for folder in (a, b):
        if not folder.is_dir():
            raise ValueError(f"{folder} is not a folder")
    names = sorted({p.name for p in a.glob("*.csv")} & {p.name for p in b.glob("*.csv")})
    if not names:
        raise ValueError(f"{a} and {b} share no CSV table")
    return [compare_tables(n, pd.read_csv(a / n), pd.read_csv(b / n)) for n in names]
