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
# # 3. Reinforcement learning: fishing rules learned from simulation
#
# **The question.** CMort and CEsc are rules with one number per fishery. Could a rule that
# looks at the whole state of the ecosystem (all three species) do better, and can we find
# one without solving the model's equations? Reinforcement learning (RL) searches for such a
# rule by trial and error in a simulator: an *agent* chooses actions, the *environment*
# (our fishery model) answers with a new state and a reward, and the agent adjusts its
# behaviour to collect more reward.
#
# ## The fishery as a Markov decision process
#
# A Markov decision process (MDP) is given by
# - a state space $\mathcal S$ (the populations $N_t$),
# - an action space $\mathcal A$ (the mortalities $M_X$, and $M_Y$ in Models 3-4),
# - a transition law $T(N_{t+1} \mid N_t, a_t, t)$ (one year of harvest and growth, with noise),
# - a reward $r(N_t, a_t, t)$ (the biomass caught, and a penalty at a near-extinction),
# - a distribution $d(N_0)$ of starting states, and a discount factor $\gamma \in [0, 1]$.
#
# A *policy* $\pi(a \mid N)$ says which action to take in each state. Following it from a
# random start produces a path $\tau = (N_0, a_0, N_1, a_1, \ldots)$, and RL looks for the
# policy with the largest expected discounted return
# $$ J(\pi) = \mathbb E_{\tau \sim \pi}\Big[\sum_{t} \gamma^t\, r(N_t, a_t, t)\Big]. $$
# The discount $\gamma < 1$ makes the agent care mostly about the next
# $\sim 1/(1-\gamma)$ years, which steadies learning; the strategies are always *scored* by
# the undiscounted total reward of an episode.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import time

import pandas as pd
from IPython.display import display

from pdgc_core import evaluate
from pdgc_core.core.models import MODEL_KEYS
from pdgc_core.publish import plotting
from pdgc_core.publish.outputs import notebook_figures
from pdgc_core.study.agents import RLUnavailable, rl_status
from pdgc_core.study.classical import classical_policies, tuned_policies
from pdgc_core.study.model_tables import mdp_table
from pdgc_core.study.profiles import get_profile

prof = get_profile(profile)
figs = notebook_figures(figures_dir)

# %% [markdown]
# The four MDPs differ only in the state (one or three species) and the action (one or two
# mortalities). The agent sees the populations divided by 4, so that its input lies in
# $[0, 1]$; the reward is the catch, and an episode that reaches a near-extinction ends at
# once with a penalty that is larger the earlier it happens.

# %%
mdp = mdp_table()
plotting.save_table(mdp, "table_mdp", figs, caption="The MDP of each model.")
display(mdp)

# %% [markdown]
# ## Deep RL and PPO
#
# The space of all policies is far too large to search directly (even a coarse table of
# 1000 bins per species would have $10^9$ entries for three species). Deep RL restricts the
# search to policies given by a small neural network $\pi_\theta$, here two hidden layers of
# 64 units that output a Gaussian distribution over actions, and improves $\theta$ by
# gradient ascent on $J$. The algorithm used in the study is *proximal policy optimisation*
# (PPO): it collects a batch of experience with the current policy, then takes several
# gradient steps on a surrogate objective whose probability ratio
# $\rho_t = \pi_\theta(a_t \mid N_t) / \pi_{\theta_\text{old}}(a_t \mid N_t)$ is clipped,
# $$ L(\theta) = \mathbb E_t\big[\min(\rho_t \hat A_t,\ \operatorname{clip}(\rho_t, 1-\epsilon, 1+\epsilon) \hat A_t)\big], $$
# so that one batch cannot move the policy too far ($\hat A_t$ estimates how much better the
# action was than usual). RL here is *model-free*: the agent never sees the equations, only
# the simulator's answers.
#
# The study trained PPO with Ray RLlib; pdgc uses stable-baselines3 (its settings, and the
# differences from the study's, are documented in `pdgc_core.rl.presets`). Under the
# `paper-retrain` profile (`make retrain`) the agents are trained here for the study's budgets (0.4 M steps for
# Model 1, 1.2 M for Models 3 and 4; Model 2 gets 2.4 M, twice the study's, with a learning
# rate that decays linearly to zero, because at 1.2 M its agents were still learning and with
# a constant rate one seed in five settled under CMort), during which episodes end only at a
# near-extinction;
# under the other profiles (`paper`, what `make` runs, among them) the agents shipped with
# pdgc, trained that way, are loaded.
#
# A trained agent is the outcome of one run of a noisy optimisation: another training seed
# (other initial weights, other exploration noise, other training episodes) gives another
# agent. The study's claim is about the method, so every model gets one agent per training
# seed (five: 0-4), trained as independent tasks (in parallel, resumable), and each is
# smoothed into its PPO+GP policy right away.

# %% [markdown]
# ## PPO once by hand: stable-baselines3 on the gymnasium environment
#
# Before the study's trainer, the plain recipe on Model 1. Each round of PPO
#
# 1. plays the current policy $\pi_{\theta_\text{old}}$ (with exploration noise) for a batch
#    of steps and stores the states, actions and rewards;
# 2. scores each step by an advantage estimate (generalised advantage estimation),
#    $\hat A_t = \sum_{k \ge 0} (\gamma\lambda)^k \delta_{t+k}$ with
#    $\delta_t = r_t + \gamma V(N_{t+1}) - V(N_t)$, where $V$ is a second network that
#    learns the expected return of a state;
# 3. takes a few passes of minibatch gradient steps on the clipped objective $L(\theta)$
#    above (plus a value-fitting term), then starts again from 1.
#
# stable-baselines3 does all three in `PPO(...).learn(steps)`. Its environment is ours: the
# gymnasium registration `pdgc/Model1-v0`, with the action rescaled to $[-1, 1]$ (what a
# Gaussian policy centred at zero expects; $M = (a + 1)/2$). A couple of thousand steps
# (one round at the `smoke` profile, five otherwise) is far too little to learn a good
# rule; the point is the recipe.

# %%
why_not = rl_status()
if why_not:
    print(f"PPO is not available here: {why_not}; the plain example is skipped.")
else:
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import PPO

    env = gym.wrappers.RescaleAction(gym.make("pdgc/Model1-v0"), np.float32(-1), np.float32(1))
    raw_steps = 2_048 if prof.name == "smoke" else 5 * 2_048  # PPO's default round: 2048 steps
    agent = PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0)
    agent.learn(raw_steps)
    print(f"learned for {agent.num_timesteps:,} steps")

# %% [markdown]
# To score the agent we play it by hand, with its deterministic action (the mean of its
# Gaussian), on the evaluation seeds of the study: one 200-year episode per seed.

# %%
if not why_not:
    from pdgc_core import episode_seeds

    check_seeds = episode_seeds(seed, prof.eval_episodes)
    by_hand = []
    for s in check_seeds:
        obs, _ = env.reset(seed=s)
        total, done = 0.0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        by_hand.append(total)
    print(f"mean reward by hand over {len(by_hand)} episodes: {np.mean(by_hand):.3f}")

# %% [markdown]
# The package never steps episodes one at a time: `AgentPolicy` reads the agent's actor
# network and maps populations to mortalities for a whole batch of episodes at once, and
# `simulate` and `evaluate` run it on the batched simulator. Same seeds, same weather, so
# the episodes must come out the same as the gymnasium loop's:

# %%
if not why_not:
    from pdgc_core import simulate
    from pdgc_core.rl import AgentPolicy
    from pdgc_core.rl.algos.agent import ppo_layers

    actor = ppo_layers(agent.policy.state_dict())  # SB3's actor network as plain layers
    as_policy = AgentPolicy(actor, env.unwrapped.spec_model, {"algo": "ppo"})
    batched = simulate("model1", as_policy, seeds=check_seeds).episodes["reward"].to_numpy()
    assert np.allclose(batched, by_hand, rtol=1e-6, atol=1e-6), "gymnasium and the batched engine disagree"
    print(f"the batched simulator agrees: largest difference {np.abs(batched - by_hand).max():.1e}")

# %% [markdown]
# The study's trainer (`pdgc_core.rl.train`) runs this same PPO of stable-baselines3, with
# the study's settings, on `FisheryVecEnv`: many copies of the fishery stepped together as
# numpy arrays instead of one gymnasium environment at a time, checkpoints judged on
# held-out seeds, and the policy saved with its provenance. The agents below come from it.

# %%
reason = rl_status()
agents = {}
if reason:
    print(f"PPO is not available here: {reason}. The learning curves cannot be drawn.")
else:
    from pdgc_core.study import seed_tasks

    t0 = time.perf_counter()
    try:
        report = seed_tasks.prepare_seeds(prof, MODEL_KEYS, runs=runs_dir)
        for key in MODEL_KEYS:
            agents[key] = seed_tasks.seed_policies(key, prof, runs=runs_dir)["PPO"]
    except (RLUnavailable, FileNotFoundError) as err:
        print(f"The agents are not available: {err}")
    action = f"trained ({report})" if prof.train and agents else "found"
    print(
        f"agents {action}, {time.perf_counter() - t0:.0f} s: { ({k: sorted(v) for k, v in agents.items()}) }"
    )

# %% [markdown]
# ## Learning curves
#
# Each agent's progress file records, against the number of environment steps, the mean
# reward of deterministic 200-year evaluation episodes on seeds it never trains on (top,
# with the tuned CEsc policy of notebook 4 as a dashed line), and the mean reward of its
# recent training episodes (bottom). Training episodes run with exploration noise and
# without the 200-year limit (they end only at a near-extinction), so their totals are on
# a different scale and are not comparable with the line above.

# %%
curves = {}
for key, by_seed in agents.items():
    try:
        parts = []
        for s in by_seed:
            folder = seed_tasks.agent_folder(key, prof, s, runs_dir)
            parts.append(pd.read_csv(folder / "progress.csv").assign(seed=s))
        curves[key] = pd.concat(parts, ignore_index=True)
    except FileNotFoundError as err:
        print(f"{key}: no learning curve ({err})")
if curves:
    tuned = tuned_policies(prof, seed, figs, models=list(curves))
    references = {}
    for key in curves:
        policies = classical_policies(key, tuned[key])
        references[key] = (
            evaluate(key, {"CEsc": policies["CEsc"]}, prof.eval_episodes, seed).summary["mean_reward"].iloc[0]
        )
    fig = plotting.plot_learning_curves(curves, references)
    plotting.save_figure(fig, "fig_ppo_learning_curves", figs)
else:
    print("No learning curves to draw (see above).")

# %% [markdown]
# **What the figure shows.** The evaluation reward of each agent rises quickly and then
# levels off; where it ends relative to the tuned CEsc line is the subject of the Results
# notebook (the agent kept is the one with the best evaluation reward seen during
# training). The training rewards wander much more: long episodes make their totals large
# and noisy. The seeds differ most in the middle of training on Models 3 and 4: some pass
# through a phase of fishing too hard (training episodes get shorter, evaluation survival
# drops) and recover later, so at the end of the budget they are still a few units behind
# and their curves are still rising.
#
# ## Exercises
#
# 1. Train a small agent yourself: `pdgc_core.rl.train("model3", pdgc_core.rl.TrainSettings(50_000, 0), "my_run")`.
#    How does its learning curve compare with the pretrained one?
# 2. Change the discount factor (presets in `pdgc_core.rl.presets`) to 0.9. What horizon
#    does the agent now plan for, and how does its evaluation reward change?
# 3. Why do we evaluate on seeds the agent never trained on? What could go wrong otherwise?

# %% [markdown] tags=["solution"]
# ### Solution 1: a small agent of your own
#
# A short training run (a few seconds at the `smoke` profile, about a minute otherwise) in a
# temporary folder; its progress file holds the same learning curve as the pretrained
# agents'.

# %% tags=["solution"]
import tempfile

from pdgc_core import rl

small_steps = 8_192 if prof.name == "smoke" else 50_000
with tempfile.TemporaryDirectory() as tmp:
    settings = rl.TrainSettings(small_steps, seed, eval_episodes=prof.eval_episodes)
    mine = rl.train("model3", settings, f"{tmp}/my_run")
    print(
        f"trained {mine.steps:,} steps in {mine.seconds:.0f} s; best held-out reward "
        f"{mine.best_eval_reward:.2f} at {mine.best_steps:,} steps"
    )
    display(mine.curve.tail())
if "model3" in curves:
    print("the pretrained Model 3 agent's last evaluation rows:")
    display(curves["model3"].tail(3))

# %% [markdown] tags=["solution"]
# After a few thousand steps the agent has seen only a handful of rollouts: its reward is
# far below the pretrained agent's, which trained for 1.2 million steps. Learning curves of
# PPO rise in steps, and a short run says little about where a long one ends.

# %% [markdown] tags=["solution"]
# ### Solution 2: a shorter horizon
#
# With $\gamma = 0.9$ the weight of a reward $k$ years ahead is $0.9^k$; the effective
# horizon $1/(1 - \gamma)$ drops from 100 years to 10.

# %% tags=["solution"]
for gamma in (0.99, 0.9):
    print(
        f"gamma = {gamma}: horizon about {1 / (1 - gamma):.0f} years; a reward 20 years ahead counts {gamma**20:.2f}"
    )
short = rl.get_preset("default", gamma=0.9)
with tempfile.TemporaryDirectory() as tmp:
    settings = rl.TrainSettings(small_steps, seed, preset=short, eval_episodes=prof.eval_episodes)
    myopic = rl.train("model3", settings, f"{tmp}/gamma09")
print(
    f"gamma 0.9: best held-out reward {myopic.best_eval_reward:.2f} (gamma 0.99: {mine.best_eval_reward:.2f})"
)

# %% [markdown] tags=["solution"]
# A myopic agent values this year's catch far above the stock's future, so it tends to fish
# harder and to accept a collapse twenty years on; its undiscounted episode reward is
# usually lower once training is long enough for the difference to show (the tiny budgets
# here are dominated by noise).

# %% [markdown] tags=["solution"]
# ### Solution 3: why held-out seeds?
#
# The noise of an episode is fixed by its seed. An agent scored on the episodes it trained
# on could be rewarded for having memorised their particular weather (fish hard in year 37
# because that year is always good), which says nothing about the next, unseen year. Scoring
# on seeds it never met measures how the policy does on the model, not on a sample of it;
# the same reason motivates the test set in supervised learning.
