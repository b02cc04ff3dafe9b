"""``pdgc screen``: run (or resume) the algorithm screen at equal CPU budgets, or summarise one.

pdgc screen --out figures/screen                      # every variant on Models 4 and 1, resumable
pdgc screen --models model1 --variants ppo sac --out runs/screen --budget 60
pdgc screen --summarise figures/screen [--figures DIR] [--name N]
"""

from __future__ import annotations

import argparse

from pdgc_core.cli.common import SweepCommand, add_names, add_sweep_target, print_run

__all__ = ["cmd_screen", "setup_screen"]

COMMAND = SweepCommand(
    settings="pdgc_core.study.sweeps.screen:ScreenSettings",
    run_flags={"out": "--out", "models": "--models", "variants": "--variants"},
    required=("out",),
    summarise="pdgc_core.publish.sweeps.screen:summarise_screen_folder",
    shown=("Model", "variant", "budget", "best", "fraction_of_optimum", "steps_per_cpu_s"),
)


def cmd_screen(args: argparse.Namespace) -> int:
    if args.summarise:
        return COMMAND.summary(args)
    from pdgc_core.study.sweeps.screen import MODELS, VARIANTS, screen_sweep

    settings, runner = COMMAND.start(args)  # before the folder exists
    report = screen_sweep(
        args.out,
        models=args.models or list(MODELS),
        variants=args.variants or list(VARIANTS),
        settings=settings,
        runner=runner,
    )
    return print_run(report, f"algorithm screen in {args.out}")


def setup_screen(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc screen``."""
    from pdgc_core.study.sweeps.screen import MODELS, VARIANTS

    add_sweep_target(p, MODELS)
    add_names(p, "--variants", list(VARIANTS), "algorithms and their knobs")
    COMMAND.setup(p, cmd_screen)
