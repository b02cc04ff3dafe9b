"""The batched simulator: determinism, chunking, and its tables agreeing with each other."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pdgc_core import CEsc, CMort, episode_seeds, make_model, simulate
from pdgc_core.core.simulate import EPISODE_COLUMNS


@pytest.fixture(scope="module")
def model3_run():
    return simulate("model3", CEsc([0.4, 0.4], harvested=(0, 1)), 12, seed=4, trajectories=True)


def test_same_seed_same_table_and_different_seeds_differ():
    policy = CMort([0.3, 0.3])
    a = simulate("model3", policy, 10, seed=1).episodes
    b = simulate("model3", policy, 10, seed=1).episodes
    c = simulate("model3", policy, 10, seed=2).episodes
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["reward"], c["reward"])


def test_explicit_seeds_match_derived_seeds():
    policy = CMort([0.2])
    a = simulate("model1", policy, 6, seed=9).episodes
    b = simulate("model1", policy, seeds=episode_seeds(9, 6)).episodes
    pd.testing.assert_frame_equal(a, b)


def test_episode_seed_streams_are_distinct():
    assert set(episode_seeds(0, 50, stream=0)).isdisjoint(episode_seeds(0, 50, stream=1))
    assert episode_seeds(0, 5) == episode_seeds(0, 10)[:5]
    with pytest.raises(ValueError, match="seed"):
        episode_seeds(-1, 5)
    with pytest.raises(ValueError, match="seed"):
        episode_seeds(1.5, 5)


def test_chunking_gives_the_same_tables():
    policy = CEsc([0.4, 0.4], harvested=(0, 1))
    whole = simulate("model3", policy, 23, seed=2, trajectories=True)
    parts = simulate("model3", policy, 23, seed=2, trajectories=True, chunk=5)
    pd.testing.assert_frame_equal(whole.episodes, parts.episodes)
    pd.testing.assert_frame_equal(whole.trajectories, parts.trajectories)


def test_tables_have_the_documented_columns(model3_run):
    assert list(model3_run.episodes.columns) == EPISODE_COLUMNS
    expected = ["t", "episode", "X", "Y", "Z", "M_X", "M_Y", "harvest", "reward"]
    assert list(model3_run.trajectories.columns) == expected


def test_trajectories_add_up_to_the_episode_table(model3_run):
    ep, traj = model3_run.episodes, model3_run.trajectories
    per = traj.groupby("episode")
    np.testing.assert_array_equal(per.size().to_numpy(), ep["length"].to_numpy())
    np.testing.assert_allclose(per["reward"].sum().to_numpy(), ep["reward"], rtol=1e-12)
    np.testing.assert_allclose(per["harvest"].sum().to_numpy(), ep["harvest"], rtol=1e-12)
    last = per["reward"].last().to_numpy()
    np.testing.assert_allclose(ep["study_reward"], ep["reward"] - last, rtol=1e-12, atol=1e-12)
    assert (ep["survived"] == (ep["length"] == 200)).all()


def test_zero_noise_makes_seeds_irrelevant():
    spec = make_model("model3", sigma_X=0.0, sigma_Y=0.0, sigma_Z=0.0, init_sd=0.0)
    rewards = simulate(spec, CMort([0.2, 0.2]), 5, seed=0).episodes["reward"]
    assert np.ptp(rewards) == 0.0


def test_bad_episode_counts():
    with pytest.raises(ValueError, match="episodes"):
        simulate("model1", CMort([0.1]), 0, seed=0)
    with pytest.raises(ValueError, match="seed"):
        simulate("model1", CMort([0.1]), 5, seed=-3)


def test_policy_with_nan_output_is_rejected():
    with pytest.raises(ValueError, match="NaN"):
        simulate("model1", lambda pop: np.full(pop.shape, np.nan), 3, seed=0)


def test_policy_with_wrong_output_shape_is_rejected():
    with pytest.raises(ValueError, match="shape"):
        simulate("model3", lambda pop: np.zeros(pop.shape[:-1] + (3,)), 3, seed=0)
