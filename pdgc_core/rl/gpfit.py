"""Fast marginal-likelihood search for the GP smoother's hyperparameters (App. C).

The kernel is sklearn's ``C * RBF(l) + White(s)`` (log-parameters ``theta = log(C, l, s)``,
the order of ``study_kernel().theta``), with sklearn's jitter ``1e-10`` on the diagonal.
The fitting points are the union of grids G_X, G_Y, G_Z, each a Cartesian product of
one axis of 51 values and two windows of 5. On a Cartesian product the RBF kernel is a
Kronecker product of one-axis kernels, so its eigenvalues and eigenvectors come from
51 x 51 and 5 x 5 eigendecompositions and the exact log marginal likelihood of one grid,
with its gradient, costs milliseconds instead of a dense 1275-point Cholesky factor.

The search maximises the sum of the grids' likelihoods (the likelihood of the
block-diagonal kernel that leaves out the covariances between grids), from the study's
start, a ladder of length scales and a few random starts; when two distinct optima come close (within
:data:`CHECK_MARGIN` nats per point), the exact likelihood of all points (one dense
Cholesky factor each) decides between them. The predictor is
then built on all points with those hyperparameters (``GPPolicy``), exactly as sklearn
would with ``optimizer=None``. Points without grid structure (or a small set such as
Model 1's 401 points) use the exact dense likelihood, as sklearn does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve, cholesky
from scipy.optimize import minimize
from scipy.spatial.distance import cdist
from threadpoolctl import threadpool_limits

__all__ = [
    "BOUNDS",
    "STUDY_THETA",
    "cartesian_axes",
    "dense_nll",
    "fit_theta",
    "kron_nll",
    "predictor_weights",
]

STUDY_THETA = np.log([1.0, 10.0, 0.1])  # 1.0 * RBF(10) + White(0.1)
BOUNDS = np.log([[1e-5, 1e5]] * 3)  # sklearn's default bounds for the three parameters
JITTER = 1e-10  # sklearn's ``alpha``
DENSE_MAX_POINTS = 1000  # exact dense search up to here
LADDER = (0.03, 0.1, 0.3, 1.0, 3.0)  # length scales to start from, besides the study's 10
CANDIDATES = 2  # best block-diagonal optima checked against the exact likelihood ...
CHECK_MARGIN = 0.05  # ... when within this many nats per point of the best
LOG2PI = np.log(2 * np.pi)


def cartesian_axes(points: np.ndarray) -> tuple[list[np.ndarray], np.ndarray] | None:
    """``(axes, order)`` such that ``points[order]`` is the product of ``axes`` in
    ``indexing="ij"`` order; None when the points are no Cartesian product."""
    axes = [np.unique(points[:, k]) for k in range(points.shape[1])]
    if int(np.prod([len(a) for a in axes])) != len(points):
        return None
    order = np.lexsort(points.T[::-1])
    mesh = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    return (axes, order) if np.array_equal(mesh, points[order]) else None


def _mode_product(tensor: np.ndarray, matrix: np.ndarray, k: int) -> np.ndarray:
    """``tensor`` with ``matrix`` applied along axis ``k``."""
    return np.moveaxis(np.tensordot(matrix, tensor, axes=([1], [k])), 0, k)


class _KronBlock:
    """One Cartesian grid: its axes' squared distances and the targets as a tensor."""

    def __init__(self, axes: Sequence[np.ndarray], y: np.ndarray) -> None:
        self.d2 = [(a[:, None] - a[None, :]) ** 2 for a in axes]
        self.shape = tuple(len(a) for a in axes)
        self.y = np.asarray(y, dtype=float).reshape(self.shape)

    def nll(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        a, ell, s = np.exp(theta)
        us, ws, mats = [], [], []
        for d2 in self.d2:
            r = np.exp(-0.5 * d2 / ell**2)
            w, u = np.linalg.eigh(r)
            us.append(u)
            ws.append(np.clip(w, 0.0, None))
            mats.append(u.T @ (r * d2 / ell**2) @ u)  # dR/dlog l in the eigenbasis
        lam = ws[0]
        for w in ws[1:]:
            lam = np.multiply.outer(lam, w)
        yt = self.y
        for k, u in enumerate(us):
            yt = _mode_product(yt, u.T, k)
        ev = a * lam + s + JITTER
        at = yt / ev  # alpha in the eigenbasis
        nll = 0.5 * float((yt * at).sum() + np.log(ev).sum() + ev.size * LOG2PI)
        # d nll = 0.5 tr(K^-1 dK) - 0.5 alpha' dK alpha, for each log-parameter
        g_a = 0.5 * float((a * lam / ev).sum() - (a * lam * at**2).sum())
        g_s = 0.5 * float((s / ev).sum() - (s * at**2).sum())
        g_l = 0.0
        for k, m in enumerate(mats):
            others = np.ones(1)
            for j, w in enumerate(ws):
                others = np.multiply.outer(others, np.diag(m) if j == k else w)
            trace = float((others.reshape(ev.shape) / ev).sum())
            scaled = at
            for j, w in enumerate(ws):
                if j != k:
                    shape = [1] * len(ws)
                    shape[j] = len(w)
                    scaled = scaled * w.reshape(shape)
            quad = float((_mode_product(scaled, m, k) * at).sum())
            g_l += 0.5 * a * (trace - quad)
        return nll, np.array([g_a, g_l, g_s])


def kron_nll(theta: np.ndarray, blocks: Sequence[_KronBlock]) -> tuple[float, np.ndarray]:
    """Negative log marginal likelihood of the block-diagonal kernel, and its gradient."""
    total, grad = 0.0, np.zeros(3)
    for b in blocks:
        f, g = b.nll(theta)
        total += f
        grad += g
    return total, grad


def dense_nll(
    theta: np.ndarray, d2: np.ndarray, y: np.ndarray, gradient: bool = True
) -> float | tuple[float, np.ndarray]:
    """Exact negative log marginal likelihood on all points (``d2``: squared distances)."""
    a, ell, s = np.exp(theta)
    r = np.exp(-0.5 * d2 / ell**2)
    k = a * r
    k[np.diag_indices_from(k)] += s + JITTER
    try:
        c = cho_factor(k, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return (np.inf, np.zeros(3)) if gradient else np.inf
    alpha = cho_solve(c, y, check_finite=False)
    nll = float(0.5 * y @ alpha + np.log(np.diag(c[0])).sum() + 0.5 * len(y) * LOG2PI)
    if not gradient:
        return nll
    w = np.outer(alpha, alpha) - cho_solve(c, np.eye(len(y)), check_finite=False)
    grad = -0.5 * np.array([(w * a * r).sum(), (w * a * r * d2 / ell**2).sum(), s * np.trace(w)])
    return nll, grad


def _starts(y: np.ndarray, restarts: int, seed: int) -> list[np.ndarray]:
    """The study's start, a ladder of length scales (amplitude the targets' mean square,
    noise a thousandth of it), then ``restarts`` log-uniform starts inside the bounds.
    The likelihood often has several optima (a flat fit against a wiggly one), so the
    ladder makes the search find the best of them whatever the random starts."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(51,)))
    amp = float(np.clip(np.mean(np.square(y)), 1e-4, 1e4))
    ladder = [np.log([amp, ell, max(1e-3 * amp, 1e-5)]) for ell in LADDER]
    return [STUDY_THETA, *ladder, *(rng.uniform(BOUNDS[:, 0], BOUNDS[:, 1]) for _ in range(restarts))]


def _search(fun, starts: list[np.ndarray], args: tuple) -> list[tuple[float, np.ndarray]]:
    found = []
    # Hundreds of small eigen/Cholesky factorisations: a threaded BLAS only adds overhead
    # here, and on a busy machine it made the search 6x slower (26 s against 4 s, Model 3).
    with threadpool_limits(limits=1, user_api="blas"):
        for t0 in starts:
            res = minimize(fun, t0, args=args, jac=True, method="L-BFGS-B", bounds=BOUNDS)
            if np.isfinite(res.fun):
                found.append((float(res.fun), np.asarray(res.x)))
    if not found:
        raise ValueError("GP hyperparameter search failed from every start")
    return sorted(found, key=lambda fx: fx[0])


def fit_theta(
    inputs: np.ndarray,
    y: np.ndarray,
    groups: np.ndarray | None = None,
    *,
    restarts: int = 3,
    seed: int = 0,
    dense_max: int = DENSE_MAX_POINTS,
) -> np.ndarray:
    """Log-hyperparameters ``log(C, l, s)`` maximising the marginal likelihood of ``y``.

    ``groups`` labels the points of each grid (e.g. ``G_X``); when every group is a
    Cartesian product and there are more than ``dense_max`` points, the search
    runs on the grids' Kronecker likelihood and the exact likelihood picks among its best
    optima; otherwise the exact likelihood is searched directly.
    """
    inputs = np.asarray(inputs, dtype=float)
    y = np.asarray(y, dtype=float)
    starts = _starts(y, restarts, seed)
    blocks = None
    if len(inputs) > dense_max:
        labels = np.zeros(len(inputs), dtype=int) if groups is None else np.asarray(groups)
        blocks = []
        for g in dict.fromkeys(labels.tolist()):
            idx = np.flatnonzero(labels == g)
            found_axes = cartesian_axes(inputs[idx])
            if found_axes is None:
                blocks = None
                break
            axes, order = found_axes
            blocks.append(_KronBlock(axes, y[idx][order]))
    if blocks is None:
        d2 = cdist(inputs, inputs, "sqeuclidean")
        return _search(dense_nll, starts, (d2, y))[0][1]
    found = _search(kron_nll, starts, (blocks,))
    # distinct candidates only, judged by the exact likelihood of all points
    best = found[0][0]
    picked: list[np.ndarray] = []
    for f, theta in found:
        near = f - best <= CHECK_MARGIN * len(y)
        if near and all(np.abs(theta - p).max() > 1e-3 for p in picked):
            picked.append(theta)
        if len(picked) == CANDIDATES:
            break
    if len(picked) == 1:
        return picked[0]
    d2 = cdist(inputs, inputs, "sqeuclidean")
    exact = [dense_nll(t, d2, y, gradient=False) for t in picked]
    return picked[int(np.argmin(exact))]


def predictor_weights(kernel: Any, inputs: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``alpha = (K + 1e-10 I)^-1 y`` by a Cholesky factor: the weights sklearn's
    ``GaussianProcessRegressor.fit`` computes (``normalize_y=False``), step by step."""
    k = kernel(inputs)
    k[np.diag_indices_from(k)] += JITTER
    # one BLAS thread: on a shared machine a threaded factor of this size ran slower, and
    # the weights then do not depend on the machine's thread count
    with threadpool_limits(limits=1, user_api="blas"):
        factor = cholesky(k, lower=True, check_finite=False)
        return cho_solve((factor, True), np.asarray(y, dtype=float), check_finite=False)
