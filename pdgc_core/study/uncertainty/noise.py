"""The noise sweep of issue 20: every strategy under measurement or implementation error.

One task per (model, noise level, strategy), each a JSON row written by the resumable runner
(:func:`pdgc_core.utils.runner.run_tasks`). A noise level is a pair ``(s_m, s_i)``:
measurement error alone (``s_i = 0``) or implementation error alone (``s_m = 0``). Each
task tunes or trains its strategy under its own noise (policies act on the estimates), then
scores it on the same ``eval_episodes`` episodes as every other task: the process noise of
an episode is the same at every noise level (common random numbers), so differences between
levels are the noise's doing, not the draw's.

Strategies (:data:`STRATEGIES`):

* ``cesc``, ``cmort``, ``precautionary``: the classical rules tuned on the grid under the noise;
* ``cesc_fixed``: CEsc tuned without noise, applied to the noisy estimates (the rule a manager
  who ignores the noise would use; the gap to ``cesc`` is the value of re-tuning);
* ``ppo``: PPO trained under the noise for ``train_steps`` steps;
* ``ppo_stack``: PPO that sees the last ``stack`` estimates (the filtering learner), when
  :mod:`pdgc_core.rl` offers it;
* ``optimal``: the DP policy. Under implementation error alone the problem is an MDP and
  the DP (of :mod:`pdgc_core.optimal`) takes the expectation over the action noise; under
  measurement error it is a POMDP and the row is the certainty-equivalent policy: the
  noiseless optimum applied to the estimate (not the POMDP's optimum).
"""

from __future__ import annotations

import importlib
import json
import math
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import check_noise_level, make_model
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.tuning import tune
from pdgc_core.utils.files import sha256_bytes
from pdgc_core.utils.runner import RunReport, Task, host, load_rows, run_tasks

__all__ = [
    "LABELS",
    "LEVELS",
    "STRATEGIES",
    "NoiseSettings",
    "load_noise_table",
    "noise_levels",
    "noise_sweep",
    "noise_tasks",
    "run_noise_task",
    "summarise_noise",
]

NOISE_VALUES = (0.0, 0.05, 0.1, 0.2, 0.3)
STRATEGIES = ("cesc", "cesc_fixed", "cmort", "precautionary", "ppo", "ppo_stack", "optimal")
LABELS = {
    "cesc": "CEsc",
    "cesc_fixed": "CEsc (tuned without noise)",
    "cmort": "CMort",
    "precautionary": "Precautionary",
    "ppo": "PPO",
    "ppo_stack": "PPO (last k estimates)",
    "optimal": "Optimal (DP; CE under measurement error)",
}
SCHEMA = 1
SWEEP_FILE = "_noise_sweep.json"  # not the stability sweep's _sweep.json: the two kinds stay apart


def noise_levels(values: Sequence[float] = NOISE_VALUES) -> list[tuple[float, float]]:
    """Measurement error alone, then implementation error alone: ``(s_m, s_i)`` pairs, (0, 0) once."""
    levels = [(float(v), 0.0) for v in values]
    return levels + [(0.0, float(v)) for v in values if v > 0]


LEVELS = noise_levels()


@dataclass(frozen=True)
class NoiseSettings:
    """What makes a row this sweep's row (recorded in ``_sweep.json`` and in every row)."""

    seed: int = 0
    eval_episodes: int = 1000
    tune_episodes: int = 100
    tune_grid: int | None = None  # None: the study's grids (101 or 51 x 51; 11 for precautionary)
    train_steps: int = 300_000
    train_eval_episodes: int = 100  # held-out episodes per score while training (keeps the best)
    preset: str = "default"
    stack: int = 4  # estimates the filtering learner sees
    dp_grid: tuple[int, ...] | None = None  # None: the DP's default grid

    def __post_init__(self) -> None:
        for name in ("eval_episodes", "tune_episodes", "train_steps", "train_eval_episodes", "stack"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")

    def digest(self) -> str:
        return sha256_bytes(json.dumps(asdict(self), sort_keys=True).encode())[:16]


def task_key(model: str, s_m: float, s_i: float, strategy: str) -> str:
    """``model3_m0.10_i0.00_cesc``: filename-safe and sorted by model, then level."""
    return f"{model}_m{s_m:.2f}_i{s_i:.2f}_{strategy}"


def _policy_for(strategy: str, spec: Any, settings: NoiseSettings, seed: int) -> tuple[Any, dict[str, Any]]:
    """The strategy's policy for ``spec`` (tuned, trained or solved under its noise), and notes."""
    if strategy in ("cesc", "cmort", "precautionary", "cesc_fixed"):
        kind = "cesc" if strategy == "cesc_fixed" else strategy
        on = make_model(spec, obs_noise=0.0, impl_noise=0.0) if strategy == "cesc_fixed" else spec
        tuned = tune(on, kind, grid=settings.tune_grid, episodes=settings.tune_episodes, seed=seed, n_jobs=1)
        notes = {f"param_{p}": float(v) for p, v in zip(tuned.params, tuned.best, strict=True)}
        return tuned.policy(spec), notes
    if strategy in ("ppo", "ppo_stack"):
        from pdgc_core.rl import train  # optional dependency: torch and stable-baselines3

        extra: dict[str, Any] = {}
        if strategy == "ppo_stack":
            extra["stack"] = settings.stack
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp) / "ppo"
            extra["eval_episodes"] = settings.train_eval_episodes
            result = train(spec, settings.train_steps, seed, folder, settings.preset, **extra)
            policy = result.policy  # loaded from the folder before it goes
        return policy, {"train_steps": int(result.steps), "best_steps": int(result.best_steps)}
    if strategy == "optimal":
        from pdgc_core.optimal import OptimalPolicy, solve

        solver = importlib.import_module(
            "pdgc_core.optimal.solve"
        )  # the module (the package exports the function)
        if spec.impl_noise > 0 and not getattr(solver, "HANDLES_IMPL_NOISE", False):
            # a row made by a DP that ignores the action noise would be mislabelled as the optimum
            raise ValueError(
                "the DP of this checkout ignores implementation error (pdgc_core.optimal.solve."
                "HANDLES_IMPL_NOISE is not set): this task waits for it"
            )

        # measurement error: the certainty-equivalent policy, the optimum of the model without it
        target = make_model(spec, obs_noise=0.0)
        grid = list(settings.dp_grid) if settings.dp_grid else None
        solution = solve(target, grid=grid, threads=1)
        return OptimalPolicy(solution), {"dp_seconds": round(solution.seconds, 3)}
    raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")


def run_noise_task(
    *, model: str, obs_noise: float, impl_noise: float, strategy: str, settings: dict[str, Any]
) -> dict[str, Any]:
    """One task: the strategy under noise ``(obs_noise, impl_noise)`` on ``model``, scored on the
    sweep's common evaluation episodes; one JSON row."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    cfg = NoiseSettings(
        **{**settings, "dp_grid": tuple(settings["dp_grid"]) if settings.get("dp_grid") else None}
    )
    spec = make_model(model, obs_noise=obs_noise, impl_noise=impl_noise)
    policy, notes = _policy_for(strategy, spec, cfg, cfg.seed)
    ev = evaluate(spec, {LABELS[strategy]: policy}, cfg.eval_episodes, seed=cfg.seed + 1)
    r = ev.summary.iloc[0]
    return {
        "schema": SCHEMA,
        "model": spec.key,
        "obs_noise": float(obs_noise),
        "impl_noise": float(impl_noise),
        "strategy": strategy,
        "label": LABELS[strategy],
        "mean_reward": float(r["mean_reward"]),
        "ci_low": float(r["ci_low"]),
        "ci_high": float(r["ci_high"]),
        "sd_reward": float(r["sd_reward"]),
        "survival": float(r["survival"]),
        "episodes": int(cfg.eval_episodes),
        **notes,
        "settings_digest": cfg.digest(),
        "seconds": round(time.perf_counter() - t0, 3),
        "cpu_seconds": round(time.process_time() - cpu0, 3),
        "host": host(),
    }


def noise_tasks(
    models: Sequence[str] = ("model1", "model3", "model4"),
    levels: Sequence[tuple[float, float]] = LEVELS,
    strategies: Sequence[str] = STRATEGIES,
    settings: NoiseSettings | None = None,
) -> list[Task]:
    """One :class:`~pdgc_core.utils.runner.Task` per (model, level, strategy)."""
    settings = settings or NoiseSettings()
    tasks = []
    for model in models:
        key = make_model(model).key
        for s_m, s_i in levels:
            check_noise_level("obs_noise", s_m), check_noise_level("impl_noise", s_i)
            for strategy in strategies:
                if strategy not in STRATEGIES:
                    raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")
                kwargs = {
                    "model": key,
                    "obs_noise": float(s_m),
                    "impl_noise": float(s_i),
                    "strategy": strategy,
                    "settings": json.loads(json.dumps(asdict(settings))),
                }
                tasks.append(
                    Task(
                        task_key(key, s_m, s_i, strategy),
                        "pdgc_core.study.uncertainty.noise:run_noise_task",
                        kwargs,
                    )
                )
    return tasks


def _reject(settings: NoiseSettings):
    def reject(task: Task, row: dict) -> str | None:
        if row.get("settings_digest") != settings.digest():
            return "other settings"
        want = task.kwargs
        if (row.get("model"), row.get("obs_noise"), row.get("impl_noise"), row.get("strategy")) != (
            want["model"],
            want["obs_noise"],
            want["impl_noise"],
            want["strategy"],
        ):
            return "another task's row"
        if not all(
            isinstance(row.get(k), (int, float)) and math.isfinite(row[k])
            for k in ("mean_reward", "survival")
        ):
            return "results missing"
        return None

    return reject


def noise_sweep(
    out_dir: str | os.PathLike[str],
    *,
    models: Sequence[str] = ("model1", "model3", "model4"),
    levels: Sequence[tuple[float, float]] = LEVELS,
    strategies: Sequence[str] = STRATEGIES,
    settings: NoiseSettings | None = None,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
) -> RunReport:
    """Run every missing task of the sweep into ``out_dir`` (resumable: rows there are kept
    when they are this sweep's). ``_noise_sweep.json`` records the settings; another sweep's
    folder is refused."""
    from pdgc_core.utils.files import atomic_write

    settings = settings or NoiseSettings()
    out = Path(out_dir)
    meta = out / SWEEP_FILE
    if (out / "_sweep.json").is_file():
        raise ValueError(f"{out} holds a stability sweep (_sweep.json); give the noise sweep its own folder")
    mine = {"kind": "pdgc noise sweep", "schema": SCHEMA, "settings": asdict(settings)}
    mine = json.loads(json.dumps(mine))
    if meta.is_file():
        there = json.loads(meta.read_text())
        if there != mine:
            raise ValueError(f"{out} holds a noise sweep with other settings ({meta}); use another folder")
    else:
        out.mkdir(parents=True, exist_ok=True)
        text = json.dumps(mine, indent=2)
        atomic_write(meta, lambda tmp: tmp.write_text(text))
    tasks = noise_tasks(models, levels, strategies, settings)
    return run_tasks(
        tasks,
        out,
        backend=backend,
        workers=workers,
        address=address,
        progress=progress,
        reject=_reject(settings),
    )


def load_noise_table(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Every row of a sweep folder, one line per (model, level, strategy)."""
    rows = [r for r in load_rows(out_dir) if r.get("schema") == SCHEMA]
    if not rows:
        raise ValueError(f"no noise-sweep rows in {out_dir}")
    table = pd.DataFrame(rows)
    table["source"] = np.where(table["impl_noise"] > 0, "implementation", "measurement")
    table.loc[(table["obs_noise"] == 0) & (table["impl_noise"] == 0), "source"] = "none"
    return table.sort_values(["model", "strategy", "obs_noise", "impl_noise"], ignore_index=True)


def summarise_noise(table: pd.DataFrame) -> pd.DataFrame:
    """Loss against each noise: each (model, strategy)'s mean reward minus its own at zero noise,
    and the strategy's rank among those scored at that level (1 = best)."""
    out = table.copy()
    zero = out[(out["obs_noise"] == 0) & (out["impl_noise"] == 0)].set_index(["model", "strategy"])[
        "mean_reward"
    ]
    out["loss"] = [
        zero.get((m, s), np.nan) - r
        for m, s, r in zip(out["model"], out["strategy"], out["mean_reward"], strict=True)
    ]
    out["rank"] = out.groupby(["model", "obs_noise", "impl_noise"])["mean_reward"].rank(
        ascending=False, method="min"
    )
    return out
