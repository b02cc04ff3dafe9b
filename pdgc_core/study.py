"""The study's workflow in small steps, for the notebooks: tables of the models and MDPs,
tuned classical policies saved for reuse, the RL policies (trained or pretrained), the
CMort trade-off and the results table. Figures are drawn by :mod:`pdgc_core.plotting`."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .evaluate import Evaluation, evaluate
from .models import MODELS, ModelSpec, make_model
from .policies import CEsc, CMort, Policy
from .profiles import MODEL_KEYS, Profile, get_profile
from .simulate import simulate
from .tuning import TuningResult, tune

__all__ = [
    "RLUnavailable",
    "agent_dir",
    "classical_policies",
    "cmort_tradeoff",
    "ensure_agent",
    "equations_table",
    "gp_scatter",
    "learning_curve",
    "mdp_table",
    "model_table",
    "output_dir",
    "policy_on_grid",
    "policy_projections",
    "projection_grid",
    "ranking_lines",
    "repo_root",
    "results_table",
    "rl_policies",
    "rl_ready",
    "rl_status",
    "runs_dir",
    "tune_all",
    "tuned_policies",
    "unharvested_trajectories",
]

STRATEGY_ORDER = ("CEsc", "CMort", "PPO", "PPO+GP")
TUNED_FILE = "tuned_policies.json"

EQUATIONS = {
    "may": r"$\Delta X = rX(1-X/K) - \beta H X^2/(c^2+X^2) + \sigma X \xi$",
    "three_species": (
        r"$\Delta X = r_X X(1-X/K_X) - \beta Z X^2/(c^2+X^2) - c_{XY}XY + \ldots$; "
        r"$\Delta Y$ alike with $D\beta$; $\Delta Z = \alpha Z(b(X+DY)-d_Z) + \ldots$"
    ),
}


# --- where things go ---------------------------------------------------------------------


def repo_root() -> Path:
    """The project folder (the one holding pyproject.toml), else the working directory."""
    here = Path(__file__).resolve().parents[1]
    return here if (here / "pyproject.toml").exists() else Path.cwd()


def output_dir(figures_dir: str | os.PathLike[str] | None = None) -> Path:
    """Folder for figures and tables: the argument, else ``$PDGC_FIGURES``, else figures/."""
    chosen = figures_dir or os.environ.get("PDGC_FIGURES") or repo_root() / "figures"
    path = Path(chosen)
    path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """Folder for trained agents: the argument, else ``$PDGC_RUNS``, else build/runs/."""
    return Path(path or os.environ.get("PDGC_RUNS") or repo_root() / "build" / "runs")


# --- tables about the models -----------------------------------------------------------------


def model_table() -> pd.DataFrame:
    """Table 1: models, equations, number of species, harvested species, stationary."""
    rows = []
    for spec in MODELS.values():
        rows.append(
            {
                "Model": spec.name,
                "Equations": "May (1977) tipping point" if spec.growth == "may" else "three species",
                "Species": spec.n_species,
                "Harvested": " and ".join(spec.harvested_names),
                "Stationary": "yes" if spec.stationary else "no (r_X drifts)",
            }
        )
    return pd.DataFrame(rows)


def equations_table() -> pd.DataFrame:
    """One line of growth equations per family, as LaTeX."""
    return pd.DataFrame([{"family": k, "equations": v} for k, v in EQUATIONS.items()])


def mdp_table() -> pd.DataFrame:
    """The MDP of each model: state, action, reward, start, end."""
    rows = []
    for spec in MODELS.values():
        state = ", ".join(spec.species)
        acts = ", ".join(f"M_{s}" for s in spec.harvested_names)
        catch = " + ".join(f"M_{s} {s}" for s in spec.harvested_names)
        start = ", ".join(f"{v:g}" for v in spec.x0)
        rows.append(
            {
                "Model": spec.name,
                "State": f"({state}) >= 0, seen as ({state})/{spec.obs_bound:g}",
                "Action": f"({acts}) in [0, 1]^{spec.n_harvested}",
                "Reward": f"{catch}; {-spec.penalty:g}/(t+1) at a near-extinction",
                "Start": f"({start}) + N(0, {spec.init_sd:g}^2) each",
                "End": f"any species <= {spec.threshold:g}, or t = {spec.max_steps}",
            }
        )
    return pd.DataFrame(rows)


def unharvested_trajectories(
    models: Iterable[str] = MODEL_KEYS, n_episodes: int = 3, seed: int = 0, steps: int | None = None
) -> dict[str, pd.DataFrame]:
    """Trajectories of each model with no fishing (mortality zero), ``n_episodes`` each."""
    out = {}
    for key in models:
        spec = make_model(key)
        if steps is not None:
            spec = make_model(key, max_steps=int(steps))
        res = simulate(spec, CMort(np.zeros(spec.n_harvested)), n_episodes, seed, trajectories=True)
        assert res.trajectories is not None
        out[key] = res.trajectories
    return out


# --- tuned classical policies ---------------------------------------------------------------


def tune_all(
    profile: str | Profile, seed: int = 0, models: Iterable[str] = MODEL_KEYS
) -> dict[str, dict[str, TuningResult]]:
    """Tune CMort and CEsc on each model with the profile's grid and episodes."""
    prof = get_profile(profile)
    return {
        key: {
            s: tune(key, s, grid=prof.grid, episodes=prof.tune_episodes, seed=seed) for s in ("cmort", "cesc")
        }
        for key in models
    }


def tuned_summary(results: Mapping[str, Mapping[str, TuningResult]]) -> pd.DataFrame:
    """Table of tuned values: one row per (model, strategy)."""
    rows = []
    for key, by_strategy in results.items():
        for strategy, res in by_strategy.items():
            best = res.best_row
            rows.append(
                {
                    "model": key,
                    "Model": MODELS[key].name,
                    "strategy": "CMort" if strategy == "cmort" else "CEsc",
                    "parameters": ", ".join(res.params),
                    "values": ", ".join(f"{v:.3f}" for v in res.best),
                    "mean_reward": float(best["mean_reward"]),
                    "se_reward": float(best["se_reward"]),
                    "survival": float(best["survival"]),
                    "grid_points": len(res.table),
                }
            )
    return pd.DataFrame(rows)


def save_tuned(
    results: Mapping[str, Mapping[str, TuningResult]], path: Path, profile: str, seed: int
) -> None:
    """Write the tuned values as JSON (temp file, then rename)."""
    data: dict[str, Any] = {"profile": profile, "seed": int(seed), "models": {}}
    for key, by_strategy in results.items():
        data["models"][key] = {
            s: {"params": r.params, "best": r.best, "mean_reward": float(r.best_row["mean_reward"])}
            for s, r in by_strategy.items()
        }
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def tuned_policies(
    profile: str | Profile,
    seed: int = 0,
    figures_dir: str | os.PathLike[str] | None = None,
    models: Iterable[str] = MODEL_KEYS,
) -> dict[str, dict[str, list[float]]]:
    """Tuned CMort/CEsc values per model: read from ``tuned_policies.json`` (written by the
    Methods notebook) when it matches the profile and seed, else tuned afresh and saved."""
    prof = get_profile(profile)
    models = list(models)
    path = output_dir(figures_dir) / TUNED_FILE
    if path.exists():
        data = json.loads(path.read_text())
        found = data.get("models", {})
        if (
            data.get("profile") == prof.name
            and data.get("seed") == int(seed)
            and all(k in found for k in models)
        ):
            return {k: {s: list(found[k][s]["best"]) for s in ("cmort", "cesc")} for k in models}
    results = tune_all(prof, seed, models)
    save_tuned(results, path, prof.name, seed)
    return {k: {s: r.best for s, r in v.items()} for k, v in results.items()}


def classical_policies(model: str | ModelSpec, tuned: Mapping[str, list[float]]) -> dict[str, Policy]:
    """The tuned CEsc and CMort policies of one model."""
    spec = make_model(model)
    return {
        "CEsc": CEsc(np.asarray(tuned["cesc"]), harvested=spec.harvested),
        "CMort": CMort(np.asarray(tuned["cmort"])),
    }


def cmort_tradeoff(
    model: str | ModelSpec,
    cmort: CMort,
    fractions: Iterable[float] = (0.8, 0.9, 0.95, 1.0),
    n_episodes: int = 100,
    seed: int = 0,
) -> pd.DataFrame:
    """Survival and mean reward of CMort at fractions of its tuned mortality."""
    policies = {f"{100 * f:g}% opt. CMort": cmort.scaled(f) for f in fractions}
    summary = evaluate(model, policies, n_episodes, seed).summary
    summary.insert(1, "fraction", list(fractions))
    return summary


# --- RL policies --------------------------------------------------------------------------


class RLUnavailable(RuntimeError):
    """The RL part (or a policy it needs) is not there; the message says what is missing."""


RL_NAMES = ("train", "PPOPolicy", "GPPolicy", "fit_gp", "load_pretrained")


def rl_status() -> str | None:
    """None when pdgc_core.rl can be used, else a sentence saying why not."""
    if importlib.util.find_spec("torch") is None or importlib.util.find_spec("stable_baselines3") is None:
        return "PPO needs the RL extra (torch and stable-baselines3), which is not installed"
    if importlib.util.find_spec("pdgc_core.rl") is None:
        return "the RL part of pdgc (pdgc_core.rl) is not in this installation"
    try:
        rl = importlib.import_module("pdgc_core.rl")
    except ImportError as err:
        return f"pdgc_core.rl cannot be imported: {err}"
    missing = [name for name in RL_NAMES if not hasattr(rl, name)]
    if missing:
        return f"pdgc_core.rl does not offer {', '.join(missing)} yet"
    return None


def rl_ready(profile: str | Profile, models: Iterable[str] = MODEL_KEYS) -> bool:
    """Whether the RL notebooks can show PPO for every model under ``profile``: the RL part
    is importable and the profile either trains or finds pretrained PPO and GP policies."""
    if rl_status() is not None:
        return False
    if get_profile(profile).train:
        return True
    return all(_has_files(pretrained_dir(m, k)) for m in models for k in ("ppo", "gp"))


def _has_files(folder: Path) -> bool:
    return folder.is_dir() and any(folder.iterdir())


def ensure_agent(
    model: str, profile: str | Profile, seed: int = 0, runs: str | os.PathLike[str] | None = None
) -> Path:
    """Folder of the profile's PPO agent for ``model``; under a training profile the agent
    is trained there first when missing. Raises :class:`RLUnavailable` with the reason."""
    reason = rl_status()
    if reason:
        raise RLUnavailable(reason)
    from . import rl

    prof = get_profile(profile)
    folder = agent_dir(model, prof, runs, seed)
    if not prof.train:
        if not (folder / "policy.json").exists():
            raise RLUnavailable(f"no pretrained PPO policy for {model} (looked in {folder})")
        return folder
    steps = prof.train_steps[model]
    wanted = json.loads(json.dumps(rl.get_preset(prof.rl_preset).to_dict()))
    if _recorded_preset(folder) not in (None, wanted):
        # trained with other hyperparameters (an older default): its agent, checkpoints and
        # GP would be silently reused, so start this model afresh
        shutil.rmtree(folder.parent)
    if not _trained(folder, steps):
        # an interrupted run continues from its newest checkpoint
        resume = _has_files(folder / "checkpoints")
        rl.train(model, steps, seed, folder, preset=prof.rl_preset, resume=resume)
    return folder


def _recorded_preset(folder: Path) -> dict | None:
    """Hyperparameters recorded with the agent in ``folder`` (written at its first evaluation)."""
    meta = folder / "policy.json"
    return json.loads(meta.read_text()).get("hyperparameters") if meta.is_file() else None


def _trained(folder: Path, steps: int) -> bool:
    """Whether ``folder`` holds an agent whose training reached ``steps``."""
    meta = folder / "policy.json"
    return meta.exists() and int(json.loads(meta.read_text()).get("total_steps", 0)) >= steps


def rl_policies(
    model: str, profile: str | Profile, seed: int = 0, runs: str | os.PathLike[str] | None = None
) -> tuple[dict[str, Policy], pd.DataFrame | None]:
    """PPO and PPO+GP policies of ``model`` and, when the GP was fitted here, its PPO
    scatter data. Training profiles use (or train) the agent under ``runs/<model>/ppo``
    and fit the GP beside it; the others load the pretrained policies."""
    from . import rl

    prof = get_profile(profile)
    folder = ensure_agent(model, prof, seed, runs)
    ppo = rl.PPOPolicy.load(folder)
    gp_dir = folder.parent / "gp"
    scatter = None
    if _has_files(gp_dir):
        gp = rl.GPPolicy.load(gp_dir)
    elif prof.train:
        gp, scatter = rl.fit_gp(model, ppo, seed=seed, n_episodes=prof.gp_episodes)
        gp.save(gp_dir, scatter=scatter)
    else:
        raise RLUnavailable(f"no pretrained PPO+GP policy for {model} (looked in {gp_dir})")
    return {"PPO": ppo, "PPO+GP": gp}, scatter


def pretrained_dir(model: str, kind: str = "ppo") -> Path:
    """Where the package ships the pretrained ``kind`` ("ppo" or "gp") policy of ``model``."""
    from .rl.pretrained import pretrained_dir as shipped

    return shipped(model, kind)


def agent_dir(
    model: str, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> Path:
    """Folder of the PPO agent a profile uses: trained under runs/seed<S>/ or pretrained."""
    prof = get_profile(profile)
    return runs_dir(runs) / f"seed{seed}" / model / "ppo" if prof.train else pretrained_dir(model, "ppo")


def learning_curve(
    model: str, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> pd.DataFrame:
    """The PPO learning curve (progress.csv) of the agent the profile uses."""
    path = agent_dir(model, profile, runs, seed) / "progress.csv"
    if not path.exists():
        raise RLUnavailable(f"no learning curve for {model}: {path} is missing")
    return pd.read_csv(path)


def projection_grid(spec: ModelSpec, windows: Mapping[str, tuple[float, float]]) -> pd.DataFrame:
    """States along the paper's axes (the GP's grids G_X, G_Y, G_Z of App. C): one species
    on 51 points of [0, 1], the other two on 5 points of their popular window; column
    ``axis`` names the species that varies."""
    from .rl.gp import grids

    points, names = grids(spec, dict(windows))
    frame = pd.DataFrame(points, columns=list(spec.species))
    frame.insert(0, "axis", [str(n).removeprefix("G_") for n in names])
    return frame


def gp_scatter(
    model: str, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> pd.DataFrame | None:
    """The PPO scatter data the PPO+GP policy was fitted on (``scatter.csv`` beside the GP),
    with an ``axis`` column; None when it was not saved."""
    path = agent_dir(model, profile, runs, seed).parent / "gp" / "scatter.csv"
    if not path.exists():
        return None
    table = pd.read_csv(path)
    table.insert(0, "axis", table.pop("grid").str.removeprefix("G_"))
    return table


def policy_on_grid(spec: ModelSpec, policy: Policy, grid: pd.DataFrame) -> pd.DataFrame:
    """``grid`` with the policy's mortalities M_X (, M_Y) added."""
    pop = grid[list(spec.species)].to_numpy(dtype=float)
    m = np.asarray(policy(pop), dtype=float).reshape(len(grid), spec.n_harvested)
    out = grid.copy()
    for j, name in enumerate(spec.harvested_names):
        out[f"M_{name}"] = np.clip(m[:, j], 0.0, 1.0)
    return out


def policy_projections(
    spec: ModelSpec, policy: Policy, reference: Policy, n_episodes: int, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, tuple[float, float]]]:
    """``policy`` and ``reference`` on the paper's projection grids, the popular windows
    taken from ``n_episodes`` episodes managed by ``policy``."""
    from .rl.gp import popular_window

    traj = simulate(spec, policy, n_episodes, seed, trajectories=True).trajectories
    assert traj is not None
    windows = {s: popular_window(traj[s].to_numpy()) for s in spec.species}
    grid = projection_grid(spec, windows)
    return policy_on_grid(spec, policy, grid), policy_on_grid(spec, reference, grid), windows


# --- results ---------------------------------------------------------------------------------


def results_table(evaluations: Mapping[str, Evaluation]) -> pd.DataFrame:
    """One row per (model, strategy): mean reward with CI, harvest, penalty, length,
    survival; plus the reward normalised by the best strategy of that model."""
    frames = []
    for key, ev in evaluations.items():
        s = ev.summary.copy()
        s.insert(0, "Model", make_model(key).name)
        s.insert(0, "model", key)
        best = s["mean_reward"].max()
        s["normalised_reward"] = s["mean_reward"] / best if best > 0 else np.nan
        frames.append(s)
    table = pd.concat(frames, ignore_index=True)
    order = {name: i for i, name in enumerate(STRATEGY_ORDER)}
    table["_o"] = table["policy"].map(lambda p: order.get(p, len(order)))
    return table.sort_values(["model", "_o"]).drop(columns="_o").reset_index(drop=True)


RESULT_COLUMNS = {
    "Model": "Model",
    "policy": "Strategy",
    "mean_reward": "Mean reward",
    "ci_low": "CI low",
    "ci_high": "CI high",
    "mean_harvest": "Harvest",
    "mean_penalty": "Penalty",
    "mean_length": "Length",
    "survival": "Survival",
    "mean_study_reward": "Study reading",
}


def ranking_lines(table: pd.DataFrame) -> list[str]:
    """One line per model: strategies from best to worst mean reward, with 95 % intervals
    and survival, so that a reader sees which differences are larger than the noise."""
    lines = []
    for name, part in table.groupby("Model", sort=False):
        part = part.sort_values("mean_reward", ascending=False)
        cells = [
            f"{r.policy} {r.mean_reward:.2f} [{r.ci_low:.2f}, {r.ci_high:.2f}] "
            f"({100 * r.survival:.0f}% survive)"
            for r in part.itertuples()
        ]
        lines.append(f"{name}: " + "  >  ".join(cells))
    return lines


def results_for_print(table: pd.DataFrame) -> pd.DataFrame:
    """The results table with readable column names, rounded."""
    out = table[list(RESULT_COLUMNS)].rename(columns=RESULT_COLUMNS)
    return out.round(3)
