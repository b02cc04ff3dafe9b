"""Measurement and implementation noise: off is today, on moves only its own part."""

from __future__ import annotations

import hashlib
import json

import gymnasium as gym
import numpy as np
import pytest

import pdgc_core as pc
from pdgc_core.core.batch import FisheryBatch, episode_seeds, noise_generators, rngs_from_seeds
from pdgc_core.core.dynamics import measured, realised_mortality
from pdgc_core.core.models import spec_from_dict
from pdgc_core.rl.vecenv import FisheryVecEnv
from pdgc_core.strategies.policies import parse_policy


def _digest(values: object) -> str:
    return hashlib.sha256(np.ascontiguousarray(values, dtype=float).tobytes()).hexdigest()[:16]


# digests of the code before noise existed (commit 40b4bc0), same calls
BEFORE = {
    ("model1", "cesc:0.5"): ("792c28ac4879b1ec", "a3830a480946c5cc"),
    ("model3", "cmort:0.27,0.26"): ("4d263f00ed2486c6", "675e476fa43fe5af"),
    ("model4", "precautionary:0.1,0.6,0.3"): ("80c6887e55dc449e", "be61cb154456f2cb"),
}


@pytest.mark.parametrize(("model", "policy"), list(BEFORE))
def test_zero_noise_is_bit_identical_to_before(model: str, policy: str) -> None:
    spec = pc.make_model(model, obs_noise=0.0, impl_noise=0.0)
    assert spec == pc.make_model(model) and spec.to_dict() == pc.make_model(model).to_dict()
    r = pc.simulate(spec, parse_policy(policy, spec), 64, seed=3, trajectories=True)
    assert (_digest(r.episodes.reward), _digest(r.trajectories.X)) == BEFORE[(model, policy)]


def test_zero_noise_vecenv_observations_are_bit_identical_to_before() -> None:
    vec = FisheryVecEnv("model4", 8, seed=5)
    frames = [vec.reset()]
    for _ in range(300):
        vec.step_async(np.full((8, 2), -0.4))
        frames.append(vec.step_wait()[0])
    assert _digest(np.array(frames)) == "804f15e9ae4b3676"


def _constant(m: float, k: int):
    return lambda pop: np.full(pop.shape[:-1] + (k,), m)


@pytest.mark.parametrize("s_m", [0.05, 0.3])
def test_measurement_noise_leaves_constant_mortality_trajectories_bit_identical(s_m: float) -> None:
    plain = pc.simulate("model3", _constant(0.2, 2), 40, seed=2, trajectories=True)
    spec = pc.make_model("model3", obs_noise=s_m)
    noisy = pc.simulate(spec, _constant(0.2, 2), 40, seed=2, trajectories=True)
    for col in ("X", "Y", "Z", "harvest", "reward"):
        assert np.array_equal(plain.trajectories[col], noisy.trajectories[col])
    # the policy saw estimates, not the truth
    assert not np.array_equal(noisy.trajectories["X_obs"], noisy.trajectories["X"])


def test_process_noise_is_common_across_noise_levels() -> None:
    seeds = episode_seeds(0, 6)
    blocks = []
    for s in (0.0, 0.1, 0.3):
        batch = FisheryBatch(pc.make_model("model4", obs_noise=s, impl_noise=s), 6)
        batch.reset(rngs_from_seeds(seeds))
        blocks.append((batch.pop.copy(), batch._noise.copy()))
    for pop, noise in blocks[1:]:
        assert np.array_equal(pop, blocks[0][0]) and np.array_equal(noise, blocks[0][1])


def test_implementation_error_is_the_documented_factor() -> None:
    spec = pc.make_model("model3", impl_noise=0.3)
    seeds = episode_seeds(4, 5)
    batch = FisheryBatch(spec, 5)
    batch.reset(rngs_from_seeds(seeds))
    pop = batch.pop.copy()
    out = batch.step(np.full((5, 2), 0.4))
    # the first step's normals, drawn independently from the episodes' own generators
    e = np.array([noise_generators(rng)[1].standard_normal((200, 2))[0] for rng in rngs_from_seeds(seeds)])
    want = np.minimum(0.4 * np.exp(0.3 * e - 0.045), 1.0) * pop[:, :2]
    np.testing.assert_allclose(out.catch, want, rtol=1e-12)
    assert not np.allclose(out.catch, 0.4 * pop[:, :2])


def test_realised_mortality_is_unbiased_and_clipped() -> None:
    e = np.random.default_rng(0).standard_normal(200_000)
    m = np.array([realised_mortality(0.2, 0.3, v) for v in e[:20_000]])
    assert abs(m.mean() - 0.2) < 3 * m.std() / np.sqrt(m.size)
    assert realised_mortality(0.9, 0.5, 3.0) == 1.0 and realised_mortality(0.37, 0.0, 2.0) == 0.37
    ratio = measured(np.ones(e.size), 0.2, e)
    assert abs(ratio.mean() - 1.0) < 0.003 and abs(np.log(ratio).std() - 0.2) < 0.002
    assert np.all(measured(np.ones(3), 0.9, np.array([-5.0, 0.0, 1.0]), "normal") >= 0)


def test_env_observes_the_estimate_and_info_has_the_truth() -> None:
    env = gym.make("pdgc/Model3-v0", obs_noise=0.2, impl_noise=0.1)
    obs, info = env.reset(seed=0)
    ratios = []
    for _ in range(50):
        obs, _, term, trunc, info = env.step(np.array([0.1, 0.1], dtype=np.float32))
        ratios.append(obs[:2] * 4.0 / info["population"][:2])
        if term or trunc:
            break
    log_ratio = np.log(np.array(ratios))
    assert 0.1 < log_ratio.std() < 0.3  # the estimate is off by about s_m = 0.2 in log terms


def test_batch_state_round_trip_keeps_the_errors() -> None:
    spec = pc.make_model("model4", obs_noise=0.1, impl_noise=0.2)
    a = FisheryBatch(spec, 3, truncate=False)
    a.reset(rngs_from_seeds(episode_seeds(1, 3)))
    for _ in range(150):
        a.step(np.full((3, 2), 0.05))
    rngs, arrays = a.get_state()
    b = FisheryBatch(spec, 3, truncate=False)
    b.set_state(rngs, arrays)
    for _ in range(120):  # across a block boundary: new errors are drawn alike
        assert np.array_equal(a.estimate, b.estimate)
        assert np.array_equal(a.step(np.full((3, 2), 0.05)).catch, b.step(np.full((3, 2), 0.05)).catch)


@pytest.mark.parametrize("bad", [1.0, -0.1, float("nan"), "x"])
def test_bad_noise_levels_are_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="obs_noise"):
        pc.make_model("model1", obs_noise=bad)
    with pytest.raises(ValueError, match="impl_noise"):
        pc.make_model("model1", impl_noise=bad)


def test_noise_levels_survive_to_dict() -> None:
    spec = pc.make_model("model3", obs_noise=0.1, impl_noise=0.2)
    again = spec_from_dict(spec.to_dict())
    assert (again.obs_noise, again.impl_noise) == (0.1, 0.2) and spec.noisy


@pytest.mark.parametrize("command", ["simulate", "evaluate", "tune", "train", "smooth"])
@pytest.mark.parametrize(
    ("flag", "value"), [("--obs-noise", "1.0"), ("--impl-noise", "-0.1"), ("--obs-noise", "x")]
)
def test_cli_refuses_bad_noise_levels(command: str, flag: str, value: str, capsys) -> None:
    from pdgc_core.cli import main

    with pytest.raises(SystemExit) as exit_:
        main([command, "model1", flag, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdgc: error:") and "noise level" in err[0]


def test_cli_evaluate_under_noise_differs_and_zero_is_the_default(capsys) -> None:
    from pdgc_core.cli import main

    means = []
    for flags in ([], ["--obs-noise", "0", "--impl-noise", "0"], ["--obs-noise", "0.2"]):
        assert main(["evaluate", "model1", "--policy", "cesc:0.5", "--episodes", "30", "--json", *flags]) == 0
        means.append(json.loads(capsys.readouterr().out)[0]["mean_reward"])
    assert means[0] == means[1] != means[2]


def test_vecenv_episodes_with_noise_survive_a_torch_checkpoint() -> None:
    torch = pytest.importorskip("torch")
    spec = pc.make_model("model3", obs_noise=0.2, impl_noise=0.2)
    a, b = FisheryVecEnv(spec, 4, seed=1), FisheryVecEnv(spec, 4, seed=1)
    a.reset()
    act = np.full((4, 2), -0.5)
    for _ in range(30):
        a.step_async(act)
        a.step_wait()
    episodes, arrays = a.get_episodes()
    tensors = {k: torch.from_numpy(np.array(v, copy=True)) for k, v in arrays.items()}  # as train saves
    b.set_state(a.get_state())
    b.set_episodes(episodes, {k: v.numpy() for k, v in tensors.items()})
    for _ in range(20):
        a.step_async(act)
        b.step_async(act)
        (oa, ra, *_), (ob, rb, *_) = a.step_wait(), b.step_wait()
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)


def test_vecenv_stack_shows_the_last_k_observations() -> None:
    spec = pc.make_model("model1", obs_noise=0.2)
    single = FisheryVecEnv(spec, 3, seed=2, truncate=True)
    stacked = FisheryVecEnv(spec, 3, seed=2, truncate=True, stack=3)
    o1 = single.reset()
    hist = [[o1[e]] * 3 for e in range(3)]  # each env's last three single observations
    assert np.array_equal(stacked.reset(), np.array([np.concatenate(h) for h in hist]))
    act = np.full((3, 1), 0.6)  # heavy fishing: episodes end and restart within the run
    restarts = 0
    for _ in range(80):
        single.step_async(act)
        stacked.step_async(act)
        o1, _, d1, i1 = single.step_wait()
        o3, _, d3, i3 = stacked.step_wait()
        assert np.array_equal(d1, d3)
        for e in range(3):
            if d1[e]:
                restarts += 1
                final = hist[e][1:] + [i1[e]["terminal_observation"]]
                assert np.array_equal(i3[e]["terminal_observation"], np.concatenate(final))
                hist[e] = [o1[e]] * 3
            else:
                hist[e] = hist[e][1:] + [o1[e]]
            assert np.array_equal(o3[e], np.concatenate(hist[e]))
    assert restarts > 0


def test_stacked_ppo_policy_keeps_its_history_per_episode() -> None:
    pytest.importorskip("torch")
    import torch

    from pdgc_core.rl.algos.agent import AgentPolicy

    torch.manual_seed(0)
    spec = pc.make_model("model1")
    net = {
        "layer0.weight": torch.randn(4, 3),
        "layer0.bias": torch.zeros(4),
        "layer1.weight": torch.randn(1, 4),
        "layer1.bias": torch.zeros(1),
    }
    policy = AgentPolicy(net, spec, {"algo": "ppo", "stack": 3})
    assert policy.time_aware
    pops = [np.array([[0.5], [0.6]]), np.array([[0.4], [0.7]]), np.array([[0.3], [0.2]])]
    got = [policy(p, np.array([t, t])) for t, p in enumerate(pops)]
    obs = [np.clip(p / 4.0, 0, 1).astype(np.float32) for p in pops]

    def direct(*views: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            a = policy.net(torch.from_numpy(np.concatenate(views, axis=1))).numpy()
        return np.clip((np.clip(a, -1, 1) + 1) / 2, 0, 1)

    np.testing.assert_allclose(got[0], direct(obs[0], obs[0], obs[0]), rtol=1e-6)
    np.testing.assert_allclose(got[2], direct(obs[0], obs[1], obs[2]), rtol=1e-6)
    # episode 1 restarts at t = 0: its history is its new observation only
    again = policy(pops[0], np.array([3, 0]))
    np.testing.assert_allclose(again[1], direct(obs[0], obs[0], obs[0])[1], rtol=1e-6)
    np.testing.assert_allclose(again[0], direct(obs[1], obs[2], obs[0])[0], rtol=1e-6)
    with pytest.raises(ValueError, match="policy\\(pop, t\\)"):
        policy(pops[0])


def test_stacked_training_resumes_and_refuses_another_stack(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl.train import ResumeError, TrainSettings, train

    spec = pc.make_model("model1", obs_noise=0.2)
    out = tmp_path / "run"
    train(spec, TrainSettings(8192, 0, stack=2, eval_episodes=5), out)
    with pytest.raises(ResumeError, match="stacked observations"):
        train(spec, TrainSettings(16384, 0, stack=3, eval_episodes=5), out, resume=True)
    done = train(spec, TrainSettings(16384, 0, stack=2, eval_episodes=5), out, resume=True)
    assert done.steps >= 16384 and done.policy.stack == 2
