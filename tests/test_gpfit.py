"""The fast GP hyperparameter search against exact likelihoods and sklearn's own fit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from sklearn.gaussian_process import GaussianProcessRegressor

pytest.importorskip("stable_baselines3")

from pdgc_core.core.models import make_model
from pdgc_core.rl import gpfit
from pdgc_core.rl.gp import GPPolicy, grids, study_kernel

WINDOWS = {"X": (0.2, 0.5), "Y": (0.1, 0.4), "Z": (0.05, 0.3)}


def policy_like(points: np.ndarray) -> np.ndarray:
    """A smooth mortality with a steep rise, as PPO policies have, clipped to [0, 1]."""
    x, y, z = points.T
    m_x = 0.6 / (1 + np.exp(-12 * (x - 0.45))) + 0.1 * y - 0.05 * z
    m_y = 0.3 + 0.25 * np.sin(4 * y) * (0.5 + x)
    return np.clip(np.stack([m_x, m_y], axis=1), 0, 1)


def test_kronecker_likelihood_equals_the_dense_one_with_its_gradient():
    rng = np.random.default_rng(3)
    axes = [np.linspace(0, 1, 7), np.linspace(0.2, 0.6, 3), np.array([0.1, 0.3])]
    pts = np.stack([a.ravel() for a in np.meshgrid(*axes, indexing="ij")], axis=1)
    shuffle = rng.permutation(len(pts))
    pts = pts[shuffle]
    y = np.sin(3 * pts[:, 0]) + pts[:, 1] * pts[:, 2]
    found = gpfit.cartesian_axes(pts)
    assert found is not None
    got_axes, order = found
    assert all(np.array_equal(a, b) for a, b in zip(got_axes, axes, strict=True))
    block = gpfit._KronBlock(got_axes, y[order])
    d2 = cdist(pts, pts, "sqeuclidean")
    for theta in (np.log([0.5, 0.3, 1e-3]), np.log([2.0, 0.05, 0.1])):
        f, g = block.nll(theta)
        assert f == pytest.approx(gpfit.dense_nll(theta, d2, y, gradient=False), rel=1e-9)
        _, g_dense = gpfit.dense_nll(theta, d2, y)
        step = 1e-6
        numeric = [(block.nll(theta + e)[0] - block.nll(theta - e)[0]) / (2 * step) for e in np.eye(3) * step]
        assert np.allclose(g, numeric, rtol=1e-4, atol=1e-4)
        assert np.allclose(g, g_dense, rtol=1e-6, atol=1e-6)
    # sklearn computes the same likelihood
    kernel = study_kernel().clone_with_theta(np.log([0.5, 0.3, 1e-3]))
    gpr = GaussianProcessRegressor(kernel=kernel, optimizer=None).fit(pts, y)
    assert -gpr.log_marginal_likelihood_value_ == pytest.approx(block.nll(np.log([0.5, 0.3, 1e-3]))[0])


def test_points_that_are_no_grid_are_recognised():
    pts = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    assert gpfit.cartesian_axes(pts) is None


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_fast_fit_predicts_as_sklearns_full_fit_within_a_hundredth():
    spec = make_model("model4")
    points, names = grids(spec, WINDOWS, n_axis=15, n_window=3)
    actions = policy_like(points)
    fast = GPPolicy.fit(spec, points, actions, groups=names)  # default: dense search (few points)
    kron = [gpfit.fit_theta(points, actions[:, j], names, dense_max=0) for j in range(2)]
    for j in range(2):
        reference = GaussianProcessRegressor(kernel=study_kernel(), random_state=0).fit(points, actions[:, j])
        ref = np.clip(reference.predict(points), 0, 1)
        assert np.abs(fast(points)[:, j] - ref).max() < 0.01
        k = study_kernel().clone_with_theta(kron[j])
        via_kron = np.clip(
            GaussianProcessRegressor(kernel=k, optimizer=None).fit(points, actions[:, j]).predict(points),
            0,
            1,
        )
        assert np.abs(via_kron - ref).max() < 0.01
        # the policy predicts what sklearn predicts with the fitted hyperparameters
        k = study_kernel().clone_with_theta(fast.thetas[j])
        same = GaussianProcessRegressor(kernel=k, optimizer=None).fit(points, actions[:, j])
        assert np.allclose(fast(points)[:, j], np.clip(same.predict(points), 0, 1), atol=1e-12)
