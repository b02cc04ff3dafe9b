"""One PPO agent (and its GP smoothing) per training seed, as independent, resumable tasks:
the one per-seed task system, for the command line and for the notebooks.

``pdgc train ... --seeds 0-4`` and ``pdgc smooth ... --seeds 0-4`` build one task per seed
(:func:`train_tasks`, :func:`smooth_tasks`) and hand them to :func:`pdgc_core.utils.runner.run_tasks`
(local processes or Ray). Seed ``S`` lives in ``<base>/seed<S>/``. A task whose agent is
already trained (or smoothed) returns at once, and an interrupted training continues from
its newest checkpoint, so rerunning a command finishes only what is missing.

The notebooks' learned policies of every seed (:func:`seed_policies`) are trained (and
smoothed) under a training profile, else the pretrained seeds shipped with the package.
Under a training profile each (model, seed) is one task (:func:`prepare_seeds`) that trains
the agent into ``runs/seed<S>/<model>/ppo`` and fits its PPO+GP policy beside it. The agent
the single-agent figures show is the profile's default seed
(:func:`~pdgc_core.rl.pretrained.median_seed` of the held-out scores, as for the shipped ones).
In both, a runner row whose result is no longer there (a folder deleted, an agent out of date)
is forgotten first (:func:`forget_unfinished`), so that the runner does that task again.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from pdgc_core.core.artifacts import read_json
from pdgc_core.core.models import MODEL_KEYS, ModelSpec, make_model, spec_from_dict
from pdgc_core.rl.filenames import GP_META, agent_metadata
from pdgc_core.strategies.policies import Policy
from pdgc_core.study.profiles import Profile, get_profile

__all__ = [
    "agent_folder",
    "default_agent_seed",
    "forget_unfinished",
    "prepare_seeds",
    "prepare_task",
    "seed_dir",
    "seed_policies",
    "smooth_seed",
    "smooth_tasks",
    "spec_kwargs",
    "train_seed",
    "train_tasks",
]


def seed_dir(base: str | Path, seed: int) -> Path:
    """Folder of training seed ``seed`` under ``base``."""
    return Path(base) / f"seed{int(seed)}"


def spec_kwargs(spec: ModelSpec) -> dict[str, Any]:
    """A JSON-friendly model description for task arguments (with the noise form)."""
    return {**spec.to_dict(), "noise": spec.noise}


def _spec(model: str | dict[str, Any] | ModelSpec) -> ModelSpec:
    """A task's door: its arguments carry the model as a name or a :func:`spec_kwargs` dict."""
    return spec_from_dict(model) if isinstance(model, dict) else make_model(model)


def _recorded(folder: Path) -> dict[str, Any]:
    """The metadata saved with the agent in ``folder`` (PPO's, or another algorithm's); empty
    when there is none."""
    meta = agent_metadata(folder)
    return read_json(meta) if meta is not None else {}


def _trained_steps(folder: Path) -> int:
    return int(_recorded(folder).get("total_steps", 0))


def train_seed(
    model: str | dict[str, Any],
    settings: dict[str, Any],
    out: str,
    command: str | None = None,
    tensorboard: str | None = None,
) -> dict[str, Any]:
    """Train (or finish training) the run of ``settings`` (a
    :meth:`~pdgc_core.rl.algos.settings.TrainSettings.to_dict`, its seed this task's) into ``out``;
    returns a JSON row. ``tensorboard``: a folder whose ``seed<S>`` gets this seed's logs."""
    from pdgc_core.rl.algos.settings import TrainSettings
    from pdgc_core.rl.train import train

    spec, folder, cfg = _spec(model), Path(out), TrainSettings(**settings)
    row: dict[str, Any] = {"model": spec.key, "seed": cfg.seed, "out": str(folder)}
    meta = _recorded(folder)
    if int(meta.get("total_steps", 0)) >= cfg.steps:
        row.update(steps=meta["total_steps"], best_eval_reward=meta["best_eval_reward"])
        return {**row, "best_steps": meta.get("steps"), "seconds": 0.0, "skipped": True}
    resume = (folder / "checkpoints").is_dir() and any((folder / "checkpoints").iterdir())
    logs = seed_dir(tensorboard, cfg.seed) if tensorboard else None
    result = train(spec, cfg, folder, resume=resume, command=command, tensorboard=logs)
    row.update(steps=result.steps, best_eval_reward=result.best_eval_reward, best_steps=result.best_steps)
    return {**row, "seconds": result.seconds, "resumed": resume, "skipped": False}


def smooth_seed(
    model: str | dict[str, Any],
    ppo: str,
    out: str,
    seed: int,
    episodes: int = 100,
    command: str | None = None,
) -> dict[str, Any]:
    """Fit the PPO+GP policy of the agent in ``ppo`` into ``out`` (window episodes of ``seed``)."""
    from pdgc_core.rl.algos.agent import load_agent
    from pdgc_core.rl.gp import fit_gp

    spec, folder = _spec(model), Path(out)
    row: dict[str, Any] = {"model": spec.key, "seed": int(seed), "out": str(folder)}
    if (folder / GP_META).is_file():
        return {**row, "skipped": True}
    gp, scatter = fit_gp(spec, load_agent(ppo, spec), seed=seed, n_episodes=episodes)
    gp.save(folder, scatter=scatter, **({"command": command} if command else {}))
    return {**row, "points": len(scatter), "skipped": False}


def _task_finished(task: Any) -> bool:
    """Whether the folder of a :func:`train_tasks` or :func:`smooth_tasks` task holds its result."""
    out = Path(task.kwargs["out"])
    if task.fn.endswith(":train_seed"):
        return _trained_steps(out) >= task.kwargs["settings"]["steps"]
    return (out / GP_META).is_file()


def forget_unfinished(
    tasks: Iterable[Any], rows_dir: str | Path, finished: Callable[[Any], bool] = _task_finished
) -> list[str]:
    """Delete the runner rows of tasks whose result is no longer there (``finished(task)`` is
    false: a seed folder removed to train it again), so that the runner does not skip them."""
    forgotten = []
    for task in tasks:
        row = Path(rows_dir) / f"{task.key}.json"
        if row.is_file() and not finished(task):
            row.unlink()
            forgotten.append(task.key)
    return forgotten


def train_tasks(
    model: str | ModelSpec, settings: Any, seeds: Iterable[int], base: str | Path, **options: Any
) -> list[Any]:
    """One runner task per seed: train as ``settings`` (a
    :class:`~pdgc_core.rl.algos.settings.TrainSettings`) say, with that seed, into ``base/seed<S>``
    (``options``: ``command``, ``tensorboard``, as :func:`train_seed`)."""
    from dataclasses import replace

    from pdgc_core.utils.runner import Task

    spec = make_model(model)
    return [
        Task(
            key=f"train-{spec.key}-seed{s}",
            fn="pdgc_core.study.seed_tasks:train_seed",
            kwargs={"model": spec_kwargs(spec), "settings": replace(settings, seed=int(s)).to_dict()}
            | {"out": str(seed_dir(base, s)), **options},
        )
        for s in seeds
    ]


def smooth_tasks(
    model: str | ModelSpec, seeds: Iterable[int], ppo_base: str | Path, out_base: str | Path, **options: Any
) -> list[Any]:
    """One runner task per seed: smooth ``ppo_base/seed<S>`` into ``out_base/seed<S>``."""
    from pdgc_core.utils.runner import Task

    spec = make_model(model)
    return [
        Task(
            key=f"smooth-{spec.key}-seed{s}",
            fn="pdgc_core.study.seed_tasks:smooth_seed",
            kwargs={"model": spec_kwargs(spec), "ppo": str(seed_dir(ppo_base, s))}
            | {"out": str(seed_dir(out_base, s)), "seed": int(s), **options},
        )
        for s in seeds
    ]


# -- the notebooks' seeds under a training profile, else the shipped ones ------------------------
def _study() -> Any:
    """The single-agent orchestration (ensure_agent, rl_policies, agent_dir, runs_dir ...)."""
    from pdgc_core.study import agents

    return agents


def prepare_task(model: str, profile: str, seed: int, runs: str) -> dict[str, Any]:
    """Runner task: make sure the PPO agent and the PPO+GP policy of ``seed`` exist."""
    study = _study()
    prof = get_profile(profile)
    study.rl_policies(model, prof, seed, runs)  # trains the agent and fits the GP when missing
    return {"model": model, "seed": int(seed), "folder": str(study.agent_dir(model, prof, runs, seed))}


def prepare_seeds(
    profile: str | Profile,
    models: Iterable[str] = MODEL_KEYS,
    seeds: Iterable[int] | None = None,
    runs: str | os.PathLike[str] | None = None,
    workers: int | None = None,
) -> Any:
    """Train and smooth every (model, seed) of a training profile on the local runner
    (``workers`` processes, default: the profile's); nothing to do for the others."""
    from pdgc_core.utils.runner import RunReport, Task, run_tasks

    prof = get_profile(profile)
    if not prof.train:
        return RunReport()
    study = _study()
    reason = study.rl_status()
    if reason:
        raise study.RLUnavailable(reason)
    from pdgc_core.utils.paths import runs_dir

    base = runs_dir(runs)
    seeds = list(prof.train_seeds if seeds is None else seeds)
    tasks = []
    for model in models:
        for s in seeds:
            kwargs = {"model": model, "profile": prof.name, "seed": int(s), "runs": str(base)}
            tasks.append(Task(f"{model}-seed{s}", "pdgc_core.study.seed_tasks:prepare_task", kwargs))
    rows = base / "tasks" / prof.name

    def finished(task: Task) -> bool:  # an agent or GP deleted or out of date since: do it again
        kw = task.kwargs
        return _finished(study, study.agent_dir(kw["model"], prof, base, kw["seed"]), prof, kw["model"])

    forget_unfinished(tasks, rows, finished)
    report = run_tasks(tasks, rows, workers=workers or prof.train_workers, progress=False)
    if not report.ok:
        failed = "; ".join(f"{k}: {v}" for k, v in report.failed.items())
        raise study.RLUnavailable(f"training failed for {failed}")
    return report


def _finished(study: Any, agent: Path, prof: Profile, model: str) -> bool:
    """Whether ``agent`` is trained to the profile's budget with its preset, and its GP
    fitted on the current grids."""
    from pdgc_core.rl.gp import GPPolicy

    gp = agent.parent / "gp"
    steps = prof.train_steps[model]
    if not study._trained(agent, steps) or not (gp / GP_META).is_file():
        return False
    if not study.preset_is_current(agent, study.profile_preset(prof, model)):
        return False
    try:
        return study.gp_is_current(GPPolicy.load(gp))
    except (OSError, ValueError):
        return False


def agent_folder(
    model: str, profile: str | Profile, seed: int, runs: str | os.PathLike[str] | None = None
) -> Path:
    """Folder of the PPO agent of training ``seed``: under ``runs`` or shipped."""
    from pdgc_core.rl.pretrained import pretrained_dir

    prof = get_profile(profile)
    if prof.train:
        return Path(_study().agent_dir(model, prof, runs, seed))
    return pretrained_dir(model, "ppo", seed)


def default_agent_seed(
    model: str,
    profile: str | Profile,
    seeds: Iterable[int] | None = None,
    runs: str | os.PathLike[str] | None = None,
) -> int:
    """The seed whose agent the single-agent figures show: the shipped default, or under a
    training profile the median held-out score of the agents trained here (same rule)."""
    from pdgc_core.rl import AgentPolicy
    from pdgc_core.rl.pretrained import default_seed, median_seed, selection_scores

    prof = get_profile(profile)
    if not prof.train:
        return default_seed(model)
    seeds = list(prof.train_seeds if seeds is None else seeds)
    agents = {s: AgentPolicy.load(agent_folder(model, prof, s, runs)) for s in seeds}
    return median_seed(selection_scores(model, agents))


def seed_policies(
    model: str,
    profile: str | Profile,
    seeds: Iterable[int] | None = None,
    runs: str | os.PathLike[str] | None = None,
) -> dict[str, dict[int, Policy]]:
    """``{"PPO": {seed: policy}, "PPO+GP": {seed: policy}}`` of the profile's seeds."""
    from pdgc_core.rl import AgentPolicy, GPPolicy
    from pdgc_core.rl.pretrained import load_pretrained, pretrained_seeds

    prof = get_profile(profile)
    if not prof.train:
        seeds = pretrained_seeds(model) if seeds is None else list(seeds)
        return {
            "PPO": {s: load_pretrained(model, "ppo", s) for s in seeds},
            "PPO+GP": {s: load_pretrained(model, "gp", s) for s in seeds},
        }
    seeds = list(prof.train_seeds if seeds is None else seeds)
    folders = {s: agent_folder(model, prof, s, runs) for s in seeds}
    return {
        "PPO": {s: AgentPolicy.load(f) for s, f in folders.items()},
        "PPO+GP": {s: GPPolicy.load(f.parent / "gp") for s, f in folders.items()},
    }
