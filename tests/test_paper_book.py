"""The manuscript and the course book from one smoke-profile run of all notebooks (into a
scratch folder: the committed figures/ and paper/generated/ are never written)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jupytext
import pytest

from pdgc_core.publish import book, macros, paper
from pdgc_core.publish.reproduce import notebook_paths, reproduce

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("smoke")
    reproduce("smoke", 0, build=root / "build", figures_dir=root / "figures", echo=lambda *a, **k: None)
    return root


def _executed(root: Path) -> list[dict]:
    return [
        json.loads(p.read_text()) for p in sorted((root / "build" / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    ]


def test_notebooks_record_every_macro_the_paper_uses(smoke_run):
    generated = macros.generated_dir(smoke_run / "figures")
    problems = paper.check_sources(smoke_run / "figures", generated, smoke_run / "build")
    assert problems == []


# the notebooks whose exercises have worked solutions (every one, so far)
SOLVED = (
    "01_classical_management",
    "02_models",
    "03_reinforcement_learning",
    "04_methods",
    "05_results",
    "06_stability",
    "07_optimal",
    "08_learning",
    "09_noise",
    "10_uncertain",
)


def test_no_page_prints_the_builders_absolute_paths(smoke_run):
    from pdgc_core.publish.outputs import absolute_paths
    from pdgc_core.utils.paths import repo_root

    executed = sorted((smoke_run / "build" / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert len(executed) == len(notebook_paths())
    found = {p.stem: absolute_paths(p, [repo_root(), smoke_run]) for p in executed}
    assert {k: v for k, v in found.items() if v} == {}


def test_every_solution_cell_ran_without_error(smoke_run):
    folder = smoke_run / "build" / "notebooks"
    assert sorted(p.stem for p in folder.glob("[0-9][0-9]_*.ipynb")) == [p.stem for p in notebook_paths()]
    for path in sorted(folder.glob("[0-9][0-9]_*.ipynb")):
        nb = json.loads(path.read_text())
        code = [c for c in book.solution_cells(nb) if c["cell_type"] == "code"]
        title = path.stem
        assert code or title not in SOLVED, f"no solution code in {title!r}"
        for cell in code:
            assert cell["execution_count"] is not None, f"a solution cell of {title!r} did not run"
            assert not [o for o in cell["outputs"] if o["output_type"] == "error"]


def test_student_edition_has_no_solution(smoke_run):
    for nb in _executed(smoke_run):
        student = book.prepare_notebook(nb, student=True)
        assert book.solution_cells(nb) and not book.solution_cells(student)
        kept = [c for c in student["cells"] if "parameters" in c.get("metadata", {}).get("tags", [])]
        assert not kept, "the parameters cell must be hidden"


@pytest.fixture(scope="module")
def books(smoke_run) -> dict[str, Path]:
    notebooks = smoke_run / "build" / "notebooks"
    out = {}
    for edition, student in (("book", False), ("student", True)):
        out[edition] = book.build_book(notebooks, smoke_run / edition, student=student, echo=lambda *a: None)
    return out


def test_books_have_one_chapter_per_notebook(books):
    stems = [p.stem for p in notebook_paths()]
    for folder in books.values():
        assert sorted(p.stem for p in folder.glob("[0-9][0-9]_*.html")) == stems
    full = (books["book"] / "05_results.html").read_text()
    student = (books["student"] / "05_results.html").read_text()
    assert "Show solution code" in full and "Solution 1" in full
    assert "Show solution code" not in student and "Solution 1" not in student
    assert "Exercises" in student


def test_the_smoke_book_says_what_built_it_and_prints_its_own_numbers(books, smoke_run):
    from pdgc_core.publish.provenance import git_commit
    from pdgc_core.study.profiles import get_profile

    commit = str(git_commit(Path(__file__).resolve().parents[1])).removesuffix("+dirty")[:12]
    smoke = get_profile("smoke")
    for stem in (p.stem for p in notebook_paths()):
        page = _text((books["book"] / f"{stem}.html").read_text())
        assert "pdgc reproduce --profile smoke --seed 0" in page and commit in page, f"{stem}: no stamp"
        assert f"{stem}.py" in page and f"{stem}.ipynb" in page, f"{stem}: no downloads"
    results = _text((books["book"] / "05_results.html").read_text())
    # the text's episode count is the run's, the one the plots' titles are drawn with
    assert f"profile smoke: {smoke.eval_episodes} common evaluation episodes per strategy" in results
    assert "100 of them" not in results
    source = next(nb for nb in _executed(smoke_run) if "over {prof.eval_episodes} episodes" in str(nb))
    assert source["metadata"]["papermill"]["parameters"]["profile"] == "smoke"


def _text(html: str) -> str:
    """What a page says: its HTML without tags, spaces collapsed."""
    import re

    return " ".join(re.sub(r"<[^>]+>", " ", html).split())


@pytest.mark.skipif(shutil.which("latexmk") is None, reason=paper.latexmk_missing_message())
def test_paper_builds_from_the_smoke_run(smoke_run):
    out = smoke_run / "pdgc.pdf"
    paper.build(
        smoke_run / "figures",
        out,
        build_dir=smoke_run / "paper-build",
        runs_build=smoke_run / "build",
        echo=lambda *a: None,
    )
    # build() ran check_pdf; check here that the run's numbers are what the PDF prints
    recorded = macros.read_macros(macros.generated_dir(smoke_run / "figures"))
    text = paper._run(["pdftotext", str(out), "-"])
    assert recorded["MfourPPOreward"]["value"] in text
    assert "smoke" in text
    assert paper.check_pdf(out, paper.paper_sources()) == []


def test_pdf_check_catches_a_missing_reference(smoke_run, tmp_path):
    if shutil.which("pdftotext") is None or not (smoke_run / "paper-build" / "paper" / "pdgc.pdf").exists():
        pytest.skip("needs the PDF of test_paper_builds_from_the_smoke_run")
    built = smoke_run / "paper-build" / "paper"
    sources = paper.paper_sources()
    fake = paper.PaperSources(sources.macros | {"NoSuchMacro"}, (*sources.figures, "fig_absent"), ())
    problems = paper.check_pdf(built / "pdgc.pdf", fake, page_range=(1, 2))
    assert any("pages" in p for p in problems)
    assert any("fig_absent" in p for p in problems)


def _browser_ready() -> str | None:
    if not Path(book.CHROMIUM).exists():
        return "needs Debian's chromium (make test installs it as root)"
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "needs playwright (the book extra)"
    return None


@pytest.mark.skipif(_browser_ready() is not None, reason=str(_browser_ready()))
def test_book_in_a_browser(books, tmp_path):
    problems, shots = book.browse_book(books["book"], tmp_path / "shots")
    assert problems == []
    kept = Path(__file__).resolve().parents[1] / "build" / "book-screenshots"  # to look at
    kept.mkdir(parents=True, exist_ok=True)
    for shot in shots:
        if shot.stem in ("01_classical_management", "05_results"):
            shutil.copy(shot, kept / f"smoke-{shot.name}")
    assert len(shots) == len(notebook_paths()) and all(s.stat().st_size > 10_000 for s in shots)
    pages = json.loads((tmp_path / "shots" / "pages.json").read_text())
    for name in SOLVED:
        assert pages[name]["images"] > 0 and pages[name]["math"] > 0, name
        assert pages[name]["code"] > 0 and pages[name]["boxes"] > 0, f"{name}: no collapsed solutions"
    problems, _ = book.browse_book(books["student"], tmp_path / "student-shots", solutions=False)
    assert problems == []


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_jupytext_round_trip(path):
    text = path.read_text()
    nb = jupytext.reads(text, fmt="py:percent")
    ipynb = jupytext.writes(nb, fmt="ipynb")
    again = jupytext.writes(jupytext.reads(ipynb, fmt="ipynb"), fmt="py:percent")
    assert again == text


def test_jupytext_pairs_notebooks():
    config = Path(__file__).resolve().parents[1] / "jupytext.toml"
    assert 'formats = "ipynb,py:percent"' in config.read_text()
