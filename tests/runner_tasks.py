"""Task functions for the runner tests (imported by the workers as ``runner_tasks:...``)."""

from __future__ import annotations

import os
import time

import numpy as np


def draw(seed: int, n: int = 5, sleep: float = 0.0) -> dict:
    """A row that depends on the seed alone: a few normal draws and their sum."""
    if sleep:
        time.sleep(sleep)
    values = np.random.default_rng(seed).standard_normal(n)
    return {"seed": seed, "values": values.tolist(), "total": float(values.sum())}


def fail(message: str) -> dict:
    raise RuntimeError(message)


def not_a_row() -> list:
    return [1, 2]


def die_once(marker: str, seed: int) -> dict:
    """Kill its own worker the first time it runs (``marker`` is created then)."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return draw(seed)


def record_pid(folder: str, seed: int, sleep: float) -> dict:
    """Leave this worker's pid in ``folder``, then sleep (a task still running when killed)."""
    with open(os.path.join(folder, f"{os.getpid()}.pid"), "w") as f:
        f.write(str(seed))
    return draw(seed, sleep=sleep)
