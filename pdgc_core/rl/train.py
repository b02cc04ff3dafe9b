"""Train any algorithm of the registry (PPO, SAC, TD3, TQC, RecurrentPPO) on a fishery model,
keep the best agent, resume after a stop: the one training loop.

``train(model, settings, out_dir)`` (``settings``: a
:class:`~pdgc_core.rl.algos.settings.TrainSettings`) writes into ``out_dir``:

* the best agent seen so far (see below): ``agent.pt`` + ``agent.json``, one format for
  every algorithm (:class:`~pdgc_core.rl.algos.agent.AgentPolicy`, loaded with
  :func:`~pdgc_core.rl.algos.agent.load_agent`);
* ``progress.csv``: the learning curve, one row per evaluation (``steps``,
  ``mean_episode_reward`` of recent training episodes, ``eval_mean_reward`` ...);
* ``checkpoints/ckpt_<steps>/``: the full training state (:mod:`pdgc_core.rl.checkpoints`;
  for SAC, TD3 and TQC the replay buffer too), so that ``resume=True`` continues after an
  interruption exactly as the uninterrupted run would have (same kept agent, same
  ``progress.csv`` but for ``wall_s``). No pickles anywhere.

A score can fall late in training, so every ``eval_every`` steps (at the start of a rollout)
the deterministic policy is scored by its honest mean reward on ``eval_episodes`` held-out
episodes (seed stream 2, disjoint from training, stream 1, and from evaluation, stream 0) and
the best one is kept as the result.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from stable_baselines3.common.callbacks import BaseCallback

from pdgc_core.core.artifacts import (
    MANIFEST,
    format_kind,
    read_json,
    read_manifest,
    refuse_other_kind,
    write_folder,
)
from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.clock import clock_setting, clock_width
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.core.streams import Stream
from pdgc_core.rl.algos.agent import save_agent
from pdgc_core.rl.algos.models import actor_weights, build_model, live_agent
from pdgc_core.rl.algos.settings import TrainSettings
from pdgc_core.rl.checkpoints import (
    ResumeError,
    check_same_run,
    checkpoints,
    load_checkpoint,
    run_identity,
    save_checkpoint,
)
from pdgc_core.rl.filenames import AGENT_FORMAT, AGENT_META, AGENT_WEIGHTS
from pdgc_core.rl.randomise import CURRICULUM_SHARE, Randomisation, episode_params
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.progress import progress_bar

__all__ = ["HELD_OUT_STREAM", "ResumeError", "TrainResult", "evaluate_held_out", "run_identity", "train"]
__all__ += ["CONVERGENCE_RULE", "check_memory", "discard_unfinished_start", "has_tensorboard", "plateaued"]
__all__ += ["TrainSettings", "run_record", "unfinished_start"]

HELD_OUT_STREAM = Stream.HELD_OUT
CURVE_COLUMNS = [
    "steps",
    "mean_episode_reward",
    "mean_episode_length",
    "eval_mean_reward",
    "eval_survival",
    "eval_mean_length",
    "best_eval_reward",
    "wall_s",
    "eval_ci95",
]
MIN_EVALS = 6  # held-out scores before the convergence rule may stop a run
CONVERGENCE_RULE = (
    "converged: the best held-out score of the last third of the evaluations exceeds the best of "
    "the earlier ones by less than the 95 % half-width of that earlier best (checked at each "
    f"evaluation from the {MIN_EVALS}th on; --steps is the cap)"
)
_clock = time.perf_counter  # the wall clock of progress.csv (tests replace it)


@dataclass
class TrainResult:
    out_dir: Path
    steps: int  # environment steps trained in total
    best_eval_reward: float
    best_steps: int  # steps at which the kept agent was taken
    seconds: float  # wall time of this call
    curve: pd.DataFrame = field(repr=False)
    spec: ModelSpec | None = field(default=None, repr=False)  # the model trained on
    algo: str = "ppo"
    stopped_early: bool = False  # stopped by ``on_eval`` (a tuning trial's pruning)
    converged: bool = False  # stopped by the convergence rule
    model: Any = field(default=None, repr=False)  # the SB3 model at the end of training

    @property
    def policy(self) -> Any:
        from pdgc_core.rl.algos.agent import load_agent

        return load_agent(self.out_dir, self.spec)


def evaluate_held_out(
    spec: ModelSpec, policy: Any, seed: int, n_episodes: int, randomise: Randomisation | None = None
) -> dict[str, float]:
    """Honest mean reward, survival and length on held-out episodes (seed stream 2); with
    ``randomise``, each on its own model perturbed at the target strength."""
    seeds = episode_seeds(seed, n_episodes, stream=HELD_OUT_STREAM)
    params = None if randomise is None else episode_params(spec, randomise.sigma, seeds)
    r = rollout(spec, policy, seeds, params=params)
    spread = float(np.std(r.reward, ddof=1)) if len(seeds) > 1 else math.nan
    return {
        "eval_mean_reward": float(r.reward.mean()),
        "eval_survival": float(r.survived.mean()),
        "eval_mean_length": float(r.length.mean()),
        "eval_ci95": 1.96 * spread / math.sqrt(len(seeds)),  # half-width of the mean's interval
    }


def plateaued(means: list[float], half_widths: list[float], min_evals: int = MIN_EVALS) -> bool:
    """The convergence rule (:data:`CONVERGENCE_RULE`) on a held-out curve so far."""
    n = len(means)
    if n < max(min_evals, 3):
        return False
    cut = n - max(1, n // 3)
    earlier = int(np.argmax(means[:cut]))
    width = half_widths[earlier] if math.isfinite(half_widths[earlier]) else 0.0
    return max(means[cut:]) < means[earlier] + width


SAVED = (AGENT_META, AGENT_WEIGHTS)  # the kept agent's metadata and weights, every algorithm


def _live(run: dict[str, Any], model: Any) -> Any:
    """The current deterministic policy of ``model``, as it would be saved."""
    return live_agent(run["algo"], model, run["spec"])


def _keep(run: dict[str, Any], model: Any, policy: Any) -> None:
    """Save ``policy`` (the live one) as the run's kept agent."""
    meta = {
        **policy.metadata,
        **run["meta"],
        "steps": int(model.num_timesteps),
        "best_eval_reward": run["best"],
    }
    save_agent(run["out"], actor_weights(run["algo"], model), run["spec"], **meta)


# -- the learning curve ------------------------------------------------------------------------
def _read_curve(out: Path) -> list[dict[str, Any]]:
    path = out / "progress.csv"
    if not path.is_file():
        return []
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            columns = reader.fieldnames or []
        for row in rows:
            int(float(row["steps"]))
    except (OSError, UnicodeDecodeError, csv.Error, KeyError, TypeError, ValueError):
        columns = []
    if columns == CURVE_COLUMNS[:-1]:  # a curve written before the intervals were kept
        rows = [{**r, "eval_ci95": "nan"} for r in rows]
    elif columns != CURVE_COLUMNS:
        raise ValueError(
            f"cannot resume: {path} is not this run's learning curve (columns {', '.join(CURVE_COLUMNS)}); "
            "restore it or train into a new folder"
        )
    return rows


def _write_curve(out: Path, rows: list[dict[str, Any]]) -> None:
    def write(p: Path) -> None:
        with p.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
            w.writeheader()
            w.writerows(rows)

    atomic_write(out / "progress.csv", write)


class _Trainer(BaseCallback):
    """Evaluates, logs, checkpoints and keeps the best agent at each rollout start."""

    def __init__(self, run: dict[str, Any], rows: list[dict[str, Any]], bar: Any) -> None:
        super().__init__()
        self.run, self.rows, self.bar = run, rows, bar
        self.last_eval = run["last_eval"]
        self.t0 = _clock()
        self.stopped = False

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return not self.stopped

    def _on_rollout_start(self) -> None:
        if not self.stopped and self.num_timesteps - self.last_eval >= self.run["eval_every"]:
            self.checkpoint()

    def checkpoint(self) -> None:
        run, model = self.run, self.model
        self.last_eval = model.num_timesteps
        policy = _live(run, model)
        scores = evaluate_held_out(run["spec"], policy, run["seed"], run["eval_episodes"], run["randomise"])
        eps = [e["r"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        lens = [e["l"] for e in model.ep_info_buffer] if model.ep_info_buffer else []
        if scores["eval_mean_reward"] > run["best"]:
            run["best"], run["best_steps"] = scores["eval_mean_reward"], int(model.num_timesteps)
            _keep(run, model, policy)
        self.rows.append(
            {
                "steps": int(model.num_timesteps),
                "mean_episode_reward": float(np.mean(eps)) if eps else math.nan,
                "mean_episode_length": float(np.mean(lens)) if lens else math.nan,
                **scores,
                "best_eval_reward": run["best"],
                "wall_s": round(run["wall_before"] + _clock() - self.t0, 3),
            }
        )
        for key in ("eval_mean_reward", "eval_survival"):
            self.logger.record(f"eval/{key}", scores[key])
        _write_curve(run["out"], self.rows)
        means = [float(r["eval_mean_reward"]) for r in self.rows]
        if run["converge"] and plateaued(means, [float(r["eval_ci95"]) for r in self.rows]):
            self.stopped = run["converged"] = True
        extra = {"best": run["best"], "best_steps": run["best_steps"], "last_eval": self.last_eval}
        extra.update(run=run["identity"], wall_s=self.rows[-1]["wall_s"], converged=run["converged"])
        extra["cpu_s"] = round(run["cpu_before"] + time.process_time() - run["cpu0"], 3)
        save_checkpoint(model, run["out"], extra)
        on_eval = run["on_eval"]
        if on_eval is not None and not on_eval(len(self.rows) - 1, scores["eval_mean_reward"]):
            self.stopped = True


def train(
    model: str | ModelSpec,
    settings: TrainSettings,
    out_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = False,
    command: str | None = None,
    n_threads: int = 1,
    callback: BaseCallback | None = None,
    tensorboard: str | Path | None = None,
    on_eval: Callable[[int, float], bool] | None = None,
) -> TrainResult:
    """Train ``model`` as ``settings`` say (:class:`~pdgc_core.rl.algos.settings.TrainSettings`:
    the algorithm, its preset, the steps, the seed, what the agent sees, the held-out scores)
    into ``out_dir``; see the module docstring.

    The keyword arguments are not settings of the run but of this call: where it writes
    (``out_dir``; ``tensorboard``, a folder for SB3's logs), how it is watched (``progress``,
    ``callback``, an extra SB3 callback; ``on_eval(k, value)``, called after the ``k``-th
    held-out score, False stopping training: a tuning trial's pruning), what it records as
    its command and how many torch threads it uses. None of them changes what is trained, so
    ``resume=True`` (continue from the newest checkpoint in ``out_dir``) checks that the
    settings are the recorded ones and lets these differ.
    """
    spec = make_model(model)
    if not isinstance(settings, TrainSettings):
        raise ValueError(f"settings must be TrainSettings, got {type(settings).__name__}")
    algo, cfg, seed, steps = settings.algo, settings.preset, settings.seed, settings.steps
    across = _randomisation(settings.randomise, settings.curriculum, steps)
    how = {"truncate": settings.truncate, "time_feature": settings.time_feature, "stack": settings.stack}
    check_memory(spec, cfg, settings.stack, settings.time_feature, settings.eval_episodes, algo)
    out = Path(out_dir)
    if tensorboard is not None and not has_tensorboard():
        raise ValueError("TensorBoard logs need the tensorboard package (the rl extra: pip install '.[rl]')")
    tb = str(tensorboard) if tensorboard is not None else None
    identity, meta = run_record(spec, settings, out, command)
    resume = _check_folder(out, algo, resume, identity)
    eval_every = settings.eval_every or max(getattr(cfg, "rollout_size", 1), steps // 40)
    out.mkdir(parents=True, exist_ok=True)
    old_threads = torch.get_num_threads()
    torch.set_num_threads(n_threads)
    t0 = time.perf_counter()
    try:
        sb3 = build_model(algo, spec, cfg, seed, tensorboard=tb, randomise=across, **how)
        run = {"spec": spec, "algo": algo, "seed": seed, "out": out, "meta": meta, "eval_every": eval_every}
        run.update(identity=identity, randomise=across, eval_episodes=settings.eval_episodes, on_eval=on_eval)
        run.update(best=-math.inf, best_steps=0, last_eval=0, wall_before=0.0, cpu_before=0.0)
        run.update(converge=settings.converge, converged=False, cpu0=time.process_time())
        trainer = _learn(sb3, run, steps, resume, progress, callback)
    finally:
        torch.set_num_threads(old_threads)
    return _finish(sb3, run, trainer, time.perf_counter() - t0)


def run_record(
    spec: ModelSpec, settings: TrainSettings, out: Path, command: str | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's identity (compared on resume) and the metadata its saved agent starts with
    (the identity, the target steps, the held-out stream, the command: ``command`` or the
    ``pdgc train`` command of these settings)."""
    across = _randomisation(settings.randomise, settings.curriculum, settings.steps)
    seen = (settings.time_feature, settings.stack)  # what the agent sees
    cfg, algo = settings.preset, settings.algo
    identity = run_identity(
        spec, cfg, settings.seed, settings.truncate, settings.eval_episodes, *seen, across, algo
    )
    if settings.converge:  # recorded only when used: earlier runs' identities stay as they were
        identity["converge"] = CONVERGENCE_RULE
    meta = {**identity, "target_steps": settings.steps, "eval_stream": HELD_OUT_STREAM}
    meta["command"] = command or _command(spec, settings, out, across)
    return identity, meta


def _finish(sb3: Any, run: dict[str, Any], trainer: _Trainer, seconds: float) -> TrainResult:
    """Complete the saved folder's metadata; the run's result."""
    rows, steps = trainer.rows, int(sb3.num_timesteps)
    cpu_s = run["cpu_before"] + time.process_time() - run["cpu0"]
    ending = {"converged": run["converged"], "train_cpu_s": round(cpu_s, 3)} if run["converge"] else {}
    _finish_metadata(run["out"], steps, rows, SAVED, ending)
    curve = pd.DataFrame(rows, columns=CURVE_COLUMNS).astype(float)
    result = TrainResult(run["out"], steps, run["best"], run["best_steps"], seconds, curve, run["spec"])
    result.algo, result.model, result.converged = run["algo"], sb3, run["converged"]
    result.stopped_early = trainer.stopped and not run["converged"]
    return result


def _check_folder(out: Path, algo: str, resume: bool, identity: dict[str, Any]) -> bool:
    """Refuse a folder that cannot take this run; whether training resumes there."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder")
    meta_name, weights_name = SAVED
    # before training: saving would delete the files of another kind of folder
    refuse_other_kind(out, format_kind(AGENT_FORMAT))
    ckpts = checkpoints(out)
    if not ckpts and unfinished_start(out, meta_name):
        discard_unfinished_start(out, (meta_name, weights_name))  # nothing of it can be continued
        resume = False
    if resume and not ckpts:
        raise ResumeError(f"nothing to resume: no checkpoint in {out / 'checkpoints'}")
    if not resume and ((out / meta_name).exists() or (out / "progress.csv").exists() or ckpts):
        raise ResumeError(
            f"{out} already holds a training run; continue it with resume=True or use a new folder",
            f"{out} already holds a training run; continue it with --resume or use a new folder",
        )
    if resume:
        check_same_run(out, ckpts[-1], identity, meta_name)
    return resume


def _learn(
    sb3: Any, run: dict[str, Any], steps: int, resume: bool, progress: bool, callback: BaseCallback | None
) -> _Trainer:
    """Continue from the newest checkpoint if ``resume``; learn up to ``steps``; score the end."""
    out = run["out"]
    rows: list[dict[str, Any]] = []
    if resume:
        state = load_checkpoint(sb3, checkpoints(out)[-1])
        run.update(best=state["best"], best_steps=state["best_steps"], last_eval=state["last_eval"])
        run["wall_before"] = state.get("wall_s", 0.0)
        run.update(cpu_before=state.get("cpu_s", 0.0), converged=bool(state.get("converged", False)))
        rows = [r for r in _read_curve(out) if int(float(r["steps"])) <= sb3.num_timesteps]
    done = int(sb3.num_timesteps)
    label = f"{run['algo'].upper()} steps"
    bar = progress_bar(steps, label, enabled=progress, unit="step", unit_scale=True, initial=done)
    trainer = _Trainer(run, rows, bar)
    try:
        if done < steps and not run["converged"]:
            cbs = [trainer] + ([callback] if callback is not None else [])
            sb3.learn(steps - done, callback=cbs, reset_num_timesteps=not resume, tb_log_name=run["algo"])
        if not trainer.stopped and (trainer.last_eval < sb3.num_timesteps or not rows):
            trainer.checkpoint()
    finally:
        bar.close()
    return trainer


def _command(spec: ModelSpec, settings: TrainSettings, out: Path, across: Any) -> str:
    """The ``pdgc train`` command of a run started from the library."""
    text = f"pdgc train {spec.key} --steps {settings.steps} --seed {settings.seed} --out {out}"
    text += f" --preset {settings.preset.name}"
    text += f" --algo {settings.algo}" if settings.algo != "ppo" else ""
    text += " --truncate" if settings.truncate else ""
    kind = clock_setting(settings.time_feature)
    text += "" if kind is False else " --time-feature" + ("" if kind is True else f" {kind}")
    text += f" --stack {settings.stack}" if settings.stack > 1 else ""
    text += f" --randomise {across.sigma:g}" if across is not None else ""
    return text + (" --curriculum" if settings.curriculum else "")


def unfinished_start(out: Path, meta_name: str) -> bool:
    """Whether ``out`` holds a run stopped before its first checkpoint: a kept policy whose
    metadata has no ``total_steps`` (written when a run ends), or only a learning curve."""
    meta = out / meta_name
    if not meta.is_file():
        return (out / "progress.csv").is_file()
    try:
        data = json.loads(meta.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False  # damaged: refused by name where the folder is read
    return isinstance(data, dict) and "target_steps" in data and "total_steps" not in data


def discard_unfinished_start(out: Path, names: tuple[str, ...]) -> None:
    """Remove what a run stopped before its first checkpoint left, so it starts again cleanly."""
    for name in (*names, MANIFEST, "progress.csv"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "checkpoints", ignore_errors=True)


def _randomisation(sigma: float | None, curriculum: bool, steps: int) -> Randomisation | None:
    """The run's :class:`Randomisation` (None: the nominal model only)."""
    if sigma is None:
        if curriculum:
            raise ValueError("a curriculum needs a randomisation strength (randomise=sigma)")
        return None
    return Randomisation(sigma, int(CURRICULUM_SHARE * steps) if curriculum else 0)


def _finish_metadata(
    out: Path, total: int, rows: list[dict[str, Any]], names: tuple[str, str], ending: dict[str, Any]
) -> None:
    """Record the total steps (and ``ending``: whether it converged, its CPU seconds) in the
    metadata, rewritten with its weights, all or nothing."""
    meta_name, weights_name = names
    paths = read_manifest(out, [meta_name, weights_name])
    meta = read_json(paths[meta_name])
    meta["total_steps"] = total
    meta["train_wall_s"] = float(rows[-1]["wall_s"]) if rows else None
    meta.update(ending)
    write_folder(out, {weights_name: paths[weights_name].read_bytes(), meta_name: json.dumps(meta, indent=2)})


def check_memory(
    spec: ModelSpec, preset: Any, stack: int, time_feature: bool | str, eval_episodes: int, algo: str = "ppo"
) -> None:
    """Refuse, before anything is allocated, a run whose environments, buffer (the replay
    buffer of an off-policy algorithm, PPO's rollout) or held-out batch cannot fit in memory."""
    from pdgc_core.core.memory import check_fits, training_bytes

    n_obs = (spec.n_species + clock_width(time_feature)) * stack
    if hasattr(preset, "buffer_size"):
        transitions = preset.buffer_size  # SB3 allocates the whole buffer at the start
        what = f"{preset.n_envs} environments and a replay buffer of {preset.buffer_size} transitions"
    else:
        transitions = preset.n_envs * preset.n_steps
        what = f"{preset.n_envs} environments x {preset.n_steps} steps a rollout"
    need = training_bytes(spec, preset.n_envs, transitions, n_obs, eval_episodes)
    check_fits(need, f"training {algo} with {what}")


def has_tensorboard() -> bool:
    """Whether SB3 can write TensorBoard logs here (the tensorboard package is importable)."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True
