"""``pdgc noise``: run (or resume) the noise sweep of issue 20 (measurement and implementation error).

pdgc noise --out figures/noise                                   # the whole design, resumable
pdgc noise --models model1 --strategies cesc cesc_fixed --out runs/noise --workers 2
pdgc noise ... --backend ray --address auto                       # on a running Ray cluster
"""

from __future__ import annotations

import argparse

from pdgc_core.cli.common import FOLDER, Output, check_paths, noise_level, positive_int, seed_int
from pdgc_core.utils.runner import BACKENDS

__all__ = ["cmd_noise", "setup_noise"]


def cmd_noise(args: argparse.Namespace) -> int:
    from pdgc_core.study.uncertainty.noise import NoiseSettings, noise_levels, noise_sweep
    from pdgc_core.utils.files import check_output_folder

    check_paths([Output("--out", args.out, FOLDER)])
    check_output_folder(args.out, "--out")
    if args.backend == "local" and args.address:
        raise ValueError("--address is for --backend ray")
    settings = NoiseSettings(
        seed=args.seed,
        eval_episodes=args.episodes,
        tune_episodes=args.tune_episodes,
        train_steps=args.train_steps,
        stack=args.stack,
    )
    report = noise_sweep(
        args.out,
        models=args.models,
        levels=noise_levels(args.levels),
        strategies=args.strategies,
        settings=settings,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
        progress=not args.quiet,
    )
    print(report)
    for key, why in report.failed.items():
        print(f"  {key}: {why}")
    return 0 if report.ok else 1


def setup_noise(p: argparse.ArgumentParser) -> None:
    from pdgc_core.study.uncertainty.noise import NOISE_VALUES, STRATEGIES, NoiseSettings

    d = NoiseSettings()
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the rows (resumes what is there)")
    p.add_argument(
        "--models", nargs="+", default=["model1", "model3", "model4"], metavar="MODEL",
        help="models of the sweep (default: model1 model3 model4)",
    )  # fmt: skip
    p.add_argument(
        "--levels", nargs="+", type=noise_level, default=list(NOISE_VALUES), metavar="S",
        help="noise levels: each is run as measurement error alone and as implementation error alone",
    )  # fmt: skip
    p.add_argument(
        "--strategies", nargs="+", choices=STRATEGIES, default=list(STRATEGIES), metavar="NAME",
        help=f"strategies of the sweep: {', '.join(STRATEGIES)} (default: all)",
    )  # fmt: skip
    p.add_argument(
        "--episodes", type=positive_int, default=d.eval_episodes, metavar="N", help="evaluation episodes"
    )
    p.add_argument(
        "--tune-episodes", type=positive_int, default=d.tune_episodes, metavar="N",
        help="episodes per grid point when the classical rules are tuned",
    )  # fmt: skip
    p.add_argument(
        "--train-steps", type=positive_int, default=d.train_steps, metavar="N", help="PPO steps per task"
    )
    p.add_argument(
        "--stack", type=positive_int, default=d.stack, metavar="K", help="estimates the stacked PPO sees"
    )
    p.add_argument("--seed", type=seed_int, default=d.seed, metavar="S", help="the sweep's seed")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N", help="local worker processes")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="task runner: local processes or Ray")
    p.add_argument("--address", help="Ray address (with --backend ray)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_noise)
