"""Zero-noise, unharvested fixed points of Model 1 as a function of beta*H."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pdgc_core.core.models import MAY_PARAMS

__all__ = ["model1_fixed_points"]


def model1_fixed_points(
    beta_h: np.ndarray | None = None,
    *,
    r: float = MAY_PARAMS["r"],
    K: float = MAY_PARAMS["K"],
    c: float = MAY_PARAMS["c"],
) -> pd.DataFrame:
    """Positive fixed points X* of X <- X + g(X) for each ``beta_h``, with stability.

    Non-zero fixed points solve r (1 - X/K)(c^2 + X^2) = beta X, a cubic. A fixed point
    of the map is stable when |1 + g'(X*)| < 1. Rows: ``beta_h``, ``X``, ``stable``,
    ``branch`` ("upper", "middle", "lower" when three coexist; else "upper"/"lower").
    """
    beta_h = np.linspace(0.0, 0.4, 401) if beta_h is None else np.atleast_1d(beta_h)
    rows = []
    for b in beta_h:
        roots = np.roots([-r / K, r, -(r * c**2 / K + b), r * c**2])
        xs = np.sort(roots[(np.abs(roots.imag) < 1e-9) & (roots.real > 0)].real)
        for j, x in enumerate(xs):
            slope = r * (1 - 2 * x / K) - b * 2 * x * c**2 / (c**2 + x**2) ** 2
            stable = abs(1 + slope) < 1
            if len(xs) == 3:
                branch = ("lower", "middle", "upper")[j]
            else:
                branch = "upper" if x > K / 3 else "lower"  # the cubic's inflection
            rows.append({"beta_h": float(b), "X": float(x), "stable": bool(stable), "branch": branch})
    return pd.DataFrame(rows)
