"""The classroom (issue 22): output folders of the working copy, progress that stays in a
log, the time left of pdgc reproduce, TensorBoard logs of pdgc train."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pdgc_core.publish.reproduce import _time_left, previous_timings
from pdgc_core.utils.progress import progress_bar

ROOT = Path(__file__).resolve().parents[1]


def test_outputs_go_to_the_working_copy_and_it_says_so(tmp_path):
    """Another checkout (cwd) importing this one's package writes into its own figures/."""
    other = tmp_path / "clone"
    (other / "notebooks").mkdir(parents=True)
    (other / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text())
    code = "from pdgc_core.utils.paths import output_dir; print(output_dir(create=False))"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=other / "notebooks",
        env={**os.environ, "PYTHONPATH": str(ROOT)} | {"PDGC_FIGURES": ""},
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(other.resolve() / "figures")
    assert f"imported from {ROOT}" in proc.stderr and str(other.resolve()) in proc.stderr


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_finished_bar_leaves_its_last_line(monkeypatch):
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    with progress_bar(3, "tune cesc", unit="pt") as bar:
        bar.update(3)
    last = term.getvalue().split("\r")[-1]
    assert "tune cesc" in last and "3/3" in last and last.endswith("\n")


def test_reproduce_says_the_time_left_from_the_previous_run(tmp_path):
    path = tmp_path / "timings.json"
    path.write_text(json.dumps({"profile": "quick", "notebooks_s": {"01_a": 30.0, "02_b": 150.0}}))
    before = previous_timings(path, "quick")
    assert before == {"01_a": 30.0, "02_b": 150.0}
    assert previous_timings(path, "paper") == {}  # another profile's times say nothing
    assert previous_timings(tmp_path / "none.json", "quick") == {}
    paths = [Path("01_a.py"), Path("02_b.py")]
    assert _time_left(before, paths) == " (last run 30.0 s; about 3.0 min left)"
    assert _time_left(before, paths[1:]) == " (last run 2.5 min; about 2.5 min left)"
    assert _time_left(before, [Path("03_c.py")]) == ""


@pytest.mark.slow
def test_train_writes_tensorboard_event_files_only_when_asked(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("tensorboard")
    from pdgc_core import cli

    tiny = ["--n-envs", "4", "--n-steps", "32", "--batch-size", "64", "--n-epochs", "1"]
    base = ["train", "model1", "--steps", "128", "--eval-every", "128", "--eval-episodes", "5", "--quiet"]
    logs = ["--tensorboard", str(tmp_path / "tb")]
    assert cli.main([*base, "--out", str(tmp_path / "ppo"), *logs, *tiny]) == 0
    events = list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0
    assert cli.main([*base, "--out", str(tmp_path / "plain"), *tiny]) == 0
    assert not list(tmp_path.rglob("plain/**/events.out.tfevents.*"))  # default off
