"""The optimal policy of a fishery model by backward induction (stochastic dynamic programming).

The MDP is the one the evaluator scores: at most ``T = 200`` steps, undiscounted reward,
harvest first, then growth with noise, then the near-extinction check with its penalty
``-100/(t+1)``. Write ``s`` for the populations before harvest at step ``t`` and ``u <= s``
for the levels left after harvest (the post-decision state; the catch is ``s - u`` summed
over harvested species). The Bellman recursion, from ``V_T = 0`` backwards:

    W_t(u) = P_t(u) (-100/(t+1)) + E[ V_{t+1}(S') ; S' survives ],   S' = growth_t(u, xi)
    V_t(s) = max_{u <= s} [ sum(s - u) + W_t(u) ]

``P_t(u)`` (some checked species at or below 0.05 after growth) is exact: each species'
update is linear in its own Gaussian shock. The expectation over surviving shocks uses a
product Gauss-Hermite rule, or (``nodes = 0``, the default of Models 2-4) is done exactly:
between grid points the value is interpolated linearly, so on each grid cell the integrand
is linear in the shock and its Gaussian integral is a difference of normal CDFs and
densities. That is the limit of the node rule as the nodes grow. On a grid that holds both
``s`` and ``u``, the maximum is a running maximum of ``W_t(u) - sum(u)`` (2-D prefix
maximum when X and Y are harvested): no inner optimiser. ``growth_t`` is
:func:`pdgc_core.core.dynamics.growth_parts` with the parameters of step ``t`` (Model 4's
``r_X(t)`` exactly).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from pdgc_core.core.dynamics import flags_of, param_table
from pdgc_core.core.memory import check_fits, dp_bytes
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.optimal.estimate import estimate_seconds
from pdgc_core.optimal.impl_error import aim_operator, harvest_noisy_dense
from pdgc_core.optimal.kernels import (
    aim_table,
    backward_1d,
    backward_3d,
    backward_3d_fast,
    backward_3d_product,
    harvest_max_1d,
    harvest_max_3d,
    harvest_noisy_1d,
    harvest_noisy_3d,
    interp1,
    interp3,
    normal_table,
)

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_NODES",
    "IMPL_NODES",
    "MAX_THREADS",
    "METHODS",
    "Solution",
    "TooSlow",
    "default_nodes",
    "gauss_hermite",
    "make_axis",
    "make_grids",
    "solve",
]

MAX_THREADS = 2
# Gauss-Hermite nodes over the implementation error's normal when the process noise has the
# exact expectation (nodes = 0); otherwise as many as the process noise gets
IMPL_NODES = 16
# points per species axis: Model 1 one axis; Models 2-4 X, Y, Z
DEFAULT_GRID = {"model1": (801,), "three_species": (41, 41, 61)}
# Gauss-Hermite nodes per shock; 0: the exact Gaussian expectation of the interpolated value
# (Models 2-4: the node rule converges to it only slowly, see benchmarks/optimal_nodes.py)
DEFAULT_NODES = {"model1": 24, "three_species": 0}
# (upper end, visited window, scale floor) per species in natural units. Windows: the 0.1 %
# to 99.9 % quantiles of the states that episodes managed by a first, coarse DP policy visit,
# widened (Models 3-4: X, Y in 0.23-0.96, Z in 0.07-0.81); beyond the upper end values are
# held. The noise is multiplicative, so a species' spread after a year is proportional to
# its level: above the floor the spacing grows in proportion to the level (log-like). The
# last entry is the extra density near the threshold (none for Z: the log-like spacing
# already resolves it).
AXES = {
    "model1": ((1.4, (0.3, 1.1), 0.3, 5.0),),
    "three_species": (
        (1.3, (0.15, 1.0), 0.3, 5.0),
        (1.3, (0.15, 1.0), 0.3, 5.0),
        (1.8, (0.04, 0.95), 0.06, 0.0),
    ),
}


def default_nodes(spec: ModelSpec) -> int:
    """The :data:`DEFAULT_NODES` entry of ``spec`` (0: exact expectation)."""
    return DEFAULT_NODES[_key(spec)]


def gauss_hermite(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` nodes and weights (summing to 1) of the standard normal expectation."""
    if n < 1:
        raise ValueError(f"quadrature needs at least one node, got {n}")
    x, w = np.polynomial.hermite_e.hermegauss(n)
    return x, w / w.sum()


def make_axis(
    n: int,
    upper: float,
    window: tuple[float, float],
    threshold: float,
    floor: float = 0.0,
    near: float = 5.0,
) -> np.ndarray:
    """``n`` points on ``[0, upper]``, denser near ``threshold``, over ``window`` and at low levels.

    The density is 1, plus 3 over the window, plus ``near`` within [threshold - 0.04,
    threshold + 0.08], divided by ``max(v, floor) / floor`` above ``floor`` (``floor = 0``: no scaling),
    so that spacing grows with the level ``v`` there. ``threshold`` is a grid point.
    """
    if n < 8:
        raise ValueError(f"a grid axis needs at least 8 points, got {n}")
    fine = np.linspace(0.0, upper, 20_001)
    dens = np.ones_like(fine)
    dens[(fine >= window[0]) & (fine <= window[1])] += 3.0
    dens[(fine >= threshold - 0.04) & (fine <= threshold + 0.08)] += near
    if floor > 0:
        dens /= np.maximum(fine, floor) / floor
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(fine))])
    pts = np.interp(np.linspace(0.0, cdf[-1], n), cdf, fine)
    pts[np.argmin(np.abs(pts - threshold))] = threshold  # the threshold itself is a node
    return pts


def grid_sizes(spec: ModelSpec, sizes: Sequence[int] | None = None) -> tuple[int, ...]:
    """Points per species axis for ``spec``: ``sizes`` checked, else :data:`DEFAULT_GRID`'s."""
    sizes = tuple(int(n) for n in sizes) if sizes is not None else DEFAULT_GRID[_key(spec)]
    if len(sizes) != spec.n_species:
        raise ValueError(f"{spec.name} needs {spec.n_species} grid size(s), one a species; got {len(sizes)}")
    return sizes


def _key(spec: ModelSpec) -> str:
    return "model1" if spec.growth == "may" else "three_species"


def make_grids(spec: ModelSpec, sizes: Sequence[int] | None = None) -> list[np.ndarray]:
    """One axis per species for ``spec`` (:data:`DEFAULT_GRID` sizes unless given)."""
    axes = zip(grid_sizes(spec, sizes), AXES[_key(spec)], strict=True)
    return [make_axis(int(n), up, win, spec.threshold, fl, near) for n, (up, win, fl, near) in axes]


@dataclass
class Solution:
    """Post-decision values ``w[t]`` on the grids (what the policy maximises over) and ``V_0``."""

    spec: ModelSpec
    grids: list[np.ndarray]
    w: np.ndarray  # (T, *grid shape) float32
    v0: np.ndarray  # (*grid shape) float64: value before harvest at step 0
    nodes: int
    seconds: float
    impl_nodes: int = 0  # Gauss-Hermite nodes over the implementation error (0: none)

    def value(self, pop: np.ndarray) -> np.ndarray:
        """``V_0`` interpolated at start states ``pop`` (..., n_species)."""
        pop = np.asarray(pop, dtype=float)
        flat = pop.reshape(-1, pop.shape[-1])
        if len(self.grids) == 1:
            out = np.array([interp1(self.grids[0], self.v0, v) for v in flat[:, 0]])
        else:
            gx, gy, gz = self.grids
            out = np.array([interp3(gx, gy, gz, self.v0, *row) for row in flat])
        return out.reshape(pop.shape[:-1])

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(g.size for g in self.grids)

    @property
    def nbytes(self) -> int:
        return int(self.w.nbytes + self.v0.nbytes)


RULES = {"factorised": backward_3d, "product": backward_3d_product}
# how Models 2-4 take the exact expectation (nodes = 0): "fast" (backward_3d_fast: a table of
# the normal CDF, dense-block contraction) or "reference" (backward_3d: the straightforward
# computation, kept to check the fast one; values agree to FAST_TOLERANCE)
METHODS = ("fast", "reference")
# |V_fast - V_reference| / max |V| bound: the table's error (3e-13 on the CDF) and reordered
# sums give 1e-10 per step at most; 200 steps add up to 1e-8 (measured on Model 3's whole
# 41x41x61 solve: 3.4e-11 on V_0, max 76, and the same greedy decisions on 200 episodes)
FAST_TOLERANCE = 1e-8


def _check_spec(spec: ModelSpec) -> None:
    if spec.growth == "may" and spec.n_harvested != 1:
        raise ValueError("Model 1 has one harvested species")
    if spec.growth != "may" and spec.harvested not in ((0,), (0, 1)):
        raise ValueError(f"the DP handles harvests of X or of X and Y, not {spec.harvested_names}")


def solve(
    model: str | ModelSpec,
    grid: Sequence[int] | None = None,
    nodes: int | None = None,
    *,
    threads: int = MAX_THREADS,
    progress: Callable[[int], None] | None = None,
    rule: str = "factorised",
    method: str = "fast",
    impl_nodes: int | None = None,
    max_seconds: float | None = None,
    estimate: Callable[[float], None] | None = None,
) -> Solution:
    """Backward induction over ``spec.max_steps`` steps; see the module docstring.

    ``grid``: points per species axis; ``nodes``: Gauss-Hermite nodes per shock (0: the
    exact expectation of the interpolant; default :data:`DEFAULT_NODES`);
    ``threads``: numba threads (at most :data:`MAX_THREADS`); ``progress(1)`` after each step;
    ``rule``: how Models 2-4 sum the product rule, ``"factorised"`` (per-axis weights, one
    contraction) or ``"product"`` (every node triple; the slower reference, same values);
    ``method``: ``"fast"`` takes the exact expectation of Models 2-4 (``nodes = 0``) by
    :func:`~pdgc_core.optimal.kernels.backward_3d_fast` and their harvest step under
    implementation error by :func:`~pdgc_core.optimal.impl_error.harvest_noisy_dense`;
    ``"reference"`` by the straightforward kernels (``backward_3d``, ``harvest_noisy_3d``);
    they agree to :data:`FAST_TOLERANCE` relative to the largest value; ``impl_nodes``: Gauss-Hermite
    nodes over the implementation error when ``spec.impl_noise > 0`` (default: ``nodes``,
    or :data:`IMPL_NODES` with the exact expectation). The implementation error changes
    only the maximisation: ``V_t(s) = max_a E_e[s M' + W_t(s (1 - M'))]`` with the
    realised mortality ``M' = realised_mortality(1 - a / s, s_i, e)``. ``spec.obs_noise``
    is ignored (the certainty-equivalent policy applies this solution to the estimate).
    Before any step, the CPU seconds the solve should take are estimated
    (:func:`~pdgc_core.optimal.estimate.estimate_seconds`) and passed to ``estimate``; past
    ``max_seconds`` the solve is refused with :class:`TooSlow`.
    """
    if rule not in RULES:
        raise ValueError(f"rule must be one of {', '.join(RULES)}, got {rule!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    spec = make_model(model)
    _check_spec(spec)
    nodes = default_nodes(spec) if nodes is None else int(nodes)
    if nodes < 0:
        raise ValueError(f"nodes must be 0 (exact expectation) or positive, got {nodes}")
    n_steps = spec.max_steps
    sizes = grid_sizes(spec, grid)
    # refuse before allocating: the values of every step, and the nodes' companion matrix
    check_fits(
        dp_bytes(sizes, n_steps, nodes), f"the DP on a {grid_text(sizes)} grid, {quadrature_text(nodes)},"
    )
    xi, wq = gauss_hermite(nodes) if nodes else (np.empty(0), np.empty(0))
    grids = make_grids(spec, sizes)
    s_i = float(spec.impl_noise)
    impl_nodes = 0 if s_i == 0.0 else (impl_nodes or nodes or IMPL_NODES)
    if impl_nodes < 0:
        raise ValueError(f"impl_nodes must be positive, got {impl_nodes}")
    _check_time(spec, sizes, grids, (xi, wq), impl_nodes, max_seconds, estimate)
    aims = [_aim_table(g, s_i, impl_nodes) for g in grids[:2]] if impl_nodes else []
    fast = method == "fast"
    plan = _Plan(
        spec=spec,
        grids=grids,
        nodes=(xi, wq),
        aims=aims,
        operators=[aim_operator(*a) for a in aims] if fast and aims and len(grids) == 3 else [],
        exact_fast=fast and nodes == 0 and len(grids) == 3,
        rule=RULES[rule],
    )
    w_all, v, seconds = plan.run(threads, progress)
    return Solution(spec, grids, w_all, v, nodes, seconds, impl_nodes)


@dataclass
class _Plan:
    """What every backward step of one solve uses: grids, nodes, the harvest step's tables."""

    spec: ModelSpec
    grids: list[np.ndarray]
    nodes: tuple[np.ndarray, np.ndarray]
    aims: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    operators: list[Any]
    exact_fast: bool
    rule: Callable[..., None]

    def __post_init__(self) -> None:
        n = self.spec.n_species
        self.flags = flags_of(self.spec)
        self.checked = np.array([i in self.spec.checked for i in range(n)] + [False] * (3 - n))
        self.tab = normal_table()

    def run(
        self, threads: int, progress: Callable[[int], None] | None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Every step from the last: ``W_t`` for all ``t`` (float32), ``V_0`` and the seconds."""
        shape = tuple(g.size for g in self.grids)
        n_steps = self.spec.max_steps
        old = numba.get_num_threads()
        numba.set_num_threads(max(1, min(int(threads), MAX_THREADS, numba.config.NUMBA_NUM_THREADS)))
        t0 = time.perf_counter()
        try:
            w_all = np.empty((n_steps, *shape), dtype=np.float32)
            v = np.zeros(shape)
            w = np.empty(shape)
            for t in range(n_steps - 1, -1, -1):
                self.step(t, v, w)
                w_all[t] = w
                if progress is not None:
                    progress(1)
        finally:
            numba.set_num_threads(old)
        seconds = time.perf_counter() - t0
        if not np.all(np.isfinite(v)):
            raise RuntimeError("the dynamic programme produced non-finite values")
        return w_all, v, seconds

    def step(self, t: int, v: np.ndarray, w: np.ndarray) -> None:
        """``w = W_t`` from ``v = V_{t+1}``, then ``v = V_t`` from ``w`` (in place)."""
        spec, (xi, wq) = self.spec, self.nodes
        prm = param_table(spec, t)[0]
        pen = -spec.penalty / (t + 1.0)
        thr = float(spec.threshold)
        if len(self.grids) == 1:
            backward_1d(self.grids[0], v, prm, self.flags, float(t), thr, pen, xi, wq, w)
            if self.aims:
                harvest_noisy_1d(self.grids[0], w, *self.aims[0], v)
            else:
                harvest_max_1d(self.grids[0], w, v)
            return
        gx, gy, gz = self.grids
        if self.exact_fast:
            backward_3d_fast(gx, gy, gz, v, prm, self.flags, float(t), thr, self.checked, pen, self.tab, w)
        else:
            self.rule(gx, gy, gz, v, prm, self.flags, float(t), thr, self.checked, pen, xi, wq, w)
        two = spec.n_harvested == 2
        if self.operators:
            harvest_noisy_dense(w, two, *self.operators, v)
        elif self.aims:
            harvest_noisy_3d(w, two, *self.aims[0], *self.aims[1], v)
        else:
            harvest_max_3d(gx, gy, w, two, v)


def _check_time(
    spec: ModelSpec,
    sizes: Sequence[int],
    grids: list[np.ndarray],
    rule: tuple[np.ndarray, np.ndarray],
    impl_nodes: int,
    max_seconds: float | None,
    estimate: Callable[[float], None] | None,
) -> None:
    """Estimate the solve's CPU time (``rule``: its nodes and weights), say it, refuse past the bound."""
    xi, wq = rule
    nodes = xi.size
    cpu = estimate_seconds(spec, grids, xi, wq, impl_nodes)
    if estimate is not None:
        estimate(cpu)
    if max_seconds is not None and cpu > max_seconds:
        raise TooSlow(
            f"the DP on a {grid_text(sizes)} grid, {quadrature_text(nodes)}, would take about "
            f"{_duration(cpu)} of CPU time, more than the {_duration(max_seconds)} allowed"
        )


class TooSlow(ValueError):
    """A solve whose estimated time exceeds the bound it was given."""


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _aim_table(grid: np.ndarray, s_i: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~pdgc_core.optimal.kernels.aim_table` of one axis: grid indices and weights
    of the realised level, and the expected catch, for every (state, aim below it)."""
    e, we = gauss_hermite(n)
    size = grid.size
    idx = np.zeros((size, size, 2 * n), dtype=np.int64)
    wt = np.zeros((size, size, 2 * n))
    catch = np.zeros((size, size))
    aim_table(grid, s_i, e, we, idx, wt, catch)
    return idx, wt, catch


def quadrature_text(nodes: int) -> str:
    """``"exact expectation"`` for 0 nodes, else ``"Q Gauss-Hermite nodes"``."""
    return "exact expectation" if nodes == 0 else f"{nodes} Gauss-Hermite nodes"


def grid_text(sizes: Sequence[int]) -> str:
    return "x".join(str(int(n)) for n in sizes)


def memory_mb(shape: Sequence[int], n_steps: int) -> float:
    """Memory of the stored post-decision values (float32) in MB."""
    return 4.0 * n_steps * math.prod(shape) / 1e6
