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

import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import MODELS, ModelSpec, make_model
from pdgc_core.core.perturb import DYNAMIC_PARAMS, perturb, perturbed_model
from pdgc_core.core.streams import Stream
from pdgc_core.strategies.evaluate import evaluate, paired_bootstrap
from pdgc_core.strategies.tuning import tune
from pdgc_core.study.sweeps.base import Sweep, SweepMismatch, SweepRows
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Runner, RunReport, Task, host

__all__ = [
    "DYNAMIC_PARAMS",
    "STABILITY",
    "STUDY_SIGMAS",
    "SweepSettings",
    "load_sweep",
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

STUDY_SIGMAS = (0.04, 0.08, 0.12, 0.16, 0.20)
STRATEGIES = ("CEsc", "PPO", "PPO+GP")
# what a summary reads from a row: each must be there, a finite number
RESULT_FIELDS = (
    *(f"{label}{end}" for label in STRATEGIES for end in ("", "_ci_low", "_ci_high", "_survival")),
    *(f"diff_{label}{end}" for label in ("PPO", "PPO+GP") for end in ("", "_ci_low", "_ci_high")),
)
KEY_DECIMALS = 4  # a strength's decimals in its row's key


def _flag(default: Any, text: str, **more: Any) -> Any:
    """A settings field whose ``pdgc stability`` flag has the help ``text``."""
    return field(default=default, metadata={"help": text, **more})


@dataclass(frozen=True)
class SweepSettings:
    """What every row of a stability sweep is made with (its settings file's ``settings``):
    the keyword arguments of :func:`run_set` other than the strength and the set."""

    model: str = _flag("model4", "", flag=None)  # a base model's key (the task carries it as JSON)
    seed: int = _flag(0, "the sweep's seed", low=0)
    train_steps: int = _flag(1_200_000, "PPO steps per set")
    eval_episodes: int = _flag(100, "evaluation episodes per set", flag="--episodes", low=2)
    tune_grid: int | None = _flag(None, "CEsc grid points per axis (default: the tuner's 51)", low=2)
    tune_episodes: int = _flag(100, "episodes per CEsc grid point")
    preset: str = _flag("default", "PPO hyperparameters")
    gp_axis: int = _flag(51, "GP axis points", low=2)
    gp_window: int = _flag(5, "GP window points")

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        lowest = {
            "seed": 0,
            "train_steps": 1,
            "eval_episodes": 2,  # a bootstrap interval needs two episodes
            "tune_episodes": 1,
            "gp_axis": 2,
            "gp_window": 1,
        }
        for name, low in lowest.items():
            object.__setattr__(self, name, check_int(getattr(self, name), name, low))
        if self.tune_grid is not None:
            object.__setattr__(self, "tune_grid", check_int(self.tune_grid, "tune_grid", 2))
        if not isinstance(self.preset, str):
            raise ValueError(f"preset must be a preset's name, got {self.preset!r}")
        from pdgc_core.rl.presets import get_preset

        get_preset(self.preset)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (the settings file's ``settings``)."""
        return STABILITY.settings_dict(self)

    def budgets(self) -> dict[str, Any]:
        """The settings other than the model and the seed."""
        return {k: v for k, v in self.to_dict().items() if k not in ("model", "seed")}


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


def task_key(sigma_param: float, set: int) -> str:
    """``sigma0.1200_set007``: exact for every strength the sweep accepts (:func:`exact_strength`)."""
    return f"sigma{float(sigma_param):.{KEY_DECIMALS}f}_set{int(set):03d}"


def exact_strength(sigma_param: float) -> float:
    """``sigma_param`` when its key names it exactly; a strength finer than the keys' four
    decimals (0.12345) would share a row with another, and is refused."""
    sigma = float(sigma_param)
    _strength_key(sigma)
    if float(f"{sigma:.{KEY_DECIMALS}f}") != sigma:
        raise ValueError(
            f"strength {sigma_param!r} is finer than the sweep's {KEY_DECIMALS} decimals "
            f"(its row would be the one of {float(f'{sigma:.{KEY_DECIMALS}f}')}); round it"
        )
    return sigma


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
    and score the three on the same ``eval_episodes`` episodes; one sealed JSON row."""
    given = {k: v for k, v in locals().items() if k not in ("sigma_param", "set")}  # the settings
    from pdgc_core.rl import TrainSettings, fit_gp, train  # optional dependency: torch and stable-baselines3

    t0, cpu0 = time.perf_counter(), time.process_time()
    base = make_model(model)  # the task's door: its arguments carry the model's name
    settings = SweepSettings(**{**given, "model": base.key})
    rng, run_seed = set_seeds(sigma_param, set, seed)
    params = perturb(base, float(sigma_param), rng)
    spec = perturbed_model(base, params)  # a change of the resolved model, no name looked up
    clock = {}
    tuned = tune(spec, "cesc", grid=tune_grid, episodes=tune_episodes, seed=run_seed, n_jobs=1)
    clock["tune"] = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        ppo = train(spec, TrainSettings(train_steps, run_seed, preset), Path(tmp) / "ppo").policy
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
    row.update(strategy_fields(ev.summary, STRATEGIES))
    # paired differences: the same episodes and the same bootstrap resamples for each
    scores = ev.episodes.pivot(index="episode", columns="policy", values="score")
    diffs = {f"diff_{label}": (scores[label] - scores["CEsc"]).to_numpy() for label in ("PPO", "PPO+GP")}
    row.update(paired_fields(paired_bootstrap(diffs, run_seed)))
    row.update(
        settings.budgets(),
        **{f"seconds_{k}": round(v, 3) for k, v in clock.items()},
        seconds=round(time.perf_counter() - t0, 3),
        cpu_seconds=round(time.process_time() - cpu0, 3),
        host=host(),
    )
    return STABILITY.seal(row, settings)


def strategy_fields(summary: pd.DataFrame, labels: Sequence[str]) -> dict[str, float]:
    """A row's results of an evaluation: each label's mean reward, interval and survival."""
    by = summary.set_index("policy")
    out = {}
    for label in labels:
        r = by.loc[label]
        out[label] = float(r["mean_reward"])
        out[f"{label}_ci_low"], out[f"{label}_ci_high"] = float(r["ci_low"]), float(r["ci_high"])
        out[f"{label}_survival"] = float(r["survival"])
    return out


def paired_fields(paired: dict[str, tuple[float, float, float]]) -> dict[str, float]:
    """``NAME``, ``NAME_ci_low``, ``NAME_ci_high`` of each paired difference."""
    out = {}
    for name, (mean, lo, hi) in paired.items():
        out[name], out[f"{name}_ci_low"], out[f"{name}_ci_high"] = mean, lo, hi
    return out


def _row_check(row: dict[str, Any], settings: SweepSettings) -> str | None:
    """The stability sweep's own check of a sealed row: its run seed is its task's."""
    if row.get("run_seed") != set_seeds(row["sigma_param"], row["set"], settings.seed)[1]:
        return f"run_seed {row.get('run_seed')!r} is not the seed of this task"
    return None


STABILITY = Sweep(
    kind="stability",
    settings=SweepSettings,
    task_fn="pdgc_core.study.sweeps.stability:run_set",
    identity=("sigma_param", "set"),
    key=task_key,
    results=RESULT_FIELDS,
    order=("sigma_param", "set"),
    check=_row_check,
)


def stability_tasks(
    model: str | ModelSpec = "model4",
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int = 100,
    seed: int = 0,
    **budgets: Any,
) -> list[Task]:
    """One :class:`~pdgc_core.utils.runner.Task` per (strength, set); ``budgets`` are the fields
    of :class:`SweepSettings` (``train_steps``, ``eval_episodes``, ``gp_axis``, ...)."""
    return _tasks(_settings(model, seed, budgets), sigmas, n_sets)


def _sweep_model(model: str | ModelSpec) -> ModelSpec:
    """The sweep's door: tasks carry the model's name, so a base Model 1-4 only."""
    spec = make_model(model)
    if spec.variant is not None or spec.overrides:
        raise ValueError(
            f"the stability sweep perturbs the base Models 1-4 only, not {spec.name} with {spec.to_dict()}"
        )
    return spec


def _settings(model: str | ModelSpec, seed: int, budgets: dict[str, Any]) -> SweepSettings:
    """The loose keyword form of the public functions, as :class:`SweepSettings`."""
    unknown = set(budgets) - set(SweepSettings().budgets())
    if unknown:
        raise ValueError(f"unknown stability settings: {', '.join(sorted(unknown))}")
    return SweepSettings(model=_sweep_model(model).key, seed=seed, **budgets)


def _tasks(settings: SweepSettings, sigmas: Sequence[float], n_sets: int) -> list[Task]:
    n_sets = check_int(n_sets, "n_sets", 1)
    sigmas = [exact_strength(s) for s in sigmas]
    if not sigmas:
        raise ValueError("give at least one perturbation strength")
    if len(set(sigmas)) != len(sigmas):
        raise ValueError(f"perturbation strengths repeat: {sigmas}")
    fixed = settings.to_dict()
    # Set-major order: a sweep stopped part-way has sets at every strength.
    items = ({**fixed, "sigma_param": s, "set": j} for j in range(n_sets) for s in sigmas)
    return STABILITY.tasks(n_sets * len(sigmas), lambda: items, "--strengths")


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
    runner: Runner | None = None,
    **budgets: Any,
) -> RunReport:
    """Run (or resume) the sweep in ``out_dir``: one ``<key>.json`` row per finished task.

    The settings that change a row (model, seed, budgets: a :class:`SweepSettings`) are
    recorded in the folder's settings file; resuming a folder with other settings is refused.
    More strengths or sets may be added. A row there that does not belong is run again:
    ``report.redone`` says which and why.
    """
    settings = _settings(model, seed, budgets)
    runner = runner or Runner(backend, workers, address, progress)
    return STABILITY.run(out_dir, settings, _tasks(settings, sigmas, n_sets), runner)


def load_sweep(out_dir: str | os.PathLike[str]) -> SweepRows:
    """Every row of a sweep folder that belongs to it, and those left out (file name -> why)."""
    return STABILITY.load(out_dir)


def load_table(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Every row of a sweep folder that belongs to its sweep, one per (strength, set), sorted;
    a warning names the rows left out (:func:`load_sweep` returns them)."""
    return STABILITY.load_table(out_dir)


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
    settings = _settings(model, seed, budgets)
    runner = Runner(backend, workers, address, progress)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        report = STABILITY.run(folder, settings, _tasks(settings, sigmas, n_sets), runner)
        if report.failed:
            first = next(iter(report.failed.items()))
            raise RuntimeError(f"{len(report.failed)} stability task(s) failed, e.g. {first[0]}: {first[1]}")
        table = load_sweep(folder).table
    wanted = {task_key(s, j) for s in sigmas for j in range(n_sets)}
    keep = [task_key(s, j) in wanted for s, j in zip(table["sigma_param"], table["set"], strict=True)]
    if sum(keep) != len(wanted):  # a row written by this run that does not belong: a bug
        raise RuntimeError(f"{folder}: {len(wanted) - sum(keep)} of the sweep's rows do not belong to it")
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


def sweep_settings(out_dir: str | os.PathLike[str], checked: bool = False) -> Any:
    """The settings a sweep folder's rows were made with (its settings file): their JSON
    form, or with ``checked`` the :class:`SweepSettings`; one line naming the file when it
    is missing or broken."""
    settings = STABILITY.read_settings(out_dir)
    return settings if checked else settings.to_dict()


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
    from pdgc_core.study.profiles import get_profile
    from pdgc_core.utils.paths import repo_root, runs_dir

    prof = get_profile(profile)
    committed = prof.stability.rows is not None and seed == 0
    if committed:
        folder = repo_root() / prof.stability.rows
    else:
        folder = runs_dir(runs) / f"seed{seed}" / f"stability-{prof.name}"
    settings = SweepSettings(
        model="model4",
        seed=seed,
        train_steps=prof.stability.train_steps,
        eval_episodes=prof.eval_episodes,
        tune_grid=prof.stability.grid,
        tune_episodes=prof.tune_episodes,
        preset=prof.rl_preset,
        gp_axis=prof.stability.gp_axis,
        gp_window=prof.stability.gp_window,
    )
    kw = dict(out_dir=folder, workers=workers, progress=progress, **settings.budgets())
    spec = make_model(settings.model)
    try:
        return stability_analysis(spec, prof.stability.sigmas, prof.stability.sets, seed, **kw)
    except SweepMismatch:
        if committed:
            raise
        shutil.rmtree(folder)
        return stability_analysis(spec, prof.stability.sigmas, prof.stability.sets, seed, **kw)
