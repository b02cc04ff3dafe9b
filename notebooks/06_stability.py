# ---
# jupyter:
#   jupytext:
#     notebook_metadata_filter: -jupytext.text_representation.jupytext_version,-jupytext.text_representation.format_version
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (pdgc)
#     language: python
#     name: pdgc
# ---

# %% [markdown]
# # 6. Stability: is the DRL advantage an accident of the parameter values?
#
# **The question.** Notebook 5 found that on Model 4 a learned policy beats the best
# constant-escapement rule. Every parameter of the model was chosen by hand. Would the
# conclusion hold for a somewhat different ecosystem, or did we pick a lucky point?
#
# **The test.** Perturb the model and redo the whole comparison. For a *strength*
# $\sigma_{\mathrm{param}}$, every dynamic parameter $P$ of the three-species equations
# ($r_X, K_X, r_Y, K_Y, \beta, c, c_{XY}, b, D, d_Z$) is replaced by
# $$ P \;\mapsto\; (1 + g_P)\, P, \qquad g_P \sim \mathcal N(0, \sigma_{\mathrm{param}}^2), $$
# independently for each parameter. On each perturbed model we tune CEsc by grid search,
# train a PPO agent from scratch, smooth it with a Gaussian process, and score all three
# on the same episodes. The quantity of interest is the difference of mean rewards
# $$ \Delta_P = \mu_P^{\mathrm{DRL}} - \mu_P^{\mathrm{CEsc}}, $$
# and we report its mean and spread over the parameter sets, for strengths from 4 % to 20 %.
#
# **Cost.** Each parameter set is a full study in miniature: a tuning grid, a training run
# and a GP fit. The paper drew 100 sets per strength (500 trainings); the profiles here
# draw fewer (see below), so read their spread as indicative. Every set is one task of
# `pdgc stability`, which runs on all cores here or on a Ray cluster, writes each
# finished set at once and resumes where it stopped; the README's section "Running the
# full stability analysis on a cluster" gives the command for the study's full design.
# When that result is in `figures/`, it is shown at the end of this notebook.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
from IPython.display import Image, display

from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures, shown
from pdgc_core.publish.sweeps.stability import write_summary
from pdgc_core.study.agents import require_rl
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.stability import (
    STUDY_SIGMAS,
    load_table,
    profile_sweep,
    summarise,
    summary_numbers,
    sweep_settings,
)
from pdgc_core.utils.paths import repo_root

require_rl("The stability analysis (a PPO agent on every perturbed set)")
prof = get_profile(profile)
figs = notebook_figures(figures_dir)
print(
    f"profile {prof.name}: strengths {prof.stability.sigmas}, {prof.stability.sets} set(s) each, "
    f"PPO {prof.stability.train_steps:,} steps per set, "
    f"GP grids {prof.stability.gp_axis} x {prof.stability.gp_window} x {prof.stability.gp_window}"
)

# %% [markdown]
# ## One perturbed set, by hand
#
# The perturbation is a few lines: for each dynamic parameter, draw $g_P$ and multiply. A
# factor $1 + g_P$ at or below zero (a 5-sigma draw at $\sigma = 0.2$) would make a negative
# rate or capacity, so it is drawn again. Written out, it gives the package's
# `pdgc_core.core.perturb` exactly, from the same generator.

# %%
import numpy as np

from pdgc_core import make_model
from pdgc_core.core.perturb import DYNAMIC_PARAMS, perturb

m4_nominal, sigma = make_model("model4"), 0.12
draws = np.random.default_rng([seed, 7])
by_hand = {}
for name in DYNAMIC_PARAMS[m4_nominal.growth]:
    factor = 0.0
    while factor <= 0.0:  # redraw a factor that would flip the sign
        factor = 1.0 + sigma * draws.standard_normal()
    by_hand[name] = factor * m4_nominal.params[name]
package = perturb(m4_nominal, sigma, np.random.default_rng([seed, 7]))
print({k: round(v, 4) for k, v in by_hand.items()})
assert by_hand == package

# %% [markdown]
# ## Running the perturbed studies
#
# Each row of the table below is one perturbed Model 4: the mean reward of the tuned CEsc
# rule, of PPO and of PPO+GP on the same evaluation episodes, and the two differences.
# The rows are kept under the runs folder, so an interrupted run continues where it
# stopped. Under the `paper` profile (what `make` runs) the rows of this sweep are the ones
# committed in `figures/stability-paper/` (80 tasks, trained once with `make retrain`'s
# settings), so the notebook only reads them; `paper-retrain` trains them all again here.

# %%
table = profile_sweep(prof, seed=seed, runs=runs_dir)
summary = summarise(table)
plotting.save_table(
    summary,
    "table_stability",
    figs,
    caption="Mean and standard deviation over perturbed parameter sets of the reward "
    "difference DRL - CEsc on Model 4.",
)
cols = ["sigma_param", "set", "CEsc", "PPO", "PPO+GP", "diff_PPO", "diff_PPO+GP", "seconds"]
display(table[cols].round(2))
print(f"{len(table)} sets, {table['seconds'].mean():.0f} s per set on average")

# %% [markdown]
# ## The advantage against the perturbation strength
#
# Markers are the mean difference over parameter sets, bars one standard deviation; the
# dotted line is no advantage at all.

# %%
fig = plotting.plot_stability(summary)
plotting.save_figure(fig, "fig_model4_stability", figs)
display(summary.round(2))

# %% tags=["paper"]
# numbers for the manuscript (paper/generated/results.tex): the weakest and the strongest
# perturbation, whatever the profile's list of strengths
numbers = {
    "StabSets": (prof.stability.sets, "{:d}"),
    "StabStrengths": (len(prof.stability.sigmas), "{:d}"),
    "StabTrainSteps": (prof.stability.train_steps, "{:,d}"),
    # 1 when this profile's sweep is the study's committed design (the paper then shows it once)
    "StabProfileIsFull": (int(prof.stability.rows == "figures/stability-full"), "{:d}"),
    **summary_numbers(summary),
}
record_macros(numbers, source="06_stability", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# **What the figure shows.** A marker above the dotted line means that, on average over
# the perturbed ecosystems, the learned policy harvested more (net of penalties) than the
# best constant escapement tuned *for that same ecosystem*. The bars grow with the
# strength: stronger perturbations make some ecosystems easy (every strategy survives) and
# others harsh (every strategy collapses), and the gap varies with them. With few sets per
# strength and a training budget far below the study's, a single poor training run can
# pull a marker down; `paper-retrain` uses 16 sets and longer training, and the `paper`
# profile reads the study's full design (next section), committed once.
#
# ## The study's full design
#
# The study drew 100 parameter sets at each of five strengths and trained PPO for the
# paper's budget on every one of them. That run is too long for a notebook; it is made
# once with `pdgc stability` (README: "Running the full stability analysis on a
# cluster") and its rows, one JSON file per (strength, set), are committed under
# `figures/stability-full/`. This notebook summarises whatever rows are there (all 500
# once the sweep has finished, fewer while it runs) into `table_stability_full` and its
# figure, and puts them beside the profile's own run.

# %%
STUDY_TASKS = len(STUDY_SIGMAS) * 100  # the study's design: 5 strengths x 100 sets
GP_LOSS = 10.0  # a loss of reward by smoothing worth a look (about a fifth of PPO's reward)
full_rows = next(
    (d for d in (figs / "stability-full", repo_root() / "figures" / "stability-full") if d.is_dir()), None
)
if full_rows is None:
    print("No full-design rows yet (figures/stability-full/).")
else:
    full_table = load_table(full_rows)
    full_summary = write_summary(full_table, figs, name="full")
    full_steps = int(sweep_settings(full_rows)["train_steps"])
    full_tasks = int(full_summary["sets"].sum())
    print(
        f"Full design ({shown(full_rows)}): {full_tasks} of the study's {STUDY_TASKS} tasks, "
        f"PPO {full_steps:,} steps per set"
    )
    display(full_summary.round(2))
    display(Image(filename=str(figs / "fig_model4_stability_full.png")))
    # where smoothing hurts: sets on which PPO+GP falls far below the PPO it smooths
    smoothing_loss = full_table["PPO+GP"] - full_table["PPO"]
    gp_losses = full_table[smoothing_loss < -GP_LOSS]
    print(
        f"PPO+GP - PPO over the sets: median {smoothing_loss.median():.2f}; "
        f"{len(gp_losses)} of {full_tasks} sets lose more than {GP_LOSS:g} by smoothing"
    )
    display(
        gp_losses[["sigma_param", "set", "CEsc", "PPO", "PPO+GP", "PPO_survival", "PPO+GP_survival"]].round(2)
    )
    both = summary.merge(full_summary, on="sigma_param", how="outer", suffixes=(" (profile)", " (full)"))
    keep = ["sigma_param"] + [c for c in both.columns if c.startswith(("sets", "PPO_mean", "PPO+GP_mean"))]
    display(both[keep].round(2))

# %% tags=["paper"]
# numbers of the full design for the manuscript, recorded by this run from the committed rows
if full_rows is not None:
    full_numbers = {
        "StabFullTasks": (full_tasks, "{:d}"),
        "StabFullStudyTasks": (STUDY_TASKS, "{:d}"),
        "StabFullComplete": (int(full_tasks == STUDY_TASKS), "{:d}"),
        "StabFullSetsMin": (int(full_summary["sets"].min()), "{:d}"),
        "StabFullTrainSteps": (full_steps, "{:,d}"),
        "StabFullGPLosses": (len(gp_losses), "{:d}"),
        "StabFullGPLossThreshold": (GP_LOSS, "{:.0f}"),
        "StabFullGPLossMedian": (smoothing_loss.median(), "{:.2f}"),
        **summary_numbers(full_summary, prefix="StabFull"),
    }
    record_macros(full_numbers, source="06_stability", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# **What the full design shows.** With the study's training budget the advantage of the
# learned policies over a CEsc rule tuned for the same ecosystem is larger than in the
# profile's shorter run, and it stays positive on average at every strength. Smoothing
# usually costs little (the median loss of PPO+GP against PPO is a fraction of a unit), but
# on a few sets it costs a great deal: the table of large losses lists them. The GP is
# fitted on three lines of states through the populations PPO visits most; a perturbed
# ecosystem can send the smoothed policy to states far from those lines, where the GP
# extrapolates freely, fishes too hard and the episode collapses. That is where PPO+GP's
# larger spread comes from. We looked at the worst set (strength 4 %, set 61: PPO 54.6,
# PPO+GP -10.1, survival 5 %). There the fast hyperparameter search of `pdgc_core.rl.gpfit`
# (the grids' block-diagonal likelihood) stops about 28 nats below the optimum that
# scikit-learn's optimiser reaches from the same start; with scikit-learn's hyperparameters
# PPO+GP scores 26.2 (survival 54 %), better but still far below PPO. So the recipe's
# extrapolation off the grids is the main cause and the fast search adds to it; fitting the
# GP also on states the smoothed policy visits would address the first.

# %% [markdown]
# ## Feel the strength of a perturbation
#
# What does a strength of 12 % do to a manager who keeps the rule tuned for the textbook
# model? The slider sets the strength $\sigma$; each of ten perturbed Model 4 ecosystems
# multiplies every dynamic parameter $P$ by $1 + \sigma g_P$ with $g_P \sim N(0, 1)$ (the
# same draws $g_P$ at every strength, so the knob only scales them), and the CEsc rule tuned
# on the unperturbed model (a coarse 11 x 11 tuning) is scored on 100 episodes of each. The
# dashed line is its mean on the unperturbed model: the gap is what not knowing the model
# costs a rule that cannot adapt, the cost the sweep above compares with PPO's. (In the book
# and in headless runs: the histogram at 12 %.)

# %%
from pdgc_core import make_model, tune
from pdgc_core.publish.widgets import Knob, explore, perturbed_score

m4 = make_model("model4")
nominal_cesc = tune(m4, "cesc", grid=min(prof.grid or 11, 11), episodes=prof.tune_episodes, seed=seed)
strength = Knob("strength", "strength", 0.0, 0.3, 0.12, 0.01)
explore(perturbed_score(m4, nominal_cesc.policy(), 10, 100, seed), [strength], title="Model 4, CEsc")

# %% [markdown]
# ## Exercises
#
# 1. Which parameters matter most? Fit a linear regression of `diff_PPO` on the perturbed
#    parameter values (the `param_*` columns of `table`). Which sign do you expect for
#    $d_Z$, the death rate of the predator?
# 2. Repeat the analysis for CMort instead of CEsc (tune with `strategy="cmort"`). Does the
#    DRL advantage over CMort survive as well?
# 3. The perturbation keeps each factor $1 + g_P$ positive by redrawing. At which strength
#    does that redraw start to matter, and how would you change the design instead?

# %% [markdown] tags=["solution"]
# ### Solution 1: which parameters matter?
#
# With as many parameters (ten) as the profile has parameter sets, a joint regression is
# underdetermined at the small profiles; we report the least-squares fit when there are
# enough sets, and otherwise the slope of `diff_PPO` on each parameter alone.

# %% tags=["solution"]
import math

import numpy as np
import pandas as pd

names = [c for c in table.columns if c.startswith("param_")]
X = table[names].to_numpy()
y = table["diff_PPO"].to_numpy()
rel = X / X.mean(axis=0) - 1  # relative perturbation of each parameter
if len(table) > len(names) + 1:
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(len(y)), rel]), y, rcond=None)
    effects = dict(zip(names, coef[1:], strict=False))
    print("joint least-squares fit (reward difference per unit relative change):")
else:
    effects = {}
    for name, col in zip(names, rel.T, strict=False):
        spread = np.var(col)
        effects[name] = np.cov(col, y, bias=True)[0, 1] / spread if spread > 0 else 0.0
    print(f"only {len(table)} sets: one-parameter slopes (indicative at best):")
for name, value in sorted(effects.items(), key=lambda kv: -abs(kv[1])):
    print(f"  {name.removeprefix('param_'):5s} {value:+8.2f}")

# %% [markdown] tags=["solution"]
# A larger death rate $d_Z$ makes the predator more fragile. Near-extinctions of $Z$ are where
# the classical rules lose most (notebook 5), and a learned policy that watches $Z$ can ease
# off when $Z$ runs low, so we expect a **positive** coefficient for $d_Z$: the advantage of
# DRL grows as the predator becomes harder to keep alive. With few sets the signs are not
# reliable; the `paper` profile, or more sets, is needed before reading them.

# %% [markdown] tags=["solution"]
# ### Solution 2: against CMort
#
# The PPO rewards in `table` were measured on the episodes of seed `run_seed + 1`, where
# `run_seed`, recorded in each row, is fixed by the strength and the set's number alone
# (`pdgc_core.study.sweeps.stability.set_seeds`). We rebuild each perturbed model, tune CMort on it
# (on the tuning stream `run_seed`, as CEsc was) and score it on the same episodes, so the
# difference is paired as for CEsc. Tuning on the full grid takes a few seconds a set, so
# the first 4 sets of each strength are used (try more: the loop is the same).

# %% tags=["solution"]
from pdgc_core import CEsc, evaluate, make_model, tune

rows = []
for row in table[table["set"] < 4].itertuples(index=False):
    set_seed = int(row.run_seed)
    params = {n.removeprefix("param_"): getattr(row, n) for n in names}
    model = make_model("model4", **params)
    cmort = tune(
        model, "cmort", grid=prof.stability.grid, episodes=prof.tune_episodes, seed=set_seed
    ).policy()
    cesc = CEsc([row.cesc_E_X, row.cesc_E_Y], harvested=model.harvested)
    score = evaluate(model, {"CMort": cmort, "CEsc": cesc}, prof.eval_episodes, seed=set_seed + 1).summary
    # the same episodes as the row's: its CEsc scores again what it scored in the sweep
    # (to rounding: the rows may come from another processor)
    assert abs(score["mean_reward"].iloc[1] - row.CEsc) < 1e-6 * max(1.0, abs(row.CEsc)), row
    rows.append({"sigma_param": row.sigma_param, "diff_PPO_CMort": row.PPO - score["mean_reward"].iloc[0]})
versus = pd.DataFrame(rows).groupby("sigma_param")["diff_PPO_CMort"].agg(["mean", "std", "size"])
display(versus.round(2))

# %% [markdown] tags=["solution"]
# CMort is the stronger classical rule on Model 4 (notebook 5), so the DRL advantage over it
# is smaller than over CEsc; where the mean difference stays above zero across strengths the
# conclusion survives the comparison with the better baseline too.

# %% [markdown] tags=["solution"]
# ### Solution 3: when does the redraw matter?
#
# A factor $1 + g_P$ is at or below zero when $g_P \le -1$, with probability
# $\Phi(-1/\sigma_{\mathrm{param}})$.

# %% tags=["solution"]
for sigma in (0.04, 0.12, 0.20, 0.33, 0.5):
    p = 0.5 * math.erfc(1 / (sigma * math.sqrt(2)))
    per_set = 1 - (1 - p) ** 10
    print(f"sigma {sigma:4.2f}: P(factor <= 0) = {p:.1e} per parameter, {per_set:.1e} per set of ten")

# %% [markdown] tags=["solution"]
# Up to the study's largest strength, 20 %, a redraw happens about three times in ten million
# draws: it never matters. It starts to matter around $\sigma_{\mathrm{param}} \approx 1/3$,
# where a few sets in a thousand need one, and at 50 % the redrawn distribution is visibly
# truncated. A design without that flaw multiplies by a log-normal factor,
# $P \mapsto e^{g_P - \sigma^2/2} P$, positive by construction and with mean one.
