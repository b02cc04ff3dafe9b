"""``pdgc learners``: agents trained to convergence, with and without an end game (resumable),
or the summary of such a folder.

pdgc learners --out figures/learners --models model1 model4 --seeds 0-2   # the clocks
pdgc learners --out runs/clocks --variants ppo-truncated ppo-left --seeds 0 --cap 2000000
pdgc learners --out figures/learners --models model4 --variants ppo-robust0.12 --seeds 0-2
pdgc learners --summarise figures/learners [--figures DIR] [--name N]
"""

from __future__ import annotations

import argparse

from pdgc_core.cli.common import SweepCommand, add_names, add_sweep_target, print_run

__all__ = ["cmd_learners", "setup_learners"]

COMMAND = SweepCommand(
    settings="pdgc_core.study.sweeps.learners:LearnerSettings",
    run_flags={"out": "--out", "models": "--models", "variants": "--variants", "seeds": "--seeds"},
    required=("out",),
    summarise="pdgc_core.publish.sweeps.learners:summarise_learners_folder",
    shown=("Model", "variant", "end_game", "seeds", "mean", "fraction_of_optimum", "converged"),
)
MODELS = ("model1", "model4")


def cmd_learners(args: argparse.Namespace) -> int:
    if args.summarise:
        return COMMAND.summary(args)
    from pdgc_core.study.across_seeds import parse_seeds
    from pdgc_core.study.sweeps.learners import CLOCK_VARIANTS, learners_sweep

    settings, runner = COMMAND.start(args)  # before the folder exists
    report = learners_sweep(
        args.out,
        models=args.models or list(MODELS),
        variants=args.variants or list(CLOCK_VARIANTS),
        seeds=parse_seeds(args.seeds or "0"),
        settings=settings,
        runner=runner,
    )
    return print_run(report, f"learners study in {args.out}")


def setup_learners(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc learners``."""
    from pdgc_core.study.sweeps.learners import CLOCK_VARIANTS, VARIANTS

    add_sweep_target(p, MODELS)
    add_names(p, "--variants", list(VARIANTS), "how the agents train", " ".join(CLOCK_VARIANTS))
    p.add_argument("--seeds", metavar="LIST", help="training seeds, e.g. 0-2 or 0,3 (default 0)")
    COMMAND.setup(p, cmd_learners)
