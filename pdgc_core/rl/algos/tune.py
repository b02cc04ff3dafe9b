"""Hyperparameter tuning with Optuna on the task runner (``pdgc tune-agent``).

The driver owns the study (TPE sampler, median pruner, SQLite storage) and talks to it
through Optuna's ask-and-tell interface; each trial is a :class:`~pdgc_core.utils.runner.Task`
that trains one agent (:func:`run_trial`) and returns its periodic held-out scores, so the
workers (local processes or Ray tasks on a cluster) need no database.

**The objective** is the honest mean reward of the trial's kept agent on held-out episodes
(seed stream 2, :data:`pdgc_core.core.streams.Stream.HELD_OUT`): the best of its periodic
held-out scores, the same numbers the pruner sees. Never the evaluation stream (0): the
tables score every strategy on that stream, and tuning on it would fit the hyperparameters to
the very episodes the agent is judged on.

**Pruning.** A running task cannot be reached by the driver, so the driver gives each task,
when it is launched, the pruner's thresholds: for each held-out score ``k`` (after
``n_warmup_evals`` and once ``n_startup_trials`` trials are complete) the median of the
completed trials' ``k``-th scores. The task stops itself when its best score so far falls
below that median (what :class:`optuna.pruners.MedianPruner` decides). When it is back, the
driver replays its scores into the trial (``trial.report``, ``trial.should_prune``) before
``tell``, so the study records the pruner's own decision; a trial that stopped on a launch-time
threshold is told PRUNED even if trials finished since have moved the median. Limitation:
a trial launched beside others in one round sees the thresholds of the trials complete
before that round only.

**Resume.** Trials are asked in rounds of ``workers``; each trial's hyperparameters and
thresholds are stored with it (user attributes) and its row is written when its task ends
(``DIR/rows/trial<N>.json``). After an interruption (Ctrl-C, ``kill -9``) the same command
first finishes the trials left RUNNING (their rows, or runs them again: a trial is
deterministic given its parameters), then asks new ones. The TPE sampler is seeded anew
before each ask from ``(sampler_seed, trial number)``, so the suggestions depend only on the
finished trials, not on how often the driver was restarted: an interrupted study ends with
the same trials, and the same best trial, as an uninterrupted one.
"""

from __future__ import annotations

import json
import shutil
import socket
import time
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from pdgc_core.core.clock import clock_setting
from pdgc_core.rl.algos.registry import ALGORITHMS, algorithm_preset
from pdgc_core.rl.algos.settings import train_field
from pdgc_core.rl.algos.tune_inputs import (
    check_fixed,
    check_storage,
    check_trials_folder,
    mark_trials_folder,
)
from pdgc_core.rl.presets import _check_field, _field
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Task, check_backend, read_row, run_tasks

__all__ = [
    "TuneSettings",
    "check_fixed",
    "check_storage",
    "run_trial",
    "search_space",
    "summary",
    "tune_agent",
]

NETS = {"64x64": (64, 64), "128x128": (128, 128), "256x256": (256, 256), "64x64x64": (64, 64, 64)}
OFF_POLICY_NETS = {"64x64": (64, 64), "256x256": (256, 256), "400x300": (400, 300)}


def _ppo_space(suggest: Any, fixed: Mapping[str, Any]) -> dict[str, Any]:
    """After rl-zoo3's PPO space, at our scale (hundreds of environments, 200-step episodes)."""
    p: dict[str, Any] = {}
    n_envs = fixed.get("n_envs") or suggest("categorical", "n_envs", [64, 128, 256])
    n_steps = fixed.get("n_steps") or suggest("categorical", "n_steps", [16, 32, 64])
    p["n_envs"], p["n_steps"] = n_envs, n_steps
    p["batch_size"] = (n_envs * n_steps) // suggest("categorical", "n_minibatches", [1, 2, 4, 8])
    p["n_epochs"] = suggest("categorical", "n_epochs", [3, 5, 10])
    p["learning_rate"] = suggest("float", "learning_rate", 1e-4, 3e-3, log=True)
    p["lr_schedule"] = suggest("categorical", "lr_schedule", ["constant", "linear"])
    p["gamma"] = suggest("categorical", "gamma", [0.99, 0.995, 0.999, 1.0])
    p["gae_lambda"] = suggest("categorical", "gae_lambda", [0.9, 0.95, 0.98, 1.0])
    p["clip_range"] = suggest("categorical", "clip_range", [0.1, 0.2, 0.3])
    p["ent_coef"] = suggest("categorical", "ent_coef", [0.0, 1e-4, 1e-3])
    p["log_std_init"] = suggest("float", "log_std_init", -3.0, -0.5)
    p["net_arch"] = NETS[suggest("categorical", "net", list(NETS))]
    p["activation"] = suggest("categorical", "activation", ["tanh", "relu"])
    return p


def _off_policy_space(algo: str, suggest: Any, fixed: Mapping[str, Any]) -> dict[str, Any]:
    """After rl-zoo3's SAC, TD3 and TQC spaces; ``train_freq`` in VecEnv steps of ``n_envs``."""
    p: dict[str, Any] = {}
    p["n_envs"] = fixed.get("n_envs") or suggest("categorical", "n_envs", [16, 64, 256])
    p["learning_rate"] = suggest("float", "learning_rate", 1e-4, 3e-3, log=True)
    p["batch_size"] = suggest("categorical", "batch_size", [256, 512, 1024])
    p["buffer_size"] = suggest("categorical", "buffer_size", [100_000, 300_000, 1_000_000])
    p["learning_starts"] = suggest("categorical", "learning_starts", [1_000, 10_000])
    p["gamma"] = suggest("categorical", "gamma", [0.99, 0.995, 0.999, 1.0])
    p["tau"] = suggest("categorical", "tau", [0.002, 0.005, 0.01, 0.02])
    p["train_freq"] = suggest("categorical", "train_freq", [1, 2, 4])
    p["gradient_steps"] = suggest("categorical", "gradient_steps", [1, 4, 8, 16])
    p["net_arch"] = OFF_POLICY_NETS[suggest("categorical", "net", list(OFF_POLICY_NETS))]
    if algo == "td3":
        p["action_noise"] = suggest("categorical", "action_noise", [0.05, 0.1, 0.2, 0.3])
    if algo == "tqc":
        p["top_quantiles_to_drop"] = suggest("int", "top_quantiles_to_drop", 0, 5)
        p["n_quantiles"] = suggest("categorical", "n_quantiles", [10, 25, 50])
    return p


def search_space(algo: str, trial: Any, fixed: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The preset overrides of one trial (``trial``: an Optuna trial or ``FixedTrial``); the
    ``fixed`` settings are not searched and override what the space gives. Net sizes are in
    the space (``net``)."""
    fixed = dict(fixed or {})

    def suggest(kind: str, name: str, *args: Any, **kw: Any) -> Any:
        return getattr(trial, f"suggest_{kind}")(name, *args, **kw)

    if algo in ("ppo", "recurrent-ppo"):
        p = _ppo_space(suggest, fixed)
        if algo == "recurrent-ppo":
            p["lstm_hidden_size"] = suggest("categorical", "lstm_hidden_size", [16, 32, 64, 128])
    elif algo in ALGORITHMS:
        p = _off_policy_space(algo, suggest, fixed)
    else:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}")
    p.update(fixed)
    if "batch_size" in p and "n_steps" in p and "n_minibatches" not in fixed:
        p["batch_size"] = max(2, min(p["batch_size"], p["n_envs"] * p["n_steps"]))
    return p


# -- in the worker -----------------------------------------------------------------------------
def run_trial(
    model: str,
    algo: str,
    overrides: dict[str, Any],
    steps: int,
    seed: int,
    eval_every: int,
    eval_episodes: int,
    thresholds: list[float | None],
    out: str,
    truncate: bool = False,
    time_feature: bool | str = False,
) -> dict[str, Any]:
    """Train one trial's agent into ``out``; its held-out scores, objective and cost as a row.
    It stops at held-out score ``k`` when its best so far is below ``thresholds[k]``."""
    from pdgc_core.rl.algos.settings import TrainSettings
    from pdgc_core.rl.train import train

    folder = Path(out)
    if folder.exists():  # a run cut short by a stop: the trial starts again
        shutil.rmtree(folder)
    values: list[float] = []

    def on_eval(k: int, value: float) -> bool:
        values.append(float(value))
        limit = thresholds[k] if k < len(thresholds) else None
        return limit is None or max(values) >= limit

    cpu0, wall0 = time.process_time(), time.perf_counter()
    preset = algorithm_preset(algo, "default", **overrides)
    how = {"truncate": truncate, "time_feature": time_feature, "eval_episodes": eval_episodes}
    settings = TrainSettings(steps, seed, preset, algo, eval_every=eval_every, **how)
    command = f"pdgc tune-agent trial of {algo} on {model}"
    result = train(model, settings, folder, on_eval=on_eval, command=command)
    return {
        "values": values,
        "objective": float(result.best_eval_reward),  # the kept agent's held-out honest mean
        "stopped_early": bool(result.stopped_early),
        "steps": int(result.steps),
        "best_steps": int(result.best_steps),
        "cpu_s": round(time.process_time() - cpu0, 2),
        "wall_s": round(time.perf_counter() - wall0, 2),
        "host": socket.gethostname(),
        "agent": str(folder),
    }


# -- in the driver -----------------------------------------------------------------------------
@dataclass(frozen=True)
class TuneSettings:
    """What defines a tuning study (recorded in the storage; a resume must match). Every field
    but ``model`` (the command's MODEL) and ``fixed`` (its ``--fix``) is a ``pdgc tune-agent``
    flag, with its help text and range here."""

    model: str
    steps: int = _field(MISSING, "training steps per trial", 1, metavar="S")
    algo: str = _field("ppo", "algorithm to tune", choices=tuple(ALGORITHMS))
    seed: int = _field(0, "training seed of every trial (and of its held-out episodes)", 0, metavar="S")
    sampler_seed: int = _field(0, "seed of the TPE sampler", 0, metavar="S")
    eval_every: int = _field(0, "steps between held-out scores (0: a tenth of --steps)", 0)
    eval_episodes: int = _field(100, "held-out episodes per score (stream 2)", 1)
    n_startup_trials: int = _field(5, "random trials first", 0, flag="--startup-trials")
    n_warmup_evals: int = _field(
        2, "held-out scores before pruning may stop a trial", 0, flag="--warmup-evals"
    )
    truncate: bool = train_field("truncate")
    time_feature: bool | str = train_field("time_feature")
    fixed: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_feature", clock_setting(self.time_feature))
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(ALGORITHMS)}")
        for f in fields(self):
            if "range" in f.metadata and f.name not in ("algo", "time_feature"):
                _check_field(f.name, str(f.type), getattr(self, f.name), f.metadata["range"], "tune setting")

    @property
    def every(self) -> int:
        return self.eval_every or max(1, self.steps // 10)

    def to_json(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))


def _finished_states() -> tuple[Any, ...]:
    from optuna.trial import TrialState

    return (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)


def _sampler(settings: TuneSettings, number: int) -> Any:
    import optuna

    seed = int(np.random.SeedSequence([settings.sampler_seed, number]).generate_state(1)[0])
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=settings.n_startup_trials)


def _thresholds(study: Any, settings: TuneSettings) -> list[float | None]:
    """The median pruner's bar at each held-out score, from the trials complete now."""
    from optuna.trial import TrialState

    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    n_evals = settings.steps // settings.every + 2
    out: list[float | None] = []
    for k in range(n_evals):
        vals = [t.intermediate_values[k] for t in done if k in t.intermediate_values]
        ok = k >= settings.n_warmup_evals and len(done) >= max(1, settings.n_startup_trials) and vals
        out.append(float(np.median(vals)) if ok else None)
    return out


def _complete_ask(study: Any, settings: TuneSettings, frozen: Any) -> Any:
    """A trial left RUNNING by a driver stopped between ``ask`` and storing what its task
    needs: its overrides from its parameters (those not yet suggested are suggested now),
    its thresholds from the same finished trials (none has finished since it was asked)."""
    import optuna

    attrs = frozen.user_attrs
    if "overrides" in attrs and "thresholds" in attrs:
        return frozen
    trial = optuna.trial.Trial(study, frozen._trial_id)
    if "overrides" not in attrs:  # parameters suggested already keep their values
        study.sampler = _sampler(settings, frozen.number)
        trial.set_user_attr("overrides", search_space(settings.algo, trial, settings.fixed))
    if "thresholds" not in attrs:
        trial.set_user_attr("thresholds", _thresholds(study, settings))
    return next(t for t in study.get_trials(deepcopy=False) if t.number == frozen.number)


def _task(settings: TuneSettings, frozen: Any, out: Path) -> Task:
    key = f"trial{frozen.number:04d}"
    kwargs = {
        "model": settings.model,
        "algo": settings.algo,
        "overrides": frozen.user_attrs["overrides"],
        "steps": settings.steps,
        "seed": settings.seed,
        "eval_every": settings.every,
        "eval_episodes": settings.eval_episodes,
        "thresholds": frozen.user_attrs["thresholds"],
        "out": str(out / "agents" / key),
        "truncate": settings.truncate,
        "time_feature": settings.time_feature,
    }
    return Task(key, "pdgc_core.rl.algos.tune:run_trial", kwargs)


def _tell(study: Any, frozen: Any, row: dict[str, Any] | None, failure: str | None) -> None:
    import optuna
    from optuna.trial import TrialState

    trial = optuna.trial.Trial(study, frozen._trial_id)
    if row is None:
        trial.set_user_attr("failure", failure or "no row")
        study.tell(trial, state=TrialState.FAIL)
        return
    for key in ("cpu_s", "wall_s", "steps", "agent"):
        trial.set_user_attr(key, row[key])
    for k, value in enumerate(row["values"]):
        if k not in frozen.intermediate_values:  # a resumed driver may have replayed some
            trial.report(value, k)
        if trial.should_prune():
            study.tell(trial, state=TrialState.PRUNED)
            return
    if row["stopped_early"]:
        study.tell(trial, state=TrialState.PRUNED)
    else:
        study.tell(trial, row["objective"])


def tune_agent(
    settings: TuneSettings,
    trials: int,
    storage: str | Path,
    out_dir: str | Path | None = None,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Run (or resume) the study in SQLite file ``storage`` until ``trials`` trials are
    finished; agents and rows in ``out_dir`` (default: beside the storage, ``<stem>_trials``).
    Returns a summary: the best trial, its parameters and value, the counts and CPU seconds."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    trials = check_int(trials, "trials", 1)
    workers = check_int(workers, "workers", 1)
    path = Path(storage)
    check_storage(path)
    check_fixed(settings.algo, settings.fixed)
    out = Path(out_dir) if out_dir is not None else path.with_name(f"{path.stem}_trials")
    name = f"{settings.model}-{settings.algo}"
    check_trials_folder(out, path, name, fresh=not path.exists())
    check_backend(backend, workers, address)  # before the study file is written
    path.parent.mkdir(parents=True, exist_ok=True)
    pruner = optuna.pruners.MedianPruner(
        n_startup_trials=settings.n_startup_trials, n_warmup_steps=settings.n_warmup_evals
    )
    study = optuna.create_study(
        storage=f"sqlite:///{path}",
        study_name=name,
        direction="maximize",
        sampler=_sampler(settings, 0),
        pruner=pruner,
        load_if_exists=True,
    )
    _check_recorded(study, settings, path)
    mark_trials_folder(out, path, name)
    rows = out / "rows"
    failures: dict[str, str] = {}
    stop_ray = _start_ray(backend, address, workers)  # once, not once a round
    try:
        _run_rounds(study, settings, trials, out, rows, failures, backend, workers, address, progress)
    finally:
        stop_ray()
    return summary(study, failures)


def _check_recorded(study: Any, settings: TuneSettings, path: Path) -> None:
    """Record the study's settings, or refuse a resume with other ones. A setting missing from
    what a study recorded (one added to :class:`TuneSettings` since) reads as its default."""
    recorded = study.user_attrs.get("settings")
    now = settings.to_json()
    if recorded is None:
        study.set_user_attr("settings", now)
        return
    defaults = {f.name: f.default for f in fields(TuneSettings) if f.default is not MISSING}
    recorded = {**{k: defaults[k] for k in now if k not in recorded and k in defaults}, **recorded}
    diff = sorted(k for k in now if recorded.get(k) != now[k])
    if diff:
        raise ValueError(f"--storage {path} holds a study of other settings ({', '.join(diff)} differ)")


def _start_ray(backend: str, address: str | None, workers: int) -> Any:
    """Join (or start) Ray for the whole study; returns what ends it (nothing to end locally)."""
    if backend != "ray":
        return lambda: None
    try:
        import ray
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: install the 'distributed' extra") from None
    if ray.is_initialized():
        return lambda: None
    opts: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    opts.update({"address": address} if address is not None else {"address": "local", "num_cpus": workers})
    ray.init(**opts)
    return ray.shutdown


def _run_rounds(
    study: Any,
    settings: TuneSettings,
    trials: int,
    out: Path,
    rows: Path,
    failures: dict[str, str],
    backend: str,
    workers: int,
    address: str | None,
    progress: bool,
) -> None:
    """Ask a round of ``workers`` trials (first those left RUNNING), run them, tell them; again."""
    from optuna.trial import TrialState

    while True:
        finished = study.get_trials(deepcopy=False, states=_finished_states())
        running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        while len(running) < workers and len(finished) + len(running) < trials:
            study.sampler = _sampler(settings, len(study.trials))
            trial = study.ask()
            trial.set_user_attr("overrides", search_space(settings.algo, trial, settings.fixed))
            trial.set_user_attr("thresholds", _thresholds(study, settings))
            running = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        if not running:
            break
        running = [_complete_ask(study, settings, t) for t in sorted(running, key=lambda t: t.number)]
        report = run_tasks(
            [_task(settings, t, out) for t in running],
            rows,
            backend=backend,
            workers=workers,
            address=address,
            progress=progress,
        )
        failures.update(report.failed)
        for frozen in running:
            key = f"trial{frozen.number:04d}"
            row = read_row(rows / f"{key}.json") if (rows / f"{key}.json").is_file() else None
            _tell(study, frozen, row, report.failed.get(key))


def summary(study: Any, failures: Mapping[str, str]) -> dict[str, Any]:
    """The study in numbers: the best trial (number, value, preset overrides), the counts of
    complete, pruned and failed trials, and the CPU seconds of all trials' tasks."""
    from optuna.trial import TrialState

    all_trials = study.get_trials(deepcopy=False)
    complete = [t for t in all_trials if t.state == TrialState.COMPLETE]
    counts = {
        s.name.lower(): sum(t.state == s for t in all_trials)
        for s in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    }
    best = max(complete, key=lambda t: (t.value, -t.number)) if complete else None
    return {
        "study": study.study_name,
        "trials": len(all_trials),
        **counts,
        "best_trial": None if best is None else best.number,
        "best_value": None if best is None else float(best.value),
        "best_params": None if best is None else best.params,
        "best_overrides": None if best is None else best.user_attrs.get("overrides"),
        "best_agent": None if best is None else best.user_attrs.get("agent"),
        "cpu_s": round(sum(float(t.user_attrs.get("cpu_s", 0.0)) for t in all_trials), 1),
        "failures": dict(failures),
        "objective": "honest mean reward on held-out episodes (stream 2) of each trial's kept agent",
    }
