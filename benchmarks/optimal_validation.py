"""The optimal (DP) policy: refinement, DP value against simulation, and every strategy's gap.

Usage: ``python benchmarks/optimal_validation.py [--models model1,...] [--episodes 1000]
[--tuned figures/tuned_policies.json] [--out DIR] [--default-only] [--no-learned]
[--speed-only]``

First (``--speed``, on by default; ``--speed-only`` stops after it): the 3-species solve at
the default grid, exact expectation, by the reference solver and by the fast one in the
same run: wall and CPU seconds of each, the load average, and the largest differences of
``V_0`` and of the post-decision values, and how often the greedy decision differs
(``speed.csv``); then the solve under implementation error (s_i = 0.1) and one harvest step
of the fast and the reference kernel (``impl_speed.csv``).

``--impl-noise S1,S2,...``: for each model of ``--models`` and each implementation-error
level, the DP under that error on the default grid (``--impl-grid`` overrides it for the
3-species models), its value against its policy's simulated mean under the same error
(``impl_noise.csv``); the level 0 row is the grid error the others are judged by.

For each model: solve on each grid of :data:`REFINE` (the last is the default), report run
time, memory, the DP's value ``V_0`` at the evaluation's start states and the simulated
mean of the policy on ``--episodes`` episodes (seed 0, honest reward). Then score the
default-grid optimum, the tuned CMort and CEsc (read from ``--tuned``, as written by
notebook 4), PPO, PPO+GP and the time-aware PPO on the same episodes, and decompose each
one's gap to the DP's value by year (:func:`pdgc_core.study.optimum.gap_by_year`). Writes
``refinement.csv``, ``gap.csv``, ``gap_by_year.csv`` (per strategy: the gap, the final
year's and the last ten years' share) and ``gap_years.csv`` (every year) to ``--out`` and
prints them. Report ``uptime`` beside
the times: the solves use two numba threads.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pdgc_core.core.simulate import simulate
from pdgc_core.optimal import OptimalPolicy, solve
from pdgc_core.optimal.solve import FAST_TOLERANCE
from pdgc_core.optimal.validate import start_value
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.policies import CEsc, CMort
from pdgc_core.study.optimum import gap_by_year, gap_table

# (grid, nodes) per model; the last entry is the default solve. Nodes 0: the exact expectation
# (Models 2-4; benchmarks/optimal_nodes.py shows why not a node rule)
REFINE = {
    "model1": [((401,), 24), ((1601,), 24), ((801,), 48), ((801,), 24)],
    "model2": [((31, 31, 41), 0), ((41, 41, 61), 0)],
    "model3": [((41, 41, 41), 0), ((41, 41, 81), 0), ((41, 41, 61), 0)],
    "model4": [((31, 31, 41), 0), ((41, 41, 61), 0)],
}


def speed(model: str = "model3", episodes: int = 200, seed: int = 0) -> dict:
    """Reference and fast solver on the default grid in one run: times and differences."""
    solve(model, (9, 9, 9), 0, method="reference")  # compile both outside the timing
    solve(model, (9, 9, 9), 0, method="fast")
    row: dict = {"model": model, "grid": "41x41x61", "load_before": round(os.getloadavg()[0], 2)}
    sols = {}
    for method in ("reference", "fast"):
        cpu = time.process_time()
        sols[method] = solve(model, None, 0, method=method)
        row[f"{method}_s"] = round(sols[method].seconds, 1)
        row[f"{method}_cpu_s"] = round(time.process_time() - cpu, 1)
    row["load_after"] = round(os.getloadavg()[0], 2)
    ref, fast = sols["reference"], sols["fast"]
    scale = float(np.abs(ref.v0).max())
    row["max_dv0"] = float(np.abs(fast.v0 - ref.v0).max())
    row["max_dw"] = float(np.abs(fast.w.astype(float) - ref.w).max())
    row["tolerance"] = FAST_TOLERANCE * scale
    # the greedy decisions at the evaluation's visited states: same mortality?
    traj = simulate(model, OptimalPolicy(ref), episodes, seed, trajectories=True).trajectories
    pop = traj[list(ref.spec.species)].to_numpy()
    t = traj["t"].to_numpy()
    m_ref, m_fast = OptimalPolicy(ref)(pop, t), OptimalPolicy(fast)(pop, t)
    row["decisions_differ"] = float(np.mean(np.any(np.abs(m_ref - m_fast) > 1e-9, axis=-1)))
    row["max_dm"] = float(np.abs(m_ref - m_fast).max())
    return row


def impl_speed(model: str = "model3", s_i: float = 0.1) -> dict:
    """The default-grid solve under implementation error (fast harvest step, whole solve), and
    one harvest step of the per-node reference kernel (the whole reference solve would take
    200 of them), measured in the same run."""
    from pdgc_core.core.models import make_model
    from pdgc_core.optimal.impl_error import aim_operator, harvest_noisy_dense
    from pdgc_core.optimal.kernels import harvest_noisy_3d
    from pdgc_core.optimal.solve import _aim_table, make_grids

    spec = make_model(model, impl_noise=s_i)
    solve(spec, (9, 9, 9), 0)  # compile outside the timing
    row: dict = {"model": model, "impl_noise": s_i, "load_before": round(os.getloadavg()[0], 2)}
    cpu, wall = time.process_time(), time.perf_counter()
    sol = solve(spec)
    row.update(solve_s=round(time.perf_counter() - wall, 1), solve_cpu_s=round(time.process_time() - cpu, 1))
    gx, gy, _ = make_grids(spec)
    ax, ay = _aim_table(gx, s_i, sol.impl_nodes), _aim_table(gy, s_i, sol.impl_nodes)
    w = sol.w[100].astype(float)
    out = np.empty_like(w)
    for name, run in (
        ("reference", lambda: harvest_noisy_3d(w, True, *ax, *ay, out)),
        ("fast", lambda: harvest_noisy_dense(w, True, aim_operator(*ax), aim_operator(*ay), out)),
    ):
        run()
        cpu, wall = time.process_time(), time.perf_counter()
        for _ in range(3):
            run()
        row[f"{name}_step_s"] = round((time.perf_counter() - wall) / 3, 3)
        row[f"{name}_step_cpu_s"] = round((time.process_time() - cpu) / 3, 3)
    row["load_after"] = round(os.getloadavg()[0], 2)
    return row


def impl_noise_check(model: str, levels: list[float], episodes: int, seed: int, grid=None) -> list[dict]:
    """DP value against simulated mean under implementation error, one row a level."""
    from pdgc_core.core.models import make_model

    rows = []
    for s_i in levels:
        spec = make_model(model, impl_noise=s_i)
        cpu = time.process_time()
        sol = solve(spec, grid)
        solve_cpu = time.process_time() - cpu
        ep = simulate(spec, OptimalPolicy(sol), episodes, seed).episodes["reward"]
        dp_value = start_value(sol, episodes, seed)
        row = {
            "model": model,
            "impl_noise": s_i,
            "grid": "x".join(map(str, sol.grid_shape)),
            "impl_nodes": sol.impl_nodes,
            "solve_s": round(sol.seconds, 1),
            "solve_cpu_s": round(solve_cpu, 1),
            "load": round(os.getloadavg()[0], 2),
            "dp_value": dp_value,
            "simulated": float(ep.mean()),
            "se": float(ep.std(ddof=1) / np.sqrt(len(ep))),
        }
        row["gap_in_se"] = (row["simulated"] - dp_value) / row["se"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="model1,model2,model3,model4")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tuned", default="figures/tuned_policies.json")
    ap.add_argument("--out", default="build/optimal_validation")
    ap.add_argument("--no-learned", action="store_true", help="only the optimum and the classical rules")
    ap.add_argument("--default-only", action="store_true", help="solve on the default grid only")
    ap.add_argument("--no-speed", action="store_true", help="skip the reference-against-fast timing")
    ap.add_argument("--impl-noise", default="", help="implementation-error levels to check, e.g. 0,0.1,0.2")
    ap.add_argument("--impl-grid", default="", help="3-species grid for --impl-noise, e.g. 21x21x31")
    ap.add_argument("--speed-only", action="store_true", help="only the reference-against-fast timing")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_speed:
        row = speed()
        print(json.dumps(row), flush=True)
        pd.DataFrame([row]).to_csv(out / "speed.csv", index=False)
        row = impl_speed()
        print(json.dumps(row), flush=True)
        pd.DataFrame([row]).to_csv(out / "impl_speed.csv", index=False)
        if args.speed_only:
            return
    if args.impl_noise:
        levels = [float(v) for v in args.impl_noise.split(",")]
        rows = []
        for model in args.models.split(","):
            grid = None
            if args.impl_grid and model != "model1":
                grid = tuple(int(n) for n in args.impl_grid.split("x"))
            rows += impl_noise_check(model, levels, args.episodes, args.seed, grid)
        pd.DataFrame(rows).to_csv(out / "impl_noise.csv", index=False)
        return
    tuned = json.loads(Path(args.tuned).read_text())["models"]
    rows, evaluations, dp = [], {}, {}
    by_years, year_rows = [], []
    for model in args.models.split(","):
        policy = None
        for grid, nodes in REFINE[model][-1:] if args.default_only else REFINE[model]:
            sol = solve(model, grid, nodes)
            policy = OptimalPolicy(sol)
            ep = simulate(model, policy, args.episodes, args.seed).episodes["reward"]
            row = {
                "model": model,
                "grid": "x".join(map(str, grid)),
                "nodes": nodes,
                "solve_s": round(sol.seconds, 1),
                "memory_mb": round(sol.nbytes / 1e6, 1),
                "dp_value": start_value(sol, args.episodes, args.seed),
                "simulated": float(ep.mean()),
                "half_width": float(1.96 * ep.std(ddof=1) / np.sqrt(len(ep))),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
        dp[model] = rows[-1]["dp_value"]
        harvested = (0,) if model in ("model1", "model2") else (0, 1)
        policies = {
            OptimalPolicy.label: policy,
            "CEsc": CEsc(tuned[model]["cesc"]["best"], harvested=harvested),
            "CMort": CMort(tuned[model]["cmort"]["best"]),
        }
        if not args.no_learned:
            from pdgc_core.rl import load_pretrained

            policies.update(PPO=load_pretrained(model, "ppo"), **{"PPO+GP": load_pretrained(model, "gp")})
            try:
                policies["PPO (time-aware)"] = load_pretrained(model, "ppo-t")
            except FileNotFoundError as err:
                print(err)
        evaluations[model] = evaluate(model, policies, args.episodes, args.seed)
        years, by_year = gap_by_year(policy, policies, args.episodes, args.seed)
        by_years.append(by_year)
        year_rows.append(years)
    refinement = pd.DataFrame(rows)
    gap = gap_table(evaluations, dp)
    refinement.to_csv(out / "refinement.csv", index=False)
    gap.to_csv(out / "gap.csv", index=False)
    pd.concat(year_rows).to_csv(out / "gap_years.csv", index=False)
    by_year = pd.concat(by_years, ignore_index=True)
    by_year.to_csv(out / "gap_by_year.csv", index=False)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(refinement.round(3).to_string(index=False))
        print(gap.drop(columns=["model"]).round(3).to_string(index=False))
        print(by_year.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
