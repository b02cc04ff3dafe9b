# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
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
# draw far fewer (see below), so read the spread as indicative. `pdgc_core.stability`
# runs the full design when given the time (and `n_jobs` spreads it over processes).

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
from IPython.display import display

from pdgc_core import plotting
from pdgc_core.paths import output_dir
from pdgc_core.profiles import get_profile
from pdgc_core.rl.orchestrate import rl_status
from pdgc_core.stability import stability_analysis, summarise

prof = get_profile(profile)
figs = output_dir(figures_dir)
missing = rl_status()
print(
    f"profile {prof.name}: strengths {prof.stab_sigmas}, {prof.stab_sets} set(s) each, "
    f"PPO {prof.stab_train_steps:,} steps per set, "
    f"GP grids {prof.stab_gp_axis} x {prof.stab_gp_window} x {prof.stab_gp_window}"
)
if missing:
    print(f"The stability analysis needs PPO: {missing}.")

# %% [markdown]
# ## Running the perturbed studies
#
# Each row of the table below is one perturbed Model 4: the mean reward of the tuned CEsc
# rule, of PPO and of PPO+GP on the same evaluation episodes, and the two differences.

# %%
if not missing:
    table = stability_analysis(
        "model4",
        sigmas=prof.stab_sigmas,
        n_sets=prof.stab_sets,
        seed=seed,
        train_steps=prof.stab_train_steps,
        eval_episodes=prof.eval_episodes,
        tune_grid=prof.stab_grid,
        gp_axis=prof.stab_gp_axis,
        gp_window=prof.stab_gp_window,
    )
    summary = summarise(table)
    plotting.save_table(
        summary,
        "table_stability",
        figs,
        caption="Mean and standard deviation over perturbed parameter sets of the reward "
        "difference DRL - CEsc on Model 4.",
    )
    display(table[["sigma_param", "set", "CEsc", "PPO", "PPO+GP", "diff_PPO", "diff_PPO+GP"]].round(2))

# %% [markdown]
# ## The advantage against the perturbation strength
#
# Markers are the mean difference over parameter sets, bars one standard deviation; the
# dotted line is no advantage at all.

# %%
if not missing:
    fig = plotting.plot_stability(summary)
    plotting.save_figure(fig, "fig_model4_stability", figs)
    display(summary.round(2))

# %% [markdown]
# **What the figure shows.** A marker above the dotted line means that, on average over
# the perturbed ecosystems, the learned policy harvested more (net of penalties) than the
# best constant escapement tuned *for that same ecosystem*. The bars grow with the
# strength: stronger perturbations make some ecosystems easy (every strategy survives) and
# others harsh (every strategy collapses), and the gap varies with them. With few sets per
# strength and a training budget far below the study's, a single poor training run can
# pull a marker down; the `paper` profile uses more sets and longer training, and
# `pdgc_core.stability.stability_analysis` runs the study's full design.
#
# ## Exercises
#
# 1. Which parameters matter most? Fit a linear regression of `diff_PPO` on the perturbed
#    parameter values (the `param_*` columns of `table`). Which sign do you expect for
#    $d_Z$, the death rate of the predator?
# 2. Repeat the analysis for CMort instead of CEsc (tune with `strategy="cmort"`). Does the
#    DRL advantage over CMort survive as well?
# 3. The perturbation keeps each factor $1 + g_P$ positive by redrawing. At which strength
#    does that redraw start to matter, and how would you change the design instead?
