"""``pdgc train`` and ``pdgc smooth``: the RL subcommands plugged into :mod:`pdgc_core.cli`."""

from __future__ import annotations

import argparse
import shlex
import sys
from typing import Any

__all__ = ["add_commands", "cmd_smooth", "cmd_train"]


def _command_line() -> str:
    return "pdgc " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def cmd_train(args: argparse.Namespace) -> int:
    from ..cli import model_from_args
    from .train import train

    spec = model_from_args(args)
    result = train(
        spec,
        args.steps,
        args.seed,
        args.out,
        args.preset,
        resume=args.resume,
        truncate=args.truncate,
        progress=not args.quiet and sys.stderr.isatty(),
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        command=_command_line(),
    )
    print(
        f"{spec.name}: {result.steps} steps in {result.seconds:.0f} s; best held-out honest reward "
        f"{result.best_eval_reward:.3f} at {result.best_steps} steps; policy in {result.out_dir}"
    )
    return 0


def cmd_smooth(args: argparse.Namespace) -> int:
    from ..cli import model_from_args
    from .gp import fit_gp
    from .policy import PPOPolicy

    spec = model_from_args(args)
    gp, scatter = fit_gp(spec, PPOPolicy.load(args.ppo), seed=args.seed, n_episodes=args.episodes)
    gp.save(args.out, scatter=scatter, command=_command_line())
    print(f"{spec.name}: GP fitted on {len(scatter)} grid points; policy in {args.out}")
    return 0


def add_commands(subparsers: Any) -> None:
    """Add ``train`` and ``smooth`` to the ``pdgc`` parser."""
    from ..cli import add_model_arguments, positive_int, seed_int
    from .presets import PRESETS

    p = subparsers.add_parser("train", help="train a PPO agent (stable-baselines3), keep the best policy")
    add_model_arguments(p)
    p.add_argument("--steps", type=positive_int, required=True, metavar="N", help="environment steps")
    p.add_argument("--seed", type=seed_int, default=0, metavar="S")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for policy, curve, checkpoints")
    p.add_argument("--preset", choices=list(PRESETS), default="default", help="hyperparameters")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in DIR")
    p.add_argument("--truncate", action="store_true", help="cut training episodes at 200 steps")
    p.add_argument("--eval-every", type=positive_int, metavar="N", help="steps between held-out scores")
    p.add_argument("--eval-episodes", type=positive_int, default=500, metavar="N")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = subparsers.add_parser("smooth", help="fit the Gaussian-process smoothing (PPO+GP) of a PPO policy")
    add_model_arguments(p)
    p.add_argument("--ppo", required=True, metavar="DIR", help="a policy folder written by 'pdgc train'")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--seed", type=seed_int, default=0, metavar="S", help="seed of the episodes for windows")
    p.add_argument("--episodes", type=positive_int, default=100, metavar="N")
    p.set_defaults(func=cmd_smooth)
