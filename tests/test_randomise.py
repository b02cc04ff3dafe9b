"""Training across models: the one perturbation function, per-episode models in the VecEnv,
sigma = 0 as today's training, resume with a curriculum."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback

from pdgc_core.core.batch import FisheryBatch, param_row, rngs_from_seeds
from pdgc_core.core.models import make_model
from pdgc_core.core.perturb import DYNAMIC_PARAMS, episode_rng, perturb, perturbed_model
from pdgc_core.rl import TrainSettings, get_preset, train
from pdgc_core.rl.randomise import Randomisation, episode_params
from pdgc_core.rl.vecenv import FisheryVecEnv, action_to_mortality
from pdgc_core.study.sweeps import stability

COMMITTED = Path(__file__).resolve().parents[1] / "figures" / "stability-full"
TINY = get_preset("default", n_envs=4, n_steps=32, batch_size=64, n_epochs=2)
RUN = {"eval_every": 128, "eval_episodes": 5}
COMMAND = "pdgc train (test)"  # the same recorded command in every folder


def test_stability_uses_the_one_perturbation_function():
    assert stability.perturb is perturb and stability.DYNAMIC_PARAMS is DYNAMIC_PARAMS


@pytest.mark.parametrize("key", ["sigma0.0400_set000", "sigma0.1200_set017", "sigma0.2000_set099"])
def test_moved_perturbation_gives_the_committed_rows_parameters(key):
    row = json.loads((COMMITTED / f"{key}.json").read_text())
    rng, run_seed = stability.set_seeds(row["sigma_param"], row["set"], row["seed"])
    assert run_seed == row["run_seed"]
    params = perturb(make_model("model4"), row["sigma_param"], rng)
    assert params == {name[6:]: v for name, v in row.items() if name.startswith("param_")}


def test_randomisation_checks_and_curriculum():
    assert Randomisation(0.12).sigma_at(0) == 0.12
    ramp = Randomisation(0.2, ramp_steps=1000)
    assert [ramp.sigma_at(s) for s in (0, 500, 1000, 5000)] == [0.0, 0.1, 0.2, 0.2]
    for bad in (-0.1, 1.0, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match="randomisation strength"):
            Randomisation(bad)
    with pytest.raises(ValueError, match="--curriculum raises the strength of --randomise"):
        train("model4", TrainSettings(128, 0, TINY, curriculum=True), "unused")


def test_each_episode_runs_on_the_model_its_seed_perturbs():
    """Every env's episodes (the first and the next ones) step exactly as one episode of
    the perturbed Model 4 (its drifting r_X included) with the same seed."""
    spec, sigma, n_envs = make_model("model4"), 0.2, 3
    vec = FisheryVecEnv(spec, n_envs, seed=4, truncate=True, randomise=Randomisation(sigma))
    vec.reset()
    action = np.full((n_envs, 2), -0.6, dtype=np.float32)  # mortality 0.2 each
    checked = 0
    for _ in range(3):  # up to three episodes per env, each on its own model
        seeds = list(vec.current_seeds)
        singles = []
        for i, s in enumerate(seeds):
            params = perturb(spec, sigma, episode_rng(s))
            assert params != {k: spec.params[k] for k in params}
            np.testing.assert_array_equal(vec.batch.params[i], param_row(spec, params)[0])
            one = FisheryBatch(perturbed_model(spec, params), 1, truncate=True)
            one.reset(rngs_from_seeds([s]))
            singles.append(one)
        done = np.zeros(n_envs, dtype=bool)
        while not done.all():
            before = vec.batch.pop.copy()
            _, _, dones, _ = vec.step(action)
            for i, one in enumerate(singles):
                if done[i]:
                    continue
                np.testing.assert_array_equal(before[i], one.pop[0])
                one.step(action_to_mortality(action[:1]).astype(float))
                checked += 1
            done |= dones
        vec.reset()  # the next episode of every env, with its next seed
    assert checked > 3 * 200


def test_episode_params_follow_the_perturbation_of_each_seed():
    spec = make_model("model4")
    rows = episode_params(spec, 0.12, [5, 6])
    for row, s in zip(rows, (5, 6), strict=True):
        np.testing.assert_array_equal(row, param_row(spec, perturb(spec, 0.12, episode_rng(s)))[0])
    np.testing.assert_array_equal(episode_params(spec, 0.0, [5]), param_row(spec))


def test_sigma_zero_is_todays_training_bit_for_bit(tmp_path):
    plain = train("model4", TrainSettings(512, 3, TINY, **RUN), tmp_path / "plain", command=COMMAND)
    zero = train(
        "model4", TrainSettings(512, 3, TINY, randomise=0.0, **RUN), tmp_path / "zero", command=COMMAND
    )
    assert (tmp_path / "plain/agent.pt").read_bytes() == (tmp_path / "zero/agent.pt").read_bytes()
    cols = ["steps", "mean_episode_reward", "eval_mean_reward", "best_eval_reward"]
    assert plain.curve[cols].equals(zero.curve[cols])
    meta = json.loads((tmp_path / "zero/agent.json").read_text())
    assert meta["randomise"] == {"sigma": 0.0, "ramp_steps": 0}
    other = train(
        "model4", TrainSettings(512, 3, TINY, randomise=0.2, **RUN), tmp_path / "other", command=COMMAND
    )
    assert other.curve["eval_mean_reward"].tolist() != plain.curve["eval_mean_reward"].tolist()


class StopAfter(BaseCallback):
    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.steps:
            raise KeyboardInterrupt
        return True


def test_resumed_curriculum_run_equals_the_uninterrupted_one(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules["pdgc_core.rl.train"], "_clock", lambda: 0.0)
    kw = {"randomise": 0.2, "curriculum": True, "truncate": True, **RUN}
    train("model4", TrainSettings(1024, 2, TINY, **kw), tmp_path / "full", command=COMMAND)
    out = tmp_path / "stopped"
    with pytest.raises(KeyboardInterrupt):
        train("model4", TrainSettings(1024, 2, TINY, **kw), out, callback=StopAfter(900), command=COMMAND)
    train("model4", TrainSettings(1024, 2, TINY, **kw), out, resume=True, command=COMMAND)
    for name in ("agent.pt", "agent.json", "progress.csv"):
        assert (out / name).read_bytes() == (tmp_path / "full" / name).read_bytes(), name
    with pytest.raises(ValueError, match="randomisation"):
        train("model4", TrainSettings(2048, 2, TINY, **{**kw, "randomise": 0.1}), out, resume=True)


def test_cli_trains_across_models_with_a_curriculum(tmp_path, capsys):
    from pdgc_core.cli import main

    out = tmp_path / "run"
    tiny = [
        "--n-envs",
        "4",
        "--n-steps",
        "32",
        "--batch-size",
        "64",
        "--n-epochs",
        "2",
        "--eval-episodes",
        "5",
    ]
    args = [
        "train",
        "model4",
        "--steps",
        "256",
        "--out",
        str(out),
        "--randomise",
        "0.12",
        "--curriculum",
        *tiny,
    ]
    assert main(args + ["--quiet"]) == 0
    meta = json.loads((out / "agent.json").read_text())
    assert meta["randomise"] == {"sigma": 0.12, "ramp_steps": 128}
    bad = ["train", "model4", "--steps", "10", "--out", str(tmp_path / "x"), "--randomise", "-0.1"]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "randomise must be a number in [0, 1)" in err, err
