"""Tables about the models (the paper's Table 1, the MDPs) and their unharvested runs."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from pdgc_core.core.models import MODEL_KEYS, MODELS, make_model
from pdgc_core.core.simulate import simulate
from pdgc_core.strategies.policies import CMort

__all__ = ["EQUATIONS", "equations_table", "mdp_table", "model_table", "unharvested_trajectories"]

EQUATIONS = {
    "may": r"$\Delta X = rX(1-X/K) - \beta H X^2/(c^2+X^2) + \sigma X \xi$",
    "three_species": (
        r"$\Delta X = r_X X(1-X/K_X) - \beta Z X^2/(c^2+X^2) - c_{XY}XY + \ldots$; "
        r"$\Delta Y$ alike with $D\beta$; $\Delta Z = \alpha Z(b(X+DY)-d_Z) + \ldots$"
    ),
}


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
        spec = make_model(key) if steps is None else make_model(key, max_steps=int(steps))
        res = simulate(spec, CMort(np.zeros(spec.n_harvested)), n_episodes, seed, trajectories=True)
        assert res.trajectories is not None
        out[key] = res.trajectories
    return out
