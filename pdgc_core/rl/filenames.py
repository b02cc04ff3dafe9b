"""The names and formats of the files of a saved agent and a saved GP (each folder also holds
the checksum manifest, :data:`pdgc_core.core.artifacts.MANIFEST`). Importing them needs no
torch and no scikit-learn, so the study can look into a folder without loading it.

An agent of any algorithm is saved as ``agent.pt`` + ``agent.json`` (format
:data:`AGENT_FORMAT`). The PPO agents shipped with the package (and PPO folders trained
before the one format) hold ``policy.pt`` + ``policy.json`` (format :data:`PPO_FORMAT`):
they are read into the same actor class, never written any more.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["AGENT_FORMAT", "AGENT_META", "AGENT_WEIGHTS", "GP_ARRAYS", "GP_META", "GP_SCATTER"]
__all__ += ["PPO_FORMAT", "PPO_META", "PPO_WEIGHTS", "agent_metadata"]

AGENT_FORMAT = "pdgc-agent-1"
AGENT_WEIGHTS = "agent.pt"  # the deterministic actor as named tensors (layer<i>, lstm.*)
AGENT_META = "agent.json"  # algorithm, model, preset, seed, steps, score, command
PPO_FORMAT = "pdgc-ppo-1"  # the first PPO format: read, never written
PPO_WEIGHTS = "policy.pt"  # the SB3 actor-critic's state_dict
PPO_META = "policy.json"
GP_META = "gp.json"  # kernel hyperparameters, windows, metadata
GP_ARRAYS = "gp.npz"  # inputs, targets and the fitted weights
GP_SCATTER = "scatter.csv"  # the PPO actions the GP was fitted on (optional)


def agent_metadata(folder: str | Path) -> Path | None:
    """The metadata file of the agent saved in ``folder`` (either format), None if none."""
    for name in (AGENT_META, PPO_META):
        if (Path(folder) / name).is_file():
            return Path(folder) / name
    return None
