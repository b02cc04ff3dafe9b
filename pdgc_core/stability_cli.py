"""``pdgc stability``: run (or resume) the stability sweep of Sec. 4, or summarise one.

pdgc stability --strengths 0.04 0.12 --sets 3 --train-steps 400000 --out runs/stab
pdgc stability ... --backend ray --address auto        # on a running Ray cluster
pdgc stability --summarise runs/stab [--figures DIR] [--name full]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .cli_common import grid_int, positive_int, seed_int
from .runner import BACKENDS

__all__ = ["cmd_stability", "setup_stability", "summarise_folder", "write_summary"]


def summarise_folder(folder: str | Path, figures: str | Path | None = None, name: str = "") -> Any:
    """Table and figure of the finished rows in ``folder``, written by :func:`write_summary`
    to ``figures`` (default: the folder itself)."""
    from .stability import load_table

    return write_summary(load_table(folder), Path(figures) if figures else Path(folder), name)


def write_summary(table: Any, out: str | Path, name: str = "") -> Any:
    """Summarise a sweep's rows into ``out``: ``table_stability[_NAME].{csv,tex}``,
    ``fig_model4_stability[_NAME].{png,pdf}`` and every row in ``stability_rows[_NAME].csv``;
    returns the summary."""
    from . import plotting
    from .files import atomic_write
    from .stability import summarise

    summary = summarise(table)
    out = Path(out)
    suffix = f"_{name}" if name else ""
    low, high = int(summary["sets"].min()), int(summary["sets"].max())
    sets = f"{low}" if low == high else f"{low}-{high}"
    caption = (
        f"Reward difference DRL - CEsc on perturbed Model 4: mean and standard deviation over "
        f"{sets} parameter sets per strength."
    )
    # not the notebooks' registered outputs (pdgc_core.outputs): any folder, any name
    name = f"table_stability{suffix}"
    latex = summary.to_latex(
        index=False, escape=True, caption=caption, label=f"tab:{name}", float_format="{:.3f}".format
    )
    atomic_write(out / f"{name}.csv", lambda p: summary.to_csv(p, index=False))
    atomic_write(out / f"{name}.tex", lambda p: p.write_text(latex))
    fig = plotting.plot_stability(summary)
    for ext in ("png", "pdf"):
        target = out / f"fig_model4_stability{suffix}.{ext}"
        atomic_write(target, lambda p, ext=ext: fig.savefig(p, format=ext, bbox_inches="tight"))
    atomic_write(out / f"stability_rows{suffix}.csv", lambda p: table.to_csv(p, index=False))
    return summary


def cmd_stability(args: argparse.Namespace) -> int:
    if args.summarise:
        summary = summarise_folder(args.summarise, args.figures, args.name)
        print(summary.round(3).to_string(index=False))
        where = args.figures or args.summarise
        print(f"table and figure written to {where}")
        return 0
    from .stability import stability_sweep

    missing = [f"--{k.replace('_', '-')}" for k in ("strengths", "sets", "out") if getattr(args, k) is None]
    if missing:
        raise ValueError(f"a sweep needs {', '.join(missing)} (or give --summarise DIR)")
    if args.backend == "local" and args.address:
        raise ValueError("--address is for --backend ray")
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
