"""Gaussian-process smoothing, shipped policies, policy kinds and the RL commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.core.models import make_model
from pdgc_core.rl import AgentPolicy, GPPolicy, fit_gp, load_pretrained
from pdgc_core.rl.gp import PREDICT_ROWS, SINGLE_POINTS, grids, popular_window
from pdgc_core.strategies.policies import parse_policy
from pdgc_core.study.profiles import get_profile

MODELS = ["model1", "model2", "model3", "model4"]


def smooth(x):
    return 0.3 + 0.2 * np.sin(3 * x)


def test_gp_reproduces_a_smooth_function_and_round_trips(tmp_path):
    spec = make_model("model1")
    x = np.linspace(0, 1, 41)[:, None]
    gp = GPPolicy.fit(spec, x, smooth(x))
    between = np.linspace(0.01, 0.99, 57)[:, None]
    assert np.max(np.abs(gp(between) - smooth(between))) < 5e-3
    gp.save(tmp_path)
    again = GPPolicy.load(tmp_path)
    assert np.max(np.abs(again(between) - gp(between))) < 1e-10
    assert again.label == "PPO+GP"


def test_gp_actions_are_clipped_to_valid_mortality():
    spec = make_model("model1")
    x = np.linspace(0, 1, 21)[:, None]
    gp = GPPolicy.fit(spec, x, 3 * x - 1, restarts=0)  # targets from -1 to 2
    m = gp(np.linspace(0, 1, 50)[:, None])
    assert m.min() == 0.0 and m.max() == 1.0


def test_popular_window_is_narrowest_with_70_percent():
    values = np.concatenate([np.linspace(0.4, 0.5, 80), [0.0, 0.9] * 10])
    lo, hi = popular_window(values)
    # 70 of the 100 values: 70 neighbours of the dense cluster, nothing narrower exists
    assert hi - lo == pytest.approx(0.1 * 69 / 79) and 0.4 <= lo < hi <= 0.5
    assert np.mean((values >= lo) & (values <= hi)) >= 0.7


def test_grids_follow_app_c():
    spec = make_model("model3")
    windows = {"X": (0.3, 0.5), "Y": (0.2, 0.4), "Z": (0.1, 0.2)}
    pts, names = grids(spec, windows)
    assert pts.shape == (3 * 51 * 25, 3)
    gx = pts[names == "G_X"]
    assert np.array_equal(np.unique(gx[:, 0]), np.linspace(0, 1, 51))
    assert np.allclose(np.unique(gx[:, 1]), np.linspace(0.2, 0.4, 5))
    assert np.allclose(np.unique(gx[:, 2]), np.linspace(0.1, 0.2, 5))
    one, _ = grids(make_model("model1"), {})
    assert np.array_equal(one[:, 0], np.linspace(0, 1, SINGLE_POINTS))
    study, _ = grids(make_model("model1"), {}, n_single=101)
    assert np.array_equal(study[:, 0], np.linspace(0, 1, 101))


def test_fit_gp_smooths_a_policy_and_tabulates_scatter(tmp_path):
    class Ramp:
        label = "ramp"

        def __call__(self, pop):
            return np.clip(0.5 * pop[..., :1], 0, 1)

    gp, scatter = fit_gp("model1", Ramp(), seed=0, n_episodes=20, n_single=41)
    assert list(scatter.columns) == ["grid", "X", "M_X", "M_X_gp"]
    assert len(scatter) == 41
    assert np.max(np.abs(scatter["M_X_gp"] - scatter["M_X"])) < 1e-2
    lo, hi = gp.metadata["windows"]["X"]
    assert 0 < lo < hi < 1.5
    gp.save(tmp_path, scatter=scatter)
    meta = json.loads((tmp_path / "gp.json").read_text())
    assert meta["format"] == "pdgc-gp-2" and meta["model"] == "model1" and len(meta["thetas"]) == 1


def test_gp_load_refuses_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        GPPolicy.load(tmp_path)
    (tmp_path / "gp.json").write_text(
        json.dumps({"format": "pdgc-gp-1", "model": "model1", "thetas": [[0.0, 0.0, 0.0]]})
    )
    (tmp_path / "gp.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="cannot read"):
        GPPolicy.load(tmp_path)


@pytest.mark.parametrize("model", MODELS)
def test_pretrained_policies_load_and_act(model):
    spec = make_model(model)
    pop = np.random.default_rng(0).uniform(0, 1, (7, spec.n_species))
    for kind, label in (("ppo", "PPO"), ("gp", "PPO+GP")):
        policy = parse_policy(f"{kind}:pretrained", model)
        assert policy.label == label
        m = policy(pop)
        assert m.shape == (7, spec.n_harvested) and np.all((m >= 0) & (m <= 1))
    meta = load_pretrained(model, "ppo").metadata
    assert meta["preset"] == "default" and meta["command"].startswith(f"pdgc train {model}")
    assert meta["target_steps"] == get_profile("paper-retrain").train_steps[model]  # the profile's budget


def test_policy_kinds_refuse_wrong_model_and_missing_folder(tmp_path):
    with pytest.raises(ValueError, match="trained on Model 1"):
        parse_policy(f"ppo:{_folder('model1')}", "model2")
    with pytest.raises(FileNotFoundError):
        parse_policy(f"ppo:{tmp_path}", "model1")
    with pytest.raises(ValueError, match="needs a folder"):
        parse_policy("gp:", "model1")
    with pytest.raises(ValueError, match="base Models"):
        load_pretrained(make_model("model3", "KFLUC"))


def _folder(model):
    from pdgc_core.rl.pretrained import pretrained_dir

    return pretrained_dir(model, "ppo")


def test_cli_train_and_smooth(tmp_path, capsys):
    cli = pytest.importorskip("pdgc_core.cli")
    out = tmp_path / "m1"
    assert cli.main(["train", "model1", "--steps", "4096", "--out", str(out), "--quiet"]) == 0
    assert AgentPolicy.load(out).metadata["command"].startswith("pdgc ")
    assert cli.main(["smooth", "model1", "--ppo", str(out), "--out", str(tmp_path / "gp")]) == 0
    assert GPPolicy.load(tmp_path / "gp").label == "PPO+GP"
    assert cli.main(["train", "model1", "--steps", "10", "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_loading_a_gp_does_not_refit(monkeypatch):
    from sklearn.gaussian_process import GaussianProcessRegressor

    def refuse(*args, **kwargs):
        raise AssertionError("loading refitted the GP")

    monkeypatch.setattr(GaussianProcessRegressor, "fit", refuse)
    for model in MODELS:
        gp = load_pretrained(model, "gp")
        assert gp(np.full((2, gp.spec.n_species), 0.5)).shape == (2, gp.spec.n_harvested)


def test_stored_weights_predict_exactly_as_a_refit(tmp_path):
    """Weights saved and loaded on this machine: bit for bit what a refit here gives."""
    spec = make_model("model2")
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 1, (40, 3))
    fitted = GPPolicy.fit(spec, x, 0.3 + 0.1 * np.sin(3 * x[:, :1]), restarts=0)
    fitted.save(tmp_path)
    saved = GPPolicy.load(tmp_path)
    refit = GPPolicy(spec, saved.inputs, saved.targets, saved.thetas)  # weights from sklearn's fit
    pop = rng.uniform(0, 1.5, (500, spec.n_species))
    assert np.array_equal(saved(pop), refit(pop))
    assert np.array_equal(saved.alphas, refit.alphas)
    _assert_predicts_as_sklearn(saved, pop)


# Shipped weights were computed on another CPU: BLAS sums (the Cholesky solve of up to 3825
# points) differ there in the last bits. Measured here against the shipped folders: actions
# (mortalities in [0, 1]) differ by at most 2.6e-12 (Models 2-4; Model 1 6e-15, also with
# OPENBLAS_CORETYPE=Haswell/Sandybridge/Prescott and 1 or 2 threads), weights by 6e-11 of
# their largest. The bounds leave over two orders of magnitude for other CPUs and stay far
# below anything a reward can see.
SHIPPED_ACTION_ATOL = 1e-9
SHIPPED_WEIGHT_RTOL = 1e-8  # of the largest weight: weights reach 1e3 where actions are small


@pytest.mark.parametrize("model", MODELS)
def test_shipped_weights_predict_as_a_refit_here(model):
    saved = load_pretrained(model, "gp")  # the shipped folder, converted without refitting
    refit = GPPolicy(saved.spec, saved.inputs, saved.targets, saved.thetas)
    pop = np.random.default_rng(1).uniform(0, 1.5, (500, saved.spec.n_species))
    np.testing.assert_allclose(saved(pop), refit(pop), rtol=0, atol=SHIPPED_ACTION_ATOL)
    scale = np.abs(saved.alphas).max()
    np.testing.assert_allclose(saved.alphas, refit.alphas, rtol=0, atol=SHIPPED_WEIGHT_RTOL * scale)
    _assert_predicts_as_sklearn(refit, pop)  # both computed here: exactly


def _assert_predicts_as_sklearn(policy: GPPolicy, pop: np.ndarray) -> None:
    """``policy`` predicts exactly as sklearn's own predict with its kernels and data, block
    by block: the policy computes :data:`PREDICT_ROWS` states at a time, and a BLAS product's
    last bits depend on the shape of the batch it is given (and on how its threads split it),
    so sklearn gets the same blocks."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    assert len(pop) > PREDICT_ROWS  # more than one block
    for j, kernel in enumerate(policy.kernels_):
        gpr = GaussianProcessRegressor(kernel=kernel, optimizer=None).fit(policy.inputs, policy.targets[:, j])
        blocks = [gpr.predict(pop[s : s + PREDICT_ROWS]) for s in range(0, len(pop), PREDICT_ROWS)]
        assert np.array_equal(np.clip(np.concatenate(blocks), 0, 1), policy(pop)[:, j])
