"""The learned policies of every training seed, for the notebooks: trained (and smoothed)
under a training profile, else the pretrained seeds shipped with the package.

Under a training profile each (model, seed) is one runner task (:func:`prepare_seeds`) that
trains the agent into ``runs/seed<S>/<model>/ppo`` (or finishes an interrupted training)
and fits its PPO+GP policy beside it, so the seeds run in parallel and a rerun only does
what is missing. The agent the single-agent figures show is the profile's default seed:
:func:`~pdgc_core.rl.pretrained.median_seed` of the held-out scores, as for the shipped ones.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pdgc_core.core.models import MODEL_KEYS
from pdgc_core.rl.filenames import GP_META
from pdgc_core.strategies.policies import Policy
from pdgc_core.study.profiles import Profile, get_profile

__all__ = ["agent_folder", "default_agent_seed", "prepare_seeds", "prepare_task", "seed_policies"]


def _study() -> Any:
    """The single-agent orchestration (ensure_agent, rl_policies, agent_dir, runs_dir ...)."""
    from pdgc_core.study import agents as orchestrate

    return orchestrate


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
            tasks.append(Task(f"{model}-seed{s}", "pdgc_core.study.seed_agents:prepare_task", kwargs))
    rows = base / "tasks" / prof.name
    for task in tasks:  # an agent or GP deleted or out of date since: do it again
        kw = task.kwargs
        agent = study.agent_dir(kw["model"], prof, base, kw["seed"])
        row = rows / f"{task.key}.json"
        if row.is_file() and not _finished(study, agent, prof, kw["model"]):
            row.unlink()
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
    from pdgc_core.rl import PPOPolicy
    from pdgc_core.rl.pretrained import default_seed, median_seed, selection_scores

    prof = get_profile(profile)
    if not prof.train:
        return default_seed(model)
    seeds = list(prof.train_seeds if seeds is None else seeds)
    agents = {s: PPOPolicy.load(agent_folder(model, prof, s, runs)) for s in seeds}
    return median_seed(selection_scores(model, agents))


def seed_policies(
    model: str,
    profile: str | Profile,
    seeds: Iterable[int] | None = None,
    runs: str | os.PathLike[str] | None = None,
) -> dict[str, dict[int, Policy]]:
    """``{"PPO": {seed: policy}, "PPO+GP": {seed: policy}}`` of the profile's seeds."""
    from pdgc_core.rl import GPPolicy, PPOPolicy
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
        "PPO": {s: PPOPolicy.load(f) for s, f in folders.items()},
        "PPO+GP": {s: GPPolicy.load(f.parent / "gp") for s, f in folders.items()},
    }
