"""Numbers for the manuscript: every number the paper prints is a LaTeX macro written here.

The notebooks call :func:`record_macro` (or :func:`record_results`) while they run; each
call adds or replaces one ``\\newcommand`` in ``generated/results.tex`` beside ``results.json``
(the same macros with the notebook, profile, seed and the time the value was first
recorded: a rerun with the same numbers leaves both files as they were; when each was last
recorded is in ``.written.json``, which git ignores). The folder is
``paper/generated`` next to the figures folder: ``figures/`` gives ``paper/generated/``, and a
scratch run into ``/tmp/x/figures`` gives ``/tmp/x/paper/generated``, so a test run never
touches the committed files. Writes are atomic and serialised by a lock file, so a reader sees
a complete file and two notebooks writing at once lose nothing.

Every count the paper prints is checked against what it counts: a count macro is one whose
name ends in a count word (:data:`COUNT_WORDS`: ``SeedCount``, ``NoiseRows``, ``RobSets``,
``EvalEpisodes`` ...); :data:`COUNTS` counts each from the committed data of the paper profile
(the shipped agents, the committed sweep rows, the profile's settings), and
:func:`count_problems` names a count that differs or that nothing counts (``pdgc paper
check`` and the tests run it).
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import time
from collections import Counter
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import MappingProxyType

import pandas as pd

from pdgc_core.core.artifacts import read_json
from pdgc_core.core.models import MODEL_KEYS
from pdgc_core.study.profiles import STUDY_STABILITY, get_profile
from pdgc_core.study.sweeps.base import SWEEP_FILE
from pdgc_core.study.sweeps.robust import ROBUST, RobustSettings
from pdgc_core.utils.files import atomic_write

__all__ = [
    "COUNTS",
    "COUNT_WORDS",
    "RESULTS_JSON",
    "RESULTS_TEX",
    "count_problems",
    "generated_dir",
    "is_count",
    "macro_name",
    "read_macros",
    "read_written",
    "record_macro",
    "record_macros",
    "record_results",
    "row_files",
    "shipped_seeds",
    "tex_macros",
]

RESULTS_TEX = "results.tex"
RESULTS_JSON = "results.json"
WRITTEN_JSON = ".written.json"  # when each macro was last recorded (not committed)
_NAME = re.compile(r"^[A-Z][A-Za-z]*$")
_NEWCOMMAND = re.compile(r"\\newcommand\{\\([A-Za-z]+)\}\{")
_COMMENT = re.compile(r"(?<!\\)%.*")
_DIGITS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")


def generated_dir(figures_dir: str | os.PathLike[str] | None = None) -> Path:
    """``paper/generated`` beside the figures folder (``$PDGC_FIGURES`` or figures/ by default)."""
    from pdgc_core.utils.paths import output_dir

    return output_dir(figures_dir).resolve().parent / "paper" / "generated"


def macro_name(*parts: str) -> str:
    """A LaTeX-safe macro name from parts: digits become words, other non-letters go.

    ``macro_name("M3", "PPO+GP", "reward")`` is ``"MthreePPOGPreward"``."""
    text = "".join(parts)
    text = re.sub(r"\d", lambda m: _DIGITS[int(m.group())], text)
    name = re.sub(r"[^A-Za-z]", "", text)
    if not name:
        raise ValueError(f"no letters in macro name parts {parts!r}")
    return name


def _format(value: object, fmt: str) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "yes" if value else "no"
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise ValueError(f"macro value must be a number or a string, got {value!r}") from err
    if not math.isfinite(number):
        raise ValueError(f"macro value must be finite, got {value!r}")
    text = fmt.format(value)
    return text.replace("%", r"\%")


@contextmanager
def _locked(folder: Path):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".results.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def read_macros(folder: str | os.PathLike[str]) -> dict[str, dict]:
    """The recorded macros of a ``generated`` folder: name -> {value, source, profile, seed, time}
    (none when there is no ``results.json``); one line naming the file when it is broken."""
    path = Path(folder) / RESULTS_JSON
    if not path.exists():
        return {}
    macros = read_json(path)
    for name, entry in macros.items():
        fields = isinstance(entry, dict) and entry.keys() >= {"value", "source", "time"}
        if not fields or not isinstance(entry["value"], str) or not isinstance(entry["source"], str):
            raise ValueError(f"{path}: {name!r} is not a recorded macro ({{value, source, time, ...}})")
        if isinstance(entry["time"], bool) or not isinstance(entry["time"], (int, float)):
            raise ValueError(f"{path}: {name!r} has no time (seconds) but {entry['time']!r}")
    return macros


def tex_macros(folder: str | os.PathLike[str]) -> dict[str, str]:
    """The macros ``generated/results.tex`` defines, as LaTeX reads them: name -> text
    (none when the file is not there)."""
    path = Path(folder) / RESULTS_TEX
    if not path.exists():
        return {}
    text = "\n".join(_COMMENT.sub("", line) for line in path.read_text().splitlines())
    out = {}
    for match in _NEWCOMMAND.finditer(text):
        depth, i = 1, match.end()
        while i < len(text) and depth:  # to the brace that closes the definition
            if text[i] == "\\":
                i += 1
            elif text[i] in "{}":
                depth += 1 if text[i] == "{" else -1
            i += 1
        if depth == 0:
            out[match.group(1)] = text[match.end() : i - 1]
    return out


def _render(macros: Mapping[str, Mapping]) -> str:
    lines = ["% Written by pdgc_core.publish.macros from the notebooks' run; do not edit by hand."]
    for name in sorted(macros):
        entry = macros[name]
        lines.append(f"\\newcommand{{\\{name}}}{{{entry['value']}}}% {entry['source']}")
    return "\n".join(lines) + "\n"


def record_macro(
    name: str,
    value: object,
    fmt: str = "{:.2f}",
    *,
    source: str,
    figures_dir: str | os.PathLike[str] | None = None,
    profile: str | None = None,
    seed: int | None = None,
) -> str:
    """Add (or replace) ``\\name`` = ``fmt.format(value)`` in ``generated/results.tex``.

    Strings are taken as LaTeX text as they are. ``source`` is the notebook that computed
    the number. Returns the text written."""
    return record_macros(
        {name: (value, fmt)}, source=source, figures_dir=figures_dir, profile=profile, seed=seed
    )[name]


def record_macros(
    values: Mapping[str, tuple[object, str]],
    *,
    source: str,
    figures_dir: str | os.PathLike[str] | None = None,
    profile: str | None = None,
    seed: int | None = None,
) -> dict[str, str]:
    """Several macros at once (name -> (value, fmt)), in one locked write."""
    bad = [n for n in values if not isinstance(n, str) or not _NAME.match(n)]
    if bad:
        raise ValueError(f"macro names must be letters only, starting with a capital (LaTeX), got {bad}")
    texts = {name: _format(value, fmt) for name, (value, fmt) in values.items()}
    folder = generated_dir(figures_dir)
    stamp = time.time()
    with _locked(folder):
        macros, written = read_macros(folder), read_written(folder)
        for name, text in texts.items():
            entry = {"value": text, "source": source, "profile": profile, "seed": seed}
            old = macros.get(name, {})
            if any(old.get(k) != v for k, v in entry.items()):  # unchanged: the entry stays as it was
                macros[name] = {**entry, "time": stamp}
            written[name] = stamp
        atomic_write(
            folder / RESULTS_JSON, lambda p: p.write_text(json.dumps(macros, indent=1, sort_keys=True))
        )
        atomic_write(folder / RESULTS_TEX, lambda p: p.write_text(_render(macros)))
        atomic_write(folder / WRITTEN_JSON, lambda p: p.write_text(json.dumps(written, sort_keys=True)))
    return texts


def read_written(folder: str | os.PathLike[str]) -> dict[str, float]:
    """Macro -> when a run last recorded it (``.written.json``, beside the results and ignored
    by git; none in a fresh clone). ``results.json`` keeps the time a value was first
    recorded, so that a rerun with the same numbers changes no committed file."""
    path = Path(folder) / WRITTEN_JSON
    try:
        data = json.loads(path.read_text())
        return {str(k): float(v) for k, v in data.items()}
    except (OSError, ValueError, AttributeError, TypeError):
        return {}


def record_results(
    table: pd.DataFrame,
    *,
    source: str,
    figures_dir: str | os.PathLike[str] | None = None,
    profile: str | None = None,
    seed: int | None = None,
) -> dict[str, str]:
    """Macros for every row of a results table (:func:`pdgc_core.study.results.results_table`):
    ``\\M<n><strategy>reward``, ``...low``, ``...high`` (95 % interval), ``...survival`` (per cent),
    ``...harvest``, ``...penalty``, ``...length`` and ``...studyreward`` (the study's reading)."""
    values: dict[str, tuple[object, str]] = {}
    for row in table.itertuples(index=False):
        digit = str(row.model)[-1]
        base = macro_name("M", digit, str(row.policy))
        values[base + "reward"] = (row.mean_reward, "{:.2f}")
        values[base + "low"] = (row.ci_low, "{:.2f}")
        values[base + "high"] = (row.ci_high, "{:.2f}")
        values[base + "survival"] = (100 * row.survival, "{:.0f}")
        values[base + "harvest"] = (row.mean_harvest, "{:.2f}")
        values[base + "penalty"] = (row.mean_penalty, "{:.2f}")
        values[base + "length"] = (row.mean_length, "{:.0f}")
        if hasattr(row, "mean_study_reward"):
            values[base + "studyreward"] = (row.mean_study_reward, "{:.2f}")
    return record_macros(values, source=source, figures_dir=figures_dir, profile=profile, seed=seed)


# --- the counts the paper prints, against what they count ---------------------------------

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
    return json.loads((root / "figures" / "noise" / SWEEP_FILE).read_text())["settings"]


def _noise_design(root: Path) -> int:
    """Models x noise levels x strategies of the noise sweep, read from its row names
    (``model3_m0.10_i0.00_cesc``): the full design when each appears in some row."""
    parts = [_NOISE_ROW.match(p.name) for p in row_files(root / "figures" / "noise")]
    found = [m.groups() for m in parts if m]
    models, levels, strategies = ({g[i] for g in found} for i in range(3))
    return len(models) * len(levels) * len(strategies)


def _learners_ppo_seeds(root: Path) -> int:
    """Training seeds of the learners study's PPO on Models 3 and 4, the fewer of the two."""
    folder = root / "figures" / "learners"
    return min(len(list(folder.glob(f"{model}_ppo_s*.json"))) for model in ("model3", "model4"))


def _robust_converged_settings(root: Path) -> RobustSettings:
    settings = json.loads((root / "figures" / "robust-converged" / SWEEP_FILE).read_text())["settings"]
    return ROBUST.settings_from(settings, "figures/robust-converged")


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
        "NoisePPOSeeds": lambda root: int(_noise_settings(root).get("train_seeds", 1)),
        "NoiseLearnersPPOSeeds": _learners_ppo_seeds,
        "RobSets": lambda root: len(row_files(root / "figures" / "robust-full")),
        "RobcSets": lambda root: len(row_files(root / "figures" / "robust-converged")),
        "RobcSeeds": lambda root: _robust_converged_settings(root).learner_seeds,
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
                f"\\{name} is a count that nothing checks: add it to pdgc_core.publish.macros.COUNTS"
            )
            continue
        printed, actual = _as_int(macros[name]), COUNTS[name](root)
        if printed != actual:
            problems.append(f"\\{name} prints {macros[name]!r}, but it counts {actual}")
    return problems
