"""``pdgc stability``: run (or resume) the stability sweep of Sec. 4, or summarise one.

pdgc stability --strengths 0.04 0.12 --sets 3 --train-steps 400000 --out runs/stab
pdgc stability ... --backend ray --address auto        # on a running Ray cluster
pdgc stability --summarise runs/stab [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pdgc_core.cli.common import (
    FOLDER,
    Output,
    check_paths,
    grid_int,
    positive_int,
    print_run,
    seed_int,
    strength,
)
from pdgc_core.utils.files import check_output_folder
from pdgc_core.utils.runner import BACKENDS

__all__ = ["cmd_stability", "setup_stability"]


def _sweep_defaults() -> dict[str, Any]:
    """The options of a sweep, not of --summarise, with their defaults (the parser leaves them
    None, so that a sweep option given with --summarise is seen and refused); the settings'
    defaults are :class:`SweepSettings`'."""
    from pdgc_core.study.stability import SweepSettings

    run = {"strengths": None, "sets": None, "out": None, "address": None, "workers": None}
    return {**run, "backend": "local", **SweepSettings().to_dict()}


def _sweep_options(args: argparse.Namespace) -> list[str]:
    """The sweep's options given on this command line (not their defaults)."""
    return [f"--{k.replace('_', '-')}" for k in _sweep_defaults() if getattr(args, k) is not None]


def cmd_stability(args: argparse.Namespace) -> int:
    if args.summarise:
        from pathlib import Path

        from pdgc_core.publish.stability import summarise_folder

        given = _sweep_options(args)
        if given:
            raise ValueError(f"--summarise runs no sweep: drop {', '.join(given)}")
        rows = [("--summarise", p) for p in sorted(Path(args.summarise).glob("*.json"))]
        check_paths([Output("--figures", args.figures or args.summarise, FOLDER)], rows)

        summary, left_out = summarise_folder(args.summarise, args.figures, args.name or "")
        print(summary.round(3).to_string(index=False))
        where = args.figures or args.summarise
        print(f"table and figure written to {where}")
        if left_out:
            print(f"left out {len(left_out)} row(s) not of the sweep in {args.summarise}:", file=sys.stderr)
        for file, why in left_out.items():
            print(f"  {file}: {why}", file=sys.stderr)
        return 0
    from dataclasses import fields

    from pdgc_core.study.stability import SweepSettings, stability_sweep

    if args.figures is not None or args.name is not None:
        raise ValueError("--figures and --name are for --summarise DIR")
    for key, default in _sweep_defaults().items():
        if getattr(args, key) is None:
            setattr(args, key, default)
    check_paths([Output("--out", args.out, FOLDER)])
    if args.out is not None:
        check_output_folder(args.out, "--out")
    missing = [f"--{k.replace('_', '-')}" for k in ("strengths", "sets", "out") if getattr(args, k) is None]
    if missing:
        raise ValueError(f"a sweep needs {', '.join(missing)} (or give --summarise DIR)")
    if args.backend == "local" and args.address:
        raise ValueError("--address is for --backend ray")
    if args.address:
        from pdgc_core.utils.runner import check_ray_address

        check_ray_address(args.address)  # before the sweep folder and its _sweep.json exist
    settings = SweepSettings(**{f.name: getattr(args, f.name) for f in fields(SweepSettings)})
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
        **settings.budgets(),
    )
    return print_run(report, f"stability sweep in {args.out}")


def setup_stability(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc stability``."""
    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="e.g. 0.04 0.08 0.12")
    p.add_argument("--sets", type=positive_int, metavar="N", help="parameter sets per strength")
    p.add_argument("--train-steps", type=positive_int, metavar="S", help="PPO steps (default 1200000)")
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished task (resumable)")
    p.add_argument("--backend", choices=BACKENDS, help="local processes (default) or Ray")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (auto, or host:port)")
    p.add_argument("--workers", type=positive_int, metavar="K", help="local processes (default: all cores)")
    p.add_argument("--model", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=seed_int, metavar="S", help="the sweep's seed (default 0)")
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        metavar="N",
        help="evaluation episodes per task (default 100)",
    )
    p.add_argument("--tune-grid", type=grid_int, metavar="N", help="CEsc grid points per axis (default: 51)")
    p.add_argument(
        "--tune-episodes", type=positive_int, metavar="N", help="episodes per CEsc grid point (default 100)"
    )
    p.add_argument("--preset", help="PPO hyperparameters (default: default)")
    p.add_argument("--gp-axis", type=positive_int, metavar="N", help="GP axis points (default 51)")
    p.add_argument("--gp-window", type=positive_int, metavar="N", help="GP window points (default 5)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--summarise", metavar="DIR", help="table and figure from the finished rows in DIR")
    p.add_argument("--figures", metavar="DIR", help="where --summarise writes (default: DIR itself)")
    p.add_argument("--name", help="suffix of the summary's file names, e.g. full")
    p.set_defaults(func=cmd_stability)
