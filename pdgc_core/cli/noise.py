"""``pdgc noise``: run (or resume) the noise sweep (measurement and implementation error), or
summarise one.

pdgc noise --out figures/noise                                   # the whole design, resumable
pdgc noise --models model1 --strategies cesc cesc_fixed --out runs/noise --workers 2
pdgc noise ... --backend ray --address auto                       # on a running Ray cluster
pdgc noise --summarise figures/noise [--figures DIR] [--name N]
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
    noise_level,
    print_run,
    refuse_summary_options,
    run_summary,
    runner_from_args,
    settings_from_args,
    settings_given,
)
from pdgc_core.utils.files import check_output_folder

__all__ = ["cmd_noise", "setup_noise"]

RUN_FLAGS = {
    "out": "--out",
    "models": "--models",
    "levels": "--levels",
    "strategies": "--strategies",
    **RUNNER_OPTIONS,
}


def cmd_noise(args: argparse.Namespace) -> int:
    from pdgc_core.study.sweeps.noise import (
        MODELS,
        NOISE_VALUES,
        STRATEGIES,
        NoiseSettings,
        noise_levels,
        noise_sweep,
    )

    given = [flag for dest, flag in RUN_FLAGS.items() if getattr(args, dest) is not None]
    if args.summarise:
        from pdgc_core.publish.noise import summarise_noise_folder

        return run_summary(args, given + settings_given(args, NoiseSettings), summarise_noise_folder)
    refuse_summary_options(args)
    if args.out is None:
        raise ValueError("give --out DIR (or --summarise DIR)")
    check_paths([Output("--out", args.out, FOLDER)])
    check_output_folder(args.out, "--out")
    runner = runner_from_args(args, progress=not args.quiet)  # before the sweep folder exists
    settings = settings_from_args(args, NoiseSettings)
    report = noise_sweep(
        args.out,
        models=args.models or list(MODELS),
        levels=noise_levels(NOISE_VALUES if args.levels is None else args.levels),
        strategies=args.strategies or list(STRATEGIES),
        settings=settings,
        workers=runner.workers,
        backend=runner.backend,
        address=runner.address,
        progress=runner.progress,
    )
    return print_run(report, f"noise sweep in {args.out}")


def setup_noise(p: argparse.ArgumentParser) -> None:
    from pdgc_core.study.sweeps.noise import MODELS, NOISE_VALUES, STRATEGIES, NoiseSettings

    p.add_argument("--out", metavar="DIR", help="folder of the rows (resumes what is there)")
    p.add_argument(
        "--models", nargs="+", metavar="MODEL", help=f"models of the sweep (default: {' '.join(MODELS)})"
    )
    p.add_argument(
        "--levels", nargs="+", type=noise_level, metavar="S",
        help="noise levels, at most two decimals: each is run as measurement error alone and as "
        f"implementation error alone (default: {' '.join(map(str, NOISE_VALUES))})",
    )  # fmt: skip
    p.add_argument(
        "--strategies", nargs="+", choices=STRATEGIES, metavar="NAME",
        help=f"strategies of the sweep: {', '.join(STRATEGIES)} (default: all)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_settings_flags(p, NoiseSettings, "what every row is made with")
    add_runner_options(p)
    add_summary_options(p)
    p.set_defaults(func=cmd_noise)
