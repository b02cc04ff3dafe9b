"""How many Gauss-Hermite nodes the three-species DP needs: the doubling test.

Usage: ``python benchmarks/optimal_nodes.py [--models model2,model3,model4] [--grid 21,21,31]
[--nodes 3,4,5,6,8,10,12] [--rule factorised] [--out DIR]``

Solves each model on one state grid with each node count (nodes per shock axis) and
prints ``V_0`` (the DP value averaged over the evaluation's 1000 start states, seed 0),
the solve time, and for every ``n`` whose double ``2n`` was also solved the relative
change ``|V_0(2n) - V_0(n)| / V_0(2n)``. The target is < 0.1 %. Nodes 0 is the exact
expectation (the default of Models 2-4), the limit of the node rule. Writes
``nodes.csv`` to ``--out``. Report ``uptime`` beside the times (two numba threads).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from pdgc_core.optimal import solve
from pdgc_core.optimal.validate import start_value


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="model2,model3,model4")
    ap.add_argument("--grid", default="21,21,31")
    ap.add_argument("--nodes", default="3,4,5,6,8,10,12")
    ap.add_argument("--rule", default="factorised", choices=("factorised", "product"))
    ap.add_argument("--out", default="build/optimal_nodes")
    args = ap.parse_args()
    grid = tuple(int(v) for v in args.grid.split(","))
    counts = [int(v) for v in args.nodes.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for model in args.models.split(","):
        values: dict[int, float] = {}
        for n in counts:
            sol = solve(model, grid, n, rule=args.rule)
            values[n] = start_value(sol, 1000, 0)
            row = {
                "model": model,
                "grid": args.grid.replace(",", "x"),
                "nodes": n,
                "solve_s": round(sol.seconds, 1),
                "dp_value": values[n],
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
        for row in rows:
            half = row["nodes"] // 2
            if row["model"] == model and row["nodes"] > 0 and row["nodes"] % 2 == 0 and half in values:
                row["change_from_half_pct"] = 100 * abs(row["dp_value"] - values[half]) / abs(row["dp_value"])
    table = pd.DataFrame(rows)
    name = f"nodes_{args.grid.replace(',', 'x')}.csv"
    table.to_csv(out / name, index=False)
    print(table.round(4).to_string(index=False))


if __name__ == "__main__":
    main()
