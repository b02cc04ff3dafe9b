"""The one list of outputs: notebooks, docs and the runner agree with it; the manifest."""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from pdgc_core.core.artifacts import MANIFEST_FORMAT
from pdgc_core.publish import outputs
from pdgc_core.publish import provenance as manifest
from pdgc_core.publish.reproduce import EXPECTED_OUTPUTS, notebook_paths
from pdgc_core.utils.files import sha256_file

ROOT = Path(__file__).resolve().parents[1]


def test_docs_show_the_current_list():
    docs = (ROOT / "docs" / "notebooks.md").read_text()
    assert outputs.docs_table() in docs, (
        "docs/notebooks.md is out of date; run "
        "python -c \"from pdgc_core.publish.outputs import update_docs; update_docs('docs/notebooks.md')\""
    )


def test_every_name_a_notebook_saves_is_registered_to_that_notebook():
    for path in notebook_paths():
        text = path.read_text()
        for name in re.findall(r"\"((?:fig|table)_[A-Za-z0-9_]+)\"", text):
            assert outputs.get_output(name).notebook == path.stem, name
        templates = re.findall(r"f\"((?:fig|table)_[A-Za-z0-9_{}]+)\"", text)
        for template in templates:  # e.g. f"fig_{key}_reward_distributions"
            pattern = re.compile(re.sub(r"\{\w+\}", r"\\w+", template) + "$")
            assert any(pattern.match(o.name) and o.notebook == path.stem for o in outputs.OUTPUTS), template


def test_names_are_unique_and_the_runner_list_is_derived():
    names = [o.name for o in outputs.OUTPUTS]
    assert len(names) == len(set(names))
    assert set(EXPECTED_OUTPUTS) == set(outputs.NOTEBOOKS)
    every = {f for entry in EXPECTED_OUTPUTS.values() for part in entry.values() for f in part}
    assert every == {f for o in outputs.OUTPUTS for f in o.files}
    assert "fig_model4_stability.png" in EXPECTED_OUTPUTS["06_stability"]["rl"]
    with pytest.raises(ValueError, match="not a registered output"):
        outputs.get_output("fig_nothing")


def test_manifest_records_what_a_notebook_wrote_and_sees_later_changes(tmp_path):
    since = time.time() - 1
    (tmp_path / "table_mdp.csv").write_text("a\n1\n")
    (tmp_path / "table_mdp.tex").write_text("x")
    old = tmp_path / "fig_ppo_learning_curves.png"
    old.write_text("old")
    os.utime(old, (since - 100, since - 100))  # from an earlier run: not this notebook's work
    entered = manifest.record_outputs(
        tmp_path,
        "03_reinforcement_learning",
        outputs.files_of("03_reinforcement_learning"),
        profile="smoke",
        seed=3,
        commit="abc",
        since=since,
    )
    assert entered == ["table_mdp.csv", "table_mdp.tex"]
    entry = manifest.read_provenance(tmp_path)["files"]["table_mdp.csv"]
    assert (entry["notebook"], entry["profile"], entry["seed"], entry["commit"]) == (
        "03_reinforcement_learning",
        "smoke",
        3,
        "abc",
    )
    assert manifest.stale_files(tmp_path) == ["fig_ppo_learning_curves.png"]
    (tmp_path / "table_mdp.tex").write_text("changed by hand")
    assert set(manifest.stale_files(tmp_path)) == {"fig_ppo_learning_curves.png", "table_mdp.tex"}


def test_readme_results_name_the_profile_that_made_them():
    path = ROOT / "figures" / manifest.PROVENANCE
    if not path.is_file():
        pytest.skip("no manifest in figures/ (written by 'pdgc reproduce')")
    entry = json.loads(path.read_text())["files"].get("table_results.csv")
    if entry is None:
        pytest.skip("table_results.csv is not in the manifest")
    readme = (ROOT / "README.md").read_text()
    assert f"## Results ({entry['profile']} profile, seed {entry['seed']}," in readme


def test_the_provenance_file_has_a_tag_of_its_own_and_older_files_still_read(tmp_path):
    (tmp_path / "table_mdp.csv").write_text("a\n1\n")
    run = {"profile": "smoke", "seed": 0, "commit": None, "since": 0.0}
    manifest.record_outputs(tmp_path, "03_reinforcement_learning", ["table_mdp.csv"], **run)
    written = json.loads((tmp_path / manifest.PROVENANCE).read_text())
    assert written["format"] == manifest.PROVENANCE_FORMAT != MANIFEST_FORMAT
    # as written before the tag: the folder manifests' tag
    old = {"format": "pdgc-manifest-1", "files": written["files"]}
    (tmp_path / manifest.PROVENANCE).write_text(json.dumps(old))
    assert manifest.read_provenance(tmp_path)["files"] == written["files"]
    assert manifest.stale_files(tmp_path) == []
    # a folder's checksum manifest is not provenance, nor is a foreign file
    for data in ({"format": "pdgc-ppo-1", "files": {}}, {"format": manifest.PROVENANCE_FORMAT}, [1]):
        (tmp_path / manifest.PROVENANCE).write_text(json.dumps(data))
        with pytest.raises(ValueError, match=str(tmp_path / manifest.PROVENANCE)):
            manifest.read_provenance(tmp_path)


def test_the_committed_provenance_file_reads_and_vouches_for_its_files():
    figures = ROOT / "figures"
    if not (figures / manifest.PROVENANCE).is_file():
        pytest.skip("no manifest in figures/ (written by 'pdgc reproduce')")
    files = manifest.read_provenance(figures)["files"]
    assert "table_results.csv" in files
    assert files["table_results.csv"]["sha256"] == sha256_file(figures / "table_results.csv")


def test_a_rerun_with_the_same_numbers_changes_no_output_byte(tmp_path):
    """Notebook 02 run twice (smoke): the provenance file, the macros and every figure and table
    are the same bytes; only the build folder's record of the last run moves."""
    from pdgc_core.publish.macros import RESULTS_JSON, RESULTS_TEX
    from pdgc_core.publish.reproduce import reproduce

    figures, generated = tmp_path / "figures", tmp_path / "paper" / "generated"

    def run() -> dict[str, bytes]:
        reproduce(
            "smoke", 0, only=["02"], build=tmp_path / "build", figures_dir=figures, echo=lambda *a, **k: None
        )
        files = sorted(figures.iterdir()) + [generated / RESULTS_JSON, generated / RESULTS_TEX]
        return {p.name: p.read_bytes() for p in files}

    first = run()
    last = json.loads((tmp_path / "build" / "notebooks" / "timings.json").read_text())
    time.sleep(1.1)  # a second later: any time stamp in an output would show
    second = run()
    assert manifest.PROVENANCE in first and any(n.endswith(".pdf") for n in first)
    assert {n for n in first if first[n] != second[n]} == set()
    again = json.loads((tmp_path / "build" / "notebooks" / "timings.json").read_text())
    assert again["finished"] >= last["finished"] and set(again) >= {"commit", "finished", "profile", "seed"}


def test_a_book_page_names_the_run_that_executed_it_not_the_first_to_write_its_files(tmp_path):
    """Outputs that a rerun left byte for byte keep their provenance entry (an older commit);
    the page's stamp is the last run's, from the build folder's record."""
    from pdgc_core.publish import book

    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "table_mdp.csv").write_text("a\n1\n")
    manifest.record_outputs(
        figures, "03_x", ["table_mdp.csv"], profile="smoke", seed=0, commit="old", since=0
    )
    nb = {
        "metadata": {
            "papermill": {"parameters": {"profile": "smoke", "seed": 0, "figures_dir": str(figures)}}
        }
    }
    assert book.run_stamp(nb, "03_x")["commit"] == "old"
    last = {"profile": "smoke", "seed": 0, "commit": "new", "finished": "2026-12-18T10:00:00+00:00"}
    assert book.run_stamp(nb, "03_x", last)["commit"] == "new"
    assert book.run_stamp(nb, "03_x", {**last, "profile": "quick"})["commit"] == "old"


def test_csv_tables_drop_the_last_bits_that_differ_across_cpus(tmp_path):
    import pandas as pd

    from pdgc_core.publish.tables import CSV_DIGITS, csv_text, write_csv

    x = np.array([1.6576768686253822, 1 / 3, 19.82, 0.0, -2.5e-7, 123456.789])
    here, there = pd.DataFrame({"v": x}), pd.DataFrame({"v": x * (1 + 4e-16)})  # a few ulps apart
    assert csv_text(here) == csv_text(there)
    write_csv(here, tmp_path / "t.csv")
    back = pd.read_csv(tmp_path / "t.csv")["v"].to_numpy()
    np.testing.assert_allclose(
        back, x, rtol=10.0 ** (1 - CSV_DIGITS), atol=0
    )  # every number kept to 12 digits
    assert "0.333333333333\n" in csv_text(here) and "0.3333333333333\n" not in csv_text(here)
