"""The clocks a time-aware agent may see: their values at known steps, the recorded form of a
setting, and the env, the batch and the VecEnv showing the same clock."""

from __future__ import annotations

import numpy as np
import pytest

from pdgc_core.core.batch import FisheryBatch, rngs_from_seeds
from pdgc_core.core.clock import CLOCKS, clock_inputs, clock_setting, clock_width
from pdgc_core.core.envs import FisheryEnv

T = 200


def test_each_clock_at_known_steps():
    t = np.array([0, 100, 197, 198, 199, 200])
    assert np.array_equal(clock_inputs(t, T, True)[:, 0], np.float32(np.minimum(t / T, 1)))
    left = clock_inputs(t, T, "left")[:, 0]
    assert left[-2] == 1 and left[-3] == 0.5 and left[0] == np.float32(1 / T) and left[-1] == 1
    assert np.all(np.diff(left[:-1]) > 0)  # rising to the final year
    onehot = clock_inputs(t, T, "last3")
    assert onehot.tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 1, 0], [1, 0, 0], [0, 0, 0]]
    assert clock_inputs(t, T, None).shape == (6, 0)


def test_a_setting_is_recorded_as_before_and_an_unknown_clock_is_refused():
    assert clock_setting(True) is True and clock_setting("fraction") is True
    assert clock_setting(False) is False and clock_setting(None) is False
    assert clock_setting("left") == "left" and clock_width("last3") == 3 and clock_width(False) == 0
    with pytest.raises(ValueError, match="unknown time input 'hours'"):
        clock_setting("hours")


@pytest.mark.parametrize("kind", list(CLOCKS))
def test_env_and_batch_show_the_same_clock(kind):
    env = FisheryEnv("model3", time_feature=kind)
    n = env.spec_model.n_species
    assert env.observation_space.shape == (n + CLOCKS[kind],)
    obs, _ = env.reset(seed=5)
    batch = FisheryBatch(env.spec_model, 1)
    batch.reset(rngs_from_seeds([5]))
    for _ in range(3):
        assert np.array_equal(obs, batch.observe(kind)[0])
        obs, *_ = env.step(np.full(env.action_space.shape, 0.1, dtype=np.float32))
        batch.step(np.full((1, env.spec_model.n_harvested), 0.1))
    assert np.array_equal(obs[n:], clock_inputs(3, T, kind))


@pytest.mark.parametrize("kind", ["left", "last3"])
def test_an_agent_trained_on_another_clock_acts_as_the_live_model(tmp_path, kind):
    pytest.importorskip("stable_baselines3")
    import torch

    from pdgc_core.rl import TrainSettings, get_preset, train
    from pdgc_core.rl.algos.agent import load_agent
    from pdgc_core.rl.algos.models import LivePolicy

    preset = get_preset("default", n_envs=8, n_steps=32, batch_size=64, n_epochs=2)
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        how = {"time_feature": kind, "eval_every": 10_000, "eval_episodes": 4}
        run = train("model1", TrainSettings(256, 0, preset, **how), tmp_path / kind)
        policy = load_agent(run.out_dir)
        pop = np.random.default_rng(1).uniform(0, 1, (6, 1))
        t = np.array([0, 50, 196, 197, 198, 199])
        assert policy.time_aware and policy.label == f"PPO (time-aware, {kind})"
        assert (
            policy.metadata["time_feature"] == kind and f"--time-feature {kind}" in policy.metadata["command"]
        )
        np.testing.assert_array_equal(policy(pop, t), LivePolicy("ppo", run.model, run.spec)(pop, t))
    finally:
        torch.set_num_threads(old)
