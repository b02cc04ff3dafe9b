"""What ``pdgc tune-agent`` checks before a study starts, each refusal one line naming the input:
the ``--storage`` file, the ``--fix`` settings, the trials folder and the runner's options."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pdgc_core.rl.algos.registry import algorithm_preset
from pdgc_core.utils.files import atomic_write

__all__ = ["check_fixed", "check_storage", "check_trials_folder", "mark_trials_folder"]

SQLITE_MAGIC = b"SQLite format 3\x00"
OPTUNA_TABLES = {"studies", "trials", "version_info"}
TRIALS_MARK = "study.json"  # in the trials folder: the study whose trials these are


def check_storage(path: Path) -> None:
    """Refuse, in one line naming the file, a ``--storage`` that is not absent or a SQLite
    file of Optuna's schema in a writable folder (a JSON, a policy.pt, a damaged database,
    a folder, a path below a file)."""
    import sqlite3

    above = path.parent.resolve()
    while not above.exists():
        above = above.parent
    if not above.is_dir():
        raise ValueError(f"--storage {path}: {above} is a file, not a folder")
    if path.is_dir() or (path.exists() and not path.is_file()):
        raise ValueError(f"--storage {path} is not a file")
    if not os.access(above, os.W_OK) or (path.is_file() and not os.access(path, os.W_OK)):
        raise ValueError(f"--storage {path}: {'it' if path.is_file() else above} is not writable")
    if not path.is_file() or path.stat().st_size == 0:
        return  # created by Optuna
    with path.open("rb") as f:
        magic = f.read(len(SQLITE_MAGIC))
    if magic != SQLITE_MAGIC:
        raise ValueError(f"--storage {path} is not a SQLite file (not an Optuna study); give a new file name")
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as err:
        raise ValueError(f"--storage {path} is a damaged SQLite file ({err})") from None
    if tables and not tables >= OPTUNA_TABLES:
        raise ValueError(f"--storage {path} is a SQLite database of something else, not an Optuna study")


def check_fixed(algo: str, fixed: Mapping[str, Any]) -> None:
    """Refuse, before any trial, a ``--fix`` that names no setting of ``algo``'s preset or a
    value outside its range (the same check as every preset's)."""
    try:
        algorithm_preset(algo, "default", **dict(fixed))
    except (TypeError, ValueError) as err:
        raise ValueError(f"--fix: {err}") from None


def check_trials_folder(out: Path, storage: Path, name: str, fresh: bool) -> None:
    """Refuse a trials folder that holds another study's trials (its rows would be reused)."""
    mark = out / TRIALS_MARK
    if mark.is_file():
        try:
            recorded = json.loads(mark.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError):
            raise ValueError(f"--out {out}: {mark} is damaged; give this study its own folder") from None
        mine = {"storage": str(storage.resolve()), "study": name}
        if not isinstance(recorded, dict) or {k: recorded.get(k) for k in mine} != mine:
            other = recorded.get("storage") if isinstance(recorded, dict) else "?"
            raise ValueError(
                f"--out {out} holds the trials of another study ({other}); give this one its own"
            )
    elif fresh and any((out / sub).exists() for sub in ("rows", "agents")):
        raise ValueError(f"--out {out} holds the trials of another study; give this one its own folder")


def mark_trials_folder(out: Path, storage: Path, name: str) -> None:
    """Record in the trials folder whose trials it holds (checked by :func:`check_trials_folder`)."""
    out.mkdir(parents=True, exist_ok=True)
    mark = {"storage": str(storage.resolve()), "study": name}
    if not (out / TRIALS_MARK).is_file():
        atomic_write(out / TRIALS_MARK, lambda p: p.write_text(json.dumps(mark, indent=2)))
