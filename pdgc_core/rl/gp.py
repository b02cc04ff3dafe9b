"""Gaussian-process smoothing of a PPO policy (the paper's App. C): the PPO+GP strategy.

1. Run 100 PPO-managed episodes (held-out seed stream 2) and find each species' popular
   window: the narrowest interval holding at least 70 % of the values it takes.
2. Sample the PPO policy on three grids: G_X (51 values of X on [0, 1] times 5 of Y and 5
   of Z inside their windows), G_Y and G_Z likewise; Model 1 uses :data:`SINGLE_POINTS`
   values of X on [0, 1] (the study: 101). Populations are in natural units.
3. Fit a GP with kernel ``1.0 * RBF(10) + WhiteKernel(0.1)`` (sklearn's
   ``GaussianProcessRegressor``) to those actions, hyperparameters chosen by marginal
   likelihood from that start and :data:`RESTARTS` random starts (the search in
   :mod:`pdgc_core.rl.gpfit`, seconds instead of minutes): one GP per harvested species,
   so that each mortality gets its own length scale and noise level.
4. ``GPPolicy`` predicts with one batched call per GP for all episodes and clips to [0, 1].

Saved without pickles, all or nothing (:func:`pdgc_core.core.artifacts.write_folder`, with a
manifest of checksums): ``gp.json`` (kernel hyperparameters, windows, metadata) and
``gp.npz`` (read with ``allow_pickle=False``): the training inputs and PPO actions and what
prediction needs besides the kernel, the weights ``alpha = K^-1 y`` and the target
normalisation. Loading is a read, no refit: the predictive mean is
``y_std * k(x, inputs) @ alpha + y_mean``, the same arithmetic as sklearn's ``predict``.
Folders of the first format (``pdgc-gp-1``, without ``alpha``) are still read, by refitting
with the stored hyperparameters. ``scatter.csv`` holds the grid points with the PPO (and
GP) actions for figures.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.spatial.distance import cdist
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Kernel, WhiteKernel

from pdgc_core.core.artifacts import (
    MANIFEST,
    read_manifest,
    read_metadata,
    require,
    spec_from_metadata,
    write_folder,
)
from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import Policy, batch_mortalities, batch_populations, simulate
from pdgc_core.core.streams import Stream
from pdgc_core.rl.filenames import GP_ARRAYS, GP_META, GP_SCATTER
from pdgc_core.rl.gpfit import fit_theta, predictor_weights

__all__ = [
    "GP_FORMAT",
    "GP_FORMATS",
    "PREDICT_ROWS",
    "SINGLE_POINTS",
    "GPPolicy",
    "fit_gp",
    "grid_size",
    "grids",
    "popular_window",
    "study_kernel",
]

GP_FORMAT = "pdgc-gp-2"
GP_FORMATS = ("pdgc-gp-1", GP_FORMAT)  # -1: no alpha stored, loading refits
# Random restarts of the hyperparameter search. From the study's starting point alone
# (length scale 10, noise 0.1) L-BFGS stopped at a nearly flat fit on Model 1 (log marginal
# likelihood 182 against 375 at the optimum that restarts find; the flat fit fished below
# the tipping point). With the Kronecker search (gpfit) a start costs milliseconds on the
# 3 x 1275-point grids too, so every fit uses them.
RESTARTS = 3
COVERAGE = 0.7
# Model 1's grid: 401 values of X on [0, 1] instead of the study's 101 (``n_single=101``).
# Below its escapement the PPO policy is clipped at zero mortality, a kink that the RBF
# smooths over: fitted on 101 points the smoother fished where PPO does not (X from 0.46 to
# 0.53, mortality up to 0.01) and lost on average 0.033 of the shipped PPO agents' held-out
# reward (5 seeds, 1000 episodes of stream 2, episode seed 99: PPO 1.610, PPO+GP 1.576);
# fitted on 401 points it lost 0.017 (1.593), less on every seed, worst seed 1.538 -> 1.564.
# Same kernel, start and marginal-likelihood search; the dense fit takes about 30-60 s
# instead of a few.
SINGLE_POINTS = 401
WINDOW_STREAM = Stream.WINDOWS
# States per block of the policy's kernel product: a block of 256 x 3825 kernel values is 7.8
# MB, made once per policy and reused. Allocating the full (states x points) matrices afresh
# for every call, as sklearn's kernels do, spent more CPU in the kernel's page faults than in
# the arithmetic (Model 4's PPO+GP on 1000 episodes: 8.4 s system beside 29.6 s user).
PREDICT_ROWS = 256
# what fit_gp reports to its ``progress`` callback, one unit each
FIT_PHASES = ("PPO episodes for the windows", "PPO actions on the grids", "GP fit")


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


def grids(
    spec: ModelSpec,
    windows: dict[str, tuple[float, float]],
    n_axis: int = 51,
    n_window: int = 5,
    n_single: int = SINGLE_POINTS,
):
    """Grid points ``(n, n_species)`` and the name of the grid each belongs to; a
    one-species model gets ``n_single`` values of X on [0, 1]."""
    if spec.n_species == 1:
        return np.linspace(0.0, 1.0, n_single)[:, None], np.array(["G_X"] * n_single)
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


def grid_size(spec: ModelSpec, n_axis: int = 51, n_window: int = 5, n_single: int = SINGLE_POINTS) -> int:
    """Number of points of :func:`grids` for ``spec`` (windows do not change it)."""
    if spec.n_species == 1:
        return n_single
    return spec.n_species * n_axis * n_window ** (spec.n_species - 1)


def _regressor(kernel: Kernel, seed: int, restarts: int | None) -> GaussianProcessRegressor:
    """``restarts=None``: keep the kernel as given (no optimisation)."""
    return GaussianProcessRegressor(
        kernel=kernel,
        optimizer=None if restarts is None else "fmin_l_bfgs_b",
        n_restarts_optimizer=restarts or 0,
        random_state=seed,
    )


class GPPolicy:
    """The PPO+GP policy: one Gaussian process per harvested species, actions clipped to [0, 1].

    ``alphas`` (points, species) are the weights of the predictive mean, with ``y_mean`` and
    ``y_std`` the normalisation of the targets; without them they are computed once from
    ``thetas`` by sklearn (a fit with ``optimizer=None``), as a refit would.
    """

    label = "PPO+GP"

    def __init__(
        self,
        spec: ModelSpec,
        inputs: np.ndarray,
        targets: np.ndarray,
        thetas: list[np.ndarray],
        *,
        metadata: dict[str, Any] | None = None,
        alphas: np.ndarray | None = None,
        y_mean: np.ndarray | None = None,
        y_std: np.ndarray | None = None,
    ) -> None:
        self.spec = spec
        self.inputs = np.asarray(inputs, dtype=float)
        self.targets = np.asarray(targets, dtype=float)
        k, n = self.spec.n_harvested, self.spec.n_species
        if self.inputs.ndim != 2 or self.inputs.shape[1] != n:
            raise ValueError(f"GP inputs must be (points, {n}); got {self.inputs.shape}")
        if self.targets.shape != (len(self.inputs), k) or len(thetas) != k:
            raise ValueError(f"GP targets must be (points, {k}) with {k} kernels")
        self.thetas = [np.asarray(t, dtype=float) for t in thetas]
        self.metadata = dict(metadata or {})
        self.kernels_: list[Kernel] = []
        for j, theta in enumerate(self.thetas):
            try:
                self.kernels_.append(study_kernel().clone_with_theta(theta))
            except ValueError as err:
                raise ValueError(
                    f"bad GP hyperparameters for M_{self.spec.harvested_names[j]}: {err}"
                ) from None
        if alphas is None:
            fitted = [
                _regressor(kernel, 0, restarts=None).fit(self.inputs, self.targets[:, j])
                for j, kernel in enumerate(self.kernels_)
            ]
            alphas = np.stack([g.alpha_ for g in fitted], axis=1)
            y_mean = np.concatenate([g._y_train_mean for g in fitted])
            y_std = np.concatenate([g._y_train_std for g in fitted])
        self.alphas = np.asarray(alphas, dtype=float)
        self.y_mean = np.zeros(k) if y_mean is None else np.asarray(y_mean, dtype=float)
        self.y_std = np.ones(k) if y_std is None else np.asarray(y_std, dtype=float)
        self._buffer: np.ndarray | None = None  # the kernel block of __call__, made on first use
        self._scaled: list[np.ndarray] = []
        if self.alphas.shape != self.targets.shape or self.y_mean.shape != (k,) or self.y_std.shape != (k,):
            raise ValueError(f"GP weights must be (points, {k}) with {k} means and scales")

    @classmethod
    def fit(
        cls,
        spec: ModelSpec,
        inputs: np.ndarray,
        targets: np.ndarray,
        *,
        seed: int = 0,
        restarts: int | None = None,
        groups: np.ndarray | None = None,
        **metadata: Any,
    ) -> GPPolicy:
        """Fit one GP per column of ``targets``: hyperparameters that maximise the marginal
        likelihood from the study's kernel and ``restarts`` random starts (seeded by ``seed``;
        default :data:`RESTARTS`), found by :func:`pdgc_core.rl.gpfit.fit_theta`; ``groups``
        names the grid of each point (the fast search on the grids' Kronecker structure)."""
        if restarts is None:
            restarts = RESTARTS
        inputs = np.asarray(inputs, dtype=float)
        targets = np.asarray(targets, dtype=float)
        if targets.ndim != 2 or len(targets) != len(inputs):
            raise ValueError(f"GP targets must be (points, harvested); got {targets.shape}")
        thetas = [
            fit_theta(inputs, targets[:, j], groups, restarts=restarts, seed=seed)
            for j in range(targets.shape[1])
        ]
        # the predictor's weights as sklearn's fit computes them (one Cholesky factor each)
        alphas = np.stack(
            [
                predictor_weights(study_kernel().clone_with_theta(t), inputs, targets[:, j])
                for j, t in enumerate(thetas)
            ],
            axis=1,
        )
        meta = {**metadata, "restarts": restarts}
        return cls(spec, inputs, targets, thetas, metadata=meta, alphas=alphas)

    def __call__(self, pop: np.ndarray) -> np.ndarray:
        pop = batch_populations(self.spec, pop)
        flat = pop.reshape(-1, pop.shape[-1])
        means = np.empty((len(flat), len(self.kernels_)))
        for start in range(0, len(flat), PREDICT_ROWS):
            means[start : start + PREDICT_ROWS] = self._means(flat[start : start + PREDICT_ROWS])
        return batch_mortalities(self.spec, pop, means)

    def _means(self, x: np.ndarray) -> np.ndarray:
        """sklearn's predictive mean for at most :data:`PREDICT_ROWS` states, the same
        arithmetic (``c * exp(-0.5 * cdist(x / l, inputs / l)) @ alpha``, scaled back; the
        white-noise term is zero off the training set) in one reused buffer, so that no call
        allocates a kernel matrix afresh."""
        if self._buffer is None:
            self._buffer = np.empty((PREDICT_ROWS, len(self.inputs)))
            self._scaled = [self.inputs / k.k1.k2.length_scale for k in self.kernels_]
        block = self._buffer[: len(x)]
        out = np.empty((len(x), len(self.kernels_)))
        for j, kernel in enumerate(self.kernels_):
            cdist(x / kernel.k1.k2.length_scale, self._scaled[j], "sqeuclidean", out=block)
            np.multiply(block, -0.5, out=block)
            np.exp(block, out=block)
            np.multiply(kernel.k1.k1.constant_value, block, out=block)
            out[:, j] = self.y_std[j] * (block @ self.alphas[:, j]) + self.y_mean[j]
        return out

    @property
    def kernels(self) -> list[str]:
        return [str(kernel) for kernel in self.kernels_]

    def save(self, folder: str | Path, scatter: pd.DataFrame | None = None, **metadata: Any) -> Path:
        """Write ``gp.npz``, ``gp.json`` and ``scatter.csv`` (if given) into ``folder``, all or nothing."""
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
        buf = io.BytesIO()
        arrays = {"inputs": self.inputs, "targets": self.targets, "alphas": self.alphas}
        np.savez(buf, **arrays, y_mean=self.y_mean, y_std=self.y_std)
        files: dict[str, bytes | str] = {GP_ARRAYS: buf.getvalue(), GP_META: json.dumps(meta, indent=2)}
        if scatter is not None:
            files[GP_SCATTER] = scatter.to_csv(index=False)
        write_folder(folder, files)
        self.metadata = {k: v for k, v in meta.items() if k not in ("thetas", "kernels", "format")}
        return Path(folder)

    @classmethod
    def load(cls, folder: str | Path, spec: ModelSpec | None = None) -> GPPolicy:
        """Read a saved GP policy (no pickles; the first format is refitted); ``spec``, the
        model the caller holds, must be the recorded one (default: resolved from the file)."""
        folder = Path(folder)
        if not folder.is_dir() or not ((folder / GP_META).is_file() or (folder / MANIFEST).is_file()):
            raise FileNotFoundError(f"no saved GP policy in {folder}: {GP_META} is missing")
        paths = read_manifest(folder, [GP_META, GP_ARRAYS], optional=[GP_SCATTER])
        meta = read_metadata(folder, GP_FORMATS, GP_META, path=paths[GP_META])
        where = folder / GP_META
        require(meta, {"thetas": list}, where)
        spec = spec_from_metadata(meta, where, spec)
        k, n = spec.n_harvested, spec.n_species
        thetas = meta["thetas"]
        if len(thetas) != k or not all(
            isinstance(t, list) and len(t) == 3 and all(_number(v) for v in t) for t in thetas
        ):
            raise ValueError(
                f"{where}: field 'thetas' should hold {k} kernel(s) of 3 finite numbers "
                "(log amplitude, log length scale, log noise), one per harvested species"
            )
        new = meta["format"] == GP_FORMAT
        names = {"inputs": (None, n), "targets": (None, k)}
        if new:
            names.update(alphas=(None, k), y_mean=(k,), y_std=(k,))
        arrays = _read_arrays(paths[GP_ARRAYS], folder / GP_ARRAYS, names)
        points = len(arrays["inputs"])
        for name in ("targets", "alphas"):
            if name in arrays and len(arrays[name]) != points:
                rows = len(arrays[name])
                raise ValueError(f"{folder / GP_ARRAYS}: {name} has {rows} rows, inputs {points}")
        extra = {k: v for k, v in meta.items() if k not in ("thetas", "kernels", "format")}
        if not new:  # the first format: rebuild the weights by a fit with the stored hyperparameters
            return cls(spec, arrays["inputs"], arrays["targets"], thetas, metadata=extra)
        return cls(
            spec,
            arrays["inputs"],
            arrays["targets"],
            thetas,
            metadata=extra,
            alphas=arrays["alphas"],
            y_mean=arrays["y_mean"],
            y_std=arrays["y_std"],
        )


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _read_arrays(path: Path, shown: Path, shapes: dict[str, tuple[int | None, ...]]) -> dict[str, np.ndarray]:
    """Arrays ``shapes`` (None: any length) from an npz file; finite floats, nothing else read."""
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in shapes if name not in data.files]
            if missing:
                raise ValueError(f"{shown} has no array {missing[0]!r}")
            arrays = {name: data[name] for name in shapes}
    except (OSError, EOFError, KeyError, zipfile.BadZipFile) as err:
        raise ValueError(f"cannot read {shown}: {err}") from None
    except ValueError as err:
        if str(shown) in str(err):
            raise
        raise ValueError(f"cannot read {shown}: {err}") from None
    for name, shape in shapes.items():
        a = arrays[name]
        if a.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(a.shape, shape, strict=True)
        ):
            want = "(" + ", ".join("N" if d is None else str(d) for d in shape) + ")"
            raise ValueError(f"{shown}: array {name!r} has shape {a.shape}, expected {want}")
        if not np.issubdtype(a.dtype, np.floating) or not np.all(np.isfinite(a)):
            raise ValueError(f"{shown}: array {name!r} must hold finite floats")
    return arrays


def fit_gp(
    model: str | ModelSpec,
    ppo_policy: Policy,
    seed: int = 0,
    n_episodes: int = 100,
    *,
    n_axis: int = 51,
    n_window: int = 5,
    n_single: int = SINGLE_POINTS,
    progress: Callable[[int], object] | None = None,
) -> tuple[GPPolicy, pd.DataFrame]:
    """Smooth ``ppo_policy`` as in App. C; returns the GP policy and the scatter table.

    ``n_axis`` x ``n_window`` x ``n_window`` are the sizes of each grid (the study's 51 x 5 x 5);
    smaller grids fit much faster (the cost grows with the cube of the number of points).
    ``n_single`` is the grid of a one-species model (:data:`SINGLE_POINTS`; the study's 101).
    ``progress`` is called with 1 after each of :data:`FIT_PHASES`.
    """
    tick = progress or (lambda n: None)
    spec = make_model(model)
    trained = getattr(ppo_policy, "spec", None)
    if isinstance(trained, ModelSpec) and (trained.key, trained.variant) != (spec.key, spec.variant):
        raise ValueError(
            f"the policy was trained on {trained.name}, not {spec.name}; smooth it on {trained.name}"
        )
    seeds = episode_seeds(seed, n_episodes, stream=WINDOW_STREAM)
    traj = simulate(spec, ppo_policy, seeds=seeds, trajectories=True).trajectories
    assert traj is not None
    # under measurement error the policy acts on estimates: the windows are of what it saw
    seen = {s: f"{s}_obs" if spec.obs_noise > 0 else s for s in spec.species}
    windows = {s: popular_window(traj[seen[s]].to_numpy()) for s in spec.species}
    tick(1)
    points, names = grids(spec, windows, n_axis=n_axis, n_window=n_window, n_single=n_single)
    actions = np.asarray(ppo_policy(points), dtype=float)
    tick(1)
    gp = GPPolicy.fit(
        spec,
        points,
        actions,
        seed=seed,
        groups=names,
        windows=windows,
        window_seed=seed,
        window_episodes=n_episodes,
        window_stream=WINDOW_STREAM,
        coverage=COVERAGE,
        source=getattr(ppo_policy, "metadata", {}).get("command"),
    )
    tick(1)
    scatter = pd.DataFrame(points, columns=list(spec.species))
    scatter.insert(0, "grid", names)
    smooth = gp(points)
    for j, name in enumerate(spec.harvested_names):
        scatter[f"M_{name}"] = actions[:, j]
        scatter[f"M_{name}_gp"] = smooth[:, j]
    return gp, scatter
