"""pdgc tune-agent: the objective is the held-out stream, pruning reaches the
study through ask-and-tell, and a study killed with kill -9 resumes to the same best trial."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
pytest.importorskip("sb3_contrib")

from optuna.trial import TrialState  # noqa: E402

from pdgc_core.core.batch import episode_seeds  # noqa: E402
from pdgc_core.core.models import make_model  # noqa: E402
from pdgc_core.core.simulate import rollout  # noqa: E402
from pdgc_core.core.streams import Stream  # noqa: E402
from pdgc_core.rl.algos.agent import load_agent  # noqa: E402
from pdgc_core.rl.algos.tune import TuneSettings, _tell, _thresholds, run_trial, tune_agent  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# three trials of tiny PPO: two random ones, then one from TPE
FIX = {"n_envs": 8, "n_steps": 16, "net_arch": [8]}
SETTINGS = TuneSettings(
    "model3", 256, "ppo", eval_every=128, eval_episodes=3, n_startup_trials=2, n_warmup_evals=1, fixed=FIX
)
TRIALS = 3


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tune")
    result = tune_agent(SETTINGS, TRIALS, folder / "study.db")
    return folder, result


def _trials(storage: Path) -> list[tuple[int, str, float | None, dict]]:
    study = optuna.load_study(study_name="model3-ppo", storage=f"sqlite:///{storage}")
    return [(t.number, t.state.name, t.value, t.params) for t in study.trials]


def test_the_objective_is_the_kept_agents_held_out_mean_never_the_evaluation_stream(uninterrupted):
    _, result = uninterrupted
    assert result["complete"] + result["pruned"] == TRIALS and not result["failures"]
    spec = make_model("model3")
    agent = load_agent(result["best_agent"])
    assert agent.metadata["eval_stream"] == Stream.HELD_OUT
    import torch

    torch.set_num_threads(1)
    held_out = rollout(spec, agent, episode_seeds(SETTINGS.seed, 3, stream=Stream.HELD_OUT)).reward.mean()
    evaluation = rollout(spec, agent, episode_seeds(SETTINGS.seed, 3, stream=Stream.EVALUATION)).reward.mean()
    assert result["best_value"] == pytest.approx(held_out, abs=1e-9)
    assert abs(held_out - evaluation) > 1e-3  # the streams differ, so the test can tell them apart


def test_a_study_killed_with_kill_9_resumes_to_the_same_trials_and_best_trial(uninterrupted, tmp_path):
    _, result = uninterrupted
    storage = tmp_path / "study.db"
    argv = [
        sys.executable, "-m", "pdgc_core", "tune-agent", "model3", "--algo", "ppo", "--trials", str(TRIALS),
        "--steps", "256", "--storage", str(storage), "--eval-every", "128", "--eval-episodes", "3",
        "--startup-trials", "2", "--warmup-evals", "1", "--quiet",
        "--fix", "n_envs=8", "--fix", "n_steps=16", "--fix", "net_arch=8,",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first_row = tmp_path / "study_trials" / "rows" / "trial0000.json"
    deadline = time.monotonic() + 300
    while not first_row.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
    # the driver, mid-study: trial 0 is still RUNNING, trial 1 not asked (a sampler that were
    # not seeded anew for each trial would now suggest other parameters for it)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    states = [s for _, s, _, _ in _trials(storage)]
    assert "RUNNING" in states and len(states) < TRIALS + 1
    resumed = tune_agent(SETTINGS, TRIALS, storage)
    assert _trials(storage) == _trials(Path(result["best_agent"]).parents[2] / "study.db")
    for key in ("best_trial", "best_value", "best_params", "complete"):
        assert resumed[key] == result[key], key


def _study(values_of_done: list[list[float]]):
    study = optuna.create_study(
        direction="maximize", pruner=optuna.pruners.MedianPruner(n_startup_trials=1, n_warmup_steps=1)
    )
    for values in values_of_done:
        trial = study.ask()
        for k, v in enumerate(values):
            trial.report(v, k)
        study.tell(trial, max(values))
    return study


def test_the_driver_replays_a_tasks_scores_so_that_the_median_pruner_decides():
    study = _study([[1.0, 2.0, 3.0], [1.0, 4.0, 5.0]])
    assert _thresholds(study, SETTINGS) == [None, 3.0, 4.0, None]  # warm-up: score 0 is free
    low, high = study.ask(), study.ask()
    frozen = {t.number: t for t in study.get_trials(states=(TrialState.RUNNING,))}
    row = {"values": [9.0, 1.0], "objective": 9.0, "stopped_early": False}
    row.update(cpu_s=1.0, wall_s=1.0, steps=256, agent="x")
    _tell(study, frozen[high.number], row, None)  # best so far 9 >= every median: complete
    _tell(study, frozen[low.number], {**row, "values": [0.5, 1.0], "objective": 1.0}, None)
    states = {t.number: (t.state, t.value) for t in study.trials}
    assert states[high.number] == (TrialState.COMPLETE, 9.0)
    assert states[low.number][0] == TrialState.PRUNED
    assert study.trials[low.number].intermediate_values == {0: 0.5, 1: 1.0}


def test_a_trial_stops_itself_below_the_launch_time_median(tmp_path):
    import torch

    torch.set_num_threads(1)
    row = run_trial("model3", "ppo", FIX, 512, 0, 128, 2, [None, 1e9], str(tmp_path / "t"))
    assert row["stopped_early"] and len(row["values"]) == 2  # stopped at the second score
    assert row["steps"] < 512 and row["objective"] == max(row["values"])


def test_a_trial_asked_but_not_yet_described_when_the_driver_stopped_gets_its_settings():
    from pdgc_core.rl.algos.tune import _complete_ask

    study = _study([[1.0, 2.0], [1.0, 4.0]])
    trial = study.ask()
    trial.suggest_categorical("n_minibatches", [1, 2, 4, 8])  # the driver stopped here
    frozen = study.trials[trial.number]
    described = _complete_ask(study, SETTINGS, frozen)
    overrides = described.user_attrs["overrides"]
    assert overrides["batch_size"] == 128 // frozen.params["n_minibatches"]
    assert overrides["n_envs"] == 8 and described.user_attrs["thresholds"][1] == 3.0


def test_a_tuned_time_aware_study_trains_time_aware_truncated_trials(tmp_path):
    import torch

    torch.set_num_threads(1)
    settings = TuneSettings(
        "model1", 128, "ppo", eval_every=128, eval_episodes=2, n_startup_trials=1, truncate=True,
        time_feature="left", fixed=FIX,
    )  # fmt: skip
    result = tune_agent(settings, 1, tmp_path / "study.db")
    agent = load_agent(result["best_agent"])
    assert agent.metadata["truncate"] is True and agent.metadata["time_feature"] == "left"
    assert agent.time_aware


def test_a_study_recorded_before_a_setting_existed_resumes_with_its_default_and_refuses_another(tmp_path):
    storage = tmp_path / "study.db"
    tune_agent(SETTINGS, 1, storage)
    study = optuna.load_study(study_name="model3-ppo", storage=f"sqlite:///{storage}")
    old = {k: v for k, v in study.user_attrs["settings"].items() if k not in ("truncate", "time_feature")}
    study.set_user_attr("settings", old)  # as a study of the settings without them recorded it
    again = tune_agent(SETTINGS, 2, storage)  # resumes (nothing differs) and runs one trial more
    assert again["complete"] + again["pruned"] == 2 and not again["failures"]
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"other settings \(truncate differ\)"):
        tune_agent(replace(SETTINGS, truncate=True), 1, storage)
