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
# # 5. Results: classical rules against learned policies
#
# **The question.** On each of the four models, how do the tuned classical rules (CEsc,
# CMort) compare with the PPO policy and with its smoothed version PPO+GP? And where the
# learned policies win, what do they do differently?
#
# Every strategy is evaluated on the *same* episodes (common random numbers: the same start
# jitter and the same weather for every strategy), as many as the run's profile sets (printed
# below).
# We report the *honest* reward of an episode, the total catch plus the near-extinction
# penalty, and beside it the catch, the penalty, the episode length and the share of
# episodes that reach 200 years without a near-extinction (the *survival* fraction).
# Intervals are 95 % bootstrap intervals over episodes.
#
# *A note on the study's reading.* The published rewards were the running total recorded
# before an episode's last step, which leaves out the last year's catch and the penalty of a
# near-extinction. This flatters strategies that crash often. We show the honest reward and
# keep the study's reading in the results table (column "Study reading") for comparison.
#
# **PPO+GP.** A PPO policy can be jagged, because it comes out of a noisy optimisation. The
# study smoothed it with a Gaussian process (GP) regression: the PPO policy is sampled on
# three grids, each varying one species over $[0, 1]$ with 51 points and the other two over 5
# points of their "popular window" (the narrowest interval holding 70 % of the values seen
# in PPO-managed episodes), and a GP with kernel $1.0 \cdot \text{RBF}(\ell = 10) +
# \text{White}(0.1)$ is fitted to these samples. The GP's mean is the PPO+GP policy.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import numpy as np
import pandas as pd

from pdgc_core import evaluate, make_model, simulate
from pdgc_core.core.models import MODEL_KEYS
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros, record_results
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.rl.projections import policy_on_grid, policy_projections
from pdgc_core.study.agents import gp_scatter
from pdgc_core.study.classical import tuned_policies
from pdgc_core.study.course import course_strategies
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.results import cmort_tradeoff, ranking_lines, results_table

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
tuned = tuned_policies(prof, seed, figs)
print(f"profile {prof.name}: {prof.eval_episodes} common evaluation episodes per strategy")

# %% [markdown]
# ## The policies
#
# The classical rules come from notebook 4 (read from `tuned_policies.json`, or tuned here if
# that file is missing or from another profile). The learned policies are the agents shipped
# with pdgc (the `smoke`, `quick` and `paper` profiles), or, under the `paper-retrain`
# profile, the agents trained by notebook 3 (trained here if missing); the GP is fitted here.

# %%
strategies = course_strategies(prof, tuned, runs_dir)
policies, by_seed, shown_seed = strategies.policies, strategies.by_seed, strategies.shown_seed
available = strategies.available  # the learned policies a figure needs, or a line saying why not
for key, why in strategies.missing.items():
    print(f"{key}: PPO and PPO+GP are not available ({why}); only CEsc and CMort are shown.")
print({key: list(p) for key, p in policies.items()})
print("training seeds:", {key: sorted(v["PPO"]) for key, v in by_seed.items()})
print("seed shown in the single-agent figures (median held-out score):", shown_seed)

# %% [markdown]
# Each learned strategy exists once per training seed. The single-agent figures below show
# the agent of the *median* seed (by its honest reward on held-out episodes, never the
# evaluation episodes), a typical run of the method rather than its luckiest; the section
# "Across training seeds" then scores every seed.
#
# ## Reward distributions
#
# One figure per model: every dot is one episode, the violin its distribution, the black
# bar the mean.

# %%
evaluations = {}
for key in MODEL_KEYS:
    evaluations[key] = evaluate(key, policies[key], prof.eval_episodes, seed)
    name = make_model(key).name
    fig = plotting.plot_reward_distributions(
        evaluations[key].episodes, title=f"{name}: episode reward over {prof.eval_episodes} episodes"
    )
    plotting.save_figure(fig, f"fig_{key}_reward_distributions", figs)

table = results_table(evaluations)
print("\n".join(ranking_lines(table)))

# %% [markdown]
# **The interval, by hand.** Each interval in these tables is a percentile bootstrap: draw
# $N$ episodes with replacement from the $N$ scored ones, take the mean, repeat 2000 times,
# and keep the middle 95 % of those means. The resampled episodes come from the evaluation's
# own random stream (`Stream.BOOTSTRAP` of the seed) and are the same for every strategy, so
# that two strategies' intervals can be compared. A few lines of numpy give CEsc's interval on
# Model 4; it is the package's (to the rounding of a sum taken in another order).

# %%
from pdgc_core.core.streams import Stream

rewards = evaluations["model4"].episodes.query("policy == 'CEsc'")["reward"].to_numpy()
boot = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(Stream.BOOTSTRAP,)))
resampled = boot.integers(0, len(rewards), size=(2000, len(rewards)))  # 2000 draws of N episodes
low, high = np.quantile(rewards[resampled].mean(axis=1), [0.025, 0.975])
package = evaluations["model4"].summary.set_index("policy").loc["CEsc", ["ci_low", "ci_high"]]
print(f"by hand [{low:.4f}, {high:.4f}], the package [{package['ci_low']:.4f}, {package['ci_high']:.4f}]")
assert np.allclose([low, high], [package["ci_low"], package["ci_high"]], rtol=1e-12, atol=0)

# %% [markdown]
# ## Across training seeds
#
# Every seed's PPO and PPO+GP policy is scored on the same episodes as the classical rules.
# Per strategy we give the mean, standard deviation, median and interquartile mean (IQM,
# the mean of the middle half) of the per-seed mean rewards, with 95 % intervals from a
# bootstrap that resamples the seeds and the episodes, and the probability of improvement:
# the chance that the mean reward of a seed drawn at random beats the classical rule (ties
# count one half; `pdgc_core.study.across_seeds`). The figure shows each seed's mean reward as a point
# and the across-seed mean with its interval as a bar.

# %%
from pdgc_core.study import across_seeds

seed_results = {}
for key in MODEL_KEYS:
    fixed = {k: policies[key][k] for k in ("CEsc", "CMort")}
    seed_results[key] = across_seeds.evaluate_seeds(
        key, fixed, by_seed.get(key, {}), prof.eval_episodes, seed
    )
seed_rows = across_seeds.seed_table(seed_results)
improvement = across_seeds.improvement_table(seed_results)
if by_seed:
    fig = plotting.plot_seed_means(
        across_seeds.stacked(seed_results, "per_seed"),
        across_seeds.stacked(seed_results, "across"),
        title=f"Mean reward of each training seed and across seeds ({prof.eval_episodes} common episodes)",
    )
    plotting.save_figure(fig, "fig_seed_means_models_strategies", figs)
    plotting.save_table(
        improvement[["Model", "policy", "over", "probability", "ci_low", "ci_high"]].rename(
            columns={"policy": "Strategy", "over": "Over", "probability": "P(improvement)"}
        ),
        "table_probability_of_improvement",
        figs,
        caption="Probability that a training seed's mean reward beats the classical rule (95\\% CI).",
    )
print("\n".join(across_seeds.seed_dependence_lines(seed_results)))

# %% tags=["paper"]
# across-seed numbers for the manuscript: per model and learned strategy the mean of the
# per-seed means with its interval, the worst seed, and the probability of improvement
if by_seed:
    word = {"Model 1": "Mone", "Model 2": "Mtwo", "Model 3": "Mthree", "Model 4": "Mfour"}
    label = {"PPO": "PPO", "PPO+GP": "PPOGP"}
    # by_seed: model -> strategy -> seed -> policy; the count is of seeds, not of strategies
    n_seeds = max(len(seeds) for per_strategy in by_seed.values() for seeds in per_strategy.values())
    seed_numbers = {"SeedCount": (n_seeds, "{:d}")}
    for row in seed_rows[seed_rows["seed"] == "all"].itertuples():
        name = word[row.Model] + label[row.policy] + "seed"
        seed_numbers[name + "mean"] = (row.mean_reward, "{:.2f}")
        seed_numbers[name + "low"] = (row.ci_low, "{:.2f}")
        seed_numbers[name + "high"] = (row.ci_high, "{:.2f}")
        seed_numbers[name + "worst"] = (row.worst, "{:.2f}")
    for row in improvement.itertuples():
        name = word[row.Model] + label[row.policy] + "over" + row.over
        seed_numbers[name] = (row.probability, "{:.1f}")
    record_macros(seed_numbers, source="05_results", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# **The best learned agents beside the study's.** Notebook 8 trains each model's best learner
# to convergence (tuned where a tuning study chose its settings) and ships five seeds of it
# (`agent:pretrained@S`). On the same episodes as above, across seeds: the study's PPO, that
# agent, and that agent with its tuned end-game rule.

# %%
from pdgc_core.study.shipped_agents import load_shipped_agent, shipped_agents

best_results = {}
for key in (k for k in MODEL_KEYS if k in by_seed):
    try:
        shipped_seeds = [int(s) for s in shipped_agents(key)["scores"]]
    except FileNotFoundError:  # no best agent shipped for this model
        continue
    learned = {
        "PPO": by_seed[key]["PPO"],
        "best agent": {s: load_shipped_agent(key, s) for s in shipped_seeds},
        "best agent + end game": {s: load_shipped_agent(key, s, end_game=True) for s in shipped_seeds},
    }
    fixed = {k: policies[key][k] for k in ("CEsc", "CMort")}
    best_results[key] = across_seeds.evaluate_seeds(key, fixed, learned, prof.eval_episodes, seed)
if best_results:
    best_rows = across_seeds.seed_table(best_results)
    best_rows = best_rows[best_rows["seed"].isin(["all", "tuned"])].drop(columns=["model", "seed"])
    print(best_rows.round(3).to_string(index=False))
    plotting.save_table(
        best_rows,
        "table_seed_means_best_agents",
        figs,
        caption="The study's PPO and the best learned agent of each model (trained to convergence; "
        "alone and with its end-game rule), across training seeds, beside the tuned classical rules.",
    )

# %% [markdown]
# **How much does the conclusion depend on the seed?** The lines above give, per model, the
# range of the learned strategies' per-seed means, the worst seed against tuned CMort and
# the probability of improvement over each classical rule. With the shipped agents (five
# seeds, `benchmarks/rl_quality.py --seeds 0-4`, 1000 episodes) the *ranking* does not depend
# on the seed on Models 3 and 4: every seed of PPO and PPO+GP beats both classical rules
# (probability of improvement 1). The *margin* does: on Model 3 the per-seed means of PPO
# run from 63.8 to 68.3 against CMort's 62.8, so one run can report a lead of 9 % (the best
# seed) or of 1.5 % (the worst); across seeds it is 5.8 % [3.3, 8.1]. The two weakest seeds
# fish X harder and Y more lightly than the others and lose about one episode in eight to a
# near-extinction (survival 0.87 against 0.97). On Model 4 the lead is larger (17 % across
# seeds, 14 % for the worst seed). On Model 1 no seed beats CEsc, the near-optimal rule for
# one species: the learned policies come within 2-4 % of it whatever the seed. On Model 2 the
# learned policies and CMort nearly tie: every PPO seed is 0.7-1 % above CMort (the paper
# profile trains Model 2 with a decaying learning rate; with a constant one, one seed in five
# stayed 1 % under CMort, so a single run could have been read either way).
#
# **Reading the figures.** The lines above rank the strategies of each model by mean reward,
# with 95 % intervals: where two intervals overlap, the data do not separate the strategies.
# On Model 1, CEsc is the benchmark: it is close to optimal for a single species, and CMort
# earns far less. On Model 2 the tuned rules earn about the same. On Models 3 and 4 CMort
# beats CEsc: with two fished species that share a predator, fixing the escapement of each
# one separately often lets the system crash. The study found the learned policies ahead of
# both classical rules on Models 3 and 4; the ranking above is what this run measured.
#
# ## Model 4: episode lengths and rewards
#
# Why do the classical rules earn less on Model 4? Histograms of the first
# episodes of each strategy (episode length on top, reward below).

# %%
m4 = evaluations["model4"].episodes
fig = plotting.plot_episode_histograms(
    m4,
    n_first=prof.histogram_episodes,
    title=f"Model 4: the first {prof.histogram_episodes} episodes of each strategy",
)
plotting.save_figure(fig, "fig_model4_episode_length_reward_histograms", figs)
m4.groupby("policy", sort=False).agg(
    survival=("survived", "mean"), mean_length=("length", "mean"), mean_reward=("reward", "mean")
)

# %% [markdown]
# **What it shows.** Early ends (near-extinctions, mostly of the predator $Z$) are common
# under the classical rules and are what pulls their rewards down: an episode cut short
# loses both its future catch and the penalty.
#
# ## The CMort trade-off
#
# CMort can be made safer by fishing a fixed fraction below its optimum. We evaluate 80 %,
# 90 %, 95 % and 100 % of the tuned CMort mortality of Model 4.

# %%
cmort4 = policies["model4"]["CMort"]
tradeoff = cmort_tradeoff("model4", cmort4, prof.tradeoff_fractions, prof.eval_episodes, seed)
fig = plotting.plot_cmort_tradeoff(tradeoff, title="Model 4: CMort at fractions of its optimum")
plotting.save_figure(fig, "fig_model4_cmort_tradeoff", figs)
plotting.save_table(
    tradeoff[["policy", "fraction", "mean_reward", "sd_reward", "survival", "mean_length"]],
    "table_model4_cmort_tradeoff",
    figs,
    caption="Model 4: CMort at fractions of its tuned mortality.",
)
tradeoff[["policy", "mean_reward", "sd_reward", "survival"]]

# %% [markdown]
# **What it shows.** Fishing below the optimal rate buys survival (more episodes reach 200
# years) at the price of a lower mean catch: a single constant rate cannot be both
# profitable and safe. A policy that reacts to the state can avoid the choice.
#
# ## What the PPO+GP policy does (Model 4)
#
# The learned policy maps three populations to two mortalities, too many dimensions to draw
# at once. Following the study, we vary $X$ (or $Y$) over $[0, 1]$ while the other two
# species take 5 values each within their popular window under PPO+GP management, and colour
# each point by a third species. In grey: the tuned CEsc policy on the same states.

# %%
m4_spec = make_model("model4")
cesc4 = policies["model4"]["CEsc"]


if gp4 := available("model4", "PPO+GP"):
    gp_values, cesc_values, windows = policy_projections(
        m4_spec, gp4["PPO+GP"], cesc4, prof.gp_episodes, seed
    )
    print("popular windows under PPO+GP:", {s: tuple(round(v, 3) for v in w) for s, w in windows.items()})
    fig = plotting.plot_policy_projections(
        gp_values, cesc_values, title="Model 4: the PPO+GP policy", label="PPO+GP"
    )
    plotting.save_figure(fig, "fig_model4_ppo_gp_policy_projections", figs)

# %% [markdown]
# **What it shows.** Like CEsc, the learned policy does not fish a species below a threshold
# and fishes harder the more there is of it. Unlike CEsc, its threshold and its intensity
# move with the other species: the colour gradients in the $(X, M_X)$ and $(Y, M_Y)$ panels
# show it fishing less when the predator $Z$ is scarce, which leaves food for $Z$. The cross
# panels ($M_Y$ against $X$, $M_X$ against $Y$) show that one fishery depends on the other
# stock, which CEsc ignores (its grey levels are flat). The direction of that dependence
# can differ between trained agents: with the pretrained agent $M_Y$ rises with $X$, while
# the study reported an anti-correlation. Note also the narrow window of $Z$: the learned
# policy keeps the predator low but above the threshold.
#
# ## The PPO policy itself (Model 4, App. B of the study)
#
# The same projections for the raw PPO policy: the scatter data the GP was fitted on (its
# windows come from PPO-managed episodes). Compare how noisy it is with the GP's version.

# %%
if ppo4 := available("model4", "PPO"):
    ppo_values = gp_scatter("model4", prof, runs_dir, seed)
    if ppo_values is None:  # the GP was saved without its scatter data: sample PPO afresh
        ppo_values, _, _ = policy_projections(m4_spec, ppo4["PPO"], cesc4, prof.gp_episodes, seed)
    cesc_ppo = policy_on_grid(m4_spec, cesc4, ppo_values[["axis", *m4_spec.species]])
    fig = plotting.plot_policy_projections(
        ppo_values, cesc_ppo, title="Model 4: the PPO policy (the GP's input)", label="PPO"
    )
    plotting.save_figure(fig, "fig_model4_ppo_policy_scatter", figs)

# %% [markdown]
# ## An episode managed by PPO+GP
#
# Actions above, populations below, for the first evaluation episode.

# %%
if gp4 := available("model4", "PPO+GP"):
    one = simulate(m4_spec, gp4["PPO+GP"], 1, seed, trajectories=True).trajectories
    fig = plotting.plot_managed_timeseries(one, m4_spec, title="Model 4: one episode under PPO+GP")
    plotting.save_figure(fig, "fig_model4_ppo_gp_managed_timeseries", figs)

# %% [markdown]
# **What to look for.** When the predator $Z$ runs low, a policy that watches it can ease
# off fishing on its prey $X$ and $Y$ and let $Z$ recover; a classical rule cannot.
#
# ## Model 1: does PPO recover constant escapement?
#
# For one species the optimal policy is expected to be (close to) CEsc. The PPO and PPO+GP
# policies of Model 1 on a 101-point grid of $X$, with the tuned CEsc shape in grey.

# %% [markdown]
# **The smoothing, by hand.** PPO+GP is a Gaussian-process regression of the PPO policy's
# actions on a grid of states, with the study's kernel $1.0 \cdot \text{RBF}(\ell) +
# \text{White}$ whose hyperparameters maximise the marginal likelihood. On one small slice
# (Model 1's PPO on 21 stocks) scikit-learn's `GaussianProcessRegressor` does exactly that;
# the package's `GPPolicy.fit` (a faster search of the same likelihood, used on the study's
# 700-point grids) finds the same kernel and the same smoothed policy.

# %%
if ppo1 := available("model1", "PPO"):
    from sklearn.gaussian_process import GaussianProcessRegressor

    from pdgc_core.rl.gp import GPPolicy, study_kernel

    stocks = np.linspace(0.0, 1.0, 21)[:, None]
    actions = np.asarray(ppo1["PPO"](stocks))[:, 0]
    by_hand = GaussianProcessRegressor(kernel=study_kernel(), n_restarts_optimizer=4, random_state=seed)
    by_hand.fit(stocks, actions)
    fitted = GPPolicy.fit(make_model("model1"), stocks, actions[:, None], restarts=4, seed=seed)
    fine = np.linspace(0.0, 1.0, 101)[:, None]
    gap = np.abs(np.clip(by_hand.predict(fine), 0, 1) - fitted(fine)[:, 0]).max()
    print(
        f"scikit-learn: {by_hand.kernel_}\nGPPolicy.fit: {fitted.kernels_[0]}\nlargest difference {gap:.1e}"
    )
    assert gap < 1e-4

# %%
if learned1 := available("model1", "PPO", "PPO+GP"):
    x = np.linspace(0.0, 1.0, 101)
    grid1 = pd.DataFrame({"X": x})
    for label, policy in learned1.items():
        grid1[label] = np.clip(np.asarray(policy(x[:, None]))[:, 0], 0, 1)
    fig = plotting.plot_model1_policies(grid1, cesc_escapement=tuned["model1"]["cesc"][0])
    plotting.save_figure(fig, "fig_model1_ppo_and_ppo_gp_policies", figs)

# %% [markdown]
# The study's point here is the window below the escapement where no fishing happens: a
# policy that stops fishing below some stock, and fishes harder above it, behaves like CEsc.
# The study also saw its PPO fish at very low stocks, a left-over of early training, when
# an impending collapse made a last big catch pay; such states are then almost never
# visited again, so training does not correct them. Look for both features above, and for
# where the learned policy departs from the CEsc curve at high stocks (states it rarely
# meets, because it keeps the stock near its threshold).
#
# ## Summary: all models and strategies
#
# Each cell shows the mean reward normalised by the best strategy of that model (so 1 is the
# best) and the survival fraction; its colour encodes both at once (see the key). For the
# learned strategies both are means over the training seeds.

# %%
fig = plotting.plot_summary(across_seeds.summary_table(seed_results))
plotting.save_figure(fig, "fig_summary_models_strategies", figs)
plotting.save_table(
    seed_rows[list(across_seeds.SEED_TABLE_COLUMNS)].rename(columns=across_seeds.SEED_TABLE_COLUMNS),
    "table_results",
    figs,
    caption=(
        f"Results over {prof.eval_episodes} common episodes per strategy (honest reward, 95\\% bootstrap "
        "CI): one row per training seed, and for the learned strategies the across-seed row (all: "
        "mean of the per-seed means, CI over seeds and episodes)."
    ),
)
seed_rows.drop(columns="model").round(3)

# %% tags=["paper"]
# numbers for the manuscript (paper/generated/results.tex)
record_results(table, source="05_results", figures_dir=figs, profile=prof.name, seed=seed)
numbers = {
    "RunProfile": (prof.name, "{}"),
    "RunSeed": (seed, "{:d}"),
    "EvalEpisodes": (prof.eval_episodes, "{:d}"),
    "HistogramEpisodes": (prof.histogram_episodes, "{:d}"),
}
for row in tradeoff.itertuples():
    pct = round(100 * row.fraction)
    name = {80: "Eighty", 90: "Ninety", 95: "NinetyFive", 100: "Hundred"}.get(pct)
    if name:
        numbers[f"Tradeoff{name}reward"] = (row.mean_reward, "{:.2f}")
        numbers[f"Tradeoff{name}survival"] = (100 * row.survival, "{:.0f}")
record_macros(numbers, source="05_results", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# ## Exercises
#
# 1. Evaluate the strategies with `counting="study"` (`evaluate(..., counting="study")`).
#    Which rankings change, and why does leaving out the final step favour CEsc?
# 2. Repeat the comparison on a variant of Model 3 (`make_model("model3", "KFLUC")`) using
#    the tuned and pretrained policies of Model 3. Which strategy is most robust?
# 3. From the PPO+GP projections, estimate the escapement of $X$ when $Z$ is low and when
#    $Z$ is high. Write down a two-parameter rule that mimics this and tune it.

# %% [markdown] tags=["solution"]
# ### Solution 1: the study's reading
#
# The results table already holds both readings for every strategy (`mean_reward`, the
# honest one, and `mean_study_reward`), computed on the same episodes. We rank by each.

# %% tags=["solution"]
for name, part in table.groupby("Model", sort=False):
    honest = " > ".join(part.sort_values("mean_reward", ascending=False)["policy"])
    study_order = " > ".join(part.sort_values("mean_study_reward", ascending=False)["policy"])
    note = "" if honest == study_order else "   <- the ranking changes"
    print(f"{name}: honest {honest}   study reading {study_order}{note}")
gain = (table["mean_study_reward"] - table["mean_reward"]).groupby(table["policy"]).mean()
print("mean gain from the study's reading, by strategy:", gain.round(2).to_dict())

# %% [markdown] tags=["solution"]
# The study's reading drops the last step of every episode. For an episode that survives to
# year 200 that is one year's catch, a small amount. For an episode that ends in a
# near-extinction it is the penalty, $-100/(t+1)$, which can be large. Strategies that crash
# often gain the most from the study's reading: CEsc on Models 3 and 4 above all, whose
# survival is lowest. Where rankings change, they change in CEsc's favour.

# %% [markdown] tags=["solution"]
# ### Solution 2: a fluctuating carrying capacity

# %% tags=["solution"]
kfluc = make_model("model3", "KFLUC")
robust = evaluate(kfluc, policies["model3"], prof.eval_episodes, seed)
compare = robust.summary.set_index("policy")[["mean_reward", "survival"]].rename(
    columns={"mean_reward": "KFLUC reward", "survival": "KFLUC survival"}
)
compare["Model 3 reward"] = evaluations["model3"].summary.set_index("policy")["mean_reward"]
compare["change"] = compare["KFLUC reward"] - compare["Model 3 reward"]
compare.round(2)

# %% [markdown] tags=["solution"]
# Every policy here was tuned or trained on the stationary Model 3 and is now run, unchanged,
# on a world whose carrying capacity of $X$ oscillates by 10 %. The most robust strategy is the
# one whose reward changes least (column `change`); a policy that reacts to the state
# (PPO, PPO+GP, and to a lesser degree CEsc) can follow the oscillation, CMort cannot.

# %% [markdown] tags=["solution"]
# ### Solution 3: an escapement that watches the predator

# %% tags=["solution"]
from dataclasses import dataclass

from IPython.display import display


@dataclass(frozen=True)
class PredatorAwareEscapement:
    """CEsc on X and Y, with the escapement of X switching at a predator level z_star."""

    e_low: float  # escapement of X when Z < z_star
    e_high: float  # escapement of X when Z >= z_star
    z_star: float
    e_y: float
    label: str = "Z-aware CEsc"

    def __call__(self, pop):
        pop = np.asarray(pop, dtype=float)
        e_x = np.where(pop[..., 2] < self.z_star, self.e_low, self.e_high)
        esc = np.stack([e_x, np.full_like(e_x, self.e_y)], axis=-1)
        stock = pop[..., :2]
        return np.where(stock > esc, 1.0 - esc / np.maximum(stock, 1e-12), 0.0)


if available("model4", "PPO+GP"):
    x_axis = gp_values[gp_values["axis"] == "X"]
    z_star = float(x_axis["Z"].median())

    def threshold(rows):
        fished = rows[rows["M_X"] > 0.01]
        return float(fished["X"].min()) if len(fished) else float("nan")

    low_z = threshold(x_axis[x_axis["Z"] < z_star])
    high_z = threshold(x_axis[x_axis["Z"] >= z_star])
    print(f"PPO+GP starts fishing X at X = {low_z:.2f} when Z < {z_star:.2f}, at X = {high_z:.2f} otherwise")
    e_y = float(tuned["model4"]["cesc"][1])
    levels = np.linspace(0.2, 0.7, prof.grid or 11)
    scores = []
    for e_low in levels:
        for e_high in levels:
            rule = PredatorAwareEscapement(e_low, e_high, z_star, e_y)
            ep = simulate(m4_spec, rule, prof.tune_episodes, seed).episodes
            scores.append((ep["reward"].mean(), e_low, e_high))
    best_score, e_low, e_high = max(scores)
    best_rule = PredatorAwareEscapement(e_low, e_high, z_star, e_y)
    check = evaluate(m4_spec, {"Z-aware CEsc": best_rule, **policies["model4"]}, prof.eval_episodes, seed)
    print(f"tuned: E_X = {e_low:.2f} below Z = {z_star:.2f}, {e_high:.2f} above; E_Y = {e_y:.2f}")
    display(check.summary[["policy", "mean_reward", "ci_low", "ci_high", "survival"]].round(2))

# %% [markdown] tags=["solution"]
# If the learned policy leaves more $X$ when the predator is scarce, the tuned rule does the
# same ($E_X$ higher below $z^*$): leaving prey is how a manager feeds a predator that is at
# risk. Two extra numbers close part of the gap between CEsc and PPO+GP; the rest comes from
# what this rule still ignores (the cross-dependence between the fisheries and the smooth
# shape of the learned thresholds).
