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
from pdgc_core.study.across_seeds import across_seeds
from pdgc_core.study.agents import rl_status
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.learners import learner_scores, load_learners
from pdgc_core.study.sweeps.noise import (
    LABELS,
    NoiseSettings,
    load_noise,
    noise_levels,
    noise_sweep,
    same_as_learners,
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
#   per step on two cores). Each learned task trains three agents (training seeds 0, 1, 2),
#   each until its held-out learning curve has plateaued, by the convergence rule of
#   notebook 8 (a cap of 20 M steps); its row is the across-seed mean, with an interval over
#   seeds and episodes;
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
        converge=False, train_seeds=1,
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
rows = load_noise(rows_dir)
if rows.left_out:
    print(f"{len(rows.left_out)} row(s) left out (another sweep's or damaged): {sorted(rows.left_out)[:3]}")
table, sweep_settings = summarise_noise(rows.table), rows.settings
stack = sweep_settings.stack  # the estimates the filtering PPO sees (4)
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
# ## The learners, trained to convergence
#
# A learned row speaks of the learner only if its training had ended. Each PPO run stops
# where its held-out curve stops rising (notebook 8's rule: a check on 500 held-out episodes
# every 0.5 M steps; converged once the best of the last third of the checks is no higher
# than the best before them plus that check's 95 % half-width; a cap of 20 M steps). The
# row keeps each seed's steps and whether it converged; a run stopped by the cap would be
# drawn hollow in the figure and marked in the table.

# %%
learned = table[table["strategy"].isin(["ppo", "ppo_stack"])]
if "seed_train_steps" in learned and learned["seed_train_steps"].notna().all():
    runs = pd.DataFrame(
        [
            {"strategy": r.strategy, "steps": st, "converged": ok}
            for r in learned.itertuples()
            for st, ok in zip(r.seed_train_steps, r.seed_converged, strict=True)
        ]
    )
    budget = runs.groupby("strategy").agg(
        runs=("steps", "size"), converged=("converged", "sum"), min_M=("steps", "min"), median_M=("steps", "median"),
        max_M=("steps", "max"),
    )  # fmt: skip
    budget[["min_M", "median_M", "max_M"]] /= 1e6
    budget["CPU_hours"] = learned.groupby("strategy")["cpu_seconds"].sum() / 3600
    display(budget.round(2))
else:
    runs = pd.DataFrame(columns=["strategy", "steps", "converged"])
    print(
        "the learned rows here were trained to a fixed budget:", sorted(set(learned.get("train_steps", [])))
    )

# %% [markdown]
# **The same PPO as notebook 8's.** Without noise a PPO task trains what the learners study
# of notebook 8 trains as its PPO: one training loop, the same settings, the same seeds. So
# the sweep's three agents must be the learners' agents of seeds 0, 1 and 2: the same
# number of steps, and the same mean on the sweep's episodes when the learners' kept agents
# are scored there again. On another CPU the policy network's last bits move, and the means
# with them by about $10^{-8}$ of their size; agents of two training seeds differ by more
# than $10^{-3}$, so the check below cannot mistake one for the other.

# %%
learners_dir = repo_root() / "figures" / "learners"
same = pd.DataFrame()
trained_alike = sweep_settings.converge and sweep_settings.train_seeds > 1  # as the learners study trains
if prof.name != "smoke" and not missing_rl and trained_alike and (learners_dir / "agents").is_dir():
    same = same_as_learners(table, learners_dir, sweep_settings)
    display(same)
    assert (same["sweep_steps"] == same["learners_steps"]).all(), "other agents than the learners'"
    assert same["relative_difference"].max() < 1e-6, "other agents than the learners'"
    # the learners' PPO of all their seeds, on their own evaluation episodes (notebook 8)
    kept = learner_scores(load_learners(learners_dir).table)
    learners_ppo = across_seeds({m: kept[(m, "ppo")] for m in ("model3", "model4")})[0].set_index("policy")
    display(learners_ppo[["runs", "mean", "mean_ci_low", "mean_ci_high"]].round(2))
    for model in ("model3", "model4"):
        row, a = (
            table.set_index(["model", "obs_noise", "impl_noise", "strategy"]).loc[(model, 0, 0, "ppo")],
            learners_ppo.loc[model],
        )
        print(
            f"{model} without noise: the sweep's PPO {row['mean_reward']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}] "
            f"({len(row['seed_means'])} seeds, its episodes); the learners' {a['mean']:.2f} "
            f"[{a['mean_ci_low']:.2f}, {a['mean_ci_high']:.2f}] ({a['runs']} seeds, theirs)"
        )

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
# Model 1 at the strongest measurement error in the table: each strategy's mean reward
high = float(table.loc[table["impl_noise"] == 0, "obs_noise"].max())
at_high = table[(table["model"] == "model1") & (table["obs_noise"] == high) & (table["impl_noise"] == 0)]
at_high = at_high.set_index("strategy")["mean_reward"]
numbers["NoiseHighLevel"] = (high, "{:g}")
for key, macro in (
    ("cesc", "CEsc"), ("precautionary", "Prec"), ("ppo", "PPO"), ("ppo_stack", "Stack"), ("optimal", "Opt"),
):  # fmt: skip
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


def one_decimal(value: float) -> tuple[object, str]:
    """A macro's number to one decimal, or "n/a" where the table has no row for it."""
    return (value, "{:.1f}") if np.isfinite(value) else ("n/a", "{}")


# the learners' budget: training seeds, runs that converged, their steps (millions)
numbers["NoisePPOSeeds"] = (int(sweep_settings.train_seeds), "{:d}")
numbers["NoisePPORuns"] = (len(runs), "{:d}")
numbers["NoisePPOConverged"] = (int(runs["converged"].sum()), "{:d}")
numbers["NoisePPOAllConverged"] = (int(len(runs) > 0 and bool(runs["converged"].all())), "{:d}")
numbers["NoisePPOCap"] = (sweep_settings.train_steps / 1e6, "{:g}")
for name, q in (("Low", 0.0), ("Median", 0.5), ("High", 1.0)):
    got = float(runs["steps"].quantile(q)) / 1e6 if len(runs) else np.nan
    numbers[f"NoisePPOSteps{name}"] = one_decimal(got)
# without noise: PPO against CMort and the optimum, and the learners' PPO (the same agents)
zero = table[(table["obs_noise"] == 0) & (table["impl_noise"] == 0)].set_index(["model", "strategy"])
for model, word in (("model3", "Mthree"), ("model4", "Mfour")):
    for key, macro in (("ppo", "PPO"), ("cmort", "CMort"), ("optimal", "Opt")):
        got = float(zero["mean_reward"].get((model, key), np.nan))
        numbers[f"NoiseZero{word}{macro}"] = one_decimal(got)
    for end in ("low", "high"):
        got = float(zero[f"ci_{end}"].get((model, "ppo"), np.nan))
        numbers[f"NoiseZero{word}PPO{end.title()}"] = one_decimal(got)
    for stat, name in (("mean", ""), ("mean_ci_low", "Low"), ("mean_ci_high", "High")):
        got = float(learners_ppo.loc[model, stat]) if len(same) else np.nan
        numbers[f"NoiseLearners{word}PPO{name}"] = one_decimal(got)
numbers["NoiseLearnersPPOSeeds"] = (int(learners_ppo["runs"].min()) if len(same) else 0, "{:d}")
worst = float(same["relative_difference"].max()) if len(same) else np.nan
numbers["NoiseSameAgents"] = (int(len(same) > 0), "{:d}")
numbers["NoiseSameAgentsDigits"] = (int(np.floor(-np.log10(max(worst, 1e-16)))) if len(same) else 0, "{:d}")
# measurement error: from which level the learner beats the certainty-equivalent DP (its
# interval above the DP's mean), and what the strongest error of each kind costs PPO
for model, word in (("model3", "Mthree"), ("model4", "Mfour")):
    part = table[(table["model"] == model) & (table["impl_noise"] == 0)].set_index(["strategy", "obs_noise"])
    above = [
        m
        for m in sorted(set(table["obs_noise"]))
        if ("ppo", m) in part.index
        and ("optimal", m) in part.index
        and part.loc[("ppo", m), "ci_low"] > part.loc[("optimal", m), "mean_reward"]
    ]
    numbers[f"NoisePPOAbove{word}"] = (int(bool(above)), "{:d}")
    numbers[f"NoisePPOAbove{word}From"] = (min(above), "{:g}") if above else ("n/a", "{}")
    for key, macro in (("ppo", "PPO"), ("optimal", "Opt")):
        got = float(part["mean_reward"].get((key, high), np.nan))
        numbers[f"NoiseHigh{word}{macro}"] = one_decimal(got)
    ppo = table[(table["model"] == model) & (table["strategy"] == "ppo")].set_index(
        ["obs_noise", "impl_noise"]
    )
    for name, level in (("Obs", (high, 0.0)), ("Impl", (0.0, strong))):
        got = float(ppo["loss"].get(level, np.nan))
        numbers[f"NoisePPO{name}Loss{word}"] = one_decimal(got)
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
# On Models 3 and 4 that is what happens. The DP's line falls steeply on the left, the
# learners' lines hardly move: from $s_m = 0.2$ on, PPO trained on the estimates scores above
# the certainty-equivalent policy. A policy that takes each estimate at face value fishes
# hard in every year whose estimate is high; the learner has seen, in training, how far the
# estimates can be trusted. The gap is a lower bound on what solving the POMDP would add to
# the certainty-equivalent policy. On the right the DP is exact and stays on top, and
# implementation error costs the learners more than measurement error of the same size.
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
