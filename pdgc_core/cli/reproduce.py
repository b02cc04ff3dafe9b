"""``pdgc reproduce``: run every notebook headless (:func:`pdgc_core.publish.reproduce.reproduce`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdgc_core.cli.common import FOLDER, Output, check_paths
from pdgc_core.publish.outputs import profile_figures
from pdgc_core.publish.reproduce import notebook_dir, reproduce
from pdgc_core.study.profiles import PROFILES
from pdgc_core.utils.checks import seed_int

__all__ = ["setup_reproduce"]


def _command(args: argparse.Namespace) -> int:
    build = Path(args.build)
    outputs = [Output("--build", build, FOLDER), Output("--build", build / "notebooks", FOLDER)]
    outputs.append(Output("--figures", profile_figures(args.profile, args.figures, args.build), FOLDER))
    check_paths(outputs, [("pdgc reproduce", notebook_dir())])
    try:
        reproduce(args.profile, args.seed, only=args.only, build=args.build, figures_dir=args.figures)
    except RuntimeError as err:
        print(f"pdgc: error: {err}", file=sys.stderr)
        return 1
    return 0


def setup_reproduce(p: argparse.ArgumentParser) -> None:
    """``pdgc reproduce``, a row of :data:`pdgc_core.cli.COMMANDS`."""
    p.description = (
        "Execute notebooks/*.py with papermill; executed notebooks go to BUILD/notebooks, "
        "figures and tables to figures/ under the paper profiles, to BUILD/PROFILE/figures under "
        "the others (or --figures / $PDGC_FIGURES)."
    )
    p.add_argument(
        "--profile", default="paper", choices=list(PROFILES), help="amount of work (default: %(default)s)"
    )
    p.add_argument(
        "--seed", type=seed_int, default=0, help="seed of every random stream (default: %(default)s)"
    )
    p.add_argument(
        "--only", nargs="+", metavar="NAME", help="run only these notebooks (name or number, e.g. 05)"
    )
    p.add_argument("--build", default="build", help="build folder (default: %(default)s)")
    p.add_argument(
        "--figures",
        default=None,
        help="figures folder (default: $PDGC_FIGURES, else figures/ for paper and paper-retrain, "
        "BUILD/PROFILE/figures for smoke and quick)",
    )
    p.set_defaults(func=_command)
