"""Quality of the learned strategies (PPO, PPO+GP) over training seeds, against tuned CMort and CEsc.

Usage: ``python benchmarks/rl_quality.py [--seeds 0-4] [--episodes 1000] [--seed 0]
[--runs DIR] [--models model3,model4] [--out PREFIX]``

For each model: tune CMort and CEsc on the study's grids (100 episodes, seed 0), then score
the classical rules and every seed's PPO and PPO+GP with ``pdgc_core.study.across_seeds.evaluate_seeds``
on the same episodes (evaluation seed stream 0, disjoint from PPO training, stream 1, and from
its held-out checks, stream 2), honest reward. The agents are the shipped ones
(``ppo:pretrained@S``), or with ``--runs DIR`` those under ``DIR/seed<S>/<model>/{ppo,gp}``
(as ``pdgc train --seeds`` and ``pdgc smooth --seeds`` write them). Prints the per-seed rows,
the across-seed statistics, the probabilities of improvement and the quality bar:

* across-seed mean of PPO and of PPO+GP >= 1.05 x CMort on Models 3 and 4, >= 0.97 x CEsc on
  Model 1, >= 0.97 x the better classical rule on Model 2;
* the worst seed of PPO and of PPO+GP >= 1.0 x CMort on every model.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from pdgc_core.cli.common import positive_int, seed_int, write_csv
from pdgc_core.rl import AgentPolicy, GPPolicy, load_pretrained
from pdgc_core.strategies.tuning import tune
from pdgc_core.study.across_seeds import SeedEvaluation, evaluate_seeds, parse_seeds

MODELS = ["model1", "model2", "model3", "model4"]
LEARNED = ("PPO", "PPO+GP")
# (reference, factor) for the across-seed mean of each learned strategy
MEAN_BARS = {
    "model1": ("CEsc", 0.97),
    "model2": ("best classical", 0.97),
    "model3": ("CMort", 1.05),
    "model4": ("CMort", 1.05),
}
WORST_BAR = ("CMort", 1.0)


def learned_policies(model: str, seeds: list[int], runs: str | None) -> dict[str, dict[int, object]]:
    if runs is None:
        return {
            "PPO": {s: load_pretrained(model, "ppo", s) for s in seeds},
            "PPO+GP": {s: load_pretrained(model, "gp", s) for s in seeds},
        }
    base = Path(runs)
    return {
        "PPO": {s: AgentPolicy.load(base / f"seed{s}" / model / "ppo") for s in seeds},
        "PPO+GP": {s: GPPolicy.load(base / f"seed{s}" / model / "gp") for s in seeds},
    }


def bars(model: str, res: SeedEvaluation) -> list[dict]:
    across = res.across.set_index("policy")
    mean = across["mean"].to_dict()
    mean["best classical"] = max(mean["CMort"], mean["CEsc"])
    ref, factor = MEAN_BARS[model]
    rows = []
    for judged in LEARNED:
        ratio = mean[judged] / mean[ref]
        rows.append(
            {"model": model, "policy": judged, "what": "mean", "vs": ref, "ratio": ratio, "bar": factor}
        )
        worst = across.loc[judged, "min"] / mean[WORST_BAR[0]]
        rows.append(
            {"model": model, "policy": judged, "what": "worst", "vs": WORST_BAR[0], "ratio": worst}
            | {"bar": WORST_BAR[1]}
        )
    for row in rows:
        row["met"] = row["ratio"] >= row["bar"]
    return rows


def quality(
    models: list[str], seeds: list[int], episodes: int = 1000, seed: int = 0, runs: str | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    per_seed, across, improvement, ratios = [], [], [], []
    for model in models:
        start = time.perf_counter()
        fixed = {"CEsc": tune(model, "cesc").policy(), "CMort": tune(model, "cmort").policy()}
        res = evaluate_seeds(model, fixed, learned_policies(model, seeds, runs), episodes, seed)
        for table, out in ((res.per_seed, per_seed), (res.across, across), (res.improvement, improvement)):
            table = table.copy()
            table.insert(0, "model", model)
            out.append(table)
        ratios += bars(model, res)
        print(f"{model}: {time.perf_counter() - start:.0f} s", flush=True)
    frames = (pd.concat(x, ignore_index=True) for x in (per_seed, across, improvement))
    return (*frames, pd.DataFrame(ratios))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-4", help="training seeds, e.g. 0-4 or 0,2")
    parser.add_argument("--episodes", type=positive_int, default=1000)
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the evaluation episodes")
    parser.add_argument(
        "--runs", help="agents under DIR/seed<S>/<model>/{ppo,gp} instead of the shipped ones"
    )
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--out", help="write PREFIX_per_seed.csv, PREFIX_across.csv, PREFIX_improvement.csv")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    per_seed, across, improvement, ratios = quality(
        args.models.split(","), seeds, args.episodes, args.seed, args.runs
    )
    fmt = {"float_format": lambda v: f"{v:.3f}", "index": False}
    cols = ["model", "policy", "train_seed", "mean_reward", "ci_low", "ci_high", "mean_penalty", "survival"]
    print(per_seed[cols].to_string(**fmt))
    print()
    cols = ["model", "policy", "runs", "mean", "mean_ci_low", "mean_ci_high", "sd", "median", "iqm", "min"]
    print(across[cols + ["survival", "worst_survival"]].to_string(**fmt))
    print()
    print(improvement.to_string(**fmt))
    print()
    print(ratios.to_string(**fmt))
    if args.out:
        for name, table in (("per_seed", per_seed), ("across", across), ("improvement", improvement)):
            write_csv(table, f"{args.out}_{name}.csv")


if __name__ == "__main__":
    main()
