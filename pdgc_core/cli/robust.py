"""``pdgc robust``: every strategy on the perturbed sets of a stability sweep (when the model is
wrong), resumable, local or on Ray; or the summary of such a folder.

pdgc robust --out figures/robust-full                  # the committed design, shipped robust agents
pdgc robust --out runs/rob --strengths 0.12 --sets 3 --backend ray --address auto
pdgc robust --summarise figures/robust-full [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse
import sys

from pdgc_core.cli.common import FOLDER, Output, check_paths, positive_int, print_run, strength
from pdgc_core.utils.files import check_output_folder
from pdgc_core.utils.runner import BACKENDS

__all__ = ["cmd_robust", "setup_robust"]

RUN_OPTIONS = ("out", "stability", "strengths", "sets", "agents", "backend", "address", "workers")


def cmd_robust(args: argparse.Namespace) -> int:
    from pathlib import Path

    if args.summarise:
        from pdgc_core.publish.robust import summarise_robust_folder

        given = [f"--{k}" for k in RUN_OPTIONS if getattr(args, k) is not None]
        if given:
            raise ValueError(f"--summarise runs no evaluation: drop {', '.join(given)}")
        rows = [("--summarise", p) for p in sorted(Path(args.summarise).glob("*.json"))]
        check_paths([Output("--figures", args.figures or args.summarise, FOLDER)], rows)
        summary, left_out = summarise_robust_folder(args.summarise, args.figures, args.name or "")
        cols = ["sigma_param", "sets", "CEsc_mean", "CEsc0_mean", "PPO0_mean", "robust_mean", "set_PPO_mean"]
        print(summary[cols + ["share_kept", "all_misapplied_collapse"]].round(3).to_string(index=False))
        print(f"table and figure written to {args.figures or args.summarise}")
        for file, why in left_out.items():
            print(f"  left out {file}: {why}", file=sys.stderr)
        return 0
    from pdgc_core.study.stability import STUDY_SIGMAS
    from pdgc_core.study.uncertainty.robust import RobustSettings, robust_sweep

    if args.figures is not None or args.name is not None:
        raise ValueError("--figures and --name are for --summarise DIR")
    if args.out is None:
        raise ValueError("give --out DIR (or --summarise DIR)")
    stability = args.stability or "figures/stability-full"
    if not Path(stability).is_dir():
        raise ValueError(f"--stability {stability} is not a folder of stability rows")
    check_paths([Output("--out", args.out, FOLDER)])
    check_output_folder(args.out, "--out")
    if Path(args.out).resolve() == Path(stability).resolve():
        raise ValueError("--out must be another folder than --stability (its rows are read, not written)")
    backend = args.backend or "local"
    if backend == "local" and args.address:
        raise ValueError("--address is for --backend ray")
    if args.address:
        from pdgc_core.utils.runner import check_ray_address

        check_ray_address(args.address)
    settings = RobustSettings(agents=args.agents)
    report = robust_sweep(
        args.out,
        stability,
        settings,
        args.strengths or STUDY_SIGMAS,
        args.sets,
        backend=backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
    )
    return print_run(report, f"robust evaluation in {args.out}")


def setup_robust(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc robust``."""
    p.add_argument("--out", metavar="DIR", help="one <strength>_<set>.json row per finished set (resumable)")
    p.add_argument(
        "--stability", metavar="DIR", help="the stability sweep whose sets are the true models "
        "(default figures/stability-full)",
    )  # fmt: skip
    p.add_argument("--strengths", type=strength, nargs="+", metavar="SIGMA", help="default: the study's five")
    p.add_argument(
        "--sets", type=positive_int, metavar="N", help="the first N sets per strength (default all)"
    )
    p.add_argument("--agents", metavar="DIR", help="robust agents, DIR/sigma0.12/{ppo,gp} (default: shipped)")
    p.add_argument("--backend", choices=BACKENDS, help="local processes (default) or Ray")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (auto, or host:port)")
    p.add_argument("--workers", type=positive_int, metavar="K", help="local processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--summarise", metavar="DIR", help="table and figure from the finished rows in DIR")
    p.add_argument("--figures", metavar="DIR", help="where --summarise writes (default: DIR itself)")
    p.add_argument("--name", help="suffix of the summary's file names, e.g. full")
    p.set_defaults(func=cmd_robust)
