"""When the model is wrong: every strategy on the committed stability sets, on the sweep's own
episodes; rows the same on local workers and a two-node Ray cluster; reruns skip; the summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

from pdgc_core.rl import TrainSettings, get_preset, train
from pdgc_core.rl.gp import fit_gp
from pdgc_core.study.sweeps.robust import (
    RobustSettings,
    load_robust,
    robust_agent_dir,
    robust_sweep,
    summarise_robust,
)
from pdgc_core.utils.runner import load_rows

HERE = Path(__file__).parent
ROOT = HERE.parent
COMMITTED = ROOT / "figures" / "stability-full"
STRENGTHS = (0.04, 0.2)
TINY = get_preset("default", n_envs=4, n_steps=32, batch_size=64, n_epochs=2)


def _stable(rows: list[dict]) -> list[dict]:
    return [
        {k: v for k, v in r.items() if "seconds" not in k and k not in ("host", "checksum")} for r in rows
    ]


@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    """Tiny robust agents (and their GP smoothing) at the two strengths."""
    base = tmp_path_factory.mktemp("agents")
    for s in STRENGTHS:
        folder = robust_agent_dir(s, base)
        result = train(
            "model4",
            TrainSettings(256, 0, TINY, randomise=s, eval_every=128, eval_episodes=5),
            folder / "ppo",
        )
        gp, _ = fit_gp("model4", result.policy, seed=0, n_episodes=10, n_axis=5, n_window=2)
        gp.save(folder / "gp")
    return base


@pytest.fixture(scope="module")
def local_rows(agents, tmp_path_factory):
    out = tmp_path_factory.mktemp("robust") / "local"
    settings = RobustSettings(agents=str(agents))
    report = robust_sweep(out, COMMITTED, settings, STRENGTHS, n_sets=2, workers=1, progress=False)
    assert report.ok, report.failed
    assert len(report.done) == 4
    return out


def test_rows_rescore_the_sweeps_own_episodes(local_rows):
    rows = load_rows(local_rows)
    assert [(r["sigma_param"], r["set"]) for r in rows] == [(s, j) for s in STRENGTHS for j in (0, 1)]
    for r in rows:
        committed = json.loads((COMMITTED / f"{r['key']}.json").read_text())
        # per-set CEsc from the escapements the sweep recorded, on its episodes: its very score
        assert r["CEsc"] == pytest.approx(committed["CEsc"], abs=1e-9)
        assert r["CEsc_survival"] == committed["CEsc_survival"]
        assert r["set_PPO"] == committed["PPO"] and r["run_seed"] == committed["run_seed"]
        for label in ("CEsc0", "CMort0", "PPO0", "PPO0+GP", "robust", "robust+GP"):
            assert r[f"{label}_ci_low"] <= r[label] <= r[f"{label}_ci_high"]
            assert r[f"diff_{label}"] == pytest.approx(r[label] - r["CEsc"])
        assert r["diff_robust_vs_PPO0"] == pytest.approx(r["robust"] - r["PPO0"])


def test_nominal_rules_are_the_papers_tuned_ones():
    tuned = json.loads((ROOT / "figures" / "tuned_policies.json").read_text())
    assert tuned["profile"] == "paper"
    m4 = tuned["models"]["model4"]
    assert RobustSettings().cesc == tuple(m4["cesc"]["best"]) and RobustSettings().cmort == tuple(
        m4["cmort"]["best"]
    )
    seeds = json.loads((ROOT / "pdgc_core" / "pretrained" / "model4" / "seeds.json").read_text())
    assert RobustSettings().ppo_seed == seeds["default"]


def test_rerun_skips_finished_rows_and_redoes_edited_ones(agents, local_rows, tmp_path):
    settings = RobustSettings(agents=str(agents))
    report = robust_sweep(local_rows, COMMITTED, settings, STRENGTHS, n_sets=2, workers=1, progress=False)
    assert sorted(report.skipped) == sorted(r["key"] for r in load_rows(local_rows)) and not report.done
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in local_rows.glob("*.json"):
        copy.joinpath(p.name).write_bytes(p.read_bytes())
    edited = copy / "sigma0.0400_set001.json"
    row = json.loads(edited.read_text())
    edited.write_text(json.dumps({**row, "robust": row["robust"] + 1}))
    report = robust_sweep(copy, COMMITTED, settings, STRENGTHS, n_sets=2, workers=1, progress=False)
    assert report.done == ["sigma0.0400_set001"] and "checksum" in report.redone["sigma0.0400_set001"]
    assert _stable(load_rows(copy)) == _stable(load_rows(local_rows))
    with pytest.raises(ValueError, match="other settings"):
        robust_sweep(copy, COMMITTED, RobustSettings(agents=str(agents), ppo_seed=0), STRENGTHS, n_sets=1)
    with pytest.raises(ValueError, match="no robust agent"):
        robust_sweep(tmp_path / "x", COMMITTED, RobustSettings(agents=str(tmp_path)), STRENGTHS, n_sets=1)


def test_ray_cluster_rows_equal_local_rows(agents, local_rows, tmp_path):
    from raycluster import run_on_cluster

    out = tmp_path / "ray"
    run_on_cluster(
        f"""
        from pdgc_core.study.sweeps.robust import RobustSettings, robust_sweep
        report = robust_sweep({str(out)!r}, {str(COMMITTED)!r}, RobustSettings(agents={str(agents)!r}),
                              {STRENGTHS!r}, n_sets=2, backend="ray", address=ADDRESS, progress=False)
        assert report.ok, report.failed
        """,
        tmp_path,
        extra_path=f"{ROOT}:{HERE}",
    )
    assert _stable(load_rows(out)) == _stable(load_rows(local_rows))


def test_summary_on_known_numbers():
    labels = ("CEsc", "CEsc0", "CMort0", "PPO0", "PPO0+GP", "robust", "robust+GP")
    rows = []
    for j, (cesc, ppo0, robust, set_ppo, alive) in enumerate([(10, 12, 16, 20, 1.0), (20, 18, 26, 30, 0.0)]):
        row = {"sigma_param": 0.1, "set": j, "set_PPO": set_ppo, "set_PPO+GP": set_ppo}
        for label in labels:
            row[label] = {"CEsc": cesc, "PPO0": ppo0, "robust": robust}.get(label, cesc)
            row[f"{label}_survival"] = 1.0 if label in ("CEsc", "robust", "robust+GP") else alive
        rows.append(row)
    s = summarise_robust(pd.DataFrame(rows)).iloc[0]
    assert s["sets"] == 2 and s["robust_mean"] == 21 and s["robust_minus_CEsc_mean"] == 6
    assert s["robust_vs_PPO0"] == 6 and s["robust_vs_CEsc0"] == 6
    assert s["share_kept"] == pytest.approx(6 / 10)  # (robust - CEsc) / (per-set PPO - CEsc)
    assert s["all_misapplied_collapse"] == 1 and s["robust_survives_there"] == 1.0
    assert s["robust_vs_PPO0_ci_low"] <= 6 <= s["robust_vs_PPO0_ci_high"]
    assert np.isclose(s["PPO0_sd"], np.std([12, 18], ddof=1))


def test_cli_runs_resumes_and_summarises(agents, local_rows, tmp_path, capsys):
    from pdgc_core.cli import main

    out = tmp_path / "cli"
    args = [
        "robust",
        "--out",
        str(out),
        "--agents",
        str(agents),
        "--strengths",
        "0.04",
        "--sets",
        "1",
        "--quiet",
    ]
    assert main(args) == 0
    assert "1 done" in capsys.readouterr().out
    assert _stable(load_rows(out)) == _stable(load_rows(local_rows)[:1])
    assert main(args) == 0 and "0 done, 1 already there" in capsys.readouterr().out
    figures = tmp_path / "figs"
    assert main(["robust", "--summarise", str(out), "--figures", str(figures), "--name", "t"]) == 0
    assert "share_kept" in capsys.readouterr().out
    for name in (
        "table_robust_t.csv",
        "fig_model4_robust_t.png",
        "fig_model4_robust_t.pdf",
        "robust_rows_t.csv",
    ):
        assert (figures / name).is_file(), name


@pytest.mark.parametrize(
    "args, needle",
    [
        (["robust", "--sets", "1"], "give --out"),
        (["robust", "--summarise", "{tmp}", "--sets", "1"], "drop --sets"),
        (["robust", "--summarise", "{tmp}"], "not a robust sweep folder"),
        (["robust", "--out", "{tmp}/o", "--address", "auto"], "--address is for --backend ray"),
        (["robust", "--out", "{tmp}/o", "--stability", "{tmp}/none"], "not a folder of stability rows"),
        (["robust", "--out", str(COMMITTED)], "another folder than --stability"),
        (["train", "model4", "--steps", "10", "--out", "{tmp}/t", "--curriculum"], "give it too"),
    ],
)
def test_cli_refuses_bad_input_in_one_line(args, needle, tmp_path, capsys):
    from pdgc_core.cli import main

    assert main([a.replace("{tmp}", str(tmp_path)) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdgc: error:") and needle in err and len(err.strip().splitlines()) == 1


def test_the_shipped_robust_agents_are_where_the_evaluation_looks():
    from pdgc_core.study.sweeps.robust import ROBUST_DIR

    assert sorted(p.name for p in ROBUST_DIR.iterdir()) == [
        f"sigma{s:.2f}" for s in (0.04, 0.08, 0.12, 0.16, 0.2)
    ]


def test_a_learners_folders_converged_agents_are_scored_on_the_same_episodes(agents, tmp_path):
    """The converged strategies, given here by the very agents of the other columns (the
    shipped nominal PPO and the tiny robust agents), score exactly as those columns do."""
    import shutil

    from pdgc_core.rl.pretrained import PRETRAINED_DIR

    learners = tmp_path / "learners" / "agents"
    for s in STRENGTHS:
        for tail in ("", "-curriculum"):
            shutil.copytree(
                robust_agent_dir(s, agents) / "ppo", learners / f"model4_ppo-robust{s:.2f}{tail}_s0"
            )
    shutil.copytree(PRETRAINED_DIR / "model4" / "seed1" / "ppo", learners / "model4_ppo_s0")
    settings = RobustSettings(agents=str(agents), learners=str(tmp_path / "learners"), learner_seeds=1)
    out = tmp_path / "rows"
    report = robust_sweep(out, COMMITTED, settings, STRENGTHS, n_sets=1, workers=1, progress=False)
    assert report.ok, report.failed
    for r in load_rows(out):
        assert r["PPOc"] == r["PPO0"] and r["robustc"] == r["robust"] == r["robustc_curriculum"]
        assert r["PPOc_seeds"] == [r["PPO0"]]
        assert r["diff_robustc_vs_PPOc"] == pytest.approx(r["robust"] - r["PPO0"], abs=1e-9)
        assert r["diff_PPOc_vs_CEsc0"] == pytest.approx(r["PPO0"] - r["CEsc0"], abs=1e-9)
    table, _ = load_robust(out)
    summary = summarise_robust(table)
    assert np.allclose(summary["robustc_vs_PPOc"], summary["robust_vs_PPO0"], rtol=0, atol=1e-9)
    shutil.rmtree(learners / "model4_ppo_s0")
    with pytest.raises(ValueError, match="lacks 1 agent"):
        robust_sweep(tmp_path / "x", COMMITTED, settings, STRENGTHS, n_sets=1, workers=1, progress=False)


def test_convergence_counts_each_strategys_agents_of_the_wanted_seeds():
    from pdgc_core.study.sweeps.robust import learned_convergence

    rows = [
        ("model4", "ppo", 0, True),
        ("model4", "ppo", 1, False),
        ("model4", "ppo", 2, True),  # a seed beyond the two wanted
        ("model3", "ppo", 0, True),  # another model
        ("model4", "ppo-robust0.04", 0, True),
        ("model4", "ppo-robust0.04", 1, True),
        ("model4", "ppo-robust0.04-curriculum", 0, False),
        ("model4", "ppo-robust0.20", 0, True),
    ]
    learners = pd.DataFrame(rows, columns=["model", "variant", "seed", "converged"])
    got = learned_convergence(learners, [0.04, 0.2], seeds=2).set_index("sigma_param")
    assert got.loc[0.04, "PPOc_agents"] == 2 and got.loc[0.04, "PPOc_converged"] == 1
    assert got.loc[0.04, "robustc_agents"] == 2 and got.loc[0.04, "robustc_converged"] == 2
    curriculum = got.loc[0.04, ["robustc_curriculum_agents", "robustc_curriculum_converged"]]
    assert curriculum.tolist() == [1, 0]
    assert got.loc[0.2, "robustc_agents"] == 1 and got.loc[0.2, "robustc_curriculum_agents"] == 0


def test_the_converged_table_holds_the_summarys_numbers_and_the_counts():
    from pdgc_core.publish.sweeps.robust import converged_table

    labels = ("CEsc", "CEsc0", "CMort0", "PPO0", "PPO0+GP", "robust", "robust+GP")
    rows = []
    for sigma in (0.04, 0.2):
        for j, (ppoc, robc) in enumerate([(50.0, 51.0), (40.0, 43.0)]):
            row = {"sigma_param": sigma, "set": j, "set_PPO": 45.0, "set_PPO+GP": 45.0}
            row |= {label: 30.0 + j for label in labels} | {f"{k}_survival": 1.0 for k in labels}
            row |= {"PPOc": ppoc, "robustc": robc, "robustc_curriculum": ppoc - 1}
            rows.append(row)
    summary = summarise_robust(pd.DataFrame(rows))
    counts = pd.DataFrame({"sigma_param": [0.04, 0.2], "PPOc_agents": [3, 3], "PPOc_converged": [3, 3]})
    table = converged_table(summary, counts)
    assert table["robustc_vs_PPOc"].tolist() == [2.0, 2.0]  # (1 + 3) / 2 per strength
    assert table["robustc_curriculum_vs_PPOc"].tolist() == [-1.0, -1.0]
    assert table["robustc_vs_CEsc0_ci_low"].le(table["robustc_vs_CEsc0"]).all()
    assert table["PPOc_converged"].tolist() == [3, 3] and table["robustc_mean"].tolist() == [47.0, 47.0]
