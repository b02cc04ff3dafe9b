"""The shipped seeds and the rule that picks the default one (the median, never the best)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from pdgc_core.rl import pretrained
from pdgc_core.rl.pretrained import (
    PRETRAINED_DIR,
    default_seed,
    load_pretrained,
    median_seed,
    pretrained_dir,
    pretrained_seeds,
    selection_scores,
)
from pdgc_core.strategies.policies import parse_policy

MODELS = ["model1", "model2", "model3", "model4"]


def test_median_seed_is_the_middle_score_not_the_best():
    assert median_seed({0: 1.0, 1: 5.0, 2: 3.0}) == 2
    assert median_seed({7: 2.0}) == 7
    assert median_seed({0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0}) == 1  # lower middle of an even count
    assert median_seed({4: 2.0, 1: 2.0, 9: 2.0}) == 4  # ties broken by seed: 1, 4, 9
    with pytest.raises(ValueError):
        median_seed({})


def test_median_seed_has_as_many_seeds_above_as_below():
    scores = [60.1, 65.3, 67.0, 68.2, 67.8]
    for order in itertools.permutations(range(5)):
        by_seed = {seed: scores[i] for seed, i in enumerate(order)}
        chosen = by_seed[median_seed(by_seed)]
        assert sum(v < chosen for v in scores) == 2 and sum(v > chosen for v in scores) == 2
        assert chosen != max(scores)


@pytest.mark.parametrize("model", MODELS)
def test_shipped_default_follows_the_rule(model):
    index = json.loads((PRETRAINED_DIR / model / "seeds.json").read_text())
    scores = {int(s): v for s, v in index["scores"].items()}
    assert default_seed(model) == median_seed(scores) == index["default"]
    assert pretrained_seeds(model) == sorted(scores)
    if len(scores) >= 3:
        assert scores[default_seed(model)] < max(scores.values())
    for seed in scores:
        for kind in ("ppo", "gp"):
            assert (
                pretrained_dir(model, kind, seed) / f"{'policy' if kind == 'ppo' else 'gp'}.json"
            ).is_file()
        assert load_pretrained(model, "ppo", seed).metadata["seed"] == seed


# The scores were computed on another CPU. The PPO networks act in float32 (torch's own
# kernels, not OpenBLAS), so an action can differ in its last bit there; over 200 steps and
# 1000 episodes the mean moved by 1.4e-7 relative (seed 3: 1.657841822 here, 1.657842050
# recorded; the others 1e-9 to 3e-8; the same with OPENBLAS_CORETYPE=Haswell/Sandybridge/
# Prescott, 1 or 2 threads, and ATEN_CPU_CAPABILITY=default). 1e-5 leaves a factor of 70 and
# is still 100 times finer than the closest two seeds (1e-3 apart), so the median pick holds.
SHIPPED_SCORE_RTOL = 1e-5


def test_recorded_selection_scores_are_reproduced():
    """The scores in seeds.json are those of the shipped agents on the held-out episodes."""
    model = "model1"
    index = json.loads((PRETRAINED_DIR / model / "seeds.json").read_text())
    policies = {s: load_pretrained(model, "ppo", s) for s in pretrained_seeds(model)}
    again = selection_scores(model, policies, index["selection_episodes"])
    np.testing.assert_allclose(
        [again[s] for s in policies], [index["scores"][str(s)] for s in policies], rtol=SHIPPED_SCORE_RTOL
    )
    assert median_seed(again) == index["default"]  # what the scores are for: the same pick here


def test_spec_picks_a_seed():
    seeds = pretrained_seeds("model3")
    last = seeds[-1]
    assert parse_policy(f"ppo:pretrained@{last}", "model3").metadata["seed"] == last
    assert parse_policy("ppo:pretrained", "model3").metadata["seed"] == default_seed("model3")
    with pytest.raises(ValueError, match="no pretrained seed 99"):
        parse_policy("gp:pretrained@99", "model3")
    with pytest.raises(ValueError, match="non-negative integer"):
        parse_policy("ppo:pretrained@x", "model3")


def test_ship_pretrained_writes_the_index(tmp_path):
    """Ship two seeds of Model 1 from a runs folder (copies of the shipped agents)."""
    import shutil

    runs = tmp_path / "runs"
    for seed in pretrained_seeds("model1")[:3]:
        for kind in ("ppo", "gp"):
            shutil.copytree(pretrained_dir("model1", kind, seed), runs / f"seed{seed}" / "model1" / kind)
    (runs / "seed0" / "model1" / "ppo" / "checkpoints").mkdir()
    dest = tmp_path / "pretrained"
    index = pretrained.ship_pretrained(runs, ["model1"], pretrained_seeds("model1")[:3], dest, n_episodes=50)
    written = json.loads((dest / "model1" / "seeds.json").read_text())
    assert written == index["model1"]
    scores = {int(s): v for s, v in written["scores"].items()}
    assert written["default"] == median_seed(scores)
    assert not (dest / "model1" / "seed0" / "ppo" / "checkpoints").exists()
    assert (dest / "model1" / "seed0" / "gp" / "gp.json").is_file()
    # shipping again over it (fewer seeds) replaces the seeds, beside seeds.json and other kinds
    (dest / "model1" / "ppo-t").mkdir()
    seeds = pretrained_seeds("model1")[:2]
    again = pretrained.ship_pretrained(runs, ["model1"], seeds, dest, n_episodes=50)
    assert json.loads((dest / "model1" / "seeds.json").read_text()) == again["model1"]
    assert sorted(p.name for p in (dest / "model1").glob("seed?")) == [f"seed{s}" for s in seeds]
    assert (dest / "model1" / "ppo-t").is_dir()


def test_profiles_without_training_use_every_shipped_seed():
    from pdgc_core.study import seed_tasks

    by_seed = seed_tasks.seed_policies("model1", "smoke")
    assert sorted(by_seed["PPO"]) == sorted(by_seed["PPO+GP"]) == pretrained_seeds("model1")
    assert seed_tasks.default_agent_seed("model1", "smoke") == default_seed("model1")
    assert seed_tasks.prepare_seeds("smoke").ok  # nothing to train
    folder = seed_tasks.agent_folder("model1", "quick", pretrained_seeds("model1")[-1])
    assert folder == pretrained_dir("model1", "ppo", pretrained_seeds("model1")[-1])
