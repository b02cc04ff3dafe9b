"""``pdgc stability``: run (or resume) the stability sweep of Sec. 4, or summarise one.

pdgc stability --strengths 0.04 0.12 --sets 3 --train-steps 400000 --out runs/stab
pdgc stability ... --backend ray --address auto        # on a running Ray cluster
pdgc stability --summarise runs/stab [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse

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

__all__ = ["cmd_stability", "setup_stability"]

RUN_FLAGS = {
    "strengths": "--strengths",
    "sets": "--sets",
    "out": "--out",
    "model": "--model",
    **RUNNER_OPTIONS,
}


def cmd_stability(args: argparse.Namespace) -> int:
    from pdgc_core.study.sweeps.stability import SweepSettings, stability_sweep

    given = [flag for dest, flag in RUN_FLAGS.items() if getattr(args, dest) is not None]
    if args.summarise:
        from pdgc_core.publish.stability import summarise_folder

        return run_summary(args, given + settings_given(args, SweepSettings), summarise_folder)
    refuse_summary_options(args)
    missing = [
        flag
        for dest, flag in RUN_FLAGS.items()
        if dest in ("strengths", "sets", "out") and getattr(args, dest) is None
    ]
    if missing:
        raise ValueError(f"a sweep needs {', '.join(missing)} (or give --summarise DIR)")
    check_paths([Output("--out", args.out, FOLDER)])
    check_output_folder(args.out, "--out")
    runner = runner_from_args(args, progress=not args.quiet)  # before the sweep folder exists
    settings = settings_from_args(args, SweepSettings, model=args.model or "model4")
    report = stability_sweep(
        args.out,
        settings.model,
        args.strengths,
        args.sets,
        settings.seed,
        backend=runner.backend,
        workers=runner.workers,
        address=runner.address,
        progress=runner.progress,
        **settings.budgets(),
    )
    return print_run(report, f"stability sweep in {args.out}")


def setup_stability(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc stability``."""
    from pdgc_core.study.sweeps.stability import SweepSettings

    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="e.g. 0.04 0.08 0.12")
    p.add_argument("--sets", type=positive_int, metavar="N", help="parameter sets per strength")
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished task (resumable)")
    p.add_argument("--model", help=argparse.SUPPRESS)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_settings_flags(p, SweepSettings, "what every row is made with")
    add_runner_options(p)
    add_summary_options(p)
    p.set_defaults(func=cmd_stability)
