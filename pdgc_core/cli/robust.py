"""``pdgc robust``: every strategy on the perturbed sets of a stability sweep (when the model is
wrong), resumable, local or on Ray; or the summary of such a folder.

pdgc robust --out figures/robust-full                  # the committed design, shipped robust agents
pdgc robust --out runs/rob --strengths 0.12 --sets 3 --backend ray --address auto
pdgc robust --summarise figures/robust-full [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pdgc_core.cli.common import (
    FOLDER,
    RUNNER_OPTIONS,
    Output,
    add_runner_options,
    add_settings_flags,
    add_summary_options,
    check_paths,
    positive_int,
    print_run,
    refuse_summary_options,
    run_summary,
    runner_from_args,
    settings_from_args,
    settings_given,
    strength,
)
from pdgc_core.utils.files import check_output_folder

__all__ = ["cmd_robust", "setup_robust"]

RUN_FLAGS = {"out": "--out", "stability": "--stability", "strengths": "--strengths", "sets": "--sets"}
RUN_FLAGS.update(RUNNER_OPTIONS)
SHOWN = ["sigma_param", "sets", "CEsc_mean", "CEsc0_mean", "PPO0_mean", "robust_mean", "set_PPO_mean"]


def cmd_robust(args: argparse.Namespace) -> int:
    from pdgc_core.study.sweeps.robust import RobustSettings, robust_sweep
    from pdgc_core.study.sweeps.stability import STUDY_SIGMAS

    given = [flag for dest, flag in RUN_FLAGS.items() if getattr(args, dest) is not None]
    if args.summarise:
        from pdgc_core.publish.robust import summarise_robust_folder

        given += settings_given(args, RobustSettings)
        return run_summary(
            args, given, summarise_robust_folder, SHOWN + ["share_kept", "all_misapplied_collapse"]
        )
    refuse_summary_options(args)
    if args.out is None:
        raise ValueError("give --out DIR (or --summarise DIR)")
    stability = args.stability or "figures/stability-full"
    if not Path(stability).is_dir():
        raise ValueError(f"--stability {stability} is not a folder of stability rows")
    if Path(args.out).resolve() == Path(stability).resolve():
        raise ValueError("--out must be another folder than --stability (its rows are read, not written)")
    check_paths([Output("--out", args.out, FOLDER)], [("--stability", stability)])
    check_output_folder(args.out, "--out")
    runner = runner_from_args(args, progress=not args.quiet)  # before the folder exists
    report = robust_sweep(
        args.out,
        stability,
        settings_from_args(args, RobustSettings),
        args.strengths or STUDY_SIGMAS,
        args.sets,
        backend=runner.backend,
        workers=runner.workers,
        address=runner.address,
        progress=runner.progress,
    )
    return print_run(report, f"robust evaluation in {args.out}")


def setup_robust(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc robust``."""
    from pdgc_core.study.sweeps.robust import RobustSettings

    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished set (resumable)")
    p.add_argument(
        "--stability", metavar="DIR", help="the stability sweep whose sets are the true models "
        "(default figures/stability-full)",
    )  # fmt: skip
    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="default: the study's five")
    p.add_argument(
        "--sets", type=positive_int, metavar="N", help="the first N sets per strength (default all)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_settings_flags(p, RobustSettings, "what every row is made with")
    add_runner_options(p)
    add_summary_options(p)
    p.set_defaults(func=cmd_robust)
