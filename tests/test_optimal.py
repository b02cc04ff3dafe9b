"""The optimal policy by dynamic programming: transition, known optima, values, files, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pdgc_core.cli import main
from pdgc_core.dynamics import flags_of, growth_parts, param_table, step
from pdgc_core.models import make_model
from pdgc_core.optimal import OptimalPolicy, solve
from pdgc_core.optimal.kernels import below
from pdgc_core.optimal.validate import start_states, start_value
from pdgc_core.policies import CEsc, parse_policy
from pdgc_core.simulate import rollout, simulate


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
