"""Stability analysis (paper Sec. 4): does the DRL advantage survive perturbed parameters?

For each perturbation strength ``sigma_param``, draw parameter sets in which every dynamic
parameter P becomes ``(1 + g_P) P`` with ``g_P ~ N(0, sigma_param^2)``; for each set tune
CEsc, train PPO, smooth it with a GP, and evaluate all three on the same episodes. The
result is one row per (strength, set) with the mean rewards and the differences
DRL - CEsc; :func:`summarise` gives their mean and standard deviation per strength.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .checks import check_int
from .evaluate import evaluate
from .models import ModelSpec, make_model
from .streams import STABILITY_EVAL_OFFSET, STABILITY_SEED_STRIDE, STABILITY_SIGMA_STRIDE, Stream
from .tuning import tune

__all__ = ["DYNAMIC_PARAMS", "perturb", "stability_analysis", "summarise"]

# The parameters of the paper's equations; noise strengths and alpha stay fixed.
DYNAMIC_PARAMS = {
    "may": ("r", "K", "beta", "c"),
    "three_species": ("r_X", "K_X", "r_Y", "K_Y", "beta", "c", "c_XY", "b", "D", "d_Z"),
}


def perturb(spec: ModelSpec, sigma_param: float, rng: np.random.Generator) -> dict[str, float]:
    """One perturbed parameter set. A factor ``1 + g`` at or below zero (a 5-sigma event
    at sigma 0.2) is redrawn, since a negative rate or capacity is no model at all."""
    if not np.isfinite(sigma_param) or sigma_param < 0:
        raise ValueError(f"sigma_param must be a finite number >= 0, got {sigma_param!r}")
    out = {}
    for name in DYNAMIC_PARAMS[spec.growth]:
        factor = 0.0
        while factor <= 0.0:
            factor = 1.0 + sigma_param * rng.standard_normal()
        out[name] = spec.params[name] * factor
    return out


def _one_set(
    spec: ModelSpec,
    params: dict[str, float],
    *,
    set_seed: int,
    train_steps: int,
    eval_episodes: int,
    tune_grid: int | None,
    preset: str,
    gp_axis: int,
    gp_window: int,
) -> dict[str, Any]:
    from .rl import fit_gp, train  # optional dependency: torch and stable-baselines3

    model = make_model(spec.key, spec.variant, noise=spec.noise, **params)
    cesc = tune(model, "cesc", grid=tune_grid, seed=set_seed).policy()
    with tempfile.TemporaryDirectory() as tmp:
        result = train(model, steps=train_steps, seed=set_seed, out_dir=Path(tmp) / "ppo", preset=preset)
        ppo = result.policy
        gp, _ = fit_gp(model, ppo, seed=set_seed, n_axis=gp_axis, n_window=gp_window)
    ev = evaluate(
        model, {"CEsc": cesc, "PPO": ppo, "PPO+GP": gp}, eval_episodes, seed=set_seed + STABILITY_EVAL_OFFSET
    )
    means = ev.summary.set_index("policy")["mean_reward"]
    return {
        "CEsc": means["CEsc"],
        "PPO": means["PPO"],
        "PPO+GP": means["PPO+GP"],
        "diff_PPO": means["PPO"] - means["CEsc"],
        "diff_PPO+GP": means["PPO+GP"] - means["CEsc"],
        **{f"param_{k}": v for k, v in params.items()},
    }


def stability_analysis(
    model: str | ModelSpec = "model4",
    sigmas: Sequence[float] = (0.04, 0.08, 0.12, 0.16, 0.20),
    n_sets: int = 100,
    seed: int = 0,
    *,
    train_steps: int = 1_200_000,
    eval_episodes: int = 100,
    tune_grid: int | None = None,
    preset: str = "default",
    gp_axis: int = 51,
    gp_window: int = 5,
    n_jobs: int = 1,
) -> pd.DataFrame:
    """One row per (sigma_param, set): mean rewards of CEsc, PPO, PPO+GP and differences.

    The paper used Model 4 and 100 sets per strength; that is 500 trainings, so
    ``n_sets``, ``train_steps`` and the GP grid sizes ``gp_axis``, ``gp_window`` are exposed for smaller
    studies. ``n_jobs > 1`` spreads
    sets over processes with joblib (the ``distributed`` extra).
    """
    spec = make_model(model)
    n_sets = check_int(n_sets, "n_sets", 1)
    jobs = []
    for i, sigma in enumerate(sigmas):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(Stream.PERTURBATION, i)))
        for j in range(n_sets):
            params = perturb(spec, float(sigma), rng)
            jobs.append(
                (float(sigma), j, params, int(seed * STABILITY_SEED_STRIDE + i * STABILITY_SIGMA_STRIDE + j))
            )
    kw = dict(
        train_steps=train_steps,
        eval_episodes=eval_episodes,
        tune_grid=tune_grid,
        preset=preset,
        gp_axis=gp_axis,
        gp_window=gp_window,
    )
    if n_jobs > 1:
        from joblib import Parallel, delayed

        rows = Parallel(n_jobs=n_jobs)(delayed(_one_set)(spec, p, set_seed=s, **kw) for _, _, p, s in jobs)
    else:
        rows = [_one_set(spec, p, set_seed=s, **kw) for _, _, p, s in jobs]
    table = pd.DataFrame(rows)
    table.insert(0, "set", [j for _, j, _, _ in jobs])
    table.insert(0, "sigma_param", [s for s, _, _, _ in jobs])
    return table


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Per strength: mean and standard deviation over parameter sets of DRL - CEsc
    (columns ``PPO_mean``, ``PPO_sd``, ``PPO+GP_mean``, ``PPO+GP_sd``) and ``sets``."""
    g = table.groupby("sigma_param")
    out = pd.DataFrame({"sets": g.size()})
    for label in ("PPO", "PPO+GP"):
        out[f"{label}_mean"] = g[f"diff_{label}"].mean()
        out[f"{label}_sd"] = g[f"diff_{label}"].std()
    return out.reset_index()
