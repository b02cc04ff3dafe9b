"""Provenance of the outputs: ``manifest.json`` beside the figures and tables says, for
every file, which notebook wrote it, under which profile and seed, from which commit and
when, with its SHA-256 (a file rewritten since, e.g. by a notebook run by hand, no longer
matches: :func:`stale_files` lists those). :func:`pdgc_core.publish.reproduce.reproduce` writes it.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from pdgc_core.publish.outputs import OUTPUTS
from pdgc_core.utils.files import atomic_write

__all__ = ["MANIFEST", "git_commit", "read_manifest", "record_outputs", "stale_files"]

MANIFEST = "manifest.json"
FORMAT = "pdgc-manifest-1"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def git_commit(root: str | os.PathLike[str]) -> str | None:
    """The commit checked out in ``root`` (``+dirty`` when tracked files differ from it),
    None outside a git checkout."""
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def read_manifest(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest in ``folder`` (an empty one when there is none)."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return {"format": FORMAT, "files": {}}
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} manifest")
    return data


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
    """Enter each of ``files`` that ``notebook`` wrote into the manifest (those present and
    modified at or after ``since``, a ``time.time()``); returns the names entered."""
    folder = Path(folder)
    data = read_manifest(folder)
    entered = []
    for name in files:
        path = folder / name
        if not path.is_file() or path.stat().st_mtime < since:
            continue
        written = datetime.fromtimestamp(path.stat().st_mtime, tz=UTC)
        data["files"][name] = {
            "notebook": notebook,
            "profile": profile,
            "seed": int(seed),
            "commit": commit,
            "time": written.isoformat(timespec="seconds"),
            "sha256": _sha256(path),
        }
        entered.append(name)
    data["files"] = dict(sorted(data["files"].items()))
    atomic_write(folder / MANIFEST, lambda p: p.write_text(json.dumps(data, indent=2) + "\n"))
    return entered


def stale_files(folder: str | os.PathLike[str]) -> list[str]:
    """Registered outputs in ``folder`` that the manifest does not vouch for: missing from
    it, or changed since it was written."""
    folder = Path(folder)
    entries = read_manifest(folder)["files"]
    out = []
    for name in (f for o in OUTPUTS for f in o.files):
        path = folder / name
        if path.is_file() and (name not in entries or entries[name]["sha256"] != _sha256(path)):
            out.append(name)
    return out
