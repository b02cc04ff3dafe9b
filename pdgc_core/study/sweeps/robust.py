"""When the model is wrong: every strategy on each perturbed set of the stability design.

The stability sweep (:mod:`pdgc_core.study.sweeps.stability`) retrains and retunes on each perturbed
Model 4, so it measures what perfect knowledge of the model buys. A manager never has it:
here each of the sweep's sets is the true ecosystem, and the strategies are the ones a
manager would bring to it:

* ``CEsc0``, ``CMort0``, ``PPO0``, ``PPO0+GP``: tuned or trained on the nominal Model 4 and
  applied unchanged (the shipped agents of the median seed, the paper's tuned rules);
* ``robust``, ``robust+GP``: the agent trained across models at the set's strength
  (``pdgc train model4 --randomise SIGMA``, shipped in ``pdgc_core/pretrained/model4/robust``),
  trained once, not per set, and its GP smoothing;
* with ``learners`` (a ``pdgc learners`` folder), the agents trained there to convergence over
  ``learner_seeds`` training seeds: ``PPOc`` (the nominal PPO, variant ``ppo``), ``robustc``
  and ``robustc_curriculum`` (variants ``ppo-robust<SIGMA>`` and ``...-curriculum``), each the
  mean of its seeds' means, with paired differences (per episode, seeds averaged) against
  ``PPOc`` and ``CEsc0``;
* ``CEsc``: the sweep's own per-set CEsc, re-scored from the escapements its row records,
  so that every difference to it is paired on the same episodes; the row's per-set PPO and
  PPO+GP means are copied beside them (``set_PPO``, ``set_PPO+GP``).

All are scored on the sweep row's own 100 evaluation episodes (``run_seed + 1``). One task
per set, all strategies in it (:func:`run_robust_set`): the strategies share the set's model
and episodes, each evaluation takes well under a second, and the paired differences need the
per-episode scores of all of them, which a row per (set, strategy) would have to store.
Rows go to ``DIR/<key>.json`` (the sweep's keys), sealed by the sweep base; each records a
digest of the stability row it was made against (``stability_row``), so that a row made
against another ``--stability`` sweep is redone.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import make_model
from pdgc_core.core.perturb import perturb, perturbed_model
from pdgc_core.strategies.evaluate import evaluate, paired_bootstrap
from pdgc_core.strategies.policies import CEsc, CMort
from pdgc_core.study.sweeps.base import said_briefly, sha
from pdgc_core.study.sweeps.stability import (
    STABILITY,
    STUDY_SIGMAS,
    exact_strength,
    load_sweep,
    paired_fields,
    set_seeds,
    strategy_fields,
    task_key,
)
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.runner import Runner, RunReport, Task, host

__all__ = [
    "MISAPPLIED",
    "ROBUST",
    "ROBUST_DIR",
    "RobustSettings",
    "learned_convergence",
    "learner_agents",
    "load_robust",
    "robust_agent_dir",
    "robust_sweep",
    "robust_tasks",
    "run_robust_set",
    "summarise_robust",
]

ROBUST_DIR = Path(__file__).resolve().parents[2] / "pretrained" / "model4" / "robust"
TASK_FN = "pdgc_core.study.sweeps.robust:run_robust_set"
MISAPPLIED = ("CEsc0", "CMort0", "PPO0", "PPO0+GP")  # tuned or trained on the nominal model
STRATEGIES = ("CEsc", *MISAPPLIED, "robust", "robust+GP")
SET_COPIED = ("CEsc", "PPO", "PPO+GP")  # the sweep row's per-set means, copied as set_<label>
PAIRS = [(label, "CEsc") for label in STRATEGIES[1:]] + [("robust", "PPO0"), ("robust+GP", "PPO0+GP")]
RESULT_FIELDS = (
    *(f"{label}{end}" for label in STRATEGIES for end in ("", "_ci_low", "_ci_high", "_survival")),
    *(f"set_{label}" for label in SET_COPIED),
)


def robust_agent_dir(sigma: float, base: str | os.PathLike[str] | None = None) -> Path:
    """Folder of the robust agent trained at strength ``sigma`` (``ppo/`` and ``gp/`` in it)."""
    return Path(base if base is not None else ROBUST_DIR) / f"sigma{float(sigma):.2f}"


@dataclass(frozen=True)
class RobustSettings:
    """What every row of a robust evaluation is made with (its settings file's ``settings``).

    The nominal rules are the paper's, tuned on Model 4 (``figures/tuned_policies.json``,
    paper profile, seed 0); ``ppo_seed`` is the shipped agent of the median training seed
    (``ppo:pretrained``); ``agents`` the folder of robust agents (None: the shipped ones)."""

    sweep_seed: int = 0
    eval_episodes: int = field(
        default=100,
        metadata={"help": "episodes per set (at most the sweep's)", "flag": "--episodes", "low": 2},
    )
    cesc: tuple[float, float] = (0.44, 0.46)
    cmort: tuple[float, float] = (0.14, 0.27)
    ppo_seed: int = 1
    agents: str | None = field(
        default=None,
        metadata={"help": "robust agents, DIR/sigma0.12/{ppo,gp} (default: shipped)", "metavar": "DIR"},
    )
    learners: str | None = field(
        default=None,
        metadata={
            "help": "a pdgc learners folder: its converged nominal and robust agents are scored too",
            "metavar": "DIR",
            "added": True,
        },
    )
    learner_seeds: int = field(
        default=3, metadata={"help": "training seeds of the learners' agents (0 .. N-1)", "added": True}
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "sweep_seed", check_int(self.sweep_seed, "sweep_seed", 0))
        object.__setattr__(self, "eval_episodes", check_int(self.eval_episodes, "eval_episodes", 2))
        object.__setattr__(self, "ppo_seed", check_int(self.ppo_seed, "ppo_seed", 0))
        for name in ("cesc", "cmort"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 2 or not all(0 <= v <= 1 for v in value):
                raise ValueError(f"{name} must be two numbers in [0, 1], got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        for name in ("agents", "learners"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), str):
                raise ValueError(f"{name} must be a folder's path, got {getattr(self, name)!r}")
        object.__setattr__(self, "learner_seeds", check_int(self.learner_seeds, "learner_seeds", 1))

    def to_dict(self) -> dict[str, Any]:
        return ROBUST.settings_dict(self)


LEARNED = {"PPOc": "ppo", "robustc": "ppo-robust{:.2f}", "robustc_curriculum": "ppo-robust{:.2f}-curriculum"}


def learner_agents(folder: str | os.PathLike[str], sigma: float, seeds: int) -> dict[str, list[Path]]:
    """Each converged strategy's agent folders in a ``pdgc learners`` folder, one a seed."""
    from pdgc_core.study.sweeps.learners import AGENTS
    from pdgc_core.study.sweeps.learners import task_key as learner_key

    return {
        label: [Path(folder) / AGENTS / learner_key("model4", variant.format(sigma), s) for s in range(seeds)]
        for label, variant in LEARNED.items()
    }


def learned_convergence(learners: pd.DataFrame, sigmas: Sequence[float], seeds: int) -> pd.DataFrame:
    """Per strength, how many of each converged strategy's agents (training seeds 0 ..
    ``seeds`` - 1, rows of a ``pdgc learners`` folder) there are and how many met the
    convergence rule: ``<label>_agents`` and ``<label>_converged``."""
    out = []
    for sigma in sigmas:
        rec: dict[str, Any] = {"sigma_param": float(sigma)}
        for label, variant in LEARNED.items():
            rows = learners[
                (learners["model"] == "model4")
                & (learners["variant"] == variant.format(sigma))
                & (learners["seed"] < seeds)
            ]
            rec[f"{label}_agents"], rec[f"{label}_converged"] = len(rows), int(rows["converged"].sum())
        out.append(rec)
    return pd.DataFrame(out)


def _learned_fields(
    spec: Any, base: Any, cfg: RobustSettings, sigma: float, run_seed: int, cesc0: np.ndarray
) -> dict[str, Any]:
    """The converged agents' means on the set's episodes (each seed's, and their mean) and their
    paired differences (per episode, seeds averaged) against PPOc and ``cesc0``'s scores."""
    from pdgc_core.rl.algos.agent import load_agent

    out: dict[str, Any] = {}
    means = {}
    for label, folders in learner_agents(cfg.learners, sigma, cfg.learner_seeds).items():
        agents = {f"{label}@{i}": load_agent(f, base) for i, f in enumerate(folders)}
        ev = evaluate(spec, agents, cfg.eval_episodes, seed=run_seed + 1)
        runs = np.stack(
            [ev.episodes.loc[ev.episodes["policy"] == name, "score"].to_numpy() for name in agents]
        )
        means[label] = runs.mean(axis=0)
        out[label], out[f"{label}_seeds"] = float(runs.mean()), [float(v) for v in runs.mean(axis=1)]
    diffs = {f"diff_{k}_vs_PPOc": means[k] - means["PPOc"] for k in LEARNED if k != "PPOc"}
    diffs |= {f"diff_{k}_vs_CEsc0": means[k] - cesc0 for k in LEARNED}
    return out | paired_fields(paired_bootstrap(diffs, run_seed))


def set_row_digest(set_row: dict[str, Any]) -> str:
    """A short digest of the stability row's numbers that a robust row is made from."""
    return sha(set_row)[:16]


def run_robust_set(
    *, sigma_param: float, set: int, set_row: dict[str, Any], settings: dict[str, Any]
) -> dict[str, Any]:
    """One task: score every strategy on the perturbed set of the sweep row ``set_row`` (its
    model regenerated from its seeds and checked against the parameters it records)."""
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.rl.gp import GPPolicy
    from pdgc_core.rl.pretrained import load_pretrained

    t0, cpu0 = time.perf_counter(), time.process_time()
    cfg = ROBUST.settings_from(settings, "the task's settings")
    base = make_model("model4")
    rng, run_seed = set_seeds(sigma_param, set, cfg.sweep_seed)
    params = perturb(base, float(sigma_param), rng)
    recorded = {k[6:]: v for k, v in set_row.items() if k.startswith("param_")}
    if run_seed != set_row["run_seed"] or params != recorded:
        raise ValueError(f"{task_key(sigma_param, set)}: the set's seeds do not give the row's parameters")
    spec = perturbed_model(base, params)
    agent = robust_agent_dir(sigma_param, cfg.agents)
    policies = {
        "CEsc": CEsc(np.array([set_row["cesc_E_X"], set_row["cesc_E_Y"]]), base.harvested),
        "CEsc0": CEsc(np.array(cfg.cesc), base.harvested),
        "CMort0": CMort(np.array(cfg.cmort)),
        "PPO0": load_pretrained(base, "ppo", cfg.ppo_seed),
        "PPO0+GP": load_pretrained(base, "gp", cfg.ppo_seed),
        "robust": AgentPolicy.load(agent / "ppo", base),
        "robust+GP": GPPolicy.load(agent / "gp", base),
    }
    ev = evaluate(spec, policies, cfg.eval_episodes, seed=run_seed + 1)
    row: dict[str, Any] = {"sigma_param": float(sigma_param), "set": int(set), "run_seed": run_seed}
    row.update({f"set_{label}": float(set_row[label]) for label in SET_COPIED})
    row.update(strategy_fields(ev.summary, STRATEGIES))
    scores = ev.episodes.pivot(index="episode", columns="policy", values="score")
    names = {
        (label, other): f"diff_{label}" if other == "CEsc" else f"diff_{label}_vs_{other}"
        for label, other in PAIRS
    }
    diffs = {name: (scores[label] - scores[other]).to_numpy() for (label, other), name in names.items()}
    row.update(paired_fields(paired_bootstrap(diffs, run_seed)))
    if cfg.learners is not None:
        cesc0 = scores["CEsc0"].to_numpy()
        row.update(_learned_fields(spec, base, cfg, float(sigma_param), run_seed, cesc0))
    row.update(
        agent=str(agent.relative_to(ROBUST_DIR.parent)) if cfg.agents is None else str(agent),
        stability_row=set_row_digest(set_row),
        seconds=round(time.perf_counter() - t0, 3),
        cpu_seconds=round(time.process_time() - cpu0, 3),
        host=host(),
    )
    return ROBUST.seal(row, cfg)


# the rows of the stability sweep's sets, under its keys: its sweep with other settings and results
ROBUST = dataclasses.replace(
    STABILITY,
    kind="robust",
    settings=RobustSettings,
    task_fn=TASK_FN,
    results=RESULT_FIELDS,
    check=None,
    key_column=True,
)


def _made_against(task: Task, row: dict[str, Any]) -> str | None:
    """Why a robust row is not of the stability row its task carries (None: it is)."""
    wanted = set_row_digest(task.kwargs["set_row"])
    if row.get("stability_row") != wanted:
        return (
            f"made against another stability sweep's row (digest {row.get('stability_row')!r}, "
            f"this --stability row's {wanted!r})"
        )
    return None


def robust_tasks(
    stability_dir: str | os.PathLike[str],
    settings: RobustSettings,
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int | None = None,
) -> list[Task]:
    """One task per set of the sweep in ``stability_dir`` at ``sigmas`` (its first ``n_sets``
    sets at each, default all); each carries its sweep row's numbers."""
    sweep = load_sweep(stability_dir)
    if sweep.left_out:
        raise ValueError(
            f"--stability {stability_dir} holds {len(sweep.left_out)} row(s) not of its sweep "
            f"({said_briefly(sweep.left_out)}); repair or remove them first"
        )
    if sweep.settings.seed != settings.sweep_seed:
        raise ValueError(
            f"{stability_dir} is the sweep of seed {sweep.settings.seed}, not {settings.sweep_seed}"
        )
    if settings.eval_episodes > sweep.settings.eval_episodes:
        raise ValueError(
            f"the sweep scored {sweep.settings.eval_episodes} episodes per set; "
            f"eval_episodes {settings.eval_episodes} would leave its common episodes"
        )
    table = sweep.table
    chosen = [exact_strength(s) for s in sigmas]
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"--strengths repeat: {list(sigmas)}")
    items = []
    for s in chosen:
        rows = table[np.isclose(table["sigma_param"], float(s))].sort_values("set")
        if rows.empty:
            raise ValueError(f"{stability_dir} has no sets at strength {s}")
        if n_sets is not None:
            rows = rows.head(check_int(n_sets, "n_sets", 1))
        for record in rows.to_dict("records"):
            needed = ["run_seed", "cesc_E_X", "cesc_E_Y", *SET_COPIED]
            set_row = {k: v for k, v in record.items() if k in needed or k.startswith("param_")}
            kwargs = {"sigma_param": float(s), "set": int(record["set"])}
            items.append({**kwargs, "set_row": set_row, "settings": settings.to_dict()})
    # set-major order: an evaluation stopped part-way has sets at every strength
    items.sort(key=lambda t: (t["set"], t["sigma_param"]))
    return ROBUST.tasks(len(items), lambda: items, "--strengths")


def robust_sweep(
    out_dir: str | os.PathLike[str],
    stability_dir: str | os.PathLike[str],
    settings: RobustSettings | None = None,
    sigmas: Sequence[float] = STUDY_SIGMAS,
    n_sets: int | None = None,
    *,
    runner: Runner | None = None,
    **run: Any,
) -> RunReport:
    """Run (or resume) the evaluation into ``out_dir``: one ``<key>.json`` row per set;
    a folder made with other settings is refused, a row that does not belong is run again.
    ``runner`` (or ``run``, its fields: ``workers=1``, ``progress=False``) says where."""
    settings = settings or RobustSettings()
    for s in sigmas:
        agent = robust_agent_dir(s, settings.agents)
        if not (agent / "ppo").is_dir() or not (agent / "gp").is_dir():
            raise ValueError(f"no robust agent for strength {s} in {agent} (ppo/ and gp/)")
        if settings.learners is not None:
            missing = [
                f for fs in learner_agents(settings.learners, s, settings.learner_seeds).values() for f in fs
            ]
            missing = [f for f in missing if not f.is_dir()]
            if missing:
                raise ValueError(
                    f"--learners {settings.learners} lacks {len(missing)} agent(s) at strength {s} "
                    f"(e.g. {missing[0].name}): train them with pdgc learners first"
                )
    runner = runner or Runner(**run)
    runner.check()
    tasks = robust_tasks(stability_dir, settings, sigmas, n_sets)
    return ROBUST.run(out_dir, settings, tasks, runner, task_check=_made_against)


def load_robust(out_dir: str | os.PathLike[str]) -> tuple[pd.DataFrame, dict[str, str]]:
    """The rows of a robust evaluation folder that belong to it, sorted, and those left out."""
    rows = ROBUST.load(out_dir)
    return rows.table, rows.left_out


def summarise_robust(table: pd.DataFrame) -> pd.DataFrame:
    """Per strength: each strategy's mean and standard deviation over sets of its reward and
    of its difference to per-set CEsc, its mean survival; the robust agent against the
    nominal PPO and CEsc (mean per-set difference and a paired bootstrap interval over sets);
    the share of the per-set PPO advantage (over per-set CEsc) that the robust agent keeps; the
    sets where every misapplied rule collapses (survival below one half); and, for rows with a
    learners folder's converged agents, their means and the converged robust agents (with and
    without the curriculum) against the converged nominal PPO and the nominal CEsc."""
    out = []
    for sigma, g in table.groupby("sigma_param"):
        rec: dict[str, Any] = {"sigma_param": sigma, "sets": len(g)}
        for label in (*STRATEGIES, "set_PPO", "set_PPO+GP"):
            rec[f"{label}_mean"], rec[f"{label}_sd"] = g[label].mean(), g[label].std()
            rec[f"{label}_minus_CEsc_mean"] = (g[label] - g["CEsc"]).mean()
            rec[f"{label}_minus_CEsc_sd"] = (g[label] - g["CEsc"]).std()
            if f"{label}_survival" in g:
                rec[f"{label}_survival"] = g[f"{label}_survival"].mean()
        diffs = {f"robust_vs_{other}": (g["robust"] - g[other]).to_numpy() for other in ("PPO0", "CEsc0")}
        if "PPOc" in g and g["PPOc"].notna().all():  # the converged agents of a learners folder
            for label in LEARNED:
                rec[f"{label}_mean"], rec[f"{label}_sd"] = g[label].mean(), g[label].std()
            for label in ("robustc", "robustc_curriculum"):
                diffs[f"{label}_vs_PPOc"] = (g[label] - g["PPOc"]).to_numpy()
                diffs[f"{label}_vs_CEsc0"] = (g[label] - g["CEsc0"]).to_numpy()
        rec.update(paired_fields(paired_bootstrap(diffs, round(sigma * 1_000_000))))
        gain = (g["set_PPO"] - g["CEsc"]).mean()  # the per-set PPO advantage of the stability analysis
        rec["share_kept"] = (g["robust"] - g["CEsc"]).mean() / gain if gain > 0 else float("nan")
        collapsed = np.logical_and.reduce([g[f"{s}_survival"] < 0.5 for s in MISAPPLIED])
        rec["all_misapplied_collapse"] = int(collapsed.sum())
        rec["robust_survives_there"] = (
            float(g.loc[collapsed, "robust_survival"].mean()) if collapsed.any() else float("nan")
        )
        out.append(rec)
    return pd.DataFrame(out)
