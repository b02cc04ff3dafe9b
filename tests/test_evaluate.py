"""The honest evaluator: common random numbers, both readings of reward, intervals."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pdgc_core import CEsc, CMort, episode_seeds, evaluate, simulate
from pdgc_core.strategies.evaluate import EVALUATION_COLUMNS, bootstrap_ci

CMORT = CMort([0.3, 0.3])
SUMMARY = ["mean_reward", "ci_low", "ci_high", "mean_harvest", "mean_penalty", "mean_length", "survival"]


def test_identical_policies_get_identical_rows():
    ev = evaluate("model3", {"a": CMORT, "b": CMort([0.3, 0.3]), "c": CMort([0.1, 0.1])}, 30, seed=2)
    rows = ev.summary.set_index("policy")
    pd.testing.assert_series_equal(rows.loc["a"], rows.loc["b"], check_names=False)
    assert rows.loc["a", "mean_reward"] != rows.loc["c", "mean_reward"]


def test_honest_and_study_readings():
    seeds = episode_seeds(4, 25)
    honest = evaluate("model3", [CMORT], 25, seed=4).episodes
    study = evaluate("model3", [CMORT], 25, seed=4, counting="study").summary.iloc[0]
    traj = simulate("model3", CMORT, seeds=seeds, trajectories=True).trajectories
    last = traj.groupby("episode")["reward"].last().to_numpy()
    np.testing.assert_array_equal(honest["seed"].to_numpy(), np.asarray(seeds, dtype=np.uint64))
    np.testing.assert_allclose(honest["score"], honest["harvest"] + honest["penalty"], rtol=1e-12)
    np.testing.assert_allclose(honest["study_reward"], honest["score"] - last, rtol=1e-12, atol=1e-12)
    assert study["mean_reward"] == pytest.approx(honest["study_reward"].mean())
    assert study["mean_honest_reward"] == pytest.approx(honest["score"].mean())
    assert (honest["penalty"] < 0).any(), "a harsh enough policy makes the two readings differ"


def test_interval_contains_the_mean_and_shrinks():
    policy = CEsc([0.5, 0.5], harvested=(0, 1))
    widths = []
    for n in (25, 400):
        row = evaluate("model3", [policy], n, seed=1).summary.iloc[0]
        assert row["ci_low"] <= row["mean_reward"] <= row["ci_high"]
        assert row["survival_ci_low"] <= row["survival"] <= row["survival_ci_high"]
        widths.append(row["ci_high"] - row["ci_low"])
    assert widths[1] < widths[0] / 2  # about 1 / sqrt(16) in theory


def test_bootstrap_ci_of_a_constant():
    idx = np.random.default_rng(0).integers(0, 10, size=(100, 10))
    assert bootstrap_ci(np.full(10, 3.0), idx) == (3.0, 3.0)


def test_summary_columns_and_labels():
    ev = evaluate("model1", [CMort([0.1]), CEsc([0.5])], 5, seed=0)
    assert list(ev.summary["policy"]) == ["CMort", "CEsc"]
    for col in SUMMARY:
        assert np.isfinite(ev.summary[col]).all()
    assert len(ev.episodes) == 10


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"counting": "lenient"}, "counting"), ({"n_episodes": 0}, "episodes"), ({"seed": -1}, "seed")],
)
def test_bad_evaluate_inputs(kwargs, message):
    args = {"n_episodes": 5, "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=message):
        evaluate("model1", [CMort([0.1])], **args)


def test_no_policies():
    with pytest.raises(ValueError, match="at least one"):
        evaluate("model1", {}, 5, seed=0)


def test_every_summary_holds_the_evaluation_columns_with_the_policy_first():
    result = evaluate("model1", {"CEsc": CEsc([0.5]), "CMort": CMort([0.05])}, n_episodes=3, seed=0)
    assert EVALUATION_COLUMNS[0] == "policy"
    assert set(EVALUATION_COLUMNS) <= set(result.summary.columns)
    row = result.summary.set_index("policy").loc["CEsc"]
    ep = result.episodes[result.episodes["policy"] == "CEsc"]
    assert row["mean_length"] == ep["length"].mean() and row["survival"] == ep["survived"].mean()
