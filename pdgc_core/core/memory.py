"""Refuse work that cannot fit in memory before allocating it, saying how much it needs.

The estimates count what grows with the number of episodes (seeds, per-episode tables, the
noise block of a batch, trajectory rows) with room for the copies pandas makes; they are
upper bounds within a small factor, enough to tell 10 GiB from 7 TiB.
"""

from __future__ import annotations

import math
import os

from pdgc_core.core.models import STEP_LIMIT, ModelSpec

__all__ = [
    "available_bytes",
    "check_fits",
    "dp_bytes",
    "format_bytes",
    "grid_bytes",
    "simulate_bytes",
    "training_bytes",
    "tune_bytes",
]

SEED_BYTES = 64  # a seed as a Python int in a list, plus its uint64 copy in the table
ROW_BYTES = 8 * 10 * 2  # one per-episode row (about 10 columns of 8 bytes), twice for pandas' copies


def available_bytes() -> int | None:
    """Memory the system can still give (MemAvailable on Linux), else None (unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """``7.3 TiB``, ``512 MiB``: binary units."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def _batch_bytes(spec: ModelSpec, episodes: int, replicas: int = 1) -> int:
    """A batch stepping ``episodes`` episodes (noise block, states, per-step arrays)."""
    noise = episodes * STEP_LIMIT * spec.n_species * 8  # one block of noise rows per episode
    per_step = replicas * episodes * (spec.n_species + spec.n_harvested + 12) * 8
    return noise + 3 * per_step


def simulate_bytes(
    spec: ModelSpec, n_episodes: int, *, chunk: int, trajectories: bool = False, policies: int = 1
) -> int:
    """Memory of ``simulate`` (or ``evaluate`` with ``policies`` policies) at its peak."""
    need = n_episodes * (SEED_BYTES + policies * ROW_BYTES) + _batch_bytes(spec, min(chunk, n_episodes))
    if trajectories:
        columns = 2 + spec.n_species + spec.n_harvested + 2
        need += 3 * n_episodes * spec.max_steps * columns * 8  # frames, table, sorted copy
    return need


def tune_bytes(
    spec: ModelSpec, episodes: int, points_per_chunk: int, n_jobs: int, block: int | None = None
) -> int:
    """Memory of ``tune``: ``n_jobs`` chunks of ``points_per_chunk`` grid points in flight,
    each stepping at most ``block`` episodes at once."""
    at_once = min(episodes, block or episodes)
    return episodes * SEED_BYTES + n_jobs * _batch_bytes(spec, at_once, points_per_chunk)


def training_bytes(spec: ModelSpec, n_envs: int, transitions: int, obs_size: int, eval_episodes: int) -> int:
    """Memory of a training run: ``n_envs`` environments stepped together, a buffer of
    ``transitions`` (float32 observation and next observation, action, reward and flags; a
    replay buffer or PPO's rollout) of ``obs_size`` inputs each, and the held-out batch."""
    buffer = transitions * (2 * obs_size + spec.n_harvested + 4) * 4
    return _batch_bytes(spec, n_envs) + buffer + simulate_bytes(spec, eval_episodes, chunk=eval_episodes)


def grid_bytes(n_points: int, n_params: int) -> int:
    """A tuning grid of ``n_points`` points of ``n_params`` values: the meshgrid's axes, their
    stacked copy and one row of the result table (parameters and six scores) per point."""
    return n_points * 8 * (2 * n_params + 2 * (n_params + 6))


def dp_bytes(shape: tuple[int, ...], n_steps: int, nodes: int) -> int:
    """The dynamic programme on a grid of ``shape``: float32 post-decision values for every
    step, three float64 value arrays, and the ``nodes`` x ``nodes`` companion matrix (twice,
    for the eigensolver) that the Gauss-Hermite nodes come from."""
    points = math.prod(shape)
    return n_steps * points * 4 + 3 * points * 8 + 2 * nodes * nodes * 8


def check_fits(need: int, what: str) -> None:
    """Refuse (ValueError) when ``need`` bytes exceed the memory available now."""
    have = available_bytes()
    if have is not None and need > have:
        raise ValueError(
            f"{what} would need about {format_bytes(need)} of memory, more than the "
            f"{format_bytes(have)} available; use fewer"
        )
