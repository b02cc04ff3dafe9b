"""The optimal policy of each model by stochastic dynamic programming (see :mod:`.solve`).

May import: ``utils/``, ``core/``, ``strategies/``. Nothing of the study, publishing or
the command line.
"""

from __future__ import annotations

from pdgc_core.optimal.policy import OptimalPolicy, load_optimal
from pdgc_core.optimal.solve import DEFAULT_GRID, DEFAULT_NODES, Solution, gauss_hermite, make_grids, solve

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
