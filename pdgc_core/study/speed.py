"""Speed benchmark: the batched simulator against a per-episode loop, and the Model 3 grids.

``pdgc bench`` runs :func:`run_bench` and prints :func:`format_report`. The targets
(benchmarks/README.md): both full Model 3 grids (CEsc and CMort, 51 x 51 points x 100
episodes x 200 steps) in <= 4 s wall on a 2-core machine, and the batched simulator
>= 1000x a plain per-episode Python loop, per core.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numba
import numpy as np

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.envs import FisheryEnv
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import simulate
from pdgc_core.strategies.policies import Policy, parse_policy
from pdgc_core.strategies.tuning import grid_points, tune
from pdgc_core.utils.lazy import MissingExtra, needs_extras
from pdgc_core.utils.progress import progress_bar

__all__ = ["GRID_TARGET_SECONDS", "SPEEDUP_TARGET", "format_report", "loop_throughput", "run_bench"]

GRID_TARGET_SECONDS = 4.0
SPEEDUP_TARGET = 1000.0
BENCH_MODEL = "model3"
BENCH_POLICY = "cesc:0.44,0.46"  # state-dependent, near the tuned optimum


def loop_throughput(spec: ModelSpec, policy: Policy, n_episodes: int, seed: int = 0) -> dict[str, float]:
    """Steps per second of a plain loop: one env episode at a time, one policy call per step."""
    env = FisheryEnv(spec)
    steps = 0
    start = time.perf_counter()
    for s in episode_seeds(seed, n_episodes):
        env.reset(seed=s)
        done = False
        while not done:
            action = policy(env.population[None, :])[0]
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            steps += 1
    seconds = time.perf_counter() - start
    return {"episodes": n_episodes, "steps": steps, "seconds": seconds, "steps_per_s": steps / seconds}


def batched_throughput(spec: ModelSpec, policy: Policy, n_episodes: int, seed: int = 0) -> dict[str, float]:
    """Steps per second of :func:`simulate` (one thread) over ``n_episodes`` at once."""
    start = time.perf_counter()
    table = simulate(spec, policy, n_episodes, seed).episodes
    seconds = time.perf_counter() - start
    steps = int(table["length"].sum())
    return {"episodes": n_episodes, "steps": steps, "seconds": seconds, "steps_per_s": steps / seconds}


def _ppo_throughput(quick: bool) -> dict[str, Any] | None:
    """PPO training throughput (:mod:`pdgc_core.rl.throughput`); None without the RL extra."""
    try:
        with needs_extras("the PPO benchmark"):
            from pdgc_core.rl.throughput import algorithm_throughput, ppo_throughput
    except MissingExtra:
        return None
    return {**ppo_throughput(quick=quick), "algorithms": algorithm_throughput(quick=quick)}


def run_bench(
    quick: bool = False,
    *,
    progress: bool = False,
    n_jobs: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Measure everything in one run; returns a JSON-friendly dict.

    ``quick`` shrinks the work (21 x 21 grids, fewer episodes) for a rough figure in a
    few seconds; the full run takes the paper's grids. Numba's compile is kept out of the
    timings by a warm-up on tiny problems first.
    """
    spec = make_model(BENCH_MODEL)
    policy = parse_policy(BENCH_POLICY, spec)
    grid = 21 if quick else None
    episodes = 100
    loop_episodes, batch_episodes = (5, 2_000) if quick else (20, 20_000)
    n_jobs = n_jobs or min(2, os.cpu_count() or 1)

    # warm-up: compile (or load from cache) the kernel and touch every code path once
    loop_throughput(spec, policy, 1, seed)
    simulate(spec, policy, 2, seed)
    for strategy in ("cesc", "cmort"):
        tune(spec, strategy, grid=2, episodes=2, seed=seed, n_jobs=n_jobs)

    with progress_bar(4, "bench", enabled=progress) as bar:
        loop = loop_throughput(spec, policy, loop_episodes, seed)
        bar.update(1)
        batched = batched_throughput(spec, policy, batch_episodes, seed)
        bar.update(1)
        seconds = {}
        for strategy in ("cesc", "cmort"):
            result = tune(spec, strategy, grid=grid, episodes=episodes, seed=seed, n_jobs=n_jobs)
            seconds[strategy] = result.seconds
            bar.update(1)

    points = len(grid_points(spec, "cesc", grid)[1])
    nominal = points * episodes * spec.max_steps
    total = seconds["cesc"] + seconds["cmort"]
    grid_rate = 2 * nominal / total / n_jobs
    return {
        "machine": {
            "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
        },
        "quick": quick,
        "simulator": {
            "model": spec.key,
            "policy": BENCH_POLICY,
            "loop": loop,
            "batched": batched,
            "speedup_per_core": batched["steps_per_s"] / loop["steps_per_s"],
            "target_speedup": SPEEDUP_TARGET,
        },
        "grids": {
            "model": spec.key,
            "points": points,
            "episodes": episodes,
            "steps": spec.max_steps,
            "nominal_steps_per_grid": nominal,
            "threads": n_jobs,
            "cesc_seconds": seconds["cesc"],
            "cmort_seconds": seconds["cmort"],
            "total_seconds": total,
            "target_seconds": GRID_TARGET_SECONDS if grid is None else None,
            "steps_per_s_per_core": grid_rate,
            "speedup_per_core_vs_loop": grid_rate / loop["steps_per_s"],
        },
        "ppo": _ppo_throughput(quick),
    }


def _verdict(ok: bool) -> str:
    return "meets target" if ok else "MISSES target"


def _algorithm_lines(algos: dict[str, dict[str, float]]) -> list[str]:
    """Training steps/s of each algorithm, our VecEnv beside SB3's DummyVecEnv (one run)."""
    if not algos:
        return []
    first = next(iter(algos.values()))
    lines = [
        "",
        f"Training throughput by algorithm ({first['n_envs']} environments, {first['steps']} steps):",
    ]
    lines.append(f"  {'algorithm':<14} {'VecEnv':>10} {'DummyVecEnv':>12} {'speedup':>8}  (steps/s)")
    for algo, r in algos.items():
        lines.append(
            f"  {algo:<14} {r['vecenv_steps_per_s']:>10,.0f} {r['dummyvecenv_steps_per_s']:>12,.0f} "
            f"{r['speedup']:>7.2f}x"
        )
    return lines


def format_report(result: dict[str, Any]) -> str:
    """A readable report of :func:`run_bench`'s dict."""
    m, s, g = result["machine"], result["simulator"], result["grids"]
    loop, batched = s["loop"], s["batched"]
    lines = [
        f"pdgc bench{' --quick' if result['quick'] else ''}: {m['cpus']} CPUs, "
        f"Python {m['python']}, numpy {m['numpy']}, numba {m['numba']}",
        "",
        f"Simulator, {s['model']}, policy {s['policy']} (one thread each):",
        f"  per-episode loop   {loop['steps_per_s']:>14,.0f} steps/s  "
        f"({loop['episodes']} episodes, {loop['steps']:,} steps, {loop['seconds']:.2f} s)",
        f"  batched simulate   {batched['steps_per_s']:>14,.0f} steps/s  "
        f"({batched['episodes']:,} episodes, {batched['steps']:,} steps, {batched['seconds']:.2f} s)",
        f"  speedup per core   {s['speedup_per_core']:>14,.0f} x  "
        f"({_verdict(s['speedup_per_core'] >= s['target_speedup'])} >= {s['target_speedup']:,.0f} x)",
        "",
        f"Grid tuning, {g['model']}, {g['points']:,} points x {g['episodes']} episodes x {g['steps']} steps "
        f"({g['nominal_steps_per_grid'] / 1e6:.0f} M steps each), {g['threads']} threads:",
        f"  CEsc grid          {g['cesc_seconds']:>8.2f} s",
        f"  CMort grid         {g['cmort_seconds']:>8.2f} s",
        f"  both               {g['total_seconds']:>8.2f} s"
        + (
            f"  ({_verdict(g['total_seconds'] <= g['target_seconds'])} <= {g['target_seconds']:g} s)"
            if g["target_seconds"] is not None
            else "  (quick grids; the target applies to the full grids)"
        ),
        f"  per core           {g['steps_per_s_per_core']:>14,.0f} steps/s "
        f"= {g['speedup_per_core_vs_loop']:,.0f} x the per-episode loop",
    ]
    ppo = result.get("ppo")
    lines.append("")
    if ppo is None:
        lines.append("PPO throughput: not measured (needs the RL extra: torch and stable-baselines3)")
    else:
        lines.append("PPO throughput:")
        algos = ppo.get("algorithms") or {}
        ppo = {k: v for k, v in ppo.items() if k != "algorithms"}
        width = max(len(str(k)) for k in ppo) if ppo else 0
        lines.extend(f"  {k:<{width}}  {v}" for k, v in ppo.items())
        lines.extend(_algorithm_lines(algos))
    return "\n".join(lines)
