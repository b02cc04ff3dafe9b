"""The optimal policy of each model by stochastic dynamic programming (see :mod:`.solve`)."""

from __future__ import annotations

from .policy import OptimalPolicy, load_optimal
from .solve import DEFAULT_GRID, DEFAULT_NODES, Solution, gauss_hermite, make_grids, solve

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_NODES",
    "OptimalPolicy",
    "Solution",
    "gauss_hermite",
    "load_optimal",
    "make_grids",
    "solve",
]
