"""Time-aware PPO: the clock in the observation, training with it, the shipped agents."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


from pdgc_core.core.batch import FisheryBatch, episode_seeds, rngs_from_seeds
from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.rl import AgentPolicy, TrainSettings, get_preset, train
from pdgc_core.rl.vecenv import action_to_mortality
from pdgc_core.strategies.policies import parse_policy

SMALL = get_preset("default", n_envs=16, n_steps=64, batch_size=256, n_epochs=2)


def test_observe_appends_the_clock_only_when_asked():
    batch = FisheryBatch(make_model("model3"), 3)
    batch.reset(rngs_from_seeds(episode_seeds(0, 3)))
    for _ in range(5):
        batch.step(np.zeros((3, 2)))
    assert np.array_equal(batch.observe(), batch.observation)
    obs = batch.observe(time_feature=True)
    assert obs.shape == (3, 4) and obs.dtype == np.float32
    assert np.array_equal(obs[:, :3], batch.observation)
    assert np.all(obs[:, 3] == np.float32(5 / 200))


def test_time_aware_policy_acts_like_sb3_and_needs_the_step(tmp_path):
    # one held-out score, at the end: the kept agent is the final model's actor
    run = {"truncate": True, "time_feature": True, "eval_every": 4096, "eval_episodes": 10}
    sb3 = train("model1", TrainSettings(2048, 0, SMALL, **run), tmp_path).model
    ppo = AgentPolicy.load(tmp_path)
    assert ppo.time_aware and ppo.label == "PPO (time-aware)"
    rng = np.random.default_rng(0)
    pop = rng.uniform(0, 1.5, (300, 1))
    t = rng.integers(0, 200, 300)
    norm = ppo.obs_norm
    obs = np.column_stack([np.clip(pop / 4, 0, 1), t / 200]).astype(np.float32)
    obs = np.clip((obs - np.array(norm["mean"])) / np.sqrt(np.array(norm["var"]) + norm["epsilon"]), -10, 10)
    action, _ = sb3.predict(obs.astype(np.float32), deterministic=True)
    assert np.array_equal(ppo(pop, t), np.clip(action_to_mortality(action).astype(float), 0, 1))
    with pytest.raises(ValueError, match="sees the time"):
        ppo(pop)
    with pytest.raises(ValueError, match="other settings"):
        train("model1", TrainSettings(4096, 0, SMALL, truncate=True), tmp_path, resume=True)


@pytest.mark.parametrize("model", ["model1", "model2", "model3", "model4"])
def test_shipped_time_aware_agents_load_and_use_the_clock(model):
    policy = parse_policy("ppo-t:pretrained", model)
    assert policy.time_aware
    n = policy.spec.n_species
    pop = np.full((200, n), 0.6)
    m = policy(pop, np.arange(200))
    assert m.shape == (200, policy.spec.n_harvested) and np.all((m >= 0) & (m <= 1))
    assert np.ptp(m) > 0  # the same state is fished differently at different steps
    r = rollout(policy.spec, policy, episode_seeds(0, 20))
    assert r.reward.mean() > 0
