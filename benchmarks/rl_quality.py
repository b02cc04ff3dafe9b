"""Quality of the shipped PPO and PPO+GP policies against tuned CMort and CEsc.

Usage: ``python benchmarks/rl_quality.py [--episodes 1000] [--seed 0] [--out FILE.csv]``

For each model: tune CMort and CEsc on the study's grids (100 episodes, seed 0), then
score all four strategies with ``pdgc_core.evaluate.evaluate`` on the same episodes
(evaluation seed stream 0, disjoint from PPO training, stream 1, and from its held-out
checks, stream 2), honest reward. Prints the table and the ratios against the quality bar.
"""

from __future__ import annotations

import argparse
import time

import pandas as pd

from pdgc_core.evaluate import evaluate
from pdgc_core.rl import load_pretrained
from pdgc_core.tuning import tune

MODELS = ["model1", "model2", "model3", "model4"]
# (strategy judged, reference, factor): the bar
BARS = {
    "model1": [("PPO+GP", "CEsc", 0.95)],
    "model2": [("PPO", "best classical", 0.97), ("PPO+GP", "best classical", 0.97)],
    "model3": [("PPO", "CMort", 1.05), ("PPO+GP", "CMort", 1.05)],
    "model4": [("PPO", "CMort", 1.05), ("PPO+GP", "CMort", 1.05)],
}


def quality(episodes: int = 1000, seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    tables, ratios = [], []
    for model in MODELS:
        start = time.perf_counter()
        policies = {
            "CMort": tune(model, "cmort").policy(),
            "CEsc": tune(model, "cesc").policy(),
            "PPO": load_pretrained(model, "ppo"),
            "PPO+GP": load_pretrained(model, "gp"),
        }
        s = evaluate(model, policies, n_episodes=episodes, seed=seed).summary
        s.insert(0, "model", model)
        tables.append(s)
        mean = s.set_index("policy")["mean_reward"].to_dict()
        mean["best classical"] = max(mean["CMort"], mean["CEsc"])
        for judged, ref, factor in BARS[model]:
            ratio = mean[judged] / mean[ref]
            row = {"model": model, "policy": judged, "vs": ref, "ratio": ratio, "bar": factor}
            ratios.append({**row, "met": ratio >= factor})
        print(f"{model}: {time.perf_counter() - start:.0f} s", flush=True)
    return pd.concat(tables, ignore_index=True), pd.DataFrame(ratios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="write the full summary table as CSV")
    args = parser.parse_args()
    table, ratios = quality(args.episodes, args.seed)
    cols = ["model", "policy", "mean_reward", "ci_low", "ci_high", "mean_harvest", "mean_penalty", "survival"]
    print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    print()
    print(ratios.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.out:
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
