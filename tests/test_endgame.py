"""The end-game rule: it changes the last year and nothing before, it is the identity where
it repeats the base policy, and a finite horizon's sell-off shows in its tuned level."""

from __future__ import annotations

import numpy as np

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.strategies.endgame import EndGame, end_game, tune_end_game
from pdgc_core.strategies.policies import CEsc, CMort

SPEC = make_model("model1")
SEEDS = episode_seeds(3, 200)


def test_the_rule_at_the_base_cesc_level_or_without_a_level_is_the_base_policy():
    base = CEsc(0.5)
    plain = rollout(SPEC, base, SEEDS)
    for rule in (end_game(SPEC, base, [0.5]), end_game(SPEC, base, [np.nan])):
        same = rollout(SPEC, rule, SEEDS)
        assert np.array_equal(same.reward, plain.reward) and np.array_equal(same.length, plain.length)


def test_only_the_last_year_changes():
    base = CEsc(0.5)
    plain = rollout(SPEC, base, SEEDS, record=True)
    rule = rollout(SPEC, end_game(SPEC, base, [0.2]), SEEDS, record=True)
    before = slice(0, SPEC.max_steps - 1)  # every year but the last: the same states and actions
    for name in ("X", "M_X", "reward"):
        assert np.array_equal(rule.trajectory[name][before], plain.trajectory[name][before]), name
    assert len(plain.trajectory["X"]) == SPEC.max_steps  # some episodes reach the last year
    assert not np.array_equal(rule.trajectory["M_X"][-1], plain.trajectory["M_X"][-1])
    reached = plain.length == SPEC.max_steps
    assert reached.any() and not np.array_equal(rule.reward[reached], plain.reward[reached])
    assert np.array_equal(rule.reward[~reached], plain.reward[~reached])


def test_a_two_fishery_rule_keeps_the_base_harvest_where_its_level_is_unset():
    spec = make_model("model4")
    base = CMort([0.1, 0.2])
    rule = EndGame(base, np.array([np.nan, 0.3]), spec.max_steps - 1, spec.harvested)
    pop = np.array([[0.6, 0.5, 0.4], [0.2, 0.1, 0.3]])
    assert np.array_equal(rule(pop, 10), base(pop))
    last = rule(pop, spec.max_steps - 1)
    assert np.array_equal(last[:, 0], base(pop)[:, 0])
    assert np.allclose(last[:, 1], np.maximum(1 - 0.3 / pop[:, 1], 0))


def test_the_tuned_rule_sells_off_below_the_base_escapement_and_gains_on_held_out_episodes():
    base = CEsc(0.5)
    tuned = tune_end_game(SPEC, base, grid=11, episodes=200, seed=1)
    assert tuned.escapement[0] < 0.5 and tuned.gain > 0
    best = tuned.table.loc[tuned.table["mean_reward"].idxmax()]
    assert best["E_X"] == tuned.escapement[0] and len(tuned.table) == 11
    assert tuned.policy.label == "CEsc + end game"
