"""Across-seed statistics: known values, an independent implementation, and coverage."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from pdgc_core.strategies.policies import CMort
from pdgc_core.study.across_seeds import (
    across_seeds,
    bootstrap_replicates,
    evaluate_seeds,
    iqm,
    parse_seeds,
    probability_of_improvement,
)


def test_parse_seeds():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("7,2, 0") == [0, 2, 7]
    assert parse_seeds("0-2,9,1") == [0, 1, 2, 9]
    assert parse_seeds(3) == [3]
    assert parse_seeds([4, 1, 4]) == [1, 4]
    for bad in ("4-1", "a", "", "1,,x", "-1"):
        with pytest.raises(ValueError, match="seed"):
            parse_seeds(bad)


def test_iqm_known_values():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # drops 1, 2 and 7, 8
    assert iqm([0.0, 1.0, 2.0, 3.0, 1000.0]) == pytest.approx(2.0)  # drops 0 and 1000
    assert iqm([5.0]) == 5.0
    assert iqm([1.0, 3.0]) == 2.0  # too few to trim


def test_iqm_matches_scipy_trimmed_mean():
    rng = np.random.default_rng(1)
    for n in range(1, 30):
        x = rng.standard_normal(n) ** 3
        assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25))
    x = rng.standard_normal((7, 11))
    np.testing.assert_allclose(iqm(x, axis=1), stats.trim_mean(x, 0.25, axis=1))


def test_probability_of_improvement_known_values():
    assert probability_of_improvement([5.0, 6.0, 7.0], [1.0, 2.0]) == 1.0
    assert probability_of_improvement([1.0, 2.0], [5.0, 6.0, 7.0]) == 0.0
    same = np.array([1.0, 4.0, 2.0, 8.0])
    assert probability_of_improvement(same, same) == 0.5
    assert probability_of_improvement([3.0, 4.0], [1.0, 2.0, 3.5]) == pytest.approx(5 / 6)
    assert probability_of_improvement([1.0, 2.0, 3.0], [2.0]) == pytest.approx(0.5)


def test_probability_of_improvement_is_the_mann_whitney_statistic():
    rng = np.random.default_rng(2)
    x, y = rng.integers(0, 5, 9).astype(float), rng.integers(0, 5, 6).astype(float)  # with ties
    u = stats.mannwhitneyu(x, y, alternative="two-sided").statistic
    assert probability_of_improvement(x, y) == pytest.approx(u / (len(x) * len(y)))


def test_identical_strategies_stay_paired_in_every_replicate():
    rng = np.random.default_rng(3)
    runs = rng.normal(10, 1, size=(5, 40))
    reps = bootstrap_replicates({"a": runs, "b": runs.copy()}, n_boot=200)
    np.testing.assert_array_equal(reps["a"], reps["b"])
    _, pairs = across_seeds({"a": runs, "b": runs.copy()}, improve=[("a", "b")], n_boot=200)
    assert pairs.loc[0, ["probability", "ci_low", "ci_high"]].tolist() == [0.5, 0.5, 0.5]


def test_dominating_strategy_has_probability_one():
    rng = np.random.default_rng(4)
    low = rng.normal(0, 1, size=(1, 50))
    high = rng.normal(100, 1, size=(5, 50))
    table, pairs = across_seeds({"high": high, "low": low}, improve=[("high", "low")], n_boot=300)
    assert pairs.loc[0, ["probability", "ci_low", "ci_high"]].tolist() == [1.0, 1.0, 1.0]
    row = table.set_index("policy").loc["high"]
    per_run = high.mean(axis=1)
    assert row["mean"] == pytest.approx(per_run.mean())
    assert row["median"] == pytest.approx(np.median(per_run))
    assert row["sd"] == pytest.approx(per_run.std(ddof=1))
    assert row["min"] == pytest.approx(per_run.min())
    assert row["runs"] == 5
    assert np.isnan(table.set_index("policy").loc["low", "sd"])  # one run: no spread


def test_interval_covers_the_truth_at_about_the_nominal_rate():
    """Synthetic runs with a seed effect and a shared episode effect (common random numbers):
    the 95 % interval of the across-seed mean covers the true mean in roughly 95 % of trials."""
    truth, hits, trials = 3.0, 0, 300
    rng = np.random.default_rng(5)
    for t in range(trials):
        seed_effect = rng.normal(0, 1.0, size=(12, 1))
        episode_effect = rng.normal(0, 2.0, size=(1, 60))
        runs = truth + seed_effect + episode_effect + rng.normal(0, 1.0, size=(12, 60))
        table, _ = across_seeds({"x": runs}, n_boot=400, seed=t)
        hits += table.loc[0, "mean_ci_low"] <= truth <= table.loc[0, "mean_ci_high"]
    assert 0.87 <= hits / trials <= 0.99


def test_interval_ignoring_seeds_would_be_too_narrow():
    """With one run per strategy the interval reflects the episodes only; with many runs the
    seed-to-seed spread widens it."""
    rng = np.random.default_rng(6)
    runs = rng.normal(0, 3.0, size=(8, 1)) + rng.normal(0, 1.0, size=(8, 100))
    table, _ = across_seeds({"many": runs, "one": runs[:1]}, n_boot=500)
    width = (table["mean_ci_high"] - table["mean_ci_low"]).to_numpy()
    assert width[0] > 2 * width[1]


def test_bad_input():
    with pytest.raises(ValueError, match="same episodes"):
        across_seeds({"a": np.ones((2, 5)), "b": np.ones((2, 6))})
    with pytest.raises(ValueError, match="no scores"):
        across_seeds({"a": np.ones((2, 5))}, improve=[("a", "b")])


def test_evaluate_seeds_on_common_episodes():
    zero, fish = CMort([0.0, 0.0]), CMort([0.06, 0.06])
    res = evaluate_seeds(
        "model3",
        {"none": zero},
        {"A": {0: fish, 3: fish}, "B": {1: zero, 2: zero}},
        n_episodes=12,
        n_boot=200,
    )
    assert list(res.per_seed["train_seed"].astype("object").fillna(-1)) == [-1, 0, 3, 1, 2]
    a = res.per_seed[res.per_seed["policy"] == "A"]["mean_reward"].to_numpy()
    assert a[0] == a[1]  # same policy, same episodes, same score
    imp = res.improvement.set_index(["policy", "over"])["probability"]
    assert imp[("A", "none")] == 1.0  # fishing beats not fishing on Model 3 (zero reward)
    assert imp[("B", "none")] == 0.5
    across = res.across.set_index("policy")
    assert across.loc["A", "sd"] == 0.0 and across.loc["A", "runs"] == 2
    assert across.loc["none", "mean"] == 0.0
    assert {"survival", "worst_survival", "mean_harvest"} <= set(res.across.columns)
    assert len(res.episodes) == 5 * 12


def test_seed_tables_put_across_seed_rows_beside_per_seed_rows():
    from pdgc_core.study.across_seeds import seed_dependence_lines, seed_table, summary_table

    low, high = CMort([0.02, 0.02]), CMort([0.06, 0.06])
    res = {
        "model3": evaluate_seeds(
            "model3", {"CMort": low}, {"PPO": {0: high, 1: low, 2: high}}, n_episodes=10, n_boot=100
        )
    }
    table = seed_table(res)
    assert list(table["seed"]) == ["tuned", "0", "1", "2", "all"]
    ppo = table[table["policy"] == "PPO"].set_index("seed")["mean_reward"]
    assert ppo["all"] == pytest.approx(ppo[["0", "1", "2"]].mean())
    assert table.set_index("seed").loc["all", "worst"] == pytest.approx(ppo[["0", "1", "2"]].min())
    summary = summary_table(res).set_index("policy")
    assert summary["normalised_reward"].max() == 1.0
    (line,) = seed_dependence_lines(res)
    assert line.startswith("Model 3, PPO: 3 seeds") and "P(PPO > CMort) = 0.83" in line  # 1 + 0.5 + 1
