"""One PPO agent (and its GP smoothing) per training seed, as independent, resumable tasks.

``pdgc train ... --seeds 0-4`` and ``pdgc smooth ... --seeds 0-4`` build one task per seed
(:func:`train_tasks`, :func:`smooth_tasks`) and hand them to :func:`pdgc_core.utils.runner.run_tasks`
(local processes or Ray). Seed ``S`` lives in ``<base>/seed<S>/``. A task whose agent is
already trained (or smoothed) returns at once, and an interrupted training continues from
its newest checkpoint, so rerunning a command finishes only what is missing.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pdgc_core.core.artifacts import read_json
from pdgc_core.core.models import ModelSpec, make_model, spec_from_dict
from pdgc_core.rl.filenames import GP_META, PPO_META

__all__ = [
    "forget_unfinished",
    "seed_dir",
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
    """The metadata saved with the agent in ``folder``; empty when there is none."""
    meta = folder / PPO_META
    return read_json(meta) if meta.is_file() else {}


def _trained_steps(folder: Path) -> int:
    return int(_recorded(folder).get("total_steps", 0))


def train_seed(
    model: str | dict[str, Any],
    steps: int,
    seed: int,
    out: str,
    preset: str = "default",
    truncate: bool = False,
    eval_every: int | None = None,
    eval_episodes: int = 500,
    command: str | None = None,
    time_feature: bool = False,
    tensorboard: str | None = None,
    stack: int = 1,
    randomise: float | None = None,
    curriculum: bool = False,
) -> dict[str, Any]:
    """Train (or finish training) seed ``seed`` into ``out``; returns a JSON row. ``tensorboard``:
    a folder whose ``seed<S>`` gets this seed's TensorBoard logs."""
    from pdgc_core.rl.train import train

    spec, folder = _spec(model), Path(out)
    row: dict[str, Any] = {"model": spec.key, "seed": int(seed), "out": str(folder)}
    meta = _recorded(folder)
    if int(meta.get("total_steps", 0)) >= steps:
        row.update(steps=meta["total_steps"], best_eval_reward=meta["best_eval_reward"])
        return {**row, "best_steps": meta.get("steps"), "seconds": 0.0, "skipped": True}
    resume = (folder / "checkpoints").is_dir() and any((folder / "checkpoints").iterdir())
    result = train(
        spec,
        steps,
        seed,
        folder,
        preset,
        resume=resume,
        truncate=truncate,
        time_feature=time_feature,
        stack=stack,
        randomise=randomise,
        curriculum=curriculum,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        command=command,
        tensorboard=seed_dir(tensorboard, seed) if tensorboard else None,
    )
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
    from pdgc_core.rl.gp import fit_gp
    from pdgc_core.rl.policy import PPOPolicy

    spec, folder = _spec(model), Path(out)
    row: dict[str, Any] = {"model": spec.key, "seed": int(seed), "out": str(folder)}
    if (folder / GP_META).is_file():
        return {**row, "skipped": True}
    gp, scatter = fit_gp(spec, PPOPolicy.load(ppo, spec), seed=seed, n_episodes=episodes)
    gp.save(folder, scatter=scatter, **({"command": command} if command else {}))
    return {**row, "points": len(scatter), "skipped": False}


def forget_unfinished(tasks: Iterable[Any], rows_dir: str | Path) -> list[str]:
    """Delete the runner rows of tasks whose folder no longer holds their result (a seed
    folder removed to train it again), so that the runner does not skip them."""
    forgotten = []
    for task in tasks:
        row, out = Path(rows_dir) / f"{task.key}.json", Path(task.kwargs["out"])
        if task.fn.endswith(":train_seed"):
            finished = _trained_steps(out) >= task.kwargs["steps"]
        else:
            finished = (out / GP_META).is_file()
        if row.is_file() and not finished:
            row.unlink()
            forgotten.append(task.key)
    return forgotten


def train_tasks(
    model: str | ModelSpec, steps: int, seeds: Iterable[int], base: str | Path, **options: Any
) -> list[Any]:
    """One runner task per seed: train into ``base/seed<S>`` (``options`` as :func:`train_seed`)."""
    from pdgc_core.utils.runner import Task

    spec = make_model(model)
    return [
        Task(
            key=f"train-{spec.key}-seed{s}",
            fn="pdgc_core.study.seed_tasks:train_seed",
            kwargs={"model": spec_kwargs(spec), "steps": int(steps), "seed": int(s)}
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
