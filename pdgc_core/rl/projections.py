"""Policies on the paper's projection grids (App. C): what the PPO+GP figures show."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pdgc_core.core.models import ModelSpec
from pdgc_core.core.simulate import Policy, simulate

__all__ = ["policy_on_grid", "policy_projections", "projection_grid"]


def projection_grid(spec: ModelSpec, windows: Mapping[str, tuple[float, float]]) -> pd.DataFrame:
    """States along the paper's axes (the GP's grids G_X, G_Y, G_Z of App. C): one species
    on 51 points of [0, 1], the other two on 5 points of their popular window; column
    ``axis`` names the species that varies."""
    from pdgc_core.rl.gp import grids

    points, names = grids(spec, dict(windows))
    frame = pd.DataFrame(points, columns=list(spec.species))
    frame.insert(0, "axis", [str(n).removeprefix("G_") for n in names])
    return frame


def policy_on_grid(spec: ModelSpec, policy: Policy, grid: pd.DataFrame) -> pd.DataFrame:
    """``grid`` with the policy's mortalities M_X (, M_Y) added."""
    pop = grid[list(spec.species)].to_numpy(dtype=float)
    m = np.asarray(policy(pop), dtype=float).reshape(len(grid), spec.n_harvested)
    out = grid.copy()
    for j, name in enumerate(spec.harvested_names):
        out[f"M_{name}"] = np.clip(m[:, j], 0.0, 1.0)
    return out


def policy_projections(
    spec: ModelSpec, policy: Policy, reference: Policy, n_episodes: int, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, tuple[float, float]]]:
    """``policy`` and ``reference`` on the paper's projection grids, the popular windows
    taken from ``n_episodes`` episodes managed by ``policy``."""
    from pdgc_core.rl.gp import popular_window

    traj = simulate(spec, policy, n_episodes, seed, trajectories=True).trajectories
    assert traj is not None
    windows = {s: popular_window(traj[s].to_numpy()) for s in spec.species}
    grid = projection_grid(spec, windows)
    return policy_on_grid(spec, policy, grid), policy_on_grid(spec, reference, grid), windows
