"""An end-game rule on top of any policy: in the final year, fish down to a fixed escapement.

A finite horizon rewards a sell-off in its last step: nothing is left to grow for, so the
optimum fishes harder in the final year than in any other. A policy that does not see the
clock cannot do that. :class:`EndGame` keeps its base policy for every year but the last
(``t = T - 1``) and applies CEsc at ``escapement`` then. Its level is tuned by
:func:`tune_end_game` on held-out episodes (seed stream 2), never on the evaluation stream,
so that "policy + end game" is a fair approximate solution to report beside the policy alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import Policy, is_time_aware, rollout
from pdgc_core.core.streams import Stream
from pdgc_core.strategies.policies import CEsc
from pdgc_core.utils.checks import check_int

__all__ = ["EndGame", "TunedEndGame", "tune_end_game"]


@dataclass(frozen=True, eq=False)
class EndGame:
    """``base`` in every year but the last; CEsc at ``escapement`` in the last (``t >= final_step``).
    A fishery whose escapement is NaN keeps the base's harvest in the last year too.

    The base policy is called at every step, the last one too, so that a policy that keeps a
    history (stacked observations, an LSTM) sees every state as it would without the rule."""

    base: Policy
    escapement: np.ndarray
    final_step: int
    harvested: tuple[int, ...] = (0,)
    time_aware = True  # called as policy(pop, t)

    def __post_init__(self) -> None:
        e = np.asarray(self.escapement, dtype=float)
        object.__setattr__(self, "escapement", e)
        object.__setattr__(self, "_keep", np.isnan(e))
        object.__setattr__(self, "_last", CEsc(np.where(np.isnan(e), 1.0, e), self.harvested))
        object.__setattr__(self, "final_step", check_int(self.final_step, "final_step", 0))

    @property
    def spec(self) -> ModelSpec:
        """The model of the base policy (an error for a base that names none)."""
        return self.base.spec  # type: ignore[attr-defined]

    @property
    def label(self) -> str:
        return f"{getattr(self.base, 'label', type(self.base).__name__)} + end game"

    def __call__(self, pop: np.ndarray, t: np.ndarray | int) -> np.ndarray:
        pop = np.asarray(pop, dtype=float)
        m = np.asarray(self.base(pop, t) if is_time_aware(self.base) else self.base(pop), dtype=float)
        last = np.broadcast_to(np.asarray(t) >= self.final_step, pop.shape[:-1])
        if not last.any():
            return m
        sell = np.where(self._keep, m, self._last(pop))  # type: ignore[attr-defined]
        return np.where(last[..., None], sell, m)


def end_game(spec: ModelSpec, base: Policy, escapement: np.ndarray) -> EndGame:
    """``base`` with CEsc at ``escapement`` in ``spec``'s final year."""
    return EndGame(base, np.asarray(escapement, dtype=float), spec.max_steps - 1, spec.harvested)


@dataclass(frozen=True)
class TunedEndGame:
    """The tuned level (``escapement``), its policy, and every level tried with its held-out
    mean reward (``table``), beside the base policy's own (``base_mean``)."""

    escapement: np.ndarray
    policy: EndGame
    table: pd.DataFrame
    base_mean: float

    @property
    def gain(self) -> float:
        """Held-out mean reward of the tuned rule minus the base policy's."""
        return float(self.table["mean_reward"].max() - self.base_mean)


def tune_end_game(
    model: str | ModelSpec,
    base: Policy,
    *,
    grid: int = 41,
    episodes: int = 1000,
    seed: int = 0,
    rounds: int = 2,
) -> TunedEndGame:
    """The final-year escapement that maximises the held-out mean reward of ``base`` + the
    rule: ``grid`` levels on [0, 1] for one fishery at a time, each fishery searched in turn
    with the others fixed (``rounds`` passes), starting from no end game (the base's own
    harvest in every fishery). Every level is scored on the same held-out episodes."""
    spec = make_model(model)
    grid, rounds = check_int(grid, "grid", 2), check_int(rounds, "rounds", 1)
    seeds = episode_seeds(seed, episodes, stream=Stream.HELD_OUT)
    levels = np.linspace(0.0, 1.0, grid)
    best = np.full(spec.n_harvested, np.nan)
    rows: list[dict[str, float]] = []

    def score(escapement: np.ndarray) -> float:
        r = rollout(spec, end_game(spec, base, escapement), seeds)
        rows.append({**_named(spec, escapement), "mean_reward": float(r.reward.mean())})
        return rows[-1]["mean_reward"]

    base_mean = current = float(rollout(spec, base, seeds).reward.mean())
    for _ in range(rounds):
        for i in range(spec.n_harvested):
            trials = [np.where(np.arange(spec.n_harvested) == i, level, best) for level in levels]
            means = [score(e) for e in trials]
            j = int(np.argmax(means))
            if means[j] > current:  # else this fishery keeps what it had (at first: the base's)
                best, current = trials[j], means[j]
        if spec.n_harvested == 1:
            break  # one fishery: one pass finds the best level of the grid
    table = pd.DataFrame(rows).drop_duplicates(subset=list(_named(spec, best)))
    return TunedEndGame(best, end_game(spec, base, best), table.reset_index(drop=True), base_mean)


def _named(spec: ModelSpec, escapement: np.ndarray) -> dict[str, float]:
    return {f"E_{name}": float(v) for name, v in zip(spec.harvested_names, escapement, strict=True)}
