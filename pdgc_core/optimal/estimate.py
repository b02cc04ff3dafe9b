"""How long a solve will take, before it starts: sampled work per state times measured rates.

The backward step's cost is the number of terms of its contraction, ``m_x m_y m_z`` grid
points per state (Model 1: ``m``), where ``m`` is how many points of an axis one shock
reaches: it depends on the grid, the noise and the rule. :func:`estimate_seconds` draws
states, asks the kernels' own weight functions for their ``m``, and multiplies the mean by
the number of states, steps and :data:`SECONDS_PER_TERM`. The harvest step under
implementation error is counted by its matrix products. The rates are CPU seconds measured
on the 2-core development machine (default grids, load about 2); an estimate is meant to
tell seconds from hours, within a factor of about 3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from pdgc_core.core.dynamics import flags_of, growth_parts, param_table
from pdgc_core.core.models import ModelSpec
from pdgc_core.optimal.impl_error import PAD
from pdgc_core.optimal.kernels import axis_weights, exact_axis_block, normal_table

__all__ = ["SECONDS_PER_TERM", "estimate_seconds", "mean_terms"]

# CPU seconds per term of the backward contraction (Model 3, 41x41x61, exact expectation:
# 41-62 CPU-s a solve, 200 steps of 102,541 states of about 1,800 terms each)
SECONDS_PER_TERM = 1.5e-9
# CPU seconds per multiply-add of the harvest step's matrix products under implementation
# error, and per state and aim pair of its block maximum (Model 3, 41x41x61, 16 nodes)
SECONDS_PER_FLOP = 1.5e-10
SECONDS_PER_PAIR = 1.5e-9
SAMPLES = 512


@numba.njit(cache=True)
def _terms(grids, states, prm, flags, t, threshold, checked, nodes, weights, tab):
    total = 0.0
    n_axes = len(grids)
    for s in range(states.shape[0]):
        pop = np.zeros(3)
        for a in range(n_axes):
            pop[a] = grids[a][states[s, a]]
        parts = growth_parts(pop[0], pop[1], pop[2], prm, flags, t)
        work = 1.0
        for a in range(n_axes):
            g = grids[a]
            idx = np.empty(max(2 * nodes.shape[0], g.shape[0] + 1), dtype=np.int64)
            wt = np.empty(idx.shape[0])
            if nodes.shape[0] == 0:
                _, m, _ = exact_axis_block(g, parts[a], parts[3 + a], checked[a], threshold, tab, wt)
            else:
                m, _ = axis_weights(g, parts[a], parts[3 + a], nodes, weights, checked[a], threshold, idx, wt)
            work *= max(m, 1)
        total += work
    return total / states.shape[0]


def mean_terms(spec: ModelSpec, grids: Sequence[np.ndarray], nodes: np.ndarray, weights: np.ndarray) -> float:
    """Mean terms of the backward contraction per state, over :data:`SAMPLES` random states
    at the middle step (a fixed seed: the estimate is the same every time)."""
    rng = np.random.default_rng(0)
    states = np.stack([rng.integers(0, g.size, SAMPLES) for g in grids], axis=1).astype(np.int64)
    checked = np.array([i in spec.checked for i in range(spec.n_species)] + [False] * (3 - spec.n_species))
    t = spec.max_steps // 2
    prm = param_table(spec, t)[0]
    typed = numba.typed.List([np.ascontiguousarray(g, dtype=np.float64) for g in grids])
    return float(
        _terms(
            typed,
            states,
            prm,
            flags_of(spec),
            float(t),
            float(spec.threshold),
            checked,
            nodes,
            weights,
            normal_table(),
        )
    )


def estimate_seconds(
    spec: ModelSpec, grids: Sequence[np.ndarray], nodes: np.ndarray, weights: np.ndarray, impl_nodes: int
) -> float:
    """CPU seconds a solve of ``spec`` on ``grids`` is expected to take (see the module)."""
    states = math.prod(g.size for g in grids)
    per_step = states * mean_terms(spec, grids, nodes, weights) * SECONDS_PER_TERM
    if impl_nodes and len(grids) == 3:
        nx, ny, nz = (g.size for g in grids)
        px, py = nx * (nx + 1) // 2, ny * (ny + 1) // 2
        pad = -(-ny // PAD) * PAD
        flops = px * (-(-nx // PAD) * PAD) * ny * nz
        if spec.n_harvested == 2:
            flops += nz * px * pad * py
        per_step += flops * SECONDS_PER_FLOP + nz * px * py * SECONDS_PER_PAIR
    elif impl_nodes:
        n = grids[0].size
        per_step += n * n * 2 * impl_nodes * SECONDS_PER_TERM
    return per_step * spec.max_steps
