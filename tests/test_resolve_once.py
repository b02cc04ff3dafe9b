"""Model names are resolved once, at the door: a public function that accepts a name or a
ModelSpec looks the name up once and hands the ModelSpec inward; the engine takes a
ModelSpec only. The lookups are counted where names are resolved (models._resolve_key)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from pdgc_core.core import models
from pdgc_core.core.batch import FisheryBatch
from pdgc_core.core.models import make_model, spec_from_dict
from pdgc_core.core.simulate import rollout, simulate
from pdgc_core.strategies.evaluate import evaluate
from pdgc_core.strategies.policies import CEsc, CMort
from pdgc_core.strategies.tuning import tune


@pytest.fixture
def lookups(monkeypatch):
    """Every model name looked up while the test runs, in order."""
    seen: list[str] = []
    real = models._resolve_key

    def counting(name):
        seen.append(name)
        return real(name)

    monkeypatch.setattr(models, "_resolve_key", counting)
    return seen


def test_a_resolved_model_is_not_looked_up_again(lookups):
    spec = make_model("Model 3")
    assert lookups == ["Model 3"]
    assert make_model(spec) is spec
    changed = make_model(spec, beta=0.28, max_steps=50)
    again = spec_from_dict(changed.to_dict())
    assert lookups == ["Model 3", "model3"]  # spec_from_dict reads a name: a door
    assert changed == again == make_model("model3", beta=0.28, max_steps=50)
    assert changed.params["beta"] == 0.28 and changed.max_steps == 50
    assert changed.describes(json.loads(json.dumps(changed.to_dict())))
    assert not changed.describes(spec.to_dict())


def test_classical_doors_look_the_name_up_once(lookups):
    result = tune("model1", "cesc", grid=3, episodes=4, n_jobs=1)
    assert lookups == ["model1"]
    policy = result.policy()
    simulate("model1", policy, 3)
    evaluate("model1", {"CEsc": policy, "CMort": CMort([0.1])}, 4, n_boot=10)
    assert lookups == ["model1"] * 3


def test_the_engine_takes_a_model_spec_only():
    with pytest.raises(TypeError, match="ModelSpec"):
        FisheryBatch("model1", 2)
    with pytest.raises(TypeError, match="ModelSpec"):
        rollout("model1", CEsc([0.5]), [0, 1])


def test_the_sweep_resolves_once_and_each_task_once(lookups, monkeypatch, tmp_path):
    from pdgc_core.study.sweeps import stability
    from pdgc_core.utils.runner import RunReport

    sent = []

    def fake_run_tasks(tasks, out, **_):  # the rows a finished sweep leaves
        for t in tasks:
            sent.append(t)
            row = {"sigma_param": t.kwargs["sigma_param"], "set": t.kwargs["set"]}
            (out / f"{t.key}.json").write_text(json.dumps(row))
        return RunReport(done=[t.key for t in tasks])

    from pdgc_core.study.sweeps.base import Sweep
    from pdgc_core.utils import runner

    monkeypatch.setattr(runner, "run_tasks", fake_run_tasks)
    monkeypatch.setattr(Sweep, "row_problem", lambda *_: None)  # the fake rows count
    table = stability.stability_analysis("Model 4", (0.1, 0.2), 2, out_dir=tmp_path / "a", train_steps=10)
    assert lookups == ["Model 4"] and len(table) == 4
    spec = make_model("model4")
    lookups.clear()
    stability.stability_sweep(tmp_path / "b", spec, (0.1,), 1, train_steps=10)
    assert lookups == []  # a ModelSpec at the door: nothing looked up
    assert {t.kwargs["model"] for t in sent} == {"model4"}  # tasks carry the key (JSON)
    with pytest.raises(ValueError, match="base Models"):
        stability.stability_tasks(make_model("model4", "KFLUC"), (0.1,), 1)


def test_a_stability_task_looks_its_model_up_once(lookups):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.study.sweeps.stability import run_set

    tiny = {"train_steps": 2048, "eval_episodes": 4, "tune_grid": 3, "tune_episodes": 2}
    row = run_set(model="model1", sigma_param=0.1, set=0, gp_axis=5, gp_window=1, **tiny)
    assert lookups == ["model1"]
    assert np.isfinite(row["CEsc"]) and np.isfinite(row["PPO+GP"])


def test_rl_training_path_looks_the_name_up_once(lookups, tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl import AgentPolicy, GPPolicy
    from pdgc_core.study.agents import rl_policies
    from pdgc_core.study.profiles import get_profile

    prof = dataclasses.replace(
        get_profile("smoke"), name="tiny", train=True, train_steps={"model1": 1024}, gp_episodes=4
    )
    learned, scatter = rl_policies("model1", prof, 0, tmp_path)  # trains, then fits the GP
    assert lookups == ["model1"] and scatter is not None
    again, _ = rl_policies("model1", prof, 0, tmp_path)  # loads both from the folder
    assert lookups == ["model1"] * 2
    pop = np.array([[0.3], [0.6]])
    for label in ("PPO", "PPO+GP"):
        assert np.array_equal(learned[label](pop), again[label](pop))
    folder = tmp_path / "seed0" / "model1"
    with pytest.raises(ValueError, match="not for Model 1"):  # the file describes another model
        AgentPolicy.load(folder / "ppo", make_model("model1", beta=0.3))
    with pytest.raises(ValueError, match="not for Model 2"):
        GPPolicy.load(folder / "gp", make_model("model2"))


def test_a_gp_of_an_older_agent_or_other_grids_is_fitted_again(tmp_path):
    """Training an agent on to a larger budget drops its GP; a GP on other grids is refitted."""
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl import fit_gp
    from pdgc_core.rl.gp import SINGLE_POINTS
    from pdgc_core.study.agents import rl_policies
    from pdgc_core.study.profiles import get_profile

    small = dataclasses.replace(
        get_profile("smoke"), name="tiny", train=True, train_steps={"model1": 1024}, gp_episodes=4
    )
    learned, _ = rl_policies("model1", small, 0, tmp_path)
    gp_dir = tmp_path / "seed0" / "model1" / "gp"
    coarse, _ = fit_gp("model1", learned["PPO"], seed=0, n_episodes=4, n_single=41)
    coarse.save(gp_dir)
    again, scatter = rl_policies("model1", small, 0, tmp_path)
    assert scatter is not None and len(again["PPO+GP"].inputs) == SINGLE_POINTS
    steps = learned["PPO"].metadata["total_steps"] + 1  # one rollout more (steps round up to rollouts)
    longer = dataclasses.replace(small, train_steps={"model1": steps})
    trained_on, scatter = rl_policies("model1", longer, 0, tmp_path)
    assert scatter is not None  # fitted again, to the agent trained on
    assert trained_on["PPO"].metadata["total_steps"] >= steps
