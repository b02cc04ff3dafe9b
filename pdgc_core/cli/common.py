"""What the ``pdgc`` commands share: argument types, the model options, JSON and CSV output."""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.cli.flags import add_settings_flags, settings_from_args, settings_given
from pdgc_core.core.artifacts import describe_kind, format_kind, refuse_file_inside, saved_kind, sweep_kind
from pdgc_core.core.models import VARIANTS, ModelSpec, check_noise_level, make_model
from pdgc_core.utils.checks import grid_int, positive_int, seed_int
from pdgc_core.utils.files import atomic_write, check_output_file, check_output_folder
from pdgc_core.utils.lazy import resolve

__all__ = [
    "FILE",
    "FOLDER",
    "Output",
    "add_episode_arguments",
    "add_model_arguments",
    "add_output_flags",
    "check_paths",
    "check_writable",
    "format_kind",
    "grid_int",
    "model_from_args",
    "native",
    "noise_level",
    "parse_params",
    "policy_inputs",
    "positive_int",
    "print_json",
    "seed_int",
    "write_csv",
]


def _param_value(name: str, text: str) -> Any:
    parts = [p.strip() for p in text.split(",")]
    try:
        numbers = [int(p) if p.lstrip("+-").isdigit() else float(p) for p in parts]
    except ValueError:
        raise ValueError(
            f"parameter {name!r}: {text!r} is not a number (nor comma-separated numbers)"
        ) from None
    return numbers if len(numbers) > 1 or name == "x0" else numbers[0]


def parse_params(items: Sequence[str]) -> dict[str, Any]:
    """``["beta=0.28", "x0=0.5,0.5,0.7"]`` -> ``{"beta": 0.28, "x0": [0.5, 0.5, 0.7]}``."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name or not text.strip():
            raise ValueError(f"--param needs NAME=VALUE (e.g. beta=0.28), got {item!r}")
        out[name] = _param_value(name, text)
    return out


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The positional MODEL and the options that reach every model parameter."""
    parser.add_argument("model", metavar="MODEL", help="model1 ... model4 (or 1 ... 4)")
    parser.add_argument("--variant", help=f"a variant of Models 2-4: {', '.join(VARIANTS)}")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a model parameter or episode setting (repeatable), e.g. beta=0.28, x0=0.5,0.5,0.7",
    )
    parser.add_argument(
        "--noise",
        choices=["multiplicative", "additive"],
        default="multiplicative",
        help="noise form: multiplicative (the published runs, default) or additive (the paper's text)",
    )

    parser.add_argument(
        "--obs-noise",
        type=noise_level,
        default=0.0,
        metavar="S",
        help="measurement error s_m in [0, 1): the manager sees N exp(s_m e - s_m^2/2) (default %(default)g)",
    )
    parser.add_argument(
        "--impl-noise",
        type=noise_level,
        default=0.0,
        metavar="S",
        help="implementation error s_i in [0, 1): the fleet realises M exp(s_i e - s_i^2/2) "
        "(default %(default)g)",
    )


def noise_level(text: str) -> float:
    """An argparse type: a noise level in [0, 1)."""
    try:
        return check_noise_level("noise level", float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a noise level must be a number in [0, 1), got {text!r}") from None


def model_from_args(args: argparse.Namespace) -> ModelSpec:
    """The validated model named by :func:`add_model_arguments`'s options."""
    params = parse_params(args.param)
    for name in ("obs_noise", "impl_noise"):
        if getattr(args, name, 0.0):  # the flag wins over --param NAME=...
            params[name] = getattr(args, name)
    return make_model(args.model, args.variant, noise=args.noise, **params)


def strength(text: str) -> float:
    """A perturbation strength (argparse type): a number in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (0 <= value < 1):
        raise argparse.ArgumentTypeError(f"a strength is a number in [0, 1), got {text!r}")
    return value


def print_run(report: Any, what: str) -> int:
    """Print a runner's report (``what`` names the run) and each redone or failed task;
    the exit code: 1 if a task failed."""
    import sys

    print(f"{what}: {report}")
    for key, why in report.redone.items():
        print(f"  redone {key}: {why}", file=sys.stderr)
    for key, message in report.failed.items():
        print(f"  failed {key}: {message}", file=sys.stderr)
    return 1 if report.failed else 0


def add_episode_arguments(parser: argparse.ArgumentParser, episodes_help: str = "episodes") -> None:
    """``--episodes N`` and ``--seed S``: how many episodes, and the seed of their seeds."""
    parser.add_argument("--episodes", type=positive_int, default=100, metavar="N", help=episodes_help)
    parser.add_argument("--seed", type=seed_int, default=0, metavar="S", help="seed of the episode seeds")


def add_output_flags(parser: argparse.ArgumentParser, json_help: str) -> None:
    parser.add_argument("--json", action="store_true", help=json_help)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def native(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def print_json(data: Any) -> None:
    """Print ``data`` as JSON (numpy scalars become plain numbers)."""
    print(json.dumps(data, indent=2, default=native))


def check_writable(path: str | os.PathLike[str] | None, option: str = "--out") -> None:
    """Fail early, before long work, when ``path`` cannot be written (a folder, a device,
    a missing or read-only folder); the message names ``path`` as the user gave it."""
    if path is not None:
        check_output_file(path, option)
        refuse_file_inside(path, option)


def write_csv(table: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write ``table`` to ``path`` atomically: a temporary file in the same folder, then rename."""
    check_writable(path)
    atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))


# --- outputs never destroy inputs -------------------------------------------------------------
FILE = "file"  # an output file
FOLDER = "folder"  # an output folder that is no saved artifact (rows, figures, a build)
SWEEP = "sweep"  # a sweep's folder of rows (stability, noise, robust: its settings in _sweep.json)


@dataclass(frozen=True)
class Output:
    """One path a command writes. ``kind``: :data:`FILE`, :data:`FOLDER` (may also be a
    stability sweep's folder), or the kind of artifact saved there (:func:`format_kind` of
    its format, e.g. ``pdgc-ppo``)."""

    option: str  # the option that names it, for the message (e.g. "--out")
    path: str | os.PathLike[str] | None
    kind: str = FILE


def folder_kind(path: str | os.PathLike[str]) -> str | None:
    """What an existing folder holds: a saved artifact's kind, :data:`SWEEP`, or None."""
    kind = saved_kind(path)
    if kind is None and sweep_kind(path) is not None:
        kind = SWEEP
    return kind


def policy_inputs(texts: Iterable[str], option: str = "--policy") -> list[tuple[str, Path]]:
    """The folders that policy specs read (``ppo:DIR``, ``gp:DIR``, ``optimal:DIR``; the
    shipped agents for ``...:pretrained``), as ``(option text, folder)`` pairs."""
    from pdgc_core.strategies.policies import POLICY_KINDS

    found = []
    for text in texts:
        kind, _, args = str(text).partition(":")
        row = POLICY_KINDS.get(kind.strip().lower())
        args = args.strip()
        if row is None or "DIR" not in row.usage or not args:
            continue
        if args == "pretrained" or args.startswith("pretrained@"):
            from pdgc_core.rl.pretrained import PRETRAINED_DIR

            found.append((f"{option} {text}", PRETRAINED_DIR))
        else:
            found.append((f"{option} {text}", Path(args)))
    return found


def check_paths(
    outputs: Sequence[Output], inputs: Sequence[tuple[str, str | os.PathLike[str] | None]] = ()
) -> None:
    """The one rule for every command, checked before any work: no output is, or lies
    inside, an input (``inputs``: ``(option, path)`` of each file or folder read); no two
    outputs are the same path; no output folder holds a saved artifact of another kind
    (saving there would delete its files); no output file lies inside a saved folder or a
    sweep folder (:func:`~pdgc_core.core.artifacts.refuse_file_inside`)."""
    given = [o for o in outputs if o.path is not None]
    seen: dict[Path, Output] = {}
    for out in given:
        where = Path(out.path).resolve()  # type: ignore[arg-type]
        if where in seen:
            first = seen[where]
            raise ValueError(
                f"{first.option} {first.path} and {out.option} {out.path} are the same path; "
                "give each output its own"
            )
        seen[where] = out
        for option, read in inputs:
            if read is None:
                continue
            source = Path(read).resolve()
            if where == source or source in where.parents:
                inside = "is" if where == source else "lies inside"
                raise ValueError(
                    f"{out.option} {out.path} {inside} {source}, which {option} reads; "
                    "an output may not write over an input"
                )
        _check_kind(out, where)


def _check_kind(out: Output, where: Path) -> None:
    if out.kind == FILE:
        refuse_file_inside(where, out.option)  # no file inside a saved folder or a sweep folder
        return
    there = folder_kind(where)
    if there is not None and there != out.kind and not (out.kind == FOLDER and there == SWEEP):
        wants = "" if out.kind == FOLDER else f" (it writes a {out.kind} folder)"
        raise ValueError(
            f"{out.option} {out.path} holds {describe_kind(there)}, which writing there would "
            f"destroy{wants}; choose another folder"
        )


# --- the runner's options and the summary's, once for every command ----------------------------
RUNNER_OPTIONS = {"backend": "--backend", "address": "--address", "workers": "--workers"}


def add_runner_options(
    parser: argparse.ArgumentParser, workers: str = "processes at once", default_workers: int | None = None
) -> None:
    """``--backend``, ``--address`` and ``--workers``: where a command's tasks run
    (:func:`runner_from_args` reads them). ``workers``: what ``--workers`` counts;
    ``default_workers``: its default (None: all cores of this machine)."""
    from pdgc_core.utils.runner import BACKENDS

    group = parser.add_argument_group("where the tasks run")
    group.add_argument("--backend", choices=BACKENDS, help="local processes (default) or a Ray cluster")
    group.add_argument("--address", metavar="ADDR", help="the Ray cluster to join: auto, or HOST:PORT")
    default = "default %(default)s" if default_workers else "default: all cores of this machine"
    group.add_argument(
        "--workers",
        type=positive_int,
        default=default_workers,
        metavar="K",
        help=f"{workers} ({default})",
    )


def runner_from_args(args: argparse.Namespace, progress: bool = True) -> Any:
    """The :class:`~pdgc_core.utils.runner.Runner` of :func:`add_runner_options`' options,
    checked (an address without Ray, an unreachable one: one line) before anything is written."""
    from pdgc_core.utils.runner import Runner

    runner = Runner(args.backend or "local", args.workers, args.address, progress)
    runner.check()
    return runner


def add_names(
    parser: argparse.ArgumentParser, flag: str, names: Sequence[str], what: str, default: str = "all"
) -> None:
    """``flag NAME ...``: some of ``names``, ``what`` they are and the ``default`` in the help."""
    parser.add_argument(
        flag, nargs="+", choices=list(names), metavar="NAME",
        help=f"{what}: {', '.join(names)} (default: {default})",
    )  # fmt: skip


def add_sweep_target(parser: argparse.ArgumentParser, models: Sequence[str]) -> None:
    """A sweep's ``--out DIR`` (its rows, resumed) and ``--models`` (default ``models``)."""
    parser.add_argument("--out", metavar="DIR", help="folder of the rows (resumes what is there)")
    parser.add_argument("--models", nargs="+", metavar="MODEL", help=f"models (default: {' '.join(models)})")


def add_summary_options(parser: argparse.ArgumentParser) -> None:
    """``--summarise DIR``, ``--figures DIR`` and ``--name N``: a sweep folder's table and figure."""
    group = parser.add_argument_group("summary of a sweep folder (runs nothing)")
    group.add_argument("--summarise", metavar="DIR", help="table and figure from the finished rows in DIR")
    group.add_argument("--figures", metavar="DIR", help="where --summarise writes (default: DIR itself)")
    group.add_argument("--name", help="suffix of the summary's file names, e.g. full")


def refuse_summary_options(args: argparse.Namespace) -> None:
    """A run given ``--figures`` or ``--name``: one line (they belong to ``--summarise``)."""
    if args.figures is not None or args.name is not None:
        raise ValueError("--figures and --name are for --summarise DIR")


def run_summary(
    args: argparse.Namespace,
    run_flags: Sequence[str],
    write: Any,
    shown: Sequence[str] | None = None,
) -> int:
    """``--summarise DIR``: refuse the run's options (``run_flags``, those given), check where
    it writes, then ``write(folder, figures, name) -> (summary, left_out)``; print the summary
    (its ``shown`` columns) and name each row left out."""
    import re
    import sys

    if run_flags:
        raise ValueError(f"--summarise runs no sweep: drop {', '.join(run_flags)}")
    name = args.name or ""
    if name and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise ValueError(f"--name {name!r} must be letters, digits, _ . - (it ends the file names)")
    folder = Path(args.summarise)
    figures = Path(args.figures) if args.figures else folder
    rows = [("--summarise", p) for p in sorted(folder.glob("*.json"))]
    check_paths([Output("--figures", figures, FOLDER)], rows)
    check_output_folder(figures, "--figures")
    summary, left_out = write(folder, figures, name)
    print((summary[list(shown)] if shown else summary).round(3).to_string(index=False))
    print(f"table and figure written to {figures}")
    if left_out:
        print(f"left out {len(left_out)} row(s) not of the sweep in {folder}:", file=sys.stderr)
    for file, why in left_out.items():
        print(f"  {file}: {why}", file=sys.stderr)
    return 0


# --- a sweep's command: its options, its summary and its start, once ------------------------------
@dataclass(frozen=True)
class SweepCommand:
    """What a sweep's command shares with the others: ``settings`` (``"module:Class"``, the
    settings dataclass whose fields make its flags), its own run options (dest -> flag, the
    first ``required`` of them needed), and its summary writer ``summarise``
    (``"module:function"``, ``(folder, figures, name) -> (summary, left_out)``)."""

    settings: str
    run_flags: Mapping[str, str]
    required: tuple[str, ...]
    summarise: str
    shown: tuple[str, ...] = ()
    updatable: bool = False  # its rows depend on parts of the settings: --update-settings

    def setup(self, parser: argparse.ArgumentParser, run: Any) -> None:
        """``--quiet``, the settings' flags, the runner's options and the summary's; the usage
        every sweep shares as the help's last lines; ``run``: the command's function."""
        parser.set_defaults(func=run)
        parser.epilog = (
            f"'{parser.prog} ... --backend ray --address auto' runs the rows on a running Ray cluster; "
            f"'{parser.prog} --summarise DIR [--figures DIR] [--name N]' writes the table and figure "
            "of the finished rows in DIR, running nothing; a rerun of the same command resumes."
        )
        parser.add_argument("--quiet", action="store_true", help="no progress bar")
        if self.updatable:
            parser.add_argument(
                "--update-settings", action="store_true",
                help="give the folder these settings: the rows they change are redone, the others kept",
            )  # fmt: skip
        add_settings_flags(
            parser, resolve(self.settings, "a sweep's settings"), "what every row is made with"
        )
        add_runner_options(parser)
        add_summary_options(parser)

    def given(self, args: argparse.Namespace) -> list[str]:
        flags = {**self.run_flags, **RUNNER_OPTIONS}
        own = [flag for dest, flag in flags.items() if getattr(args, dest, None) is not None]
        own += ["--update-settings"] if getattr(args, "update_settings", False) else []
        return own + settings_given(args, resolve(self.settings, "a sweep's settings"))

    def summary(self, args: argparse.Namespace) -> int:
        """``--summarise DIR``: the folder's table and figure (:func:`run_summary`)."""
        return run_summary(args, self.given(args), resolve(self.summarise, "a sweep's summary"), self.shown)

    def start(
        self, args: argparse.Namespace, inputs: Sequence[tuple[str, Any]] = (), **fixed: Any
    ) -> tuple[Any, Any]:
        """The settings and the runner of a run, every option checked before anything is
        written: the summary's options refused, the required ones present, ``--out`` a
        folder that may be written and no input, the runner able to run."""
        refuse_summary_options(args)
        missing = [self.run_flags[d] for d in self.required if getattr(args, d) is None]
        if missing:
            raise ValueError(f"give {', '.join(missing)} (or --summarise DIR)")
        check_paths([Output("--out", args.out, FOLDER)], inputs)
        check_output_folder(args.out, "--out")
        runner = runner_from_args(args, progress=not args.quiet)
        return settings_from_args(args, resolve(self.settings, "a sweep's settings"), **fixed), runner
