"""The best learned agents, shipped: ``pdgc_core/pretrained/<model>/agent/seed<S>/``.

Each model ships the agents of one variant of the learners study (``pdgc learners``: trained
until the held-out curve plateaus, :data:`pdgc_core.rl.train.CONVERGENCE_RULE`), one per
training seed, copied from the study's kept agents with their learning curve. Beside each
agent, ``end_game.json`` holds the level its end-game rule was tuned to on held-out episodes
(:func:`pdgc_core.strategies.endgame.tune_end_game`), so that the agent with the rule is
shipped too. ``agent/seeds.json`` names the variant, the study row of each seed (its steps,
CPU seconds, whether it converged) and the default seed, chosen by
:func:`pdgc_core.rl.pretrained.median_seed` on the same held-out episodes as the PPO agents'.

``agent:pretrained`` loads the default seed's agent, ``agent:pretrained@3`` seed 3;
:func:`load_shipped_agent` with ``end_game=True`` wraps it in its end-game rule.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.pretrained import (
    RULE,
    SELECTION_EPISODES,
    SELECTION_SEED,
    _base,
    median_seed,
    selection_scores,
)
from pdgc_core.rl.shipped import (
    AGENT_KIND,
    END_GAME_FILE,
    _root,
    build_agent_policy,
    load_agent_alone,
    shipped_agent_dir,
    shipped_agents,
)
from pdgc_core.utils.files import atomic_write

__all__ = [
    "AGENT_KIND",
    "CHOICE_SEED",
    "build_agent_policy",
    "choose_variant",
    "load_shipped_agent",
    "ship_agents",
    "shipped_agent_dir",
    "shipped_agents",
]

CHOICE_SEED = 100  # episode seed (stream 2) of the episodes the shipped variant is chosen on
ROW_FACTS = ("variant", "label", "steps", "best_steps", "converged", "train_cpu_s", "agent_sha256")


def load_shipped_agent(
    model: str | ModelSpec, seed: int | None = None, end_game: bool = False, root: str | Path | None = None
) -> Any:
    """The shipped agent of ``model``, or with ``end_game`` that agent under its tuned end-game rule."""
    spec = _base(model)
    agent = load_agent_alone(spec, seed, root)
    if not end_game:
        return agent
    from pdgc_core.strategies.endgame import end_game as with_end_game

    level = json.loads((shipped_agent_dir(spec, seed, root) / END_GAME_FILE).read_text())["escapement"]
    return with_end_game(spec, agent, np.array([np.nan if v is None else v for v in level], dtype=float))


def ship_agents(
    learners: str | Path,
    variants: Mapping[str, str],
    seeds: Iterable[int],
    dest: str | Path | None = None,
    n_episodes: int = SELECTION_EPISODES,
) -> dict[str, dict[str, Any]]:
    """Copy the kept agents of the learners folder ``learners`` (model -> its ``variants``
    entry, training ``seeds``) into ``dest/<model>/agent/`` with their end-game levels, and
    write each model's index. Every row must be there and whole (one line naming what is not)."""
    from pdgc_core.core.artifacts import write_folder
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.study.sweeps.learners import AGENTS, KEPT, load_learners, task_key

    rows = load_learners(learners).table
    seeds = sorted(int(s) for s in seeds)
    out = {}
    for model, variant in variants.items():
        spec = _base(model)
        chosen = {}
        for s in seeds:
            match = rows[(rows["model"] == spec.key) & (rows["variant"] == variant) & (rows["seed"] == s)]
            if match.empty:
                raise ValueError(
                    f"{learners} has no row of {spec.key} {variant} seed {s}: run pdgc learners first"
                )
            chosen[s] = match.iloc[0].to_dict()
        src = {s: Path(learners) / AGENTS / task_key(spec.key, variant, s) for s in seeds}
        scores = selection_scores(spec, {s: AgentPolicy.load(src[s], spec) for s in seeds}, n_episodes)
        target = _root(dest) / spec.key / AGENT_KIND
        for s in seeds:
            rule = {"escapement": chosen[s]["end_game_escapement"], "final_year": spec.max_steps - 1}
            files: dict[str, Any] = {n: (src[s] / n).read_bytes() for n in KEPT}
            files[END_GAME_FILE] = json.dumps(rule, indent=2).encode()
            write_folder(target / f"seed{s}", files)
        index = {
            "model": spec.key,
            "variant": variant,
            "rule": RULE.format(n=n_episodes, seed=SELECTION_SEED),
            "selection_episodes": n_episodes,
            "selection_stream": 2,
            "scores": {str(s): scores[s] for s in seeds},
            "default": median_seed(scores),
            "rows": {str(s): {k: _plain(chosen[s][k]) for k in ROW_FACTS} for s in seeds},
        }
        atomic_write(target / "seeds.json", lambda p, d=index: p.write_text(json.dumps(d, indent=2)))
        out[spec.key] = index
    return out


def choose_variant(
    learners: str | Path,
    model: str | ModelSpec,
    variants: Iterable[str],
    seeds: Iterable[int],
    n_episodes: int = SELECTION_EPISODES,
) -> tuple[str, dict[str, float]]:
    """The variant to ship for ``model``: of ``variants`` with a row for every one of ``seeds``
    in the learners folder, the one whose agents under their end-game rules have the highest
    mean honest reward over the seeds, on ``n_episodes`` held-out episodes (stream 2, episode
    seed :data:`CHOICE_SEED`, which neither training, nor the end game's tuning, nor the
    evaluation sees). Returns it and every candidate's mean."""
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.rl.train import evaluate_held_out
    from pdgc_core.strategies.endgame import end_game
    from pdgc_core.study.sweeps.learners import AGENTS, load_learners, task_key

    spec = _base(model)
    rows = load_learners(learners).table
    rows = rows[rows["model"] == spec.key]
    seeds = sorted(int(s) for s in seeds)
    means = {}
    for variant in variants:
        mine = rows[rows["variant"] == variant].set_index("seed")
        if not set(seeds) <= set(mine.index):
            continue
        scores = []
        for s in seeds:
            agent = AgentPolicy.load(Path(learners) / AGENTS / task_key(spec.key, variant, s), spec)
            level = np.array([np.nan if v is None else v for v in mine.loc[s, "end_game_escapement"]])
            policy = end_game(spec, agent, level)
            scores.append(evaluate_held_out(spec, policy, CHOICE_SEED, n_episodes)["eval_mean_reward"])
        means[variant] = float(np.mean(scores))
    if not means:
        raise ValueError(f"no variant of {spec.name} has a row for every seed {seeds} in {learners}")
    return max(means, key=lambda v: (means[v], v)), means


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value
