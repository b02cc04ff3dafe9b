"""The optimal policy by dynamic programming: transition, known optima, values, files, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pdgc_core.cli import main
from pdgc_core.core.dynamics import flags_of, growth_parts, param_table, step
from pdgc_core.core.models import make_model
from pdgc_core.core.simulate import rollout, simulate
from pdgc_core.optimal import OptimalPolicy, solve
from pdgc_core.optimal.impl_error import aim_operator, harvest_noisy_dense
from pdgc_core.optimal.kernels import (
    SPAN,
    axis_weights,
    backward_3d,
    backward_3d_product,
    below,
    exact_axis_weights,
    normal_at,
    normal_table,
)
from pdgc_core.optimal.solve import FAST_TOLERANCE, TooSlow, gauss_hermite, make_grids
from pdgc_core.optimal.validate import start_states, start_value
from pdgc_core.strategies.policies import CEsc, parse_policy


def _dp_transition(spec, post, t, noise):
    """The DP's next state: growth_parts from post-harvest levels, then the shocks."""
    prm = param_table(spec, t)[0]
    out = np.empty_like(post)
    for e, row in enumerate(post):
        x, y, z = (list(row) + [0.0, 0.0])[:3]
        dx, dy, dz, sx, sy, sz = growth_parts(x, y, z, prm, flags_of(spec), float(t))
        parts = ((dx, sx), (dy, sy), (dz, sz))[: spec.n_species]
        out[e] = [max(d + s * xi, 0.0) for (d, s), xi in zip(parts, noise[e], strict=True)]
    return out


@pytest.mark.parametrize(
    ("model", "variant", "t"),
    [
        ("model1", None, 0),
        ("model2", None, 7),
        ("model3", None, 0),
        ("model4", None, 150),
        ("model3", "KLIMIT", 3),
    ],
)
def test_dp_transition_equals_the_simulation_kernel(model, variant, t):
    spec = make_model(model, variant)
    rng = np.random.default_rng(4)
    post = rng.uniform(0.0, 1.2, (200, spec.n_species))
    noise = rng.standard_normal((200, spec.n_species)) * 2.0
    kernel = step(post, np.zeros((200, spec.n_harvested)), t, spec, noise).pop
    np.testing.assert_allclose(_dp_transition(spec, post, t, noise), kernel, rtol=1e-13, atol=1e-15)


def test_exact_extinction_probability_matches_the_kernel_by_sampling():
    spec = make_model("model3")
    post = np.array([0.5, 0.5, 0.058])  # Z just above the threshold
    prm = param_table(spec, 0)[0]
    dx, dy, dz, sx, sy, sz = growth_parts(*post, prm, flags_of(spec), 0.0)
    p = 1 - (1 - below(dx, sx, 0.05)) * (1 - below(dy, sy, 0.05)) * (1 - below(dz, sz, 0.05))
    n = 200_000
    noise = np.random.default_rng(0).standard_normal((n, 3))
    ended = step(np.broadcast_to(post, (n, 3)), np.zeros((n, 2)), 0, spec, noise).terminated
    assert 0.05 < p < 0.95
    assert abs(ended.mean() - p) < 4 * np.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize(("model", "t", "nodes"), [("model2", 5, 4), ("model3", 0, 5), ("model4", 120, 3)])
def test_factorised_expectation_equals_the_product_rule(model, t, nodes):
    # the same nodes summed two ways: every node triple interpolated, or per-axis weights
    spec = make_model(model)
    grids = make_grids(spec, (9, 10, 11))
    v_next = np.random.default_rng(1).uniform(-5, 30, tuple(g.size for g in grids))
    prm = param_table(spec, t)[0]
    checked = np.array([i in spec.checked for i in range(3)])
    xi, wq = gauss_hermite(nodes)
    out = [np.empty_like(v_next), np.empty_like(v_next)]
    for kernel, w in zip((backward_3d, backward_3d_product), out, strict=True):
        kernel(*grids, v_next, prm, flags_of(spec), float(t), 0.05, checked, -100 / (t + 1), xi, wq, w)
    np.testing.assert_allclose(out[0], out[1], rtol=1e-12, atol=1e-11)


def _axis(fn, *args):
    idx, wt = np.zeros(400, dtype=np.int64), np.zeros(400)
    m, mass = fn(*args, idx, wt)
    full = np.zeros(args[0].size)
    np.add.at(full, idx[:m], wt[:m])
    return full, mass


@pytest.mark.parametrize(
    ("det", "scale", "check"), [(0.4, 0.04, True), (0.07, 0.01, True), (0.03, 0.05, False)]
)
def test_exact_axis_weights_are_the_gaussian_integral_of_the_interpolant(det, scale, check):
    grid = make_grids(make_model("model3"), (30, 30, 30))[0]
    full, mass = _axis(exact_axis_weights, grid, det, scale, check, 0.05)
    # against a fine midpoint rule for E[hat_a(max(det + scale xi, 0)); survives, |xi| <= SPAN]
    xi = np.linspace(-SPAN, SPAN, 400_001)
    pdf = np.exp(-0.5 * xi**2) / np.sqrt(2 * np.pi) * (xi[1] - xi[0])
    lv = np.maximum(det + scale * xi, 0.0)
    keep = ~(check & (lv <= 0.05))
    hats = np.array([np.interp(lv, grid, np.eye(grid.size)[a]) for a in range(grid.size)])
    np.testing.assert_allclose(full, hats @ (pdf * keep), atol=2e-6)
    # the mass kept is a normal probability, and within the grid interpolation is exact for
    # the level itself: sum_a w_a grid_a is the truncated mean E[level; level > 0.05, ...]
    za = max((0.05 - det) / scale, -SPAN) if check else -SPAN

    def cdf(z):
        return 0.5 * math.erfc(-z / math.sqrt(2))

    def pdf1(z):
        return math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)

    assert mass == pytest.approx(cdf(SPAN) - cdf(za), rel=1e-8)
    if check:
        mean = det * (cdf(SPAN) - cdf(za)) + scale * (pdf1(za) - pdf1(SPAN))
        assert full @ grid == pytest.approx(mean, rel=1e-8)


def test_normal_table_is_the_normal_cdf_and_density():
    tab = normal_table()
    z = np.linspace(-9.5, 9.5, 20_011)
    got = np.array([normal_at(tab, v) for v in z])
    cdf = np.array([0.5 * math.erfc(-v / math.sqrt(2)) for v in z])
    pdf = np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
    assert np.abs(got[:, 0] - cdf).max() < 3e-12
    assert np.abs(got[:, 1] - pdf).max() < 3e-12


@pytest.mark.parametrize(("model", "variant"), [("model3", None), ("model4", None), ("model2", "KLIMIT")])
def test_fast_exact_solver_matches_the_reference(model, variant):
    # the whole backward induction (200 steps) on a small grid: backward_3d_fast against the
    # straightforward backward_3d, within the stated tolerance relative to the largest value
    spec = make_model(model, variant)
    ref = solve(spec, (11, 12, 14), 0, method="reference")
    fast = solve(spec, (11, 12, 14), 0, method="fast")
    scale = np.abs(ref.v0).max()
    assert np.abs(fast.v0 - ref.v0).max() <= FAST_TOLERANCE * scale
    assert np.abs(fast.w.astype(float) - ref.w).max() <= FAST_TOLERANCE * scale + 1e-5  # w is float32
    with pytest.raises(ValueError, match="method must be one of"):
        solve(spec, (11, 12, 14), 0, method="quick")


def test_gauss_hermite_weights_converge_to_the_exact_ones():
    grid = make_grids(make_model("model3"), (30, 30, 30))[0]
    exact, mass = _axis(exact_axis_weights, grid, 0.4, 0.04, True, 0.05)
    exact /= mass  # conditional on survival, as the kernels use it
    errors = []
    for n in (3, 48, 192):  # slowly and not monotonically in n: the hats have kinks
        xi, wq = gauss_hermite(n)
        approx, kept = _axis(axis_weights, grid, 0.4, 0.04, xi, wq, True, 0.05)
        errors.append(np.abs(approx / kept - exact).sum())
    assert errors[2] < errors[1] < errors[0] and errors[2] < 0.01


def test_node_rule_converges_to_the_exact_dp_value_on_a_tiny_case():
    # 20 steps on a 10x10x12 grid: doubling 16 -> 32 nodes moves V_0 by < 0.1 %, and both
    # approach the exact expectation (the default of Models 2-4)
    spec = make_model("model3", max_steps=20)
    starts = start_states(spec, 50, 0)
    value = {n: solve(spec, (10, 10, 12), n).value(starts).mean() for n in (0, 4, 16, 32)}
    assert abs(value[32] - value[16]) < 1e-3 * abs(value[32])
    assert abs(value[32] - value[0]) < abs(value[4] - value[0])
    assert abs(value[32] - value[0]) < 1e-3 * abs(value[0])


def _may_yield(e):
    """Model 1's surplus f(E) - E without noise, written out by hand."""
    return e * (1 - e) - 0.25 * e**2 / (0.01 + e**2)


def test_deterministic_model1_recovers_the_brute_force_escapement():
    # no noise, no penalty: after the start the best rule is a constant escapement E* that
    # maximises the surplus; in the last step everything is caught
    spec = make_model("model1", sigma=0.0, penalty=0.0, init_sd=0.0)
    sol = solve(spec, (1201,), 3)
    policy = OptimalPolicy(sol)
    es = np.linspace(0.2, 1.0, 80_001)
    e_star = es[np.argmax(_may_yield(es))]
    h = float(np.max(np.diff(sol.grids[0])))
    x = np.array([[0.9]])
    for t in (50, 100, 150):
        m = policy(x, t)[0, 0]
        assert abs(0.9 * (1 - m) - e_star) <= h
    assert policy(x, 199)[0, 0] == pytest.approx(1.0)  # the last step catches everything
    # the DP's value is that of its own policy (one deterministic episode)
    r = rollout(spec, policy, [0])
    assert sol.value(start_states(spec, 1, 0))[0] == pytest.approx(r.reward[0], rel=2e-3)
    # and beats the best constant escapement found by brute force
    best = max(rollout(spec, CEsc([e]), [0]).reward[0] for e in np.linspace(0.3, 0.9, 61))
    assert r.reward[0] > best


@pytest.fixture(scope="module")
def model1_solution():
    return solve("model1", (401,), 16)


def test_value_is_monotone_and_catch_free(model1_solution):
    sol = model1_solution
    g, v = sol.grids[0], sol.v0
    assert np.all(np.diff(v) >= -1e-12)  # more fish is never worth less
    assert np.all(np.diff(v - g) >= -1e-12)  # ... by at least the catch of the difference
    assert v[0] <= 0.0 < v[-1]


def test_dp_value_matches_the_simulated_mean_of_its_policy(model1_solution):
    sol = model1_solution
    policy = OptimalPolicy(sol)
    ep = simulate("model1", policy, 1000, seed=0).episodes
    se = ep["reward"].std(ddof=1) / np.sqrt(len(ep))
    assert abs(start_value(sol, 1000, 0) - ep["reward"].mean()) < 3 * se + 0.01
    # and it beats the tuned constant escapement on the same episodes
    cesc = simulate("model1", CEsc([0.56]), 1000, seed=0).episodes
    assert (ep["reward"] - cesc["reward"]).mean() > 0


def test_three_species_dp_runs_and_beats_no_fishing():
    sol = solve("model3", (12, 12, 10), 2)
    policy = OptimalPolicy(sol)
    assert sol.w.shape == (200, 12, 12, 10)
    v = sol.v0
    assert np.all(np.diff(v, axis=0) >= -1e-9) and np.all(np.diff(v, axis=1) >= -1e-9)
    ep = simulate("model3", policy, 30, seed=1).episodes
    assert ep["reward"].mean() > 10.0
    m = policy(np.array([[0.6, 0.6, 0.3], [0.01, 0.01, 0.3]]), np.array([10, 10]))
    assert m.shape == (2, 2) and np.all((m >= 0) & (m <= 1))
    assert np.all(m[1] == 0.0)  # nothing to gain from catching what is nearly extinct


def test_save_load_round_trip_and_policy_spec(model1_solution, tmp_path):
    policy = OptimalPolicy(model1_solution)
    folder = policy.save(tmp_path / "opt", command="test")
    again = parse_policy(f"optimal:{folder}", "model1")
    pop = np.random.default_rng(0).uniform(0, 1.2, (50, 1))
    t = np.arange(50) * 4
    assert np.array_equal(again(pop, t), policy(pop, t))
    meta = json.loads((folder / "optimal.json").read_text())
    assert meta["grid"] == [401] and meta["command"] == "test"
    policy.save(folder)  # replacing a folder leaves only the new one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["opt"]
    with pytest.raises(ValueError, match="computed for Model 1"):
        parse_policy(f"optimal:{folder}", "model2")
    with pytest.raises(ValueError, match="depends on time"):
        again(pop)
    arrays = folder / "optimal.npz"
    arrays.write_bytes(arrays.read_bytes()[:-10])
    with pytest.raises(ValueError, match="checksum"):
        OptimalPolicy.load(folder)
    with pytest.raises(FileNotFoundError, match="missing"):
        OptimalPolicy.load(tmp_path / "nothing")


def test_time_aware_policies_get_the_step_and_others_do_not():
    seen = []

    class Clock:
        time_aware = True
        label = "clock"

        def __call__(self, pop, t):
            seen.append(np.array(t))
            return np.zeros(pop.shape[:-1] + (1,))

    class Plain:
        label = "plain"

        def __call__(self, pop):
            return np.zeros(pop.shape[:-1] + (1,))

    rollout(make_model("model1"), Clock(), [0, 1, 2])
    assert [int(s[0]) for s in seen] == list(range(200)) and all(s.shape == (3,) for s in seen)
    a = rollout(make_model("model1"), Plain(), [0, 1, 2])
    b = rollout(make_model("model1"), Clock(), [0, 1, 2])
    assert np.array_equal(a.reward, b.reward)


def test_cli_optimal_writes_a_loadable_policy(tmp_path, capsys):
    out = tmp_path / "m1"
    args = ["optimal", "model1", "--grid", "201", "--nodes", "8", "--episodes", "50", "--out", str(out)]
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["grid"] == [201] and result["episodes"] == 50
    assert result["ci_low"] - 0.3 < result["dp_value"] < result["ci_high"] + 0.3
    assert main(["evaluate", "model1", "--policy", f"optimal:{out}", "--episodes", "5"]) == 0
    assert main(["optimal", "model3", "--grid", "9,9", "--out", str(tmp_path / "x")]) == 2
    assert "3 grid size(s)" in capsys.readouterr().err


def test_shipped_model1_optimum_loads_and_others_say_how_to_compute():
    policy = parse_policy("optimal:pretrained", "model1")
    assert policy.time_aware and policy.solution.grid_shape == (801,)
    assert policy.metadata["validation"]["episodes"] >= 1000
    with pytest.raises(FileNotFoundError, match="pdgc optimal model3"):
        parse_policy("optimal:pretrained", "model3")


def test_cached_solve_is_redone_when_the_default_quadrature_differs(tmp_path, monkeypatch):
    from pdgc_core.study import optimum as report

    spec = make_model("model3", max_steps=5)
    assert report.solve_cached(spec, (8, 8, 8), 2, tmp_path).solution.nodes == 2
    again = report.solve_cached(spec, (8, 8, 8), None, tmp_path)  # default: exact expectation
    assert again.solution.nodes == 0

    def no_solve(*args, **kwargs):
        raise AssertionError("solved again although the cache matches")

    monkeypatch.setattr(report, "solve", no_solve)
    assert report.solve_cached(spec, (8, 8, 8), 0, tmp_path).solution.nodes == 0


# -- implementation error --------------------------------------------------------------------


def _aims(grid, s_i, n):
    from pdgc_core.optimal.solve import _aim_table

    return _aim_table(grid, s_i, n)


def test_noisy_harvest_without_noise_is_the_running_maximum():
    from pdgc_core.optimal.kernels import harvest_max_1d, harvest_max_3d, harvest_noisy_1d, harvest_noisy_3d

    rng = np.random.default_rng(3)
    g = make_grids(make_model("model1"), (40,))[0]
    w = rng.uniform(-5, 5, g.size)
    out = [np.empty(g.size), np.empty(g.size)]
    harvest_max_1d(g, w, out[0])
    harvest_noisy_1d(g, w, *_aims(g, 0.0, 3), out[1])
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-12)
    gx, gy, _ = make_grids(make_model("model3"), (9, 10, 8))
    w3 = rng.uniform(-5, 5, (9, 10, 8))
    for two in (True, False):
        o = [np.empty_like(w3) for _ in range(3)]
        harvest_max_3d(gx, gy, w3, two, o[0])
        harvest_noisy_3d(w3, two, *_aims(gx, 0.0, 3), *_aims(gy, 0.0, 3), o[1])
        harvest_noisy_dense(w3, two, aim_operator(*_aims(gx, 0.0, 3)), aim_operator(*_aims(gy, 0.0, 3)), o[2])
        np.testing.assert_allclose(o[1], o[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(o[2], o[0], rtol=0, atol=1e-12)


def test_noisy_harvest_3d_is_the_expectation_written_out():
    # every state, every aim, every pair of nodes: catch + W at the realised levels
    from pdgc_core.core.dynamics import realised_mortality
    from pdgc_core.optimal.kernels import harvest_noisy_3d, interp3

    s_i, n = 0.3, 4
    gx, gy, gz = make_grids(make_model("model3"), (8, 9, 8))
    w = np.random.default_rng(5).uniform(-5, 5, (8, 9, 8))
    got, dense = np.empty_like(w), np.empty_like(w)
    harvest_noisy_3d(w, True, *_aims(gx, s_i, n), *_aims(gy, s_i, n), got)
    harvest_noisy_dense(w, True, aim_operator(*_aims(gx, s_i, n)), aim_operator(*_aims(gy, s_i, n)), dense)
    np.testing.assert_allclose(dense, got, rtol=0, atol=1e-12)  # the same sums in another order
    e, we = gauss_hermite(n)
    for i, j, k in np.ndindex(w.shape):
        best = -np.inf
        for a in range(i + 1):
            for b in range(j + 1):
                mx = 1 - gx[a] / gx[i] if gx[i] > 0 else 0.0
                my = 1 - gy[b] / gy[j] if gy[j] > 0 else 0.0
                val = 0.0
                for q in range(n):
                    for r in range(n):
                        rx, ry = realised_mortality(mx, s_i, e[q]), realised_mortality(my, s_i, e[r])
                        post = interp3(gx, gy, gz, w, gx[i] * (1 - rx), gy[j] * (1 - ry), gz[k])
                        val += we[q] * we[r] * (gx[i] * rx + gy[j] * ry + post)
                best = max(best, val)
        assert got[i, j, k] == pytest.approx(best, abs=1e-10)


def test_zero_implementation_error_gives_todays_values_bit_identically():
    a = solve(make_model("model3", impl_noise=0.0), (8, 8, 9), 0)
    b = solve("model3", (8, 8, 9), 0)
    assert a.impl_nodes == 0 and np.array_equal(a.v0, b.v0) and np.array_equal(a.w, b.w)


def test_dp_value_under_implementation_error_matches_the_simulated_mean():
    # Model 1 with s_i = 0.3: the DP's value and its policy's simulated mean under the same
    # error agree within 3 standard errors plus the grid error of the noiseless check (0.01)
    spec = make_model("model1", impl_noise=0.3)
    sol = solve(spec, (401,), 16)
    assert sol.impl_nodes == 16
    ep = simulate(spec, OptimalPolicy(sol), 1000, seed=0).episodes["reward"]
    se = ep.std(ddof=1) / np.sqrt(len(ep))
    assert abs(start_value(sol, 1000, 0) - ep.mean()) < 3 * se + 0.01
    # the error costs something: below the noiseless optimum
    assert start_value(sol, 1000, 0) < start_value(solve("model1", (401,), 16), 1000, 0)


def test_three_species_dp_under_implementation_error_saves_and_loads(tmp_path):
    spec = make_model("model3", impl_noise=0.2)
    sol = solve(spec, (8, 8, 9), 0, impl_nodes=4)
    base = solve("model3", (8, 8, 9), 0)
    assert np.all(sol.v0 <= base.v0 + 1e-9) and sol.v0.max() < base.v0.max()
    policy = OptimalPolicy(sol)
    policy.save(tmp_path / "opt")
    loaded = OptimalPolicy.load(tmp_path / "opt")
    assert loaded.solution.impl_nodes == 4 and loaded.spec.impl_noise == 0.2
    pop = start_states(spec, 20, 0)
    m = loaded(pop, 5)
    np.testing.assert_array_equal(m, policy(pop, 5))
    assert m.shape == (20, 2) and np.all((m >= 0) & (m <= 1))


@pytest.mark.parametrize("model", ["model2", "model3"])
def test_fast_harvest_under_implementation_error_matches_the_reference_solve(model):
    # one fishery (model2) and two (model3): the dense operators against the per-node kernel
    spec = make_model(model, impl_noise=0.3)
    fast = solve(spec, (9, 8, 10), 0, impl_nodes=4)
    ref = solve(spec, (9, 8, 10), 0, impl_nodes=4, method="reference")
    scale = np.abs(ref.v0).max()
    assert np.abs(fast.v0 - ref.v0).max() <= FAST_TOLERANCE * scale
    assert np.abs(fast.w - ref.w).max() <= FAST_TOLERANCE * scale + 1e-5  # w is stored as float32


def test_a_solve_past_its_time_bound_is_refused_before_any_step():
    steps, said = [], []
    with pytest.raises(TooSlow, match="would take about"):
        solve("model4", (200, 200, 200), 50, max_seconds=1800, progress=steps.append, estimate=said.append)
    assert steps == [] and said[0] > 1800
    # the estimate grows with the grid and the nodes
    small, large = [], []
    solve("model3", (9, 9, 9), 0, estimate=small.append)
    with pytest.raises(TooSlow):
        solve("model3", (60, 60, 60), 8, max_seconds=1e-9, estimate=large.append)
    assert 0 < small[0] < large[0]


def test_cli_optimal_refuses_a_solve_of_hours_and_episodes_that_cannot_fit(tmp_path, capsys):
    for extra in (["4", "--grid", "200,200,200", "--nodes", "50"], ["1", "--episodes", "10000000000"]):
        assert main(["optimal", *extra, "--out", str(tmp_path / "opt"), "--quiet"]) == 2
        assert not (tmp_path / "opt").exists()
    err = capsys.readouterr().err
    assert "add --yes" in err and "of memory" in err and "Traceback" not in err


def test_cli_optimal_under_measurement_error_says_certainty_equivalent(tmp_path, capsys):
    out = tmp_path / "opt"
    assert (
        main(
            [
                "optimal",
                "1",
                "--grid",
                "40",
                "--obs-noise",
                "0.2",
                "--episodes",
                "20",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "DP value without measurement error" in text and "certainty-equivalent" in text
    meta = json.loads((out / "optimal.json").read_text())
    assert "certainty-equivalent" in meta["measurement_error"]
    assert "dp_value" not in meta["validation"] and "dp_value_without_measurement_error" in meta["validation"]


def test_gap_by_year_adds_up_to_the_gap_and_vanishes_for_the_optimum(model1_solution):
    from pdgc_core.study.optimum import gap_by_year

    opt = OptimalPolicy(model1_solution)
    spec = opt.spec
    cesc = CEsc([0.52])
    years, summary = gap_by_year(opt, {"Optimal": opt, "CEsc": cesc}, 400, 3)
    s = summary.set_index("policy")
    # the years add up to V_0(s_0) minus the reward, episode by episode, hence on average
    start = opt.value_to_go(start_states(spec, 400, 3), np.zeros(400, dtype=int)).mean()
    reward = simulate(spec, cesc, 400, seed=3).episodes["reward"].mean()
    assert s.loc["CEsc", "gap"] == pytest.approx(start - reward, abs=1e-9)
    assert years[years.policy == "CEsc"]["loss"].sum() == pytest.approx(s.loc["CEsc", "gap"], abs=1e-9)
    # the optimum's own decisions lose nothing in any year (its grid error aside) ...
    own = years[years.policy == "Optimal"]
    assert abs(s.loc["Optimal", "gap"]) < 3 * s.loc["Optimal", "se"] + 0.01
    assert abs(own["loss"].iloc[-1]) < 3 * own["se"].iloc[-1] + 1e-3
    # ... while a constant escapement, which does not sell off in the last year, loses there
    last = years[years.policy == "CEsc"].iloc[-1]
    assert last["loss"] > 10 * last["se"] and s.loc["CEsc", "final_share"] > 0.5


def test_noisy_decision_3d_is_the_best_aim_of_the_expectation_written_out():
    from pdgc_core.core.dynamics import realised_mortality
    from pdgc_core.optimal.kernels import decide_noisy_3d, interp3

    s_i, n = 0.25, 3
    gx, gy, gz = make_grids(make_model("model3"), (8, 9, 8))
    rng = np.random.default_rng(8)
    w = rng.uniform(-5, 5, (8, 9, 8))
    e, we = gauss_hermite(n)
    for x, y, z in rng.uniform(0.2, 1.0, (5, 3)):
        got = decide_noisy_3d(gx, gy, gz, w, x, y, z, True, s_i, e, we)
        best, arg = -np.inf, None
        for a in [*gx[gx < x], x]:
            for b in [*gy[gy < y], y]:
                val = 0.0
                for q in range(n):
                    for r in range(n):
                        rx, ry = (
                            realised_mortality(1 - a / x, s_i, e[q]),
                            realised_mortality(1 - b / y, s_i, e[r]),
                        )
                        post = interp3(gx, gy, gz, w, x * (1 - rx), y * (1 - ry), z)
                        val += we[q] * we[r] * (x * rx + y * ry + post)
                if val > best:
                    best, arg = val, (a, b)
        assert got == pytest.approx(arg, abs=1e-12)
