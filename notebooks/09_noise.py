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
# # 9. Noisy estimates and imperfect harvests
#
# **The question.** Every strategy so far assumed two things the study names as its
# limits: *full observation* (the manager measures the stock $N_t$ exactly) and *perfect
# execution* (the fleet takes exactly the mortality the manager chose). Real stock
# assessments are estimates, and quotas are over- or under-fished. Fisheries science has a
# frame for this, *multiple uncertainty* (Sethi, Costello, Fisher, Hanemann and Karp 2005):
# growth, measurement and implementation noise side by side. Its best-known result is that
# with measurement noise the constant-escapement rule is no longer optimal. How much does
# each strategy of this course lose, and does the ranking change?
#
# **The two errors.** With level $s_m$ the manager sees, for each species,
# $$ \hat N_t = N_t \, e^{s_m \varepsilon_t - s_m^2/2}, \qquad \varepsilon_t \sim \mathcal N(0, 1), $$
# a lognormal estimate: always positive, and unbiased ($\mathbb E\,\hat N_t = N_t$). With
# level $s_i$ the fleet realises, for each harvested species,
# $$ M'_t = \min\big(M_t \, e^{s_i \varepsilon'_t - s_i^2/2},\ 1\big), $$
# again with mean $M_t$ (before the clip at 1). The process noise of growth is unchanged.
# Each policy acts on $\hat N_t$; the catch and the dynamics use $N_t$ and $M'_t$.
#
# **What stays an MDP.** Implementation error alone changes only the transition law: the
# state is still seen, the dynamic programme of notebook 7 still applies, with one more
# expectation (over $\varepsilon'$). Measurement error makes the problem a POMDP: the best
# decision depends on everything seen so far, through the posterior over $N_t$. Solving
# it is out of scope here. We report instead the **certainty-equivalent** policy: the
# noiseless optimum applied to the estimate, as if $\hat N_t$ were the truth. It is a
# natural benchmark, not an optimum: a manager who knows the noise can do better.
#
# **Common random numbers.** The three kinds of noise come from separate random streams
# of each episode. Adding measurement noise does not change a single growth shock, so
# differences between noise levels are the noise's doing, not the draw's. The next cells
# show this and the two formulas once.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
from pathlib import Path

import numpy as np
import pandas as pd
from IPython.display import display

import pdgc_core as pc
from pdgc_core.core.dynamics import measured, realised_mortality
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures, shown
from pdgc_core.publish.plotting.noise import strategy_names
from pdgc_core.publish.sweeps.noise import noise_table
from pdgc_core.strategies.policies import CMort
from pdgc_core.study.agents import rl_status
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.noise import (
    LABELS,
    NoiseSettings,
    load_noise_table,
    noise_levels,
    noise_sweep,
    summarise_noise,
)
from pdgc_core.utils.paths import repo_root

prof = get_profile(profile)
figs = notebook_figures(figures_dir)
missing_rl = rl_status()

# %% [markdown]
# ## The two formulas, once
#
# Under $s_m = 0.2$ an estimate of a stock of 0.6 falls between about 0.42 and 0.82 in nine
# years out of ten, and its mean is the truth; an aimed mortality of 0.2 under $s_i = 0.2$ is
# realised between about 0.14 and 0.27.

# %%
rng = np.random.default_rng(seed)
e = rng.standard_normal(100_000)
est = measured(np.full(e.size, 0.6), 0.2, e)  # the truth is 0.6
print(f"estimates of N = 0.6: mean {est.mean():.4f}, 5-95 % {np.percentile(est, [5, 95]).round(3)}")
real = np.array([realised_mortality(0.2, 0.2, v) for v in e[:20_000]])
print(f"realised M for an aimed 0.2: mean {real.mean():.4f}, 5-95 % {np.percentile(real, [5, 95]).round(3)}")

# %% [markdown]
# **The formulas by hand, on one episode.** Simulate one Model 1 episode under CEsc with
# $s_m = s_i = 0.2$, then draw the episode's two error streams ourselves (each episode seed
# has a measurement and an implementation generator of its own: `noise_generators`) and
# apply the formulas to the true stocks and the aimed mortalities of the trajectory. The
# estimates the manager saw and the catches the fleet took come out exactly as the kernel
# computed them.

# %%
from pdgc_core.core.batch import episode_seeds, noise_generators, rngs_from_seeds
from pdgc_core.strategies.policies import CEsc

s_m = s_i = 0.2
episode = pc.simulate(
    pc.make_model("model1", obs_noise=s_m, impl_noise=s_i), CEsc([0.5]), 1, seed, trajectories=True
).trajectories
(episode_rng,) = rngs_from_seeds(episode_seeds(seed, 1))
obs_rng, impl_rng = noise_generators(episode_rng)
n_years = len(episode)
e, e_impl = obs_rng.standard_normal(n_years), impl_rng.standard_normal(n_years)
stock, aimed = episode["X"].to_numpy(), episode["M_X"].to_numpy()
estimate = stock * np.exp(s_m * e - s_m**2 / 2)  # what the manager sees
achieved = np.minimum(aimed * np.exp(s_i * e_impl - s_i**2 / 2), 1.0)  # what the fleet takes
assert np.array_equal(estimate, episode["X_obs"].to_numpy())
assert np.array_equal(achieved * stock, episode["harvest"].to_numpy())
print(f"{n_years} years: every estimate and every catch as the kernel computed them")

# %% [markdown]
# **Measurement noise moves only what the policy sees.** A constant-mortality policy does
# not look at the state, so its true trajectories must be the same, to the last bit, with
# and without measurement noise (a test of the package checks the same on Model 3).

# %%
plain = pc.simulate("model1", CMort([0.1]), 200, seed, trajectories=True).trajectories
noisy = pc.simulate(
    pc.make_model("model1", obs_noise=0.3), CMort([0.1]), 200, seed, trajectories=True
).trajectories
print("true X identical with and without s_m = 0.3:", np.array_equal(plain["X"], noisy["X"]))
print("what the manager saw differs:", not np.array_equal(noisy["X_obs"], noisy["X"]))

# %% [markdown]
# ## The sweep
#
# Every (model, noise level, strategy) is one task of `pdgc noise` (the resumable runner of
# notebook 6: local or on Ray, one JSON row per task). A task tunes, trains or solves its
# strategy *under its own noise* and scores it on the same 1000 evaluation episodes as every
# other task:
#
# * CEsc, CMort and the precautionary rule tuned on the grid under the noise (their optimum
#   moves), and *CEsc tuned without noise* applied to the noisy estimates: the rule of a
#   manager who ignores the noise;
# * PPO trained under the noise, and PPO that sees its **last four estimates** (the learner
#   that can filter: averaging four lognormal errors halves their spread; it keeps the
#   batched environment and PPO's cost, where a recurrent policy costs several times more
#   per step on two cores);
# * the DP policy (certainty-equivalent under measurement error).
#
# Levels: $s_m \in \{0, 0.05, 0.1, 0.2, 0.3\}$ with $s_i = 0$, and $s_i$ in the same set with
# $s_m = 0$. Under the `paper` profile this notebook reads the rows committed in
# `figures/noise/` (`pdgc noise --out figures/noise`; the README gives the cost); a row
# not there yet is left out and named below. The `smoke` profile runs a tiny sweep itself.

# %%
if prof.name == "smoke":
    strategies = ["cesc", "cesc_fixed", "cmort", "precautionary"]
    strategies += [] if missing_rl else ["ppo", "ppo_stack"]
    tiny = NoiseSettings(
        seed=seed, eval_episodes=60, tune_episodes=20, tune_grid=11, train_steps=4096, train_eval_episodes=10,
        dp_grid=(101,),
    )  # fmt: skip
    rows_dir = Path(runs_dir or figs) / "noise"
    report = noise_sweep(
        rows_dir, models=["model1"], levels=noise_levels([0.0, 0.2]), strategies=strategies, settings=tiny,
        workers=1, progress=False,
    )  # fmt: skip
    print(report)
    # the optimum at the first two levels (no noise, s_m = 0.2)
    report = noise_sweep(
        rows_dir, models=["model1"], levels=noise_levels([0.0, 0.2])[:2], strategies=["optimal"], settings=tiny,
        workers=1, progress=False,
    )  # fmt: skip
    print(report)
else:
    rows_dir = repo_root() / "figures" / "noise"
table = summarise_noise(load_noise_table(rows_dir))
stack = NoiseSettings().stack  # the estimates the filtering PPO sees (4)
table["label"] = table["strategy"].map(strategy_names(stack))  # "last 4 estimates", no "k"
print(f"{len(table)} rows from {shown(rows_dir)}")
designed = 3 * 9 * len(LABELS)
if prof.name != "smoke" and len(table) < designed:
    have = set(zip(table["model"], table["strategy"], strict=True))
    print(
        f"{designed - len(table)} of the design's {designed} tasks have no row yet; "
        "(model, strategy) pairs with fewer than 9 levels:"
    )
    counts = table.groupby(["model", "strategy"]).size()
    for m, s in [(m, s) for m in ("model1", "model3", "model4") for s in LABELS]:
        n = int(counts.get((m, s), 0))
        if n < 9:
            print(f"  {m} {s}: {n} of 9")

# %%
out = noise_table(table, stack)  # the readers' names: "Model 3", "PPO (last 4 estimates)", s_m, s_i
plotting.save_table(
    out,
    "table_noise",
    figs,
    caption="Mean reward (95 % interval), survival, loss against the same strategy without noise, "
    "and rank at its noise level, for every strategy under measurement (s_m) or implementation (s_i) error.",
)
display(out[out["Model"] == "Model 1"].round(3))

# %% [markdown]
# ## Loss against each noise
#
# Left: measurement error alone; right: implementation error alone. Each line is one
# strategy, with its 95 % interval over episodes. All points of one panel share their
# episodes and their growth shocks.

# %%
fig = plotting.plot_noise(table, stack)
plotting.save_figure(fig, "fig_noise", figs)

# %% [markdown]
# ## Does the rule need re-tuning? Model 1 at $s_m = 0.2$
#
# CEsc fishes the stock down to the escapement $E$ it *sees*. With noisy estimates the true
# stock left is $E\,N/\hat N$: when the estimate is high, the fleet takes too much. A rule
# tuned without noise sits close to the level where the stock can still recover; under
# measurement noise it overshoots below it in some years, and the tipping point of
# Model 1 turns some of those years into collapses. Re-tuned under the noise, the
# escapement moves up, a safety margin.

# %%
m1 = table[(table["model"] == "model1") & (table["obs_noise"] == 0.2) & (table["impl_noise"] == 0)].set_index(
    "strategy"
)
fixed_row, tuned_row = m1.loc["cesc_fixed"], m1.loc["cesc"]
gain = tuned_row["mean_reward"] - fixed_row["mean_reward"]
print(
    f"Model 1, s_m = 0.2: CEsc re-tuned (E = {tuned_row['param_E_X']:.2f}) {tuned_row['mean_reward']:.3f} "
    f"[{tuned_row['ci_low']:.3f}, {tuned_row['ci_high']:.3f}], survival {tuned_row['survival']:.0%}; "
    f"tuned without noise (E = {fixed_row['param_E_X']:.2f}) {fixed_row['mean_reward']:.3f} "
    f"[{fixed_row['ci_low']:.3f}, {fixed_row['ci_high']:.3f}], survival {fixed_row['survival']:.0%}"
)

# %% [markdown]
# ## Where the ranking changes
#
# For each model and noise level, the strategies ordered by mean reward (1 = best). A
# change of the best strategy along a row is where the noise reorders the strategies.

# %%
ranks = table.assign(
    level=[
        f"s_m={m:g}" if i == 0 else f"s_i={i:g}"
        for m, i in zip(table["obs_noise"], table["impl_noise"], strict=True)
    ]
)
ranks.loc[(ranks["obs_noise"] == 0) & (ranks["impl_noise"] == 0), "level"] = "none"
order = (
    ["none"] + [f"s_m={v:g}" for v in (0.05, 0.1, 0.2, 0.3)] + [f"s_i={v:g}" for v in (0.05, 0.1, 0.2, 0.3)]
)
best = ranks.loc[ranks.groupby(["model", "level"])["mean_reward"].idxmax()]
best_table = best.pivot(index="model", columns="level", values="strategy")
display(best_table.reindex(columns=[c for c in order if c in best_table.columns]))

# %% tags=["paper"]
# numbers for the manuscript (paper/generated/results.tex)
cpu_h = float(table["cpu_seconds"].sum()) / 3600
numbers = {
    "NoiseRows": (len(table), "{:d}"),
    "NoiseDesign": (designed, "{:d}"),
    "NoiseEpisodes": (int(table["episodes"].iloc[0]), "{:,d}"),
    "NoiseCPUHours": (cpu_h, "{:.2f}"),
    "NoiseMOneCEscTuned": (tuned_row["mean_reward"], "{:.3f}"),
    "NoiseMOneCEscTunedSurvival": (100 * tuned_row["survival"], "{:.0f}"),
    "NoiseMOneCEscTunedE": (tuned_row["param_E_X"], "{:.2f}"),
    "NoiseMOneCEscFixed": (fixed_row["mean_reward"], "{:.3f}"),
    "NoiseMOneCEscFixedSurvival": (100 * fixed_row["survival"], "{:.0f}"),
    "NoiseMOneCEscFixedE": (fixed_row["param_E_X"], "{:.2f}"),
    "NoiseMOneCEscGain": (gain, "{:.3f}"),
}
ppo_steps = (
    table.loc[table["strategy"] == "ppo", "train_steps"] if "train_steps" in table else pd.Series(dtype=float)
)
numbers["NoisePPOSteps"] = (int(ppo_steps.iloc[0]) if len(ppo_steps) else 0, "{:,d}")
# Model 1 at the strongest measurement error in the table: each strategy's mean reward
high = float(table.loc[table["impl_noise"] == 0, "obs_noise"].max())
at_high = table[(table["model"] == "model1") & (table["obs_noise"] == high) & (table["impl_noise"] == 0)]
at_high = at_high.set_index("strategy")["mean_reward"]
numbers["NoiseHighLevel"] = (high, "{:g}")
for key, macro in (("cesc", "CEsc"), ("precautionary", "Prec"), ("ppo", "PPO"), ("optimal", "Opt")):
    numbers[f"NoiseMOneHigh{macro}"] = (float(at_high.get(key, np.nan)), "{:.2f}")
# the optimum under the strongest implementation error, against its own row without noise
strong = float(table.loc[table["obs_noise"] == 0, "impl_noise"].max())
numbers["NoiseImplHighLevel"] = (strong, "{:g}")
for model, word in (("model1", "MOne"), ("model3", "Mthree"), ("model4", "Mfour")):
    rows = table[(table["model"] == model) & (table["strategy"] == "optimal") & (table["obs_noise"] == 0)]
    rows = rows.set_index("impl_noise")["mean_reward"]
    have = 0.0 in rows.index and strong in rows.index
    numbers[f"NoiseImplHigh{word}Opt"] = (float(rows[strong]), "{:.2f}") if have else ("n/a", "{}")
    numbers[f"NoiseImplHigh{word}OptLoss"] = (
        (float(rows[0.0] - rows[strong]), "{:.2f}") if have else ("n/a", "{}")
    )
# the sweep's PPO without noise (one training seed per task, a quarter of the study's budget)
# against CMort, and the largest rise of its Model 4 line along s_m (training noise, not noise)
zero = table[(table["obs_noise"] == 0) & (table["impl_noise"] == 0)].set_index(["model", "strategy"])
for model, word in (("model3", "Mthree"), ("model4", "Mfour")):
    for key, macro in (("ppo", "PPO"), ("cmort", "CMort")):
        got = float(zero["mean_reward"].get((model, key), np.nan))
        numbers[f"NoiseZero{word}{macro}"] = (got, "{:.1f}") if got == got else ("n/a", "{}")
line = table[(table["model"] == "model4") & (table["strategy"] == "ppo") & (table["impl_noise"] == 0)]
line = line.sort_values("obs_noise")
rise = line["mean_reward"].diff()
i = int(np.nanargmax(rise.to_numpy())) if rise.notna().any() else 0
numbers["NoisePPORises"] = (int(i > 0 and rise.iloc[i] > 0), "{:d}")  # 0: no rise to report
for name, j in (("From", i - 1), ("To", i)):
    numbers[f"NoisePPORise{name}"] = (line["obs_noise"].iloc[j], "{:g}") if i else ("n/a", "{}")
    numbers[f"NoisePPORise{name}Reward"] = (line["mean_reward"].iloc[j], "{:.1f}") if i else ("n/a", "{}")
# the design's tasks without a row, by strategy: "Optimal (DP) on Models 3 and 4"
counts = table.groupby(["strategy", "model"]).size()
gaps = {}
for key in LABELS:
    short = [m[-1] for m in ("model1", "model3", "model4") if counts.get((key, m), 0) < len(noise_levels())]
    if short:
        models = " and ".join(short) if len(short) < 3 else "1, 3 and 4"
        name = "Optimal (DP)" if key == "optimal" else strategy_names(stack)[key]
        gaps[key] = f"{name} on Model{'s' * (len(short) > 1)} {models}"
numbers["NoiseMissingRows"] = (designed - len(table), "{:d}")
numbers["NoiseMissing"] = ("; ".join(gaps.values()) or "none", "{}")
record_macros(numbers, source="09_noise", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# **What the figure shows.** Read each panel from left to right: how much reward each
# strategy gives up as its information (left) or its control (right) gets worse. The
# dotted green line is the CEsc rule that ignores the noise; the solid one is CEsc re-tuned
# under it. The gap between them is the value of knowing the noise is there. The optimum
# (black) is exact on the right; on the left it is only the certainty-equivalent policy, so
# a strategy above it is not impossible there: it filters, or it is more cautious, where
# the certainty-equivalent policy takes the estimate at face value.
#
# ## Exercises
#
# 1. Re-tune CEsc on Model 1 under $s_m = 0.3$ with `pc.tune` and compare its escapement with
#    the noiseless one. Explain the direction of the change from the formula for the true
#    stock left, $E\,N/\hat N$.
# 2. Show that measurement noise changes nothing for CMort: evaluate the tuned CMort of
#    Model 1 with and without $s_m = 0.3$ on the same episodes.
# 3. Implementation error is unbiased in $M$. Is the catch unbiased too? Compute the mean
#    realised mortality for an aimed $M = 0.9$ under $s_i = 0.3$ and explain.

# %% [markdown] tags=["solution"]
# **1.** The re-tuned escapement is higher: with $\hat N$ above $N$ the rule leaves less
# than $E$, and near the tipping point too little left is far costlier than too much.

# %% tags=["solution"]
m1_noisy = pc.make_model("model1", obs_noise=0.3)
for name, spec in (("without noise", pc.make_model("model1")), ("s_m = 0.3", m1_noisy)):
    t = pc.tune(spec, "cesc", episodes=50, seed=seed, n_jobs=1)
    print(f"CEsc tuned {name}: E = {t.best[0]:.2f}, mean reward {t.best_row['mean_reward']:.3f}")

# %% [markdown] tags=["solution"]
# **2.** Identical: CMort never looks at the state, and the growth shocks are common.

# %% tags=["solution"]
cm = CMort([0.1])
a = pc.evaluate("model1", {"CMort": cm}, 200, seed=seed + 1).summary["mean_reward"].iloc[0]
b = pc.evaluate(m1_noisy, {"CMort": cm}, 200, seed=seed + 1).summary["mean_reward"].iloc[0]
print(f"CMort without noise {a:.6f}, with s_m = 0.3 {b:.6f}, equal: {a == b}")

# %% [markdown] tags=["solution"]
# **3.** No: the clip at 1 cuts the upper tail, so the realised mortality is below the aim
# when the aim is high (and the catch with it); for small aims the bias is negligible.

# %% tags=["solution"]
draws = np.random.default_rng(1).standard_normal(50_000)
for aim in (0.2, 0.9):
    got = np.mean([realised_mortality(aim, 0.3, v) for v in draws])
    print(f"aim {aim}: mean realised {got:.4f}")
