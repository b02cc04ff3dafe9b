"""The ``pdgc`` command line (also ``python -m pdgc_core``).

Every command is one row of :data:`COMMANDS`; its module is imported only when that command
is run (or asked for ``--help``), so ``pdgc --help`` starts at once and torch loads only
for the RL commands. A bad input (``ValueError``) or a missing file becomes one line
``pdgc: error: ...`` on stderr and exit code 2; so does a missing optional dependency,
with the extra to install.

The command line is the top floor: it may import every folder, and no module outside
``cli/`` imports it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import NoReturn

from pdgc_core import __version__
from pdgc_core.utils.allocator import reuse_freed_memory
from pdgc_core.utils.lazy import needs_extras, resolve

__all__ = ["COMMANDS", "Command", "build_parser", "main"]


@dataclass(frozen=True)
class Command:
    """One row of :data:`COMMANDS`."""

    help: str  # one line for ``pdgc --help``
    setup: str  # "module:attr" of ``setup(parser) -> None``: adds the arguments, sets ``func``


# The commands, in the order ``pdgc --help`` lists them. To add one (say ``stability``):
# write ``setup_stability(parser)`` that adds its arguments and sets
# ``parser.set_defaults(func=cmd_stability)``, where ``cmd_stability(args) -> int`` runs it,
# in the module that does the work (its heavy imports inside ``cmd_stability`` or at the
# module's top: either way nothing loads until the command is chosen), then add one row
# here: ``"stability": Command("...", "pdgc_core.cli.stability:setup_stability")``. The
# shared options (model, episodes, seed, JSON output) are in :mod:`pdgc_core.cli.common`.
COMMANDS: Mapping[str, Command] = MappingProxyType(
    {
        "models": Command("list the models and their variants", "pdgc_core.cli.core:setup_models"),
        "simulate": Command("simulate a policy over many episodes", "pdgc_core.cli.core:setup_simulate"),
        "tune": Command(
            "grid-tune a classical strategy (same episodes for every grid point)",
            "pdgc_core.cli.core:setup_tune",
        ),
        "evaluate": Command(
            "score policies honestly on common random numbers", "pdgc_core.cli.core:setup_evaluate"
        ),
        "bench": Command("measure simulator and tuning speed", "pdgc_core.cli.core:setup_bench"),
        "train": Command(
            "train a DRL agent (PPO; --algo sac, td3, tqc, recurrent-ppo), keep the best policy",
            "pdgc_core.cli.rl:setup_train",
        ),
        "smooth": Command(
            "fit the Gaussian-process smoothing (PPO+GP) of a PPO policy",
            "pdgc_core.cli.rl:setup_smooth",
        ),
        "tune-agent": Command(
            "tune an algorithm's hyperparameters with Optuna (held-out objective, resumable, local or Ray)",
            "pdgc_core.cli.rl:setup_tune_agent",
        ),
        "optimal": Command(
            "the optimal policy by stochastic dynamic programming (saved as npz + JSON)",
            "pdgc_core.cli.optimal:setup_optimal",
        ),
        "reproduce": Command(
            "run every notebook headless and regenerate the figures and tables",
            "pdgc_core.cli.reproduce:setup_reproduce",
        ),
        "stability": Command(
            "stability analysis (Sec. 4): perturbed Model 4, CEsc vs PPO vs PPO+GP, local or on Ray",
            "pdgc_core.cli.stability:setup_stability",
        ),
        "noise": Command(
            "noise sweep: every strategy under measurement or implementation error, local or on Ray",
            "pdgc_core.cli.noise:setup_noise",
        ),
        "robust": Command(
            "when the model is wrong: every strategy on the stability sets, robust agents, local or on Ray",
            "pdgc_core.cli.robust:setup_robust",
        ),
        "screen": Command(
            "every DRL algorithm at equal CPU budgets on held-out episodes (resumable, local or on Ray)",
            "pdgc_core.cli.screen:setup_screen",
        ),
        "learners": Command(
            "agents trained to convergence, scored with and without an end-game rule (resumable)",
            "pdgc_core.cli.learners:setup_learners",
        ),
        "paper": Command(
            "check the manuscript's inputs or build paper/pdgc.pdf", "pdgc_core.cli.publish:setup_paper"
        ),
        "book": Command(
            "build the course book from the executed notebooks, or check it in a browser",
            "pdgc_core.cli.publish:setup_book",
        ),
        "lab": Command("JupyterLab for the course at the project folder", "pdgc_core.cli.publish:setup_lab"),
        "compare": Command("compare two runs' tables", "pdgc_core.cli.publish:setup_compare"),
    }
)


class Parser(argparse.ArgumentParser):
    """argparse with usage errors as one ``pdgc: error:`` line (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"pdgc: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser(only: str | None = None, *, all_commands: bool = True) -> argparse.ArgumentParser:
    """The ``pdgc`` parser. Every command is listed; the arguments are set up for ``only``
    or, without it, for all commands when ``all_commands`` (``False``: none, for ``--help``)."""
    parser = Parser(
        prog="pdgc",
        description="Pretty darn good control: fishery models, classical harvest rules, RL, honest scoring.",
    )
    parser.add_argument("--version", action="version", version=f"pdgc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.help, description=command.help)
        if name == only or (only is None and all_commands):
            resolve(command.setup, f"pdgc {name}")(p)
    return parser


def _chosen(argv: Sequence[str]) -> str | None:
    """The command named in ``argv``: its first word that is not an option."""
    return next((a for a in argv if not a.startswith("-")), None)


def _one_line(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename is not None and err.strerror:
        text = f"{err.strerror}: {err.filename}"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


def _fail(err: BaseException) -> int:
    sys.stderr.write(f"pdgc: error: {_one_line(err)}\n")
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pdgc``; returns the exit code (2 for bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    chosen = _chosen(argv)
    try:
        parser = build_parser(chosen if chosen in COMMANDS else None, all_commands=False)
    except ValueError as err:  # a command whose optional dependency is missing
        return _fail(err)
    args = parser.parse_args(argv)
    reuse_freed_memory()
    try:
        with needs_extras(f"pdgc {args.command}"):
            return int(args.func(args) or 0)
    except (ValueError, OSError) as err:
        return _fail(err)
    except KeyboardInterrupt:
        sys.stderr.write("pdgc: interrupted\n")
        return 130
