"""Where a run's figures go, and how a page names a folder.

Only the paper profiles of ``pdgc reproduce`` (``make``, ``make retrain``) write the committed
``figures/``. Any other run has a folder of its own under ``build/``: ``pdgc reproduce
--profile smoke`` writes ``build/smoke/figures`` (``BUILD/smoke/figures`` with ``--build``),
and a notebook run by hand (JupyterLab, ``profile = "quick"``) writes ``build/lab/figures``,
so a student's run never touches the committed results. ``$PDGC_FIGURES`` or an explicit
folder overrides both.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

from pdgc_core.utils.paths import repo_root

__all__ = ["COMMITTED_PROFILES", "LAB", "absolute_paths", "notebook_figures", "profile_figures", "shown"]

COMMITTED_PROFILES = ("paper", "paper-retrain")  # the runs that write figures/
LAB = Path("build") / "lab" / "figures"  # a notebook run by hand, under the project folder


def _chosen(figures_dir: str | os.PathLike[str] | None) -> Path | None:
    chosen = figures_dir or os.environ.get("PDGC_FIGURES")
    return Path(chosen) if chosen else None


def notebook_figures(figures_dir: str | os.PathLike[str] | None = None) -> Path:
    """The figures folder of a notebook: ``figures_dir`` (what ``pdgc reproduce`` passes), else
    ``$PDGC_FIGURES``, else ``build/lab/figures`` (a run by hand); made if missing."""
    path = _chosen(figures_dir) or repo_root() / LAB
    path.mkdir(parents=True, exist_ok=True)
    return path


def profile_figures(
    profile: str, figures_dir: str | os.PathLike[str] | None = None, build: str | os.PathLike[str] = "build"
) -> Path:
    """The figures folder of ``pdgc reproduce --profile PROFILE``: ``figures_dir`` or
    ``$PDGC_FIGURES`` if given, else ``figures/`` for the paper profiles and
    ``BUILD/PROFILE/figures`` for the others (not made)."""
    chosen = _chosen(figures_dir)
    if chosen is not None:
        return chosen
    if profile in COMMITTED_PROFILES:
        return repo_root() / "figures"
    return Path(build) / profile / "figures"


def shown(path: str | os.PathLike[str], *, page: bool = True) -> str:
    """``path`` relative to the project folder when inside it; else, on a page (``page``),
    its last two parts (``.../run/figures``: never the builder's absolute path), and on a
    terminal the whole path."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(repo_root().resolve()))
    except ValueError:
        return "/".join(("...", *path.parts[-2:])) if page else str(path)


def _output_texts(cell: dict) -> Iterable[str]:
    for out in cell.get("outputs", []):
        text = out.get("text", "")
        yield "".join(text) if isinstance(text, list) else str(text)
        for kind, value in out.get("data", {}).items():
            if kind.startswith("text/"):
                yield "".join(value) if isinstance(value, list) else str(value)
        yield "\n".join(out.get("traceback", []))


def absolute_paths(executed: str | os.PathLike[str], roots: Iterable[str | os.PathLike[str]]) -> list[str]:
    """Output lines of an executed notebook (``.ipynb``) that print one of the folders
    ``roots`` (the project, the run's scratch folder): a page must name folders as
    :func:`shown` does."""
    needles = {str(Path(r).resolve()) for r in roots} | {str(Path(r)) for r in roots}
    found = []
    for cell in json.loads(Path(executed).read_text()).get("cells", []):
        for text in _output_texts(cell):
            found += [line.strip() for line in text.splitlines() if any(n in line for n in needles)]
    return found
