"""What a time-aware agent sees of the time: the clock inputs appended to its observation.

The horizon of an evaluated episode is ``T = max_steps`` (200 years). A finite horizon makes
the last years special (the optimum sells off in the final one), so how the clock is shown
matters to what an agent can learn from it. Each clock maps the step ``t`` to a few float32
inputs in [0, 1]:

* ``fraction``: ``min(t / T, 1)``, one input (the first clock of pdgc; ``time_feature=True``);
* ``left``: ``1 / (T - t)`` (1 in the final year, 1/2 the year before, ..., 1/T at the start;
  1 past the horizon), one input that separates the last years sharply;
* ``last3``: a one-hot of the last three years (``t = T - 1``, ``T - 2``, ``T - 3``), zeros
  before them: three inputs, nothing about earlier years.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np

__all__ = ["CLOCKS", "clock_inputs", "clock_kind", "clock_setting", "clock_width"]

CLOCKS: Mapping[str, int] = MappingProxyType({"fraction": 1, "left": 1, "last3": 3})  # kind -> inputs


def clock_kind(value: object) -> str | None:
    """The clock a setting names: ``None``/``False`` (no clock), ``True`` (``fraction``), or a
    kind of :data:`CLOCKS`; anything else is refused in one line."""
    if value is None or value is False:
        return None
    if value is True:
        return "fraction"
    if isinstance(value, str) and value in CLOCKS:
        return value
    raise ValueError(f"unknown time input {value!r}; choose one of {', '.join(CLOCKS)}")


def clock_setting(value: object) -> bool | str:
    """The canonical form a setting is recorded in: ``False`` (no clock), ``True`` (``fraction``,
    as saved before there were other clocks) or the kind's name."""
    kind = clock_kind(value)
    return False if kind is None else True if kind == "fraction" else kind


def clock_width(value: object) -> int:
    """The inputs the clock ``value`` adds to an observation (0 without one)."""
    kind = clock_kind(value)
    return 0 if kind is None else CLOCKS[kind]


def clock_inputs(t: np.ndarray | int, max_steps: int, value: object) -> np.ndarray:
    """The clock's inputs for steps ``t``: float32, shaped ``t.shape + (width,)``."""
    kind = clock_kind(value)
    t = np.asarray(t)
    if kind is None:
        return np.zeros(t.shape + (0,), dtype=np.float32)
    if kind == "fraction":
        return np.minimum(t / max_steps, 1.0).astype(np.float32)[..., None]
    if kind == "left":
        return (1.0 / np.maximum(max_steps - t, 1)).astype(np.float32)[..., None]
    years_left = max_steps - t  # 1 in the final year
    return np.stack([years_left == k for k in (1, 2, 3)], axis=-1).astype(np.float32)
