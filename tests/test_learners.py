"""The learners study: a row's scores are its episodes', the end game is scored on the same
episodes, the across-seed table averages the seeds, and a finished study resumes to nothing."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.cli import main
from pdgc_core.publish.sweeps.learners import learners_table, summarise_learners_folder
from pdgc_core.study.sweeps.learners import LearnerSettings, learner_scores, learners_sweep, load_learners
from pdgc_core.utils.runner import Runner

TINY = LearnerSettings(
    cap=8192, eval_episodes=40, train_eval_episodes=10, end_game_episodes=40, end_game_grid=6
)
RUN = {"models": ["model1"], "variants": ["ppo-left"], "seeds": [0, 1], "settings": TINY}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("learners") / "rows"
    report = learners_sweep(out, runner=Runner("local", 1), **RUN)
    assert sorted(report.done) == ["model1_ppo-left_s0", "model1_ppo-left_s1"] and report.ok
    return out


def test_a_row_is_its_episodes_and_the_end_game_is_scored_on_the_same_ones(folder):
    table = load_learners(folder).table
    for _, row in table.iterrows():
        assert len(row["episode_rewards"]) == TINY.eval_episodes
        assert np.isclose(row["mean_reward"], np.mean(row["episode_rewards"]), rtol=0, atol=1e-12)
        assert row["steps"] <= TINY.cap and row["converged"] is False  # 8192 steps: the cap
        if all(e is None for e in row["end_game_escapement"]):  # no level beat the agent alone
            assert row["end_game_episode_rewards"] == row["episode_rewards"]
        else:
            assert row["end_game_mean_reward"] >= min(row["end_game_episode_rewards"])


def test_each_agent_is_kept_and_a_row_without_its_agent_is_redone(folder, tmp_path):
    import shutil

    from pdgc_core.rl.algos.agent import load_agent

    row = load_learners(folder).table.iloc[0]
    kept = folder / "agents" / "model1_ppo-left_s0"
    agent = load_agent(kept)
    assert agent.label == row["label"] == "PPO (time-aware, left)"
    assert "--variants ppo-left" in agent.metadata["command"]
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    shutil.rmtree(copy / "agents" / "model1_ppo-left_s1")
    report = learners_sweep(copy, runner=Runner("local", 1), **RUN)
    assert report.skipped == ["model1_ppo-left_s0"] and list(report.redone) == ["model1_ppo-left_s1"]
    assert "not in" in report.redone["model1_ppo-left_s1"]
    again = load_learners(copy).table.set_index("seed")
    first = load_learners(folder).table.set_index("seed")
    assert again.loc[1, "episode_rewards"] == first.loc[1, "episode_rewards"]  # made again as it was


def test_the_across_seed_table_averages_the_seeds(folder):
    table = load_learners(folder).table
    summary, better = learners_table(table, {"model1": 2.0})
    alone = summary[~summary["end_game"]].iloc[0]
    runs = learner_scores(table)[("model1", "ppo-left")]
    assert alone["seeds"] == 2 and np.isclose(alone["mean"], runs.mean(axis=1).mean(), rtol=0, atol=1e-12)
    assert np.isclose(alone["fraction_of_optimum"], alone["mean"] / 2.0)
    assert alone["converged"] == 0.0
    assert list(better["over"]) == ["ppo-left"]  # the end game against the agent alone


def test_a_finished_study_resumes_to_nothing_and_its_summary_is_written(folder, tmp_path):
    again = learners_sweep(folder, runner=Runner("local", 1), **RUN)
    assert sorted(again.skipped) == ["model1_ppo-left_s0", "model1_ppo-left_s1"] and not again.done
    summary, left_out = summarise_learners_folder(folder, tmp_path / "summary")
    assert left_out == {} and len(summary) == 2
    assert (tmp_path / "summary" / "fig_learners.png").stat().st_size > 0


def test_bad_input_is_one_line(tmp_path, capsys):
    cheap = ["--cap", "8192", "--episodes", "2", "--variants", "ppo", "--quiet"]  # if it ran
    assert main(["learners", "--out", str(tmp_path / "x"), "--models", "model1", "1", *cheap]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and "--models repeat 'model1' and '1' (both model1)" in err[0]
        and not (tmp_path / "x").exists()
    )
