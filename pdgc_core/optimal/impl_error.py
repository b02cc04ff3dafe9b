"""The harvest step of Models 2-4 under implementation error, as dense linear operators.

Aiming at level ``g_a`` from ``g_i`` leaves a random realised level; the expectation of the
post-decision value ``W`` over it is linear in ``W``: one row of grid weights for every pair
``(i, a <= i)`` of an axis (the row of ``a = i`` is the unit vector: no harvest, no error).
Stacked, an axis's rows form a matrix ``A`` of shape ``(pairs, n)``. The X and Y errors are
independent, so the expectation over both is ``A_X W_k A_Y^T`` for each Z level ``k``: two
matrix products (BLAS) in place of a sum over every pair of nodes, the Y expectation reused
for every X aim. The best aim of state ``(i, j)`` is then the maximum over the block of
pairs of ``i`` and of ``j``.

The values are those of :func:`pdgc_core.optimal.kernels.harvest_noisy_3d` (the reference,
kept to check this one: the same sums in another order, equal to rounding,
``tests/test_optimal.py``), at a fraction of its cost on the default grid
(``benchmarks/optimal_speed.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from threadpoolctl import threadpool_limits

__all__ = ["AimOperator", "aim_operator", "harvest_noisy_dense"]

# Z levels per batch of products: bounds the temporary (levels x pairs_X x pairs_Y) array
Z_BATCH = 8
# BLAS is several times faster on inner dimensions that are multiples of 16 than on 41:
# the operators are padded with zero columns to the next multiple
PAD = 16


@dataclass(frozen=True)
class AimOperator:
    """One axis: ``matrix[p]`` the expectation weights of pair ``p = (i, a)`` over the grid
    (zero-padded to a multiple of :data:`PAD` columns), ``catch[p]`` its expected catch,
    ``starts[i]`` its first pair of state ``i`` (pairs ``i``-major, ``a`` ascending)."""

    matrix: np.ndarray  # (pairs, padded n)
    catch: np.ndarray  # (pairs,)
    starts: np.ndarray  # (n,) int64

    @property
    def size(self) -> int:
        return int(self.starts.size)


def aim_operator(idx: np.ndarray, wt: np.ndarray, catch: np.ndarray) -> AimOperator:
    """The operator of an axis from its aim table (indices, weights and expected catch for
    every state ``i`` and aim ``a < i``: :func:`pdgc_core.optimal.solve._aim_table`)."""
    n = catch.shape[0]
    ii, aa = np.tril_indices(n)  # i-major, a ascending: a = i closes each state's block
    matrix = np.zeros((ii.size, -(-n // PAD) * PAD))
    rows = np.repeat(np.arange(ii.size), idx.shape[2])
    np.add.at(matrix, (rows, idx[ii, aa].reshape(-1)), wt[ii, aa].reshape(-1))
    same = ii == aa
    matrix[same] = 0.0
    matrix[np.flatnonzero(same), ii[same]] = 1.0
    starts = ((np.arange(n) * (np.arange(n) + 1)) // 2).astype(np.int64)
    return AimOperator(matrix, np.where(same, 0.0, catch[ii, aa]), starts)


def harvest_noisy_dense(
    w: np.ndarray, two: bool, ax: AimOperator, ay: AimOperator, v_out: np.ndarray
) -> None:
    """``v_out[i, j, k] = max E[catch + W]`` over aims ``a <= i`` (and ``b <= j`` when
    ``two``, else ``b = j``) under the X and Y errors; ``w`` the post-decision values.

    The products run on one BLAS thread (measured here: two BLAS threads beside numba's
    were 2-3 times slower than one); the block maxima use numba's threads."""
    nx, ny, nz = w.shape
    with threadpool_limits(limits=1, user_api="blas"):
        wp = np.zeros((ax.matrix.shape[1], ny * nz))
        wp[:nx] = w.reshape(nx, ny * nz)
        u = (ax.matrix @ wp).reshape(-1, ny, nz)  # E over X's error: (pairs_X, ny, nz)
        u += ax.catch[:, None, None]
        if not two:
            _block_max_x(u, ax.starts, v_out)
            return
        ut = np.zeros((nz, u.shape[0], ay.matrix.shape[1]))
        ut[:, :, :ny] = u.transpose(2, 0, 1)
        ayt = np.ascontiguousarray(ay.matrix.T)
        for k0 in range(0, nz, Z_BATCH):
            e = ut[k0 : k0 + Z_BATCH] @ ayt  # (batch, pairs_X, pairs_Y)
            _block_max_xy(e, ay.catch, ax.starts, ay.starts, k0, v_out)


@numba.njit(cache=True, parallel=True)
def _block_max_x(u, sx, v_out):
    nx, ny, nz = v_out.shape
    for i in numba.prange(nx):
        for j in range(ny):
            for k in range(nz):
                best = -np.inf
                for p in range(sx[i], sx[i] + i + 1):
                    best = max(best, u[p, j, k])
                v_out[i, j, k] = best


@numba.njit(cache=True, parallel=True)
def _block_max_xy(e, catch_y, sx, sy, k0, v_out):
    nx, ny = v_out.shape[0], v_out.shape[1]
    for c in numba.prange(e.shape[0] * nx):
        b, i = c // nx, c % nx
        for j in range(ny):
            best = -np.inf
            for pa in range(sx[i], sx[i] + i + 1):
                for pb in range(sy[j], sy[j] + j + 1):
                    best = max(best, e[b, pa, pb] + catch_y[pb])
            v_out[i, j, k0 + b] = best
