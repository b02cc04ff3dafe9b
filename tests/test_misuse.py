"""Misuse refused with a clear message, not a silent wrong answer nor a traceback from inside:
evaluate's labels and bootstrap, sizes that cannot fit in memory, the Python API's arguments."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from pdgc_core import CEsc, CMort, cli, evaluate, parse_policy, simulate, tune


def cli_error(capsys, *argv) -> str:
    """Run ``pdgc argv``; assert exit code 2 and one error line, return that line."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:
        code = stop.code
    _, err = capsys.readouterr()
    assert code == 2, err
    assert err.startswith("pdgc: error:") and err.count("\n") == 1, err
    return err


# --- evaluate: every policy is its own row --------------------------------------------------------
def test_evaluate_refuses_policies_that_share_a_label():
    with pytest.raises(ValueError, match="share the label 'CMort'"):
        evaluate("model1", [CMort([0.1]), CMort([0.3])], 5)


def test_evaluate_keeps_distinct_labels_as_distinct_rows():
    ev = evaluate("model1", {"low": CMort([0.1]), "high": CMort([0.3])}, 5)
    assert list(ev.summary["policy"]) == ["low", "high"]
    assert ev.summary["mean_harvest"].iloc[0] != ev.summary["mean_harvest"].iloc[1]


@pytest.mark.parametrize(
    ("policies", "error", "needle"),
    [
        ("cmort:0.1", TypeError, "parse_policy"),
        (["cmort:0.1"], TypeError, "parse_policy"),
        ({"a": "cmort:0.1"}, TypeError, "not a policy"),
        ({1: CMort([0.1])}, TypeError, "labels must be strings"),
    ],
)
def test_evaluate_refuses_text_where_policies_belong(policies, error, needle):
    with pytest.raises(error, match=needle):
        evaluate("model1", policies, 5)


@pytest.mark.parametrize(("kwargs", "needle"), [({"n_boot": 0}, "n_boot"), ({"level": 1.5}, "level")])
def test_evaluate_refuses_bad_bootstrap_settings(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        evaluate("model1", [CMort([0.1])], 5, **kwargs)


def test_bootstrap_in_blocks_equals_one_matrix(monkeypatch):
    ev_module = sys.modules["pdgc_core.strategies.evaluate"]  # the package's name 'evaluate' is the function
    whole = evaluate("model1", {"a": CMort([0.1]), "b": CEsc([0.6])}, 30, seed=2).summary
    monkeypatch.setattr(ev_module, "BOOT_CHUNK", 30 * 7)  # 7 resamples per block
    blocks = evaluate("model1", {"a": CMort([0.1]), "b": CEsc([0.6])}, 30, seed=2).summary
    cols = ["ci_low", "ci_high", "survival_ci_low", "survival_ci_high"]
    np.testing.assert_array_equal(whole[cols].to_numpy(), blocks[cols].to_numpy())


def test_parse_policy_still_builds_what_evaluate_takes():
    ev = evaluate("model1", [parse_policy("cmort:0.1", "model1")], 3)
    assert len(ev.summary) == 1 and simulate("model1", CMort([0.1]), 3).episodes.shape[0] == 3


# --- sizes that cannot fit: refused before allocating, with the memory they would need ----------
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (
            ["simulate", "3", "--policy", "cmort:0.1,0.1", "--episodes", "1000000000000"],
            "1000000000000 episodes",
        ),
        (
            ["evaluate", "3", "--policy", "cmort:0.1,0.1", "--episodes", "1000000000000"],
            "1000000000000 episodes",
        ),
        (["tune", "3", "--strategy", "cmort", "--episodes", "10000000000"], "per grid point"),
        # the grid itself: 10^12 points (numpy used to fail allocating the meshgrid)
        (["tune", "3", "--strategy", "cmort", "--grid", "1000000"], "1000000 x 1000000 points"),
        (["tune", "3", "--strategy", "precautionary", "--grid", "100000"], "100000 points per axis"),
    ],
)
def test_sizes_that_cannot_fit_are_refused_with_the_memory_needed(capsys, argv, needle):
    err = cli_error(capsys, *argv)
    assert needle in err and "iB of memory" in err and "available" in err


def test_memory_check_uses_what_the_system_has(monkeypatch):
    from pdgc_core.core import memory

    monkeypatch.setattr(memory, "available_bytes", lambda: 10 * 2**20)  # 10 MiB
    with pytest.raises(
        ValueError, match=r"200000 episodes would need about .* MiB of memory, more than the 10.0 MiB"
    ):
        simulate("model1", CMort([0.1]), 200_000)
    assert len(simulate("model1", CMort([0.1]), 50).episodes) == 50  # small runs are untouched
    assert memory.format_bytes(7 * 2**40) == "7.0 TiB" and memory.format_bytes(512) == "512 B"


# --- Python API misuse: ValueError or TypeError with a message, never an error from inside ----------
@pytest.mark.parametrize(
    ("call", "error", "needle"),
    [
        (lambda: simulate("model1", CMort([0.1]), 5, chunk=0), ValueError, "chunk"),
        (lambda: simulate("model1", CMort([0.1]), seeds=[]), ValueError, "seeds is empty"),
        (lambda: simulate("model1", CMort([0.1]), seeds=[1, -2]), ValueError, "non-negative"),
        (lambda: simulate("model1", CMort([0.1]), seeds="123"), TypeError, "sequence of integers"),
        (lambda: simulate("model1", CMort([0.1]), 0), ValueError, "positive integer"),
        (lambda: simulate("model1", CEsc([0.5], harvested=(3,)), 5), ValueError, "species index 3"),
        (lambda: CEsc([0.5], harvested=(-1,)), ValueError, "harvested"),
        (lambda: CEsc([0.5, 0.5], harvested=(0, 0)), ValueError, "twice"),
        (lambda: evaluate("model3", [CEsc([0.4, 0.4], harvested=(0, 5))], 3), ValueError, "species index 5"),
        (lambda: tune("model1", "cmort", grid=3, episodes=2, chunk_episodes=0), ValueError, "chunk_episodes"),
        (lambda: tune("model1", "cmort", grid=3, episodes=2, n_jobs=0), ValueError, "n_jobs"),
        (lambda: tune("model1", "cmort", grid=3, episodes=0), ValueError, "positive integer"),
    ],
)
def test_api_misuse_gets_a_clear_error(call, error, needle):
    with pytest.raises(error, match=needle):
        call()


def test_tune_streams_many_episodes_in_blocks():
    whole = tune("model1", "cmort", grid=4, episodes=12, seed=3).table
    blocks = tune("model1", "cmort", grid=4, episodes=12, seed=3, chunk_episodes=5).table  # 5 + 5 + 2
    cols = ["mean_reward", "sd_reward", "se_reward", "survival", "mean_harvest", "mean_length"]
    np.testing.assert_allclose(blocks[cols].to_numpy(), whole[cols].to_numpy(), rtol=1e-12, atol=1e-12)
