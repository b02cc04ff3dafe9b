"""Grid tuning: the study's grids, common random numbers, a derivable optimum."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import may_growth

from pdgc_core import CEsc, CMort, episode_seeds, make_model, near_optimal, simulate, tune
from pdgc_core.core.simulate import rollout
from pdgc_core.strategies.tuning import _policies, grid_points


def test_study_grids():
    m1, m3 = make_model("model1"), make_model("model3")
    names, pts = grid_points(m1, "cesc")
    assert names == ["E_X"] and len(pts) == 101 and pts.min() == 0 and pts.max() == 1
    names, pts = grid_points(m3, "cmort")
    assert names == ["M_X", "M_Y"] and pts.shape == (51 * 51, 2) and pts.max() == 0.5
    names, pts = grid_points(m3, "precautionary", 4)
    assert names == ["lower", "upper", "fmax"] and np.all(pts[:, 0] <= pts[:, 1])
    with pytest.raises(ValueError, match="strategy"):
        grid_points(m3, "greedy")
    with pytest.raises(ValueError, match="grid"):
        grid_points(m3, "cesc", 1)


def test_zero_noise_model1_cesc_optimum_is_derivable():
    # No noise, no start jitter: from X0 = 0.7 an escapement E < X0 takes X0 - E at the
    # first step; then every year the stock grows from E to E + g(E) and g(E) is taken, 199
    # more times. Escapements with g(E) <= 0 never harvest again after the first step.
    x0 = 0.7
    spec = make_model("model1", sigma=0.0, init_sd=0.0, x0=[x0])
    result = tune(spec, "cesc", episodes=2, seed=0)
    e = result.table["E_X"].to_numpy()
    g = may_growth(e)
    regular = (e < x0) & (g > 0) & (e + g > spec.threshold)
    predicted = (x0 - e) + (spec.max_steps - 1) * g
    np.testing.assert_allclose(result.table["mean_reward"][regular], predicted[regular], rtol=1e-9)
    assert result.best == [pytest.approx(e[regular][np.argmax(predicted[regular])])]
    assert result.best_row["survival"] == 1.0


def test_duplicate_grid_points_get_identical_scores():
    spec = make_model("model3")
    points = np.array([[0.3, 0.4], [0.1, 0.6], [0.3, 0.4]])
    r = rollout(spec, _policies("cesc", points, spec), episode_seeds(0, 20), batch_shape=(3,))
    np.testing.assert_array_equal(r.reward[0], r.reward[2])
    assert not np.array_equal(r.reward[0], r.reward[1])


def test_each_grid_point_scores_as_if_simulated_alone():
    spec = make_model("model3")
    result = tune(spec, "cmort", grid=3, episodes=8, seed=5)
    for _, row in result.table.iterrows():
        alone = simulate(spec, CMort([row["M_X"], row["M_Y"]]), 8, seed=5).episodes
        assert row["mean_reward"] == pytest.approx(alone["reward"].mean(), rel=1e-12)
        assert row["survival"] == pytest.approx(alone["survived"].mean())


def test_chunks_and_threads_do_not_change_the_table():
    spec = make_model("model2")
    a = tune(spec, "cesc", grid=11, episodes=6, seed=1, n_jobs=1)
    b = tune(spec, "cesc", grid=11, episodes=6, seed=1, n_jobs=2, chunk_episodes=12)
    pd.testing.assert_frame_equal(a.table, b.table)


def test_best_and_ridge_and_policy():
    seen = []
    result = tune("model3", "cesc", grid=4, episodes=5, seed=0, progress=seen.append)
    assert sum(seen) == 16
    table = result.table
    assert result.best_row["mean_reward"] == table["mean_reward"].max()
    ridge = near_optimal(result)
    assert result.best_row.name in ridge.index
    assert (ridge["mean_reward"] >= result.best_row["mean_reward"] - result.best_row["se_reward"]).all()
    policy = result.policy()
    assert isinstance(policy, CEsc)
    np.testing.assert_allclose(policy.escapement, result.best)


def test_precautionary_tuning_runs():
    result = tune("model1", "precautionary", grid=3, episodes=3, seed=0)
    assert set(result.params) == {"lower", "upper", "fmax"} and len(result.table) == 18
    assert result.policy().label == "Precautionary"
