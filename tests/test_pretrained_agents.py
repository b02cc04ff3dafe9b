"""The tuned variant of the learners study and the shipped agents: a tuned row is trained with
the tuned settings and redone when they change; a shipped agent acts as the study's agent,
its end game as the row's, and the default seed is the median one."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.core.batch import episode_seeds
from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import rollout
from pdgc_core.rl.algos import tuned
from pdgc_core.rl.algos.agent import load_agent
from pdgc_core.rl.pretrained import median_seed
from pdgc_core.strategies.endgame import end_game
from pdgc_core.strategies.policies import parse_policy
from pdgc_core.study import shipped_agents as pretrained_agents
from pdgc_core.study.sweeps.learners import LearnerSettings, learner_tasks, learners_sweep, load_learners
from pdgc_core.utils.runner import Runner

TINY = LearnerSettings(
    cap=4096, eval_episodes=20, train_eval_episodes=5, end_game_episodes=20, end_game_grid=6
)
BEST = tuned.Tuned(
    "model1", "ppo", {"n_envs": 8, "n_steps": 16, "net_arch": [8]}, {"truncate": True, "time_feature": "left"}
)
SHIPPED_TUNED = dict(tuned.TUNED)  # as committed (the fixture below patches the module's)
RUN = {"models": ["model1"], "variants": ["ppo-tuned"], "seeds": [0, 1, 2], "settings": TINY}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setattr(tuned, "TUNED", {"model1": BEST})
    out = tmp_path_factory.mktemp("learners") / "rows"
    report = learners_sweep(out, runner=Runner("local", 1), **RUN)
    assert report.ok and len(report.done) == 3
    yield out
    mp.undo()


def test_a_tuned_variant_needs_the_models_tuned_settings(monkeypatch):
    monkeypatch.setattr(tuned, "TUNED", {})
    with pytest.raises(ValueError, match="no tuned settings for model1"):
        learner_tasks(["model1"], ["ppo-tuned"], [0])


def test_a_tuned_row_is_trained_with_the_tuned_settings_and_refused_once_they_change(study, monkeypatch):
    row = load_learners(study).table.iloc[0]
    assert row["overrides"] == BEST.overrides and row["flags"] == BEST.flags
    agent = load_agent(study / "agents" / "model1_ppo-tuned_s0")
    assert agent.metadata["hyperparameters"]["n_steps"] == 16 and agent.metadata["time_feature"] == "left"
    assert agent.metadata["truncate"] is True
    other = tuned.Tuned("model1", "ppo", {**BEST.overrides, "n_steps": 32}, BEST.flags)
    monkeypatch.setattr(tuned, "TUNED", {"model1": other})
    with pytest.raises(ValueError, match=r"s0.json .it was trained with other settings than the tuned ones"):
        load_learners(study)


def test_a_shipped_agent_acts_as_the_studys_agent_and_its_end_game_as_the_rows(study, tmp_path, monkeypatch):
    index = pretrained_agents.ship_agents(study, {"model1": "ppo-tuned"}, [0, 1, 2], tmp_path, n_episodes=30)
    from pdgc_core.rl import shipped

    monkeypatch.setattr(shipped, "PRETRAINED_DIR", tmp_path)
    seeds, spec = episode_seeds(5, 30), make_model("model1")
    table = load_learners(study).table.set_index("seed")
    for s in (0, 1, 2):
        kept = load_agent(study / "agents" / f"model1_ppo-tuned_s{s}")
        shipped = parse_policy(f"agent:pretrained@{s}", "model1")
        np.testing.assert_array_equal(rollout(spec, shipped, seeds).reward, rollout(spec, kept, seeds).reward)
        level = np.array([np.nan if v is None else v for v in table.loc[s, "end_game_escapement"]])
        rule = pretrained_agents.load_shipped_agent("model1", s, end_game=True)
        expected = rollout(spec, end_game(kept.spec, kept, level), seeds).reward
        np.testing.assert_array_equal(rollout(spec, rule, seeds).reward, expected)
    scores = {int(k): v for k, v in index["model1"]["scores"].items()}
    assert index["model1"]["default"] == median_seed(scores)
    assert pretrained_agents.shipped_agent_dir("model1").name == f"seed{median_seed(scores)}"
    assert index["model1"]["rows"]["1"]["steps"] == int(table.loc[1, "steps"])
    with pytest.raises(ValueError, match="no shipped agent seed 7"):
        parse_policy("agent:pretrained@7", "model1")


def test_shipping_a_row_the_study_lacks_is_one_line(study, tmp_path):
    with pytest.raises(ValueError, match="no row of model1 ppo-tuned seed 5"):
        pretrained_agents.ship_agents(study, {"model1": "ppo-tuned"}, [0, 5], tmp_path, n_episodes=5)


def test_the_tuned_record_of_a_study_is_its_best_complete_trial(tmp_path):
    from pdgc_core.rl.algos.tune import TuneSettings, tune_agent

    how = {"eval_every": 64, "eval_episodes": 2, "n_startup_trials": 2, "truncate": True}
    settings = TuneSettings("model1", 128, "ppo", **how, fixed=BEST.overrides)
    result = tune_agent(settings, 2, tmp_path / "s.db")
    record = tuned.tuned_from_study(tmp_path / "s.db")
    assert (record.trial, record.value) == (result["best_trial"], result["best_value"])
    assert record.overrides == result["best_overrides"] and record.flags == {"truncate": True}
    assert record.trials == 2 and record.steps == 128


def test_the_tuning_table_names_each_studys_best_trial_and_counts_its_trials(tmp_path):
    from pdgc_core.publish.sweeps.tuning import study_trials, tuning_table
    from pdgc_core.rl.algos.tune import TuneSettings, tune_agent

    settings = TuneSettings(
        "model1", 128, "ppo", eval_every=64, eval_episodes=2, n_startup_trials=2, fixed=BEST.overrides
    )
    result = tune_agent(settings, 3, tmp_path / "s.db")
    line = tuning_table({"model1": tmp_path / "s.db"}, {"model1": 2.0}).iloc[0]
    assert (line["best_trial"], line["best_held_out"]) == (result["best_trial"], result["best_value"])
    assert line["fraction_of_optimum"] == result["best_value"] / 2.0
    assert line["trials"] == 3 == line["complete"] + line["pruned"] and line["clock"] == "none"
    trials = study_trials(tmp_path / "s.db")
    assert line["cpu_h"] == pytest.approx(trials["cpu_s"].sum() / 3600, rel=1e-12)


def test_the_best_agents_table_averages_seeds_and_divides_by_the_dp_value():
    import pandas as pd

    from pdgc_core.publish.sweeps.learners import against_study

    rng = np.random.default_rng(0)
    rewards = rng.normal(50, 5, size=(3, 40))
    table = pd.DataFrame(
        {
            "model": "model4", "variant": "x", "seed": [2, 0, 1],
            "episode_rewards": [list(r) for r in rewards],
            "end_game_episode_rewards": [list(r + 1.0) for r in rewards],
        }
    )  # fmt: skip
    study = rng.normal(45, 5, size=(5, 40))
    dp, simulated = {"model4": 55.0}, {"model4": 56.0}
    lines, pairs = against_study(table, {"model4": "x"}, {"model4": study}, dp, simulated)
    got = lines.set_index("policy")
    assert got.loc["best agent", "mean"] == pytest.approx(rewards.mean(), rel=1e-12)
    assert got.loc["best agent + end game", "mean"] == pytest.approx(rewards.mean() + 1.0, rel=1e-12)
    assert got.loc["study PPO", "fraction_of_optimum"] == pytest.approx(study.mean() / 55.0, rel=1e-12)
    assert got.loc["study PPO", "fraction_of_simulated"] == pytest.approx(study.mean() / 56.0, rel=1e-12)
    assert got.loc["best agent", "seeds"] == 3 and got.loc["study PPO", "seeds"] == 5
    assert set(pairs["over"]) == {"study PPO"} and (pairs["probability"] > 0.5).all()


@pytest.mark.parametrize("model", sorted(SHIPPED_TUNED))
def test_the_tuned_settings_are_the_best_trial_of_the_committed_study(model):
    from pdgc_core.utils.paths import repo_root

    recorded = SHIPPED_TUNED[model]
    assert tuned.tuned_from_study(repo_root() / "figures" / "agents" / recorded.study) == recorded


def test_the_shipped_variant_is_chosen_on_held_out_episodes_with_its_end_game(study):
    from pdgc_core.rl.train import evaluate_held_out

    spec = make_model("model1")
    chosen, means = pretrained_agents.choose_variant(
        study, "model1", ["ppo-tuned", "ppo"], [0, 1], n_episodes=20
    )
    assert chosen == "ppo-tuned" and list(means) == ["ppo-tuned"]  # ppo has no rows: not a candidate
    table = load_learners(study).table.set_index("seed")
    by_hand = []
    for s in (0, 1):
        level = np.array([np.nan if v is None else v for v in table.loc[s, "end_game_escapement"]])
        agent = load_agent(study / "agents" / f"model1_ppo-tuned_s{s}")
        policy = end_game(spec, agent, level)
        by_hand.append(evaluate_held_out(spec, policy, pretrained_agents.CHOICE_SEED, 20)["eval_mean_reward"])
    assert means["ppo-tuned"] == pytest.approx(np.mean(by_hand), rel=1e-12)
    with pytest.raises(ValueError, match="no variant of Model 1 has a row for every seed"):
        pretrained_agents.choose_variant(study, "model1", ["ppo-tuned"], [0, 7], n_episodes=5)
