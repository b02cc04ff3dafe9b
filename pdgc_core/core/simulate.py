"""Batched simulation: run a policy over many episodes and return tidy tables."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pandas as pd

from pdgc_core.core.batch import FisheryBatch, episode_seeds, rngs_from_seeds, total_catch
from pdgc_core.core.memory import check_fits, simulate_bytes
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.utils.checks import check_int

__all__ = ["Policy", "Rollout", "SimulationResult", "is_time_aware", "rollout", "simulate", "simulate_seeds"]
__all__ += ["batch_mortalities", "batch_populations"]

PolicyFn = Callable[[np.ndarray], np.ndarray]


@runtime_checkable
class Policy(Protocol):
    """What every strategy is: a vectorised map from populations ``(..., n_species)`` to
    mortalities ``(..., n_harvested)``, with a ``label`` for tables and figures.

    A policy whose decisions depend on time sets ``time_aware = True`` and is called as
    ``policy(pop, t)`` instead, ``t`` the 0-based step of each episode (see
    :func:`is_time_aware`); every other policy is called with the populations only."""

    label: str

    def __call__(self, pop: np.ndarray) -> np.ndarray: ...


EPISODE_COLUMNS = ["episode", "seed", "reward", "harvest", "penalty", "length", "survived", "study_reward"]


@dataclass
class Rollout:
    """Per-episode totals, each shaped ``batch_shape + (n_episodes,)``."""

    reward: np.ndarray  # honest: harvest + penalty
    harvest: np.ndarray
    penalty: np.ndarray
    length: np.ndarray
    survived: np.ndarray  # reached the step limit without a near-extinction
    study_reward: np.ndarray  # the study's reading: total before the final step
    trajectory: dict[str, np.ndarray] | None = None  # (steps, episodes) arrays


def batch_populations(spec: ModelSpec, pop: object) -> np.ndarray:
    """A batch policy's input as floats, refused unless its last axis holds the populations."""
    pop = np.asarray(pop, dtype=float)
    if pop.shape[-1:] != (spec.n_species,):
        raise ValueError(f"populations have shape {pop.shape}; last axis must be {spec.n_species}")
    return pop


def batch_mortalities(spec: ModelSpec, pop: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Mortalities ``m`` (one row per state of ``pop``) clipped to [0, 1], shaped as ``pop``
    with its last axis the harvested species."""
    return np.clip(m, 0.0, 1.0).reshape(pop.shape[:-1] + (spec.n_harvested,))


def is_time_aware(policy: object) -> bool:
    """A policy that sets ``time_aware = True`` is called as ``policy(pop, t)``, ``t`` the
    0-based step of each episode (shape ``(E,)``); every other policy as ``policy(pop)``."""
    return getattr(policy, "time_aware", False) is True


def rollout(
    spec: ModelSpec,
    policy: PolicyFn,
    seeds: Sequence[int],
    *,
    batch_shape: tuple[int, ...] = (),
    record: bool = False,
    params: np.ndarray | None = None,
) -> Rollout:
    """Run ``policy`` on one episode per seed (replicated over ``batch_shape``) to the end;
    ``params`` optionally gives each episode its own parameters (``FisheryBatch.set_params``).

    The engine under :func:`simulate`, tuning and training: it takes the resolved
    :class:`ModelSpec` (public functions resolve a name once with ``make_model``)."""
    if not isinstance(spec, ModelSpec):
        raise TypeError(f"rollout needs a ModelSpec (resolve names with make_model), got {spec!r}")
    batch = FisheryBatch(spec, len(seeds), batch_shape=batch_shape)
    batch.reset(rngs_from_seeds(seeds))
    if params is not None:
        batch.set_params(range(len(seeds)), params)
    shape = batch.batch_shape + (batch.n_episodes,)
    alive = np.ones(shape, dtype=bool)
    extinct = np.zeros(shape, dtype=bool)
    reward, harvest, penalty, last = (np.zeros(shape) for _ in range(4))
    length = np.zeros(shape, dtype=np.int64)
    frames: list[tuple[np.ndarray, ...]] = []
    timed = is_time_aware(policy)
    for _ in range(spec.max_steps):
        before = batch.pop
        seen = batch.estimate  # the policy acts on what the manager observes
        action = policy(seen, batch.t.copy()) if timed else policy(seen)
        out = batch.step(action)
        # the catch itself, not reward - penalty (that differs by rounding at a penalty)
        step_harvest = total_catch(out.catch)
        if record:
            mortality = np.broadcast_to(np.clip(action, 0, 1), batch.action_shape)
            extra = (seen,) if spec.obs_noise > 0 else ()
            frames.append((before, mortality, step_harvest, out.reward, alive.copy(), *extra))
        # finite values times a 0/1 mask: same sums as np.where(alive, v, 0), several times faster
        reward += out.reward * alive
        harvest += step_harvest * alive
        penalty += out.penalty * alive
        np.copyto(last, out.reward, where=alive)
        length += alive
        ended = out.terminated | out.truncated
        extinct |= alive & out.terminated
        alive &= ~ended
        if not alive.any():
            break
    survived = ~extinct & (length == spec.max_steps)
    trajectory = _stack(frames, spec) if record else None
    return Rollout(reward, harvest, penalty, length, survived, reward - last, trajectory)


def _stack(frames: list[tuple[np.ndarray, ...]], spec: ModelSpec) -> dict[str, np.ndarray]:
    pops, actions, catches, rewards, alive, *seen = (np.stack(a) for a in zip(*frames, strict=True))
    out = {name: pops[..., i] for i, name in enumerate(spec.species)}
    for estimates in seen:  # with measurement error: the estimates the policy acted on
        out.update({f"{name}_obs": estimates[..., i] for i, name in enumerate(spec.species)})
    for j, name in enumerate(spec.harvested_names):
        out[f"M_{name}"] = actions[..., j]
    out.update(harvest=catches, reward=rewards, alive=alive)
    return out


@dataclass
class SimulationResult:
    episodes: pd.DataFrame  # episode, seed, reward, harvest, penalty, length, survived, ...
    trajectories: pd.DataFrame | None = None  # t, episode, X, (Y, Z), M_X, (M_Y), harvest, reward


def simulate(
    model: str | ModelSpec,
    policy: PolicyFn,
    n_episodes: int = 100,
    seed: int = 0,
    *,
    trajectories: bool = False,
    seeds: Sequence[int] | None = None,
    chunk: int = 20_000,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """Simulate ``n_episodes`` managed by ``policy``; episode seeds come from ``seed``.

    Episodes run in chunks of ``chunk`` so that memory stays bounded for large batches;
    the tables do not depend on ``chunk``. ``progress`` is called with the number of
    episodes finished after each chunk.
    """
    spec = make_model(model)
    chunk = check_int(chunk, "chunk (episodes per batch)", 1)
    if seeds is not None:
        if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence | np.ndarray):
            raise TypeError(f"seeds must be a sequence of integers, got {type(seeds).__name__}")
        seeds = [_seed(s) for s in seeds]
        if not seeds:
            raise ValueError("seeds is empty: give at least one episode seed")
        n_episodes = len(seeds)
    else:
        episode_seeds(seed, 1)  # validates seed before the size check
        n_episodes = _count(n_episodes)
    what = f"{n_episodes} episodes" + (" with trajectories" if trajectories else "")
    check_fits(simulate_bytes(spec, n_episodes, chunk=int(chunk), trajectories=trajectories), what)
    if seeds is None:
        seeds = episode_seeds(seed, n_episodes)
    return simulate_seeds(spec, policy, seeds, chunk=chunk, trajectories=trajectories, progress=progress)


def simulate_seeds(
    spec: ModelSpec,
    policy: PolicyFn,
    seeds: Sequence[int],
    *,
    chunk: int = 20_000,
    trajectories: bool = False,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """The worker under :func:`simulate` (and :func:`~pdgc_core.strategies.evaluate.evaluate`): one
    episode per checked seed, for a resolved :class:`ModelSpec`, in chunks of ``chunk``."""
    tables, trajs = [], []
    for start in range(0, len(seeds), chunk):
        part = seeds[start : start + chunk]
        r = rollout(spec, policy, part, record=trajectories)
        tables.append(episode_table(r, part, first=start))
        if trajectories:
            assert r.trajectory is not None
            trajs.append(trajectory_table(r.trajectory, first=start))
        if progress is not None:
            progress(len(part))
    traj = pd.concat(trajs, ignore_index=True) if trajs else None
    if len(trajs) > 1:  # each chunk is ordered by step; order the whole table the same way
        traj = traj.sort_values(["t", "episode"], kind="stable", ignore_index=True)
    return SimulationResult(pd.concat(tables, ignore_index=True), traj)


def _seed(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"episode seeds must be non-negative integers, got {value!r}")
    return int(value)


def _count(n: object) -> int:
    return check_int(n, "number of episodes", 1)


def episode_table(r: Rollout, seeds: Sequence[int], first: int = 0) -> pd.DataFrame:
    """Tidy per-episode table of a rollout without a batch shape."""
    return pd.DataFrame(
        {
            "episode": np.arange(first, first + len(seeds)),
            "seed": np.asarray(seeds, dtype=np.uint64),
            "reward": r.reward,
            "harvest": r.harvest,
            "penalty": r.penalty,
            "length": r.length,
            "survived": r.survived,
            "study_reward": r.study_reward,
        }
    )


def trajectory_table(traj: dict[str, np.ndarray], first: int = 0) -> pd.DataFrame:
    """Long table, one row per (step, episode) while the episode was running."""
    alive = traj["alive"]
    steps, n = alive.shape
    t, ep = np.meshgrid(np.arange(steps), np.arange(first, first + n), indexing="ij")
    cols = {"t": t[alive], "episode": ep[alive]}
    cols.update({k: v[alive] for k, v in traj.items() if k != "alive"})
    return pd.DataFrame(cols)
