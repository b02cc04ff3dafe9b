"""Where the study's files go: the project folder, figures and tables, trained agents."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["output_dir", "repo_root", "runs_dir"]


def repo_root() -> Path:
    """The project folder (the one holding pyproject.toml), else the working directory."""
    here = Path(__file__).resolve().parents[2]  # pdgc_core/utils/paths.py
    return here if (here / "pyproject.toml").exists() else Path.cwd()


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
