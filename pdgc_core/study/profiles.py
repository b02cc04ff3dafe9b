"""Run profiles: how much work the notebooks and ``pdgc reproduce`` do.

* ``smoke``: seconds per notebook (CI): tiny grids, few episodes, no training.
* ``quick``: minutes in all: the study's grids, fewer episodes, pretrained policies.
* ``paper`` (what ``make`` runs): the study's settings (full grids, 100 episodes
  everywhere) on the agents shipped with pdgc (five training seeds per model, trained under
  ``paper-retrain``) and the stability analysis at the study's design from its rows
  committed in ``figures/stability-full/``: it regenerates the committed figures and paper
  without training.
* ``paper-retrain``: the same from scratch: PPO trained here for the study's budgets
  (0.4 M steps for Model 1, 1.2 M for Models 3-4) and 2.4 M for Model 2, five training seeds
  per model, and a smaller stability sweep (16 sets per strength, 0.4 M steps) run here
  (``make retrain``). Torch training is not
  bit-identical across processors, so its learned policies differ from the shipped ones by
  the spread across seeds, not by a bias. Model 2 gets twice the study's budget because at
  1.2 M steps its agents were still learning (the held-out score of the slowest seed rose
  from 19.31 to 19.49 over the last 0.35 M steps; it fished less than tuned CMort) and two
  of five seeds stayed at or under CMort; Model 1 keeps 0.4 M: trained on to 1.2 M its
  held-out score did not improve (survival fell from 0.85 to 0.80; benchmarks/README.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

__all__ = ["PROFILES", "OptimalSettings", "Profile", "StabilitySettings", "get_profile"]


@dataclass(frozen=True)
class StabilitySettings:
    """The stability analysis of notebook 6: perturbation strengths, parameter sets per
    strength, PPO budget per set, GP grids (``gp_axis x gp_window^2``; the study's 51 x 5 x 5)
    and the CEsc grid (None: the study's). ``rows``: a committed sweep folder (relative to the
    repository) whose rows a run at seed 0 reuses instead of training (missing rows are run
    into it); None: the sweep runs under the runs folder."""

    sigmas: tuple[float, ...] = (0.04, 0.12, 0.20)
    sets: int = 1
    train_steps: int = 100_000
    gp_axis: int = 21
    gp_window: int = 3
    grid: int | None = None
    rows: str | None = None


@dataclass(frozen=True)
class OptimalSettings:
    """The optimal policy of notebook 7: DP grid points per axis (``grid1``: Model 1;
    ``grid3``: X, Y, Z of Models 2-4), Gauss-Hermite nodes per shock for Models 2-4 (None:
    the defaults of :mod:`pdgc_core.optimal`) and the episodes of the comparison with the
    optimum."""

    grid1: int | None = None
    grid3: tuple[int, int, int] | None = None
    nodes3: int | None = None
    episodes: int = 1000


@dataclass(frozen=True)
class Profile:
    """Settings shared by every notebook; ``grid=None`` means the study's full grid."""

    name: str
    description: str
    eval_episodes: int  # evaluation episodes per strategy (same seeds for all)
    tune_episodes: int  # episodes per grid point when tuning CMort/CEsc
    grid: int | None  # points per axis for tuning; None: 101 (one fishery) / 51 x 51 (two)
    train: bool  # train PPO here; False: load the pretrained policies
    train_steps: Mapping[str, int] = field(default_factory=dict)  # per model, when training
    # per model, preset fields that differ from rl_preset's (when training)
    rl_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    rl_preset: str = "default"
    # training seeds of PPO (and PPO+GP): trained here under a training profile, else the
    # shipped seeds; results are reported across them
    train_seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_workers: int = 2  # processes training seeds in parallel
    gp_episodes: int = 100  # PPO-managed episodes that set the GP's popular windows
    histogram_episodes: int = 50  # episodes per strategy in the Model 4 histograms
    fixed_point_points: int = 401  # beta*H values in the Model 1 fixed-point diagram
    trajectory_steps: int = 200  # steps shown in unharvested trajectories
    tradeoff_fractions: tuple[float, ...] = (0.8, 0.9, 0.95, 1.0)
    stability: StabilitySettings = field(default_factory=StabilitySettings)
    optimal: OptimalSettings = field(default_factory=OptimalSettings)

    def grid_label(self) -> str:
        return "study grid" if self.grid is None else f"{self.grid} points per axis"


def _frozen(d: dict[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        description="CI check: seconds per notebook, tiny grids, pretrained policies",
        eval_episodes=8,
        tune_episodes=8,
        grid=6,
        train=False,
        gp_episodes=4,
        histogram_episodes=8,
        fixed_point_points=41,
        trajectory_steps=60,
        stability=StabilitySettings(sigmas=(0.04, 0.20), train_steps=4096, gp_axis=11, gp_window=3, grid=6),
        optimal=OptimalSettings(grid1=201, grid3=(10, 10, 10), nodes3=2, episodes=8),
    ),
    "quick": Profile(
        name="quick",
        description="a few minutes in all: study grids, 100 evaluation episodes, pretrained policies",
        eval_episodes=100,
        tune_episodes=50,
        grid=None,
        train=False,
        gp_episodes=50,
        optimal=OptimalSettings(grid3=(31, 31, 41)),
    ),
    "paper-retrain": Profile(
        name="paper-retrain",
        description="the study's settings from scratch: PPO trained here for the study's budgets",
        eval_episodes=100,
        tune_episodes=100,
        grid=None,
        train=True,
        train_steps=_frozen(
            {"model1": 400_000, "model2": 2_400_000, "model3": 1_200_000, "model4": 1_200_000}
        ),
        # Model 2: with a constant learning rate one seed in five settled under CMort; a linear
        # decay put all five above it (benchmarks/README.md)
        rl_overrides=_frozen({"model2": _frozen({"lr_schedule": "linear"})}),
        gp_episodes=100,
        # the study: 100 sets x 1.2 M steps x 51-point GP grids, 500 trainings in all (about
        # 3 h on two idle cores with pdgc stability, minutes on a cluster; committed in
        # figures/stability-full); here 16 sets per strength at the Model 1 budget, one task
        # per core
        stability=StabilitySettings(
            sigmas=(0.04, 0.08, 0.12, 0.16, 0.20), sets=16, train_steps=400_000, gp_axis=31, gp_window=5
        ),
    ),
}
# ``paper``: the same settings on the shipped agents, and the stability analysis at the
# study's own design (5 strengths x 100 sets x 1.2 M steps, 51 x 5 x 5 GP grids) from its
# committed rows (``pdgc stability ... --out figures/stability-full``, 5.2 CPU-hours)
STUDY_STABILITY = StabilitySettings(
    sigmas=(0.04, 0.08, 0.12, 0.16, 0.20),
    sets=100,
    train_steps=1_200_000,
    gp_axis=51,
    gp_window=5,
    rows="figures/stability-full",
)
PROFILES["paper"] = replace(
    PROFILES["paper-retrain"],
    name="paper",
    description="the study's settings on the shipped agents and the committed stability rows (no training)",
    train=False,
    stability=STUDY_STABILITY,
)
PROFILES = {k: PROFILES[k] for k in ("smoke", "quick", "paper", "paper-retrain")}


def get_profile(name: str | Profile) -> Profile:
    """The profile called ``name`` (``smoke``, ``quick``, ``paper`` or ``paper-retrain``)."""
    if isinstance(name, Profile):
        return name
    key = str(name).strip().lower()
    if key not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}")
    return PROFILES[key]
