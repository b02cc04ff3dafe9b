"""Every count the paper prints, checked against what it counts.

A count macro is one whose name ends in a count word (:data:`COUNT_WORDS`: ``SeedCount``,
``NoiseRows``, ``RobSets``, ``EvalEpisodes`` ...). :data:`COUNTS` says, for each of them, how
to count the thing itself from the committed data of the paper profile (the shipped agents, the
committed sweep rows, the profile's settings); :func:`count_problems` compares the two and
names every count macro that has no counter. ``pdgc paper check`` and the tests run it.
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType

from pdgc_core.study.profiles import MODEL_KEYS, STUDY_STABILITY, get_profile

__all__ = ["COUNTS", "COUNT_WORDS", "count_problems", "is_count", "row_files", "shipped_seeds"]

# a macro whose name ends in one of these is a count
COUNT_WORDS = ("Count", "Rows", "Design", "Sets", "SetsMin", "Tasks", "Strengths", "Episodes", "Seeds")
_COUNT = re.compile(r"(?:" + "|".join(COUNT_WORDS) + r")$")
_NOISE_ROW = re.compile(r"^(model\d)_(m[0-9.]+_i[0-9.]+)_(\w+)\.json$")
_ROW_STRENGTH = re.compile(r"^sigma([0-9.]+)_set\d+\.json$")


def is_count(name: str) -> bool:
    """Whether the macro ``name`` is a count (its name ends in a count word)."""
    return bool(_COUNT.search(name))


def row_files(folder: Path) -> list[Path]:
    """The row files of a committed sweep folder (``*.json`` but the ``_settings.json`` files)."""
    return sorted(p for p in folder.glob("*.json") if not p.name.startswith("_"))


def shipped_seeds(root: Path) -> int:
    """Training seeds of the shipped agents (the paper profile's), the most of any model."""
    counts = []
    for key in MODEL_KEYS:
        data = json.loads((root / "pdgc_core" / "pretrained" / key / "seeds.json").read_text())
        counts.append(len(data["scores"]))
    return max(counts)


def _noise_settings(root: Path) -> dict:
    return json.loads((root / "figures" / "noise" / "_noise_sweep.json").read_text())["settings"]


def _noise_design(root: Path) -> int:
    """Models x noise levels x strategies of the noise sweep, read from its row names
    (``model3_m0.10_i0.00_cesc``): the full design when each appears in some row."""
    parts = [_NOISE_ROW.match(p.name) for p in row_files(root / "figures" / "noise")]
    found = [m.groups() for m in parts if m]
    models, levels, strategies = ({g[i] for g in found} for i in range(3))
    return len(models) * len(levels) * len(strategies)


def _sets_per_strength(root: Path) -> Counter:
    folder = root / "figures" / "stability-full"
    return Counter(m.group(1) for p in row_files(folder) if (m := _ROW_STRENGTH.match(p.name)))


_PAPER = get_profile("paper")
# count macro -> the number it must equal, counted from the project folder ``root``
COUNTS: Mapping[str, Callable[[Path], int]] = MappingProxyType(
    {
        "SeedCount": shipped_seeds,
        "EvalEpisodes": lambda root: _PAPER.eval_episodes,
        "TuneEpisodes": lambda root: _PAPER.tune_episodes,
        "HistogramEpisodes": lambda root: _PAPER.histogram_episodes,
        "OptimalEpisodes": lambda root: _PAPER.optimal.episodes,
        "NoiseRows": lambda root: len(row_files(root / "figures" / "noise")),
        "NoiseDesign": _noise_design,
        "NoiseMissingRows": lambda root: _noise_design(root) - len(row_files(root / "figures" / "noise")),
        "NoiseEpisodes": lambda root: int(_noise_settings(root)["eval_episodes"]),
        "RobSets": lambda root: len(row_files(root / "figures" / "robust-full")),
        "StabFullTasks": lambda root: len(row_files(root / "figures" / "stability-full")),
        "StabFullStudyTasks": lambda root: len(STUDY_STABILITY.sigmas) * STUDY_STABILITY.sets,
        "StabFullSetsMin": lambda root: min(_sets_per_strength(root).values()),
        "StabSets": lambda root: _PAPER.stability.sets,
        "StabStrengths": lambda root: len(_PAPER.stability.sigmas),
    }
)


def _as_int(text: str) -> int | None:
    try:
        return int(text.replace(",", "").replace("{}", "").strip())
    except ValueError:
        return None


def count_problems(macros: Mapping[str, str], root: str | os.PathLike[str]) -> list[str]:
    """Problems with the count macros among ``macros`` (name -> text as LaTeX reads it): a
    count that differs from what it counts in the project folder ``root``, or one that
    nothing counts."""
    root = Path(root)
    problems = []
    for name in sorted(n for n in macros if is_count(n)):
        if name not in COUNTS:
            problems.append(
                f"\\{name} is a count that nothing checks: add it to pdgc_core.publish.counts.COUNTS"
            )
            continue
        printed, actual = _as_int(macros[name]), COUNTS[name](root)
        if printed != actual:
            problems.append(f"\\{name} prints {macros[name]!r}, but it counts {actual}")
    return problems
