"""Model specs: names, parameter validation, variants and their schedules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pdgc_core import MODELS, VARIANTS, CMort, list_models, make_model, simulate


@pytest.mark.parametrize("alias", ["model3", "Model 3", "3", 3, "MODEL-3"])
def test_model_aliases(alias):
    assert make_model(alias).key == "model3"


def test_models_have_the_facts_defaults():
    m1, m3, m4 = make_model("model1"), make_model("model3"), make_model("model4")
    assert m1.params["sigma"] == 0.05 and m1.params["beta"] == 0.25 and m1.x0 == (0.7,)
    assert m3.x0 == (0.5, 0.5, 0.7) and m3.harvested_names == ("X", "Y")
    assert make_model("model2").harvested_names == ("X",)
    assert m4.harvested_names == ("X", "Y") and not m4.stationary
    for spec in (m1, m3):
        assert spec.max_steps == 200 and spec.threshold == 0.05 and spec.penalty == 100.0
        assert spec.obs_bound == 4.0 and spec.init_sd == 0.02


def test_list_models_rows():
    rows = list_models()
    assert [r["model"] for r in rows] == list(MODELS)
    assert rows[0]["variants"] == ""
    assert set(rows[2]["variants"].split()) == set(VARIANTS)


def test_override_by_name():
    spec = make_model("model3", beta=0.28, x0=[0.4, 0.4, 0.6], max_steps=50)
    assert spec.params["beta"] == 0.28 and spec.x0 == (0.4, 0.4, 0.6) and spec.max_steps == 50
    assert make_model(spec).params["beta"] == 0.28  # a spec passes through unchanged
    assert make_model(spec, "KFLUC").params["beta"] == 0.28  # overrides survive a variant


def test_additive_noise_keeps_named_sigmas():
    spec = make_model("model3", noise="additive", sigma_X=0.2)
    assert spec.params["sigma_X"] == 0.2 and spec.params["sigma_Y"] == pytest.approx(math.sqrt(0.05))


@pytest.mark.parametrize(
    ("kwargs", "names"),
    [
        ({"model": "model9"}, "model9"),
        ({"model": "model3", "variant": "NOPE"}, "NOPE"),
        ({"model": "model1", "variant": "KFLUC"}, "Model 1"),
        ({"model": "model3", "zeta": 1.0}, "zeta"),
        ({"model": "model3", "r_X": -0.5}, "r_X"),
        ({"model": "model3", "beta": float("nan")}, "beta"),
        ({"model": "model1", "sigma": float("inf")}, "sigma"),
        ({"model": "model3", "K_X": 0.0}, "K_X"),
        ({"model": "model3", "c": "big"}, "'c'"),
        ({"model": "model3", "x0": [0.5, 0.5]}, "x0"),
        ({"model": "model3", "max_steps": 2.5}, "max_steps"),
        ({"model": "model3", "noise": "pink"}, "noise"),
    ],
)
def test_bad_model_inputs_name_the_problem(kwargs, names):
    kwargs = dict(kwargs)
    with pytest.raises(ValueError, match=names):
        make_model(kwargs.pop("model"), kwargs.pop("variant", None), **kwargs)


def _at(spec, name, t):
    return float(spec.params_at(t)[name])


@pytest.mark.parametrize(("t", "value"), [(0, 1.0), (50, 0.75), (100, 0.5), (150, 0.5), (199, 0.5)])
def test_model4_rx_drift(t, value):
    assert _at(make_model("model4"), "r_X", t) == pytest.approx(value)
    assert _at(make_model("model3"), "r_X", t) == 1.0


@pytest.mark.parametrize(
    ("variant", "name", "t", "value"),
    [
        ("V0DRIFT", "c", 75, 0.3 * 0.5),
        ("V0DRIFT", "c", 190, 0.3 / 3),
        ("DDRIFT", "D", 0, 1.1),
        ("DDRIFT", "D", 50, 1.05),
        ("DDRIFT", "D", 100, 1.0),
        ("BETADRIFT", "beta", 100, 0.6),
        ("CVDRIFT", "c_XY", 50, 0.15),
        ("CVDRIFT", "c_XY", 100, 0.2),
        ("CVDRIFT", "c_XY", 180, 0.2),  # capped at twice the base
        ("KFLUC", "K_X", 12.5, 1.1),
        ("KFLUC", "K_X", 37.5, 0.9),
        ("COMPFLUC", "c_XY", 12.5, 0.11),
        ("KLIMIT_RXDRIFT", "r_X", 100, 0.5),
    ],
)
def test_variant_schedules_follow_the_facts(variant, name, t, value):
    assert _at(make_model("model3", variant), name, t) == pytest.approx(value)


def test_couplfluc_makes_c_squared_fluctuate():
    spec = make_model("model3", "COUPLFLUC")
    assert _at(spec, "c", 12.5) ** 2 == pytest.approx(0.09 * 1.1)


def test_model4_drift_not_applied_twice():
    spec = make_model("model4", "KLIMIT_RXDRIFT")
    assert _at(spec, "r_X", 100) == pytest.approx(0.5)
    assert spec.competition == "carrying_capacity"


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_variant_runs(variant):
    spec = make_model("model3", variant)
    table = simulate(spec, CMort([0.1, 0.1]), 4, seed=0).episodes
    assert np.isfinite(table["reward"]).all() and (table["length"] >= 1).all()
    assert spec.variant == variant and variant in spec.name


def test_variants_change_the_outcome():
    base = simulate("model3", CMort([0.1, 0.1]), 4, seed=0).episodes["reward"]
    for variant in ("BETADRIFT", "KLIMIT", "YABIOTIC"):
        other = simulate(make_model("model3", variant), CMort([0.1, 0.1]), 4, seed=0).episodes["reward"]
        assert not np.allclose(base, other), variant
