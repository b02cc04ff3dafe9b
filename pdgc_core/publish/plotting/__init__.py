"""Figures and tables of the study, one module per chapter: :mod:`.classical` (notebooks 1
and 4), :mod:`.models` (2), :mod:`.learning` (3), :mod:`.results` (5), :mod:`.stability` (6),
:mod:`.optimal` (7); what they share (colours, :func:`save_figure`, :func:`save_table`) is
in :mod:`.common`. Every function returns a matplotlib Figure (or writes a table), and every
public name is re-exported here, so ``plotting.plot_x(...)`` finds any chapter's figure."""

from __future__ import annotations

import os

import matplotlib

if not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")  # headless by default; notebooks set their own inline backend

from pdgc_core.publish.plotting.classical import (
    plot_classical_policies,
    plot_tuning_grid,
    plot_tuning_heatmap,
)
from pdgc_core.publish.plotting.common import (
    SPECIES_COLOURS,
    STRATEGIES,
    STRATEGY_COLOURS,
    save_figure,
    save_table,
    strategy_colour,
)
from pdgc_core.publish.plotting.learning import plot_learning_curves
from pdgc_core.publish.plotting.models import plot_fixed_points, plot_unharvested
from pdgc_core.publish.plotting.noise import plot_noise
from pdgc_core.publish.plotting.optimal import (
    plot_gap,
    plot_gap_by_year,
    plot_policies_vs_time,
    plot_shape_vs_time,
    plot_shape_vs_z,
)
from pdgc_core.publish.plotting.results import (
    plot_cmort_tradeoff,
    plot_episode_histograms,
    plot_managed_timeseries,
    plot_model1_policies,
    plot_policy_projections,
    plot_reward_distributions,
    plot_seed_means,
    plot_summary,
)
from pdgc_core.publish.plotting.stability import plot_stability

__all__ = [
    "SPECIES_COLOURS",
    "STRATEGIES",
    "STRATEGY_COLOURS",
    "plot_classical_policies",
    "plot_cmort_tradeoff",
    "plot_episode_histograms",
    "plot_fixed_points",
    "plot_gap",
    "plot_gap_by_year",
    "plot_learning_curves",
    "plot_managed_timeseries",
    "plot_model1_policies",
    "plot_noise",
    "plot_policies_vs_time",
    "plot_policy_projections",
    "plot_reward_distributions",
    "plot_seed_means",
    "plot_shape_vs_time",
    "plot_shape_vs_z",
    "plot_stability",
    "plot_summary",
    "plot_tuning_grid",
    "plot_tuning_heatmap",
    "plot_unharvested",
    "save_figure",
    "save_table",
    "strategy_colour",
]
