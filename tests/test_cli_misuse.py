"""Command-line misuse that used to give a silent wrong answer or a traceback."""

from __future__ import annotations

import argparse
import os
import re

import pytest
from test_misuse import cli_error  # pytest puts tests/ on the path

from pdgc_core import cli


def test_cli_refuses_the_same_policy_twice(capsys):
    err = cli_error(
        capsys, "evaluate", "1", "--policy", "cmort:0.1", "--policy", "cmort:0.1", "--episodes", 3
    )
    assert "cmort:0.1" in err and "more than once" in err


# --- output paths: checked before any work, messages name the path given --------------------------
@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: tmp, "is a folder"),
        (lambda tmp: "/proc/pdgc-test.csv", "cannot write --out '/proc/pdgc-test.csv'"),
        # a FIFO, not /dev/null: code without this check, run as root, replaces /dev/null by a file
        (lambda tmp: _fifo(tmp), "is not a regular file"),
        (lambda tmp: tmp / "no" / "such" / "x.csv", "does not exist"),
        (lambda tmp: _file(tmp) / "x.csv", "data.txt' is a file, not a folder"),
        (lambda tmp: _file(tmp) / "sub" / "x.csv", "data.txt' is a file, not a folder"),
    ],
)
def test_bad_out_paths_are_refused_before_work(capsys, tmp_path, make, needle):
    path = make(tmp_path)
    err = cli_error(capsys, "simulate", "1", "--policy", "cmort:0.1", "--episodes", 3, "--out", path)
    assert needle in err and str(path) in err
    assert ".tmp" not in err


@pytest.mark.parametrize(
    ("size", "needle"),
    [
        (["--grid", "2000,2000,2000"], "2000x2000x2000 grid"),  # 6 TiB of values
        (["--nodes", "1000000"], "1000000 Gauss-Hermite nodes"),  # a 7 TiB companion matrix
    ],
)
def test_optimal_refuses_what_cannot_fit_before_allocating(capsys, tmp_path, size, needle):
    model = "model3" if size[0] == "--grid" else "model1"
    err = cli_error(capsys, "optimal", model, *size, "--episodes", 0, "--out", tmp_path / "opt", "--quiet")
    assert needle in err and "iB of memory" in err and "available" in err
    assert not (tmp_path / "opt").exists()


def _file(folder):
    (folder / "data.txt").touch()
    return folder / "data.txt"


def test_optimal_out_is_a_folder_new_or_empty(capsys, tmp_path):
    out = tmp_path / "opt"
    out.mkdir()  # made beforehand: used to be refused as 'a folder; give a file name'
    argv = [
        "optimal",
        "model1",
        "--grid",
        "41",
        "--nodes",
        "4",
        "--episodes",
        "0",
        "--out",
        str(out),
        "--quiet",
    ]
    assert cli.main(argv) == 0, capsys.readouterr().err
    assert (out / "optimal.json").is_file()
    err = cli_error(capsys, *argv[:-3], "--out", _file(tmp_path), "--quiet")
    assert "exists and is not a folder" in err


def _fifo(folder):
    os.mkfifo(folder / "fifo")
    return folder / "fifo"


@pytest.mark.skipif(os.geteuid() == 0, reason="permissions do not stop root")
def test_unwritable_out_folder(capsys, tmp_path):
    tmp_path.chmod(0o500)
    try:
        err = cli_error(
            capsys, "simulate", "1", "--policy", "cmort:0.1", "--episodes", 3, "--out", tmp_path / "x.csv"
        )
    finally:
        tmp_path.chmod(0o700)
    assert "cannot write --out" in err and str(tmp_path / "x.csv") in err


def test_output_files_follow_the_umask(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        assert (
            cli.main(
                [
                    "simulate",
                    "1",
                    "--policy",
                    "cmort:0.1",
                    "--episodes",
                    "3",
                    "--out",
                    str(tmp_path / "e.csv"),
                ]
            )
            == 0
        )
    finally:
        os.umask(old)
    assert (tmp_path / "e.csv").stat().st_mode & 0o777 == 0o644


# --- train and smooth ----------------------------------------------------------------------------
def test_cli_resume_errors_use_the_command_line_words(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    base = ["train", "model1", "--steps", "512", "--out", str(out), "--quiet", "--eval-episodes", "5"]
    assert cli.main(base) == 0
    capsys.readouterr()
    err = cli_error(capsys, *base)
    assert "--resume" in err and "resume=True" not in err
    err = cli_error(capsys, *base[:1], "model2", *base[2:], "--resume")
    assert "model model1, not model2" in err


def test_train_announces_how_steps_are_rounded(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    assert (
        cli.main(["train", "model1", "--steps", "100", "--out", str(tmp_path / "r"), "--eval-episodes", "3"])
        == 0
    )
    err = capsys.readouterr().err
    assert "--steps 100 trains 8192 steps" in err


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: tmp / "file", "exists and is not a folder"),
        (lambda tmp: "/proc/pdgc-run", "cannot write --out"),
    ],
)
def test_train_and_smooth_check_out_before_work(capsys, tmp_path, make, needle):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "file").write_text("x")
    out = make(tmp_path)
    err = cli_error(capsys, "train", "model1", "--steps", "100", "--out", out, "--quiet")
    assert needle in err and str(out) in err
    err = cli_error(capsys, "smooth", "model1", "--ppo", tmp_path / "ppo", "--out", out, "--quiet")
    assert needle in err and str(out) in err


def test_smooth_refuses_to_overwrite_and_runs_quietly(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl.pretrained import pretrained_dir

    ppo = pretrained_dir("model1", "ppo")
    out = tmp_path / "gp"
    assert (
        cli.main(["smooth", "model1", "--ppo", str(ppo), "--out", str(out), "--quiet", "--episodes", "5"])
        == 0
    )
    text = capsys.readouterr()
    assert "GP fitted" in text.out and text.err == ""
    before = (out / "gp.json").read_text()
    err = cli_error(capsys, "smooth", "model1", "--ppo", ppo, "--out", out, "--quiet", "--episodes", "5")
    assert "already holds a saved GP policy" in err and str(out) in err
    assert (out / "gp.json").read_text() == before
    assert (out / "gp.npz").stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_every_option_has_help():
    missing = []
    for name in cli.COMMANDS:
        try:
            parser = cli.build_parser(name)
        except ValueError:  # an optional dependency is missing
            continue
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        for action in sub.choices[name]._actions:
            if action.option_strings and action.dest != "help" and not action.help:
                missing.append(f"{name} {action.option_strings[0]}")
    assert not missing, f"options without help: {missing}"


def test_reproduce_only_matches_exact_names():
    from pdgc_core.publish.reproduce import notebook_paths

    assert [p.stem for p in notebook_paths(["05"])] == ["05_results"]
    assert [p.stem for p in notebook_paths(["results"])] == ["05_results"]
    assert [p.stem for p in notebook_paths(["05_results"])] == ["05_results"]
    for partial in ("result", "0", "s"):
        with pytest.raises(ValueError, match="no notebook matches"):
            notebook_paths([partial])


def test_smoothing_an_agent_of_another_model_names_the_model(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.rl.gp import fit_gp
    from pdgc_core.rl.pretrained import pretrained_dir

    ppo = pretrained_dir("model1", "ppo")
    err = cli_error(capsys, "smooth", "model3", "--ppo", ppo, "--out", tmp_path / "gp", "--quiet")
    assert f"--ppo {ppo} was trained on Model 1, not Model 3" in err and "pdgc smooth model1" in err
    assert not (tmp_path / "gp").exists()
    with pytest.raises(ValueError, match="trained on Model 1, not Model 3"):
        fit_gp("model3", AgentPolicy.load(ppo), n_episodes=2)


# --- outputs never destroy inputs -----------------------------------------------------------------
def _saved_copies(tmp_path):
    """Copies of the shipped Model 1 PPO, GP and optimal folders, and their bytes."""
    import shutil

    from pdgc_core.rl.pretrained import PRETRAINED_DIR

    m1 = PRETRAINED_DIR / "model1"
    folders = {"ppo": m1 / "seed0" / "ppo", "gp": m1 / "seed0" / "gp", "opt": m1 / "optimal"}
    copies = {k: shutil.copytree(v, tmp_path / k) for k, v in folders.items()}
    return copies, _contents(copies.values())


def _contents(folders):
    return {p: p.read_bytes() for f in folders for p in sorted(f.iterdir())}


OUTPUTS_ONTO_INPUTS = [
    (["evaluate", "1", "--policy", "ppo:{ppo}", "--out", "{ppo}/policy.pt"], "which --policy ppo:"),
    (["simulate", "1", "--policy", "gp:{gp}", "--out", "{gp}/gp.npz"], "may not write over an input"),
    (["train", "1", "--steps", "10", "--out", "{opt}"], "holds a saved pdgc-optimal folder"),
    (["train", "1", "--steps", "10", "--out", "{gp}"], "holds a saved pdgc-gp folder"),
    (["optimal", "1", "--grid", "8", "--out", "{ppo}"], "holds a saved pdgc-ppo folder"),
    (["smooth", "1", "--ppo", "{ppo}", "--out", "{ppo}"], "which --ppo reads"),
    (["stability", "--strengths", "0.1", "--sets", "1", "--out", "{gp}"], "holds a saved pdgc-gp"),
    (
        ["tune", "1", "--strategy", "cmort", "--out", "{opt}/optimal.json"],
        "is a file of a saved pdgc-optimal folder",
    ),
    (["simulate", "1", "--policy", "cmort:0.1", "--out", "{x}", "--trajectories", "{x}"], "same path"),
    (["reproduce", "--build", "{ppo}", "--figures", "{x}"], "holds a saved pdgc-ppo folder"),
]


@pytest.mark.parametrize(
    ("argv", "needle"),
    OUTPUTS_ONTO_INPUTS,
    ids=[f"{a[0]}-{i}" for i, (a, _) in enumerate(OUTPUTS_ONTO_INPUTS)],
)
def test_outputs_never_write_over_inputs_or_saved_folders(capsys, tmp_path, argv, needle):
    pytest.importorskip("stable_baselines3")
    copies, before = _saved_copies(tmp_path)
    names = {**{k: str(v) for k, v in copies.items()}, "x": str(tmp_path / "x.csv")}
    err = cli_error(capsys, *[a.format(**names) for a in argv])
    assert needle in err
    assert _contents(copies.values()) == before
    assert not (tmp_path / "x.csv").exists()


def test_the_library_refuses_to_save_over_another_kind(tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.core.artifacts import write_folder
    from pdgc_core.rl.train import TrainSettings, train

    copies, before = _saved_copies(tmp_path)
    ppo_files = {name: (copies["ppo"] / name).read_bytes() for name in ("policy.pt", "policy.json")}
    with pytest.raises(ValueError, match="holds a saved pdgc-optimal folder"):
        write_folder(copies["opt"], ppo_files)
    with pytest.raises(ValueError, match="holds a saved pdgc-gp folder"):
        train("model1", TrainSettings(10, 0), copies["gp"])  # refused before any training
    assert _contents(copies.values()) == before
    write_folder(copies["ppo"], ppo_files)  # the same kind may be saved again


def test_default_output_folders_are_not_taken_for_saved_ones():
    """The figures folder's provenance.json is no saved artifact."""
    from pdgc_core.cli.common import FOLDER, Output, check_paths
    from pdgc_core.utils.paths import output_dir, repo_root

    assert (output_dir() / "provenance.json").is_file()
    check_paths([Output("--figures", output_dir(), FOLDER), Output("--build", repo_root() / "build", FOLDER)])


def test_summarise_writes_beside_its_rows_and_refuses_sweep_options(capsys, tmp_path):
    import shutil

    from pdgc_core.utils.paths import repo_root

    rows = repo_root() / "figures" / "stability-full"
    for src in [rows / "_sweep.json", *sorted(rows.glob("sigma*.json"))[:4]]:
        shutil.copy(src, tmp_path / src.name)
    assert cli.main(["stability", "--summarise", str(tmp_path), "--name", "t"]) == 0
    assert (tmp_path / "table_stability_t.csv").is_file()
    capsys.readouterr()
    err = cli_error(capsys, "stability", "--summarise", tmp_path, "--sets", "3")
    assert "--summarise runs no sweep: drop --sets" in err
    err = cli_error(
        capsys, "stability", "--strengths", "0.1", "--sets", "1", "--out", tmp_path, "--name", "t"
    )
    assert "--figures and --name are for --summarise" in err


def test_optimal_may_be_saved_again_into_its_own_folder(capsys, tmp_path):
    out = tmp_path / "opt"
    argv = ["optimal", "1", "--grid", "8", "--nodes", "2", "--episodes", "0", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    assert cli.main(argv) == 0, capsys.readouterr().err


# --- every preset field is checked at the door -----------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("gamma", 1.5, "gamma must be a number in [0, 1]"),
        ("gamma", float("nan"), "gamma must be a number in [0, 1]"),
        ("gae_lambda", -0.1, "gae_lambda must be a number in [0, 1]"),
        ("learning_rate", 0.0, "learning_rate must be a number in (0, 1]"),
        ("clip_range", 2.0, "clip_range must be a number in (0, 1]"),
        ("clip_range_vf", 0.0, "clip_range_vf must be a number > 0 or none"),
        ("n_envs", 0, "n_envs must be an integer >= 1"),
        ("n_steps", 2.5, "n_steps must be an integer >= 1"),
        ("batch_size", 1, "batch_size must be an integer >= 2"),
        ("n_epochs", True, "n_epochs must be an integer >= 1"),
        ("ent_coef", -0.01, "ent_coef must be a number >= 0"),
        ("vf_coef", float("inf"), "vf_coef must be a number >= 0"),
        ("max_grad_norm", 0.0, "max_grad_norm must be a number > 0"),
        ("target_kl", -1.0, "target_kl must be a number > 0 or none"),
        ("log_std_init", 3.0, "log_std_init must be a number in [-20, 2]"),
        ("init_mortality", 1.2, "init_mortality must be a number in [0, 1] or none"),
        ("normalize_obs", "yes", "normalize_obs must be true or false"),
        ("net_arch", (64, 0), "net_arch must be one or more layer sizes >= 1"),
        ("activation", "sigmoid", "unknown activation 'sigmoid'"),
        ("lr_schedule", "cosine", "unknown lr_schedule 'cosine'"),
    ],
)
def test_preset_fields_outside_their_range_are_refused(field, value, words):
    from pdgc_core.rl.presets import Preset, get_preset

    with pytest.raises(ValueError, match=re.escape(words)):
        get_preset("default", **{field: value})
    with pytest.raises(ValueError, match=re.escape(words)):
        Preset(name="mine", **{field: value})


def test_train_refuses_a_discount_above_one_before_any_work(capsys, tmp_path):
    out = tmp_path / "run"
    err = cli_error(capsys, "train", "1", "--steps", "10", "--out", out, "--gamma", "1.5")
    assert "preset field gamma must be a number in [0, 1], got 1.5" in err
    assert not out.exists()
    from pdgc_core.rl.presets import PRESETS, get_preset

    # the ranges' edges and the shipped presets (as the task runner passes them) are accepted
    for preset in PRESETS.values():
        assert get_preset(preset.to_dict()) == preset
    edges = get_preset("default", gamma=1.0, gae_lambda=0.0, init_mortality=None, net_arch=(8,))
    assert edges.gamma == 1.0 and edges.net_arch == (8,)
