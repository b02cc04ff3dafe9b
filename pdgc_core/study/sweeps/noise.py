"""The noise sweep: every strategy under measurement or implementation error.

One task per (model, noise level, strategy), each a sealed JSON row of the sweep base
(:class:`pdgc_core.study.sweeps.base.Sweep`). A noise level is a pair ``(s_m, s_i)``:
measurement error alone (``s_i = 0``) or implementation error alone (``s_m = 0``). Each
task tunes or trains its strategy under its own noise (policies act on the estimates), then
scores it on the same ``eval_episodes`` episodes as every other task: the process noise of
an episode is the same at every noise level (common random numbers), so differences between
levels are the noise's doing, not the draw's.

Strategies (:data:`STRATEGIES`):

* ``cesc``, ``cmort``, ``precautionary``: the classical rules tuned on the grid under the noise;
* ``cesc_fixed``: CEsc tuned without noise, applied to the noisy estimates (the rule a manager
  who ignores the noise would use; the gap to ``cesc`` is the value of re-tuning);
* ``ppo``: PPO trained under the noise until its held-out curve has plateaued (the
  convergence rule of :mod:`pdgc_core.rl.train`, ``train_steps`` the cap; without
  ``converge``, for ``train_steps`` steps), once per training seed
  (``train_seeds`` of them; the row gives the across-seed mean with its interval over seeds
  and episodes, each seed's mean, steps and whether it converged);
* ``ppo_stack``: PPO that sees the last ``stack`` estimates (the filtering learner), when
  :mod:`pdgc_core.rl` offers it;
* ``optimal``: the DP policy. Under implementation error alone the problem is an MDP and
  the DP (of :mod:`pdgc_core.optimal`) takes the expectation over the action noise; under
  measurement error it is a POMDP and the row is the certainty-equivalent policy: the
  noiseless optimum applied to the estimate (not the POMDP's optimum).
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

from pdgc_core.core.models import check_noise_level, make_model
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.tuning import tune
from pdgc_core.study.sweeps.base import Sweep, SweepRows, refuse_repeats
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Runner, RunReport, Task, host

__all__ = [
    "LABELS",
    "LEVELS",
    "NOISE",
    "STRATEGIES",
    "NoiseSettings",
    "load_noise",
    "load_noise_table",
    "noise_levels",
    "noise_sweep",
    "noise_tasks",
    "run_noise_task",
    "same_as_learners",
    "summarise_noise",
]

NOISE_VALUES = (0.0, 0.05, 0.1, 0.2, 0.3)
MODELS = ("model1", "model3", "model4")
STRATEGIES = ("cesc", "cesc_fixed", "cmort", "precautionary", "ppo", "ppo_stack", "optimal")
LABELS = {
    "cesc": "CEsc",
    "cesc_fixed": "CEsc (tuned without noise)",
    "cmort": "CMort",
    "precautionary": "Precautionary",
    "ppo": "PPO",
    "ppo_stack": "PPO (last k estimates)",
    "optimal": "Optimal (DP; CE under measurement error)",
}
RESULT_FIELDS = ("mean_reward", "ci_low", "ci_high", "sd_reward", "survival")
KEY_DECIMALS = 2  # a noise level's decimals in its row's key


def exact_level(value: float) -> float:
    """A noise level in [0, 1) that its key names exactly; a finer one (0.101) would share
    the row of another (0.10) and is refused."""
    level = check_noise_level("noise level", float(value))
    if float(f"{level:.{KEY_DECIMALS}f}") != level:
        raise ValueError(
            f"--levels {value!r} is finer than the sweep's {KEY_DECIMALS} decimals "
            f"(its rows would be those of {level:.{KEY_DECIMALS}f}); round it"
        )
    return level


def noise_levels(values: Sequence[float] = NOISE_VALUES) -> list[tuple[float, float]]:
    """Measurement error alone, then implementation error alone: ``(s_m, s_i)`` pairs, (0, 0)
    once; a repeated or too fine level is refused."""
    levels = [exact_level(v) for v in values]
    repeated = sorted({v for v in levels if levels.count(v) > 1})
    if repeated:
        raise ValueError(f"--levels repeat {', '.join(map(str, repeated))}; give each level once")
    return [(v, 0.0) for v in levels] + [(0.0, v) for v in levels if v > 0]


LEVELS = noise_levels()


def _flag(default: Any, text: str, **more: Any) -> Any:
    return field(default=default, metadata={"help": text, **more})


@dataclass(frozen=True)
class NoiseSettings:
    """What makes a row this sweep's row (its settings file's ``settings``, and every row's)."""

    seed: int = _flag(0, "the sweep's seed", low=0)
    eval_episodes: int = _flag(1000, "evaluation episodes per task", flag="--episodes")
    tune_episodes: int = _flag(100, "episodes per grid point when the classical rules are tuned")
    # None: the study's grids (101 or 51 x 51; 11 for precautionary)
    tune_grid: int | None = _flag(
        None, "grid points per axis of the classical rules (default: the study's)", low=2
    )
    train_steps: int = _flag(20_000_000, "PPO steps per training seed: the cap with --converge")
    train_eval_episodes: int = _flag(500, "held-out episodes per score while PPO trains (keeps the best)")
    preset: str = _flag("default", "PPO hyperparameters")
    stack: int = _flag(4, "estimates the stacked PPO sees")
    dp_grid: tuple[int, ...] | None = _flag(None, "", flag=None)  # None: the DP's default grid
    # folders made before these two existed trained one agent for train_steps (before=...)
    converge: bool = _flag(
        True, "train PPO until its held-out curve plateaus (--train-steps: the cap)", added=True, before=False
    )
    train_seeds: int = _flag(3, "PPO agents per task, one per training seed", added=True, before=1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_int(self.seed, "seed", 0))
        if not isinstance(self.converge, bool):
            raise ValueError(f"converge must be true or false, got {self.converge!r}")
        for name in (
            "eval_episodes",
            "tune_episodes",
            "train_steps",
            "train_eval_episodes",
            "stack",
            "train_seeds",
        ):
            object.__setattr__(self, name, check_int(getattr(self, name), name, 1))
        if self.tune_grid is not None:
            object.__setattr__(self, "tune_grid", check_int(self.tune_grid, "tune_grid", 2))
        if not isinstance(self.preset, str):
            raise ValueError(f"preset must be a preset's name, got {self.preset!r}")
        if self.dp_grid is not None:
            grid = tuple(check_int(n, "dp_grid", 2) for n in self.dp_grid)
            object.__setattr__(self, "dp_grid", grid or None)


_CLASSICAL = ("cesc", "cesc_fixed", "cmort", "precautionary")
_EVALUATED = ("seed", "eval_episodes")
_TRAINED = _EVALUATED + ("train_steps", "train_eval_episodes", "preset", "converge", "train_seeds")
DEPENDS = {
    **dict.fromkeys(
        ("cesc", "cesc_fixed", "cmort", "precautionary"), _EVALUATED + ("tune_episodes", "tune_grid")
    ),
    "ppo": _TRAINED,
    "ppo_stack": _TRAINED + ("stack",),
    "optimal": _EVALUATED + ("dp_grid",),
}  # strategy -> the settings its rows depend on: a change of the others keeps them


def depends(fields: Mapping[str, Any]) -> tuple[str, ...]:
    """The settings a task's row depends on (by its strategy)."""
    return DEPENDS[fields["strategy"]]


def task_key(model: str, obs_noise: float, impl_noise: float, strategy: str) -> str:
    """``model3_m0.10_i0.00_cesc``: filename-safe and sorted by model, then level."""
    return f"{model}_m{obs_noise:.{KEY_DECIMALS}f}_i{impl_noise:.{KEY_DECIMALS}f}_{strategy}"


def _policy_for(strategy: str, spec: Any, settings: NoiseSettings, seed: int) -> tuple[Any, dict[str, Any]]:
    """The strategy's policy for ``spec`` (tuned, trained or solved under its noise), and notes."""
    if strategy in _CLASSICAL:
        kind = "cesc" if strategy == "cesc_fixed" else strategy
        on = make_model(spec, obs_noise=0.0, impl_noise=0.0) if strategy == "cesc_fixed" else spec
        tuned = tune(on, kind, grid=settings.tune_grid, episodes=settings.tune_episodes, seed=seed, n_jobs=1)
        notes = {f"param_{p}": float(v) for p, v in zip(tuned.params, tuned.best, strict=True)}
        return tuned.policy(spec), notes
    if strategy in ("ppo", "ppo_stack"):
        return _trained(strategy, spec, settings, seed)
    if strategy == "optimal":
        from pdgc_core.optimal import OptimalPolicy, solve

        # measurement error: the certainty-equivalent policy, the optimum of the model without it
        target = make_model(spec, obs_noise=0.0)
        grid = list(settings.dp_grid) if settings.dp_grid else None
        solution = solve(target, grid=grid, threads=1)
        return OptimalPolicy(solution), {"dp_seconds": round(solution.seconds, 3)}
    raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")


def _trained(strategy: str, spec: Any, settings: NoiseSettings, seed: int) -> tuple[Any, dict[str, Any]]:
    """PPO (or the stacked PPO) trained under the noise, once per training seed from ``seed``
    on: one policy, or with ``train_seeds > 1`` a dict seed -> policy; the training notes."""
    from pdgc_core.rl import TrainSettings, train  # optional dependency: torch and stable-baselines3

    how: dict[str, Any] = {"eval_episodes": settings.train_eval_episodes, "converge": settings.converge}
    how["stack"] = settings.stack if strategy == "ppo_stack" else 1
    policies, runs = {}, []
    for s in range(seed, seed + settings.train_seeds):
        with tempfile.TemporaryDirectory() as tmp:
            run = TrainSettings(settings.train_steps, s, settings.preset, **how)
            result = train(spec, run, Path(tmp) / "ppo")
            policies[s] = result.policy  # loaded from the folder before it goes
        runs.append(result)
    notes: dict[str, Any] = {"train_steps": max(int(r.steps) for r in runs)}
    notes["best_steps"] = max(int(r.best_steps) for r in runs)
    if settings.converge:
        notes["converged"] = all(r.converged for r in runs)
    if settings.train_seeds > 1:
        notes.update(
            seed_train_steps=[int(r.steps) for r in runs], seed_converged=[r.converged for r in runs]
        )
        return policies, notes
    return policies[seed], notes


def _scores(spec: Any, label: str, policy: Any, cfg: NoiseSettings) -> dict[str, Any]:
    """The row's results: one policy's evaluation, or the across-seed mean of several (its
    interval over seeds and episodes), each seed's mean beside it."""
    if not isinstance(policy, dict):
        r = evaluate(spec, {label: policy}, cfg.eval_episodes, seed=cfg.seed + 1).summary.iloc[0]
        return {name: float(r[name]) for name in RESULT_FIELDS}
    from pdgc_core.study.across_seeds import evaluate_seeds

    ev = evaluate_seeds(spec, {}, {label: policy}, cfg.eval_episodes, seed=cfg.seed + 1)
    a = ev.across.iloc[0]
    return {
        "mean_reward": float(a["mean"]),
        "ci_low": float(a["mean_ci_low"]),
        "ci_high": float(a["mean_ci_high"]),
        "sd_reward": float(ev.episodes["score"].std(ddof=1)),  # every seed's episodes together
        "survival": float(a["survival"]),
        "seed_means": [float(v) for v in ev.per_seed["mean_reward"]],
    }


def run_noise_task(
    *, model: str, obs_noise: float, impl_noise: float, strategy: str, settings: dict[str, Any]
) -> dict[str, Any]:
    """One task: the strategy under noise ``(obs_noise, impl_noise)`` on ``model``, scored on the
    sweep's common evaluation episodes; one sealed JSON row."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    cfg = NOISE.settings_from(settings, "the task's settings")
    spec = make_model(model, obs_noise=obs_noise, impl_noise=impl_noise)
    policy, notes = _policy_for(strategy, spec, cfg, cfg.seed)
    row = {
        "model": spec.key,
        "obs_noise": float(obs_noise),
        "impl_noise": float(impl_noise),
        "strategy": strategy,
        "label": LABELS[strategy],
        **_scores(spec, LABELS[strategy], policy, cfg),
        "episodes": int(cfg.eval_episodes),
        **notes,
        "seconds": round(time.perf_counter() - t0, 3),
        "cpu_seconds": round(time.process_time() - cpu0, 3),
        "host": host(),
    }
    return NOISE.seal(row, cfg)


NOISE = Sweep(
    kind="noise",
    settings=NoiseSettings,
    task_fn="pdgc_core.study.sweeps.noise:run_noise_task",
    identity=("model", "obs_noise", "impl_noise", "strategy"),
    key=task_key,
    results=RESULT_FIELDS,
    order=("model", "strategy", "obs_noise", "impl_noise"),
    depends=depends,
)


def noise_tasks(
    models: Sequence[str] = MODELS,
    levels: Sequence[tuple[float, float]] = LEVELS,
    strategies: Sequence[str] = STRATEGIES,
    settings: NoiseSettings | None = None,
) -> list[Task]:
    """One :class:`~pdgc_core.utils.runner.Task` per (model, level, strategy); repeated models,
    levels or strategies are refused, naming the option."""
    settings = settings or NoiseSettings()
    unknown = [s for s in strategies if s not in STRATEGIES]
    if unknown:
        raise ValueError(f"unknown strategy {unknown[0]!r}; choose one of {', '.join(STRATEGIES)}")
    keys = [make_model(m).key for m in models]
    refuse_repeats(list(models), "--models", lambda m: make_model(m).key)
    pairs = [(exact_level(m), exact_level(i)) for m, i in levels]
    refuse_repeats(pairs, "--levels", lambda pair: pair)
    refuse_repeats(list(strategies), "--strategies")
    fixed = NOISE.settings_dict(settings)

    def items() -> Any:
        for key in keys:
            for s_m, s_i in pairs:
                for strategy in strategies:
                    yield {
                        "model": key,
                        "obs_noise": s_m,
                        "impl_noise": s_i,
                        "strategy": strategy,
                        "settings": fixed,
                    }

    return NOISE.tasks(len(keys) * len(pairs) * len(strategies), items, "--models, --levels and --strategies")


def noise_sweep(
    out_dir: str | os.PathLike[str],
    *,
    models: Sequence[str] = MODELS,
    levels: Sequence[tuple[float, float]] = LEVELS,
    strategies: Sequence[str] = STRATEGIES,
    settings: NoiseSettings | None = None,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    runner: Runner | None = None,
    update: bool = False,
) -> RunReport:
    """Run every missing task of the sweep into ``out_dir`` (resumable: sealed rows of this
    sweep there are kept, any other is redone and named); a folder of another kind or other
    settings is refused, unless ``update``: then these become its settings, and only the rows
    that depend on what changed (:data:`DEPENDS`) are redone."""
    settings = settings or NoiseSettings()
    tasks = noise_tasks(models, levels, strategies, settings)
    runner = runner or Runner(backend, workers, address, progress)
    return NOISE.run(out_dir, settings, tasks, runner, update=update)


def load_noise(out_dir: str | os.PathLike[str]) -> SweepRows:
    """The rows of a noise sweep folder that belong to it (with the noise's ``source``) and
    those left out (file name -> why)."""
    rows = NOISE.load(out_dir)
    table = rows.table
    table["source"] = np.where(table["impl_noise"] > 0, "implementation", "measurement")
    table.loc[(table["obs_noise"] == 0) & (table["impl_noise"] == 0), "source"] = "none"
    return rows


def load_noise_table(out_dir: str | os.PathLike[str]) -> pd.DataFrame:
    """Every row of a noise sweep folder that belongs to it, one line per (model, level,
    strategy); a warning names the rows left out."""
    import warnings

    from pdgc_core.study.sweeps.base import said_briefly

    rows = load_noise(out_dir)
    if rows.left_out:
        warnings.warn(
            f"{len(rows.left_out)} row(s) of {out_dir} left out: {said_briefly(rows.left_out)}", stacklevel=2
        )
    return rows.table


def summarise_noise(table: pd.DataFrame) -> pd.DataFrame:
    """Loss against each noise: each (model, strategy)'s mean reward minus its own at zero noise,
    and the strategy's rank among those scored at that level (1 = best)."""
    out = table.copy()
    zero = out[(out["obs_noise"] == 0) & (out["impl_noise"] == 0)].set_index(["model", "strategy"])[
        "mean_reward"
    ]
    out["loss"] = [
        zero.get((m, s), np.nan) - r
        for m, s, r in zip(out["model"], out["strategy"], out["mean_reward"], strict=True)
    ]
    out["rank"] = out.groupby(["model", "obs_noise", "impl_noise"])["mean_reward"].rank(
        ascending=False, method="min"
    )
    return out


def same_as_learners(
    table: pd.DataFrame, learners: str | os.PathLike[str], settings: NoiseSettings | None = None
) -> pd.DataFrame:
    """The sweep's PPO without noise beside the PPO agents of a ``pdgc learners`` folder
    (variant ``ppo``, the same training seeds), those scored again on the sweep's
    evaluation episodes: per model and seed, the steps and the mean of both and their
    relative difference. Both come out of the one training loop with the same settings,
    so equal steps and means say that they are the same agents."""
    from pdgc_core.rl.algos.agent import load_agent  # optional dependency: torch
    from pdgc_core.study.sweeps.learners import AGENTS, load_learners
    from pdgc_core.study.sweeps.learners import task_key as learner_key

    cfg = settings or NoiseSettings()
    kept = load_learners(learners).table.set_index(["model", "variant", "seed"])
    zero = table[(table["strategy"] == "ppo") & (table["obs_noise"] == 0) & (table["impl_noise"] == 0)]
    out = []
    for row in zero.itertuples():
        seeds = range(cfg.seed, cfg.seed + len(row.seed_means))
        spec = make_model(row.model)
        folders = {s: Path(learners) / AGENTS / learner_key(row.model, "ppo", s) for s in seeds}
        agents = {s: load_agent(folder, spec) for s, folder in folders.items()}
        again = _scores(spec, LABELS["ppo"], agents, cfg)["seed_means"]  # as the sweep scores its row
        for i, s in enumerate(seeds):
            mean = again[i]
            out.append(
                {
                    "model": row.model,
                    "seed": s,
                    "sweep_steps": int(row.seed_train_steps[i]),
                    "learners_steps": int(kept.loc[(row.model, "ppo", s), "steps"]),
                    "sweep_mean": float(row.seed_means[i]),
                    "learners_mean": mean,
                    "relative_difference": abs(mean - row.seed_means[i]) / abs(row.seed_means[i]),
                }
            )
    return pd.DataFrame(out)
