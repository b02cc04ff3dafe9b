"""The one step kernel against hand-written formulas: order, penalty, growth forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import may_growth
from hypothesis import given
from hypothesis import strategies as st

from pdgc_core import CMort, make_model, model1_fixed_points, simulate
from pdgc_core.core.dynamics import step


def one(pop, m, t, spec, xi):
    """Step a single episode given as plain lists."""
    return step(np.array([pop], float), np.array([m], float), t, spec, np.array([xi], float))


def three_species_by_hand(x, y, z, p, xi, multiplicative=True):
    """Models 2-4's equations, written out once here for known-truth checks."""
    sx, sy, sz = (p["sigma_X"] * xi[0], p["sigma_Y"] * xi[1], p["sigma_Z"] * xi[2])
    if multiplicative:
        sx, sy, sz = sx * x, sy * y, sz * z
    c2 = p["c"] ** 2
    nx = x + p["r_X"] * x * (1 - x / p["K_X"]) - p["beta"] * z * x**2 / (c2 + x**2) - p["c_XY"] * x * y + sx
    ny = (
        y
        + p["r_Y"] * y * (1 - y / p["K_Y"])
        - p["D"] * p["beta"] * z * y**2 / (c2 + y**2)
        - p["c_XY"] * x * y
        + sy
    )
    nz = z + p["alpha"] * (z * (p["b"] * (x + p["D"] * y) - p["d_Z"]) + sz)
    return max(nx, 0.0), max(ny, 0.0), max(nz, 0.0)


def test_model1_one_step_by_hand():
    spec = make_model("model1")
    out = one([0.8], [0.3], 0, spec, [0.7])
    x = 0.8 - 0.3 * 0.8  # harvest first
    expected = x + may_growth(x) + 0.05 * x * 0.7  # then growth with multiplicative noise
    assert out.catch[0, 0] == pytest.approx(0.3 * 0.8, rel=1e-14)
    assert out.pop[0, 0] == pytest.approx(expected, rel=1e-14)
    assert not out.terminated[0] and out.penalty[0] == 0.0


def test_model3_one_step_by_hand():
    spec = make_model("model3")
    pop, m, xi = [0.6, 0.5, 0.7], [0.2, 0.1], [0.3, -1.2, 0.8]
    out = one(pop, m, 5, spec, xi)
    x, y = 0.6 * 0.8, 0.5 * 0.9  # harvested before growth; Z is not harvested
    expected = three_species_by_hand(x, y, 0.7, spec.params, xi)
    np.testing.assert_allclose(out.pop[0], expected, rtol=1e-13)
    np.testing.assert_allclose(out.catch[0], [0.6 * 0.2, 0.5 * 0.1], rtol=1e-14)


def test_model2_harvests_only_x():
    spec = make_model("model2")
    out = one([0.6, 0.5, 0.7], [0.5], 0, spec, [0.0, 0.0, 0.0])
    expected = three_species_by_hand(0.3, 0.5, 0.7, spec.params, [0, 0, 0])
    np.testing.assert_allclose(out.pop[0], expected, rtol=1e-13)
    assert out.catch.shape == (1, 1)


def test_additive_noise_is_not_scaled_by_population():
    spec = make_model("model3", noise="additive")
    assert spec.params["sigma_X"] == pytest.approx(math.sqrt(0.05))
    xi = [0.5, -0.2, 0.1]
    out = one([0.6, 0.5, 0.7], [0.0, 0.0], 0, spec, xi)
    expected = three_species_by_hand(0.6, 0.5, 0.7, spec.params, xi, multiplicative=False)
    np.testing.assert_allclose(out.pop[0], expected, rtol=1e-13)


def test_klimit_competition_lowers_carrying_capacity():
    spec = make_model("model3", "KLIMIT")
    p = spec.params
    out = one([0.6, 0.5, 0.7], [0.0, 0.0], 0, spec, [0.0, 0.0, 0.0])
    x, y, z = 0.6, 0.5, 0.7
    nx = x + p["r_X"] * x * (1 - x / (p["K_X"] - p["c_XY"] * y)) - p["beta"] * z * x**2 / (p["c"] ** 2 + x**2)
    assert out.pop[0, 0] == pytest.approx(nx, rel=1e-13)


@pytest.mark.parametrize("t", [0, 10, 37])
def test_abiotic_forcings(t):
    y_forced = make_model("model3", "YABIOTIC")
    out = one([0.6, 0.5, 0.7], [0.0, 0.0], t, y_forced, [0.0, 0.0, 0.0])
    assert out.pop[0, 1] == pytest.approx(0.4 * (1 + math.sin(2 * math.pi * t / 50)), abs=1e-15)
    z_forced = make_model("model3", "ZABIOTIC")
    out = one([0.6, 0.5, 0.7], [0.0, 0.0], t, z_forced, [0.0, 0.0, 0.0])
    assert out.pop[0, 2] == pytest.approx(0.7 + 0.02 * 0.7 * math.cos(2 * math.pi * t / 50), rel=1e-14)


def test_abiotic_y_is_not_checked_for_extinction():
    # at t = 37, 0.4 (1 + sin(2 pi 37/50)) is below the 0.05 threshold
    spec = make_model("model3", "YABIOTIC")
    out = one([0.6, 0.5, 0.7], [0.0, 0.0], 37, spec, [0.0, 0.0, 0.0])
    assert out.pop[0, 1] <= spec.threshold
    assert not out.terminated[0]


@pytest.mark.parametrize("t", [0, 4, 99, 199])
def test_penalty_at_near_extinction(t):
    spec = make_model("model1")
    out = one([0.5], [1.0], t, spec, [0.0])  # everything harvested
    assert out.terminated[0]
    assert out.penalty[0] == pytest.approx(-100.0 / (t + 1))
    assert out.catch[0, 0] == pytest.approx(0.5)


def test_population_clipped_at_zero():
    spec = make_model("model1", sigma=1.0)
    out = one([0.5], [0.0], 0, spec, [-50.0])
    assert out.pop[0, 0] == 0.0 and out.terminated[0]


@given(
    pop=st.lists(st.floats(0.0, 2.0), min_size=3, max_size=3),
    m=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2),
    xi=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    t=st.integers(0, 199),
)
def test_harvest_comes_before_growth(pop, m, xi, t):
    # harvesting M then growing equals growing from the harvested stock with zero mortality
    spec = make_model("model4")
    harvested = [pop[0] * (1 - m[0]), pop[1] * (1 - m[1]), pop[2]]
    a = one(pop, m, t, spec, xi)
    b = one(harvested, [0.0, 0.0], t, spec, xi)
    np.testing.assert_allclose(a.pop, b.pop, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.catch[0], [m[0] * pop[0], m[1] * pop[1]], rtol=1e-14, atol=0)
    assert np.all(b.catch == 0.0)


def test_copies_share_noise_and_parameters():
    spec = make_model("model3", "KFLUC")
    rng = np.random.default_rng(1)
    pop = np.broadcast_to(rng.uniform(0.2, 1.0, (4, 3)), (2, 4, 3))
    out = step(pop, np.full((2, 4, 2), 0.1), 17, spec, rng.standard_normal((4, 3)))
    np.testing.assert_array_equal(out.pop[0], out.pop[1])


def test_penalty_counted_once_at_the_step_it_happens():
    spec = make_model("model3")
    table = simulate(spec, CMort([0.5, 0.5]), 30, seed=3).episodes
    ended = table[~table["survived"]]
    assert len(ended) > 0, "this harsh policy should drive stocks to near-extinction"
    # an episode of length L ended at step t = L - 1 with penalty -100 / L, nothing else
    np.testing.assert_allclose(ended["penalty"], -100.0 / ended["length"], rtol=1e-12)
    assert (table.loc[table["survived"], "penalty"] == 0).all()
    np.testing.assert_allclose(table["reward"], table["harvest"] + table["penalty"], rtol=1e-12)


# ---------------------------------------------------------------- Model 1 fixed points


@pytest.mark.parametrize("beta_h", [0.0, 0.1, 0.2, 0.25, 0.3])
def test_fixed_points_solve_the_growth_equation(beta_h):
    fp = model1_fixed_points([beta_h])
    assert len(fp) >= 1
    np.testing.assert_allclose(may_growth(fp["X"].to_numpy(), beta=beta_h), 0.0, atol=1e-10)


def test_fixed_point_branches_at_the_default_beta():
    fp = model1_fixed_points([0.25]).sort_values("X")
    assert list(fp["branch"]) == ["lower", "middle", "upper"]
    assert list(fp["stable"]) == [True, False, True]


def _zero_noise_run(x0: float, steps: int = 200) -> float:
    spec = make_model("model1", sigma=0.0, init_sd=0.0, x0=x0, threshold=0.0)
    traj = simulate(spec, CMort([0.0]), 1, seed=0, trajectories=True).trajectories
    return float(traj["X"].iloc[-1])


def test_zero_noise_stays_at_stable_and_leaves_unstable_fixed_point():
    fp = model1_fixed_points([0.25]).set_index("branch")["X"]
    for branch in ("upper", "lower"):
        assert _zero_noise_run(fp[branch]) == pytest.approx(fp[branch], abs=1e-9)
    middle = fp["middle"]
    assert abs(_zero_noise_run(middle + 1e-3) - middle) > 0.05
    assert abs(_zero_noise_run(middle - 1e-3) - middle) > 0.05
