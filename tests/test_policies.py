"""Classical policies: formulas, broadcasting, the escapement property, parsing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pdgc_core import CEsc, CMort, Precautionary, make_model, parse_policy

pops = st.lists(st.floats(0.0, 3.0), min_size=3, max_size=3)
levels = st.lists(st.floats(0.0, 1.5), min_size=2, max_size=2)


def test_cmort_is_constant_and_broadcasts():
    m = CMort([0.2, 0.3])(np.random.default_rng(0).uniform(0, 1, (7, 3)))
    assert m.shape == (7, 2) and np.all(m == [0.2, 0.3])


def test_cmort_scaled():
    p = CMort([0.2, 0.3]).scaled(0.8)
    np.testing.assert_allclose(p.mortality, [0.16, 0.24])


def test_cesc_formula():
    policy = CEsc([0.5], harvested=(0,))
    m = policy(np.array([[1.0], [0.5], [0.25], [0.0], [2.0]]))
    np.testing.assert_allclose(m[:, 0], [0.5, 0.0, 0.0, 0.0, 0.75])


@given(pop=pops, esc=levels)
def test_cesc_never_harvests_below_escapement(pop, esc):
    policy = CEsc(esc, harvested=(0, 1))
    p = np.array([pop])
    m = policy(p)[0]
    assert np.all((m >= 0) & (m <= 1))
    after = p[0, :2] * (1 - m)
    assert np.all(after >= np.minimum(p[0, :2], esc) - 1e-12)
    # and it does fish down to exactly the escapement when the stock is above it
    above = p[0, :2] > np.asarray(esc)
    np.testing.assert_allclose(after[above], np.asarray(esc)[above], rtol=1e-12, atol=1e-12)


@given(x=st.floats(0.0, 2.0), lo=st.floats(0.0, 1.0), width=st.floats(0.0, 1.0), fmax=st.floats(0.0, 1.0))
def test_precautionary_rule_shape(x, lo, width, fmax):
    hi = lo + width
    m = float(Precautionary(lo, hi, fmax)(np.array([[x]]))[0, 0])
    if x <= lo:
        assert m == 0.0
    elif x >= hi:
        assert m == pytest.approx(fmax)
    else:
        assert m == pytest.approx(fmax * (x - lo) / (hi - lo))


def test_precautionary_is_monotone():
    x = np.linspace(0, 2, 201)[:, None]
    m = Precautionary(0.2, 0.6, 0.3)(x)[:, 0]
    assert np.all(np.diff(m) >= 0) and m[0] == 0 and m[-1] == pytest.approx(0.3)
    assert m[40] == pytest.approx(0.15)  # halfway up the ramp at x = 0.4


def test_grid_parameters_broadcast_against_the_batch():
    points = np.array([[0.2, 0.3], [0.4, 0.5], [0.6, 0.7]])
    pop = np.random.default_rng(0).uniform(0, 1, (5, 3))
    m = CEsc(points[:, None, :], harvested=(0, 1))(pop)
    assert m.shape == (3, 5, 2)
    np.testing.assert_array_equal(m[1], CEsc([0.4, 0.5], harvested=(0, 1))(pop))


@pytest.mark.parametrize(
    ("text", "cls", "attr", "value"),
    [
        ("cmort:0.26,0.26", CMort, "mortality", [0.26, 0.26]),
        ("cmort:0.25,0.25@0.8", CMort, "mortality", [0.2, 0.2]),
        ("cesc:0.38,0.52", CEsc, "escapement", [0.38, 0.52]),
        ("CESC: 0.4, 0.5", CEsc, "escapement", [0.4, 0.5]),
        ("precautionary:0.2,0.6,0.3", Precautionary, "fmax", [0.3, 0.3]),
    ],
)
def test_parse_policy(text, cls, attr, value):
    policy = parse_policy(text, "model3")
    assert isinstance(policy, cls)
    np.testing.assert_allclose(getattr(policy, attr), value)


def test_parsed_cesc_uses_the_models_harvested_species():
    assert parse_policy("cesc:0.5", "model2").harvested == make_model("model2").harvested


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("nonsense:1", "bad policy"),
        ("cmort", "bad policy"),
        ("cmort:abc", "numbers"),
        ("cmort:0.2", "needs 2"),
        ("cmort:0.2,1.5", r"\[0, 1\]"),
        ("cesc:-0.1,0.5", "non-negative"),
        ("cesc:nan,0.5", "finite"),
        ("precautionary:0.2,0.3", "three numbers"),
        ("precautionary:0.6,0.2,0.3", "upper"),
        ("precautionary:0.2,0.6,2", r"\[0, 1\]"),
    ],
)
def test_bad_policy_specs(text, message):
    with pytest.raises(ValueError, match=message):
        parse_policy(text, "model3")


def test_an_unknown_kind_lists_every_kind_before_any_is_loaded():
    from pdgc_core.strategies.policies import POLICY_KINDS

    with pytest.raises(ValueError) as info:
        parse_policy("nonsense:1", "model3")
    for kind in POLICY_KINDS:
        assert f"{kind}:" in str(info.value)
    assert {"cmort", "cesc", "precautionary", "ppo", "gp"} <= set(POLICY_KINDS)
