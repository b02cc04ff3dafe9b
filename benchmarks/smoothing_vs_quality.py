"""When does GP smoothing help? PPO+GP - PPO against the quality of the agent smoothed.

Usage: ``python benchmarks/smoothing_vs_quality.py [--models model3,model4] [--budgets
150000,300000,600000,1200000] [--seed 0] [--episodes 1000] [--runs DIR] [--out FILE.csv]``

The study found that smoothing its PPO policy with a Gaussian process raised the reward
(Model 3 66.83 -> 68.75, Model 4 48.75 -> 49.44); with pdgc's stronger agents it costs a
little on average. One likely reason: smoothing helps a rough policy and hurts a good one.
This benchmark makes agents of rising quality from one training seed (the default preset
with its constant learning rate, so a shorter budget is the start of a longer run; each
keeps its best held-out policy), smooths each with the study's grids (``fit_gp``), and scores
PPO and PPO+GP on the same evaluation episodes (common random numbers, honest reward). The
difference PPO+GP - PPO is paired, so its bootstrap interval is that of a paired mean.

Training runs are kept under ``--runs`` (default ``build/bench-smoothing``) and reused when a
run of the same settings is already there (``resume`` checks that it belongs).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pdgc_core.rl.algos.agent import AgentPolicy
from pdgc_core.rl.filenames import agent_metadata
from pdgc_core.rl.gp import fit_gp
from pdgc_core.rl.train import TrainSettings, train
from pdgc_core.strategies.evaluate import evaluate


def _agent(model: str, steps: int, seed: int, runs: Path) -> tuple[AgentPolicy, float]:
    out = runs / model / f"steps{steps}-seed{seed}"
    t0 = time.process_time()
    if agent_metadata(out) is None:
        train(model, TrainSettings(steps, seed), out, resume=(out / "checkpoints").is_dir())
    return AgentPolicy.load(out), time.process_time() - t0


def _paired_interval(diff: np.ndarray, seed: int, n_boot: int = 2000) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, diff.size, size=(n_boot, diff.size))
    means = diff[idx].mean(axis=1)
    return float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))


def run(models: list[str], budgets: list[int], seed: int, episodes: int, runs: Path) -> pd.DataFrame:
    rows = []
    for model in models:
        for steps in budgets:
            ppo, train_cpu = _agent(model, steps, seed, runs)
            t0 = time.process_time()
            gp, _ = fit_gp(model, ppo, seed=seed)
            gp_cpu = time.process_time() - t0
            ev = evaluate(model, {"PPO": ppo, "PPO+GP": gp}, episodes, seed)
            wide = ev.episodes.pivot(index="episode", columns="policy", values="score")
            diff = (wide["PPO+GP"] - wide["PPO"]).to_numpy()
            lo, hi = _paired_interval(diff, seed)
            by = ev.summary.set_index("policy")
            rows.append(
                {
                    "model": model,
                    "steps": steps,
                    "PPO": by.loc["PPO", "mean_reward"],
                    "PPO+GP": by.loc["PPO+GP", "mean_reward"],
                    "gain": float(diff.mean()),
                    "gain_low": lo,
                    "gain_high": hi,
                    "survival_PPO": by.loc["PPO", "survival"],
                    "survival_PPO+GP": by.loc["PPO+GP", "survival"],
                    "train_cpu_s": round(train_cpu, 1),
                    "gp_cpu_s": round(gp_cpu, 1),
                }
            )
            print(pd.DataFrame(rows[-1:]).round(3).to_string(index=False, header=len(rows) == 1), flush=True)
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="model3,model4")
    ap.add_argument("--budgets", default="150000,300000,600000,1200000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--runs", type=Path, default=Path("build/bench-smoothing"))
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    table = run(
        args.models.split(","), [int(b) for b in args.budgets.split(",")], args.seed, args.episodes, args.runs
    )
    print(table.round(3).to_string(index=False))
    if args.out:
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
