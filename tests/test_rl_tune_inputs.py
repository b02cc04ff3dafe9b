"""What ``pdgc tune-agent`` checks before a study starts: its ``--storage`` file, its ``--fix``
settings, its trials folder and its runner; each refusal one line naming the input, exit
code 2, and nothing written."""

from __future__ import annotations

import sqlite3

import pytest

pytest.importorskip("optuna")

from pdgc_core import cli

ARGS = ["model1", "--trials", 1, "--steps", 32, "--eval-episodes", 2, "--quiet"]
ARGS += ["--fix", "n_envs=4", "--fix", "n_steps=8"]


def tune(capsys, *argv):
    code = cli.main(["tune-agent", *(str(a) for a in (*ARGS, *argv))])
    return code, capsys.readouterr().err


def _foreign(tmp_path, kind):
    path = tmp_path / f"{kind}.db"
    if kind == "json":
        path.write_text('{"study": 1}\n')
    elif kind == "torch":
        path.write_bytes(b"PK\x03\x04" + bytes(200))  # a torch file is a zip archive
    elif kind == "garbage":
        path.write_bytes(bytes(range(256)) * 4)
    elif kind == "sqlite-of-another-program":
        with sqlite3.connect(path) as db:
            db.execute("CREATE TABLE songs (title TEXT)")
    elif kind == "below-a-file":
        (tmp_path / "plain").write_text("x")
        path = tmp_path / "plain" / "study.db"
    elif kind == "a-folder":
        path.mkdir()
    return path


@pytest.mark.parametrize(
    "kind", ["json", "torch", "garbage", "sqlite-of-another-program", "below-a-file", "a-folder"]
)
def test_a_storage_that_is_no_optuna_study_is_refused_in_one_line_naming_it(kind, tmp_path, capsys):
    path = _foreign(tmp_path, kind)
    before = path.read_bytes() if path.is_file() else None
    code, err = tune(capsys, "--storage", path)
    assert code == 2 and err.count("\n") == 1 and str(path) in err, err
    assert "Traceback" not in err and "sqlalchemy" not in err.lower()
    assert (path.read_bytes() if path.is_file() else None) == before
    assert not (tmp_path / f"{path.stem}_trials").exists()


@pytest.mark.parametrize(
    ("fix", "words"),
    [("bogus=1", "bogus"), ("learning_rate=-1", "learning_rate"), ("n_minibatches=2", "n_minibatches")],
)
def test_a_fixed_setting_is_checked_against_the_preset_before_any_trial(fix, words, tmp_path, capsys):
    code, err = tune(capsys, "--storage", tmp_path / "s.db", "--fix", fix)
    assert code == 2 and err.count("\n") == 1 and words in err and "--fix" in err, err
    assert not (tmp_path / "s.db").exists()


def test_an_address_without_ray_is_refused_before_the_study_file_is_written(tmp_path, capsys):
    code, err = tune(capsys, "--storage", tmp_path / "s.db", "--address", "auto")
    assert code == 2 and "--address is for --backend ray" in err, err
    assert not (tmp_path / "s.db").exists()


def test_the_trials_folder_of_another_study_is_refused(tmp_path, capsys):
    code, err = tune(capsys, "--storage", tmp_path / "a.db")
    assert code == 0, err
    trials = tmp_path / "a_trials"
    rows = sorted(p.name for p in (trials / "rows").iterdir())
    code, err = tune(capsys, "--storage", tmp_path / "b.db", "--out", trials)
    assert code == 2 and err.count("\n") == 1 and "trials of another study" in err, err
    assert not (tmp_path / "b.db").exists()
    assert sorted(p.name for p in (trials / "rows").iterdir()) == rows
    code, err = tune(capsys, "--storage", tmp_path / "a.db")  # its own study resumes there
    assert code == 0, err
