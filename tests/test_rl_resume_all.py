"""The one training loop resumes every algorithm: a run killed with ``kill -9`` (SAC, with its
replay buffer) or stopped mid-way (TD3, TQC, RecurrentPPO) and resumed ends with the same
kept agent and learning curve, byte for byte, as the uninterrupted run."""

from __future__ import annotations

import sys

import pytest
from killed_runs import kill_9_after, newest_checkpoint_steps

pytest.importorskip("sb3_contrib")
from stable_baselines3.common.callbacks import BaseCallback

from pdgc_core.rl.algos.registry import algorithm_preset
from pdgc_core.rl.algos.settings import TrainSettings
from pdgc_core.rl.train import train

OFF = {"n_envs": 4, "learning_starts": 16, "batch_size": 16, "net_arch": (8,), "buffer_size": 600}
TINY = {
    "sac": OFF,
    "td3": OFF,
    "tqc": {**OFF, "n_quantiles": 5, "top_quantiles_to_drop": 1},
    "recurrent-ppo": {"n_envs": 4, "n_steps": 16, "batch_size": 32, "net_arch": (8,), "lstm_hidden_size": 4},
}
RUN = {"eval_every": 64, "eval_episodes": 3}
COMMAND = "pdgc train (test)"  # the same recorded command in every folder
FILES = ("agent.pt", "agent.json", "progress.csv")
STEPS = 512  # more than the replay buffer holds: the resumed buffer has wrapped round


@pytest.fixture
def no_wall_clock(monkeypatch):
    monkeypatch.setattr(sys.modules["pdgc_core.rl.train"], "_clock", lambda: 0.0)


class StopAfter(BaseCallback):
    """Stands for an interruption: raises after ``n`` environment steps."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.n:
            raise KeyboardInterrupt
        return True


@pytest.mark.parametrize("algo", ["td3", "tqc", "recurrent-ppo"])
def test_a_stopped_run_of_each_algorithm_resumes_to_the_uninterrupted_one(algo, tmp_path, no_wall_clock):
    preset = algorithm_preset(algo, "default", **TINY[algo])
    full, out = tmp_path / "full", tmp_path / "stopped"
    train("model3", TrainSettings(STEPS, 1, preset, algo=algo, **RUN), full, command=COMMAND)
    with pytest.raises(KeyboardInterrupt):
        train(
            "model3",
            TrainSettings(STEPS, 1, preset, algo=algo, **RUN),
            out,
            callback=StopAfter(300),
            command=COMMAND,
        )
    assert 0 < newest_checkpoint_steps(out) < 300
    train("model3", TrainSettings(STEPS, 1, preset, algo=algo, **RUN), out, resume=True, command=COMMAND)
    for name in FILES:
        assert (out / name).read_bytes() == (full / name).read_bytes(), name


CHILD = """
import sys, time
from stable_baselines3.common.callbacks import BaseCallback
from pdgc_core.rl.algos.registry import algorithm_preset
from pdgc_core.rl.algos.settings import TrainSettings
from pdgc_core.rl.train import train

class Slow(BaseCallback):  # a slow machine: the parent's kill lands between checkpoints
    def _on_step(self):
        time.sleep(0.01)
        return True

sys.modules["pdgc_core.rl.train"]._clock = lambda: 0.0
preset = algorithm_preset("sac", "default", **{tiny})
settings = TrainSettings({steps}, 1, preset, algo="sac", **{run})
train("model3", settings, sys.argv[1], callback=Slow(), command={command!r})
"""


def test_sac_killed_with_kill_9_resumes_with_its_replay_buffer_to_the_uninterrupted_run(
    tmp_path, no_wall_clock
):
    preset = algorithm_preset("sac", "default", **TINY["sac"])
    full = tmp_path / "full"
    train("model3", TrainSettings(STEPS, 1, preset, algo="sac", **RUN), full, command=COMMAND)
    out = tmp_path / "killed"
    kill_9_after(CHILD.format(tiny=TINY["sac"], steps=STEPS, run=RUN, command=COMMAND), out, 256, 0.1)
    assert newest_checkpoint_steps(out) < STEPS
    train("model3", TrainSettings(STEPS, 1, preset, algo="sac", **RUN), out, resume=True, command=COMMAND)
    for name in FILES:
        assert (out / name).read_bytes() == (full / name).read_bytes(), name
