"""The classroom: output folders of the working copy, progress that stays in a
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


def _executed(figures: Path, profile: str = "smoke", seed: int = 0) -> dict:
    params = {"profile": profile, "seed": seed, "figures_dir": str(figures), "runs_dir": "r"}
    title = {"cell_type": "markdown", "metadata": {}, "source": "# 1. A chapter\n\ntext"}
    return {"cells": [title], "metadata": {"papermill": {"parameters": params}}}


def test_a_book_page_is_stamped_with_its_run(tmp_path):
    from pdgc_core.publish import book
    from pdgc_core.publish.provenance import record_outputs

    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "fig_a.png").write_bytes(b"png")
    record_outputs(
        figures, "01_a", ["fig_a.png"], profile="smoke", seed=0, commit="abc123def4567890", since=0
    )
    stamp = book.run_stamp(_executed(figures), "01_a")
    assert stamp["profile"] == "smoke" and stamp["seed"] == 0 and stamp["commit"] == "abc123def4567890"
    # outputs of another profile's run say nothing about this one's commit
    assert book.run_stamp(_executed(figures, "quick"), "01_a")["commit"] is None
    text = book._stamp_markdown(stamp, "01_a", ["01_a.ipynb", "01_a.py"], "https://example.org/o/pdgc")
    assert "`pdgc reproduce --profile smoke --seed 0`" in text and "`abc123def456`" in text
    assert "{download}`01_a.py <downloads/01_a.py>`" in text and "{download}`01_a.ipynb" in text
    assert "(https://example.org/o/pdgc/blob/abc123def4567890/notebooks/01_a.py)" in text
    assert "blob" not in book._stamp_markdown(stamp, "01_a", [], None)  # no remote: no link
    (cell,) = book._with_stamp(_executed(figures), text)["cells"]
    assert cell["source"].startswith(f"# 1. A chapter\n\n{text}")  # right under the title
    assert cell["source"].endswith("\ntext")


@pytest.mark.parametrize(
    ("origin", "url"),
    [
        ("git@example.org:owner/pdgc.git", "https://example.org/owner/pdgc"),
        ("https://user:secret@example.org/owner/pdgc.git", "https://example.org/owner/pdgc"),
        ("/srv/git/pdgc.git", None),
        (None, None),
    ],
)
def test_the_repository_link_comes_from_origin_or_is_left_out(tmp_path, origin, url):
    from pdgc_core.publish import book

    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    if origin:
        subprocess.run(["git", "-C", str(tmp_path), "remote", "add", "origin", origin], check=True)
    assert book.repository_url(tmp_path) == url


def test_make_book_runs_smoke_and_quick_beside_the_paper_run():
    from pdgc_core.publish import book
    from pdgc_core.utils.paths import repo_root

    assert book.run_folder("paper") == (repo_root() / "build", None)
    assert book.run_folder("smoke") == (
        repo_root() / "build" / "smoke",
        repo_root() / "build" / "smoke" / "figures",
    )


def test_widgets_are_live_only_in_a_jupyter_server_kernel(monkeypatch):
    from pdgc_core.publish import widgets

    class Shell:
        kernel = object()

    monkeypatch.setattr("IPython.get_ipython", lambda: Shell())
    monkeypatch.setenv("JPY_SESSION_NAME", "notebooks/01.py")
    monkeypatch.delenv(widgets.HEADLESS_ENV, raising=False)
    assert widgets.live_frontend()
    monkeypatch.setenv(widgets.HEADLESS_ENV, "1")  # what pdgc reproduce's papermill runs see
    assert not widgets.live_frontend()
    monkeypatch.delenv(widgets.HEADLESS_ENV)
    monkeypatch.delenv("JPY_SESSION_NAME")  # nbconvert, a script
    assert not widgets.live_frontend()


def test_a_widget_cell_headless_draws_the_figure_at_the_start_values(monkeypatch):
    from pdgc_core import make_model
    from pdgc_core.publish import widgets

    shown = []
    monkeypatch.setattr("IPython.display.display", lambda obj: shown.append(obj))
    monkeypatch.setenv(widgets.HEADLESS_ENV, "1")
    spec = make_model("model1")
    knobs = widgets.policy_knobs(spec, "cesc", [0.5])
    score = widgets.policy_score(spec, "cesc", 50, 0, optimum=2.0)
    assert widgets.explore(score, knobs, title="Model 1") is None
    assert len(shown) == 1
    title = shown[0].axes[0].get_title()
    from pdgc_core import CEsc, simulate

    truth = simulate(spec, CEsc([0.5]), 50, 0).episodes
    assert title.startswith("Model 1 (escapement X 0.500)\n")
    assert f"mean reward {truth['reward'].mean():.3f}, survival {truth['survived'].mean():.0%}" in title
    with pytest.raises(ValueError, match="1 start value"):
        widgets.policy_knobs(spec, "cmort", [0.1, 0.2])


def test_a_bad_tensorboard_folder_is_one_error_line_before_any_training(capsys, tmp_path):
    pytest.importorskip("stable_baselines3")
    from test_misuse import cli_error

    afile = tmp_path / "file"
    afile.write_text("x")
    base = ["train", "model1", "--steps", "64", "--quiet", "--out", tmp_path / "ppo"]
    assert "--tensorboard" in cli_error(capsys, *base, "--tensorboard", afile)
    assert "same path" in cli_error(capsys, *base, "--tensorboard", tmp_path / "ppo")
    assert not (tmp_path / "ppo").exists()
