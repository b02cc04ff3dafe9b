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
# # 2. The four fishery models
#
# **The question.** What do the systems we want to manage look like, and what makes them
# hard? The study uses four models of growing complexity: one species with a tipping point,
# then a three-species food web with one or two fisheries, and finally the same web with a
# slowly worsening environment.
#
# All four are *stochastic first-order difference equations*: one time step is one year, and
# each year has two parts, first the harvest and then natural growth and interaction,
# $$ X_{t+1} = \tilde X_t + f_X(\tilde N_t) + \text{noise}, \qquad \tilde X_t = (1 - M_X) X_t , $$
# where $N_t = (X_t, Y_t, Z_t)$ is the vector of populations (in natural units, where the
# unfished populations sit between about 0.5 and 1) and $M_X$ is the fishing mortality
# chosen by the manager. We assume that the manager sees the true state and that the chosen
# mortality is applied exactly.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import numpy as np
from IPython.display import display

from pdgc_core import make_model, model1_fixed_points
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.study.model_tables import model_table, unharvested_trajectories
from pdgc_core.study.profiles import get_profile

prof = get_profile(profile)
figs = notebook_figures(figures_dir)

# %% [markdown]
# ## Table 1: the models
#
# **Model 1** (one species, one fishery) is May's (1977) prey model under a predator of
# fixed size $H$:
# $$ f_X(X) = r X \left(1 - \frac{X}{K}\right) - \frac{\beta H X^2}{c^2 + X^2}. $$
#
# **Models 2-4** share a three-species web: $X$ and $Y$ compete with each other and are both
# eaten by the predator $Z$, which prefers $Y$ by a factor $D$:
# $$
# \begin{aligned}
# f_X &= r_X X\left(1 - \frac{X}{K_X}\right) - \frac{\beta Z X^2}{c^2 + X^2} - c_{XY} X Y,\\
# f_Y &= r_Y Y\left(1 - \frac{Y}{K_Y}\right) - \frac{D \beta Z Y^2}{c^2 + Y^2} - c_{XY} X Y,\\
# f_Z &= \big(b (X + D Y) - d_Z\big) Z .
# \end{aligned}
# $$
# Model 2 fishes $X$ only; Model 3 fishes $X$ and $Y$; Model 4 is Model 3 with the growth
# rate of $X$ declining over the first hundred years, $r_X(t) = \max(1 - t/200,\ 1/2)$, a toy
# picture of a climate-driven decline.
#
# *Noise.* The runs behind the published numbers used noise proportional to each population,
# $\sigma N \xi$ with $\sigma = 0.1$ ($0.05$ for Model 1), while the paper's text describes
# additive noise of variance 0.05. pdgc follows the runs by default;
# `make_model(..., noise="additive")` gives the text's form.

# %%
table = model_table()
plotting.save_table(table, "table_models", figs, caption="The four fishery models of the study.")
display(table)

# %% [markdown]
# ## Model 1 has a tipping point
#
# Without noise and without fishing, the fixed points of Model 1 are the stocks where growth
# and predation balance, $f_X(X^*) = 0$. Besides $X^* = 0$ they solve the cubic
# $r(1 - X/K)(c^2 + X^2) = \beta H X$. A fixed point of the yearly map is stable when
# $|1 + f_X'(X^*)| < 1$. We follow them as the predation pressure $\beta H$ grows.

# %%
fixed = model1_fixed_points(np.linspace(0.0, 0.4, prof.fixed_point_points))
fig = plotting.plot_fixed_points(fixed, mark=make_model("model1").params["beta"])
plotting.save_figure(fig, "fig_model1_fixed_points_vs_predation", figs)

# %% [markdown]
# **What the figure shows.** For small $\beta H$ there is one healthy state near the
# carrying capacity. Over a middle range a second, low stable state appears, separated from
# the healthy one by an unstable fixed point (dotted): the stock has two possible futures,
# and which one it reaches depends on where it starts. Past a threshold the healthy state
# collides with the unstable one and disappears (a saddle-node bifurcation), and the stock
# collapses to the low state. Lowering $\beta H$ again does not bring it back at once
# (hysteresis). The study's value $\beta H = 0.25$ (red dashed line) sits inside the range
# with two stable states, close to the edge: noise or over-fishing can push the stock past
# the unstable point, and it then falls towards the low state.

# %%
stable = fixed[fixed["stable"]]
print("beta*H values with two stable states:", end=" ")
counts = stable.groupby("beta_h").size()
two = counts[counts == 2].index
print(f"{two.min():.3f} to {two.max():.3f}" if len(two) else "none on this grid")

# %% tags=["paper"]
# numbers for the manuscript (paper/generated/results.tex)
if len(two):
    record_macros(
        {"TwoStableLow": (two.min(), "{:.3f}"), "TwoStableHigh": (two.max(), "{:.3f}")},
        source="02_models",
        figures_dir=figs,
        profile=prof.name,
        seed=seed,
    )

# %% [markdown]
# ## The models left alone
#
# Finally, each model without any fishing, for a few episodes (same seeds across models).
# The dotted line is the near-extinction threshold 0.05: an episode that reaches it ends.

# %%
trajectories = unharvested_trajectories(n_episodes=3, seed=seed, steps=prof.trajectory_steps)
fig = plotting.plot_unharvested(trajectories)
plotting.save_figure(fig, "fig_unharvested_trajectories", figs)

# %% [markdown]
# **What the figure shows.** Model 1 fluctuates around its healthy state near 0.6. In the
# three-species models predator and prey cycle: $Z$ booms when $X$ and $Y$ are plentiful,
# and the prey dip while $Z$ is high. In Model 4, $X$ declines as its growth rate falls, and
# $Y$, freed from part of the competition, rises. In these unfished episodes no species
# reaches the threshold: the near-extinctions later in the study come with the harvest.
#
# ## Exercises
#
# 1. Raise `beta` in Model 1 (`make_model("model1", beta=0.27)`) and simulate it unfished.
#    How often does the stock collapse within 200 years?
# 2. From the fixed-point table, find the value of $\beta H$ at which the healthy state
#    disappears. How far is the study's 0.25 from it?
# 3. Set `D=1` in Model 3, so that the predator has no preference. What changes in the
#    unfished trajectories of $X$ and $Y$?

# %% [markdown] tags=["solution"]
# ### Solution 1: more predation
#
# With $\beta H = 0.27$ the healthy state is very close to disappearing. We simulate the
# unfished stock (mortality zero) and count the episodes that reach a near-extinction
# within 200 years.

# %% tags=["solution"]
from pdgc_core import CMort, simulate

n_runs = max(prof.eval_episodes, 20)
for beta in (0.25, 0.27):
    unfished = simulate(make_model("model1", beta=beta), CMort([0.0]), n_runs, seed).episodes
    print(
        f"beta*H = {beta}: {1 - unfished['survived'].mean():.0%} of {n_runs} unfished episodes collapse, "
        f"mean length {unfished['length'].mean():.0f} years"
    )

# %% [markdown] tags=["solution"]
# At the study's value almost no unfished episode collapses; at 0.27 the noise regularly
# carries the stock past the unstable point and a large share of episodes end early. A
# small change in one parameter turns a safe stock into a fragile one: this is what a
# tipping point means in practice.

# %% [markdown] tags=["solution"]
# ### Solution 2: where the healthy state disappears

# %% tags=["solution"]
healthy = stable[stable["X"] > 0.2].groupby("beta_h")["X"].max()
edge = healthy.index.max()
print(f"the healthy stable state exists up to beta*H = {edge:.3f} on this grid")
print(f"the study's 0.25 is {edge - 0.25:.3f} below it ({(edge - 0.25) / 0.25:.0%} of its value)")

# %% [markdown] tags=["solution"]
# The healthy branch ends at the saddle-node bifurcation, a little above 0.26 (the smoke
# profile's coarse grid of $\beta H$ values rounds it). The study sits only a few per cent of
# the parameter below the edge, which is why over-fishing or noise can tip Model 1.

# %% [markdown] tags=["solution"]
# ### Solution 3: a predator without preference

# %% tags=["solution"]
steps = prof.trajectory_steps
for d in (1.1, 1.0):
    m3 = make_model("model3", D=d, max_steps=steps)
    traj = simulate(m3, CMort([0.0, 0.0]), 3, seed, trajectories=True).trajectories
    late = traj[traj["t"] >= steps // 2]
    print(
        f"D = {d}: mean X {late['X'].mean():.3f}  mean Y {late['Y'].mean():.3f}  mean Z {late['Z'].mean():.3f}"
    )

# %% [markdown] tags=["solution"]
# With $D = 1.1$ the predator eats relatively more $Y$, so $Y$ settles lower than $X$. With
# $D = 1$ the two prey have the same equations (same growth, same competition, same
# predation), so apart from the noise they follow the same path and their long-run means
# agree; the predator also gains a little less food, since $b(X + DY)$ is smaller.
