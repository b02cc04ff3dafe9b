"""Every strategy a results chapter shows, in one call: the tuned classical rules of each
model and, where the RL part can run, the PPO and PPO+GP agents of every training seed with
the one the single-agent figures show. What is missing is said once, not guarded cell by cell.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pdgc_core.core.models import MODEL_KEYS, make_model
from pdgc_core.strategies.policies import Policy
from pdgc_core.study.agents import RLUnavailable, rl_policies, rl_status
from pdgc_core.study.classical import classical_policies
from pdgc_core.study.profiles import Profile, get_profile

__all__ = ["Strategies", "course_strategies"]


@dataclass(frozen=True)
class Strategies:
    """``policies``: model -> label -> policy (CEsc, CMort, then PPO and PPO+GP of the shown
    seed); ``by_seed``: model -> label -> seed -> policy; ``shown_seed``: model -> the seed of
    median held-out score; ``missing``: model -> why it has no learned policies."""

    policies: dict[str, dict[str, Policy]]
    by_seed: dict[str, dict[str, dict[int, Policy]]] = field(default_factory=dict)
    shown_seed: dict[str, int] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)

    def available(self, key: str, *labels: str) -> dict[str, Policy]:
        """The policies ``labels`` of model ``key``; if one is missing, an empty dict and a
        line saying why (the figure that needs them is then left out)."""
        found = {label: self.policies[key][label] for label in labels if label in self.policies[key]}
        if len(found) == len(labels):
            return found
        why = self.missing.get(key, "not among this model's policies")
        print(f"{make_model(key).name}: no {' and '.join(labels)} ({why}); this figure is left out.")
        return {}


def course_strategies(
    profile: str | Profile,
    tuned: Mapping[str, Any],
    runs: str | os.PathLike[str] | None = None,
    models: Iterable[str] = MODEL_KEYS,
) -> Strategies:
    """The classical rules from ``tuned`` (model -> tuned values) and the learned agents of
    ``profile`` (its training seeds, trained first under a training profile); a model whose
    agents cannot be had is named in ``missing`` with the reason, once."""
    from pdgc_core.study import seed_tasks

    prof, models = get_profile(profile), list(models)
    out = Strategies({key: classical_policies(key, tuned[key]) for key in models})
    reason = rl_status()
    if not reason:
        try:
            seed_tasks.prepare_seeds(prof, models, runs=runs)  # nothing to do after notebook 3
        except RLUnavailable as err:
            reason = str(err)
    for key in models:
        if reason:
            out.missing[key] = reason
            continue
        try:
            by_seed = seed_tasks.seed_policies(key, prof, runs=runs)
            shown = seed_tasks.default_agent_seed(key, prof, runs=runs)
            learned, _ = rl_policies(key, prof, shown, runs)
        except (RLUnavailable, FileNotFoundError) as err:
            out.missing[key] = str(err)
            continue
        out.by_seed[key], out.shown_seed[key] = by_seed, shown
        out.policies[key].update(learned)
    return out
