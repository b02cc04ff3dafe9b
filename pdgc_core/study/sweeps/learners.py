"""The learners study: agents trained to convergence, scored with and without an end game.

One task per (model, variant, training seed), each a sealed JSON row of the sweep base
(:class:`pdgc_core.study.sweeps.base.Sweep`). A variant (:data:`VARIANTS`) is a way to train
an agent: an algorithm with its preset and the training flags, e.g. PPO that sees the clock
as ``1 / (T - t)`` (:mod:`pdgc_core.core.clock`). Each task trains its agent until the
held-out curve has plateaued (:data:`~pdgc_core.rl.train.CONVERGENCE_RULE`; ``cap`` steps at
most), tunes the end-game rule on top of it on held-out episodes
(:func:`~pdgc_core.strategies.endgame.tune_end_game`), and scores both on the same
``eval_episodes`` evaluation episodes of ``eval_seed``, a seed that neither training nor tuning
sees. The row keeps every episode's reward of both, so that across-seed statistics
(:mod:`pdgc_core.study.across_seeds`) can pair seeds and episodes, and the agent's learning
curve, steps, CPU seconds and whether it converged. The agent itself is kept beside the rows
(``agents/<key>/``: ``agent.pt``, ``agent.json``, its learning curve; ``agent:DIR`` loads it),
and the row names its weights' checksum: a row whose agent is missing or another is redone.
"""

from __future__ import annotations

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
from pdgc_core.strategies.endgame import tune_end_game
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.study.sweeps.base import Sweep, SweepRows, refuse_repeats
from pdgc_core.study.sweeps.stability import STUDY_SIGMAS
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Runner, RunReport, Task, host

__all__ = [
    "CLOCK_VARIANTS",
    "LEARNERS",
    "VARIANTS",
    "LearnerSettings",
    "LearnerVariant",
    "learner_scores",
    "learner_tasks",
    "learners_sweep",
    "load_learners",
    "run_learner_task",
]


@dataclass(frozen=True)
class LearnerVariant:
    """How a variant trains: its algorithm, preset overrides and training flags."""

    algo: str = "ppo"
    overrides: tuple[tuple[str, Any], ...] = ()
    flags: tuple[tuple[str, Any], ...] = ()  # TrainSettings' fields: truncate, time_feature, ...
    why: str = ""
    tuned: bool = False  # overrides and flags: the model's tuned settings (pdgc_core.rl.algos.tuned)

    def how(self, model: str) -> tuple[dict[str, Any], dict[str, Any]]:
        """The preset overrides and training flags of this variant on ``model``."""
        if not self.tuned:
            return dict(self.overrides), dict(self.flags)
        from pdgc_core.rl.algos.tuned import tuned_for

        best = tuned_for(model)
        return _plain(best.overrides), _plain(best.flags)


def _plain(values: Mapping[str, Any]) -> dict[str, Any]:
    """As a JSON row holds it (tuples as lists), so that a row's record compares equal."""
    import json

    return json.loads(json.dumps(dict(values)))


_TIMED = (("truncate", True),)
VARIANTS: Mapping[str, LearnerVariant] = {
    "ppo": LearnerVariant(why="PPO, default preset, untruncated training episodes (the shipped agents' way)"),
    "ppo-truncated": LearnerVariant(flags=_TIMED, why="PPO on 200-year training episodes, no clock"),
    "ppo-fraction": LearnerVariant(
        flags=(*_TIMED, ("time_feature", True)), why="PPO on 200-year episodes seeing t/T"
    ),
    "ppo-left": LearnerVariant(
        flags=(*_TIMED, ("time_feature", "left")), why="PPO on 200-year episodes seeing 1/(T - t)"
    ),
    "ppo-last3": LearnerVariant(
        flags=(*_TIMED, ("time_feature", "last3")),
        why="PPO on 200-year episodes seeing the last 3 years one-hot",
    ),
    "ppo-tuned": LearnerVariant(
        tuned=True, why="PPO with the model's tuned settings: the best trial of its Optuna study"
    ),
    **{
        f"ppo-robust{sigma:.2f}{'-curriculum' * ramp}": LearnerVariant(
            flags=(("randomise", sigma), ("curriculum", ramp)),
            why=f"PPO trained across models perturbed at strength {sigma:g}"
            + (", the strength raised from 0 over the first half" if ramp else ""),
        )
        for sigma in STUDY_SIGMAS
        for ramp in (False, True)
    },
}  # the robust agents (trained across models) are for Model 4, whose stability sets pdgc robust scores on
CLOCK_VARIANTS = ("ppo", "ppo-truncated", "ppo-fraction", "ppo-left", "ppo-last3")  # the default set


def _flag(default: Any, text: str, **more: Any) -> Any:
    return field(default=default, metadata={"help": text, **more})


@dataclass(frozen=True)
class LearnerSettings:
    """What makes a row this study's row (its settings file's ``settings``, and every row's)."""

    cap: int = _flag(20_000_000, "steps at most: a run stopped here unconverged says so")
    eval_episodes: int = _flag(1000, "evaluation episodes of every agent (common to all)", flag="--episodes")
    eval_seed: int = _flag(
        11, "seed of the evaluation episodes (one that training and tuning never see)", low=0
    )
    train_eval_episodes: int = _flag(500, "held-out episodes per check while training")
    end_game_episodes: int = _flag(1000, "held-out episodes the end-game level is tuned on")
    end_game_grid: int = _flag(41, "end-game levels tried per fishery on [0, 1]", low=2)

    def __post_init__(self) -> None:
        for name in ("cap", "eval_episodes", "train_eval_episodes", "end_game_episodes"):
            object.__setattr__(self, name, check_int(getattr(self, name), name, 1))
        object.__setattr__(self, "eval_seed", check_int(self.eval_seed, "eval_seed", 0))
        object.__setattr__(self, "end_game_grid", check_int(self.end_game_grid, "end_game_grid", 2))


def task_key(model: str, variant: str, seed: int) -> str:
    """``model4_ppo-left_s2``: filename-safe, sorted by model and variant."""
    return f"{model}_{variant}_s{seed}"


def _variant(name: str) -> LearnerVariant:
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; choose one of {', '.join(VARIANTS)}")
    return VARIANTS[name]


def _train(spec: Any, name: str, seed: int, cfg: LearnerSettings, folder: Path, tuned: Any) -> Any:
    from pdgc_core.rl import TrainSettings, train  # optional dependency: torch and stable-baselines3
    from pdgc_core.rl.algos.registry import algorithm_preset

    var = _variant(name)
    overrides, flags = (tuned["overrides"], tuned["flags"]) if var.tuned else var.how(spec.key)
    preset = algorithm_preset(var.algo, "default", **overrides)
    how = {"converge": True, "eval_episodes": cfg.train_eval_episodes, **flags}
    command = f"pdgc learners --models {spec.key} --variants {name} --seeds {seed}"
    return train(spec, TrainSettings(cfg.cap, seed, preset, var.algo, **how), folder, command=command)


AGENTS = "agents"  # the study folder's subfolder of kept agents, one per row's key
KEPT = ("agent.pt", "agent.json", "progress.csv")  # what of a training folder is kept


def _keep(trained: Path, dest: Path) -> str:
    """The agent of a finished training copied to ``dest`` (all or nothing); its weights' sha."""
    from pdgc_core.core.artifacts import write_folder
    from pdgc_core.utils.files import sha256_file

    write_folder(dest, {name: (trained / name).read_bytes() for name in KEPT})
    return sha256_file(dest / KEPT[0])


def run_learner_task(
    *,
    model: str,
    variant: str,
    seed: int,
    settings: dict[str, Any],
    agents: str | None = None,
    tuned: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One task: ``variant`` trained on ``model`` from ``seed`` to convergence, its end game
    tuned, both scored on the study's evaluation episodes; one sealed row. ``agents``: the
    folder the agent is kept in (none: not kept); ``tuned``: a tuned variant's overrides and
    flags, as the driver read them."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    cfg = LEARNERS.settings_from(settings, "the task's settings")
    spec = make_model(model)
    kept: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        result = _train(spec, variant, seed, cfg, Path(tmp) / "agent", tuned)
        agent = result.policy
        if agents is not None:
            kept["agent_sha256"] = _keep(Path(tmp) / "agent", Path(agents))
    train_cpu = time.process_time() - cpu0
    end = tune_end_game(
        spec, agent, grid=cfg.end_game_grid, episodes=cfg.end_game_episodes, seed=seed, rounds=1
    )
    ev = evaluate(spec, {"agent": agent, "end game": end.policy}, cfg.eval_episodes, seed=cfg.eval_seed)
    summary = ev.summary.set_index("policy")
    row: dict[str, Any] = {
        "model": spec.key,
        "variant": variant,
        "seed": int(seed),
        "label": agent.label,
        **kept,
    }
    if tuned is not None:  # what it was trained with, checked when the row is read again
        row["overrides"], row["flags"] = tuned["overrides"], tuned["flags"]
    for name, prefix in (("agent", ""), ("end game", "end_game_")):
        r = summary.loc[name]
        row.update({f"{prefix}{k}": float(r[k]) for k in ("mean_reward", "ci_low", "ci_high", "survival")})
        row[f"{prefix}episode_rewards"] = ev.episodes.loc[ev.episodes["policy"] == name, "score"].tolist()
    row["end_game_escapement"] = [None if np.isnan(v) else float(v) for v in end.escapement]  # None: none
    curve = result.curve
    row.update(
        steps=int(result.steps),
        best_steps=int(result.best_steps),
        converged=bool(result.converged),
        train_cpu_s=round(train_cpu, 3),
        curve_steps=[int(s) for s in curve["steps"]],
        curve_reward=[float(v) for v in curve["eval_mean_reward"]],
        cpu_seconds=round(time.process_time() - cpu0, 3),
        seconds=round(time.perf_counter() - t0, 3),
        host=host(),
    )
    return LEARNERS.seal(row, cfg)


def _check_row(row: dict[str, Any], settings: Any) -> str | None:
    var = VARIANTS.get(row.get("variant", ""))
    if var is not None and var.tuned:
        try:
            overrides, flags = var.how(row["model"])
        except ValueError as e:
            return str(e)
        if (row.get("overrides"), row.get("flags")) != (overrides, flags):
            return f"it was trained with other settings than the tuned ones of {row['model']}"
    for name in ("episode_rewards", "end_game_episode_rewards"):
        if len(row.get(name) or []) != settings.eval_episodes:
            return f"its {name} do not hold {settings.eval_episodes} episodes"
    return None


LEARNERS = Sweep(
    kind="learners",
    settings=LearnerSettings,
    task_fn="pdgc_core.study.sweeps.learners:run_learner_task",
    identity=("model", "variant", "seed"),
    key=task_key,
    results=("mean_reward", "end_game_mean_reward", "steps", "train_cpu_s"),
    order=("model", "variant", "seed"),
    check=_check_row,
)


def learner_tasks(
    models: Sequence[str],
    variants: Sequence[str],
    seeds: Sequence[int],
    settings: Any = None,
    agents: str | os.PathLike[str] | None = None,
) -> list[Task]:
    """One task per (model, variant, seed), in that order, its agent kept under ``agents``;
    repeats are refused naming the option."""
    settings = settings or LearnerSettings()
    keys = [make_model(m).key for m in models]
    for name in variants:
        for key in keys:
            _variant(name).how(key)  # a tuned variant of a model with no tuned settings: one line
    seeds = [check_int(s, "seed", 0) for s in seeds]
    refuse_repeats(list(models), "--models", lambda m: make_model(m).key)
    refuse_repeats(list(variants), "--variants")
    refuse_repeats(seeds, "--seeds")
    fixed = LEARNERS.settings_dict(settings)

    def items() -> Any:
        for key in keys:
            for name in variants:
                for seed in seeds:
                    task = {"model": key, "variant": name, "seed": seed, "settings": fixed}
                    if VARIANTS[name].tuned:
                        overrides, flags = VARIANTS[name].how(key)
                        task["tuned"] = {"overrides": overrides, "flags": flags}
                    if agents is not None:
                        task["agents"] = str(Path(agents) / task_key(key, name, seed))
                    yield task

    count = len(keys) * len(variants) * len(seeds)
    return LEARNERS.tasks(count, items, "--models, --variants and --seeds")


def learners_sweep(
    out_dir: str | os.PathLike[str],
    *,
    models: Sequence[str],
    variants: Sequence[str],
    seeds: Sequence[int],
    settings: LearnerSettings | None = None,
    runner: Runner | None = None,
) -> RunReport:
    """Run every missing task of the study into ``out_dir`` (resumable)."""
    settings = settings or LearnerSettings()
    tasks = learner_tasks(models, variants, seeds, settings, Path(out_dir) / AGENTS)
    return LEARNERS.run(out_dir, settings, tasks, runner or Runner(), task_check=_agent_kept)


def _agent_kept(task: Task, row: dict[str, Any]) -> str | None:
    """Why a row's kept agent does not count: missing, or other weights than the row's."""
    from pdgc_core.utils.files import sha256_file

    folder = Path(task.kwargs["agents"])
    if not (folder / KEPT[0]).is_file():
        return f"its agent is not in {folder}"
    if sha256_file(folder / KEPT[0]) != row.get("agent_sha256"):
        return f"the agent in {folder} is not the one it was scored with"
    return None


def load_learners(out_dir: str | os.PathLike[str]) -> SweepRows:
    """The rows of a learners folder that belong to it, and those left out (file -> why)."""
    return LEARNERS.load(out_dir)


def learner_scores(table: pd.DataFrame, end_game: bool = False) -> dict[tuple[str, str], np.ndarray]:
    """``(model, variant)`` -> its ``(seeds, episodes)`` evaluation rewards (with the end
    game: those of the agent with its tuned end-game rule), seeds in order."""
    column = "end_game_episode_rewards" if end_game else "episode_rewards"
    out = {}
    for (model, variant), part in table.sort_values("seed").groupby(["model", "variant"], sort=False):
        out[(model, variant)] = np.asarray(part[column].tolist(), dtype=float)
    return out
