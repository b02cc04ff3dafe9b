"""The RL policies the notebooks use: trained here under a training profile (and reused
from ``runs/seed<S>/<model>/{ppo,gp}``), else the pretrained ones shipped with the package.

Importing this module needs no torch: :func:`rl_status` says whether the RL part can run,
and the functions that train or load import it when called.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from pdgc_core.core.artifacts import read_json
from pdgc_core.core.models import MODEL_KEYS, ModelSpec, make_model
from pdgc_core.core.simulate import Policy
from pdgc_core.rl.filenames import GP_SCATTER, PPO_FORMAT, agent_metadata
from pdgc_core.rl.pretrained import pretrained_dir
from pdgc_core.study.profiles import Profile, get_profile
from pdgc_core.utils.paths import runs_dir

__all__ = [
    "RLUnavailable",
    "agent_dir",
    "ensure_agent",
    "gp_is_current",
    "gp_scatter",
    "learning_curve",
    "require_rl",
    "rl_policies",
    "rl_ready",
    "rl_status",
]


class RLUnavailable(RuntimeError):
    """The RL part (or a policy it needs) is not there; the message says what is missing."""


def rl_status() -> str | None:
    """None when the RL part can be used, else a sentence saying why not."""
    if importlib.util.find_spec("torch") is None or importlib.util.find_spec("stable_baselines3") is None:
        return "PPO needs the RL extra (torch and stable-baselines3), which is not installed"
    return None


def require_rl(what: str) -> None:
    """Stop ``what`` (a notebook, a study) with one clear :class:`RLUnavailable` when the RL
    part cannot be used: its code then runs plainly, without a guard around every step."""
    reason = rl_status()
    if reason:
        raise RLUnavailable(f"{what} needs PPO: {reason}; install it with pip install '.[rl]'")


def rl_ready(profile: str | Profile, models: Iterable[str] = MODEL_KEYS) -> bool:
    """Whether the RL notebooks can show PPO for every model under ``profile``: the RL part
    is importable and the profile either trains or finds pretrained PPO and GP policies."""
    if rl_status() is not None:
        return False
    if get_profile(profile).train:
        return True
    specs = [make_model(m) for m in models]
    return all(_has_files(pretrained_dir(spec, k)) for spec in specs for k in ("ppo", "gp"))


def _has_files(folder: Path) -> bool:
    return folder.is_dir() and any(folder.iterdir())


def agent_dir(
    model: str | ModelSpec, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> Path:
    """Folder of the PPO agent a profile uses: trained under runs/seed<S>/ or pretrained."""
    return _agent_dir(make_model(model), get_profile(profile), runs, seed)


def _agent_dir(spec: ModelSpec, prof: Profile, runs: str | os.PathLike[str] | None, seed: int) -> Path:
    return runs_dir(runs) / f"seed{seed}" / spec.key / "ppo" if prof.train else pretrained_dir(spec, "ppo")


def ensure_agent(
    model: str | ModelSpec, profile: str | Profile, seed: int = 0, runs: str | os.PathLike[str] | None = None
) -> Path:
    """Folder of the profile's PPO agent for ``model``; under a training profile the agent
    is trained there first when missing. Raises :class:`RLUnavailable` with the reason."""
    reason = rl_status()
    if reason:
        raise RLUnavailable(reason)
    return _ensure_agent(make_model(model), get_profile(profile), seed, runs)[0]


def _ensure_agent(
    spec: ModelSpec, prof: Profile, seed: int, runs: str | os.PathLike[str] | None, load: bool = False
) -> tuple[Path, Any]:
    """The agent's folder and, with ``load``, its PPO policy (else None). Its metadata is read
    once: by the load, whose metadata then decides whether to train further."""
    folder = _agent_dir(spec, prof, runs, seed)
    found = agent_metadata(folder) is not None
    if not prof.train and not found:
        raise RLUnavailable(f"no pretrained PPO policy for {spec.key} (looked in {folder})")
    ppo = _load_ppo(folder, spec) if found and load else None
    if prof.train:
        meta = ppo.metadata if ppo is not None else _recorded(folder)
        if _train_if_needed(spec, prof, seed, folder, meta):
            ppo = None
    if load and ppo is None:
        ppo = _load_ppo(folder, spec)
    return folder, ppo


def _load_ppo(folder: Path, spec: ModelSpec) -> Any:
    from pdgc_core.rl.algos.agent import AgentPolicy

    return AgentPolicy.load(folder, spec)


def _train_if_needed(spec: ModelSpec, prof: Profile, seed: int, folder: Path, meta: dict | None) -> bool:
    """Train the agent in ``folder`` (``meta``: its saved metadata, if any) when it falls
    short of the profile's budget or preset; whether it trained."""
    from pdgc_core.rl.algos.settings import TrainSettings
    from pdgc_core.rl.train import has_tensorboard, train

    steps = prof.train_steps[spec.key]
    preset = profile_preset(prof, spec.key)
    first_format = meta is not None and meta.get("format") == PPO_FORMAT
    if meta is not None and (
        not _preset_matches(meta, preset) or (first_format and not _reached(meta, steps))
    ):
        # trained with other hyperparameters (an older default): its agent, checkpoints and
        # GP would be silently reused; or saved in the first PPO format, which training no
        # longer continues: start this model afresh
        shutil.rmtree(folder.parent)
        meta = None
    if meta is not None and _reached(meta, steps):
        return False
    # an interrupted run continues from its newest checkpoint (a finished one to a larger
    # budget); a GP fitted to the agent before is stale
    shutil.rmtree(folder.parent / "gp", ignore_errors=True)
    resume = _has_files(folder / "checkpoints")
    # a profile's trainings log for TensorBoard beside each agent (tensorboard --logdir build/runs)
    tensorboard = folder.parent / "tensorboard" if has_tensorboard() else None
    train(spec, TrainSettings(steps, seed, preset), folder, resume=resume, tensorboard=tensorboard)
    return True


def profile_preset(prof: Profile, model_key: str) -> Any:
    """The PPO preset a training profile uses for one model: ``prof.rl_preset`` with the
    model's entries of ``prof.rl_overrides`` (e.g. Model 2's learning-rate decay)."""
    from pdgc_core.rl.presets import get_preset

    return get_preset(prof.rl_preset, **dict(prof.rl_overrides.get(model_key, {})))


def preset_is_current(folder: Path, preset: Any) -> bool:
    """Whether the agent in ``folder`` (if any) was trained with ``preset``'s hyperparameters;
    fields added since it was saved count as their defaults."""
    meta = _recorded(folder)
    return meta is None or _preset_matches(meta, preset)


def _preset_matches(meta: dict, preset: Any) -> bool:
    """Whether an agent's metadata records ``preset``'s hyperparameters (written at its first
    evaluation; none recorded counts as a match)."""
    from pdgc_core.rl.presets import complete_hyperparameters

    recorded = meta.get("hyperparameters")
    if recorded is None:
        return True
    return complete_hyperparameters(recorded) == json.loads(json.dumps(preset.to_dict()))


def _recorded(folder: Path) -> dict | None:
    """The metadata saved with the agent in ``folder``, None when there is none."""
    meta = agent_metadata(folder)
    return read_json(meta) if meta is not None else None


def _reached(meta: dict, steps: int) -> bool:
    return int(meta.get("total_steps", 0)) >= steps


def _trained(folder: Path, steps: int) -> bool:
    """Whether ``folder`` holds an agent whose training reached ``steps``."""
    meta = _recorded(folder)
    return meta is not None and _reached(meta, steps)


def rl_policies(
    model: str | ModelSpec, profile: str | Profile, seed: int = 0, runs: str | os.PathLike[str] | None = None
) -> tuple[dict[str, Policy], pd.DataFrame | None]:
    """PPO and PPO+GP policies of ``model`` and, when the GP was fitted here, its PPO
    scatter data. Training profiles use (or train) the agent under ``runs/<model>/ppo``
    and fit the GP beside it; the others load the pretrained policies."""
    spec, prof = make_model(model), get_profile(profile)
    reason = rl_status()
    if reason:
        raise RLUnavailable(reason)
    folder, ppo = _ensure_agent(spec, prof, seed, runs, load=True)
    from pdgc_core.rl.gp import GPPolicy, fit_gp

    gp_dir = folder.parent / "gp"
    scatter = None
    gp = GPPolicy.load(gp_dir, spec) if _has_files(gp_dir) else None
    if gp is not None and prof.train and not gp_is_current(gp):
        gp = None  # fitted on other grids (Model 1's had 101 points before): fit it again
    if gp is None and prof.train:
        gp, scatter = fit_gp(spec, ppo, seed=seed, n_episodes=prof.gp_episodes)
        gp.save(gp_dir, scatter=scatter)
    elif gp is None:
        raise RLUnavailable(f"no pretrained PPO+GP policy for {spec.key} (looked in {gp_dir})")
    return {"PPO": ppo, "PPO+GP": gp}, scatter


def gp_is_current(gp: Policy) -> bool:
    """Whether a GP policy was fitted on the grids :func:`~pdgc_core.rl.gp.fit_gp` uses now."""
    from pdgc_core.rl.gp import grid_size

    return len(gp.inputs) == grid_size(gp.spec)  # type: ignore[attr-defined]


def learning_curve(
    model: str, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> pd.DataFrame:
    """The PPO learning curve (progress.csv) of the agent the profile uses."""
    path = agent_dir(model, profile, runs, seed) / "progress.csv"
    if not path.exists():
        raise RLUnavailable(f"no learning curve for {model}: {path} is missing")
    return pd.read_csv(path)


def gp_scatter(
    model: str, profile: str | Profile, runs: str | os.PathLike[str] | None = None, seed: int = 0
) -> pd.DataFrame | None:
    """The PPO scatter data the PPO+GP policy was fitted on (``scatter.csv`` beside the GP),
    with an ``axis`` column; None when it was not saved."""
    path = agent_dir(model, profile, runs, seed).parent / "gp" / GP_SCATTER
    if not path.exists():
        return None
    table = pd.read_csv(path)
    table.insert(0, "axis", table.pop("grid").str.removeprefix("G_"))
    return table
