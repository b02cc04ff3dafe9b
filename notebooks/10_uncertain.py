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
# # 10. When the model is wrong
#
# **The question.** Notebook 6 perturbed Model 4 and, on each perturbed ecosystem, tuned
# CEsc and trained PPO *on that very ecosystem*. It asks whether DRL is better when it knows
# the true model. A manager never does: the rule or the agent is fitted to an approximate
# model and then applied to the real system. The study's title asks exactly this, and its
# third future direction proposes an answer: train one agent to be "generally competent
# over a variety of different models".
#
# **The test bed.** The 500 perturbed parameter sets of the stability analysis's full design
# (`figures/stability-full/`, 100 sets at each of five strengths) are 500 true ecosystems
# whose parameters the manager got wrong. On each, on the same 100 episodes the stability
# rows were scored on, we score
#
# * the strategies fitted to the *nominal* Model 4 and applied unchanged: CEsc, CMort (the
#   paper's tuned rules), PPO and PPO+GP (the shipped agents of the median seed);
# * a **robust** agent, trained once per strength $\sigma$ across perturbed models, and its
#   GP smoothing;
# * beside them, the per-set CEsc and per-set PPO of the stability rows: what perfect
#   knowledge of the model buys.
#
# **Training across models (domain randomisation).** PPO's objective becomes an average over
# models as well as over noise:
# $$ \max_\pi\; \mathbb E_{\theta \sim p_\sigma}\, \mathbb E\Big[\sum_t r_t \;\Big|\; \pi, \theta\Big],
#    \qquad \theta_P = (1 + g_P)\,\theta^{0}_P,\; g_P \sim \mathcal N(0, \sigma^2), $$
# the same perturbation as the stability analysis. Every training episode draws its own
# $\theta$ from a generator fixed by the episode's seed; the agent sees the populations,
# never $\theta$, so it must find one policy that does well on all of them.

# %% tags=["parameters"]
profile = "quick"
seed = 0
figures_dir = None
runs_dir = None

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import make_model
from pdgc_core.core.perturb import DYNAMIC_PARAMS, episode_rng, perturb
from pdgc_core.core.simulate import simulate
from pdgc_core.publish import plotting
from pdgc_core.publish.macros import record_macros
from pdgc_core.publish.outputs import notebook_figures, shown
from pdgc_core.publish.sweeps import dp_values
from pdgc_core.publish.sweeps.learners import plot_learner_curves
from pdgc_core.publish.sweeps.robust import CONVERGED, converged_table, plot_robust, plot_robust_converged
from pdgc_core.rl.algos.agent import load_agent
from pdgc_core.study.agents import require_rl
from pdgc_core.study.profiles import get_profile
from pdgc_core.study.sweeps.learners import load_learners
from pdgc_core.study.sweeps.robust import (
    RobustSettings,
    learned_convergence,
    learner_agents,
    load_robust,
    robust_sweep,
    summarise_robust,
)
from pdgc_core.study.sweeps.stability import STUDY_SIGMAS
from pdgc_core.utils.paths import repo_root

require_rl("This notebook (the robust and the nominal PPO agents)")
prof = get_profile(profile)
figs = notebook_figures(figures_dir)

# %% [markdown]
# ## The algorithm once: one episode's model
#
# A training episode with seed $s$ runs on the model that the perturbation draws from the
# generator of $s$ (its own stream, apart from the episode's noise). Here are the first
# three training episodes' growth rate $r_X$ and predator death rate $d_Z$ at $\sigma = 0.12$;
# a resumed or repeated training run draws exactly these again.

# %%
nominal = make_model("model4")
for s in (11, 12, 13):
    theta = perturb(nominal, 0.12, episode_rng(s))
    print(f"episode seed {s}: r_X = {theta['r_X']:.3f}, d_Z = {theta['d_Z']:.3f}")

# %% [markdown]
# Written out, the draw is $P \mapsto (1 + g_P) P$ with $g_P \sim \mathcal N(0, \sigma^2)$ for
# each dynamic parameter in turn (a factor at or below zero drawn again), from the episode's
# generator; by hand it is the package's model to the last bit.

# %%
draws, by_hand = episode_rng(11), {}
for name in DYNAMIC_PARAMS[nominal.growth]:
    factor = 0.0
    while factor <= 0.0:
        factor = 1.0 + 0.12 * draws.standard_normal()
    by_hand[name] = factor * nominal.params[name]
assert by_hand == perturb(nominal, 0.12, episode_rng(11))
print(f"episode seed 11 by hand: r_X = {by_hand['r_X']:.3f}, d_Z = {by_hand['d_Z']:.3f}")

# %% [markdown]
# The package does this inside the batched training environment
# (`FisheryVecEnv(..., randomise=Randomisation(sigma))`), one parameter row per
# environment, passed to the one numba kernel; Model 4's drift of $r_X$ applies to the
# perturbed value. The command line is `pdgc train model4 --randomise 0.12` (add
# `--curriculum` to raise $\sigma$ from 0 over the first half of training). The five robust
# agents shipped in `pdgc_core/pretrained/model4/robust/` were trained that way with the
# paper's PPO settings (1.2 M steps, seed 0) and smoothed with `pdgc smooth`.
#
# ## Every strategy on every set
#
# One task per set (all strategies on its episodes), on the resumable runner:
# `pdgc robust --out figures/robust-full` (local, or `--backend ray`). Under the `paper`
# profile this notebook reads the committed rows; otherwise it computes a small version
# into the run's figures folder.

# %%
stability = repo_root() / "figures" / "stability-full"


def small_evaluation(out, **settings):
    """A few sets per strength on fewer episodes (a prefix of the sweep's episodes): what a
    profile that does not read the committed rows computes itself."""
    n_sets, episodes = (1, 20) if prof.name == "smoke" else (4, 100)
    sigmas = STUDY_SIGMAS[::2] if prof.name == "smoke" else STUDY_SIGMAS
    settings = RobustSettings(eval_episodes=episodes, **settings)
    report = robust_sweep(out, stability, settings, sigmas, n_sets, workers=1, progress=False)
    assert report.ok, report.failed
    return out


committed = repo_root() / "figures" / "robust-full"
use_committed = prof.name.startswith("paper") and committed.is_dir()
folder = committed if use_committed else small_evaluation(figs / f"robust-{prof.name}")
table, left_out = load_robust(folder)
summary = summarise_robust(table)
print(f"{len(table)} sets from {shown(folder)}; {table['cpu_seconds'].sum():.0f} CPU-s in all")
cols = ["sigma_param", "sets", "CEsc_mean", "set_PPO_mean", "CEsc0_mean", "CMort0_mean", "PPO0_mean"]
display(summary[cols + ["robust_mean", "robust+GP_mean"]].round(2))

# %% [markdown]
# ## The figure
#
# Left: each strategy's mean reward over the sets of a strength (bar: one standard deviation
# over sets). Right: its difference to the CEsc tuned on the true model, as in the stability
# figure; the dotted line is per-set CEsc. Filled markers know the true model (or, for the
# robust agent, were trained for a family of models); open squares were fitted to the
# nominal model.

# %%
fig = plot_robust(summary)
plotting.save_figure(fig, "fig_model4_robust", figs)
plotting.save_table(
    summary,
    "table_robust",
    figs,
    caption="Per strength: every strategy's mean and standard deviation over the perturbed "
    "sets of its reward and of its difference to per-set CEsc, on the stability rows' episodes.",
)

# %% [markdown]
# ## The robust agent against the misapplied ones
#
# Per strength: the mean over sets of the robust agent's reward minus the nominal PPO's and
# minus the nominal CEsc's, with a paired bootstrap interval over the sets; the share of the
# per-set PPO advantage over per-set CEsc that the robust agent keeps,
# $(\bar\mu_{\rm robust} - \bar\mu_{\rm CEsc}) / (\bar\mu_{\rm PPO,set} - \bar\mu_{\rm CEsc})$;
# and the sets where every misapplied strategy collapses (survival below one half), with the
# robust agent's survival there.

# %%
cols = ["sigma_param", "sets"]
for other in ("PPO0", "CEsc0"):
    cols += [f"robust_vs_{other}", f"robust_vs_{other}_ci_low", f"robust_vs_{other}_ci_high"]
cols += ["share_kept", "all_misapplied_collapse", "robust_survives_there"]
display(summary[cols].round(2))

# %% tags=["paper"]
# numbers for the manuscript, at the weakest and the strongest strength
ends = summary.sort_values("sigma_param").iloc[[0, -1]]
numbers = {"RobSets": (len(table), "{:d}"), "RobIsFull": (int(use_committed), "{:d}")}
for end, row in zip(("Low", "High"), ends.to_dict("records"), strict=True):
    numbers[f"RobSigma{end}"] = (100 * row["sigma_param"], "{:.0f}")
    for label, tag in (
        ("robust", "Robust"),
        ("PPO0", "PPOnom"),
        ("CEsc0", "CEscnom"),
        ("CEsc", "CEscset"),
    ):
        numbers[f"Rob{tag}{end}"] = (row[f"{label}_mean"], "{:.1f}")
    numbers[f"RobSetPPO{end}"] = (row["set_PPO_mean"], "{:.1f}")
    for other, tag in (("PPO0", "PPOnom"), ("CEsc0", "CEscnom")):
        numbers[f"RobVs{tag}{end}"] = (row[f"robust_vs_{other}"], "{:.2f}")
        numbers[f"RobVs{tag}Lo{end}"] = (row[f"robust_vs_{other}_ci_low"], "{:.2f}")
        numbers[f"RobVs{tag}Hi{end}"] = (row[f"robust_vs_{other}_ci_high"], "{:.2f}")
    share = row["share_kept"]
    numbers[f"RobShare{end}"] = (100 * share, "{:.0f}") if share == share else ("n/a", "{}")
    # a negative share: the robust agent scores below the per-set CEsc (the text says so)
    numbers[f"RobShare{end}Negative"] = (int(share < 0), "{:d}")
    numbers[f"RobShare{end}Abs"] = (100 * abs(share), "{:.0f}") if share == share else ("n/a", "{}")
numbers["RobCollapse"] = (int(summary["all_misapplied_collapse"].sum()), "{:d}")
record_macros(numbers, source="10_uncertain", figures_dir=figs, profile=prof.name, seed=seed)

# %%
# the verdict per strength, read off the paired intervals over sets
for row in summary.to_dict("records"):
    lo, hi = row["robust_vs_PPO0_ci_low"], row["robust_vs_PPO0_ci_high"]
    verdict = "above" if lo > 0 else "below" if hi < 0 else "not distinguishable from"
    print(
        f"sigma {row['sigma_param']:.2f}: robust {verdict} nominal PPO "
        f"({row['robust_vs_PPO0']:+.2f}, interval {lo:+.2f} to {hi:+.2f}); "
        f"keeps {100 * row['share_kept']:.0f} % of the per-set PPO advantage"
    )

# %% [markdown]
# **What it shows.** Misapplying a rule fitted to the nominal model costs little at small
# perturbations and more as $\sigma$ grows; the nominal CEsc suffers most (it falls below the
# per-set CEsc at every strength), since its escapement targets are fitted to the nominal
# growth and predation. The nominal PPO agent is itself fairly robust: it learned on noisy
# episodes, and its state-feedback policy follows the populations of the true system, so it
# keeps most of what per-set PPO gains over per-set CEsc. The robust agent's difference to
# it measures what training across models adds at the same budget. In the committed rows it
# is close to the nominal agent at the weakest strengths and below it at the strongest:
# with 1.2 M steps, one policy for a whole family of ecosystems is a harder task than one for
# the nominal model, and the agent settles on a more cautious policy that harvests less
# where the nominal one would have done well. Where every misapplied rule collapses the
# ecosystems are harsh for everyone. Whether the budget or the method is to blame is the
# next section's question.
#
# ## Trained to convergence
#
# A budget answers a question about the budget. The learners study of notebook 8 trains
# agents until their held-out curve has plateaued (the rule of notebook 8, a 20 M-step cap):
# the nominal PPO (variant `ppo`) and, at every strength $\sigma$, the robust agent with and
# without the curriculum (`ppo-robust0.12`, `ppo-robust0.12-curriculum`, ...), each from
# three training seeds and with the default PPO settings:
#
# ```
# pdgc learners --out figures/learners --models model4 --seeds 0-2 \
#     --variants ppo ppo-robust0.04 ... ppo-robust0.20-curriculum
# pdgc robust --out figures/robust-converged --learners figures/learners
# ```
#
# The second command scores all of them on the same sets and episodes as above: each
# strategy's per-episode score is the mean of its three seeds' (the seeds' spread is part of
# the strategy), and the paired differences are per set, with a bootstrap interval over the
# sets. The robust agent's held-out curve is scored on perturbed models, so it says when the
# agent stopped improving, not how it compares.

# %%
learners_dir = repo_root() / "figures" / "learners"
committed_c = repo_root() / "figures" / "robust-converged"
if use_committed and committed_c.is_dir():
    folder_c = committed_c
else:  # the same small design as above, with the committed converged agents
    folder_c = small_evaluation(figs / f"robust-converged-{prof.name}", learners=str(learners_dir))
table_c, _ = load_robust(folder_c)
summary_c = summarise_robust(table_c)
learned = load_learners(learners_dir).table
seeds_c = int(table_c["PPOc_seeds"].map(len).iloc[0])
counts = learned_convergence(learned, summary_c["sigma_param"], seeds_c)
converged = converged_table(summary_c, counts)
print(f"{len(table_c)} sets from {shown(folder_c)}, {seeds_c} training seeds per agent")
display(converged.round(2))

# %%
fig = plot_robust_converged(summary_c)
plotting.save_figure(fig, "fig_model4_robust_converged", figs)
plotting.save_table(
    converged,
    "table_robust_converged",
    figs,
    caption="Per strength: the converged agents' mean reward over the perturbed sets (each the "
    "mean of its training seeds), the converged robust agents' paired differences to the "
    "converged nominal PPO and to the nominal CEsc (95 \\% bootstrap interval over sets), and "
    "how many agents met the convergence rule.",
)

# %% tags=["paper"]
# numbers for the manuscript: the converged agents at the weakest, a middle and the strongest strength
picks = summary_c.sort_values("sigma_param").reset_index(drop=True)
picks = picks.iloc[[0, len(picks) // 2, len(picks) - 1]]
numbers = {"RobcSeeds": (seeds_c, "{:d}"), "RobcSets": (len(table_c), "{:d}")}
numbers["RobcIsFull"] = (int(folder_c == committed_c), "{:d}")
robust_kinds = ("robustc", "robustc_curriculum")  # one set of agents per strength; PPOc one for all
for part, tag in (("agents", "Agents"), ("converged", "Converged")):
    total = counts[f"PPOc_{part}"].iloc[0] + sum(counts[f"{k}_{part}"].sum() for k in robust_kinds)
    numbers[f"Robc{tag}"] = (int(total), "{:d}")
for end, row in zip(("Low", "Mid", "High"), picks.to_dict("records"), strict=True):
    numbers[f"RobcSigma{end}"] = (100 * row["sigma_param"], "{:.0f}")
    for label, tag in (("PPOc", "PPO"), ("robustc", "Robust"), ("robustc_curriculum", "Curr")):
        numbers[f"Robc{tag}{end}"] = (row[f"{label}_mean"], "{:.1f}")
    for label, tag in (("robustc", "Robust"), ("robustc_curriculum", "Curr")):
        for part, suffix in (("", ""), ("_ci_low", "Lo"), ("_ci_high", "Hi")):
            numbers[f"Robc{tag}Vs{suffix}{end}"] = (row[f"{label}_vs_PPOc{part}"], "{:.2f}")
        # the verdict of the paired interval: 1 above the converged nominal PPO, -1 below, 0 neither
        lo, hi = row[f"{label}_vs_PPOc_ci_low"], row[f"{label}_vs_PPOc_ci_high"]
        numbers[f"Robc{tag}Verdict{end}"] = (1 if lo > 0 else -1 if hi < 0 else 0, "{:d}")
recorded = record_macros(numbers, source="10_uncertain", figures_dir=figs, profile=prof.name, seed=seed)

# %%
# the answer per strength, read off the paired intervals over sets
for row in summary_c.to_dict("records"):
    for label, name in (("robustc", "robust"), ("robustc_curriculum", "robust with curriculum")):
        lo, hi = row[f"{label}_vs_PPOc_ci_low"], row[f"{label}_vs_PPOc_ci_high"]
        verdict = "above" if lo > 0 else "below" if hi < 0 else "not distinguishable from"
        print(
            f"sigma {row['sigma_param']:.2f}: converged {name} {verdict} converged nominal PPO "
            f"({row[f'{label}_vs_PPOc']:+.2f}, interval {lo:+.2f} to {hi:+.2f})"
        )

# %% [markdown]
# **Why, in three pictures.** The learning curves (the nominal agent's on the nominal model,
# the robust agents' on perturbed ones), one slice of the policies (mortality of X against X,
# with Y and Z at their nominal-PPO medians), and the sets where the converged robust agent
# wins or loses most against the converged nominal one at the strongest strength, with the
# parameters that moved most there.

# %%
strong = float(summary_c["sigma_param"].max())
variants = ["ppo", f"ppo-robust{strong:.2f}", f"ppo-robust{strong:.2f}-curriculum"]
curves = learned[(learned["model"] == "model4") & learned["variant"].isin(variants)]
plot_learner_curves(curves, {"model4": dp_values()["model4"]}, variants)
plt.show()
# the same agents on the nominal model: the learners rows' means on their 1000 evaluation episodes
at_home = learned[(learned["model"] == "model4") & learned["variant"].str.match(r"^ppo(-robust.*)?$")]
at_home = at_home[at_home["seed"] < seeds_c].groupby("variant")[["mean_reward", "survival"]].mean()
display(at_home.round(3))

# %%
agents_c = learner_agents(learners_dir, strong, seeds_c)
ppo_c = load_agent(agents_c["PPOc"][0], nominal)
traj = simulate(nominal, ppo_c, seeds=episode_seeds(seed, 100), trajectories=True).trajectories
slice_pop = np.zeros((101, 3))
slice_pop[:, 0] = np.linspace(0.0, 1.0, 101)
slice_pop[:, 1:] = traj["Y"].median(), traj["Z"].median()
fig, ax = plt.subplots(figsize=(5.5, 3.4), layout="constrained")
for label, folders in agents_c.items():
    legend, colour, marker, _ = CONVERGED[label]
    for i, f in enumerate(folders):
        m_x = load_agent(f, nominal)(slice_pop)[:, 0]
        ax.plot(
            slice_pop[:, 0],
            m_x,
            color=colour,
            marker=marker,
            markevery=10,
            ms=4,
            lw=1,
            label=legend if i == 0 else None,
        )
ax.set(xlabel="X (Y, Z at the nominal PPO's medians)", ylabel="$M_X$")
ax.set_title(f"Converged policies, robust at $\\sigma$ = {strong:g}")
ax.legend(fontsize=7)
plt.show()


# %%
def relative_changes(keys):
    """The perturbed parameters' names and their relative changes (sets x parameters),
    read from the stability rows of the sets ``keys``."""
    params = pd.DataFrame([json.loads((stability / f"{k}.json").read_text()) for k in keys])
    names = [c for c in params.columns if c.startswith("param_")]
    return names, params[names].to_numpy() / np.array([nominal.params[n[6:]] for n in names]) - 1


at = table_c[np.isclose(table_c["sigma_param"], strong)].copy()
names, rel = relative_changes(at["key"])
at["robust - PPOc"] = (at["robustc"] - at["PPOc"]).to_numpy()
at["curriculum - PPOc"] = (at["robustc_curriculum"] - at["PPOc"]).to_numpy()
at["moved most"] = [
    ", ".join(f"{names[j][6:]} {100 * r[j]:+.0f}%" for j in np.argsort(-np.abs(r))[:3]) for r in rel
]
ranked = at.sort_values("curriculum - PPOc")  # the sets the curriculum agent loses and wins most
cols = ["set", "PPOc", "robust - PPOc", "curriculum - PPOc", "moved most"]
display(pd.concat([ranked.head(3), ranked.tail(3)])[cols].round(2))

# %% [markdown]
# **What it shows.** Trained to convergence, the two ways of training across models part.
# Trained on perturbed models from its first step, the robust agent falls behind the
# nominal one from $\sigma = 0.08$ on, more the stronger the perturbation. Its held-out
# curve is flat from the first checks at about half the DP value: on a family of harsh
# models it settles early on a policy close to constant mortality (it fishes at every
# stock size, even the smallest, and little at large ones: the slice), and the rule rightly
# calls that a plateau. It is worse on the nominal model too (the table under the curves),
# so it is not a cautious policy that pays where caution pays; it is a worse one. With the
# curriculum, which raises $\sigma$ from zero over the first half of training, the agent
# first learns the nominal model's escapement-shaped policy and keeps its shape as the
# models widen, fishing a little harder at large stocks. It then stays within 1.5 % of the
# nominal agent at every strength: at $\sigma = 0.12$ and $0.20$ its paired interval lies
# just above zero (a gain under 1 % of the reward, made on harsh sets where the nominal
# agent fares worst: its largest wins in the table above are sets where the nominal agent
# nearly collapses), at $0.16$ the two are level, and at the two weakest strengths it gives
# up a little. So training across models does answer the study's third direction, but only
# with a curriculum, and only by a little: the nominal agent's state feedback was already
# most of the robustness there was.
#
# ## Exercises
#
# 1. Which perturbed parameters hurt the nominal CEsc most? Regress `diff_CEsc0` (nominal CEsc
#    minus per-set CEsc) on the relative parameter changes of the stability rows.
# 2. Is the robust agent of one strength good at the others? Score the $\sigma = 0.04$ agent
#    on a few sets of $\sigma = 0.20$.

# %% [markdown] tags=["solution"]
# ### Solution 1: what hurts the misapplied CEsc
#
# The robust rows carry the set's key; the stability rows carry its parameters. Joined, a
# least-squares fit of the loss on the relative changes ranks the parameters.

# %% tags=["solution"]
names, rel = relative_changes(table["key"])
y = table["diff_CEsc0"].to_numpy()
if len(y) > len(names) + 1:
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(len(y)), rel]), y, rcond=None)
    for name, c in sorted(zip(names, coef[1:], strict=True), key=lambda kv: -abs(kv[1]))[:5]:
        print(f"  {name[6:]:5s} {c:+8.1f} per unit relative change")
else:
    print(f"only {len(y)} sets: too few for ten coefficients")

# %% [markdown] tags=["solution"]
# A large coefficient means the nominal escapement targets are far from the right ones when
# that parameter moves. In the committed rows the predator's death rate $d_Z$ leads (a
# sturdier predator, smaller $d_Z$, eats more of the stock that the nominal escapement leaves),
# then $K_Y$, $D$ and $b$: the parameters that set how much of X and Y the predator takes.
#
# ### Solution 2: one agent for another strength
#
# Swap the agent folder: `RobustSettings(agents=...)` reads `DIR/sigma0.20/`; a folder whose
# `sigma0.20` is a copy (or link) of the shipped `sigma0.04` agent scores the weak-strength
# agent on the strong sets.

# %% tags=["solution"]
import shutil
import tempfile
from pathlib import Path

from pdgc_core.study.sweeps.robust import ROBUST_DIR

with tempfile.TemporaryDirectory() as tmp:
    shutil.copytree(ROBUST_DIR / "sigma0.04", Path(tmp) / "agents" / "sigma0.20")
    swapped = robust_sweep(
        Path(tmp) / "rows",
        stability,
        RobustSettings(eval_episodes=20, agents=str(Path(tmp) / "agents")),
        (0.20,),
        2,
        workers=1,
        progress=False,
    )
    weak_on_strong, _ = load_robust(Path(tmp) / "rows")
own = table[np.isclose(table["sigma_param"], 0.20)].head(2)
print("sigma 0.04 agent on sigma 0.20 sets:", weak_on_strong["robust"].round(1).tolist())
print("sigma 0.20 agent on the same sets:   ", own["robust"].round(1).tolist(), "(own evaluation)")
print(summarise_robust(weak_on_strong)[["sigma_param", "robust_mean"]].round(2).to_string(index=False))
