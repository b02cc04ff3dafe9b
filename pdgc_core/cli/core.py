"""The core ``pdgc`` commands: ``models``, ``simulate``, ``tune``, ``evaluate``, ``bench``.

Each command is a ``setup_NAME(parser)`` that adds its arguments and sets ``func``, named
in :data:`pdgc_core.cli.COMMANDS`, and a ``cmd_NAME(args) -> int`` that runs it. The
simulator (numba) is imported by the commands that run it, so ``pdgc models`` starts fast.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from pdgc_core.cli.common import (
    Output,
    add_episode_arguments,
    add_model_arguments,
    add_output_flags,
    check_paths,
    check_writable,
    grid_int,
    model_from_args,
    native,
    policy_inputs,
    positive_int,
    print_json,
    write_csv,
)
from pdgc_core.core.models import VARIANTS, Schedule, list_models
from pdgc_core.utils.progress import progress_bar

__all__ = [
    "cmd_bench",
    "cmd_evaluate",
    "cmd_models",
    "cmd_simulate",
    "cmd_tune",
    "describe_schedule",
    "describe_variant",
    "evaluation_rows",
    "setup_bench",
    "setup_evaluate",
    "setup_models",
    "setup_simulate",
    "setup_tune",
]

SIMULATE_CHUNK = 5_000  # episodes per chunk (one progress-bar tick)


# --- models ---------------------------------------------------------------------------------
def describe_schedule(s: Schedule) -> str:
    """A schedule in words, e.g. ``c_XY(t) = c_XY min(1 + t/100, 2)``."""
    p = s.param
    if s.kind == "decline":
        return f"{p}(t) = {p} max(1 - t/{s.span:g}, {s.floor:.3g})"
    if s.kind == "growth":
        if math.isinf(s.cap):
            return f"{p}(t) = {p} (1 + t/{s.span:g})"
        return f"{p}(t) = {p} min(1 + t/{s.span:g}, {s.cap:g})"
    if s.kind == "toward_one":
        return f"{p}(t) = {p} - t |{p} - 1| / {s.span:g}"
    wave = f"(1 + {s.amplitude:g} sin(2 pi t/{s.period:g}))"
    if s.power == 1:
        return f"{p}(t) = {p} {wave}"
    k = 1 / s.power
    return f"{p}(t)^{k:g} = {p}^{k:g} {wave}"


def describe_variant(name: str) -> str:
    """What a variant changes relative to Model 3 (or Model 4), in one line."""
    v = VARIANTS[name]
    parts = [describe_schedule(s) for s in v.get("schedules", ())]
    if v.get("competition") == "carrying_capacity":
        parts.insert(0, "competition lowers carrying capacity (K_X - c_XY Y, K_Y - c_XY X)")
    if v.get("abiotic_y"):
        parts.append("Y forced, not dynamic: Y(t+1) = 0.4 (1 + sin(2 pi t/50))")
    if v.get("abiotic_z"):
        parts.append("Z forced: Z <- Z + 0.02 Z cos(2 pi t/50)")
    return "; ".join(parts)


def cmd_models(args: argparse.Namespace) -> int:
    models = list_models()
    variants = [{"variant": k, "description": describe_variant(k)} for k in VARIANTS]
    if args.json:
        print_json({"models": models, "variants": variants})
        return 0
    table = pd.DataFrame(models).drop(columns="variants")
    print(table.to_string(index=False))
    print("\nVariants of Models 2-4 (--variant NAME):")
    width = max(len(k) for k in VARIANTS)
    for row in variants:
        print(f"  {row['variant']:<{width}}  {row['description']}")
    print("\nEvery parameter can be set with --param NAME=VALUE; noise form with --noise.")
    return 0


# --- simulate ------------------------------------------------------------------------------
def _summary_line(label: str, value: float, se: float | None = None) -> str:
    if se is None:
        return f"  {label:<14} {value:10.4f}"
    return f"  {label:<14} {value:10.4f}  +/- {1.96 * se:.4f} (95 %)"


def cmd_simulate(args: argparse.Namespace) -> int:
    from pdgc_core.core.simulate import simulate
    from pdgc_core.strategies.policies import parse_policy

    outputs = [Output("--out", args.out), Output("--trajectories", args.trajectories)]
    check_paths(outputs, policy_inputs([args.policy]))
    spec = model_from_args(args)
    policy = parse_policy(args.policy, spec)
    check_writable(args.out)
    check_writable(args.trajectories, "--trajectories")
    with progress_bar(args.episodes, "simulate", enabled=not args.quiet, unit="ep") as bar:
        result = simulate(
            spec,
            policy,
            args.episodes,
            args.seed,
            trajectories=args.trajectories is not None,
            chunk=SIMULATE_CHUNK,
            progress=bar.update,
        )
    episodes = result.episodes
    if args.out:
        write_csv(episodes, args.out)
    if args.trajectories:
        assert result.trajectories is not None
        write_csv(result.trajectories, args.trajectories)
    n = len(episodes)
    summary = {
        "model": spec.key,
        "variant": spec.variant,
        "policy": args.policy,
        "episodes": n,
        "seed": args.seed,
        **{f"mean_{c}": float(episodes[c].mean()) for c in ("reward", "harvest", "penalty", "length")},
        "survival": float(episodes["survived"].mean()),
        "se_reward": float(episodes["reward"].std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0,
    }
    if args.json:
        print_json(summary)
        return 0
    print(f"{spec.name}, policy {args.policy} ({policy.label}), {n} episodes, seed {args.seed}")
    print(_summary_line("reward", summary["mean_reward"], summary["se_reward"]))
    for key in ("harvest", "penalty", "length"):
        print(_summary_line(key, summary[f"mean_{key}"]))
    print(_summary_line("survival", summary["survival"]))
    for path, what in ((args.out, "episodes"), (args.trajectories, "trajectories")):
        if path:
            print(f"  {what} written to {path}")
    return 0


# --- tune ----------------------------------------------------------------------------------
def cmd_tune(args: argparse.Namespace) -> int:
    from pdgc_core.strategies.tuning import LABELS, grid_points, tune

    check_paths([Output("--out", args.out)])
    spec = model_from_args(args)
    check_writable(args.out)
    _, points = grid_points(spec, args.strategy, args.grid)
    with progress_bar(len(points), f"tune {args.strategy}", enabled=not args.quiet, unit="pt") as bar:
        result = tune(
            spec,
            args.strategy,
            grid=args.grid,
            episodes=args.episodes,
            seed=args.seed,
            n_jobs=args.jobs,
            progress=bar.update,
        )
    if args.out:
        write_csv(result.table, args.out)
    best = result.best_row
    if args.json:
        print_json(
            {
                "model": spec.key,
                "strategy": args.strategy,
                "best": result.best,
                "mean_reward": float(best["mean_reward"]),
                "survival": float(best["survival"]),
                "seconds": result.seconds,
            }
        )
        return 0
    where = ", ".join(f"{p} = {v:g}" for p, v in zip(result.params, result.best, strict=True))
    print(f"{spec.name}, {LABELS[args.strategy]}: best {where}")
    print(_summary_line("mean reward", float(best["mean_reward"]), float(best["se_reward"])))
    print(_summary_line("survival", float(best["survival"])))
    n_points = len(result.table)
    print(f"  {n_points} grid points x {args.episodes} episodes, seed {args.seed}, {result.seconds:.2f} s")
    if args.out:
        print(f"  grid written to {args.out}")
    return 0


# --- evaluate ------------------------------------------------------------------------------
def evaluation_rows(
    summary: pd.DataFrame, labels: Sequence[str], kinds: Sequence[str]
) -> list[dict[str, Any]]:
    """Summary rows as dicts: the contract keys first, then the rest."""
    from pdgc_core.strategies.evaluate import EVALUATION_COLUMNS

    rows = []
    for (_, row), label, kind in zip(summary.iterrows(), labels, kinds, strict=True):
        d = {k: native(row[k]) for k in summary.columns}
        d["policy"], d["kind"] = label, kind
        rows.append({**{k: d.pop(k) for k in EVALUATION_COLUMNS}, **d})
    return rows


def cmd_evaluate(args: argparse.Namespace) -> int:
    from pdgc_core.strategies.evaluate import evaluate
    from pdgc_core.strategies.policies import parse_policy

    check_paths([Output("--out", args.out)], policy_inputs(args.policy))
    spec = model_from_args(args)
    check_writable(args.out)
    twice = sorted({t for t in args.policy if args.policy.count(t) > 1})
    if twice:
        # each --policy is one row labelled by its text: a repeat would silently merge two rows
        raise ValueError(f"--policy {' and '.join(twice)} given more than once; each policy is one row")
    policies = {text: parse_policy(text, spec) for text in args.policy}
    summaries, episodes = [], []
    # one policy at a time for the progress bar; the seeds and the bootstrap resamples depend
    # only on (seed, episodes), so this is the same as one call with every policy
    with progress_bar(len(policies), "evaluate", enabled=not args.quiet, unit="policy") as bar:
        for text, policy in policies.items():
            ev = evaluate(spec, {text: policy}, args.episodes, args.seed, counting=args.counting)
            summaries.append(ev.summary)
            episodes.append(ev.episodes)
            bar.update(1)
    summary = pd.concat(summaries, ignore_index=True)
    if args.out:
        write_csv(pd.concat(episodes, ignore_index=True), args.out)
    rows = evaluation_rows(summary, list(policies), [p.label for p in policies.values()])
    if args.json:
        print_json(rows)
        return 0
    print(
        f"{spec.name}: {args.episodes} episodes, seed {args.seed}, {args.counting} counting "
        "(same episodes for every policy; 95 % bootstrap intervals)"
    )
    shown = pd.DataFrame(
        {
            "policy": [r["policy"] for r in rows],
            "reward": [f"{r['mean_reward']:.3f}" for r in rows],
            "95 % CI": [f"[{r['ci_low']:.3f}, {r['ci_high']:.3f}]" for r in rows],
            "harvest": [f"{r['mean_harvest']:.3f}" for r in rows],
            "penalty": [f"{r['mean_penalty']:.3f}" for r in rows],
            "length": [f"{r['mean_length']:.1f}" for r in rows],
            "survival": [f"{r['survival']:.3f}" for r in rows],
        }
    )
    print(shown.to_string(index=False))
    if args.out:
        print(f"episodes written to {args.out}")
    return 0


# --- bench ---------------------------------------------------------------------------------
def cmd_bench(args: argparse.Namespace) -> int:
    from pdgc_core.study.speed import format_report, run_bench

    result = run_bench(quick=args.quick, progress=not args.quiet and not args.json)
    if args.json:
        print_json(result)
    else:
        print(format_report(result))
    return 0


# --- the commands' arguments -------------------------------------------------------------------
def setup_models(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.set_defaults(func=cmd_models)


def setup_simulate(p: argparse.ArgumentParser) -> None:
    add_model_arguments(p)
    p.add_argument("--policy", required=True, metavar="SPEC", help="e.g. cmort:0.26,0.26 or cesc:0.38,0.52")
    add_episode_arguments(p)
    p.add_argument("--out", metavar="FILE.csv", help="write the per-episode table")
    p.add_argument("--trajectories", metavar="FILE.csv", help="write the per-step trajectory table")
    add_output_flags(p, "print the summary as JSON")
    p.set_defaults(func=cmd_simulate)


def setup_tune(p: argparse.ArgumentParser) -> None:
    from pdgc_core.strategies.tuning import STRATEGIES

    add_model_arguments(p)
    p.add_argument("--strategy", required=True, choices=STRATEGIES, help="the harvest rule to tune")
    p.add_argument("--grid", type=grid_int, metavar="N", help="points per axis (default: the study's grid)")
    add_episode_arguments(p, "episodes per grid point")
    p.add_argument("--jobs", type=positive_int, metavar="N", help="threads (default: up to 2)")
    p.add_argument("--out", metavar="GRID.csv", help="write the whole grid table")
    add_output_flags(p, "print the best point as JSON")
    p.set_defaults(func=cmd_tune)


def setup_evaluate(p: argparse.ArgumentParser) -> None:
    from pdgc_core.strategies.evaluate import COUNTINGS

    add_model_arguments(p)
    p.add_argument("--policy", required=True, action="append", metavar="SPEC", help="repeatable")
    add_episode_arguments(p, "episodes per policy (the same for all)")
    p.add_argument("--counting", choices=COUNTINGS, default="honest", help="honest (default) or study")
    p.add_argument("--out", metavar="FILE.csv", help="write the per-episode table of every policy")
    add_output_flags(p, "print a JSON list, one object per policy")
    p.set_defaults(func=cmd_evaluate)


def setup_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="smaller grids, a rough figure in seconds")
    add_output_flags(p, "print the measurements as JSON")
    p.set_defaults(func=cmd_bench)
