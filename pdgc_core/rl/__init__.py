"""Deep reinforcement learning for the fishery models: PPO training and GP smoothing.

Nothing heavy is imported with the package: each name below is loaded from its module on
first use (``from pdgc_core.rl import train`` imports torch and stable-baselines3 then).
The policy kinds ``ppo:``, ``gp:`` and ``ppo-t:`` are rows of
:data:`pdgc_core.strategies.policies.POLICY_KINDS`.

May import: ``utils/``, ``core/``, ``strategies/``. Nothing of the study, publishing or
the command line.
"""

from __future__ import annotations

from pdgc_core.utils.lazy import lazy_package

# name -> "module:attr"
_EXPORTS = {
    "PRESETS": "pdgc_core.rl.presets:PRESETS",
    "Preset": "pdgc_core.rl.presets:Preset",
    "get_preset": "pdgc_core.rl.presets:get_preset",
    "FisheryVecEnv": "pdgc_core.rl.vecenv:FisheryVecEnv",
    "GPPolicy": "pdgc_core.rl.gp:GPPolicy",
    "fit_gp": "pdgc_core.rl.gp:fit_gp",
    "AgentPolicy": "pdgc_core.rl.algos.agent:AgentPolicy",
    "load_agent": "pdgc_core.rl.algos.agent:load_agent",
    "load_pretrained": "pdgc_core.rl.pretrained:load_pretrained",
    "TrainResult": "pdgc_core.rl.train:TrainResult",
    "TrainSettings": "pdgc_core.rl.algos.settings:TrainSettings",
    "train": "pdgc_core.rl.train:train",
}

__all__ = sorted(_EXPORTS)


lazy_package(__name__, _EXPORTS)
