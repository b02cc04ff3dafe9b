"""``pdgc stability``: run (or resume) the stability sweep of Sec. 4, or summarise one.

pdgc stability --strengths 0.04 0.12 --sets 3 --train-steps 400000 --out runs/stab
pdgc stability ... --backend ray --address auto        # on a running Ray cluster
pdgc stability --summarise runs/stab [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse
import sys

from pdgc_core.cli.common import grid_int, positive_int, seed_int
from pdgc_core.utils.runner import BACKENDS

__all__ = ["cmd_stability", "setup_stability"]


def cmd_stability(args: argparse.Namespace) -> int:
    if args.summarise:
        from pdgc_core.publish.stability import summarise_folder

        summary, left_out = summarise_folder(args.summarise, args.figures, args.name)
        print(summary.round(3).to_string(index=False))
        where = args.figures or args.summarise
        print(f"table and figure written to {where}")
        if left_out:
            print(f"left out {len(left_out)} row(s) not of the sweep in {args.summarise}:", file=sys.stderr)
        for file, why in left_out.items():
            print(f"  {file}: {why}", file=sys.stderr)
        return 0
    from pdgc_core.study.stability import stability_sweep

    missing = [f"--{k.replace('_', '-')}" for k in ("strengths", "sets", "out") if getattr(args, k) is None]
    if missing:
        raise ValueError(f"a sweep needs {', '.join(missing)} (or give --summarise DIR)")
    if args.backend == "local" and args.address:
        raise ValueError("--address is for --backend ray")
    if args.address:
        from pdgc_core.utils.runner import check_ray_address

        check_ray_address(args.address)  # before the sweep folder and its _sweep.json exist
    budgets = {
        "train_steps": args.train_steps,
        "eval_episodes": args.eval_episodes,
        "tune_grid": args.tune_grid,
        "tune_episodes": args.tune_episodes,
        "preset": args.preset,
        "gp_axis": args.gp_axis,
        "gp_window": args.gp_window,
    }
    report = stability_sweep(
        args.out,
        args.model,
        args.strengths,
        args.sets,
        args.seed,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
        **budgets,
    )
    print(f"stability sweep in {args.out}: {report}")
    for key, why in report.redone.items():
        print(f"  redone {key}: {why}", file=sys.stderr)
    for key, message in report.failed.items():
        print(f"  failed {key}: {message}", file=sys.stderr)
    return 1 if report.failed else 0


def _strength(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (0 <= value < 1):
        raise argparse.ArgumentTypeError(f"a strength is a number in [0, 1), got {text!r}")
    return value


def setup_stability(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc stability``."""
    p.add_argument("--strengths", type=_strength, nargs="+", metavar="SIGMA", help="e.g. 0.04 0.08 0.12")
    p.add_argument("--sets", type=positive_int, metavar="N", help="parameter sets per strength")
    p.add_argument("--train-steps", type=positive_int, default=1_200_000, metavar="S", help="PPO steps")
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished task (resumable)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (auto, or host:port)")
    p.add_argument("--workers", type=positive_int, metavar="K", help="local processes (default: all cores)")
    p.add_argument("--model", default="model4", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=seed_int, default=0, metavar="S", help="the sweep's seed")
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=100,
        metavar="N",
        help="evaluation episodes per task",
    )
    p.add_argument("--tune-grid", type=grid_int, metavar="N", help="CEsc grid points per axis (default: 51)")
    p.add_argument(
        "--tune-episodes", type=positive_int, default=100, metavar="N", help="episodes per CEsc grid point"
    )
    p.add_argument("--preset", default="default", help="PPO hyperparameters")
    p.add_argument("--gp-axis", type=positive_int, default=51, metavar="N", help="GP axis points")
    p.add_argument("--gp-window", type=positive_int, default=5, metavar="N", help="GP window points")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--summarise", metavar="DIR", help="table and figure from the finished rows in DIR")
    p.add_argument("--figures", metavar="DIR", help="where --summarise writes (default: DIR itself)")
    p.add_argument("--name", default="", help="suffix of the summary's file names, e.g. full")
    p.set_defaults(func=cmd_stability)
