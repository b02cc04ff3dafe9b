"""The one check for integer arguments (seeds, counts, grid sizes, steps)."""

from __future__ import annotations

from numbers import Integral

__all__ = ["check_int"]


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
