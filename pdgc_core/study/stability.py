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

import dataclasses
import json
import math
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.artifacts import read_json
from pdgc_core.core.models import MODELS, ModelSpec, make_model
from pdgc_core.core.perturb import DYNAMIC_PARAMS, perturb, perturbed_model
from pdgc_core.core.streams import Stream
from pdgc_core.strategies.evaluate import bootstrap_ci, evaluate
from pdgc_core.strategies.tuning import tune
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.files import atomic_write, sha256_bytes
from pdgc_core.utils.runner import RunReport, Task, host, read_row, row_paths, run_tasks

__all__ = [
    "DYNAMIC_PARAMS",
    "ROW_SCHEMA",
    "STUDY_SIGMAS",
    "SweepMismatch",
    "SweepRows",
    "SweepSettings",
    "checked_rows",
    "load_sweep",
    "load_table",
    "perturb",
    "profile_sweep",
    "row_problem",
    "run_set",
    "seal_row",
    "set_seeds",
    "stability_analysis",
    "stability_sweep",
    "stability_tasks",
    "summarise",
    "summary_numbers",
    "sweep_settings",
    "task_key",
]

SWEEP_FILE = "_sweep.json"  # the sweep's settings, beside its rows (no task key starts with _)
TASK_FN = "pdgc_core.study.stability:run_set"
ROW_SCHEMA = "pdgc-stability-row-1"
STUDY_SIGMAS = (0.04, 0.08, 0.12, 0.16, 0.20)
STRATEGIES = ("CEsc", "PPO", "PPO+GP")
# what a summary reads from a row: each must be there, a finite number
RESULT_FIELDS = (
    *(f"{label}{end}" for label in STRATEGIES for end in ("", "_ci_low", "_ci_high", "_survival")),
    *(f"diff_{label}{end}" for label in ("PPO", "PPO+GP") for end in ("", "_ci_low", "_ci_high")),
)


@dataclass(frozen=True)
class SweepSettings:
    """What every row of a sweep is made with: ``_sweep.json``'s ``settings``, the keyword
    arguments of :func:`run_set` other than the strength and the set. Checked once, here."""

    model: str = "model4"  # a base model's key (the task carries it as JSON)
    seed: int = 0
    train_steps: int = 1_200_000
    eval_episodes: int = 100
    tune_grid: int | None = None  # None: the tuner's default grid
    tune_episodes: int = 100
    preset: str = "default"
    gp_axis: int = 51
    gp_window: int = 5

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
        """The JSON form (``_sweep.json``'s ``settings``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any, where: object) -> SweepSettings:
        """Settings read from ``where``: every field there, nothing else, each valid."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: the settings should be a JSON object, not {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        missing = [n for n in names if n not in data]
        if unknown:
            raise ValueError(f"{where}: unknown stability settings {', '.join(unknown)}")
        if missing:
            raise ValueError(f"{where}: the settings lack {', '.join(missing)}")
        try:
            return cls(**data)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def digest(self) -> str:
        """A short checksum of the settings, recorded in every row."""
        return _sha(self.to_dict())[:16]

    def budgets(self) -> dict[str, Any]:
        """The settings other than the model and the seed."""
        return {k: v for k, v in self.to_dict().items() if k not in ("model", "seed")}


def _sha(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return sha256_bytes(text.encode())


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
    and score the three on the same ``eval_episodes`` episodes; one JSON row, which records
    what makes it this sweep's row (:func:`row_problem`)."""
    given = {k: v for k, v in locals().items() if k not in ("sigma_param", "set")}  # the settings
    from pdgc_core.rl import fit_gp, train  # optional dependency: torch and stable-baselines3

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
        settings.budgets(),
        **{f"seconds_{k}": round(v, 3) for k, v in clock.items()},
        seconds=round(time.perf_counter() - t0, 3),
        cpu_seconds=round(time.process_time() - cpu0, 3),
        host=host(),
    )
    return seal_row(row, settings)


def seal_row(row: dict[str, Any], settings: SweepSettings) -> dict[str, Any]:
    """``row`` with what proves it a row of the sweep with ``settings``: its task key, the
    schema, the settings' digest and a checksum of everything else in it."""
    row = {k: v for k, v in row.items() if k != "checksum"}
    row.update(
        key=task_key(row["sigma_param"], row["set"]), schema=ROW_SCHEMA, settings_digest=settings.digest()
    )
    return {**row, "checksum": _sha(row)}


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def row_problem(row: Any, key: str, settings: SweepSettings) -> str | None:
    """Why ``row``, read from ``<key>.json``, is not a row of the sweep with ``settings``
    (``None``: it is). A row written before rows were sealed (no ``schema``, as the committed
    full design's) is checked field by field: key, settings, seed and results."""
    if not isinstance(row, dict):
        return f"not a JSON object but {type(row).__name__}"
    sigma, set_index = row.get("sigma_param"), row.get("set")
    if not _number(sigma) or sigma < 0 or isinstance(set_index, bool) or not isinstance(set_index, int):
        return "no valid sigma_param and set"
    if set_index < 0:
        return f"set {set_index} is negative"
    if task_key(sigma, set_index) != key:
        return f"it holds strength {sigma} and set {set_index}, the row of {task_key(sigma, set_index)}"
    for name, wanted in settings.to_dict().items():
        if name not in row:
            return f"no {name}"
        if row[name] != wanted or isinstance(row[name], bool) != isinstance(wanted, bool):
            return f"{name} {row[name]!r} in the row, {wanted!r} in the sweep"
    if row.get("run_seed") != set_seeds(sigma, set_index, settings.seed)[1]:
        return f"run_seed {row.get('run_seed')!r} is not the seed of this task"
    bad = [name for name in RESULT_FIELDS if not _number(row.get(name))]
    if bad:
        return f"no finite {', '.join(bad)}"
    if "schema" not in row:
        return None  # an unsealed row, checked above field by field
    if row["schema"] != ROW_SCHEMA:
        return f"schema {row['schema']!r}, not {ROW_SCHEMA!r}"
    if row.get("key") != key:
        return f"key {row.get('key')!r} in the row"
    if row.get("settings_digest") != settings.digest():
        return f"settings digest {row.get('settings_digest')!r}, not the sweep's {settings.digest()!r}"
    if row.get("checksum") != _sha({k: v for k, v in row.items() if k != "checksum"}):
        return "its checksum does not match its contents (edited after it was written)"
    return None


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
    sigmas = [float(s) for s in sigmas]
    if not sigmas:
        raise ValueError("give at least one perturbation strength")
    keys = [_strength_key(s) for s in sigmas]
    if len(set(keys)) != len(keys):
        raise ValueError(f"perturbation strengths repeat: {sigmas}")
    fixed = settings.to_dict()
    return [
        Task(task_key(s, j), TASK_FN, {**fixed, "sigma_param": s, "set": j})
        # Set-major order: a sweep stopped part-way has sets at every strength.
        for j in range(n_sets)
        for s in sigmas
    ]


class SweepMismatch(ValueError):
    """The folder holds a sweep with other settings (or a ``_sweep.json`` that says none)."""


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

    The settings that change a row (model, seed, budgets: a :class:`SweepSettings`) are
    recorded in ``_sweep.json``; resuming a folder with other settings is refused. More
    strengths or sets may be added. A row there that does not belong (:func:`row_problem`)
    is run again: ``report.redone`` says which and why.
    """
    run = {"backend": backend, "workers": workers, "address": address, "progress": progress}
    return _sweep(Path(out_dir), _settings(model, seed, budgets), sigmas, n_sets, run)


def _sweep(
    out: Path, settings: SweepSettings, sigmas: Sequence[float], n_sets: int, run: dict[str, Any]
) -> RunReport:
    tasks = _tasks(settings, sigmas, n_sets)
    recorded = out / SWEEP_FILE
    if recorded.exists():
        try:
            before = _read_settings(recorded)
        except ValueError as err:
            raise SweepMismatch(f"{err}; choose another --out folder") from None
        if before != settings:
            raise SweepMismatch(
                f"{out} holds a sweep with other settings ({_diff(before, settings)}); "
                "choose another --out folder"
            )
    else:
        text = json.dumps({"task": TASK_FN, "settings": settings.to_dict()}, indent=2)
        atomic_write(recorded, lambda p: p.write_text(text + "\n"))
    return run_tasks(tasks, out, reject=lambda t, row: row_problem(row, t.key, settings), **run)


def _diff(before: SweepSettings, now: SweepSettings) -> str:
    old, new = before.to_dict(), now.to_dict()
    return ", ".join(f"{k} {old[k]!r} there, {new[k]!r} here" for k in old if old[k] != new[k])


def _read_settings(path: Path) -> SweepSettings:
    """The settings of a ``_sweep.json``; one line naming it when it is broken."""
    data = read_json(path)
    if data.get("task") != TASK_FN:
        raise ValueError(f"{path} is not a stability sweep's file (task {data.get('task')!r})")
    return SweepSettings.from_dict(data.get("settings"), path)


@dataclass(frozen=True)
class SweepRows:
    """A sweep folder's rows: those that belong (``table``, one per (strength, set), sorted)
    and those left out (file name -> why it does not belong)."""

    settings: SweepSettings
    table: pd.DataFrame
    left_out: dict[str, str]


def load_sweep(out_dir: str | os.PathLike[str]) -> SweepRows:
    """Every row of a sweep folder, checked against its ``_sweep.json`` (:func:`row_problem`)."""
    paths = row_paths(out_dir)
    if not paths:
        raise ValueError(f"no finished stability rows in {out_dir}")
    settings = sweep_settings(out_dir, checked=True)
    rows, left_out = checked_rows(paths, lambda row, key: row_problem(row, key, settings))
    if not rows:
        raise ValueError(f"no stability rows in {out_dir} belong to its sweep: {_said(left_out)}")
    table = pd.DataFrame(rows).sort_values(["sigma_param", "set"]).reset_index(drop=True)
    return SweepRows(settings, table, left_out)


def checked_rows(
    paths: Sequence[Path], problem: Callable[[Any, str], str | None]
) -> tuple[list[dict[str, Any]], dict[str, str]]:
    """The rows in ``paths`` that belong (``problem(row, key)`` is None) and, by file name, why
    the others do not."""
    rows, left_out = [], {}
    for path in paths:
        try:
            row = read_row(path)
        except ValueError as err:
            left_out[path.name] = str(err)
            continue
        why = problem(row, path.stem)
        if why is None:
            rows.append(row)
        else:
            left_out[path.name] = why
    return rows, left_out


def _said(left_out: dict[str, str], most: int = 3) -> str:
    items = [f"{name} ({why})" for name, why in list(left_out.items())[:most]]
    more = f" and {len(left_out) - most} more" if len(left_out) > most else ""
    return "; ".join(items) + more


def load_table(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Every row of a sweep folder that belongs to its sweep, one per (strength, set), sorted;
    a warning names the rows left out (:func:`load_sweep` returns them)."""
    rows = load_sweep(out_dir)
    if rows.left_out:
        warnings.warn(
            f"{len(rows.left_out)} row(s) of {out_dir} left out, not of its sweep: {_said(rows.left_out)}",
            stacklevel=2,
        )
    return rows.table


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
    run = {"backend": backend, "workers": workers, "address": address, "progress": progress}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        report = _sweep(folder, settings, sigmas, n_sets, run)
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
    """The settings a sweep folder's rows were made with (its ``_sweep.json``): their JSON
    form, or with ``checked`` the :class:`SweepSettings`; one line naming the file when it
    is missing or broken."""
    path = Path(out_dir) / SWEEP_FILE
    if not path.is_file():
        raise ValueError(f"{out_dir} is not a stability sweep folder: it has no {SWEEP_FILE}")
    settings = _read_settings(path)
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
    import shutil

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
