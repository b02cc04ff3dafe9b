"""The names of the files of a saved PPO policy and a saved GP (each folder also holds the
checksum manifest, :data:`pdgc_core.core.artifacts.MANIFEST`). Importing them needs no
torch and no scikit-learn, so the study can look into a folder without loading it."""

from __future__ import annotations

__all__ = ["GP_ARRAYS", "GP_META", "GP_SCATTER", "PPO_META", "PPO_WEIGHTS"]

PPO_WEIGHTS = "policy.pt"  # the actor-critic's state_dict
PPO_META = "policy.json"  # model, preset, seed, steps, score, command
GP_META = "gp.json"  # kernel hyperparameters, windows, metadata
GP_ARRAYS = "gp.npz"  # inputs, targets and the fitted weights
GP_SCATTER = "scatter.csv"  # the PPO actions the GP was fitted on (optional)
