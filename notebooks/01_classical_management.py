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
# # 1. Classical fishery management: constant mortality and constant escapement
#
# **The question.** Every year a manager measures the stock and decides how much of it may be
# caught. Before asking what a learning algorithm can do, we look at the two rules that
# fisheries science has relied on for decades, and at how they behave on the simplest model
# of the study (Model 1, one species with a tipping point).
#
# Write $X_t$ for the stock (biomass) in year $t$ and $M_t \in [0, 1]$ for the share of it
# taken by fishing, the *mortality*. The year's catch is $M_t X_t$, and what is left,
# $(1 - M_t) X_t$, grows and reproduces until the next year.
#
# **Constant mortality (CMort).** Take the same share every year, whatever the stock:
# $$ M(X) = M^*, \qquad \text{harvest} = M^* X. $$
# This is how most quotas are set in practice: a fishing rate at or somewhat below the
# rate that would give the maximum sustainable yield (MSY).
#
# **Constant escapement (CEsc).** Leave the same amount $E$ of fish in the water every year
# (the *escapement*) and take everything above it; close the fishery when the stock is
# below $E$:
# $$ M(X) = \max\!\left(1 - \frac{E}{X},\ 0\right), \qquad \text{harvest} = \max(X - E,\ 0). $$
# For a single species whose growth is concave, a theorem of resource economics says that
# a constant-escapement rule is optimal; the catch swings from year to year, but the stock
# left behind is always the same.
#
# Both rules have one number per fished species. In the study, and here, that number is
# chosen by simulation: every value on a grid is scored by the mean reward over many
# simulated episodes, and the best one wins (notebook 4 shows the tuning in detail).

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%

from pdgc_core import make_model, simulate, tune
from pdgc_core.publish import plotting
from pdgc_core.publish.outputs import notebook_figures, shown
from pdgc_core.study.profiles import get_profile

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
print(f"profile {prof.name}: {prof.description}; figures go to {shown(figs)}")

# %% [markdown]
# ## Model 1 in one line
#
# Model 1 is May's (1977) model of a prey stock under a fixed predator:
# $$ X_{t+1} = X_t + r X_t\left(1 - \frac{X_t}{K}\right) - \frac{\beta H X_t^2}{c^2 + X_t^2} + \sigma X_t \xi_t, \qquad \xi_t \sim N(0, 1), $$
# applied after the harvest, with $r = K = 1$, $\beta H = 0.25$, $c = 0.1$ and $\sigma = 0.05$.
# The predation term makes the stock fragile: push it too low and it falls to a much lower
# state (notebook 2). An episode lasts 200 years, or ends early with a penalty if the stock
# drops to 0.05 or below.

# %% [markdown]
# ## Tuning by hand: a grid search in a few lines
#
# Take CEsc and write $R_i(E)$ for the reward of episode $i$ (catch plus penalty) when the
# rule leaves $E$ behind. With $N$ episodes, each on its own random seed $s_i$, the score of
# a level is the sample mean
# $$ \hat J(E) = \frac{1}{N} \sum_{i=1}^{N} R_i(E), $$
# and the tuned level is the best one on a grid, $\hat E = \arg\max_{E \in \{E_1, \dots, E_n\}} \hat J(E)$.
# Every level is scored on the *same* seeds $s_1, \dots, s_N$ (common random numbers), so
# two levels differ only by the rule, never by luck in the weather. The loop below is the
# whole algorithm: one simulation per level, a mean, an argmax.

# %%
import numpy as np

from pdgc_core import CEsc

spec = make_model("model1")
levels = np.linspace(0.0, 1.0, min(prof.grid or 101, 21))  # 21 levels on [0, 1] (smoke: 6)
scores = np.array(
    [simulate(spec, CEsc([e]), prof.tune_episodes, seed).episodes["reward"].mean() for e in levels]
)
e_by_hand = levels[np.argmax(scores)]
print(
    f"grid search by hand: E = {e_by_hand:.3f}, mean reward {scores.max():.3f} over {prof.tune_episodes} episodes"
)

# %% [markdown]
# `tune` runs the same search, but simulates every grid point at once as one batch (numpy
# arrays of shape grid points x episodes), splits the work into chunks of bounded memory on
# two threads, and keeps a table with the spread, the standard error and the survival of
# every point. On the same grid and the same episodes it must find the same level and the
# same scores:

# %%
same_grid = tune(spec, "cesc", grid=len(levels), episodes=prof.tune_episodes, seed=seed)
assert np.allclose(same_grid.table["mean_reward"], scores), "tune and the loop disagree"
assert same_grid.best == [e_by_hand]
print(f"tune agrees: E = {same_grid.best[0]:.3f} ({len(levels)} levels in {same_grid.seconds:.2f} s)")

# %% [markdown]
# From here on we let `tune` do the work, on the profile's grid (the study's 101 points
# unless the profile is `smoke`), for CMort (mortality over $[0, 0.5]$) and for CEsc.

# %%
cmort_tuning = tune(spec, "cmort", grid=prof.grid, episodes=prof.tune_episodes, seed=seed)
cesc_tuning = tune(spec, "cesc", grid=prof.grid, episodes=prof.tune_episodes, seed=seed)
policies = {"CMort": cmort_tuning.policy(), "CEsc": cesc_tuning.policy()}
print(f"tuned CMort: M* = {cmort_tuning.best[0]:.3f}   mean reward {cmort_tuning.best_row.mean_reward:.3f}")
print(f"tuned CEsc:  E  = {cesc_tuning.best[0]:.3f}   mean reward {cesc_tuning.best_row.mean_reward:.3f}")

# %% [markdown]
# ## The two shapes, and what they do to the stock
#
# We run a few 200-year episodes under each tuned rule (the same random seeds for both,
# so they face the same weather) and draw the rules next to the episodes.

# %%
n_show = 3
trajectories = {
    label: simulate(spec, policy, n_show, seed, trajectories=True).trajectories
    for label, policy in policies.items()
}
fig = plotting.plot_classical_policies(policies, trajectories)
plotting.save_figure(fig, "fig_model1_cmort_cesc_policies_and_trajectories", figs)

# %% [markdown]
# **What the figure shows.** Top left: CMort is a flat line, CEsc is zero up to the
# escapement $E$ and then rises towards one. Top right: the catch as a function of the stock;
# under CEsc it is the whole surplus above $E$ (a line of slope one starting at $E$), under
# CMort a fixed proportion of the stock. Bottom: under CEsc the stock left after the harvest
# is held at $E$ and the catch follows the good and the bad years; under CMort the catch is
# smooth. On Model 1 the tuned CMort rate comes out tiny: the tipping point punishes any
# rate that is too high in a run of bad years, so the grid search settles on a fishery
# that is almost closed, and it catches far less than CEsc, which fishes only in good years.

# %%
for label, policy in policies.items():
    ep = simulate(spec, policy, prof.eval_episodes, seed).episodes
    print(
        f"{label:6s} mean reward {ep['reward'].mean():.3f}   survival {ep['survived'].mean():.0%}   "
        f"mean length {ep['length'].mean():.0f} years"
    )

# %% [markdown]
# ## Move the knob yourself
#
# The tuned value is one point on a curve; how steep is the curve around it? Each slider
# below sets the escapement (CEsc) or the mortality (CMort), and every move re-scores the
# rule on 1000 common episodes with the batched simulator, in a fraction of a second: the
# mean reward, the survival and the histogram of episode rewards. Where does CMort fall off
# the cliff? How flat is the top for CEsc? (Open the notebook in JupyterLab, `make lab`, to
# move the sliders; in the book and in a headless run each cell shows the histogram at the
# tuned value instead.)

# %%
from pdgc_core.publish.widgets import LABELS, explore, policy_knobs, policy_score

n_knob = 1000  # episodes re-scored at every move of a slider
for strategy, tuned in (("cesc", cesc_tuning), ("cmort", cmort_tuning)):
    knobs = policy_knobs(spec, strategy, tuned.best)
    explore(policy_score(spec, strategy, n_knob, seed), knobs, title=f"Model 1, {LABELS[strategy]}")

# %% [markdown]
# With two fisheries (Model 3: X and Y compete, Z eats both) each rule has two knobs, one
# per fished species. They start at a coarse tuning (11 x 11 levels); can you find a better
# pair by hand, and does the best escapement of X depend on the one of Y?

# %%
m3 = make_model("model3")
for strategy in ("cesc", "cmort"):
    coarse = tune(m3, strategy, grid=min(prof.grid or 11, 11), episodes=prof.tune_episodes, seed=seed)
    knobs = policy_knobs(m3, strategy, coarse.best)
    explore(policy_score(m3, strategy, n_knob, seed), knobs, title=f"Model 3, {LABELS[strategy]}")

# %% [markdown]
# ## Exercises
#
# 1. Set `sigma=0` (`make_model("model1", sigma=0)`) and tune both rules again. How close
#    does CMort come to CEsc without noise? (The study notes that they match.)
# 2. Evaluate CEsc at 0.8 and 1.2 times the tuned escapement. Which mistake costs more,
#    leaving too many fish or too few?
# 3. Under CEsc the catch varies a lot from year to year. Compute the standard deviation of
#    the yearly catch under both rules from `trajectories`; why might a fishing industry
#    prefer CMort even when it catches less?

# %% [markdown] tags=["solution"]
# ### Solution 1: no noise
#
# Without noise there are no bad years, so a constant rate never pushes the stock over the
# tipping point by surprise. We tune both rules on the noiseless Model 1 with the same grid
# and episodes as above.

# %% tags=["solution"]
calm = make_model("model1", sigma=0)
calm_cmort = tune(calm, "cmort", grid=prof.grid, episodes=prof.tune_episodes, seed=seed)
calm_cesc = tune(calm, "cesc", grid=prof.grid, episodes=prof.tune_episodes, seed=seed)
for label, res in (("CMort", calm_cmort), ("CEsc", calm_cesc)):
    print(f"sigma = 0, {label:5s}: best {res.best}  mean reward {res.best_row.mean_reward:.3f}")
ratio = calm_cmort.best_row.mean_reward / calm_cesc.best_row.mean_reward
print(f"CMort earns {ratio:.0%} of CEsc without noise")
if calm_cmort.best[0] == 0:
    print(f"(on this profile's {len(calm_cmort.table)}-level grid no non-zero rate is safe: refine the grid)")

# %% [markdown] tags=["solution"]
# With $\sigma = 0$ the tuned CMort rate is no longer tiny, and on the study's 101-point
# grid CMort comes within about a tenth of CEsc: in a deterministic world a constant rate that holds the stock near
# the escapement level is almost the escapement rule once the stock has settled. The
# remaining gap is the transient from the start state, where CEsc fishes the surplus at
# once. In the noisy model the gap is far larger: it is the price of not reacting to bad
# years. (The smoke profile's six-point grid is too coarse to find a safe non-zero rate.)

# %% [markdown] tags=["solution"]
# ### Solution 2: too many fish or too few?

# %% tags=["solution"]
best_e = cesc_tuning.best[0]
for factor in (0.8, 1.0, 1.2):
    ep = simulate(spec, CEsc([factor * best_e]), prof.eval_episodes, seed).episodes
    print(
        f"E = {factor:.1f} x {best_e:.3f}: mean reward {ep['reward'].mean():.3f}  "
        f"survival {ep['survived'].mean():.0%}"
    )

# %% [markdown] tags=["solution"]
# Leaving too few fish (0.8 E) costs more on Model 1: the stock then sits closer to the
# unstable fixed point, and a run of bad years tips it into the collapsed state, which ends
# the episode with a penalty. Leaving too many (1.2 E) only gives up some catch. (With the
# smoke profile's tiny grid the tuned E is rough and the numbers are noisy; the asymmetry is
# clearest at the `quick` or `paper` profile.)

# %% [markdown] tags=["solution"]
# ### Solution 3: how steady is the catch?

# %% tags=["solution"]
for label, traj in trajectories.items():
    per_episode = traj.groupby("episode")["harvest"]
    print(
        f"{label:6s} yearly catch: mean {traj['harvest'].mean():.4f}  "
        f"standard deviation {per_episode.std().mean():.4f} (mean over episodes)"
    )

# %% [markdown] tags=["solution"]
# Under CEsc the yearly catch is the whole surplus above $E$, so it follows the weather: many
# years with no catch at all, then large ones. Under CMort the catch is a fixed share of a
# slowly moving stock and varies far less. Boats, crews and processing plants need a steady
# supply, so an industry can rationally prefer the smaller but steadier catch of CMort.
