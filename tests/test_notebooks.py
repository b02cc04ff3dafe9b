"""Every notebook runs headless at the smoke profile and writes the files it promises."""

from __future__ import annotations

import pytest

from pdgc_core.publish.reproduce import EXPECTED_OUTPUTS, expected_files, notebook_paths, run_notebook
from pdgc_core.study.agents import rl_ready

pytestmark = pytest.mark.slow  # still part of the default run (CI runs it)


def test_every_notebook_has_an_expected_output_list():
    assert {p.stem for p in notebook_paths()} == set(EXPECTED_OUTPUTS)


@pytest.mark.parametrize("notebook", sorted(EXPECTED_OUTPUTS))
def test_notebook_runs_and_writes_its_outputs(notebook, tmp_path):
    # each notebook gets its own empty figures folder: it must run standalone
    figures, build = tmp_path / "figures", tmp_path / "build"
    (path,) = notebook_paths([notebook])
    executed = run_notebook(
        path, build / "notebooks", profile="smoke", seed=0, figures_dir=figures, runs_dir=build / "runs"
    )
    assert executed.stat().st_size > 0
    wanted = expected_files(notebook, rl=rl_ready("smoke"))
    missing = [f for f in wanted if not (figures / f).exists()]
    assert not missing, f"{notebook} did not write {missing}"
    empty = [f for f in wanted if (figures / f).stat().st_size == 0]
    assert not empty, f"{notebook} wrote empty files {empty}"
    leftovers = [p.name for p in figures.iterdir() if ".tmp" in p.name]
    assert not leftovers, f"temporary files left behind: {leftovers}"
