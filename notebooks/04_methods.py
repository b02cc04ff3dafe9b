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
# # 4. Methods: episodes, rewards and the tuning of the classical rules
#
# **The question.** To compare a learned policy with CMort and CEsc fairly, the classical
# rules must be as good as their family allows. How are they tuned, and how sure can we be
# of the optimum?
#
# ## Episodes and reward
#
# Every strategy is judged on *episodes*: a run of at most 200 years from the start state.
# Each year the harvest is taken first ($X \mapsto (1 - M_X) X$, likewise $Y$), then the
# populations grow and interact. If any species falls to $0.05$ or below (a
# *near-extinction*, a 90-95 % drop from its natural level) the episode ends and a penalty
# is added. The reward of an episode is
# $$ R = \sum_{t=0}^{T-1} \big(M_X X_t + M_Y Y_t\big) \; - \; \frac{100}{T} \cdot \mathbf 1[\text{near-extinction at year } T], $$
# the total catch (biomass stands in for profit: no cost of effort, a fixed price) and a
# penalty that is large when the collapse comes early.
#
# ## Tuning by grid search
#
# CMort has one mortality per fishery, CEsc one escapement per fishery. Following the study,
# each is tuned on a grid: for one fishery 101 values (mortality on $[0, 0.5]$, escapement on
# $[0, 1]$); for two fisheries a $51 \times 51$ grid over the same ranges. Every grid point
# is scored by its mean reward over many episodes, and every grid point sees the *same*
# episodes (the same random numbers), so that differences between points are not noise of
# the sampling. pdgc scores all grid points in one batched simulation.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
from IPython.display import display

from pdgc_core import near_optimal
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import macro_name, record_macros
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.study.classical import TUNED_FILE, save_tuned, tune_all, tuned_summary
from pdgc_core.study.profiles import get_profile

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
print(f"profile {prof.name}: {prof.grid_label()}, {prof.tune_episodes} episodes per grid point")

# %%
results = tune_all(prof, seed)
for key, by_strategy in results.items():
    for strategy, res in by_strategy.items():
        print(
            f"{key} {strategy:5s}: {len(res.table):5d} grid points in {res.seconds:5.1f} s, best {res.best}"
        )

# %% [markdown]
# ## The tuning landscape of every model
#
# Top row CMort, bottom row CEsc. For one fishery (Models 1 and 2) the curve is the mean
# reward against the parameter, with a band of one standard deviation of the episode
# rewards; for two fisheries (Models 3 and 4) a heatmap of the mean reward. The optimum is
# marked in red; the heatmaps' colour scale starts at zero (early collapses give rewards
# down to about -100).

# %%
fig = plotting.plot_tuning_grid(results)
plotting.save_figure(fig, "fig_tuning_cmort_cesc_all_models", figs)

# %% [markdown]
# **What the figure shows.** On Model 1 the CEsc curve has a clear peak, while the CMort
# reward falls as soon as the rate is more than almost nothing: a constant rate cannot back
# off in bad years, and the collapses it causes cost more than the extra catch. With two fisheries the CMort optimum sits inside the grid, and the
# reward falls steeply once either mortality is too high (collapses). For CEsc on Models 3
# and 4 the high-reward region is not a point but a curved band.
#
# ## Model 4: a ridge of near-optimal escapements
#
# The study found that tuning CEsc on Model 4 several times gave different optima, all on a
# "ridge" of practically equivalent policies. We mark the ridge as the grid points whose
# mean reward is within one standard error of the best (the standard error of the best
# point's mean over the episodes), and draw the ridge's main direction as a dotted line.

# %%
m4 = results["model4"]["cesc"]
ridge = near_optimal(m4, n_se=1)
fig = plotting.plot_tuning_heatmap(
    m4, ridge, title="Model 4: CEsc tuning and its ridge of near-optimal policies"
)
plotting.save_figure(fig, "fig_model4_cesc_tuning_ridge", figs)
print(f"{len(ridge)} of {len(m4.table)} grid points are within one standard error of the best")
print(
    f"their escapements span E_X {ridge['E_X'].min():.2f}-{ridge['E_X'].max():.2f}, "
    f"E_Y {ridge['E_Y'].min():.2f}-{ridge['E_Y'].max():.2f}"
)

# %% [markdown]
# **What the figure shows.** Leaving more $X$ can be traded for leaving less $Y$ (and the
# other way round) with little change in reward: both prey feed the same predator and
# compete with each other, so what matters is roughly the total left in the water. Which
# point of the ridge is "the" optimum depends on the sampled episodes; their rewards are
# statistically indistinguishable.
#
# ## The tuned values
#
# The table lists the tuned parameter(s), the mean reward at the optimum (with its standard
# error) and the share of episodes without a near-extinction. The values are also saved as
# `tuned_policies.json`, which notebook 5 reads (and recomputes when it is missing).

# %%
table = tuned_summary(results)
plotting.save_table(table, "table_tuned_policies", figs, caption="Tuned CMort and CEsc policies.")
save_tuned(results, figs / TUNED_FILE, prof.name, seed)
display(table)

# %% tags=["paper"]
# numbers for the manuscript (paper/generated/results.tex)
numbers = {
    "TuneEpisodes": (prof.tune_episodes, "{:d}"),
    "RidgePoints": (len(ridge), "{:d}"),
    "RidgeGridPoints": (len(m4.table), "{:d}"),
    "RidgeEXlow": (ridge["E_X"].min(), "{:.2f}"),
    "RidgeEXhigh": (ridge["E_X"].max(), "{:.2f}"),
    "RidgeEYlow": (ridge["E_Y"].min(), "{:.2f}"),
    "RidgeEYhigh": (ridge["E_Y"].max(), "{:.2f}"),
}
for row in table.itertuples():
    numbers[macro_name("M", row.model[-1], row.strategy, "tuned")] = (row.values, "{}")
record_macros(numbers, source="04_methods", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# ## Exercises
#
# 1. Tune CEsc on Model 4 with another `seed`. Does the optimum move along the ridge?
# 2. Use `pdgc_core.tune(..., strategy="precautionary")` to tune the piecewise-linear rule of
#    US fisheries on Model 2. Does it beat CMort and CEsc?
# 3. How many episodes per grid point are needed before the best point stops changing?
#    Try `episodes=20, 50, 100` on Model 3 CMort.

# %% [markdown] tags=["solution"]
# ### Solution 1: another seed on the ridge

# %% tags=["solution"]
from pdgc_core import tune

other = tune("model4", "cesc", grid=prof.grid, episodes=prof.tune_episodes, seed=seed + 1)
on_ridge = ((ridge["E_X"] == other.best[0]) & (ridge["E_Y"] == other.best[1])).any()
print(f"seed {seed}: best {m4.best}; seed {seed + 1}: best {other.best}")
print(f"the new optimum {'lies' if on_ridge else 'does not lie'} on the first seed's ridge")

# %% [markdown] tags=["solution"]
# Usually the optimum moves, and moves along the ridge: with other episodes a neighbouring
# point of the band scores a little higher. The rewards of ridge points differ by less than
# their standard error, so "the" optimal escapement of Model 4 is not well defined; what is
# well defined is the band.

# %% [markdown] tags=["solution"]
# ### Solution 2: the precautionary rule on Model 2

# %% tags=["solution"]
cautious = tune("model2", "precautionary", grid=prof.grid, episodes=prof.tune_episodes, seed=seed)
print(
    f"precautionary: {dict(zip(cautious.params, cautious.best, strict=False))}  mean reward {cautious.best_row.mean_reward:.3f}"
)
for strategy in ("cmort", "cesc"):
    res = results["model2"][strategy]
    print(f"{strategy:13s}: {res.best}  mean reward {res.best_row.mean_reward:.3f}")

# %% [markdown] tags=["solution"]
# The hockey stick contains both classical rules as limits (a very low lower bound and a
# flat top is CMort; a ramp that jumps to a high mortality right at the lower bound is close
# to CEsc), so on a grid fine enough it can only tie or win. On Model 2 the gain is small:
# every strategy earns about the same there. On coarse grids it can even lose, because its
# three parameters share the grid's resolution.

# %% [markdown] tags=["solution"]
# ### Solution 3: how many episodes per grid point?

# %% tags=["solution"]
counts = (2, 4, 8) if prof.name == "smoke" else (20, 50, 100)
for n in counts:
    res = tune("model3", "cmort", grid=prof.grid, episodes=n, seed=seed)
    print(
        f"{n:4d} episodes per point: best {res.best}  mean reward {res.best_row.mean_reward:.2f} +- {res.best_row.se_reward:.2f}"
    )

# %% [markdown] tags=["solution"]
# With few episodes the winner is often a point that was lucky with its episodes, and its
# reported reward is biased upwards (the maximum of noisy means). As the count grows the
# best point settles and its standard error shrinks like $1/\sqrt{n}$; on Model 3 CMort the
# optimum stops moving by about 50 episodes, while its standard error still tells how many
# neighbours are statistically tied.
