"""The course book: the executed notebooks (``build/notebooks``) as a static HTML book.

Sphinx with myst-nb and sphinx-book-theme renders one chapter per notebook from the saved
outputs (nothing is executed here). Before rendering, each notebook is prepared:

* the ``parameters`` cell and papermill's injected one are removed, and so are cells
  tagged ``paper`` (the numbers they record go to the manuscript, not to students);
* cells tagged ``solution`` are collapsed: code cells behind a "Show solution code"
  toggle, the text of markdown cells in a dropdown box under the solution's heading; the
  student edition (``student=True``) drops them.

MathJax is served from the book itself (the copy that jupyter-server-mathjax ships), so the
book reads offline. ``python -m pdgc_core.publish.book [--student]`` builds ``build/book`` (or
``build/book-student``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from pdgc_core.utils.paths import repo_root

__all__ = ["SOLUTION_TAG", "browse_book", "build_book", "prepare_notebook", "solution_cells"]

SOLUTION_TAG = "solution"
REMOVED_TAGS = ("parameters", "injected-parameters", "paper")
CONF = """# Written by pdgc_core.publish.book; the book's settings.
project = "pdgc: classical rules and deep RL on fishery models"
author = "the pdgc project"
extensions = ["myst_nb", "sphinx_togglebutton"]
html_theme = "sphinx_book_theme"
html_title = {title!r}
html_static_path = ["_static"]
html_css_files = ["pdgc.css"]
html_theme_options = {{"show_toc_level": 2, "use_download_button": False}}
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_dmath_double_inline = True  # the notebooks put $$...$$ inside paragraphs
nb_execution_mode = "off"
nb_code_prompt_show = "Show solution code"
nb_code_prompt_hide = "Hide solution code"
nb_merge_streams = True
mathjax_path = "mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
mathjax2_config = {{
    # myst-nb marks the page mathjax_ignore and the formulas "math" (MathJax 3 style)
    "tex2jax": {{
        "inlineMath": [["\\\\(", "\\\\)"]],
        "displayMath": [["\\\\[", "\\\\]"]],
        "processClass": "tex2jax_process|mathjax_process|math|output_area",
        "ignoreClass": "tex2jax_ignore|mathjax_ignore",
    }},
    "HTML-CSS": {{"availableFonts": [], "preferredFont": None, "webFont": "STIX-Web", "imageFont": None}},
}}
exclude_patterns = ["_build"]
suppress_warnings = ["mystnb.unknown_mime_type", "myst.header"]
"""
CSS = """.cell_output img { max-width: 100%; height: auto; }
details.hide summary, .toggle-details summary { color: #1a5e8a; font-weight: 600; }
"""


def _tags(cell: dict) -> list[str]:
    return list(cell.get("metadata", {}).get("tags", []))


def solution_cells(nb: dict) -> list[dict]:
    """The cells of a notebook (as JSON) tagged ``solution``."""
    return [c for c in nb["cells"] if SOLUTION_TAG in _tags(c)]


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _collapsed_markdown(text: str) -> str:
    """A solution's heading stays visible; its text goes into a collapsed dropdown box."""
    lines = text.strip("\n").splitlines()
    heading = lines.pop(0) if lines and lines[0].startswith("#") else ""
    body = "\n".join(lines).strip("\n")
    label = "Show the approach" if heading else "Show the discussion"
    box = f":::{{admonition}} {label}\n:class: dropdown solution\n\n{body}\n:::\n" if body else ""
    return "\n\n".join(part for part in (heading, box) if part) + "\n"


def prepare_notebook(nb: dict, *, student: bool = False) -> dict:
    """A copy of an executed notebook (JSON) ready for the book; see the module docstring."""
    out = json.loads(json.dumps(nb))
    cells = []
    for cell in out["cells"]:
        tags = _tags(cell)
        if any(t in tags for t in REMOVED_TAGS):
            continue
        if SOLUTION_TAG in tags:
            if student:
                continue
            if cell["cell_type"] == "markdown":
                cell["source"] = _collapsed_markdown(_source(cell))
            elif cell["cell_type"] == "code":
                cell.setdefault("metadata", {})["tags"] = [*tags, "hide-cell"]
        cells.append(cell)
    out["cells"] = cells
    return out


def _title(nb: dict, fallback: str) -> str:
    for cell in nb["cells"]:
        if cell["cell_type"] == "markdown":
            for line in _source(cell).splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return fallback


def _index(chapters: Sequence[tuple[str, str]], student: bool) -> str:
    edition = "student edition (exercises without solutions)" if student else "with worked solutions"
    lines = [
        "# Pretty darn good control: a course",
        "",
        "Classical harvest rules against deep reinforcement learning on four fishery models, "
        f"one chapter per notebook of the pdgc project, {edition}. Every figure and number was "
        "computed when the notebooks last ran; the exercises at the end of each chapter use "
        "the `pdgc_core` package.",
        "",
        "## Chapters",
        "",
    ]
    lines += [f"- [{title}]({stem}.ipynb)" for stem, title in chapters]
    lines += ["", "```{toctree}", ":hidden:", ":maxdepth: 1", "", *[stem for stem, _ in chapters], "```", ""]
    return "\n".join(lines)


def _mathjax_dir() -> Path:
    import jupyter_server_mathjax

    return Path(jupyter_server_mathjax.__file__).parent / "static"


def build_book(
    notebooks: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    *,
    student: bool = False,
    echo=print,
) -> Path:
    """Render the executed notebooks into ``out`` (``index.html`` inside); returns ``out``."""
    notebooks = Path(notebooks or repo_root() / "build" / "notebooks")
    paths = sorted(notebooks.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"no executed notebooks in {notebooks}: run the notebooks first (make)")
    edition = "book-student" if student else "book"
    out = Path(out or repo_root() / "build" / edition)
    src = out.parent / f".{out.name}-src"
    shutil.rmtree(src, ignore_errors=True)
    (src / "_static").mkdir(parents=True)
    chapters = []
    for path in paths:
        nb = json.loads(path.read_text())
        ready = prepare_notebook(nb, student=student)
        (src / path.name).write_text(json.dumps(ready))
        chapters.append((path.stem, _title(nb, path.stem)))
    (src / "index.md").write_text(_index(chapters, student))
    title = "pdgc course (student edition)" if student else "pdgc course"
    (src / "conf.py").write_text(CONF.format(title=title))
    (src / "_static" / "pdgc.css").write_text(CSS)
    shutil.copytree(_mathjax_dir(), src / "_static" / "mathjax")
    t0 = time.perf_counter()
    tmp_out = out.parent / f".{out.name}-html"
    shutil.rmtree(tmp_out, ignore_errors=True)
    cmd = [sys.executable, "-m", "sphinx", "-b", "html", "-q", "-E", str(src), str(tmp_out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(
            "sphinx-build failed:\n" + "\n".join((done.stdout + done.stderr).splitlines()[-30:])
        )
    shutil.rmtree(out, ignore_errors=True)
    tmp_out.replace(out)
    shutil.rmtree(src, ignore_errors=True)
    echo(f"{edition}: {len(chapters)} chapters in {time.perf_counter() - t0:.1f} s -> {out / 'index.html'}")
    return out


# --- the browser check ------------------------------------------------------------------------

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
_SHOWN = """a => !a.classList.contains('toggle-hidden') && [...a.children].some(
  c => !c.matches('.admonition-title, button') && getComputedStyle(c).display !== 'none')"""
_PAGE_STATE = (
    """() => {
  const shown = """
    + _SHOWN
    + """;
  const imgs = [...document.querySelectorAll('article img')];
  const math = [...document.querySelectorAll('span.math.notranslate, div.math.notranslate')];
  const main = document.querySelector('article') || document.body;
  return {
    images: imgs.length,
    broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src')),
    math: math.length,
    untypeset: math.filter(m => !m.querySelector('.MathJax, .MathJax_Display, mjx-container')).length,
    rawDollars: (main.innerText.match(/\\$\\$/g) || []).length,
    code: [...document.querySelectorAll('details.hide')].map(d => d.open),
    boxes: [...document.querySelectorAll('.admonition.solution')].map(shown),
  };
}"""
)


def _serve(folder: Path):
    import functools
    import http.server
    import threading

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args: object) -> None:  # the browser's requests are not news
            pass

    handler = functools.partial(Quiet, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def browse_book(
    book: str | os.PathLike[str],
    screenshots: str | os.PathLike[str],
    *,
    chromium: str = CHROMIUM,
    solutions: bool = True,
    timeout_ms: int = 30_000,
) -> tuple[list[str], list[Path]]:
    """Open the built book in headless Chromium (Playwright) from a loopback server, follow
    every chapter link of the index and check each page: images loaded (naturalWidth > 0),
    math typeset by MathJax (no raw ``$$``), solutions collapsed until clicked (when
    ``solutions``; none at all otherwise). Returns (problems, screenshots); what each page
    holds (images, formulas, solution parts) is written to ``pages.json`` beside them."""
    from playwright.sync_api import sync_playwright

    book, shots = Path(book), Path(screenshots)
    shots.mkdir(parents=True, exist_ok=True)
    problems: list[str] = []
    taken: list[Path] = []
    seen: dict[str, dict] = {}
    server = _serve(book)
    base = f"http://127.0.0.1:{server.server_address[1]}/"
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=list(CHROMIUM_ARGS), headless=True)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.set_default_timeout(timeout_ms)
            page.goto(base + "index.html")
            links = page.eval_on_selector_all(
                "article a[href$='.html']", "els => [...new Set(els.map(e => e.getAttribute('href')))]"
            )
            chapters = [h for h in links if h.split("/")[-1][:2].isdigit()]
            if not chapters:
                problems.append("the index links to no chapter")
            for href in chapters:
                name = Path(href).stem
                page.goto(base + href)
                page.wait_for_load_state("load")
                page.wait_for_function(
                    "() => window.MathJax && MathJax.Hub && MathJax.Hub.queue.pending === 0"
                    " && MathJax.Hub.queue.running === 0"
                )
                page.evaluate("() => new Promise(r => MathJax.Hub.Queue(() => r(true)))")
                state = page.evaluate(_PAGE_STATE)
                problems += _page_problems(name, state, solutions)
                seen[name] = {k: (len(v) if isinstance(v, list) else v) for k, v in state.items()}
                shot = shots / f"{name}.png"
                page.screenshot(path=str(shot), full_page=False)
                taken.append(shot)
                if solutions and state["code"]:
                    problems += _open_solution(page, name)
            browser.close()
    finally:
        server.shutdown()
    (shots / "pages.json").write_text(json.dumps(seen, indent=1))
    return problems, taken


def _page_problems(name: str, state: dict, solutions: bool) -> list[str]:
    out = []
    if state["broken"]:
        out.append(f"{name}: images that did not load: {state['broken'][:3]}")
    if state["untypeset"]:
        out.append(f"{name}: {state['untypeset']} of {state['math']} formulas not typeset")
    if state["rawDollars"]:
        out.append(f"{name}: raw $$ left in the text ({state['rawDollars']})")
    if solutions:
        if any(state["code"]) or any(state["boxes"]):
            out.append(f"{name}: a solution is open before any click")
    elif state["code"] or state["boxes"]:
        out.append(
            f"{name}: the student edition shows {len(state['code']) + len(state['boxes'])} solution parts"
        )
    return out


def _open_solution(page, name: str) -> list[str]:
    """Click the first collapsed solution code and the first solution box; both must open."""
    out = []
    page.locator("details.hide summary").first.click()
    if not page.evaluate("() => document.querySelector('details.hide').open"):
        out.append(f"{name}: the solution code did not open on a click")
    box = page.locator(".admonition.solution")
    if box.count():
        box.first.scroll_into_view_if_needed()
        box.first.locator(".admonition-title, button").first.click()
        page.wait_for_timeout(300)
        shown = page.evaluate(f"() => ({_SHOWN})(document.querySelector('.admonition.solution'))")
        if not shown:
            out.append(f"{name}: the solution text did not open on a click")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pdgc_core.publish.book [--student] [--notebooks DIR] [--out DIR]``."""
    parser = argparse.ArgumentParser(
        prog="python -m pdgc_core.publish.book", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "command",
        nargs="?",
        choices=["build", "check"],
        default="build",
        help="build the book (default), or check a built one in headless Chromium",
    )
    parser.add_argument("--student", action="store_true", help="leave the solutions out")
    parser.add_argument("--screenshots", default=None, help="for check: default build/book-screenshots")
    parser.add_argument("--notebooks", default=None, help="executed notebooks (default: build/notebooks)")
    parser.add_argument(
        "--out", default=None, help="output folder (default: build/book or build/book-student)"
    )
    args = parser.parse_args(argv)
    try:
        if args.command == "build":
            build_book(args.notebooks, args.out, student=args.student)
            return 0
        edition = "book-student" if args.student else "book"
        book = Path(args.out or repo_root() / "build" / edition)
        if not (book / "index.html").exists():
            raise FileNotFoundError(f"no book in {book}: run make {edition} first")
        shots = Path(args.screenshots or repo_root() / "build" / f"{edition}-screenshots")
        problems, taken = browse_book(book, shots, solutions=not args.student)
        for p in problems:
            print(f"pdgc book: {p}", file=sys.stderr)
        print(f"pdgc book: {len(taken)} chapters checked, screenshots in {shots}")
        return 1 if problems else 0
    except (FileNotFoundError, RuntimeError) as err:
        print(f"pdgc book: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
