"""Grid tuning of the classical strategies, every grid point on the same random streams."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.memory import check_fits, grid_bytes, tune_bytes
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.strategies.policies import CEsc, CMort, Policy, Precautionary
from pdgc_core.utils.checks import check_int

__all__ = ["STRATEGIES", "TuningResult", "grid_points", "near_optimal", "tune"]

STRATEGIES = ("cmort", "cesc", "precautionary")
LABELS = {"cmort": "CMort", "cesc": "CEsc", "precautionary": "Precautionary"}


@dataclass
class TuningResult:
    model: str  # the model's key
    strategy: str
    table: pd.DataFrame  # one row per grid point: parameters, mean/sd/se reward, survival, ...
    params: list[str]
    seconds: float
    spec: ModelSpec | None = None  # the model tuned on, with its variant and overrides

    @property
    def best_row(self) -> pd.Series:
        return self.table.loc[self.table["mean_reward"].idxmax()]

    @property
    def best(self) -> list[float]:
        return [float(self.best_row[p]) for p in self.params]

    def policy(self, spec: str | ModelSpec | None = None) -> Policy:
        """The tuned policy (the best grid point), for the model tuned on unless ``spec``."""
        spec = make_model(spec or self.spec or self.model)
        return _policies(self.strategy, np.asarray([self.best]), spec, single=True)


def grid_points(spec: ModelSpec, strategy: str, n: int | None = None) -> tuple[list[str], np.ndarray]:
    """The study's grids: CMort on [0, 0.5], CEsc on [0, 1]; 101 points for one fishery,
    51 x 51 for two. Precautionary: lower <= upper biomass on [0, 1] and maximum mortality
    on [0, 0.5], ``n`` (default 11) points per axis, the same rule for every fishery."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")
    if n is not None:
        n = check_int(n, "grid (points per axis)", 2)
    k = spec.n_harvested
    names = spec.harvested_names
    if strategy == "precautionary":
        n = n or 11
        check_fits(grid_bytes(n**3, 3), f"a precautionary grid of {n} points per axis")
        b, f = np.linspace(0, 1, n), np.linspace(0, 0.5, n)
        lo, hi, fm = (a.ravel() for a in np.meshgrid(b, b, f, indexing="ij"))
        keep = lo <= hi
        return ["lower", "upper", "fmax"], np.stack([lo[keep], hi[keep], fm[keep]], axis=1)
    n = n or (101 if k == 1 else 51)
    check_fits(grid_bytes(n**k, k), f"a grid of {' x '.join([str(n)] * k)} points")
    top = 0.5 if strategy == "cmort" else 1.0
    axis = np.linspace(0, top, n)
    points = np.stack([a.ravel() for a in np.meshgrid(*[axis] * k, indexing="ij")], axis=1)
    prefix = "M" if strategy == "cmort" else "E"
    return [f"{prefix}_{s}" for s in names], points


def _policies(strategy: str, points: np.ndarray, spec: ModelSpec, single: bool = False) -> Policy:
    """Policies for ``points`` (g, p) with parameters shaped (g, 1, k) to broadcast."""
    k = spec.n_harvested
    if strategy == "precautionary":
        lo, hi, fm = (np.repeat(points[:, i, None], k, axis=1)[:, None, :] for i in range(3))
        if single:
            return Precautionary(lo[0, 0], hi[0, 0], fm[0, 0], harvested=spec.harvested)
        return Precautionary(lo, hi, fm, harvested=spec.harvested)
    p = points[0] if single else points[:, None, :]
    if strategy == "cmort":
        return CMort(p)
    return CEsc(p, harvested=spec.harvested)


def tune(
    model: str | ModelSpec,
    strategy: str,
    *,
    grid: int | None = None,
    episodes: int = 100,
    seed: int = 0,
    n_jobs: int | None = None,
    chunk_episodes: int = 65_536,
    progress: Callable[[int], None] | None = None,
) -> TuningResult:
    """Score every grid point by the mean honest reward of ``episodes`` episodes.

    All grid points see the same episode seeds. Work is split into chunks of about
    ``chunk_episodes`` episodes (bounded memory) run on ``n_jobs`` threads (numpy releases
    the GIL); ``progress`` is called with the number of grid points finished.
    """
    spec = make_model(model)
    names, points = grid_points(spec, strategy, grid)
    episode_seeds(seed, 1)  # checks seed; the size is checked before anything large is made
    episodes = check_int(episodes, "number of episodes", 1)
    chunk_episodes = check_int(chunk_episodes, "chunk_episodes", 1)
    if n_jobs is not None:
        n_jobs = check_int(n_jobs, "n_jobs", 1)
    per_chunk = max(1, chunk_episodes // episodes)
    n_jobs = n_jobs or min(2, os.cpu_count() or 1)
    need = tune_bytes(spec, episodes, min(per_chunk, len(points)), min(n_jobs, len(points)), chunk_episodes)
    check_fits(need, f"{episodes} episodes per grid point")
    seeds = episode_seeds(seed, episodes)
    chunks = [points[i : i + per_chunk] for i in range(0, len(points), per_chunk)]

    def score(chunk: np.ndarray) -> pd.DataFrame:
        policy = _policies(strategy, chunk, spec)
        if episodes <= chunk_episodes:
            r = rollout(spec, policy, seeds, batch_shape=(len(chunk),))
            mean, sd = r.reward.mean(axis=1), r.reward.std(axis=1, ddof=1) if episodes > 1 else 0.0
            survival, harvest, length = r.survived.mean(axis=1), r.harvest.mean(axis=1), r.length.mean(axis=1)
        else:  # many episodes: stream them in blocks, combining means and squared deviations
            mean, sd, survival, harvest, length = _streamed(spec, policy, seeds, len(chunk), chunk_episodes)
        table = pd.DataFrame(chunk, columns=names)
        table["mean_reward"] = mean
        table["sd_reward"] = sd
        table["se_reward"] = table["sd_reward"] / np.sqrt(episodes)
        table["survival"] = survival
        table["mean_harvest"] = harvest
        table["mean_length"] = length
        if progress is not None:
            progress(len(chunk))
        return table

    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        tables = list(pool.map(score, chunks))
    seconds = time.perf_counter() - start
    return TuningResult(spec.key, strategy, pd.concat(tables, ignore_index=True), names, seconds, spec)


def _streamed(
    spec: ModelSpec, policy: Policy, seeds: list[int], points: int, block: int
) -> tuple[np.ndarray, ...]:
    """Mean and sd of the reward, survival, harvest and length over ``seeds`` in blocks of
    ``block`` episodes (Chan's pairwise update of the squared deviations)."""
    n, mean, m2 = 0, np.zeros(points), np.zeros(points)
    survived, harvest, length = np.zeros(points), np.zeros(points), np.zeros(points)
    for start in range(0, len(seeds), block):
        r = rollout(spec, policy, seeds[start : start + block], batch_shape=(points,))
        k = r.reward.shape[1]
        b_mean = r.reward.mean(axis=1)
        b_m2 = ((r.reward - b_mean[:, None]) ** 2).sum(axis=1)
        delta = b_mean - mean
        mean = mean + delta * k / (n + k)
        m2 = m2 + b_m2 + delta**2 * n * k / (n + k)
        n += k
        survived += r.survived.sum(axis=1)
        harvest += r.harvest.sum(axis=1)
        length += r.length.sum(axis=1)
    return mean, np.sqrt(m2 / (n - 1)), survived / n, harvest / n, length / n


def near_optimal(result: TuningResult, n_se: float = 1.0) -> pd.DataFrame:
    """The "ridge of optimality": grid points whose mean reward is within ``n_se``
    standard errors of the best (same random streams make the comparison fair)."""
    best = result.best_row
    tol = n_se * best["se_reward"]
    return result.table[result.table["mean_reward"] >= best["mean_reward"] - tol]
