"""``pdgc robust``: every strategy on the perturbed sets of a stability sweep (when the model is
wrong), resumable, local or on Ray; or the summary of such a folder.

pdgc robust --out figures/robust-full                  # the committed design, shipped robust agents
pdgc robust --out runs/rob --strengths 0.12 --sets 3 --backend ray --address auto
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pdgc_core.cli.common import SweepCommand, positive_int, print_run, strength

__all__ = ["cmd_robust", "setup_robust"]

COMMAND = SweepCommand(
    settings="pdgc_core.study.sweeps.robust:RobustSettings",
    run_flags={"out": "--out", "stability": "--stability", "strengths": "--strengths", "sets": "--sets"},
    required=("out",),
    summarise="pdgc_core.publish.sweeps.robust:summarise_robust_folder",
    shown=("sigma_param", "sets", "CEsc_mean", "CEsc0_mean", "PPO0_mean", "robust_mean", "set_PPO_mean")
    + ("share_kept", "all_misapplied_collapse"),
)
STABILITY_ROWS = "figures/stability-full"


def cmd_robust(args: argparse.Namespace) -> int:
    if args.summarise:
        return COMMAND.summary(args)
    stability = args.stability or STABILITY_ROWS
    if not Path(stability).is_dir():
        raise ValueError(f"--stability {stability} is not a folder of stability rows")
    if args.out is not None and Path(args.out).resolve() == Path(stability).resolve():
        raise ValueError("--out must be another folder than --stability (its rows are read, not written)")
    settings, runner = COMMAND.start(args, [("--stability", stability)])  # before the folder exists
    from pdgc_core.study.sweeps.robust import robust_sweep
    from pdgc_core.study.sweeps.stability import STUDY_SIGMAS

    sigmas = args.strengths or STUDY_SIGMAS
    report = robust_sweep(args.out, stability, settings, sigmas, args.sets, runner=runner)
    return print_run(report, f"robust evaluation in {args.out}")


def setup_robust(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc robust``."""
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished set (resumable)")
    p.add_argument(
        "--stability",
        metavar="DIR",
        help=f"the stability sweep whose sets are the true models (default {STABILITY_ROWS})",
    )
    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="default: the study's five")
    p.add_argument(
        "--sets", type=positive_int, metavar="N", help="the first N sets per strength (default all)"
    )
    COMMAND.setup(p, cmd_robust)
