"""Deep reinforcement learning for the fishery models: PPO training and GP smoothing.

Importing this package registers the policy kinds ``ppo:DIR``, ``ppo:pretrained``,
``gp:DIR`` and ``gp:pretrained`` with :func:`pdgc_core.policies.parse_policy`.
"""

from __future__ import annotations

from ..policies import register_policy_kind
from .gp import GPPolicy, fit_gp
from .policy import PPOPolicy
from .presets import PRESETS, Preset, get_preset
from .pretrained import load_pretrained, policy_kind_builder
from .train import TrainResult, train
from .vecenv import FisheryVecEnv

__all__ = [
    "PRESETS",
    "FisheryVecEnv",
    "GPPolicy",
    "PPOPolicy",
    "Preset",
    "TrainResult",
    "fit_gp",
    "get_preset",
    "load_pretrained",
    "train",
]

register_policy_kind("ppo", policy_kind_builder("ppo"))
register_policy_kind("gp", policy_kind_builder("gp"))
