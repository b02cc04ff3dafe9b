"""The batched SB3 VecEnv behaves exactly like N gymnasium envs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env

from pdgc_core.core.envs import make_env
from pdgc_core.rl.vecenv import FisheryVecEnv


@pytest.mark.parametrize("model", ["model1", "model3"])
def test_single_env_passes_sb3_check(model):
    check_env(make_env(model, symmetric=True), warn=True)


@pytest.mark.parametrize(
    ("model", "truncate", "clock"),
    [("model1", False, False), ("model4", True, False), ("model2", False, False), ("model4", True, True)],
)
def test_vecenv_matches_gymnasium_envs(model, truncate, clock):
    n = 4
    vec = FisheryVecEnv(model, n, seed=7, truncate=truncate, time_feature=clock)
    envs = [make_env(model, symmetric=True, truncate=truncate, time_feature=clock) for _ in range(n)]
    started = [0] * n

    def next_seed(i):
        s = vec._seed_of(i, started[i])
        started[i] += 1
        return s

    obs = vec.reset()
    expected = np.stack([e.reset(seed=next_seed(i))[0] for i, e in enumerate(envs)])
    assert np.array_equal(obs, expected)
    rng = np.random.default_rng(1)
    k = vec.action_space.shape[0]
    finished = truncations = 0
    for _ in range(500):
        # mostly moderate fishing, sometimes heavy (extinctions) or out of range (clipping)
        actions = rng.uniform(-1.0, -0.5, (n, k)).astype(np.float32)
        actions[rng.random(n) < 0.004] = 1.5
        obs, rewards, dones, infos = vec.step(actions)
        assert obs.dtype == np.float32 and obs.shape == (n, vec.observation_space.shape[0])
        assert rewards.shape == (n,) and dones.dtype == np.bool_
        for i, env in enumerate(envs):
            o, r, term, trunc, info = env.step(actions[i])
            assert np.float32(r) == rewards[i]
            assert (term or trunc) == dones[i]
            # with the clock in view the step limit is the task's end, not a truncation
            assert infos[i]["TimeLimit.truncated"] == (trunc and not term and not clock)
            if clock:
                assert o[-1] == np.float32(min(info["t"] / 200, 1.0))
            assert infos[i]["harvest"] == info["harvest"]
            assert infos[i]["penalty"] == info["penalty"]
            if dones[i]:
                finished += 1
                truncations += trunc
                assert np.array_equal(infos[i]["terminal_observation"], o)
                o, _ = env.reset(seed=next_seed(i))
            else:
                assert np.array_equal(infos[i]["population"], info["population"])
            assert np.array_equal(o, obs[i])
    assert finished > 0
    assert (truncations > 0) == truncate


def test_vecenv_seeding_is_reproducible_and_disjoint_from_evaluation():
    from pdgc_core.core.batch import episode_seeds

    a, b = FisheryVecEnv("model3", 3, seed=5), FisheryVecEnv("model3", 3, seed=5)
    assert np.array_equal(a.reset(), b.reset())
    a.seed(6)
    assert not np.array_equal(a.reset(), b.reset())
    first = a.get_attr("episode_seed")
    assert not set(first) & set(episode_seeds(6, 50, stream=0))
    assert a.get_attr("render_mode") == [None] * 3
    assert a.env_is_wrapped(object) == [False] * 3


def test_vecenv_state_round_trip_continues_seed_sequence():
    a = FisheryVecEnv("model1", 2, seed=3)
    a.reset()
    a.step(np.ones((2, 1), dtype=np.float32))  # heavy fishing: both episodes end soon
    for _ in range(20):
        a.step(np.ones((2, 1), dtype=np.float32))
    b = FisheryVecEnv("model1", 2, seed=0)
    b.set_state(a.get_state())
    assert b.get_state() == a.get_state()
    with pytest.raises(ValueError, match="envs"):
        FisheryVecEnv("model1", 3).set_state(a.get_state())


def test_vecenv_episodes_continue_exactly_from_a_snapshot():
    import json

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, -0.7, (400, 3, 2)).astype(np.float32)  # light fishing: long episodes
    actions[:, 0] = 1.0  # but env 0 fishes everything: its episodes end
    a = FisheryVecEnv("model4", 3, seed=3)
    a.reset()
    for act in actions[:150]:
        a.step(act)
    seeds, (episodes, arrays) = json.loads(json.dumps(a.get_state())), a.get_episodes()
    episodes = json.loads(json.dumps(episodes))  # as a checkpoint stores it
    b = FisheryVecEnv("model4", 3, seed=0)
    b.set_state(seeds)
    b.set_episodes(episodes, arrays)
    ended, longest = 0, 0
    for act in actions[150:]:
        (oa, ra, da, ia), (ob, rb, db, ib) = a.step(act), b.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and np.array_equal(da, db)
        assert [i.get("episode", {}).get("r") for i in ia] == [i.get("episode", {}).get("r") for i in ib]
        ended, longest = ended + int(da.sum()), max(longest, int(b.batch.t.max()))
    assert ended and longest > 200  # both kinds of continuation were exercised
    with pytest.raises(ValueError, match="envs"):
        FisheryVecEnv("model4", 2).set_episodes(episodes, arrays)


def test_vecenv_rejects_bad_input():
    with pytest.raises(ValueError, match="n_envs"):
        FisheryVecEnv("model1", 0)
    vec = FisheryVecEnv("model3", 2)
    vec.reset()
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="NaN"):
        vec.step(np.full((2, 2), np.nan, dtype=np.float32))
