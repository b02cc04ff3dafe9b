"""Provenance of the outputs: ``provenance.json`` beside the figures and tables says, for
every file, which notebook wrote it, under which profile and seed, from which commit and
when, with its SHA-256 (a file rewritten since, e.g. by a notebook run by hand, no longer
matches: :func:`stale_files` lists those). :func:`pdgc_core.publish.reproduce.reproduce` writes it.

An entry changes only when its file's content (or the notebook, profile or seed that wrote
it) does: a rerun that computes the same numbers leaves the file byte for byte as it was, so
``git status`` shows what a run changed. The time and commit of the last run are kept apart,
in the build folder's ``timings.json``.

Its format tag is :data:`PROVENANCE_FORMAT` (not the checksum manifest of a saved folder,
:mod:`pdgc_core.core.artifacts`); a folder that still has the file under its old name,
``manifest.json``, or with the old tag (``pdgc-manifest-1``) is still read.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from pdgc_core.core.artifacts import read_json
from pdgc_core.publish.outputs import OUTPUTS
from pdgc_core.utils.files import atomic_write, sha256_file

__all__ = [
    "PROVENANCE",
    "PROVENANCE_FORMAT",
    "git_commit",
    "git_output",
    "read_provenance",
    "record_outputs",
    "stale_files",
]

PROVENANCE = "provenance.json"
_OLD_NAMES = ("manifest.json",)  # the name it had before
PROVENANCE_FORMAT = "pdgc-provenance-1"
# the tag it was written with before it had one of its own (the folder manifests' tag)
_OLD_FORMATS = ("pdgc-manifest-1",)


def git_output(root: str | os.PathLike[str], *args: str) -> str | None:
    """What ``git -C root ARGS`` prints (stripped), None when git fails or is missing."""
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return done.stdout.strip()


def git_commit(root: str | os.PathLike[str]) -> str | None:
    """The commit checked out in ``root`` (``+dirty`` when tracked files differ from it),
    None outside a git checkout."""
    head = git_output(root, "rev-parse", "HEAD")
    dirty = git_output(root, "status", "--porcelain", "--untracked-files=no")
    if head is None or dirty is None:
        return None
    return head + ("+dirty" if dirty else "")


def read_provenance(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The provenance file in ``folder`` (an empty one when there is none), with its
    current format tag whichever tag it was written with."""
    path = Path(folder) / PROVENANCE
    if not path.is_file():
        path = next((Path(folder) / n for n in _OLD_NAMES if (Path(folder) / n).is_file()), path)
    if not path.is_file():
        return {"format": PROVENANCE_FORMAT, "files": {}}
    data = read_json(path)
    known = data.get("format") in (PROVENANCE_FORMAT, *_OLD_FORMATS)
    if not known or not isinstance(data.get("files"), dict):
        raise ValueError(f"{path} is not a {PROVENANCE_FORMAT} provenance file")
    return {**data, "format": PROVENANCE_FORMAT}


def record_outputs(
    folder: str | os.PathLike[str],
    notebook: str,
    files: Iterable[str],
    *,
    profile: str,
    seed: int,
    commit: str | None,
    since: float,
) -> list[str]:
    """Enter each of ``files`` that ``notebook`` wrote into the provenance file (those present and
    modified at or after ``since``, a ``time.time()``); returns the names entered. A file whose
    content, notebook, profile and seed are those of its entry keeps its entry (with the commit
    and time of the run that first wrote that content)."""
    folder = Path(folder)
    data = read_provenance(folder)
    entered = []
    for name in files:
        path = folder / name
        if not path.is_file() or path.stat().st_mtime < since:
            continue
        entry = {"notebook": notebook, "profile": profile, "seed": int(seed), "sha256": sha256_file(path)}
        old = data["files"].get(name, {})
        if any(old.get(k) != v for k, v in entry.items()):
            written = datetime.fromtimestamp(path.stat().st_mtime, tz=UTC)
            data["files"][name] = {**entry, "commit": commit, "time": written.isoformat(timespec="seconds")}
        entered.append(name)
    data["files"] = dict(sorted(data["files"].items()))
    atomic_write(folder / PROVENANCE, lambda p: p.write_text(json.dumps(data, indent=2) + "\n"))
    for old_name in _OLD_NAMES:  # the same record under its old name goes (never a saved folder's)
        old_path = folder / old_name
        if old_path.is_file() and read_json(old_path).get("format") == PROVENANCE_FORMAT:
            old_path.unlink()
    return entered


def stale_files(folder: str | os.PathLike[str]) -> list[str]:
    """Registered outputs in ``folder`` that the provenance file does not vouch for: missing from
    it, or changed since it was written."""
    folder = Path(folder)
    entries = read_provenance(folder)["files"]
    out = []
    for name in (f for o in OUTPUTS for f in o.files):
        path = folder / name
        if path.is_file() and (name not in entries or entries[name]["sha256"] != sha256_file(path)):
            out.append(name)
    return out
