"""The one check for integer arguments (seeds, counts, grid sizes, steps)."""

from __future__ import annotations

import argparse
from numbers import Integral

__all__ = ["check_int", "grid_int", "int_at_least", "positive_int", "seed_int"]


def check_int(value: object, name: str, minimum: int = 0) -> int:
    """``value`` as an ``int`` if it is an integer (numpy's too, not a bool) of at least
    ``minimum``; otherwise a one-line :class:`ValueError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        if minimum == 0:
            wanted = "a non-negative integer"
        elif minimum == 1:
            wanted = "a positive integer"
        else:
            wanted = f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {wanted}, got {value!r}")
    return int(value)


def int_at_least(text: str, low: int, name: str) -> int:
    """An argparse type: ``text`` as an integer of at least ``low`` (checked by
    :func:`check_int`)."""
    try:
        value: object = int(text)
    except ValueError:
        value = text
    try:
        return check_int(value, name, low)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def positive_int(text: str) -> int:
    return int_at_least(text, 1, "value")


def seed_int(text: str) -> int:
    return int_at_least(text, 0, "seed")


def grid_int(text: str) -> int:
    return int_at_least(text, 2, "grid (points per axis)")
