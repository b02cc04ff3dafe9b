"""What the ``pdgc`` commands share: argument types, the model options, JSON and CSV output."""

from __future__ import annotations

import argparse
import json
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import VARIANTS, ModelSpec, make_model
from pdgc_core.utils.checks import grid_int, positive_int, seed_int
from pdgc_core.utils.files import atomic_write, check_output_file

__all__ = [
    "add_episode_arguments",
    "add_model_arguments",
    "add_output_flags",
    "check_writable",
    "grid_int",
    "model_from_args",
    "native",
    "parse_params",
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


def model_from_args(args: argparse.Namespace) -> ModelSpec:
    """The validated model named by :func:`add_model_arguments`'s options."""
    return make_model(args.model, args.variant, noise=args.noise, **parse_params(args.param))


def add_episode_arguments(parser: argparse.ArgumentParser, episodes_help: str = "episodes") -> None:
    """``--episodes N`` (default 100) and ``--seed S`` (default 0)."""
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


def write_csv(table: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """Write ``table`` to ``path`` atomically: a temporary file in the same folder, then rename."""
    check_writable(path)
    atomic_write(path, lambda tmp: table.to_csv(tmp, index=False))
