"""``pdgc noise``: run (or resume) the noise sweep (measurement and implementation error), or
summarise one.

pdgc noise --out figures/noise                                   # the whole design, resumable
pdgc noise --models model1 --strategies cesc cesc_fixed --out runs/noise --workers 2
pdgc noise --out runs/noise --no-converge --train-steps 300000 --train-seeds 1   # PPO to a fixed budget
"""

from __future__ import annotations

import argparse

from pdgc_core.cli.common import SweepCommand, add_names, add_sweep_target, noise_level, print_run

__all__ = ["cmd_noise", "setup_noise"]

COMMAND = SweepCommand(
    settings="pdgc_core.study.sweeps.noise:NoiseSettings",
    run_flags={"out": "--out", "models": "--models", "levels": "--levels", "strategies": "--strategies"},
    required=("out",),
    summarise="pdgc_core.publish.sweeps.noise:summarise_noise_folder",
    updatable=True,
)


def cmd_noise(args: argparse.Namespace) -> int:
    if args.summarise:
        return COMMAND.summary(args)
    from pdgc_core.study.sweeps.noise import MODELS, NOISE_VALUES, STRATEGIES, noise_levels, noise_sweep

    settings, runner = COMMAND.start(args)  # before the folder exists
    report = noise_sweep(
        args.out,
        models=args.models or list(MODELS),
        levels=noise_levels(NOISE_VALUES if args.levels is None else args.levels),
        strategies=args.strategies or list(STRATEGIES),
        settings=settings,
        runner=runner,
        update=args.update_settings,
    )
    return print_run(report, f"noise sweep in {args.out}")


def setup_noise(p: argparse.ArgumentParser) -> None:
    from pdgc_core.study.sweeps.noise import MODELS, NOISE_VALUES, STRATEGIES

    add_sweep_target(p, MODELS)
    p.add_argument(
        "--levels", nargs="+", type=noise_level, metavar="S",
        help="noise levels, at most two decimals: each is run as measurement error alone and as "
        f"implementation error alone (default: {' '.join(map(str, NOISE_VALUES))})",
    )  # fmt: skip
    add_names(p, "--strategies", STRATEGIES, "strategies of the sweep")
    COMMAND.setup(p, cmd_noise)
