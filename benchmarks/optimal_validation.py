"""The optimal (DP) policy: refinement, DP value against simulation, and every strategy's gap.

Usage: ``python benchmarks/optimal_validation.py [--models model1,...] [--episodes 1000]
[--tuned figures/tuned_policies.json] [--out DIR] [--default-only] [--no-learned]``

For each model: solve on each grid of :data:`REFINE` (the last is the default), report run
time, memory, the DP's value ``V_0`` at the evaluation's start states and the simulated
mean of the policy on ``--episodes`` episodes (seed 0, honest reward). Then score the
default-grid optimum, the tuned CMort and CEsc (read from ``--tuned``, as written by
notebook 4), PPO, PPO+GP and the time-aware PPO on the same episodes. Writes
``refinement.csv`` and ``gap.csv`` to ``--out`` and prints both. Report ``uptime`` beside
the times: the solves use two numba threads.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from pdgc_core.core.simulate import simulate
from pdgc_core.optimal import OptimalPolicy, solve
from pdgc_core.optimal.validate import start_value
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.policies import CEsc, CMort
from pdgc_core.study.optimum import gap_table

# (grid, nodes) per model; the last entry is the default solve. Nodes 0: the exact expectation
# (Models 2-4; benchmarks/optimal_nodes.py shows why not a node rule)
REFINE = {
    "model1": [((401,), 24), ((1601,), 24), ((801,), 48), ((801,), 24)],
    "model2": [((31, 31, 41), 0), ((41, 41, 61), 0)],
    "model3": [((41, 41, 41), 0), ((41, 41, 81), 0), ((41, 41, 61), 0)],
    "model4": [((31, 31, 41), 0), ((41, 41, 61), 0)],
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="model1,model2,model3,model4")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tuned", default="figures/tuned_policies.json")
    ap.add_argument("--out", default="build/optimal_validation")
    ap.add_argument("--no-learned", action="store_true", help="only the optimum and the classical rules")
    ap.add_argument("--default-only", action="store_true", help="solve on the default grid only")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tuned = json.loads(Path(args.tuned).read_text())["models"]
    rows, evaluations, dp = [], {}, {}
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
    refinement = pd.DataFrame(rows)
    gap = gap_table(evaluations, dp)
    refinement.to_csv(out / "refinement.csv", index=False)
    gap.to_csv(out / "gap.csv", index=False)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(refinement.round(3).to_string(index=False))
        print(gap.drop(columns=["model"]).round(3).to_string(index=False))


if __name__ == "__main__":
    main()
