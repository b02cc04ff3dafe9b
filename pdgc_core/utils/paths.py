"""Where the study's files go: the project folder, figures and tables, trained agents.

The project folder is the checkout the *working directory* is in (a notebook's working copy),
not necessarily the one the package was imported from: with an editable install shared by two
checkouts, a notebook run in one of them must not write into the other's tracked figures. When
the two differ, a warning says which one is used.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["output_dir", "package_root", "repo_root", "runs_dir"]

_warned: set[tuple[Path, Path]] = set()


def _is_project(folder: Path) -> bool:
    """A pdgc checkout: its pyproject.toml names the project ``pdgc``."""
    try:
        text = (folder / "pyproject.toml").read_text()
    except OSError:
        return False
    return 'name = "pdgc"' in text


def package_root() -> Path | None:
    """The checkout the imported package lives in (None for an installed, non-editable copy)."""
    here = Path(__file__).resolve().parents[2]  # pdgc_core/utils/paths.py
    return here if _is_project(here) else None


def _cwd_project(cwd: Path) -> Path | None:
    for folder in (cwd, *cwd.parents):
        if _is_project(folder):
            return folder
    return None


def repo_root() -> Path:
    """The project folder: the pdgc checkout holding the working directory, else the package's
    checkout, else the working directory. Says so on stderr when the working directory's
    checkout is not the package's."""
    cwd = Path.cwd().resolve()
    mine, pkg = _cwd_project(cwd), package_root()
    if mine is not None and pkg is not None and mine != pkg and (mine, pkg) not in _warned:
        _warned.add((mine, pkg))
        print(
            f"pdgc: the package is imported from {pkg}, but outputs go to the working copy {mine}",
            file=sys.stderr,
        )
    return mine or pkg or cwd


def output_dir(figures_dir: str | os.PathLike[str] | None = None, *, create: bool = True) -> Path:
    """Folder for figures and tables: the argument, else ``$PDGC_FIGURES``, else figures/
    (made unless ``create=False``)."""
    chosen = figures_dir or os.environ.get("PDGC_FIGURES") or repo_root() / "figures"
    path = Path(chosen)
    if create:
        path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """Folder for trained agents: the argument, else ``$PDGC_RUNS``, else build/runs/."""
    return Path(path or os.environ.get("PDGC_RUNS") or repo_root() / "build" / "runs")
