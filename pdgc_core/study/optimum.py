"""What notebook 7 shows: cached solves, the gap table, and the optimal policy's shape."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import is_time_aware, simulate
from pdgc_core.optimal.policy import META, OptimalPolicy
from pdgc_core.optimal.solve import default_nodes, make_grids, solve
from pdgc_core.optimal.validate import start_value
from pdgc_core.strategies.evaluate import Evaluation

__all__ = [
    "escapement",
    "gap_by_year",
    "gap_table",
    "profile_grid",
    "shape_vs_time",
    "shape_vs_z",
    "solve_cached",
]


def profile_grid(profile: Any, model: str) -> tuple[tuple[int, ...] | None, int | None]:
    """The DP grid and quadrature nodes a profile solves ``model`` with (None: the defaults)."""
    opt = profile.optimal
    if model == "model1":
        return ((opt.grid1,) if opt.grid1 else None), None
    return opt.grid3, opt.nodes3


def solve_cached(
    model: str | ModelSpec,
    grid: Sequence[int] | None,
    nodes: int | None,
    runs: str | os.PathLike[str] | None = None,
) -> OptimalPolicy:
    """The DP policy of ``model`` at ``grid``/``nodes``: loaded from ``runs/optimal/<model>``
    when a solve with the same grid and nodes is there, else solved and saved there."""
    spec = make_model(model)
    folder = Path(runs) / "optimal" / spec.key if runs is not None else None
    if folder is not None and (folder / META).is_file():
        meta = json.loads((folder / META).read_text())
        # compare with the defaults resolved, so a solve cached under older defaults is redone
        want_grid = [g.size for g in make_grids(spec, grid)]
        want_nodes = default_nodes(spec) if nodes is None else nodes
        same_model = isinstance(meta.get("model_spec"), dict) and spec.describes(meta["model_spec"])
        if same_model and meta.get("grid") == want_grid and meta.get("nodes") == want_nodes:
            return OptimalPolicy.load(folder, spec)
    policy = OptimalPolicy(solve(spec, grid, nodes))
    if folder is not None:
        policy.save(folder, dp_value=start_value(policy.solution))
    return policy


def gap_table(evaluations: Mapping[str, Evaluation], dp_values: Mapping[str, float]) -> pd.DataFrame:
    """One row per (model, strategy): honest mean reward with its interval, harvest, penalty,
    length, survival, and
    the reward as a fraction of the optimal policy's simulated mean on the same episodes;
    ``dp_value`` is the DP's own expectation (the optimal row only)."""
    rows = []
    for key, ev in evaluations.items():
        s = ev.summary.set_index("policy")
        opt = s.loc[OptimalPolicy.label, "mean_reward"]
        for label, r in s.iterrows():
            rows.append(
                {
                    "model": key,
                    "Model": make_model(key).name,
                    "policy": label,
                    "mean_reward": r["mean_reward"],
                    "ci_low": r["ci_low"],
                    "ci_high": r["ci_high"],
                    "mean_harvest": r["mean_harvest"],
                    "mean_penalty": r["mean_penalty"],
                    "mean_length": r["mean_length"],
                    "survival": r["survival"],
                    "fraction_of_optimum": r["mean_reward"] / opt,
                    "fraction_low": r["ci_low"] / opt,
                    "fraction_high": r["ci_high"] / opt,
                    "dp_value": dp_values[key] if label == OptimalPolicy.label else np.nan,
                    "episodes": int(r["episodes"]),
                }
            )
    return pd.DataFrame(rows)


def escapement(policy: object, pop: np.ndarray, t: np.ndarray | int | None = None) -> np.ndarray:
    """Levels left after the policy's harvest, one per harvested species ``(..., k)``; ``t`` is
    passed to a time-aware policy only (:func:`~pdgc_core.core.simulate.is_time_aware`)."""
    spec = policy.spec  # type: ignore[attr-defined]
    m = policy(pop, t) if t is not None and is_time_aware(policy) else policy(pop)  # type: ignore[operator]
    return np.asarray(pop)[..., list(spec.harvested)] * (1.0 - m)


def shape_vs_time(policy: Any, state: Sequence[float]) -> pd.DataFrame:
    """Escapement of each harvested species from ``state`` at every step, by ``policy`` (the
    optimal one, or any policy with a ``spec``)."""
    spec = policy.spec
    steps = np.arange(spec.max_steps)
    pop = np.broadcast_to(np.asarray(state, dtype=float), (steps.size, spec.n_species))
    esc = escapement(policy, pop, steps)
    out = pd.DataFrame({"t": steps})
    for j, name in enumerate(spec.harvested_names):
        out[f"E_{name}"] = esc[:, j]
    return out


def shape_vs_z(
    policy: OptimalPolicy, xy: tuple[float, float], z: np.ndarray, steps: Sequence[int]
) -> pd.DataFrame:
    """Optimal escapement of X and Y from ``(x, y, z)`` for each ``z`` and step in ``steps``."""
    frames = []
    for t in steps:
        pop = np.column_stack([np.full(z.size, xy[0]), np.full(z.size, xy[1]), z])
        esc = escapement(policy, pop, np.full(z.size, int(t)))
        frame = pd.DataFrame({"t": int(t), "Z": z})
        for j, name in enumerate(policy.spec.harvested_names):
            frame[f"E_{name}"] = esc[:, j]
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def gap_by_year(
    optimal: OptimalPolicy, policies: Mapping[str, object], n_episodes: int = 1000, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Where each strategy loses against the optimum, year by year.

    Along an episode of a strategy with states ``s_t`` and rewards ``r_t`` (penalty counted),
    the year's loss is ``V_t(s_t) - r_t - V_{t+1}(s_{t+1})`` (``V = 0`` after the last step
    or a near-extinction), with ``V`` the programme's value-to-go
    (:meth:`~pdgc_core.optimal.policy.OptimalPolicy.value_to_go`). The losses of an episode
    add up to ``V_0(s_0)`` minus its reward, and the mean loss of year ``t`` is the expected
    regret of the strategy's decisions at ``t`` (zero for the optimum, up to its grid error).
    All strategies run on the same episodes. Returns the years (``model, policy, t, loss,
    se``, means over all episodes, so that the years sum to the gap) and one summary row per
    strategy (``gap``, its ``se``, the final year's ``final_share`` and the last ten years'
    ``last10_share`` of it).
    """
    spec = optimal.spec
    years, summary = [], []
    for label, policy in policies.items():
        traj = simulate(spec, policy, n_episodes, seed, trajectories=True).trajectories
        traj = traj.sort_values(["episode", "t"], ignore_index=True)
        value = optimal.value_to_go(traj[list(spec.species)].to_numpy(), traj["t"].to_numpy())
        same = traj["episode"].to_numpy()[1:] == traj["episode"].to_numpy()[:-1]
        after = np.append(np.where(same, value[1:], 0.0), 0.0)
        traj["loss"] = value - traj["reward"].to_numpy() - after
        per_t = np.zeros((n_episodes, spec.max_steps))
        per_t[traj["episode"].to_numpy(), traj["t"].to_numpy()] = traj["loss"].to_numpy()
        total = per_t.sum(axis=1)
        gap = float(total.mean())
        years.append(
            pd.DataFrame(
                {
                    "model": spec.key,
                    "policy": label,
                    "t": np.arange(spec.max_steps),
                    "loss": per_t.mean(axis=0),
                    "se": per_t.std(axis=0, ddof=1) / np.sqrt(n_episodes),
                }
            )
        )
        summary.append(
            {
                "model": spec.key,
                "policy": label,
                "gap": gap,
                "se": float(total.std(ddof=1) / np.sqrt(n_episodes)),
                "final_share": float(per_t[:, -1].mean() / gap) if gap else np.nan,
                "last10_share": float(per_t[:, -10:].sum(axis=1).mean() / gap) if gap else np.nan,
                "episodes": n_episodes,
            }
        )
    return pd.concat(years, ignore_index=True), pd.DataFrame(summary)
