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
import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from IPython.display import display

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.clock import CLOCKS, clock_inputs
from pdgc_core.core.models import MODEL_KEYS, make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.core.streams import Stream
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.publish.sweeps import dp_values
from pdgc_core.publish.sweeps.learners import (
    against_study,
    learners_table,
    plot_learner_curves,
    plot_learners,
)
from pdgc_core.publish.sweeps.screen import budgets_of, plot_screen, screen_table
from pdgc_core.publish.sweeps.tuning import plot_tuning, tuning_table
from pdgc_core.strategies.endgame import end_game, tune_end_game
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.policies import CEsc, parse_policy
from pdgc_core.study.agents import require_rl
from pdgc_core.study.classical import classical_policies, tuned_policies
from pdgc_core.study.optimum import gap_by_year, profile_grid, shape_vs_time, solve_cached
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.learners import load_learners
from pdgc_core.study.sweeps.screen import load_screen
from pdgc_core.utils.paths import repo_root
from pdgc_core.utils.paths import runs_dir as runs_folder

require_rl("This notebook (agents trained, tuned and shipped)")
import torch

torch.set_num_threads(1)
prof = get_profile(profile)
figs = notebook_figures(figures_dir)
runs = runs_folder(runs_dir)
rows_dir = repo_root() / "figures"
optimum = dp_values()
numbers = {}  # the paper's macros of this chapter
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
# ## Training to convergence, by hand
#
# The loop the package runs, written out with stable-baselines3's PPO on our batched
# `FisheryVecEnv` (Model 3, 256 fisheries stepped together): learn a chunk of steps, score the
# current actor on held-out episodes, ask the rule, stop or go on. A cap ends the loop in any
# case; a run that reaches it has not converged and says so. (SB3's PPO starts with an
# exploration noise of 1 in the action, half the whole range of mortalities; a smaller one,
# `log_std_init=-1.5`, keeps the first policies from crashing the stocks.)

# %%
from stable_baselines3 import PPO

from pdgc_core.rl.algos.models import live_agent
from pdgc_core.rl.train import plateaued
from pdgc_core.rl.vecenv import FisheryVecEnv

spec3 = make_model("model3")
chunk = {"smoke": 2_048, "quick": 32_768}.get(prof.name, 65_536)
cap, n_check = 12 * chunk, (20 if prof.name == "smoke" else 200)
checks = episode_seeds(seed, n_check, stream=Stream.HELD_OUT)
agent = PPO(
    "MlpPolicy", FisheryVecEnv(spec3, 256, seed=seed), n_steps=32, batch_size=2048, n_epochs=5,
    learning_rate=1e-3, policy_kwargs={"log_std_init": -1.5}, seed=seed, device="cpu", verbose=0,
)  # fmt: skip
means, widths, cpu0 = [], [], time.process_time()
while agent.num_timesteps < cap and not plateaued(means, widths):
    agent.learn(chunk, reset_num_timesteps=False)
    r = rollout(spec3, live_agent("ppo", agent, spec3), checks).reward
    means.append(float(r.mean()))
    widths.append(float(1.96 * r.std(ddof=1) / np.sqrt(r.size)))
stopped = "converged" if plateaued(means, widths) else "stopped at the cap, not converged"
print(f"by hand: {agent.num_timesteps:,} steps, {time.process_time() - cpu0:.0f} CPU-s, {stopped}")
print("held-out means:", np.round(means, 2))

# %% [markdown]
# The package's `train` is this loop with the rest a long run needs: the default preset (with
# observation and reward normalisation), the kept agent (the best check's), the curve saved
# beside it, checkpoints and resume. `converge=True` turns the rule on; `steps` is the cap.

# %%
from pdgc_core.rl import TrainSettings, train

with tempfile.TemporaryDirectory() as tmp:
    how = TrainSettings(cap, seed, eval_every=chunk, eval_episodes=n_check, converge=True)
    result = train(spec3, how, Path(tmp) / "agent")
print(
    f"package: {result.steps:,} steps, converged {result.converged}, best held-out "
    f"{result.best_eval_reward:.2f} at {result.best_steps:,} steps"
)
display(result.curve[["steps", "eval_mean_reward"]].round(2).T)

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
screened = screen_table(screen.table, optimum, budgets)
display(screened.round(3))
plotting.save_table(
    screened, "table_screen", figs,
    caption="Each algorithm's best held-out mean within equal CPU budgets, as a fraction of the DP value.",
)  # fmt: skip
fig = plot_screen(screen.table, optimum, budgets)
plotting.save_figure(fig, "fig_screen", figs)


# %% [markdown]
# **What it shows.** At equal CPU time PPO is ahead on both models. On Model 4 (one seed,
# held-out best within 400 CPU-s) PPO reaches 0.97 of the DP value; the best off-policy
# variants, SAC with 256 environments or updating every fourth VecEnv step, reach 0.96 after
# a slow start, TQC 0.92 and TD3 never leaves a collapsing policy. SAC's knobs move it by a
# few hundredths, not past PPO: PPO runs about 58,000 environment steps per CPU second here,
# SAC 340 to 1,400. On Model 1 every off-policy learner pushes the stock over its tipping
# point early and never learns to fish again.

# %% [markdown]
# ## To convergence, with and without the end game, across seeds
#
# `pdgc learners --out figures/learners --models model1 model4 --seeds 0-2` trains each
# variant to convergence, tunes its end game on held-out episodes and scores both on 1000
# evaluation episodes that neither training nor tuning saw.

# %%
learners = load_learners(rows_dir / "learners")
summary, better = learners_table(learners.table, optimum)
clocks = summary[~summary["variant"].str.startswith("ppo-robust")]
display(clocks.round(3))
plotting.save_table(
    clocks, "table_learners", figs,
    caption="PPO trained to convergence with each time input or with the model's tuned settings, across training seeds: the "
    "across-seed mean honest reward [95 \\% CI] on 1000 evaluation episodes, its fraction of the "
    "DP value, survival, steps and training CPU seconds per agent, alone and with its tuned end game.",
)  # fmt: skip
fig = plot_learners(clocks)
plotting.save_figure(fig, "fig_learners", figs)

# %% [markdown]
# Which time input wins? Each variant against the same 200-year training without a clock
# (`ppo-truncated`) and against PPO as shipped (untruncated training episodes), as the
# probability that a random seed of one beats a random seed of the other (1000 paired
# evaluation episodes, seeds and episodes resampled).

# %%
pairs = better[~better["policy"].str.startswith("ppo-robust")]
display(pairs.round(3))
vs_plain = pairs[
    (pairs["over"] == "ppo-truncated") & pairs["policy"].isin(["ppo-fraction", "ppo-left", "ppo-last3"])
]
display(vs_plain.pivot(index="policy", columns="Model", values="probability").round(2))


# %% [markdown]
# **What it shows.** On Model 1 a clock that marks the last years (`1/(T - t)` or the
# one-hot) lets PPO learn the final-year sell-off by itself, and every seed beats the same
# training without a clock. On Model 4 every clock beats the same 200-year training without
# one, but untruncated training (the shipped agents' way, where the clock cannot help) is
# better still: the clocked agents fish harder as the horizon nears and lose more episodes to
# a near-extinction (survival about 0.77 against 0.97). The end-game rule gives any agent the
# sell-off without that cost.

# %% [markdown]
# **The learning curves.** Each seed's held-out curve against training steps; a cross marks
# a run that reached the cap without converging. Most runs stop at the sixth check or soon
# after: the curve is flat by then.

# %%
fig = plot_learner_curves(
    learners.table, optimum, ["ppo", "ppo-truncated", "ppo-left", "ppo-last3", "ppo-tuned"]
)
plotting.save_figure(fig, "fig_learner_curves", figs)

# %% [markdown]
# ## Tuning with Optuna
#
# `pdgc tune-agent MODEL --trials 30 --steps 1000000 --fix n_envs=256` searches PPO's
# settings (net size, activation, learning rate and its schedule, rollout length, passes,
# $\gamma$, GAE $\lambda$, clipping, entropy, initial exploration) with the TPE sampler; each
# trial trains 1 M steps and is scored on held-out episodes (seed stream 2), and the median
# pruner stops a trial whose curve falls below the median of the finished ones. The study
# files are committed; this cell only reads them.

# %%
studies = {m: rows_dir / "agents" / f"tune-{m}.db" for m in MODEL_KEYS}
studies = {m: p for m, p in studies.items() if p.is_file()}
tuning = tuning_table(studies, optimum)
display(tuning.round(4))
plotting.save_table(
    tuning, "table_tuning", figs,
    caption="The Optuna study of each model: trials (complete, pruned), CPU hours, the best "
    "trial's held-out mean and its fraction of the DP value, and its settings.",
)  # fmt: skip
fig = plot_tuning(studies, optimum)
plotting.save_figure(fig, "fig_tuning", figs)


# %% [markdown]
# **What it shows, and a caution.** The best trial of each study scores above the default
# preset's 1 M-step runs on held-out episodes. But a trial's objective is the best of its ten
# checks, each a mean of 200 episodes, and the study keeps the best of 30 trials: a maximum of
# noisy estimates, biased upward. On Model 1, where one episode's reward varies most, the best
# trial's held-out mean is above the DP value itself. Trained again to convergence and scored
# on the 1000 evaluation episodes, its settings do no better than the same clock with the
# default preset (the table of the learners above: `ppo-tuned` against `ppo-last3`). On
# Models 2, 3 and 4 the tuned settings hold up: they beat the default preset across seeds.
# A study's best value is a selection, not a measurement; the measurement is the retrained
# agent on episodes the study never saw.
# %% [markdown]
# ## The best agents, shipped
#
# The best variant of each model, trained to convergence for 5 seeds, is shipped with the
# package as `agent:pretrained@0` ... `@4` (`agent:pretrained`: the median seed), each with
# its tuned end-game rule. Beside it, the study's PPO agents (`ppo:pretrained@S`, 1.2 M
# steps), on the same 1000 evaluation episodes.

# %%
from pdgc_core.rl.pretrained import pretrained_seeds
from pdgc_core.study.shipped_agents import load_shipped_agent, shipped_agents

cfg = learners.settings
shipped = {}
for m in MODEL_KEYS:
    with contextlib.suppress(FileNotFoundError):  # a model with no shipped agents yet
        shipped[m] = shipped_agents(m)["variant"]
study_rewards = {}
for m in shipped:
    ppo = {str(s): parse_policy(f"ppo:pretrained@{s}", m) for s in pretrained_seeds(m)}
    ev = evaluate(m, ppo, cfg.eval_episodes, seed=cfg.eval_seed)
    study_rewards[m] = np.array(
        [ev.episodes.loc[ev.episodes["policy"] == s, "score"].to_numpy() for s in ppo]
    )
# the optimum on the same episodes: its simulated mean is the fairest yardstick (the DP's own
# value carries the grid's error, -0.7 % to +0.8 % by model; notebook 7)
opt = {}
for m in shipped:
    opt[m] = solve_cached(m, *profile_grid(prof, m), runs)
sim_opt = {
    m: float(evaluate(m, {"opt": p}, cfg.eval_episodes, seed=cfg.eval_seed).summary["mean_reward"].iloc[0])
    for m, p in opt.items()
}
best, best_pairs = against_study(learners.table, shipped, study_rewards, optimum, sim_opt)
display(best.round(3))
display(best_pairs.round(3))
plotting.save_table(
    best, "table_best_agents", figs,
    caption="The best learned agent of each model (its variant; trained to convergence, seeds as "
    "given), alone and with its end game, beside the study's PPO agents: across-seed mean honest "
    "reward [95 \\% CI] on the same 1000 evaluation episodes, and its fraction of the DP value and "
    "of the optimal policy's simulated mean on those episodes.",
)  # fmt: skip

# %% [markdown]
# ## Does smoothing still cost?
#
# The study smoothed each PPO agent with a Gaussian process over the states its episodes
# visit (App. C, `fit_gp`), and found that the smooth policy scores about as well. Is that
# still so for agents trained to convergence? The converged PPO agents of the learners study
# (untruncated episodes, no clock: the study's kind of agent, 3 seeds) are smoothed on the
# study's grids and scored beside the study's own PPO and PPO+GP on the same evaluation
# episodes (200 of the learners' evaluation episodes under the paper profile: a GP policy
# is slow to act). (A time-aware agent's policy has the year as one more input, and what it does
# with it is concentrated in the last few years: a GP over the population states with the
# study's windows has nothing to say there, so it is not smoothed.)

# %%
from pdgc_core.rl.algos.agent import load_agent
from pdgc_core.rl.gp import fit_gp
from pdgc_core.study.across_seeds import across_seeds
from pdgc_core.study.sweeps.learners import task_key

grids = {"n_axis": prof.stability.gp_axis, "n_window": prof.stability.gp_window}
n_smooth = 200 if prof.name.startswith("paper") else prof.eval_episodes  # a GP acts slowly: 200 episodes
smooth_lines, smooth_pairs = [], []
for m in sorted(set(learners.table["model"])):
    rows = learners.table[(learners.table["model"] == m) & (learners.table["variant"] == "ppo")]
    if rows.empty:
        continue
    policies = {}
    for s in rows["seed"]:
        agent = load_agent(rows_dir / "learners" / "agents" / task_key(m, "ppo", int(s)))
        policies[f"converged PPO@{s}"] = agent
        policies[f"converged PPO+GP@{s}"] = fit_gp(m, agent, int(s), prof.gp_episodes, **grids)[0]
    for s in pretrained_seeds(m):
        policies[f"study PPO@{s}"] = parse_policy(f"ppo:pretrained@{s}", m)
        policies[f"study PPO+GP@{s}"] = parse_policy(f"gp:pretrained@{s}", m)
    ev = evaluate(m, policies, n_smooth, seed=cfg.eval_seed)
    per = ev.episodes.assign(kind=ev.episodes["policy"].str.split("@").str[0])
    scores = {
        k: np.array([g["score"].to_numpy() for _, g in part.groupby("policy")])
        for k, part in per.groupby("kind")
    }
    pairs = [("converged PPO+GP", "converged PPO"), ("study PPO+GP", "study PPO")]
    across, better = across_seeds(scores, improve=pairs)
    for _, a in across.iterrows():
        smooth_lines.append(
            {
                "Model": make_model(m).name, "policy": a["policy"], "seeds": int(a["runs"]), "mean": a["mean"],
                "ci_low": a["mean_ci_low"], "ci_high": a["mean_ci_high"],
                "fraction_of_optimum": a["mean"] / optimum[m],
            }
        )  # fmt: skip
    smooth_pairs.append(better.assign(Model=make_model(m).name))
smoothing = pd.DataFrame(smooth_lines)
display(smoothing.round(3))
display(pd.concat(smooth_pairs, ignore_index=True).round(3))
plotting.save_table(
    smoothing, "table_smoothing", figs,
    caption="PPO and its GP smoothing, for agents trained to convergence and for the study's "
    "agents: across-seed mean honest reward [95 \\% CI] on the same evaluation episodes.",
)  # fmt: skip


# %% [markdown]
# **What it shows.** Smoothing never helps a converged agent here, and it costs it more
# than it costs the study's agents: on Model 4 the smoothed policy gives up about three
# hundredths of the optimum against one for the study's agents, and the probability that the
# smoothed policy beats its agent is near zero. One reading: a converged policy has more
# structure for the smoother to flatten. The study's finding that smoothing costs little
# holds for rough agents.

# %% [markdown]
# ## What the remaining gap is made of
#
# Along an episode the optimum's value-to-go $V_t$ splits a strategy's shortfall by year:
# the loss of year $t$ is $V_t(s_t) - r_t - V_{t+1}(s_{t+1})$, and the years add up to
# $V_0(s_0)$ minus the episode's reward (`gap_by_year`). Summed from the first year, the
# curve ends at the strategy's gap; a jump at the end is the final sell-off it missed.

# %%
years, gaps, shapes = [], [], {}
classical = tuned_policies(prof, seed, figs)
rich = {"model1": (1.0,), "model2": (0.9, 0.9, 0.3), "model3": (0.9, 0.9, 0.3), "model4": (0.9, 0.9, 0.3)}
for m in (k for k in rich if k in shipped):
    agent, with_end = load_shipped_agent(m), load_shipped_agent(m, end_game=True)
    policies = {
        "CEsc": classical_policies(m, classical[m])["CEsc"],
        "PPO": parse_policy("ppo:pretrained", m),
        "best agent": agent,
        "best agent + end game": with_end,
    }
    y, g = gap_by_year(opt[m], policies, prof.optimal.episodes, seed)
    years.append(y)
    gaps.append(g)
    shapes[make_model(m).name] = {
        "optimal": shape_vs_time(opt[m], rich[m]),
        "best agent": shape_vs_time(agent, rich[m]),
        "best agent + end game": shape_vs_time(with_end, rich[m]),
    }
years = pd.concat(years, ignore_index=True)
gaps = pd.concat(gaps, ignore_index=True)
display(gaps.round(3))
plotting.save_table(
    gaps, "table_gap_by_year", figs,
    caption="Each strategy's gap to the optimum (DP value-to-go minus realised reward, mean over "
    "the episodes), with the share of it lost in the final year and in the last ten years.",
)  # fmt: skip
fig = plotting.plot_gap_by_year(years, ["CEsc", "PPO", "best agent", "best agent + end game"])
plotting.save_figure(fig, "fig_gap_by_year", figs)


# %% [markdown]
# **What it shows.** CEsc loses steadily, year after year, on Model 4 (it cannot follow the
# predator or the drift); the learned agents lose little per year, and much of what they
# still miss comes in the final year, the sell-off. The end game removes that jump. What is
# left is spread thinly over the years, in the states the agents visit.

# %% [markdown]
# **The best agent's policy beside the optimum**, from a well-stocked state at every step
# (the projection of notebook 7's `fig_optimal_escapement_vs_time`).

# %%
fig = plotting.plot_policies_vs_time(shapes)
plotting.save_figure(fig, "fig_best_agent_vs_optimal", figs)

# %%
word = {"model1": "Mone", "model2": "Mtwo", "model3": "Mthree", "model4": "Mfour"}
for _, r in best.iterrows():
    key = word[make_model(r["Model"]).key]
    tag = {"study PPO": "Study", "best agent": "Best", "best agent + end game": "Bestend"}[r["policy"]]
    numbers[f"{key}{tag}frac"] = (100 * r["fraction_of_optimum"], "{:.1f}")
    numbers[f"{key}{tag}simfrac"] = (100 * r["fraction_of_simulated"], "{:.1f}")
    numbers[f"{key}{tag}reward"] = (r["mean"], "{:.2f}")
for _, r in gaps.iterrows():
    key = word[r["model"]]
    tag = {"CEsc": "CEsc", "PPO": "Study", "best agent": "Best", "best agent + end game": "Bestend"}[
        r["policy"]
    ]
    numbers[f"{key}{tag}finalshare"] = (100 * r["final_share"], "{:.0f}")
for _, r in tuning.iterrows():
    key = word[make_model(r["Model"]).key]
    numbers[f"{key}Tunetrials"] = (r["trials"], "{:d}")
    numbers[f"{key}Tunefrac"] = (100 * r["fraction_of_optimum"], "{:.1f}")
    numbers[f"{key}Tunecpuh"] = (r["cpu_h"], "{:.2f}")
for _, r in clocks.iterrows():
    key = word[make_model(r["Model"]).key]
    name = {"ppo": "Plain", "ppo-truncated": "Truncated", "ppo-fraction": "Fraction", "ppo-left": "Left"}.get(
        r["variant"], "Lastthree" if r["variant"] == "ppo-last3" else "Tuned"
    )
    numbers[f"{key}Clock{name}{'end' if r['end_game'] else ''}frac"] = (
        100 * r["fraction_of_optimum"],
        "{:.1f}",
    )
for _, r in smoothing.iterrows():
    key = word[make_model(r["Model"]).key]
    tag = {
        "converged PPO": "Conv",
        "converged PPO+GP": "Convgp",
        "study PPO": "Studyppo",
        "study PPO+GP": "Studygp",
    }
    numbers[f"{key}{tag[r['policy']]}reward"] = (r["mean"], "{:.2f}")
screen_word = {
    "ppo": "PPO",
    "sac": "SAC",
    "sac-256": "SACwide",
    "td3": "TDthree",
    "tqc": "TQC",
    "tqc-256": "TQCwide",
}
screen_word["recurrent-ppo"] = "RecurrentPPO"
for _, r in screened[screened["budget"] == max(budgets)].iterrows():
    if r["variant"] in screen_word:
        key = word[make_model(r["Model"]).key]
        numbers[f"{key}Screen{screen_word[r['variant']]}frac"] = (100 * r["fraction_of_optimum"], "{:.0f}")
clock_word = {"ppo-fraction": "Fraction", "ppo-left": "Left", "ppo-last3": "Lastthree"}
for _, r in vs_plain.iterrows():
    numbers[f"{word[make_model(r['Model']).key]}Clock{clock_word[r['policy']]}prob"] = (
        r["probability"],
        "{:.2f}",
    )
record_macros(numbers, source="08_learning", figures_dir=figs, profile=prof.name, seed=seed)

# %% [markdown]
# ## Exercises
#
# 1. Run the convergence rule on a curve that rises slowly and steadily. How many checks
#    does it need before it can stop, and why can it never stop earlier than the sixth?
# 2. The end game on Model 4 fishes both X and Y down in the final year. Tune it for the
#    study's PPO agent (`ppo:pretrained`) and compare its levels with the optimal
#    escapement in the final year.
# 3. Which of PPO's settings mattered in the Model 4 tuning study? Ask Optuna for the
#    importance of each parameter, and compare the best trial's settings with the default
#    preset's.

# %% [markdown] tags=["solution"]
# ### Solution 1: a slowly rising curve
#
# The rule compares the best of the last third of the checks with the best before it, and
# needs six checks first (`MIN_EVALS`, so that a third is at least two checks). A curve that
# keeps rising has its best in the last third at every check, so the rule lets it run to the
# cap; once it flattens, the last third stops beating the earlier best by more than the
# half-width, and the run stops.

# %% tags=["solution"]
from pdgc_core.rl.train import MIN_EVALS

slow = list(50 + 0.5 * np.arange(30))  # rises by half a unit per check, a half-width of 1
stops = [n for n in range(1, 31) if plateaued(slow[:n], [1.0] * n)]
print(f"MIN_EVALS = {MIN_EVALS}; the slowly rising curve stops at check {stops[0] if stops else None}")
bent = slow[:10] + [slow[9]] * 20  # rises for 10 checks, then flat
print("rising then flat: stops at check", next(n for n in range(1, 31) if plateaued(bent[:n], [1.0] * n)))

# %% [markdown] tags=["solution"]
# ### Solution 2: the end game of Model 4
#
# The tuned levels sit near the lowest escapement from which the stocks still clear the
# near-extinction threshold after a year's growth, as the optimum's final-year escapement
# does: nothing comes after the last year.

# %% tags=["solution"]
ppo4 = parse_policy("ppo:pretrained", "model4")
end4 = tune_end_game("model4", ppo4, grid=21, episodes=prof.eval_episodes, seed=seed)
print("tuned final-year escapement (X, Y):", np.round(end4.escapement, 3), f"gain {end4.gain:+.2f}")
if "Model 4" in shapes:
    last_year = shapes["Model 4"]["optimal"].iloc[-1]
    print("optimal escapement at t = 199 from (0.9, 0.9, 0.3):", last_year[["E_X", "E_Y"]].round(3).tolist())

# %% [markdown] tags=["solution"]
# ### Solution 3: what mattered in the tuning
#
# Optuna's fANOVA importances attribute the variance of the trials' scores to each
# parameter; with 30 trials they are rough, but they tell which knobs to fix in a larger study.

# %% tags=["solution"]
import optuna

optuna.logging.set_verbosity(optuna.logging.WARNING)
if "model4" in studies:
    storage = f"sqlite:///{studies['model4']}"
    study4 = optuna.load_study(study_name=optuna.get_all_study_names(storage)[0], storage=storage)
    if len(study4.get_trials(states=(optuna.trial.TrialState.COMPLETE,))) >= 2:
        fanova = optuna.importance.FanovaImportanceEvaluator(seed=seed)
        importance = optuna.importance.get_param_importances(study4, evaluator=fanova)
        display(pd.Series(importance, name="importance").round(3).to_frame())
    print("best trial's settings:", study4.best_trial.params)
