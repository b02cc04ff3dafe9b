"""The manuscript (``paper/pdgc.tex``): check its inputs, build it with latexmk, check the PDF.

``pdgc paper check`` fails (exit 1, one line per problem) when the text uses a
results macro, figure or table that the run did not write, or one that is older than the
last run of the notebook that should have made it, and when a count of the paper profile
(``\\SeedCount``, ``\\NoiseRows`` ...) differs from what it counts
(:mod:`pdgc_core.publish.macros`). ``build`` runs the check, compiles the
text in a scratch folder (the committed ``paper/`` and ``figures/`` are only read) and checks
the PDF with pdfinfo / pdftotext: page count, every figure there, no ``??`` and no macro
name left unexpanded.

Results macros start with a capital letter (``\\MthreePPOreward``); any such control
sequence in the text that is not a LaTeX command listed in :data:`LATEX_CAPITALISED` must
come from ``generated/results.tex``.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import re
import shutil
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pdgc_core.publish.macros import (
    RESULTS_JSON,
    RESULTS_TEX,
    count_problems,
    generated_dir,
    read_macros,
    read_written,
    tex_macros,
)
from pdgc_core.publish.provenance import PROVENANCE, read_provenance, stale_files
from pdgc_core.publish.reproduce import EXPECTED_OUTPUTS
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.paths import repo_root

__all__ = [
    "PAGE_RANGE",
    "TEX_PACKAGES",
    "PaperSources",
    "build",
    "check_pdf",
    "check_sources",
    "notebook_runs",
    "output_records",
    "paper_sources",
]

TEX_PACKAGES = (
    "latexmk",
    "texlive-latex-base",
    "texlive-latex-recommended",
    "texlive-fonts-recommended",
    "poppler-utils",
)
PAGE_RANGE = (8, 40)
MAIN = "pdgc.tex"
LATEX_CAPITALISED = frozenset(
    {
        "Delta",
        "Gamma",
        "Lambda",
        "Omega",
        "Phi",
        "Pi",
        "Psi",
        "Sigma",
        "Theta",
        "Upsilon",
        "Xi",
        "Big",
        "Bigl",
        "Bigr",
        "Bigg",
        "Biggl",
        "Biggr",
        "LaTeX",
        "TeX",
        "Pr",
        "Re",
        "Im",
        "Huge",
        "Large",
        "LARGE",
        "Rightarrow",
        "Leftarrow",
        "Leftrightarrow",
        "Longrightarrow",
        "AtBeginEnvironment",
    }
)
_CS = re.compile(r"\\([A-Za-z]+)")
_GRAPHICS = re.compile(r"\\includegraphics(?:\[[^\]]*\])?\{([^}]+)\}")
_INPUT = re.compile(r"\\input\{\.\./figures/([^}]+)\}")


def paper_dir() -> Path:
    return repo_root() / "paper"


@dataclass(frozen=True)
class PaperSources:
    """What the text uses: results macros, figure names and table names."""

    macros: frozenset[str]
    figures: tuple[str, ...]
    tables: tuple[str, ...]


def _strip_comments(text: str) -> str:
    return "\n".join(re.sub(r"(?<!\\)%.*", "", line) for line in text.splitlines())


# ``\ifnum\Macro=N ... \else ... \fi`` with a recorded macro (not nested): the text a run shows
_IFNUM = re.compile(r"\\ifnum\\([A-Za-z]+)=(-?\d+)\s(.*?)(?:\\else\b(.*?))?\\fi\b", re.S)


def resolve_conditionals(text: str, values: dict[str, str]) -> str:
    """``text`` with each ``\\ifnum\\Macro=N`` whose macro has a value replaced by the branch
    LaTeX takes; conditionals on unknown macros are left as they are."""

    def branch(m: re.Match) -> str:
        name, wanted, yes, no = m.groups()
        if name not in values:
            return m.group(0)
        return yes if values[name].strip() == wanted else (no or "")

    return _IFNUM.sub(branch, text)


def paper_sources(
    tex: str | os.PathLike[str] | None = None, values: dict[str, str] | None = None
) -> PaperSources:
    """Parse the manuscript for the macros, figures and tables it uses (with ``values``, the
    macros of a run, only those of the branches of ``\\ifnum`` that run takes)."""
    text = _strip_comments(Path(tex or paper_dir() / MAIN).read_text())
    if values:
        text = resolve_conditionals(text, values)
    defined = set(re.findall(r"\\newcommand\{\\([A-Za-z]+)\}", text))
    macros = {
        name
        for name in _CS.findall(text)
        if name[0].isupper() and name not in LATEX_CAPITALISED and name not in defined
    }
    figures = tuple(dict.fromkeys(_GRAPHICS.findall(text)))
    tables = tuple(dict.fromkeys(_INPUT.findall(text)))
    return PaperSources(frozenset(macros), figures, tables)


# --- provenance: where each output came from, and when each notebook last ran --------------


def _producer_map() -> dict[str, str]:
    out = {}
    for notebook, entry in EXPECTED_OUTPUTS.items():
        for name in (*entry["always"], *entry["rl"]):
            out[name] = notebook
    return out


def output_records(figures: Path) -> dict[str, tuple[str, float]]:
    """File name -> (notebook that writes it, time it was last written).

    This is the one place that knows where provenance lives: the notebook from the provenance
    file beside the figures when there is one (a JSON object ``{"files": {name: {"notebook":
    ..., "time": ...}}}``), else the notebooks' expected-output lists; the time is the later
    of the entry's (when its content was first written) and the file's modification time (a
    run that writes the same content again keeps the entry but rewrites the file)."""
    records: dict[str, tuple[str, float]] = {}
    for name, entry in _provenance_files(figures).items():
        if isinstance(entry, dict) and "notebook" in entry and "time" in entry:
            path = figures / name
            mtime = path.stat().st_mtime if path.exists() else 0.0
            records[name] = (str(entry["notebook"]), max(_seconds(entry["time"]), mtime))
    for name, notebook in _producer_map().items():
        path = figures / name
        if name not in records and path.exists():
            records[name] = (notebook, path.stat().st_mtime)
    return records


def _provenance_files(figures: Path) -> dict[str, object]:
    """The entries of the provenance file beside the figures (none when it is missing); a
    broken or foreign one is a ValueError naming it (``check_sources`` reports it)."""
    return read_provenance(figures)["files"]


def _manifest_files(figures: Path) -> dict[str, dict]:
    files = _provenance_files(figures)
    return {k: v for k, v in files.items() if isinstance(v, dict) and "profile" in v and "seed" in v}


def _run_of(entry: dict) -> tuple[object, object]:
    return entry.get("profile"), entry.get("seed")


def _changed_since_manifest(figures: Path) -> set[str]:
    """Files whose content no longer matches the provenance file's checksum (when there is one)."""
    if not (figures / PROVENANCE).exists():
        return set()
    try:
        return set(stale_files(figures))
    except ValueError:  # not a manifest of that format
        return set()


def _seconds(value: object) -> float:
    if isinstance(value, (int, float)):
        return float(value)
    when = dt.datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    if when.tzinfo is None:  # papermill and most manifests write UTC
        when = when.replace(tzinfo=dt.UTC)
    return when.timestamp()


def notebook_runs(build: Path) -> dict[str, float]:
    """Notebook -> start time of its last run, from the executed notebooks in ``build``
    (papermill's metadata); empty when there are none (a fresh clone)."""
    runs = {}
    folder = build / "notebooks"
    for path in sorted(folder.glob("[0-9][0-9]_*.ipynb")) if folder.is_dir() else []:
        try:
            meta = json.loads(path.read_text())["metadata"].get("papermill", {})
        except (OSError, ValueError, KeyError):
            continue
        if meta.get("start_time"):
            runs[path.stem] = _seconds(meta["start_time"])
    return runs


def check_sources(
    figures: Path, generated: Path, build: Path, tex: Path | None = None, slack_s: float = 1.0
) -> list[str]:
    """Problems with the manuscript's inputs (empty list: all there and fresh)."""
    used = paper_sources(tex)
    try:
        macros = read_macros(generated)
    except ValueError as err:
        macros, problems = {}, [str(err)]
    else:
        problems = _macro_problems(used.macros, generated, macros)
        defined = tex_macros(generated)
        if defined.get("RunProfile") == "paper":  # the counts of the committed data
            problems += count_problems({n: v for n, v in defined.items() if n in used.macros}, repo_root())
    try:
        records, manifest = output_records(figures), _manifest_files(figures)
    except ValueError as err:  # a broken provenance.json
        records, manifest = {}, {}
        problems.append(str(err))
    wanted = [f"{n}.pdf" for n in used.figures] + [f"{n}.tex" for n in used.tables]
    for name in wanted:
        if not (figures / name).exists():
            problems.append(f"the text uses {name}, which is not in {figures}")
    runs = notebook_runs(build)
    stamped = [(name, *records[name]) for name in wanted if name in records]
    written = read_written(generated)  # when a run last recorded each (the entry: first)
    stamped += [
        (f"\\{n}", macros[n]["source"], max(macros[n]["time"], written.get(n, 0.0)))
        for n in sorted(used.macros)
        if n in macros
    ]
    for label, notebook, when in stamped:
        start = runs.get(notebook)
        if start is not None and when + slack_s < start:
            problems.append(
                f"{label} is older than the last run of {notebook} "
                f"({_clock(when)} < {_clock(start)}): that run did not write it"
            )
    for name in sorted(set(wanted) & _changed_since_manifest(figures)):
        problems.append(f"{name} changed since its run recorded it in {PROVENANCE}: rerun its notebook")
    kinds = {(m.get("profile"), m.get("seed")) for n, m in macros.items() if n in used.macros}
    kinds |= {_run_of(e) for n, e in manifest.items() if n in wanted}
    if len(kinds) > 1:
        problems.append(
            f"the text's numbers come from different runs (profile, seed): {sorted(kinds, key=str)}"
        )
    return problems


def _macro_problems(used: frozenset[str], generated: Path, recorded: dict[str, dict]) -> list[str]:
    """Each macro the text uses must be defined in ``results.tex`` (what LaTeX reads) as
    ``results.json`` (the notebooks' record, with when and by whom) has it."""
    tex = generated / RESULTS_TEX
    if not tex.exists():
        return [f"{tex} is missing: run the notebooks first (make)"]
    defined = tex_macros(generated)
    if used and not defined:
        return [f"{tex} defines no macros (the text uses {len(used)}): run the notebooks again (make)"]
    problems = []
    for name in sorted(used):
        uses = f"the text uses \\{name}, which"
        if name not in recorded:
            problems.append(f"{uses} no notebook recorded in {generated / RESULTS_JSON}")
        elif name not in defined:
            problems.append(f"{uses} {tex} does not define (it is recorded in {RESULTS_JSON})")
        elif defined[name] != recorded[name]["value"]:
            problems.append(
                f"\\{name} is {defined[name]!r} in {tex} but {recorded[name]['value']!r} in {RESULTS_JSON}: "
                "results.tex was edited by hand or is stale"
            )
    return problems


def _clock(seconds: float) -> str:
    return dt.datetime.fromtimestamp(seconds, dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


# --- the PDF ------------------------------------------------------------------------------


# a fixed date for TeX (\\today, and any date a package writes): the same sources, the same PDF
REPRODUCIBLE_ENV = {"SOURCE_DATE_EPOCH": "0", "FORCE_SOURCE_DATE": "1"}


def _run(cmd: Sequence[str], cwd: Path | None = None) -> str:
    env = {**os.environ, **REPRODUCIBLE_ENV}
    done = subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).splitlines()[-30:])
        raise RuntimeError(f"{cmd[0]} failed (exit {done.returncode}):\n{tail}")
    return done.stdout


def check_pdf(pdf: Path, sources: PaperSources, page_range: tuple[int, int] = PAGE_RANGE) -> list[str]:
    """Problems with a built PDF: pages out of range, figures missing, ``??``, raw macro names."""
    problems = []
    info = _run(["pdfinfo", str(pdf)])
    pages = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))
    if not page_range[0] <= pages <= page_range[1]:
        problems.append(f"{pdf.name} has {pages} pages, expected {page_range[0]}-{page_range[1]}")
    text = _run(["pdftotext", "-layout", str(pdf), "-"])
    if "??" in text:
        line = next(x for x in text.splitlines() if "??" in x).strip()
        problems.append(f"undefined reference (??) in the PDF: {line[:80]!r}")
    raw = sorted(n for n in sources.macros if re.search(rf"\\?\b{n}\b", text))
    if raw:
        problems.append(f"macro names left unexpanded in the PDF: {raw}")
    captions = set(int(n) for n in re.findall(r"Figure (\d+):", text))
    n_figures = len(_figure_envs(Path(pdf).with_suffix(".tex"), tex_macros(Path(pdf).parent / "generated")))
    missing = sorted(set(range(1, n_figures + 1)) - captions)
    if missing:
        problems.append(f"figure captions missing from the PDF: {missing} of {n_figures}")
    fls = Path(pdf).with_suffix(".fls")
    if fls.exists():
        opened = fls.read_text()
        absent = [f for f in sources.figures if f"{f}.pdf" not in opened]
        if absent:
            problems.append(f"figures not embedded in the PDF: {absent}")
    return problems


def _figure_envs(tex: Path, values: dict[str, str]) -> list[str]:
    if not tex.exists():
        return []
    return re.findall(r"\\begin\{figure\}", resolve_conditionals(_strip_comments(tex.read_text()), values))


def latexmk_missing_message() -> str:
    return "make paper needs TeX Live and poppler: apt-get install -y --no-install-recommends " + " ".join(
        TEX_PACKAGES
    )


def build(
    figures: Path,
    out: Path,
    *,
    generated: Path | None = None,
    build_dir: Path | None = None,
    runs_build: Path | None = None,
    echo=print,
) -> Path:
    """Check the inputs, compile in ``build_dir`` and check the PDF; writes ``out``."""
    if shutil.which("latexmk") is None:
        raise RuntimeError(latexmk_missing_message())
    figures = Path(figures).resolve()
    generated = Path(generated or generated_dir(figures)).resolve()
    runs_build = Path(runs_build or repo_root() / "build").resolve()
    problems = check_sources(figures, generated, runs_build)
    if problems:
        raise RuntimeError("the paper's inputs are not ready:\n  " + "\n  ".join(problems))
    work = Path(build_dir or repo_root() / "build" / "paper").resolve()
    shutil.rmtree(work, ignore_errors=True)
    (work / "paper").mkdir(parents=True)
    for src in paper_dir().glob("*"):
        if src.suffix in (".tex", ".bib"):
            shutil.copy2(src, work / "paper" / src.name)
    shutil.copytree(generated, work / "paper" / "generated")
    (work / "figures").symlink_to(figures, target_is_directory=True)
    t0 = time.perf_counter()
    _run(
        ["latexmk", "-pdf", "-interaction=nonstopmode", "-halt-on-error", "-recorder", "-silent", MAIN],
        cwd=work / "paper",
    )
    echo(f"latexmk done in {time.perf_counter() - t0:.1f} s")
    pdf = work / "paper" / "pdgc.pdf"
    problems = check_pdf(pdf, paper_sources(values=tex_macros(generated)))
    if problems:
        raise RuntimeError("the PDF failed its checks:\n  " + "\n  ".join(problems))
    atomic_write(out, lambda p: shutil.copyfile(pdf, p))
    echo(f"wrote {out}")
    return Path(out)
