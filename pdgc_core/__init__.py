"""pdgc_core: fishery models, classical harvest strategies and honest evaluation for the
study "Pretty darn good control" (Montealegre-Mora, Lapeyrolerie, Chapman, Keller, Boettiger)."""

from .batch import FisheryBatch, episode_seeds
from .envs import FisheryEnv, make_env, register_envs
from .evaluate import Evaluation, evaluate
from .fixed_points import model1_fixed_points
from .models import MODELS, VARIANTS, ModelSpec, list_models, make_model
from .policies import CEsc, CMort, Policy, Precautionary, parse_policy
from .simulate import SimulationResult, simulate
from .tuning import TuningResult, near_optimal, tune

__version__ = "0.1.0"

register_envs()

__all__ = [
    "MODELS",
    "VARIANTS",
    "CEsc",
    "CMort",
    "Evaluation",
    "FisheryBatch",
    "FisheryEnv",
    "ModelSpec",
    "Policy",
    "Precautionary",
    "SimulationResult",
    "TuningResult",
    "episode_seeds",
    "evaluate",
    "list_models",
    "make_env",
    "make_model",
    "model1_fixed_points",
    "near_optimal",
    "parse_policy",
    "register_envs",
    "simulate",
    "tune",
]
