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
# # 8. How close can learning get?
#
# **The question.** Notebook 7 measured every strategy against the optimum of dynamic
# programming. The study's PPO agents were trained to a budget chosen long ago (1.2 M
# steps for Models 2-4), and they reach 0.79-0.98 of the optimum. Is that the method or the
# budget? Here the learners are trained until their held-out curve stops rising, the
# algorithms are compared at equal CPU time, and the gap that remains is taken apart.
#
# **Three tools, each written out once below before the package call:**
#
# * *A convergence rule.* A run is scored every so many steps on held-out episodes (seed
#   stream 2). It has converged when the best score of the last third of its checks beats
#   the best of the earlier ones by less than the 95 % half-width of that earlier best:
#   $$ \max_{k > 2n/3} \bar r_k - \max_{k \le 2n/3} \bar r_k < 1.96\, \hat\sigma_{k^*}/\sqrt{m}, $$
#   with $n$ checks so far, $\bar r_k$ the mean of $m$ held-out episodes at check $k$ and
#   $k^*$ the earlier best. A cap on the steps ends a run that never converges, and says so.
# * *Equal budgets.* Algorithms differ by orders of magnitude in their cost per step (PPO
#   about 58,000 steps per CPU second here, SAC about 340). The fair comparison is the best
#   held-out score reached within the same CPU seconds.
# * *The end of the horizon.* An evaluated episode lasts at most $T = 200$ years and nothing
#   comes after: in the final year the optimum fishes down to what it cannot take without
#   triggering the near-extinction penalty. An agent that does not see the clock cannot do
#   that. Two remedies: show it the clock (several encodings), or put an **end-game rule**
#   on top of it (CEsc in the final year, its level tuned on held-out episodes).

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import numpy as np
import pandas as pd
from IPython.display import display

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.clock import CLOCKS, clock_inputs
from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.core.streams import Stream
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.publish.sweeps.learners import learners_table, plot_learners
from pdgc_core.publish.sweeps import dp_values
from pdgc_core.publish.sweeps.screen import budgets_of, plot_screen, screen_table
from pdgc_core.strategies.endgame import end_game, tune_end_game
from pdgc_core.strategies.policies import CEsc
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.learners import load_learners
from pdgc_core.study.sweeps.screen import load_screen
from pdgc_core.utils.paths import repo_root

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
rows_dir = repo_root() / "figures"
optimum = dp_values()
print(f"profile {prof.name}; DP values: " + ", ".join(f"{m} {v:.3f}" for m, v in optimum.items()))

# %% [markdown]
# ## The convergence rule by hand
#
# A rising curve and a flat one, each a list of held-out means with their half-widths. The
# rule in plain numpy, then the package's `plateaued`, which training calls after every check.

# %%
from pdgc_core.rl.train import plateaued


def converged_by_hand(means, half_widths, min_checks=6):
    n = len(means)
    if n < min_checks:
        return False
    cut = n - max(1, n // 3)
    k = int(np.argmax(means[:cut]))
    return max(means[cut:]) - means[k] < half_widths[k]


rising = [10, 20, 30, 40, 50, 60, 70, 80, 90]
flat = [50, 52, 51, 52.5, 52, 51.8, 52.2, 52.4, 52.1]
width = [1.0] * 9
for name, curve in (("rising", rising), ("flat", flat)):
    mine, package = converged_by_hand(curve, width), plateaued(curve, width)
    print(f"{name}: by hand {mine}, package {package}")
    assert mine == package

# %% [markdown]
# ## The clocks by hand
#
# A time-aware agent sees its populations and some function of the year $t$. Three clocks:
# $t/T$; $1/(T - t)$, which is 1 in the final year, 1/2 the year before and near 0 early on;
# and a one-hot of the last three years. By hand, then `core.clock`, the one function the
# env, the batch simulator, the VecEnv and the saved agent all use.

# %%
T = 200
t = np.array([0, 100, 197, 198, 199])
by_hand = {
    "fraction": np.minimum(t / T, 1.0)[:, None],
    "left": (1.0 / (T - t))[:, None],
    "last3": np.stack([(T - t) == k for k in (1, 2, 3)], axis=1).astype(float),
}
for kind in CLOCKS:
    assert np.allclose(by_hand[kind], clock_inputs(t, T, kind)), kind
display(pd.DataFrame({k: [list(np.round(row, 3)) for row in v] for k, v in by_hand.items()}, index=t))

# %% [markdown]
# ## The end game by hand
#
# On Model 1 with CEsc at $E = 0.5$: the rule keeps CEsc for 199 years and fishes down to
# $L$ in the last. We try a few levels on held-out episodes by hand, then let
# `tune_end_game` search the grid on the same episodes.

# %%
spec = make_model("model1")
base = CEsc(0.5)
held_out = episode_seeds(seed, prof.eval_episodes, stream=Stream.HELD_OUT)
plain = rollout(spec, base, held_out).reward.mean()
tried = {L: rollout(spec, end_game(spec, base, [L]), held_out).reward.mean() for L in (0.5, 0.3, 0.1, 0.05)}
print(
    f"CEsc alone {plain:.3f}; with an end game at L = " + ", ".join(f"{L}: {v:.3f}" for L, v in tried.items())
)
tuned = tune_end_game(spec, base, grid=21, episodes=prof.eval_episodes, seed=seed)
print(f"tuned level {tuned.escapement[0]:.2f}: held-out gain {tuned.gain:+.3f}")
assert tuned.table["mean_reward"].max() >= max(tried.values()) - 1e-12 or tuned.escapement[0] not in tried

# %% [markdown]
# ## Equal CPU budgets: the algorithm screen
#
# `pdgc screen --out figures/screen` trains each variant until it has spent its CPU budget
# and keeps its held-out curve; a smaller budget's score is the best of the curve within it.

# %%
screen = load_screen(rows_dir / "screen")
budgets = budgets_of(screen.settings.budget)
print(f"{len(screen.table)} screen rows; budgets {budgets} CPU-s")
display(screen_table(screen.table, optimum, budgets).round(3))
fig = plot_screen(screen.table, optimum, budgets)

# %% [markdown]
# ## To convergence, with and without the end game, across seeds
#
# `pdgc learners --out figures/learners --models model1 model4 --seeds 0-2` trains each
# variant to convergence, tunes its end game on held-out episodes and scores both on 1000
# evaluation episodes that neither training nor tuning saw.

# %%
learners = load_learners(rows_dir / "learners")
summary, better = learners_table(learners.table, optimum)
display(summary.round(3))
display(better.round(3))
fig = plot_learners(summary)

# %% [markdown]
# ## Exercises
#
# 1. Run the convergence rule on a curve that rises slowly and steadily. How many checks
#    does it need before it can stop, and why can it never stop earlier than the sixth?
# 2. The end game on Model 4 fishes both X and Y down in the final year. Tune it for the
#    shipped PPO agent (`ppo:pretrained`) and compare its level with notebook 7's optimal
#    escapement in the final year.
#
# **Solutions.** (1) The rule compares the last third of the checks with the earlier ones,
# and needs six checks first (`MIN_EVALS`): a steadily rising curve keeps its best in the
# last third, so the rule never stops it before the cap. (2) `tune_end_game("model4",
# parse_policy("ppo:pretrained", "model4"))` gives (0.05, 0.05): the final year fishes both
# down to the near-extinction threshold, as the optimum does when nothing comes after.
