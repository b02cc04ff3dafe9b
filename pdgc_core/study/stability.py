"""Stability analysis (paper Sec. 4): does the DRL advantage survive perturbed parameters?

For each perturbation strength ``sigma_param``, draw parameter sets in which every dynamic
parameter P becomes ``(1 + g_P) P`` with ``g_P ~ N(0, sigma_param^2)``; for each set tune
CEsc, train PPO, smooth it with a GP, and evaluate all three on the same episodes. The
result is one row per (strength, set) with the mean rewards and the differences
DRL - CEsc; :func:`summarise` gives their mean and standard deviation per strength.

Each (strength, set) is one task of :mod:`pdgc_core.utils.runner` (:func:`run_set`), seeded by
the strength, the set and the sweep's seed alone, so a row is the same on one worker,
many, or a Ray cluster, and a sweep folder resumes where it stopped
(:func:`stability_sweep`, ``pdgc stability``).
"""

from __future__ import annotations

import inspect
import json
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.streams import Stream
from pdgc_core.strategies.evaluate import bootstrap_ci, evaluate
from pdgc_core.strategies.tuning import tune
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.runner import RunReport, Task, host, load_rows, run_tasks

__all__ = [
    "DYNAMIC_PARAMS",
    "STUDY_SIGMAS",
    "SweepMismatch",
    "load_table",
    "perturb",
    "profile_sweep",
    "run_set",
    "set_seeds",
    "stability_analysis",
    "stability_sweep",
    "stability_tasks",
    "summarise",
    "summary_numbers",
    "sweep_settings",
    "task_key",
]

# The parameters of the paper's equations; noise strengths and alpha stay fixed.
DYNAMIC_PARAMS = {
    "may": ("r", "K", "beta", "c"),
    "three_species": ("r_X", "K_X", "r_Y", "K_Y", "beta", "c", "c_XY", "b", "D", "d_Z"),
}


def perturb(spec: ModelSpec, sigma_param: float, rng: np.random.Generator) -> dict[str, float]:
    """One perturbed parameter set. A factor ``1 + g`` at or below zero (a 5-sigma event
    at sigma 0.2) is redrawn, since a negative rate or capacity is no model at all."""
    if not np.isfinite(sigma_param) or sigma_param < 0:
        raise ValueError(f"sigma_param must be a finite number >= 0, got {sigma_param!r}")
    out = {}
    for name in DYNAMIC_PARAMS[spec.growth]:
        factor = 0.0
        while factor <= 0.0:
            factor = 1.0 + sigma_param * rng.standard_normal()
        out[name] = spec.params[name] * factor
    return out


SWEEP_FILE = "_sweep.json"  # the sweep's settings, beside its rows (no task key starts with _)
TASK_FN = "pdgc_core.study.stability:run_set"
STUDY_SIGMAS = (0.04, 0.08, 0.12, 0.16, 0.20)
STRATEGIES = ("CEsc", "PPO", "PPO+GP")


def _strength_key(sigma_param: float) -> int:
    """The strength in millionths: the integer that seeds depend on (not its list position)."""
    sigma = float(sigma_param)
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"sigma_param must be a finite number >= 0, got {sigma_param!r}")
    return round(sigma * 1_000_000)


def set_seeds(sigma_param: float, set_index: int, seed: int = 0) -> tuple[np.random.Generator, int]:
    """The perturbation generator and the integer seed (tuning, training, GP, evaluation)
    of one parameter set; they depend on (strength, set, sweep seed) alone."""
    if isinstance(set_index, bool) or int(set_index) != set_index or set_index < 0:
        raise ValueError(f"set must be an integer >= 0, got {set_index!r}")
    key = (Stream.PERTURBATION, _strength_key(sigma_param), int(set_index))
    base = np.random.SeedSequence(int(seed), spawn_key=key)
    perturb_seq, run_seq = base.spawn(2)
    return np.random.default_rng(perturb_seq), int(run_seq.generate_state(1)[0] >> 1)


def task_key(sigma_param: float, set_index: int) -> str:
    return f"sigma{float(sigma_param):.4f}_set{int(set_index):03d}"


def run_set(
    *,
    model: str = "model4",
    sigma_param: float,
    set: int,
    seed: int = 0,
    train_steps: int = 1_200_000,
    eval_episodes: int = 100,
    tune_grid: int | None = None,
    tune_episodes: int = 100,
    preset: str = "default",
    gp_axis: int = 51,
    gp_window: int = 5,
) -> dict[str, Any]:
    """One task of the sweep: perturb ``model``, tune CEsc, train PPO, smooth it with a GP
    and score the three on the same ``eval_episodes`` episodes; one JSON row."""
    from pdgc_core.rl import fit_gp, train  # optional dependency: torch and stable-baselines3

    t0, cpu0 = time.perf_counter(), time.process_time()
    base = make_model(model)  # the task's door: its arguments carry the model's name
    rng, run_seed = set_seeds(sigma_param, set, seed)
    params = perturb(base, float(sigma_param), rng)
    spec = make_model(base, **params)  # a change of the resolved model, no name looked up
    clock = {}
    tuned = tune(spec, "cesc", grid=tune_grid, episodes=tune_episodes, seed=run_seed, n_jobs=1)
    clock["tune"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        ppo = train(spec, steps=train_steps, seed=run_seed, out_dir=Path(tmp) / "ppo", preset=preset).policy
    clock["train"] = time.perf_counter() - t0 - sum(clock.values())
    gp, _ = fit_gp(spec, ppo, seed=run_seed, n_axis=gp_axis, n_window=gp_window)
    clock["gp"] = time.perf_counter() - t0 - sum(clock.values())
    policies = {"CEsc": tuned.policy(spec), "PPO": ppo, "PPO+GP": gp}
    ev = evaluate(spec, policies, eval_episodes, seed=run_seed + 1)
    clock["eval"] = time.perf_counter() - t0 - sum(clock.values())
    row: dict[str, Any] = {
        "model": base.key,
        "sigma_param": float(sigma_param),
        "set": int(set),
        "seed": int(seed),
        "run_seed": run_seed,
        **{f"param_{k}": float(v) for k, v in params.items()},
        **{f"cesc_{p}": float(v) for p, v in zip(tuned.params, tuned.best, strict=True)},
    }
    summary = ev.summary.set_index("policy")
    for label in STRATEGIES:
        r = summary.loc[label]
        row[label] = float(r["mean_reward"])
        row[f"{label}_ci_low"] = float(r["ci_low"])
        row[f"{label}_ci_high"] = float(r["ci_high"])
        row[f"{label}_survival"] = float(r["survival"])
    # paired differences: the same episodes and the same bootstrap resamples for each
    scores = ev.episodes.pivot(index="episode", columns="policy", values="score")
    boot = np.random.default_rng(np.random.SeedSequence(run_seed, spawn_key=(Stream.STABILITY_BOOTSTRAP,)))
    idx = boot.integers(0, eval_episodes, size=(2000, eval_episodes))
    for label in ("PPO", "PPO+GP"):
        d = (scores[label] - scores["CEsc"]).to_numpy()
        lo, hi = bootstrap_ci(d, idx)
        row[f"diff_{label}"] = float(d.mean())
        row[f"diff_{label}_ci_low"] = lo
        row[f"diff_{label}_ci_high"] = hi
    row.update(
        train_steps=int(train_steps),
        eval_episodes=int(eval_episodes),
        tune_grid=tune_grid,
        tune_episodes=int(tune_episodes),
        preset=preset,
        gp_axis=int(gp_axis),
        gp_window=int(gp_window),
        **{f"seconds_{k}": round(v, 3) for k, v in clock.items()},
        seconds=round(time.perf_counter() - t0, 3),
        cpu_seconds=round(time.process_time() - cpu0, 3),
        host=host(),
    )
    return row


def stability_tasks(
    model: str | ModelSpec = "model4",
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int = 100,
    seed: int = 0,
    **budgets: Any,
) -> list[Task]:
    """One :class:`~pdgc_core.utils.runner.Task` per (strength, set); ``budgets`` are the keyword
    arguments of :func:`run_set` (``train_steps``, ``eval_episodes``, ``gp_axis``, ...)."""
    return _tasks(_sweep_model(model), sigmas, n_sets, seed, budgets)


def _sweep_model(model: str | ModelSpec) -> ModelSpec:
    """The sweep's door: tasks carry the model's name, so a base Model 1-4 only."""
    spec = make_model(model)
    if spec.variant is not None or spec.overrides:
        raise ValueError(
            f"the stability sweep perturbs the base Models 1-4 only, not {spec.name} with {spec.to_dict()}"
        )
    return spec


def _tasks(
    spec: ModelSpec, sigmas: Sequence[float], n_sets: int, seed: int, budgets: dict[str, Any]
) -> list[Task]:
    if isinstance(n_sets, bool) or int(n_sets) != n_sets or n_sets < 1:
        raise ValueError(f"n_sets must be an integer >= 1, got {n_sets!r}")
    sigmas = [float(s) for s in sigmas]
    if not sigmas:
        raise ValueError("give at least one perturbation strength")
    keys = [_strength_key(s) for s in sigmas]
    if len(set(keys)) != len(keys):
        raise ValueError(f"perturbation strengths repeat: {sigmas}")
    unknown = set(budgets) - set(inspect.signature(run_set).parameters)
    if unknown:
        raise ValueError(f"unknown stability settings: {', '.join(sorted(unknown))}")
    _check_budgets(budgets)
    return [
        Task(
            task_key(s, j),
            TASK_FN,
            {"model": spec.key, "sigma_param": s, "set": j, "seed": int(seed), **budgets},
        )
        # Set-major order: a sweep stopped part-way has sets at every strength.
        for j in range(int(n_sets))
        for s in sigmas
    ]


class SweepMismatch(ValueError):
    """The folder holds a sweep with other settings."""


def _check_budgets(budgets: dict[str, Any]) -> None:
    """Refuse bad budgets here, before any task starts (one line, not one failure per task)."""
    lowest = {"train_steps": 1, "eval_episodes": 2, "tune_episodes": 1, "gp_axis": 2, "gp_window": 1}
    for name, low in lowest.items():
        v = budgets.get(name)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < low):
            raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    grid = budgets.get("tune_grid")
    if grid is not None and (isinstance(grid, bool) or not isinstance(grid, int) or grid < 2):
        raise ValueError(f"tune_grid must be an integer >= 2 or None, got {grid!r}")
    if "preset" in budgets:
        from pdgc_core.rl.presets import get_preset

        get_preset(budgets["preset"])


def stability_sweep(
    out_dir: str | os.PathLike[str],
    model: str | ModelSpec = "model4",
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int = 100,
    seed: int = 0,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    **budgets: Any,
) -> RunReport:
    """Run (or resume) the sweep in ``out_dir``: one ``<key>.json`` row per finished task.

    The settings that change a row (model, seed, budgets) are recorded in ``_sweep.json``;
    resuming a folder with other settings is refused. More strengths or sets may be added.
    """
    run = {"backend": backend, "workers": workers, "address": address, "progress": progress}
    return _sweep(Path(out_dir), _sweep_model(model), sigmas, n_sets, seed, run, budgets)


def _sweep(
    out: Path,
    spec: ModelSpec,
    sigmas: Sequence[float],
    n_sets: int,
    seed: int,
    run: dict[str, Any],
    budgets: dict[str, Any],
) -> RunReport:
    tasks = _tasks(spec, sigmas, n_sets, seed, budgets)
    settings = {"model": spec.key, "seed": int(seed), **_defaults(), **budgets}
    recorded = out / SWEEP_FILE
    if recorded.is_file():
        before = json.loads(recorded.read_text()).get("settings")
        if before != json.loads(json.dumps(settings)):
            raise SweepMismatch(
                f"{out} holds a sweep with other settings ({_diff(before, settings)}); "
                "choose another --out folder"
            )
    else:
        text = json.dumps({"task": TASK_FN, "settings": settings}, indent=2)
        atomic_write(recorded, lambda p: p.write_text(text + "\n"))
    return run_tasks(tasks, out, **run)


def _defaults() -> dict[str, Any]:
    skip = {"model", "sigma_param", "set", "seed"}
    return {k: p.default for k, p in inspect.signature(run_set).parameters.items() if k not in skip}


def _diff(before: Any, now: dict[str, Any]) -> str:
    if not isinstance(before, dict):
        return "unreadable _sweep.json"
    keys = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
    return ", ".join(f"{k} {before.get(k)!r} there, {now.get(k)!r} here" for k in keys)


def load_table(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Every finished row of a sweep folder, one per (strength, set), sorted."""
    rows = [r for r in load_rows(out_dir) if "sigma_param" in r and "set" in r]
    if not rows:
        raise ValueError(f"no finished stability rows in {out_dir}")
    return pd.DataFrame(rows).sort_values(["sigma_param", "set"]).reset_index(drop=True)


def stability_analysis(
    model: str | ModelSpec = "model4",
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int = 100,
    seed: int = 0,
    *,
    out_dir: str | os.PathLike[str] | None = None,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = False,
    **budgets: Any,
) -> pd.DataFrame:
    """The sweep's table (one row per (strength, set)), run in ``out_dir`` (resumable) or
    in a temporary folder. Raises if any task failed."""
    spec = _sweep_model(model)
    run = {"backend": backend, "workers": workers, "address": address, "progress": progress}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        report = _sweep(folder, spec, sigmas, n_sets, seed, run, budgets)
        if report.failed:
            first = next(iter(report.failed.items()))
            raise RuntimeError(f"{len(report.failed)} stability task(s) failed, e.g. {first[0]}: {first[1]}")
        table = load_table(folder)
    wanted = {task_key(s, j) for s in sigmas for j in range(n_sets)}
    keep = [task_key(s, j) in wanted for s, j in zip(table["sigma_param"], table["set"], strict=True)]
    return table[keep].reset_index(drop=True)


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    """Per strength: mean and standard deviation over parameter sets of DRL - CEsc
    (columns ``PPO_mean``, ``PPO_sd``, ``PPO+GP_mean``, ``PPO+GP_sd``) and ``sets``."""
    g = table.groupby("sigma_param")
    out = pd.DataFrame({"sets": g.size()})
    for label in ("PPO", "PPO+GP"):
        out[f"{label}_mean"] = g[f"diff_{label}"].mean()
        out[f"{label}_sd"] = g[f"diff_{label}"].std()
    return out.reset_index()


def summary_numbers(summary: pd.DataFrame, prefix: str = "Stab") -> dict[str, tuple[object, str]]:
    """Manuscript numbers of a summary (``record_macros`` form): at the weakest and the
    strongest strength, ``<prefix>Sigma{Low,High}`` in per cent and the mean and standard
    deviation of DRL - CEsc, ``<prefix>{PPO,PPOGP}{mean,sd}{Low,High}``."""
    if summary.empty:
        raise ValueError("an empty stability summary has no numbers")
    rows = summary.sort_values("sigma_param").to_dict("records")
    numbers: dict[str, tuple[object, str]] = {}
    for end, row in (("Low", rows[0]), ("High", rows[-1])):
        numbers[f"{prefix}Sigma{end}"] = (100 * row["sigma_param"], "{:.0f}")
        for label, tag in (("PPO", "PPO"), ("PPO+GP", "PPOGP")):
            numbers[f"{prefix}{tag}mean{end}"] = (row[f"{label}_mean"], "{:.2f}")
            sd = row[f"{label}_sd"]
            numbers[f"{prefix}{tag}sd{end}"] = (sd, "{:.2f}") if sd == sd else ("n/a", "{}")
    return numbers


def sweep_settings(out_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The settings a sweep folder's rows were made with (its ``_sweep.json``)."""
    path = Path(out_dir) / SWEEP_FILE
    if not path.is_file():
        raise ValueError(f"{out_dir} is not a stability sweep folder: it has no {SWEEP_FILE}")
    settings = json.loads(path.read_text()).get("settings")
    if not isinstance(settings, dict):
        raise ValueError(f"{path} holds no settings")
    return settings


def profile_sweep(
    profile: Any,
    seed: int = 0,
    runs: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> pd.DataFrame:
    """The stability sweep of a run profile (notebook 6), kept under
    ``<runs>/seed<S>/stability-<profile>`` so that an interrupted run resumes; a folder
    left by other settings (an edited profile) is started afresh. A profile whose stability
    settings name committed ``rows`` uses that folder at seed 0 (its finished rows are
    reused, missing ones run into it; it is never started afresh)."""
    import shutil

    from pdgc_core.study.profiles import get_profile
    from pdgc_core.utils.paths import repo_root, runs_dir

    prof = get_profile(profile)
    committed = prof.stability.rows is not None and seed == 0
    if committed:
        folder = repo_root() / prof.stability.rows
    else:
        folder = runs_dir(runs) / f"seed{seed}" / f"stability-{prof.name}"
    budgets = {
        "train_steps": prof.stability.train_steps,
        "eval_episodes": prof.eval_episodes,
        "tune_grid": prof.stability.grid,
        "tune_episodes": prof.tune_episodes,
        "preset": prof.rl_preset,
        "gp_axis": prof.stability.gp_axis,
        "gp_window": prof.stability.gp_window,
    }
    kw = dict(out_dir=folder, workers=workers, progress=progress, **budgets)
    spec = make_model("model4")
    try:
        return stability_analysis(spec, prof.stability.sigmas, prof.stability.sets, seed, **kw)
    except SweepMismatch:
        if committed:
            raise
        shutil.rmtree(folder)
        return stability_analysis(spec, prof.stability.sigmas, prof.stability.sets, seed, **kw)
