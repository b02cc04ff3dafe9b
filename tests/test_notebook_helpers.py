"""Profiles, the notebook runner's bookkeeping and the helpers the notebooks call."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from pdgc_core import CEsc, make_model
from pdgc_core.publish.reproduce import EXPECTED_OUTPUTS, expected_files, notebook_paths, reproduce
from pdgc_core.rl.projections import policy_on_grid, projection_grid
from pdgc_core.study import classical as tuned
from pdgc_core.study.agents import agent_dir, ensure_agent
from pdgc_core.study.model_tables import mdp_table, model_table
from pdgc_core.study.profiles import PROFILES, get_profile
from pdgc_core.study.results import cmort_tradeoff
from pdgc_core.utils.paths import output_dir


def test_profiles_grow_from_smoke_to_paper():
    smoke, quick, paper = (get_profile(n) for n in ("smoke", "quick", "paper-retrain"))
    assert smoke.eval_episodes < quick.eval_episodes <= paper.eval_episodes == 100
    assert paper.grid is None and paper.tune_episodes == 100 and paper.train
    assert not smoke.train and not quick.train
    assert set(paper.train_steps) == {"model1", "model2", "model3", "model4"}
    assert smoke.stability.sets <= quick.stability.sets < paper.stability.sets
    assert smoke.optimal.episodes < paper.optimal.episodes


def test_the_paper_profile_is_the_retrain_profile_on_shipped_agents_and_committed_rows():
    from pdgc_core.study.sweeps.stability import sweep_settings, task_key
    from pdgc_core.utils.paths import repo_root

    paper, retrain = get_profile("paper"), get_profile("paper-retrain")
    assert not paper.train and retrain.train and retrain.stability.rows is None
    same = replace(paper, name=retrain.name, description=retrain.description, train=True)
    assert replace(same, stability=retrain.stability) == retrain
    # the committed rows are the profile's own settings: a paper run reads them, trains nothing
    stab = paper.stability
    recorded = sweep_settings(repo_root() / stab.rows)
    assert recorded["train_steps"] == stab.train_steps and recorded["tune_grid"] == stab.grid
    assert (recorded["gp_axis"], recorded["gp_window"]) == (stab.gp_axis, stab.gp_window)
    assert recorded["eval_episodes"] == paper.eval_episodes
    assert recorded["tune_episodes"] == paper.tune_episodes and recorded["preset"] == paper.rl_preset
    keys = {p.stem for p in (repo_root() / stab.rows).glob("*.json") if not p.name.startswith("_")}
    assert keys == {task_key(sigma, i) for sigma in stab.sigmas for i in range(stab.sets)}


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown profile 'fast'.*smoke, quick, paper, paper-retrain"):
        get_profile("fast")
    assert get_profile(" Paper ") is PROFILES["paper"]


def test_expected_outputs_are_figures_in_pairs_and_tables_in_pairs():
    for notebook in EXPECTED_OUTPUTS:
        files = expected_files(notebook)
        stems = {f.rsplit(".", 1)[0]: set() for f in files}
        for f in files:
            stem, ext = f.rsplit(".", 1)
            stems[stem].add(ext)
        for stem, exts in stems.items():
            if stem.startswith("fig_"):
                assert exts == {"png", "pdf"}, stem
            elif stem.startswith("table_"):
                assert exts == {"csv", "tex"}, stem
    with pytest.raises(ValueError, match="unknown notebook"):
        expected_files("06_nothing")


def test_notebook_selection_by_number_and_name():
    assert [p.stem for p in notebook_paths(["05"])] == ["05_results"]
    assert [p.stem for p in notebook_paths(["models", "01"])] == ["01_classical_management", "02_models"]
    with pytest.raises(ValueError, match="no notebook matches 'zzz'"):
        notebook_paths(["zzz"])


def test_reproduce_rejects_bad_profile_and_seed(tmp_path):
    with pytest.raises(ValueError, match="unknown profile"):
        reproduce("huge", build=tmp_path)
    with pytest.raises(ValueError, match="seed"):
        reproduce("smoke", -1, build=tmp_path)


def test_projection_grid_varies_one_species_over_the_unit_interval():
    pytest.importorskip("pdgc_core.rl.gp")
    spec = make_model("model4")
    grid = projection_grid(spec, {"X": (0.2, 0.4), "Y": (0.3, 0.5), "Z": (0.1, 0.2)})
    gx = grid[grid["axis"] == "X"]
    assert len(gx) == 51 * 5 * 5 and set(grid["axis"]) == {"X", "Y", "Z"}
    assert gx["X"].min() == 0 and gx["X"].max() == 1
    assert gx["Y"].between(0.3, 0.5).all() and gx["Z"].between(0.1, 0.2).all()


def test_policy_on_grid_gives_cesc_its_known_shape():
    spec = make_model("model4")
    x = np.linspace(0, 1, 11)
    grid = pd.DataFrame({"axis": "X", "X": x, "Y": 0.4, "Z": 0.3})
    values = policy_on_grid(spec, CEsc([0.5, 0.5], harvested=(0, 1)), grid)
    assert np.allclose(values["M_X"], np.where(x > 0.5, 1 - 0.5 / np.maximum(x, 1e-12), 0))
    assert np.allclose(values["M_Y"], 0)  # Y = 0.4 is below its escapement


def test_tuned_policies_are_saved_and_reused(tmp_path, monkeypatch):
    first = tuned.tuned_policies("smoke", 0, tmp_path, models=["model1"])
    saved = json.loads((tmp_path / tuned.TUNED_FILE).read_text())
    assert (
        saved["profile"] == "smoke" and saved["models"]["model1"]["cesc"]["best"] == first["model1"]["cesc"]
    )

    def no_tuning(*args, **kwargs):
        raise AssertionError("should have read the saved values")

    monkeypatch.setattr(tuned, "tune_all", no_tuning)
    assert tuned.tuned_policies("smoke", 0, tmp_path, models=["model1"]) == first


def test_figures_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("PDGC_FIGURES", str(tmp_path / "env_figs"))
    assert output_dir() == tmp_path / "env_figs"
    assert output_dir(tmp_path / "arg") == tmp_path / "arg"


def test_cmort_tradeoff_loses_survival_as_mortality_rises():
    spec = make_model("model4")
    table = cmort_tradeoff(
        spec,
        tuned.classical_policies(spec, {"cmort": [0.3, 0.3], "cesc": [0.4, 0.4]})["CMort"],
        (0.5, 1.0),
        30,
        0,
    )
    assert table["survival"].iloc[0] >= table["survival"].iloc[1]
    assert list(table["fraction"]) == [0.5, 1.0]


def test_mdp_and_model_tables_have_one_row_per_model():
    assert len(mdp_table()) == 4 and len(model_table()) == 4
    assert list(model_table()["Harvested"]) == ["X", "X", "X and Y", "X and Y"]


def test_an_agent_trained_with_other_hyperparameters_is_not_reused(tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl import get_preset

    prof = replace(PROFILES["smoke"], train=True, train_steps={"model1": 2048})
    folder = agent_dir("model1", prof, tmp_path, seed=0)
    stale_gp = folder.parent / "gp"
    folder.mkdir(parents=True)
    stale_gp.mkdir()
    (stale_gp / "gp.json").write_text("{}")
    old = {**get_preset("default").to_dict(), "learning_rate": 1.0}
    (folder / "policy.json").write_text(json.dumps({"hyperparameters": old, "total_steps": 10**9}))
    ensure_agent("model1", prof, seed=0, runs=tmp_path)
    meta = json.loads((folder / "agent.json").read_text())  # trained again, in the one format
    assert not (folder / "policy.json").exists()
    assert meta["hyperparameters"] == json.loads(json.dumps(get_preset("default").to_dict()))
    assert meta["total_steps"] >= 2048
    assert not stale_gp.exists()


def test_a_first_format_agent_short_of_the_budget_is_trained_afresh_in_the_one_format(tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl import get_preset

    prof = replace(PROFILES["smoke"], train=True, train_steps={"model1": 2048})
    folder = agent_dir("model1", prof, tmp_path, seed=0)
    (folder / "checkpoints").mkdir(parents=True)
    first = {"format": "pdgc-ppo-1", "hyperparameters": get_preset("default").to_dict(), "total_steps": 1}
    (folder / "policy.json").write_text(json.dumps(first))
    ensure_agent("model1", prof, seed=0, runs=tmp_path)
    assert json.loads((folder / "agent.json").read_text())["total_steps"] >= 2048
    assert not (folder / "policy.json").exists()


def test_loading_a_trained_agent_reads_its_policy_json_once(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    import importlib
    import shutil
    from dataclasses import replace
    from pathlib import Path

    from pdgc_core.rl.filenames import PPO_META
    from pdgc_core.rl.pretrained import pretrained_dir
    from pdgc_core.study.agents import rl_policies

    prof = replace(PROFILES["paper-retrain"], train_steps={"model1": 400_000})
    folder = agent_dir("model1", prof, tmp_path, seed=0)
    for kind in ("ppo", "gp"):  # a finished run of the profile's preset and budget
        shutil.copytree(pretrained_dir("model1", kind, 0), folder.parent / kind)

    def no_training(*args, **kwargs):
        raise AssertionError("the agent is trained already")

    monkeypatch.setattr(importlib.import_module("pdgc_core.rl.train"), "train", no_training)
    reads: list[Path] = []
    read_text = Path.read_text

    def counting(self, *args, **kwargs):
        if self.name == PPO_META:
            reads.append(self)
        return read_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", counting)
    policies, _ = rl_policies("model1", prof, seed=0, runs=tmp_path)
    assert policies["PPO"].metadata["total_steps"] >= 400_000
    assert reads == [folder / PPO_META]


def test_require_rl_stops_with_one_clear_error_where_the_rl_part_is_missing(monkeypatch):
    from pdgc_core.study import agents

    monkeypatch.setattr(agents, "rl_status", lambda: "torch is not installed")
    with pytest.raises(agents.RLUnavailable, match=r"^Notebook 6 needs PPO: torch is not installed; install"):
        agents.require_rl("Notebook 6")
    monkeypatch.setattr(agents, "rl_status", lambda: None)
    assert agents.require_rl("Notebook 6") is None
