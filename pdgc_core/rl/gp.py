"""Gaussian-process smoothing of a PPO policy (the paper's App. C): the PPO+GP strategy.

1. Run 100 PPO-managed episodes (held-out seed stream 2) and find each species' popular
   window: the narrowest interval holding at least 70 % of the values it takes.
2. Sample the PPO policy on three grids: G_X (51 values of X on [0, 1] times 5 of Y and 5
   of Z inside their windows), G_Y and G_Z likewise; Model 1 uses 101 values of X on [0, 1].
   Populations are in natural units.
3. Fit sklearn's ``GaussianProcessRegressor`` with kernel ``1.0 * RBF(10) + WhiteKernel(0.1)``
   to those actions, hyperparameters optimised by sklearn from that start (and, on the
   small Model 1 grid, from :data:`RESTARTS` random starts): one GP per harvested
   species, so that each mortality gets its own length scale and noise level.
4. ``GPPolicy`` predicts with one batched call per GP for all episodes and clips to [0, 1].

Saved without pickles: ``gp.json`` (kernel hyperparameters, windows, metadata) and
``gp.npz`` (grid points and PPO actions, read with ``allow_pickle=False``); loading refits
each GP with the stored hyperparameters and ``optimizer=None``, which rebuilds the same
regressor. ``scatter.csv`` holds the grid points with the PPO (and GP) actions for figures.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, WhiteKernel

from ..batch import episode_seeds
from ..files import atomic_write
from ..models import ModelSpec, make_model
from ..simulate import Policy, simulate
from .policy import read_metadata

__all__ = ["GP_FORMAT", "GPPolicy", "fit_gp", "grids", "popular_window", "study_kernel"]

GP_FORMAT = "pdgc-gp-1"
# Random restarts of the hyperparameter search on small grids. From the study's starting
# point alone (length scale 10, noise 0.1) L-BFGS stopped at a nearly flat fit on Model 1
# (log marginal likelihood 182 against 375 at the optimum that restarts find; the flat fit
# fished below the tipping point). On the 3 x 1275-point grids of Models 2-4 one search
# takes ~85 s on two cores and already reaches a short length scale (~0.17 on Model 3),
# so restarts are only spent where they are cheap.
RESTARTS = 3
RESTART_MAX_POINTS = 1000
COVERAGE = 0.7
WINDOW_STREAM = 2


def study_kernel() -> Kernel:
    """``1.0 * RBF(length_scale=10) + WhiteKernel(noise_level=0.1)`` (App. C)."""
    return ConstantKernel(1.0) * RBF(length_scale=10.0) + WhiteKernel(noise_level=0.1)


def popular_window(values: np.ndarray, coverage: float = COVERAGE) -> tuple[float, float]:
    """The narrowest interval ``[lo, hi]`` that holds at least ``coverage`` of ``values``."""
    v = np.sort(np.asarray(values, dtype=float).ravel())
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError("popular window needs finite values")
    m = max(1, math.ceil(coverage * v.size))
    widths = v[m - 1 :] - v[: v.size - m + 1]
    i = int(np.argmin(widths))
    return float(v[i]), float(v[i + m - 1])


def grids(spec: ModelSpec, windows: dict[str, tuple[float, float]], n_axis: int = 51, n_window: int = 5):
    """Grid points ``(n, n_species)`` and the name of the grid each belongs to."""
    if spec.n_species == 1:
        return np.linspace(0.0, 1.0, 101)[:, None], np.array(["G_X"] * 101)
    pts, names = [], []
    for s, name in enumerate(spec.species):
        axes = [
            np.linspace(0.0, 1.0, n_axis) if j == s else np.linspace(*windows[other], n_window)
            for j, other in enumerate(spec.species)
        ]
        mesh = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
        pts.append(mesh)
        names += [f"G_{name}"] * len(mesh)
    return np.concatenate(pts), np.array(names)


def _regressor(kernel: Kernel, seed: int, restarts: int | None) -> GaussianProcessRegressor:
    """``restarts=None``: keep the kernel as given (no optimisation)."""
    return GaussianProcessRegressor(
        kernel=kernel,
        optimizer=None if restarts is None else "fmin_l_bfgs_b",
        n_restarts_optimizer=restarts or 0,
        random_state=seed,
    )


class GPPolicy:
    """The PPO+GP policy: one Gaussian process per harvested species, actions clipped to [0, 1]."""

    label = "PPO+GP"

    def __init__(
        self,
        spec: ModelSpec,
        inputs: np.ndarray,
        targets: np.ndarray,
        thetas: list[np.ndarray],
        *,
        metadata: dict[str, Any] | None = None,
    ) -> None:
        self.spec = make_model(spec)
        self.inputs = np.asarray(inputs, dtype=float)
        self.targets = np.asarray(targets, dtype=float)
        k, n = self.spec.n_harvested, self.spec.n_species
        if self.inputs.ndim != 2 or self.inputs.shape[1] != n:
            raise ValueError(f"GP inputs must be (points, {n}); got {self.inputs.shape}")
        if self.targets.shape != (len(self.inputs), k) or len(thetas) != k:
            raise ValueError(f"GP targets must be (points, {k}) with {k} kernels")
        self.thetas = [np.asarray(t, dtype=float) for t in thetas]
        self.metadata = dict(metadata or {})
        self.regressors = []
        for j, theta in enumerate(self.thetas):
            try:
                kernel = study_kernel().clone_with_theta(theta)
            except ValueError as err:
                raise ValueError(
                    f"bad GP hyperparameters for M_{self.spec.harvested_names[j]}: {err}"
                ) from None
            gpr = _regressor(kernel, 0, restarts=None)
            self.regressors.append(gpr.fit(self.inputs, self.targets[:, j]))

    @classmethod
    def fit(
        cls,
        spec: ModelSpec,
        inputs: np.ndarray,
        targets: np.ndarray,
        *,
        seed: int = 0,
        restarts: int | None = None,
        **metadata: Any,
    ) -> GPPolicy:
        """Fit one GP per column of ``targets``: hyperparameters optimised from the study's
        kernel, plus ``restarts`` optimisations from random starts (seeded by ``seed``;
        default :data:`RESTARTS` for grids up to :data:`RESTART_MAX_POINTS` points, else 0)."""
        if restarts is None:
            restarts = RESTARTS if len(inputs) <= RESTART_MAX_POINTS else 0
        thetas = []
        with warnings.catch_warnings():
            # PPO actions are noise-free, so the noise level often settles at its lower bound
            warnings.simplefilter("ignore", ConvergenceWarning)
            for j in range(targets.shape[1]):
                gpr = _regressor(study_kernel(), seed, restarts).fit(inputs, targets[:, j])
                thetas.append(gpr.kernel_.theta)
        return cls(spec, inputs, targets, thetas, metadata={**metadata, "restarts": restarts})

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        pop = np.asarray(pop, dtype=float)
        if pop.shape[-1:] != (self.spec.n_species,):
            raise ValueError(f"populations have shape {pop.shape}; last axis must be {self.spec.n_species}")
        flat = pop.reshape(-1, pop.shape[-1])
        m = np.stack([gpr.predict(flat) for gpr in self.regressors], axis=-1)
        return np.clip(m, 0.0, 1.0).reshape(pop.shape[:-1] + (self.spec.n_harvested,))

    @property
    def kernels(self) -> list[str]:
        return [str(g.kernel_) for g in self.regressors]

    def save(self, folder: str | Path, scatter: pd.DataFrame | None = None, **metadata: Any) -> Path:
        """Write ``gp.npz``, ``scatter.csv`` (if given) and then ``gp.json`` into ``folder``."""
        folder = Path(folder)
        atomic_write(
            folder / "gp.npz",
            lambda p: np.savez(p.open("wb"), inputs=self.inputs, targets=self.targets),
        )
        if scatter is not None:
            atomic_write(folder / "scatter.csv", lambda p: scatter.to_csv(p, index=False))
        meta = {
            "format": GP_FORMAT,
            "label": self.label,
            "model": self.spec.key,
            "model_spec": self.spec.to_dict(),
            **self.metadata,
            **metadata,
            "thetas": [t.tolist() for t in self.thetas],
            "kernels": self.kernels,
        }
        self.metadata = {k: v for k, v in meta.items() if k not in ("thetas", "kernels", "format")}
        atomic_write(folder / "gp.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> GPPolicy:
        """Rebuild a saved GP policy (no pickles)."""
        folder = Path(folder)
        meta = read_metadata(folder, GP_FORMAT, "gp.json")
        path = folder / "gp.npz"
        if not path.is_file():
            raise FileNotFoundError(f"no saved GP policy in {folder}: gp.npz is missing")
        try:
            with np.load(path, allow_pickle=False) as data:
                inputs, targets = data["inputs"], data["targets"]
        except (OSError, KeyError, ValueError) as err:
            raise ValueError(f"cannot read {path}: {err}") from None
        model = dict(meta.get("model_spec") or {"model": meta["model"]})
        spec = make_model(model.pop("model"), model.pop("variant", None), **model)
        extra = {k: v for k, v in meta.items() if k not in ("thetas", "kernels", "format")}
        return cls(spec, inputs, targets, meta["thetas"], metadata=extra)


def fit_gp(
    model: str | ModelSpec,
    ppo_policy: Policy,
    seed: int = 0,
    n_episodes: int = 100,
    *,
    n_axis: int = 51,
    n_window: int = 5,
) -> tuple[GPPolicy, pd.DataFrame]:
    """Smooth ``ppo_policy`` as in App. C; returns the GP policy and the scatter table.

    ``n_axis`` x ``n_window`` x ``n_window`` are the sizes of each grid (the study's 51 x 5 x 5);
    smaller grids fit much faster (the cost grows with the cube of the number of points).
    """
    spec = make_model(model)
    seeds = episode_seeds(seed, n_episodes, stream=WINDOW_STREAM)
    traj = simulate(spec, ppo_policy, seeds=seeds, trajectories=True).trajectories
    assert traj is not None
    windows = {s: popular_window(traj[s].to_numpy()) for s in spec.species}
    points, names = grids(spec, windows, n_axis=n_axis, n_window=n_window)
    actions = np.asarray(ppo_policy(points), dtype=float)
    gp = GPPolicy.fit(
        spec,
        points,
        actions,
        seed=seed,
        windows=windows,
        window_seed=seed,
        window_episodes=n_episodes,
        window_stream=WINDOW_STREAM,
        coverage=COVERAGE,
        source=getattr(ppo_policy, "metadata", {}).get("command"),
    )
    scatter = pd.DataFrame(points, columns=list(spec.species))
    scatter.insert(0, "grid", names)
    smooth = gp(points)
    for j, name in enumerate(spec.harvested_names):
        scatter[f"M_{name}"] = actions[:, j]
        scatter[f"M_{name}_gp"] = smooth[:, j]
    return gp, scatter
