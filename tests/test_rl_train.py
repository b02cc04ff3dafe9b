"""PPO training (tiny budgets), resume, saved policies and their metadata."""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3.common.callbacks import BaseCallback

from pdgc_core.core.models import make_model
from pdgc_core.rl import AgentPolicy, TrainSettings, get_preset, train
from pdgc_core.rl.algos.models import build_model
from pdgc_core.rl.vecenv import action_to_mortality
from pdgc_core.strategies.evaluate import evaluate

SMALL = get_preset("default", n_envs=16, n_steps=64, batch_size=256, n_epochs=4)  # 1024 steps/rollout


@dataclass(frozen=True, eq=False)
class UniformRandom:
    """Uniformly random mortality each step (a vectorised policy with its own generator)."""

    seed: int = 0
    label: str = "random"

    def __post_init__(self):
        object.__setattr__(self, "rng", np.random.default_rng(self.seed))

    def __call__(self, pop):
        return self.rng.random(pop.shape[:-1] + (1,))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_m1")
    result = train("model1", TrainSettings(12_288, 0, SMALL, eval_every=4096, eval_episodes=50), out)
    return out, result


def test_training_beats_a_random_policy_on_model1(trained):
    out, _ = trained
    ppo = AgentPolicy.load(out)
    ev = evaluate("model1", {"PPO": ppo, "random": UniformRandom(1)}, n_episodes=200, seed=3)
    s = ev.summary.set_index("policy")
    assert s.loc["PPO", "ci_low"] > s.loc["random", "ci_high"]
    assert s.loc["PPO", "mean_length"] > s.loc["random", "mean_length"]


def test_curve_checkpoints_and_metadata(trained):
    out, result = trained
    assert result.steps >= 12_288
    curve = result.curve
    assert list(curve["steps"]) == sorted(curve["steps"]) and len(curve) >= 3
    assert curve["best_eval_reward"].iloc[-1] == pytest.approx(curve["eval_mean_reward"].max())
    assert (out / "progress.csv").is_file()
    assert 1 <= len(list((out / "checkpoints").glob("ckpt_*"))) <= 2
    meta = json.loads((out / "agent.json").read_text())
    assert meta["model"] == "model1" and meta["seed"] == 0 and meta["preset"] == "default"
    assert meta["best_eval_reward"] == pytest.approx(result.best_eval_reward)
    assert meta["steps"] == result.best_steps and meta["total_steps"] == result.steps
    assert meta["hyperparameters"]["n_envs"] == 16 and meta["command"].startswith("pdgc train model1")
    assert meta["label"] == "PPO"
    assert not list(out.rglob("*.zip")) and not list(out.rglob("*.pkl"))


def test_saved_policy_acts_exactly_like_sb3(trained):
    out, _ = trained
    ppo = AgentPolicy.load(out)
    sb3 = build_model("ppo", ppo.spec, SMALL, 0)
    saved = torch.load(out / "agent.pt", weights_only=True)
    actor = [*sb3.policy.mlp_extractor.policy_net[::2], sb3.policy.action_net]  # its linear layers
    for i, layer in enumerate(actor):
        layer.load_state_dict({"weight": saved[f"layer{i}.weight"], "bias": saved[f"layer{i}.bias"]})
    pop = np.random.default_rng(0).uniform(0, 1.5, (300, 1))
    norm = ppo.obs_norm
    obs = np.clip(pop / 4, 0, 1).astype(np.float32)
    obs = np.clip((obs - np.array(norm["mean"])) / np.sqrt(np.array(norm["var"]) + norm["epsilon"]), -10, 10)
    action, _ = sb3.predict(obs.astype(np.float32), deterministic=True)
    expected = np.clip(action_to_mortality(action).astype(float), 0, 1)
    assert np.array_equal(ppo(pop), expected)
    # batch shapes are kept; a reload gives identical actions
    grid = pop.reshape(3, 100, 1)
    assert np.array_equal(AgentPolicy.load(out)(grid), ppo(grid))


def test_loading_refuses_bad_or_missing_files(trained, tmp_path):
    out, _ = trained
    with pytest.raises(FileNotFoundError, match=r"neither agent\.json nor policy\.json"):
        AgentPolicy.load(tmp_path)
    # the one format, and the first PPO format (the same metadata in policy.json)
    for name, fmt, what in (("agent", "pdgc-agent", "agent"), ("policy", "pdgc-ppo", "policy")):
        meta = json.loads((out / "agent.json").read_text())
        meta["format"] = f"{fmt}-1"
        bad = tmp_path / f"bad-{name}"
        bad.mkdir()
        (bad / f"{name}.json").write_text(json.dumps(meta))
        (bad / f"{name}.pt").write_bytes(b"not torch")
        with pytest.raises(ValueError, match="checksum"):
            AgentPolicy.load(bad)
        (bad / f"{name}.json").write_text("{not json")
        with pytest.raises(ValueError, match="JSON"):
            AgentPolicy.load(bad)
        (bad / f"{name}.json").write_text(json.dumps({"format": "something-else"}))
        with pytest.raises(ValueError, match=f"not a {fmt}"):
            AgentPolicy.load(bad)
        meta["weights_sha256"] = hashlib.sha256(b"not torch").hexdigest()
        (bad / f"{name}.json").write_text(json.dumps(meta))
        with pytest.raises(ValueError, match=f"cannot read {what} weights"):
            AgentPolicy.load(bad)


def test_train_refuses_to_overwrite_and_bad_arguments(trained, tmp_path):
    out, _ = trained
    with pytest.raises(ValueError, match="already holds"):
        train("model1", TrainSettings(1000, 0, SMALL), out)
    with pytest.raises(ValueError, match="nothing to resume"):
        train("model1", TrainSettings(1000, 0, SMALL), tmp_path / "new", resume=True)
    with pytest.raises(ValueError, match="steps"):
        train("model1", TrainSettings(0, 0, SMALL), tmp_path / "x")
    with pytest.raises(ValueError, match="preset"):
        train("model1", TrainSettings(1000, 0, "fancy"), tmp_path / "y")


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"model": "model3"}, "model model1, not model3"),
        ({"model": make_model("model1", beta=0.2)}, "model model1, not model1 beta=0.2"),
        ({"model": make_model("model1", noise="additive")}, "model model1, not model1 noise"),
        ({"seed": 7}, "seed 0, not 7"),
        ({"preset": "paper"}, 'preset "default", not "paper"'),
        (
            {"preset": get_preset("default", n_envs=8, n_steps=64, batch_size=256, n_epochs=4)},
            "preset hyperparameters n_envs differ",
        ),
        ({"truncate": True}, "truncation false, not true"),
        ({"eval_episodes": 500}, "held-out episodes 50, not 500"),
    ],
)
def test_resume_refuses_another_run(trained, change, needle):
    out, _ = trained
    args = {"model": "model1", "seed": 0, "preset": SMALL, "truncate": False, "eval_episodes": 50, **change}
    before = (out / "agent.json").read_text()
    with pytest.raises(ValueError, match="other settings") as err:
        settings = TrainSettings(50_000, args["seed"], args["preset"], truncate=args["truncate"],
                                 eval_episodes=args["eval_episodes"])  # fmt: skip
        train(args["model"], settings, out, resume=True)
    assert needle in str(err.value)
    assert (out / "agent.json").read_text() == before  # nothing was written


class StopAfter(BaseCallback):
    def __init__(self, steps):
        super().__init__()
        self.steps = steps

    def _on_step(self):
        if self.num_timesteps >= self.steps:
            raise KeyboardInterrupt
        return True


def test_resume_after_interruption_reaches_target(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(
            "model3",
            TrainSettings(8192, 1, SMALL, eval_every=2048, eval_episodes=20),
            out,
            callback=StopAfter(5000),
        )
    before = (out / "progress.csv").read_text().splitlines()
    assert len(before) >= 3  # header and at least two evaluations written before the stop
    result = train(
        "model3", TrainSettings(8192, 1, SMALL, eval_every=2048, eval_episodes=20), out, resume=True
    )
    assert result.steps >= 8192
    steps = list(result.curve["steps"])
    assert steps == sorted(set(steps)) and steps[-1] >= 8192
    after = (out / "progress.csv").read_text().splitlines()
    assert after[: len(before)] == before  # the curve continues where it stopped
    assert json.loads((out / "agent.json").read_text())["total_steps"] == result.steps
    # resuming with other hyperparameters would mix two trainings: refused
    with pytest.raises(ValueError, match="other settings"):
        train(
            "model3", TrainSettings(16384, 1, get_preset("default", n_envs=16, n_steps=64)), out, resume=True
        )
    with pytest.raises(ValueError, match="other settings"):
        train("model3", TrainSettings(16384, 1, SMALL, truncate=True), out, resume=True)


# the resume tests: 128 steps a rollout and a checkpoint each, 1024 in all; kills land mid-rollout. The
# learning rate falls with the steps done, so a resume must also continue its schedule.
TINY = get_preset("default", n_envs=4, n_steps=32, batch_size=64, n_epochs=2, lr_schedule="linear")
RESUME_RUN = {"eval_every": 128, "eval_episodes": 5}
COMMAND = "pdgc train (test)"  # the same recorded command in every folder
RUN_FILES = ("agent.pt", "agent.json", "progress.csv")


@pytest.fixture
def no_wall_clock(monkeypatch):
    """Freeze the one measured column of progress.csv (wall_s), so that files compare as bytes."""
    monkeypatch.setattr(sys.modules["pdgc_core.rl.train"], "_clock", lambda: 0.0)


def _newest_checkpoint_steps(out):
    names = [p.name.removeprefix("ckpt_") for p in (out / "checkpoints").glob("ckpt_*")]
    return max(map(int, names), default=0)


@pytest.mark.parametrize("truncate", [False, True])  # long episodes redraw noise; cut ones end
def test_resumed_run_equals_the_uninterrupted_one_byte_for_byte(tmp_path, no_wall_clock, truncate):
    full = tmp_path / "full"
    train("model3", TrainSettings(1024, 2, TINY, truncate=truncate, **RESUME_RUN), full, command=COMMAND)
    if truncate:  # episodes ended, so the curve holds SB3's episode statistics too
        assert "nan" not in (full / "progress.csv").read_text().splitlines()[-1]
    for kill in (300, 900):  # truncated episodes end at 800: the second resumes their statistics
        out = tmp_path / f"killed_at_{kill}"
        with pytest.raises(KeyboardInterrupt):
            train(
                "model3",
                TrainSettings(1024, 2, TINY, truncate=truncate, **RESUME_RUN),
                out,
                callback=StopAfter(kill),
                command=COMMAND,
            )
        assert _newest_checkpoint_steps(out) < kill  # resumed from a checkpoint before the stop
        train(
            "model3",
            TrainSettings(1024, 2, TINY, truncate=truncate, **RESUME_RUN),
            out,
            resume=True,
            command=COMMAND,
        )
        for name in RUN_FILES:
            assert (out / name).read_bytes() == (full / name).read_bytes(), f"{name} after a stop at {kill}"


def test_checkpoint_episodes_refused_by_name_and_older_checkpoints_resume(tmp_path):
    from pdgc_core.core.artifacts import MANIFEST, write_folder
    from pdgc_core.rl.checkpoints import EPISODES_FILE, checkpoints

    out = tmp_path / "run"
    train("model1", TrainSettings(256, 0, TINY, eval_every=128, eval_episodes=5), out)
    ckpt = checkpoints(out)[-1]
    files = {p.name: p.read_bytes() for p in ckpt.iterdir() if p.name != MANIFEST}
    state = json.loads(files["state.json"])
    assert len(state["episodes"]["rngs"]) == TINY.n_envs and EPISODES_FILE in files
    for name, content, message in [
        (EPISODES_FILE, torch_bytes({"pop": torch.zeros(2)}), "does not hold the episodes in flight.*delete"),
        ("state.json", json.dumps({**state, "episodes": {**state["episodes"], "ep_info": [{"r": 1.0}]}}),
         r"\(episodes: ep_info\): field 'l' is missing.*delete"),
        (EPISODES_FILE, torch_bytes({**torch.load(ckpt / EPISODES_FILE), "pop": torch.zeros(3, 1)}),
         r"does not fit this run: saved pop is float32\[3, 1\]"),
    ]:  # fmt: skip
        write_folder(ckpt, {**files, name: content})
        with pytest.raises(ValueError, match=message) as err:
            train("model1", TrainSettings(512, 0, TINY, eval_every=128, eval_episodes=5), out, resume=True)
        assert str(ckpt) in str(err.value)  # the damaged checkpoint is named
    # a checkpoint from before the episodes were saved resumes with fresh episodes
    old_state = {k: v for k, v in state.items() if k != "episodes"}
    old = {k: v for k, v in files.items() if k != EPISODES_FILE} | {"state.json": json.dumps(old_state)}
    write_folder(ckpt, old)
    assert (
        train("model1", TrainSettings(512, 0, TINY, eval_every=128, eval_episodes=5), out, resume=True).steps
        == 512
    )


def torch_bytes(obj):
    import io

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


CHILD = """
import sys, time
from stable_baselines3.common.callbacks import BaseCallback
import pdgc_core.rl.train
from pdgc_core.rl import TrainSettings, get_preset, train

class Slow(BaseCallback):  # a slow machine: the parent's kill lands mid-rollout
    def _on_step(self):
        time.sleep(0.01)
        return True

sys.modules["pdgc_core.rl.train"]._clock = lambda: 0.0
preset = get_preset("default", **{tiny})
train("model3", TrainSettings(1024, 2, preset, **{run}), sys.argv[1], callback=Slow(), command={command!r})
"""


def test_resume_after_kill_9_equals_the_uninterrupted_run(tmp_path, no_wall_clock):
    from killed_runs import kill_9_after

    full = tmp_path / "full"
    train("model3", TrainSettings(1024, 2, TINY, **RESUME_RUN), full, command=COMMAND)
    tiny = {k: getattr(TINY, k) for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "lr_schedule")}
    out = tmp_path / "killed"
    # killed somewhere in the next rollout, or in the next checkpoint's writing
    kill_9_after(CHILD.format(tiny=tiny, run=RESUME_RUN, command=COMMAND), out, 512, 0.2)
    assert _newest_checkpoint_steps(out) < 1024
    train("model3", TrainSettings(1024, 2, TINY, **RESUME_RUN), out, resume=True, command=COMMAND)
    for name in RUN_FILES:
        assert (out / name).read_bytes() == (full / name).read_bytes(), name


def test_paper_preset_mirrors_the_study():
    p = get_preset("paper")
    assert p.rollout_size == 4000 and p.batch_size == 128 and p.n_epochs == 30
    assert (p.learning_rate, p.gamma, p.gae_lambda, p.clip_range) == (5e-5, 0.99, 1.0, 0.3)
    kw = p.ppo_kwargs()
    assert kw["policy_kwargs"]["net_arch"] == {"pi": [64, 64], "vf": [64, 64]}
    with pytest.raises(ValueError, match="unknown preset field"):
        get_preset("default", nonsense=1)


def test_linear_learning_rate_schedule():
    import pickle

    from pdgc_core.rl.presets import complete_hyperparameters

    assert get_preset("default").ppo_kwargs()["learning_rate"] == 1e-3
    schedule = get_preset("default", lr_schedule="linear").ppo_kwargs()["learning_rate"]
    # SB3 passes the fraction of training left: full rate at the start, zero at the end
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.25) == pytest.approx(2.5e-4)
    assert schedule(0.0) == 0.0
    assert pickle.loads(pickle.dumps(schedule))(0.5) == pytest.approx(5e-4)  # checkpoints pickle it
    with pytest.raises(ValueError, match="lr_schedule"):
        get_preset("default", lr_schedule="cosine")
    # an agent saved before the field existed still matches the preset it was trained with
    old = get_preset("default").to_dict()
    del old["lr_schedule"]
    assert complete_hyperparameters(old) == json.loads(json.dumps(get_preset("default").to_dict()))
    assert complete_hyperparameters(old) != json.loads(
        json.dumps(get_preset("default", lr_schedule="linear").to_dict())
    )


def test_profile_preset_overrides_mark_older_agents_stale(tmp_path):
    from pdgc_core.study.agents import preset_is_current, profile_preset
    from pdgc_core.study.profiles import get_profile

    prof = get_profile("paper-retrain")
    assert profile_preset(prof, "model2").lr_schedule == "linear"
    assert profile_preset(prof, "model3") == get_preset(prof.rl_preset)
    recorded = get_preset("default").to_dict()
    del recorded["lr_schedule"]  # saved before the field existed
    (tmp_path / "policy.json").write_text(json.dumps({"hyperparameters": recorded}))
    assert preset_is_current(tmp_path, profile_preset(prof, "model3"))
    assert not preset_is_current(tmp_path, profile_preset(prof, "model2"))
    assert preset_is_current(tmp_path / "none", profile_preset(prof, "model2"))  # nothing saved yet
