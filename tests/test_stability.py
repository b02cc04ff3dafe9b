"""Stability analysis: parameter perturbations and the summary of reward differences."""

import numpy as np
import pandas as pd
import pytest

from pdgc_core import make_model
from pdgc_core.study.stability import (
    DYNAMIC_PARAMS,
    SWEEP_FILE,
    perturb,
    summarise,
    summary_numbers,
    sweep_settings,
)


def test_zero_strength_leaves_parameters_unchanged():
    spec = make_model("model4")
    out = perturb(spec, 0.0, np.random.default_rng(0))
    assert out == {k: spec.params[k] for k in DYNAMIC_PARAMS["three_species"]}


def test_perturbation_factors_have_the_requested_spread_and_stay_positive():
    spec = make_model("model4")
    rng = np.random.default_rng(1)
    factors = np.array(
        [[p[k] / spec.params[k] for k in p] for p in (perturb(spec, 0.2, rng) for _ in range(2000))]
    )
    assert np.all(factors > 0)
    assert abs(factors.std() - 0.2) < 0.01
    assert abs(factors.mean() - 1.0) < 0.01
    # noise strengths and alpha are not dynamic parameters
    assert "sigma_X" not in perturb(spec, 0.2, rng)


def test_perturbation_is_reproducible_and_rejects_bad_strength():
    spec = make_model("model1")
    a = perturb(spec, 0.1, np.random.default_rng(5))
    b = perturb(spec, 0.1, np.random.default_rng(5))
    assert a == b and set(a) == set(DYNAMIC_PARAMS["may"])
    with pytest.raises(ValueError, match="sigma_param"):
        perturb(spec, -0.1, np.random.default_rng(0))


def test_summarise_gives_mean_and_sd_per_strength():
    table = pd.DataFrame(
        {"sigma_param": [0.1, 0.1, 0.2], "diff_PPO": [1.0, 3.0, 5.0], "diff_PPO+GP": [2.0, 2.0, 4.0]}
    )
    s = summarise(table).set_index("sigma_param")
    assert s.loc[0.1, "PPO_mean"] == 2.0
    assert s.loc[0.1, "PPO_sd"] == pytest.approx(np.sqrt(2.0))
    assert s.loc[0.1, "PPO+GP_sd"] == 0.0
    assert s.loc[0.2, "sets"] == 1


def test_summary_numbers_take_the_weakest_and_strongest_strength_in_any_order():
    table = pd.DataFrame(
        {
            "sigma_param": [0.2, 0.1, 0.1, 0.3],
            "diff_PPO": [5.0, 1.0, 3.0, -1.0],
            "diff_PPO+GP": [4.0, 2.0, 2.0, 0.5],
        }
    )
    shuffled = summarise(table).sort_values("sigma_param", ascending=False)
    n = summary_numbers(shuffled, prefix="X")
    assert n["XSigmaLow"][0] == pytest.approx(10.0) and n["XSigmaHigh"][0] == pytest.approx(30.0)
    assert n["XPPOmeanLow"][0] == 2.0 and n["XPPOmeanHigh"][0] == -1.0
    assert n["XPPOGPsdLow"][0] == 0.0
    assert n["XPPOsdHigh"] == ("n/a", "{}")  # one set: no standard deviation, said so
    with pytest.raises(ValueError, match="empty"):
        summary_numbers(shuffled.iloc[:0])


def test_sweep_settings_read_back_and_refuse_a_folder_without_them(tmp_path):
    with pytest.raises(ValueError, match=r"no _sweep\.json"):
        sweep_settings(tmp_path)
    (tmp_path / SWEEP_FILE).write_text('{"task": "t", "settings": {"train_steps": 7}}')
    assert sweep_settings(tmp_path) == {"train_steps": 7}
    (tmp_path / SWEEP_FILE).write_text('{"task": "t"}')
    with pytest.raises(ValueError, match="no settings"):
        sweep_settings(tmp_path)
