"""The algorithm screen: every DRL algorithm on a model at equal CPU budgets.

One task per (model, variant), each a sealed JSON row of the sweep base
(:class:`pdgc_core.study.sweeps.base.Sweep`). A variant (:data:`VARIANTS`) is an algorithm
of the registry with its default preset and, for the off-policy ones, a choice of the knobs
that set the cost of a step (``n_envs``, ``gradient_steps``). Each task trains its variant
from the sweep's seed until it has used the sweep's largest CPU budget (CPU seconds of the
task's process: training and its held-out scoring both count), scoring the deterministic
policy on held-out episodes (seed stream 2) about ``evals`` times along the way. The row keeps
the whole curve: steps, CPU seconds and held-out score at each check. The score of a variant
at a budget ``B`` is the best held-out score reached within ``B`` CPU seconds: the agent a
run of that budget keeps (:func:`budget_scores`). Only held-out episodes are used: the screen
chooses presets, and choices never see the evaluation stream.

CPU seconds depend on the machine and on what else runs on it; the steps behind each point
are exact, so a row's curve is reproducible in steps and its budget points up to the speed of
the machine (each row names its host).
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import make_model
from pdgc_core.study.sweeps.base import Sweep, SweepRows, refuse_repeats
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Runner, RunReport, Task, host

__all__ = [
    "MODELS",
    "SCREEN",
    "VARIANTS",
    "ScreenSettings",
    "Variant",
    "budget_scores",
    "load_screen",
    "run_screen_task",
    "screen_sweep",
    "screen_tasks",
]

MODELS = ("model4", "model1")


@dataclass(frozen=True)
class Variant:
    """An algorithm of the registry with preset overrides; ``rate`` is the expected training
    speed (environment steps per CPU second on the 2-core machine) that spaces the checks."""

    algo: str
    rate: float
    overrides: tuple[tuple[str, Any], ...] = ()
    why: str = ""


VARIANTS: Mapping[str, Variant] = {
    "ppo": Variant("ppo", 40_000, why="PPO, default preset (256 envs, 32-step rollouts)"),
    "sac": Variant("sac", 300, why="SAC, default preset: 64 envs, 8 gradient steps per VecEnv step"),
    "sac-256": Variant(
        "sac", 1_000, (("n_envs", 256),), "SAC with 256 envs: a quarter of the updates per transition"
    ),
    "sac-g2": Variant(
        "sac",
        1_000,
        (("gradient_steps", 2),),
        "SAC, 2 gradient steps per VecEnv step: 1 per 32 transitions",
    ),
    "sac-tf4": Variant(
        "sac",
        1_000,
        (("train_freq", 4),),
        "SAC, updates every 4th VecEnv step: 1 per 32 transitions",
    ),
    "sac-b128": Variant("sac", 600, (("batch_size", 128),), "SAC with minibatches of 128 (512 by default)"),
    "td3": Variant("td3", 400, why="TD3, default preset: 64 envs, 8 gradient steps per VecEnv step"),
    "tqc": Variant("tqc", 140, why="TQC, default preset: 64 envs, 8 gradient steps per VecEnv step"),
    "tqc-256": Variant(
        "tqc", 550, (("n_envs", 256),), "TQC with 256 envs: a quarter of the updates per transition"
    ),
    "recurrent-ppo": Variant("recurrent-ppo", 12_000, why="RecurrentPPO, default preset (LSTM of 64)"),
}


def _flag(default: Any, text: str, **more: Any) -> Any:
    return field(default=default, metadata={"help": text, **more})


@dataclass(frozen=True)
class ScreenSettings:
    """What makes a row this screen's row (its settings file's ``settings``, and every row's)."""

    seed: int = _flag(0, "training seed of every task (its held-out episodes follow from it)", low=0)
    budget: int = _flag(400, "CPU seconds each task trains for (its largest budget)")
    evals: int = _flag(40, "held-out checks over the budget at the variant's expected speed")
    eval_episodes: int = _flag(500, "held-out episodes per check")

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_int(self.seed, "seed", 0))
        for name in ("budget", "evals", "eval_episodes"):
            object.__setattr__(self, name, check_int(getattr(self, name), name, 1))


def task_key(model: str, variant: str) -> str:
    """``model4_sac-256``: filename-safe, sorted by model."""
    return f"{model}_{variant}"


def _variant(name: str) -> Variant:
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; choose one of {', '.join(VARIANTS)}")
    return VARIANTS[name]


def run_screen_task(*, model: str, variant: str, settings: dict[str, Any]) -> dict[str, Any]:
    """One task: ``variant`` trained on ``model`` for the sweep's CPU budget; one sealed row
    with its held-out curve."""
    from pdgc_core.rl import TrainSettings, train  # optional dependency: torch and stable-baselines3
    from pdgc_core.rl.algos.registry import algorithm_preset

    cfg = SCREEN.settings_from(settings, "the task's settings")
    var = _variant(variant)
    spec = make_model(model)
    preset = algorithm_preset(var.algo, "default", **dict(var.overrides))
    cap = int(var.rate * cfg.budget * 4)  # steps: the CPU budget ends the run long before
    every = max(1, int(var.rate * cfg.budget / cfg.evals))
    cpu: list[float] = []
    t0, cpu0 = time.perf_counter(), time.process_time()

    def on_eval(k: int, value: float) -> bool:
        cpu.append(round(time.process_time() - cpu0, 3))
        return cpu[-1] < cfg.budget

    with tempfile.TemporaryDirectory() as tmp:
        how = {"eval_every": every, "eval_episodes": cfg.eval_episodes}
        run = TrainSettings(cap, cfg.seed, preset, var.algo, **how)
        result = train(spec, run, Path(tmp) / "agent", on_eval=on_eval)
    curve = result.curve
    row = {
        "model": spec.key,
        "variant": variant,
        "algo": var.algo,
        "preset": preset.to_dict(),
        "steps": int(result.steps),
        "cpu_s": round(time.process_time() - cpu0, 3),
        "best": float(result.best_eval_reward),
        "budget_reached": bool(cpu and cpu[-1] >= cfg.budget),
        "curve_steps": [int(s) for s in curve["steps"]],
        "curve_cpu_s": cpu[: len(curve)],
        "curve_reward": [float(v) for v in curve["eval_mean_reward"]],
        "curve_ci95": [float(v) for v in curve["eval_ci95"]],
        "curve_survival": [float(v) for v in curve["eval_survival"]],
        "seconds": round(time.perf_counter() - t0, 3),
        "host": host(),
    }
    return SCREEN.seal(row, cfg)


def _check_curve(row: dict[str, Any], settings: Any) -> str | None:
    names = ("curve_steps", "curve_cpu_s", "curve_reward", "curve_ci95", "curve_survival")
    lengths = {len(row.get(n) or []) for n in names}
    if len(lengths) != 1 or 0 in lengths:
        return "its curve's columns are missing or of different lengths"
    return None


SCREEN = Sweep(
    kind="screen",
    settings=ScreenSettings,
    task_fn="pdgc_core.study.sweeps.screen:run_screen_task",
    identity=("model", "variant"),
    key=task_key,
    results=("best", "cpu_s", "steps"),
    order=("model", "variant"),
    check=_check_curve,
)


def screen_tasks(
    models: Sequence[str] = MODELS, variants: Sequence[str] = tuple(VARIANTS), settings: Any = None
) -> list[Task]:
    """One task per (model, variant), models first; repeats are refused naming the option."""
    settings = settings or ScreenSettings()
    keys = [make_model(m).key for m in models]
    refuse_repeats(list(models), "--models", lambda m: make_model(m).key)
    refuse_repeats(list(variants), "--variants")
    for name in variants:
        _variant(name)
    fixed = SCREEN.settings_dict(settings)

    def items() -> Any:
        for key in keys:
            for name in variants:
                yield {"model": key, "variant": name, "settings": fixed}

    return SCREEN.tasks(len(keys) * len(variants), items, "--models and --variants")


def screen_sweep(
    out_dir: str | os.PathLike[str],
    *,
    models: Sequence[str] = MODELS,
    variants: Sequence[str] = tuple(VARIANTS),
    settings: ScreenSettings | None = None,
    runner: Runner | None = None,
) -> RunReport:
    """Run every missing task of the screen into ``out_dir`` (resumable)."""
    settings = settings or ScreenSettings()
    tasks = screen_tasks(models, variants, settings)
    return SCREEN.run(out_dir, settings, tasks, runner or Runner())


def load_screen(out_dir: str | os.PathLike[str]) -> SweepRows:
    """The rows of a screen folder that belong to it, and those left out (file name -> why)."""
    return SCREEN.load(out_dir)


def budget_scores(table: pd.DataFrame, budgets: Sequence[float]) -> pd.DataFrame:
    """Each row's best held-out score within each CPU budget (NaN before its first check),
    the steps it took to get there, and whether the run reached that budget at all."""
    out = []
    for _, row in table.iterrows():
        cpu, reward = np.asarray(row["curve_cpu_s"], float), np.asarray(row["curve_reward"], float)
        steps = np.asarray(row["curve_steps"], float)
        for b in budgets:
            within = cpu <= b
            best = int(np.argmax(np.where(within, reward, -np.inf))) if within.any() else None
            out.append(
                {
                    "model": row["model"],
                    "variant": row["variant"],
                    "algo": row["algo"],
                    "budget": float(b),
                    "best": math.nan if best is None else float(reward[best]),
                    "best_steps": math.nan if best is None else float(steps[best]),
                    "steps_in_budget": float(steps[within].max()) if within.any() else 0.0,
                    "reached": bool(cpu.max() >= b),
                }
            )
    return pd.DataFrame(out)
