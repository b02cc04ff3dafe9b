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
# # 7. How far from optimal?
#
# **The question.** Notebooks 4 and 5 ranked the strategies against each other: the tuned
# constant rules (CMort, CEsc), PPO and its Gaussian-process smoothing. A ranking says
# which is better, not how good any of them is. Here we compute the best any policy can
# do on the task the evaluator scores, and measure every strategy as a fraction of it.
#
# **The task, exactly.** An episode is at most $T = 200$ years. In year $t$ (0-based) the
# manager sees the populations $s_t$, harvests, and is paid the catch; then the species
# grow with noise; if any species is at or below 0.05 the episode ends with an extra
# $-100/(t+1)$. Nothing is discounted. So the optimum is a **finite-horizon** problem, and
# the best decision may depend on $t$ as well as on $s_t$: the penalty shrinks with $t$,
# and in Model 4 the growth rate $r_X(t)$ drifts down.
#
# **The Bellman recursion.** Write $u \le s$ for the levels left after harvest (the
# *post-decision state*; the catch is $\sum (s - u)$ over the harvested species). With
# $V_T = 0$ and going backwards in $t$,
# $$ W_t(u) = p_t(u)\,\Big(-\frac{100}{t+1}\Big) + \mathbb E\big[ V_{t+1}(S') ;\ S' \text{ survives} \big],
#    \qquad S' = g_t(u, \xi), $$
# $$ V_t(s) = \max_{u \le s} \Big[ \textstyle\sum (s - u) + W_t(u) \Big]. $$
# $g_t$ is one year of growth with the shocks $\xi$ (the same function the simulator
# steps, with the parameters of year $t$), $p_t(u)$ the probability of a near-extinction.
#
# **How it is computed** (`pdgc_core.optimal`):
#
# * Each species' update is linear in its own Gaussian shock, so $p_t(u)$ is exact (normal
#   tail probabilities). Model 1 takes the expectation over the surviving shocks with 24
#   Gauss-Hermite nodes (doubling them moves $V_0$ by 0.0004 %). Models 2-4 take it exactly:
#   the value between grid points is linear in each species, each shock moves one species,
#   so the expectation is a product of one-dimensional Gaussian integrals of piecewise
#   linear functions, each a sum of normal CDFs and densities (shocks beyond 4 standard
#   deviations left out). A node rule converges to the same numbers only slowly here: the
#   interpolated value has a kink at every grid point and the threshold cuts it off. On
#   Model 3, 3 nodes a shock are 0.24 % off the exact value; doubling 16 nodes to 32 still
#   moves $V_0$ by 0.04-0.09 %, and 32 nodes take 2.8 times as long as the exact sum.
# * $s$ and $u$ live on the same grid, so the maximum over $u \le s$ is a running maximum
#   of $W_t(u) - \sum u$: along X in Models 1 and 2, a 2-D prefix maximum over (X, Y) in
#   Models 3 and 4. No inner optimiser, no local optima.
# * Between grid points values are interpolated linearly. The grids are finer near the
#   0.05 threshold and over the states that managed episodes visit; the predator's axis is
#   spaced in proportion to its level, because the noise is multiplicative.
# * The policy is greedy in $W_t$: at $(s, t)$ it picks the best grid level below $s$ (or no
#   harvest) and returns $M = 1 - u/s$. It is a time-aware `Policy`: the simulator calls it
#   as `policy(pop, t)`.
#
# Two numbers check a solve: the DP's own value $V_0$ at the start states, and the mean
# reward of its policy on simulated episodes. The grid converges when refining it no
# longer moves them; exercise 1 below refines the grid of Model 1 and watches both.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import contextlib
import time

import numpy as np
import pandas as pd
from IPython.display import display

from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import simulate
from pdgc_core.optimal import OptimalPolicy
from pdgc_core.optimal.solve import quadrature_text
from pdgc_core.optimal.validate import start_value
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.strategies.evaluate import EVALUATION_COLUMNS, evaluate
from pdgc_core.study.classical import classical_policies, tuned_policies
from pdgc_core.study.course import course_strategies
from pdgc_core.study.optimum import gap_table, profile_grid, shape_vs_time, shape_vs_z, solve_cached
from pdgc_core.study.profiles import get_profile
from pdgc_core.utils.paths import runs_dir as runs_folder

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
runs = runs_folder(runs_dir)
n_eval = prof.optimal.episodes
print(
    f"profile {prof.name}: Model 1 grid {prof.optimal.grid1 or 'default'}, Models 2-4 grid "
    f"{prof.optimal.grid3 or 'default'}, {n_eval} evaluation episodes per strategy"
)

# %% [markdown]
# ## Model 1 by hand: backward induction in a few lines
#
# Before calling the solver we write the recursion out for Model 1 with plain numpy. One
# species, so the post-harvest level $u$ and the stock $s$ share one axis $u_1 < \dots < u_n$.
# Three facts make each backward step a handful of array operations:
#
# * From $u$ the next stock is $S' = \max(d(u) + \sigma u\, \xi, 0)$ with the deterministic
#   part $d(u) = u + r u (1 - u/K) - \beta H u^2/(c^2 + u^2)$ and $\xi \sim N(0, 1)$. It does
#   not depend on $t$, so the outcomes can be laid out once, before the loop.
# * The chance of a near-extinction is a normal tail, $p(u) = \Phi\big((0.05 - d(u)) / (\sigma u)\big)$,
#   and the mean of $V_{t+1}$ over the surviving shocks is a weighted sum over Gauss-Hermite
#   nodes $\xi_q$ with weights $w_q$, keeping the nodes whose $S'$ lies above 0.05 and
#   reading $V_{t+1}$ between grid points by linear interpolation:
#   $$ W_t(u) = -\frac{100}{t+1}\, p(u) + \big(1 - p(u)\big) \frac{\sum_{q:\,S'_q > 0.05} w_q V_{t+1}(S'_q)}{\sum_{q:\,S'_q > 0.05} w_q}. $$
# * Because $s$ and $u$ lie on the same grid, $\max_{u_j \le u_i} \big[u_i - u_j + W_t(u_j)\big]$
#   is $u_i$ plus a running maximum of $W_t - u$: `np.maximum.accumulate`.
#
# On a small grid of 41 levels this runs in a blink.

# %%
from scipy.stats import norm

from pdgc_core.optimal.solve import gauss_hermite, make_grids, solve

m1 = make_model("model1")
r, K, beta, c, sigma = (m1.params[k] for k in ("r", "K", "beta", "c", "sigma"))
u = make_grids(m1, (41,))[0]  # 41 levels of X on the solver's axis (denser near 0.05)
xi, wq = gauss_hermite(24)  # E f(xi) ~ sum_q wq f(xi_q) for xi ~ N(0, 1)
det = u + r * u * (1 - u / K) - beta * u**2 / (c**2 + u**2)  # next year's X without noise
sd = sigma * u  # the noise is multiplicative: no spread at u = 0
p_die = np.where(sd > 0, norm.cdf((m1.threshold - det) / np.maximum(sd, 1e-300)), det <= m1.threshold)
x_next = np.maximum(det[:, None] + sd[:, None] * xi, 0.0)  # one row of outcomes per level u
keep = wq * (x_next > m1.threshold)  # the surviving nodes keep their weight, the others 0
mass = keep.sum(axis=1)
v = np.zeros_like(u)  # V_T = 0: nothing is paid after the last step
for t in reversed(range(m1.max_steps)):
    alive = np.divide(
        (keep * np.interp(x_next, u, v)).sum(axis=1), mass, out=np.zeros_like(u), where=mass > 0
    )
    w = p_die * (-m1.penalty / (t + 1)) + (1 - p_die) * alive  # W_t(u)
    v = u + np.maximum.accumulate(w - u)  # V_t(s) = max over u <= s of (s - u) + W_t(u)
print(f"by hand: V_0 at X = 0.7 is {np.interp(0.7, u, v):.4f}")

# %% [markdown]
# `solve` runs the same recursion with numba kernels on two threads (and the three-species
# models with an exact Gaussian expectation over three shocks); it stores $W_t$ of every
# step, which is what the greedy policy reads. On the same grid and nodes it must give the
# same values:

# %%
small = solve(m1, (len(u),), len(xi))
assert np.allclose(small.v0, v, rtol=1e-10, atol=1e-10), "solve and the loop disagree on V_0"
assert np.allclose(small.w[0], w, rtol=1e-5, atol=1e-5)  # the stored W_t are float32
print(f"solve agrees: largest difference in V_0 {np.abs(small.v0 - v).max():.1e} (grid of {len(u)} levels)")

# %% [markdown]
# ## Solving the four models
#
# Each solve runs 200 backward steps; the policy is cached under the runs folder, so a
# second run of this notebook loads it.

# %%
optimal, dp_value = {}, {}
for key in ("model1", "model2", "model3", "model4"):
    grid, nodes = profile_grid(prof, key)
    t0 = time.perf_counter()
    optimal[key] = solve_cached(key, grid, nodes, runs)
    sol = optimal[key].solution
    dp_value[key] = start_value(sol, n_eval, seed)
    print(
        f"{make_model(key).name}: grid {'x'.join(map(str, sol.grid_shape))}, {quadrature_text(sol.nodes)}, "
        f"{sol.nbytes / 1e6:.0f} MB, ready in {time.perf_counter() - t0:.1f} s "
        f"(solve {sol.seconds:.1f} s); DP value {dp_value[key]:.3f}"
    )

# %% [markdown]
# ## Every strategy against the optimum
#
# All strategies play the same episodes (common random numbers) and are scored honestly:
# harvest plus penalties. "Fraction of optimum" divides by the optimal policy's simulated
# mean on those episodes. PPO and PPO+GP are each model's median training seed, the agent
# notebook 5 shows. "PPO (time-aware)" is PPO trained with the step $t/200$ added to what
# it sees (`ppo-t:pretrained`). "best agent" is the best learned agent shipped for the model
# (`agent:pretrained`, trained to convergence; notebook 8), alone and with its end-game rule.

# %%
tuned = tuned_policies(prof, seed, figs)
strategies = course_strategies(prof, tuned, runs_dir, models=list(optimal))  # as in notebook 5
evaluations = {}
for key in optimal:
    policies = {OptimalPolicy.label: optimal[key], **strategies.policies[key]}
    if key not in strategies.missing:
        from pdgc_core.rl import load_pretrained

        policies["PPO (time-aware)"] = load_pretrained(key, "ppo-t")
        from pdgc_core.study.shipped_agents import load_shipped_agent

        with contextlib.suppress(FileNotFoundError):  # the best learned agent, where one is shipped
            policies["best agent"] = load_shipped_agent(key)
            policies["best agent + end game"] = load_shipped_agent(key, end_game=True)
    evaluations[key] = evaluate(key, policies, n_eval, seed)
for key, why in strategies.missing.items():
    print(f"{key}: without the learned strategies ({why})")
shown_seed = strategies.shown_seed
print("PPO and PPO+GP: the agent of the median training seed, as in notebook 5:", shown_seed)
order = [
    OptimalPolicy.label,
    "CEsc",
    "CMort",
    "PPO",
    "PPO+GP",
    "PPO (time-aware)",
    "best agent",
    "best agent + end game",
]
table = gap_table(evaluations, dp_value)
table["_o"] = table["policy"].map(order.index)
table = table.sort_values(["model", "_o"]).drop(columns="_o").reset_index(drop=True)
plotting.save_table(
    table[["Model", *EVALUATION_COLUMNS, "fraction_of_optimum", "dp_value"]],
    "table_optimal_gap",
    figs,
    caption=f"Honest mean reward on {n_eval} common episodes (95 \\% bootstrap intervals), harvest, "
    "penalty, episode length, survival, "
    "and the mean as a fraction of the optimal (DP) policy's; dp_value is the DP's own expectation.",
)
display(table.round(3))

# %%
fig = plotting.plot_gap(table, order)
plotting.save_figure(fig, "fig_optimal_gap", figs)

# %% tags=["paper"]
# numbers for the manuscript: the optimum's simulated mean, its DP value and survival, and
# every strategy's mean as a percentage of the optimum
word = {"Model 1": "Mone", "Model 2": "Mtwo", "Model 3": "Mthree", "Model 4": "Mfour"}
label = {"CEsc": "CEsc", "CMort": "CMort", "PPO": "PPO", "PPO+GP": "PPOGP", "PPO (time-aware)": "PPOtime"}
label |= {"best agent": "Bestagent", "best agent + end game": "Bestagentend"}
gap_numbers = {"OptimalEpisodes": (n_eval, "{:d}")}
for row in table.itertuples():
    if row.policy == OptimalPolicy.label:
        gap_numbers[word[row.Model] + "Optreward"] = (row.mean_reward, "{:.2f}")
        gap_numbers[word[row.Model] + "Optdp"] = (row.dp_value, "{:.2f}")
        gap_numbers[word[row.Model] + "Optsurvival"] = (100 * row.survival, "{:.0f}")
    else:
        gap_numbers[word[row.Model] + label[row.policy] + "frac"] = (100 * row.fraction_of_optimum, "{:.1f}")
record_macros(gap_numbers, source="07_optimal", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# **Reading the table.** The optimal row carries two numbers: the simulated mean of its
# policy and the DP's value. They differ by the sampling error of the simulation plus the
# discretisation error of the grid (linear interpolation of a curved value function loses
# a little at every one of the 200 steps, so the DP value sits slightly below the truth on
# coarse grids). At the default grids the two agree within the simulation's 95 % interval
# on Model 1. On Models 3 and 4 the DP value is 0.4 % and 0.7 % below the simulated mean,
# a little more than the interval: that is the grid's share, now that the expectation is
# exact. It sits in the predator's axis: on Model 3, 81 instead of 61 points for Z raise
# the DP value by 0.22 % (the simulated mean by 0.07 %), 51 instead of 41 for X and Y move
# neither by more than 0.01 %; on Model 4, 81 points raise it by 0.26 % (simulated +0.07 %).
# On Model 2 the DP value is 0.8 % above the simulated mean, and 81 points for Z bring it
# to 0.5 % above (simulated unchanged); the simulated mean is what the policy achieves.
#
# ## How much of the gap does seeing the clock close?
#
# The gap closed by the time-aware agent is
# $(\mu_{\text{PPO-t}} - \mu_{\text{PPO}}) / (\mu_{\text{opt}} - \mu_{\text{PPO}})$.

# %%
if "PPO (time-aware)" in set(table["policy"]):
    wide = table.pivot(index="Model", columns="policy", values="mean_reward")
    closed = (wide["PPO (time-aware)"] - wide["PPO"]) / (wide[OptimalPolicy.label] - wide["PPO"])
    display(closed.rename("gap closed").round(2).to_frame())

# %% [markdown]
# **What we measured.** Seeing the clock is not enough by itself. At the default training
# budget (1.2 M steps, one seed) the shipped time-aware agent gains nothing on Model 1 and
# falls *behind* plain PPO on Models 2-4 (a negative "gap closed"): it learns to fish harder
# as the penalty shrinks, but too early and too hard, and many of its episodes collapse
# well before step 200. The optimum shows what the clock is worth when it is used well; a
# learner needs more than the extra input to find that.

# %% [markdown]
# ## The shape of the optimal policy
#
# **Against time.** From a well-stocked state, the optimal policy fishes down to an
# *escapement* level, as CEsc does, but the level moves with $t$.

# %%
rich = {"model1": (1.0,), "model3": (0.9, 0.9, 0.3), "model4": (0.9, 0.9, 0.3)}
shapes_t = {make_model(k).name: shape_vs_time(optimal[k], s) for k, s in rich.items()}
cesc = {make_model(k).name: tuned[k]["cesc"] for k in rich}
fig = plotting.plot_shape_vs_time(shapes_t, cesc)
plotting.save_figure(fig, "fig_optimal_escapement_vs_time", figs)

# %% [markdown]
# **Against the predator.** In Models 3 and 4 the best escapement of each prey depends on
# how many predators there are; CEsc holds it fixed.

# %%
z = np.linspace(0.06, 1.0, 60)
xy = (0.9, 0.9)
shapes_z = {make_model(k).name: shape_vs_z(optimal[k], xy, z, (0, 100, 190)) for k in ("model3", "model4")}
fig = plotting.plot_shape_vs_z(shapes_z, cesc, xy)
plotting.save_figure(fig, "fig_model34_optimal_escapement_vs_z", figs)

# %% [markdown]
# **Where the optimum depends on time, and why.**
#
# * *The last years.* The stock left at the horizon is worth nothing to this task, and a
#   collapse in the last step costs only $100/200 = 0.5$. In the final step the optimal
#   policy fishes down to the lowest level from which the stock still stays above 0.05
#   after one more year of growth: a last large catch with no penalty. The cell below
#   measures how much of each model's gap is that final catch. No constant rule can do
#   this, and a policy that cannot see $t$ cannot know when to.
# * *The penalty's decline.* Early on a collapse costs up to 100, far more than a year's
#   catch; later it costs little. The optimal Model 1 escapement starts above CEsc's and
#   drifts down through the episode: the policy buys safety while it is expensive to lose
#   the stock and takes more risk when it is cheap.
# * *Model 4's drift.* As $r_X(t)$ falls from 1 to 1/2, X regrows more slowly, and the
#   optimal escapement of X falls with it (in Model 3, the same equations with a constant
#   $r_X$, the escapements stay flat until the end game).
# * *The predator.* Against $Z$, the optimal escapement of both prey falls steeply: when
#   predators are many, fish that are left behind are largely eaten, so the policy catches
#   them first; when predators are few it leaves more. CEsc holds one level for all $Z$.
#
# The steps in the curves are the grid: the policy picks post-harvest levels among grid
# points.

# %%
last = {}
for key in optimal:
    names = [OptimalPolicy.label, "CEsc"]
    pols = {
        n: p for n, p in zip(names, (optimal[key], classical_policies(key, tuned[key])["CEsc"]), strict=True)
    }
    for name, pol in pols.items():
        tr = simulate(key, pol, n_eval, seed, trajectories=True).trajectories
        last[(make_model(key).name, name)] = tr.loc[tr["t"] == tr["t"].max(), "harvest"].sum() / n_eval
final = pd.Series(last).unstack()
final["optimal minus CEsc, all steps"] = table.pivot(
    index="Model", columns="policy", values="mean_reward"
).pipe(lambda w: w[OptimalPolicy.label] - w["CEsc"])
display(
    final.rename(
        columns=lambda c: f"final-step catch, {c}" if c in (OptimalPolicy.label, "CEsc") else c
    ).round(3)
)

# %% tags=["paper"]
record_macros(
    {word[m] + "Optfinalcatch": (v, "{:.2f}") for m, v in final[OptimalPolicy.label].items()},
    source="07_optimal",
    figures_dir=figs,
    profile=prof.name,
    seed=seed,
)

# %% [markdown]
# ## Can you beat the optimum?
#
# The DP policy is optimal among *all* policies that see the stocks and the year, so no
# setting of a classical rule can beat its value; but how close can you get by hand? The
# sliders set the two escapements (then the two mortalities) of Model 3, starting at the
# tuned values; every move scores the rule on 1000 common episodes beside the DP's value
# $V_0$ (dashed). Try to close the gap, and note which knob matters more. (In the book and
# in headless runs: the histograms at the tuned values.)

# %%
from pdgc_core.publish.widgets import LABELS, explore, policy_knobs, policy_score

m3 = make_model("model3")
for strategy in ("cesc", "cmort"):
    knobs = policy_knobs(m3, strategy, tuned["model3"][strategy])
    score = policy_score(m3, strategy, 1000, seed, optimum=dp_value["model3"])
    explore(score, knobs, title=f"Model 3, {LABELS[strategy]} against the optimum")

# %% [markdown]
# ## Exercises
#
# 1. Check the DP value against simulation yourself on Model 1: solve on a 201-point grid
#    and a 801-point grid and compare $V_0$ with the simulated mean of each policy.
# 2. The terminal sell-off: from how many steps before the end does the optimal Model 1
#    escapement start to fall? Explain the number from the penalty and the catch.
# 3. Take the penalty away: build Model 1 with `penalty=0`. What does the optimal policy do
#    in the last step now, and how much is the optimum worth without the penalty?

# %% [markdown] tags=["solution"]
# ### Solution 1: the DP value against simulation
#
# We solve Model 1 on a coarse and a fine grid and simulate each policy on the common
# evaluation episodes. The two values agree within the sampling error, and refining the
# grid moves $V_0$ by less than the interval's width.

# %% tags=["solution"]
for n in (201, 801):
    sol = solve("model1", (n,))
    sim = simulate("model1", OptimalPolicy(sol), n_eval, seed).episodes["reward"]
    half = 1.96 * sim.std(ddof=1) / np.sqrt(len(sim)) if len(sim) > 1 else np.nan
    print(f"{n} points: V_0 = {start_value(sol, n_eval, seed):.3f}, simulated {sim.mean():.3f} +- {half:.3f}")

# %% [markdown] tags=["solution"]
# ### Solution 2: the terminal sell-off
#
# The escapement drifts down slowly as the penalty $-100/(t+1)$ shrinks, then drops in the
# last steps: fish left in the water then regrow for too few years to pay for themselves,
# and in the very last step only the level that survives one more year of growth is kept.

# %% tags=["solution"]
m1 = shapes_t["Model 1"]
plateau = m1["E_X"].iloc[50:150].median()
first_drop = int(m1.loc[(m1["E_X"] < 0.95 * plateau) & (m1["t"] > 100), "t"].min())
print(f"plateau escapement {plateau:.3f}; falls below 95 % of it from step {first_drop} on")

# %% [markdown] tags=["solution"]
# ### Solution 3: no penalty
#
# Without a penalty nothing stops the final sell-off short of the threshold: the last step
# catches everything ($M = 1$), and the optimum is worth more, since the policy no longer
# pays for safety earlier either.

# %% tags=["solution"]
free = OptimalPolicy(solve(make_model("model1", penalty=0.0), (prof.optimal.grid1 or 801,)))
print(f"V_0 without penalty: {start_value(free.solution, n_eval, seed):.3f} (with: {dp_value['model1']:.3f})")
print("last-step mortality from X = 1:", free(np.array([[1.0]]), 199)[0, 0].round(3))
print("last-step mortality with the penalty:", optimal["model1"](np.array([[1.0]]), 199)[0, 0].round(3))
