"""The gymnasium environments: API checks, seeding, and equality with the simulator."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from pdgc_core import CEsc, FisheryEnv, episode_seeds, make_env, make_model, simulate


def test_check_env_passes(model_key):
    check_env(FisheryEnv(model_key), skip_render_check=True)


def test_registered_ids_and_keywords():
    env = gym.make("pdgc/Model3-v0", variant="KFLUC", beta=0.28)
    base = env.unwrapped
    assert base.spec_model.variant == "KFLUC" and base.spec_model.params["beta"] == 0.28
    assert env.action_space.shape == (2,)
    assert gym.make("pdgc/Model1-v0").observation_space.shape == (1,)


def test_observations_are_float32_inside_the_space(model_key):
    env = FisheryEnv(model_key)
    env.action_space.seed(0)
    obs, info = env.reset(seed=3)
    for _ in range(200):
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        np.testing.assert_allclose(obs, np.clip(info["population"] / 4.0, 0, 1), rtol=1e-6)
        obs, _, terminated, truncated, info = env.step(env.action_space.sample() * 0.3)
        if terminated or truncated:
            break


def _env_trajectory(spec, policy, seed):
    env = FisheryEnv(spec)
    env.reset(seed=seed)
    rows = []
    done = False
    while not done:
        pop = env.population
        action = policy(pop[None, :])[0]
        _, reward, terminated, truncated, info = env.step(action)
        rows.append(np.concatenate([pop, action, [info["harvest"], reward]]))
        done = terminated or truncated
    return np.array(rows)


@pytest.mark.parametrize(
    "spec",
    [
        make_model("model1"),
        make_model("model2"),
        make_model("model3"),
        make_model("model4"),
        make_model("model3", "KFLUC"),
        make_model("model4", "YABIOTIC"),
        make_model("model3", noise="additive"),
    ],
    ids=["model1", "model2", "model3", "model4", "KFLUC", "YABIOTIC", "additive"],
)
def test_env_and_simulator_give_identical_trajectories(spec):
    policy = CEsc([0.45] * spec.n_harvested, harvested=spec.harvested)
    seeds = episode_seeds(5, 3)
    traj = simulate(spec, policy, seeds=seeds, trajectories=True).trajectories
    cols = list(spec.species) + [f"M_{s}" for s in spec.harvested_names] + ["harvest", "reward"]
    for i, seed in enumerate(seeds):
        expected = traj[traj["episode"] == i][cols].to_numpy()
        np.testing.assert_array_equal(_env_trajectory(spec, policy, seed), expected)


def test_reset_seed_is_deterministic_and_seeds_differ():
    env = FisheryEnv("model3")
    a = env.reset(seed=11)[0]
    b = env.reset(seed=11)[0]
    c = env.reset(seed=12)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_truncation_after_200_steps_and_termination():
    env = FisheryEnv("model3", sigma_X=0.0, sigma_Y=0.0, sigma_Z=0.0)
    env.reset(seed=0)
    for t in range(200):
        _, _, terminated, truncated, info = env.step([0.0, 0.0])
        assert not terminated and truncated == (t == 199)
    assert info["t"] == 200
    env.reset(seed=0)
    pop = env.population
    _, reward, terminated, truncated, info = env.step([1.0, 0.0])
    assert terminated and not truncated
    assert info["penalty"] == -100.0 and info["harvest"] == pytest.approx(pop[0])
    assert reward == pytest.approx(pop[0] - 100.0)


def test_untruncated_env_runs_past_200_steps():
    env = FisheryEnv("model1", truncate=False, sigma=0.0)
    env.reset(seed=0)
    for _ in range(250):
        _, _, terminated, truncated, _ = env.step([0.0])
        assert not terminated and not truncated


@pytest.mark.parametrize(
    ("action", "message"),
    [([float("nan"), 0.1], "NaN"), ([0.1], "shape"), ([0.1, 0.2, 0.3], "shape"), (["a", "b"], "numbers")],
)
def test_bad_actions_raise_clear_errors(action, message):
    env = FisheryEnv("model3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="reset"):
        FisheryEnv("model1").step([0.1])


def test_symmetric_action_space_through_rescale_action():
    env = make_env("model1", symmetric=True)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    env.reset(seed=0)
    pop = env.unwrapped.population[0]
    _, _, _, _, info = env.step(np.array([-1.0], dtype=np.float32))
    assert info["harvest"] == 0.0
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.0], dtype=np.float32))  # the middle: M = 0.5
    assert info["harvest"] == pytest.approx(0.5 * pop)
