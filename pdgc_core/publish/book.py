"""The course book: the executed notebooks (``build/notebooks``) as a static HTML book.

Sphinx with myst-nb and sphinx-book-theme renders one chapter per notebook from the saved
outputs (nothing is executed here). Before rendering, each notebook is prepared:

* the ``parameters`` cell and papermill's injected one are removed, and so are cells
  tagged ``paper`` (the numbers they record go to the manuscript, not to students);
* cells tagged ``solution`` are collapsed: code cells behind a "Show solution code"
  toggle, the text of markdown cells in a dropdown box under the solution's heading; the
  student edition (``student=True``) drops them;
* under the title, a stamp says what built the page: the profile, seed and commit of its run
  (papermill's parameters and the provenance manifest of the run's figures folder), with
  downloads of the executed ``.ipynb`` and the jupytext ``.py`` and, where the checkout has
  a remote (``git remote get-url origin``) or ``--repository`` names one, a link to the
  notebook in the repository.

``--profile P`` builds what the book needs first: the notebooks of profile ``P`` run into
``build/`` (``paper``: with ``figures/``) or ``build/P/`` (``smoke``, ``quick``: with their own
figures folder there), unless that folder already holds a run of ``P``.

MathJax is served from the book itself (the copy that jupyter-server-mathjax ships), so the
book reads offline. ``pdgc book [--student]`` builds ``build/book`` (or
``build/book-student``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pdgc_core.publish.provenance import git_output, read_provenance
from pdgc_core.utils.paths import repo_root

__all__ = [
    "SOLUTION_TAG",
    "browse_book",
    "build_book",
    "prepare_notebook",
    "repository_url",
    "run_stamp",
    "solution_cells",
]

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
html_theme_options = {theme_options!r}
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
exclude_patterns = ["_build", "downloads"]
suppress_warnings = ["mystnb.unknown_mime_type", "myst.header"]
"""
CSS = """.cell_output img { max-width: 100%; height: auto; }
details.hide summary, .toggle-details summary { color: #1a5e8a; font-weight: 600; }
.admonition.pdgc-stamp { font-size: 0.9em; }
"""
STAMP_CLASS = "pdgc-stamp"
DOWNLOADS = "downloads"  # beside the chapters in the book's sources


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


def run_stamp(nb: dict, notebook: str, last_run: dict | None = None) -> dict[str, Any]:
    """What built an executed notebook: ``profile`` and ``seed`` (papermill's parameters), and
    the ``commit`` and ``time`` of the run: from ``last_run`` (the build folder's
    ``timings.json``) when it is a run of the same profile and seed, else from the figures
    folder's provenance (when its files were first written with that content)."""
    params = nb.get("metadata", {}).get("papermill", {}).get("parameters", {})
    stamp: dict[str, Any] = {"profile": params.get("profile"), "seed": params.get("seed")}
    stamp.update(commit=None, time=None)
    run = last_run or {}
    if run.get("commit") and (run.get("profile"), run.get("seed")) == (stamp["profile"], stamp["seed"]):
        return {**stamp, "commit": run["commit"], "time": run.get("finished")}
    figures = params.get("figures_dir")
    try:
        entries = read_provenance(figures)["files"] if figures else {}
    except (OSError, ValueError):
        entries = {}
    mine = [
        e
        for e in entries.values()
        if e.get("notebook") == notebook
        and (e.get("profile"), e.get("seed")) == (stamp["profile"], stamp["seed"])
    ]
    if mine:
        last = max(mine, key=lambda e: str(e.get("time")))
        stamp.update(commit=last.get("commit"), time=last.get("time"))
    return stamp


def repository_url(root: str | os.PathLike[str] | None = None) -> str | None:
    """The web address of the checkout's ``origin`` (an ``https`` one, or ``git@host:path``
    made into one); None without a remote or for a local one."""
    url = git_output(root or repo_root(), "remote", "get-url", "origin") or ""
    if url.startswith("git@") and ":" in url:
        host, path = url[4:].split(":", 1)
        url = f"https://{host}/{path}"
    if not url.startswith(("https://", "http://")):
        return None
    url = url.split("://", 1)[0] + "://" + url.split("://", 1)[1].split("@")[-1]  # no credentials
    return url.removesuffix("/").removesuffix(".git")


def _stamp_markdown(
    stamp: dict[str, Any], stem: str, downloads: Sequence[str], repository: str | None
) -> str:
    profile, seed, commit = stamp["profile"], stamp["seed"], stamp["commit"]
    if profile is None:
        title = "Built from an executed notebook of unknown profile"
    else:
        title = f"Built by `pdgc reproduce --profile {profile} --seed {seed}`"
    lines = [f":::{{admonition}} {title}", f":class: {STAMP_CLASS}", ""]
    if commit:
        clean = commit.removesuffix("+dirty")
        dirty = " with uncommitted changes" if commit.endswith("+dirty") else ""
        when = f", outputs written {stamp['time'].replace('T', ' ')}" if stamp["time"] else ""
        lines.append(f"Commit `{clean[:12]}`{dirty}{when}.")
    else:
        lines.append("No provenance manifest records this run's commit.")
    lines.append(
        f"Every number and figure on this page comes from that run (profile `{profile}`), "
        "not from the paper's."
    )
    links = [f"{{download}}`{name} <{DOWNLOADS}/{name}>`" for name in downloads]
    if repository and commit:
        links.append(f"[the notebook in the repository]({repository}/blob/{clean}/notebooks/{stem}.py)")
    if links:
        lines += ["", "Download: " + " · ".join(links)]
    return "\n".join([*lines, ":::", ""])


def _with_stamp(nb: dict, text: str) -> dict:
    """``nb`` with the stamp right under its title (the first line of its first cell, when that
    is a markdown heading), else as a markdown cell at the top."""
    cells = nb["cells"]
    first = _source(cells[0]).split("\n", 1) if cells and cells[0]["cell_type"] == "markdown" else [""]
    if first[0].startswith("# "):
        rest = first[1] if len(first) > 1 else ""
        cells[0]["source"] = f"{first[0]}\n\n{text}\n{rest}"
    else:
        cells.insert(0, {"cell_type": "markdown", "metadata": {}, "source": text})
    return nb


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


def _index(chapters: Sequence[tuple[str, str]], student: bool, stamps: Sequence[dict] = ()) -> str:
    edition = "student edition (exercises without solutions)" if student else "with worked solutions"
    runs = sorted({(str(s["profile"]), str(s["seed"]), str(s["commit"])[:12]) for s in stamps})
    built = "; ".join(f"profile `{p}`, seed {sd}, commit `{c}`" for p, sd, c in runs)
    lines = [
        "# Pretty darn good control: a course",
        "",
        "Classical harvest rules against deep reinforcement learning on four fishery models, "
        f"one chapter per notebook of the pdgc project, {edition}. Every figure and number was "
        "computed when the notebooks last ran; the exercises at the end of each chapter use "
        "the `pdgc_core` package.",
        "",
        *([f"Built from the run of {built}.", ""] if built else []),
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
    repository: str | None = None,
    echo=print,
) -> Path:
    """Render the executed notebooks into ``out`` (``index.html`` inside); returns ``out``.
    ``repository``: the web address the stamps link to (default: the checkout's origin)."""
    notebooks = Path(notebooks or repo_root() / "build" / "notebooks")
    paths = sorted(notebooks.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"no executed notebooks in {notebooks}: run the notebooks first (make)")
    edition = "book-student" if student else "book"
    out = Path(out or repo_root() / "build" / edition)
    src = out.parent / f".{out.name}-src"
    try:  # the record of the run that executed them (pdgc reproduce writes it)
        last_run = json.loads((notebooks / "timings.json").read_text())
    except (OSError, ValueError):
        last_run = None
    shutil.rmtree(src, ignore_errors=True)
    (src / "_static").mkdir(parents=True)
    repository = repository or repository_url()
    chapters, stamps = [], []
    (src / DOWNLOADS).mkdir()
    for path in paths:
        nb = json.loads(path.read_text())
        ready = prepare_notebook(nb, student=student)
        downloads = [path.name]
        shutil.copy(path, src / DOWNLOADS / path.name)
        source = repo_root() / "notebooks" / f"{path.stem}.py"
        if source.is_file():
            shutil.copy(source, src / DOWNLOADS / source.name)
            downloads.append(source.name)
        stamps.append(run_stamp(nb, path.stem, last_run))
        _with_stamp(ready, _stamp_markdown(stamps[-1], path.stem, downloads, repository))
        (src / path.name).write_text(json.dumps(ready))
        chapters.append((path.stem, _title(nb, path.stem)))
    (src / "index.md").write_text(_index(chapters, student, stamps))
    title = "pdgc course (student edition)" if student else "pdgc course"
    options: dict[str, Any] = {"show_toc_level": 2, "use_download_button": True}
    host = repository.split("://", 1)[-1].split("/", 1)[0] if repository else ""
    provider = next((name for name in ("github", "gitlab", "bitbucket") if name in host), None)
    if provider:  # the theme's repository button knows only these; the stamps link anyway
        options.update(repository_url=repository, use_repository_button=True, repository_provider=provider)
    (src / "conf.py").write_text(CONF.format(title=title, theme_options=options))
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


def run_folder(profile: str) -> tuple[Path, Path | None]:
    """Build folder and figures folder (None: the default, figures/) of a profile's run for the
    book: ``paper`` is the main run (build/, figures/); any other profile runs into build/P/,
    its figures beside, so that the committed figures stay the paper's."""
    build = repo_root() / "build"
    if profile == "paper":
        return build, None
    return build / profile, build / profile / "figures"


def notebooks_of_profile(profile: str, *, echo=print) -> Path:
    """The executed notebooks of ``profile``'s run, run first when the folder holds none of it."""
    from pdgc_core.publish.reproduce import notebook_paths, previous_timings, reproduce
    from pdgc_core.study.profiles import get_profile

    name = get_profile(profile).name
    build, figures = run_folder(name)
    folder = build / "notebooks"
    have = previous_timings(folder / "timings.json", name)
    missing = [
        p.stem for p in notebook_paths() if p.stem not in have or not (folder / f"{p.stem}.ipynb").is_file()
    ]
    if missing:
        echo(f"pdgc book: running the {name} profile's notebooks first ({', '.join(missing)})")
        reproduce(name, 0, build=build, figures_dir=figures, echo=echo)
    return folder
