"""``pdgc stability``: run (or resume) the stability sweep of Sec. 4, or summarise one.

pdgc stability --strengths 0.04 0.12 --sets 3 --train-steps 400000 --out runs/stab
"""

from __future__ import annotations

import argparse

from pdgc_core.cli.common import SweepCommand, positive_int, print_run, strength

__all__ = ["cmd_stability", "setup_stability"]

COMMAND = SweepCommand(
    settings="pdgc_core.study.sweeps.stability:SweepSettings",
    run_flags={"strengths": "--strengths", "sets": "--sets", "out": "--out", "model": "--model"},
    required=("strengths", "sets", "out"),
    summarise="pdgc_core.publish.sweeps.stability:summarise_folder",
)


def cmd_stability(args: argparse.Namespace) -> int:
    if args.summarise:
        return COMMAND.summary(args)
    settings, runner = COMMAND.start(args, model=args.model or "model4")  # before the folder exists
    from pdgc_core.study.sweeps.stability import stability_sweep

    report = stability_sweep(
        args.out,
        settings.model,
        args.strengths,
        args.sets,
        settings.seed,
        runner=runner,
        **settings.budgets(),
    )
    return print_run(report, f"stability sweep in {args.out}")


def setup_stability(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc stability``."""
    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="e.g. 0.04 0.08 0.12")
    p.add_argument("--sets", type=positive_int, metavar="N", help="parameter sets per strength")
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished task (resumable)")
    p.add_argument("--model", help=argparse.SUPPRESS)
    COMMAND.setup(p, cmd_stability)
