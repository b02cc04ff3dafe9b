"""pdgc_core: fishery models, classical harvest strategies and honest evaluation for the
study "Pretty darn good control" (Montealegre-Mora, Lapeyrolerie, Chapman, Keller, Boettiger).

Importing the package registers the gymnasium environments ``pdgc/Model1-v0`` ...
``pdgc/Model4-v0`` and nothing more: each name below is loaded from its module on first
use, so that ``pdgc --help`` starts at once and torch is never imported unless asked for.
"""

from __future__ import annotations

from pdgc_core.core.models import MODEL_KEYS
from pdgc_core.utils.lazy import lazy_package

__version__ = "0.1.0"

# name -> "module:attr"
_EXPORTS = {
    "FisheryBatch": "pdgc_core.core.batch:FisheryBatch",
    "episode_seeds": "pdgc_core.core.batch:episode_seeds",
    "FisheryEnv": "pdgc_core.core.envs:FisheryEnv",
    "make_env": "pdgc_core.core.envs:make_env",
    "Evaluation": "pdgc_core.strategies.evaluate:Evaluation",
    "evaluate": "pdgc_core.strategies.evaluate:evaluate",
    "model1_fixed_points": "pdgc_core.core.fixed_points:model1_fixed_points",
    "MODELS": "pdgc_core.core.models:MODELS",
    "VARIANTS": "pdgc_core.core.models:VARIANTS",
    "ModelSpec": "pdgc_core.core.models:ModelSpec",
    "list_models": "pdgc_core.core.models:list_models",
    "make_model": "pdgc_core.core.models:make_model",
    "CEsc": "pdgc_core.strategies.policies:CEsc",
    "CMort": "pdgc_core.strategies.policies:CMort",
    "Precautionary": "pdgc_core.strategies.policies:Precautionary",
    "parse_policy": "pdgc_core.strategies.policies:parse_policy",
    "Policy": "pdgc_core.core.simulate:Policy",
    "SimulationResult": "pdgc_core.core.simulate:SimulationResult",
    "simulate": "pdgc_core.core.simulate:simulate",
    "TuningResult": "pdgc_core.strategies.tuning:TuningResult",
    "near_optimal": "pdgc_core.strategies.tuning:near_optimal",
    "tune": "pdgc_core.strategies.tuning:tune",
}

__all__ = sorted([*_EXPORTS, "register_envs"])


lazy_package(__name__, _EXPORTS)


def register_envs() -> None:
    """Register ``pdgc/Model{1..4}-v0`` with gymnasium (idempotent); the environment class
    is imported by gymnasium when one is made."""
    import gymnasium as gym

    for i, key in enumerate(MODEL_KEYS, start=1):
        env_id = f"pdgc/Model{i}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="pdgc_core.core.envs:FisheryEnv", kwargs={"model": key})


register_envs()
