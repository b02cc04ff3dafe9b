"""``pdgc paper``, ``pdgc book``, ``pdgc lab`` and ``pdgc compare``: the manuscript, the
course book, JupyterLab for the course and the comparison of two runs' tables
(:mod:`pdgc_core.publish`). The Makefile's ``paper``, ``book`` and ``lab`` targets call them.

A failed check or build is one line per problem on stderr and exit code 1; a bad input is
exit code 2, as in every ``pdgc`` command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pdgc_core.utils.paths import output_dir, repo_root

__all__ = ["setup_book", "setup_compare", "setup_lab", "setup_paper"]


def _paper(args: argparse.Namespace) -> int:
    from pdgc_core.publish.macros import generated_dir
    from pdgc_core.publish.paper import build, check_sources, paper_dir, paper_sources

    figures = output_dir(args.figures).resolve()
    generated = Path(args.generated) if args.generated else generated_dir(figures)
    runs_build = Path(args.build) if args.build else repo_root() / "build"
    try:
        if args.command_ == "check":
            problems = check_sources(figures, generated, runs_build)
            for p in problems:
                print(f"pdgc paper: {p}", file=sys.stderr)
            if not problems:
                print(f"pdgc paper: inputs complete and fresh ({len(paper_sources().macros)} macros)")
            return 1 if problems else 0
        out = Path(args.out) if args.out else paper_dir() / "pdgc.pdf"
        work = Path(args.work) if args.work else None
        build(figures, out, generated=generated, build_dir=work, runs_build=runs_build)
    except (RuntimeError, ValueError) as err:  # ValueError: a saved file that is broken
        print(f"pdgc paper: {err}", file=sys.stderr)
        return 1
    return 0


def setup_paper(p: argparse.ArgumentParser) -> None:
    """``pdgc paper {check,build}``, a row of :data:`pdgc_core.cli.COMMANDS`."""
    p.description = (
        "Check the manuscript's inputs (every macro, figure and table there and fresh, every count "
        "equal to what it counts), or build paper/pdgc.pdf with latexmk and check the PDF."
    )
    p.add_argument("command_", metavar="{check,build}", choices=["check", "build"], help="what to do")
    p.add_argument("--figures", default=None, help="figures folder (default: figures/)")
    p.add_argument("--generated", default=None, help="results macros folder (default: beside figures)")
    p.add_argument("--build", default=None, help="build folder of the notebook run (default: build/)")
    p.add_argument("--out", default=None, help="PDF to write (default: paper/pdgc.pdf)")
    p.add_argument("--work", default=None, help="scratch folder for LaTeX (default: build/paper)")
    p.set_defaults(func=_paper)


def _book(args: argparse.Namespace) -> int:
    from pdgc_core.publish.book import browse_book, build_book, notebooks_of_profile

    try:
        if args.command_ == "build":
            notebooks = args.notebooks
            if notebooks is None and args.profile is not None:
                notebooks = notebooks_of_profile(args.profile)
            build_book(notebooks, args.out, student=args.student, repository=args.repository)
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
    except (FileNotFoundError, RuntimeError, ValueError) as err:
        print(f"pdgc book: {err}", file=sys.stderr)
        return 1


def setup_book(p: argparse.ArgumentParser) -> None:
    """``pdgc book [build|check]``, a row of :data:`pdgc_core.cli.COMMANDS`."""
    p.description = "Build the course book from the executed notebooks, or check a built one in Chromium."
    p.add_argument(
        "command_",
        metavar="{build,check}",
        nargs="?",
        choices=["build", "check"],
        default="build",
        help="build the book (default), or check a built one in headless Chromium",
    )
    p.add_argument("--student", action="store_true", help="leave the solutions out")
    p.add_argument("--screenshots", default=None, help="for check: default build/book-screenshots")
    p.add_argument("--notebooks", default=None, help="executed notebooks (default: build/notebooks)")
    p.add_argument("--out", default=None, help="output folder (default: build/book or build/book-student)")
    p.add_argument(
        "--profile", default=None, help="run this profile's notebooks first unless already there (make book)"
    )
    p.add_argument("--repository", default=None, help="web address of the repository (default: origin)")
    p.set_defaults(func=_book)


def _lab(args: argparse.Namespace) -> int:
    import subprocess

    from pdgc_core.publish.lab import KERNEL_DISPLAY, KERNEL_NAME, install_kernel, lab_command

    where = install_kernel()
    print(f"pdgc lab: kernel {KERNEL_NAME!r} ({KERNEL_DISPLAY}) in {where}", file=sys.stderr)
    extra = args.extra[1:] if args.extra[:1] == ["--"] else args.extra  # the options after --
    cmd = lab_command(port=args.port, ip=args.ip, browser=not args.no_browser, extra=extra)
    return subprocess.call(cmd)


def setup_lab(p: argparse.ArgumentParser) -> None:
    """``pdgc lab``, a row of :data:`pdgc_core.cli.COMMANDS` (``make lab LAB_FLAGS=...``)."""
    p.description = (
        "Register the pdgc kernel and run JupyterLab at the project folder, opened on notebooks/; "
        "options after -- go to jupyter lab as they are."
    )
    p.add_argument("--port", type=int, default=None, help="port to listen on (default: JupyterLab's)")
    p.add_argument("--ip", default=None, help="address to listen on (default: JupyterLab's, localhost)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument("extra", nargs=argparse.REMAINDER, help="more jupyter lab options, after --")
    p.set_defaults(func=_lab)


def _compare(args: argparse.Namespace) -> int:
    from pdgc_core.publish.compare import compare_folders

    diffs = compare_folders(args.a, args.b)  # a bad folder: ValueError, exit code 2
    for d in diffs:
        verdict = "ok" if d.within(args.rtol) else "DIFFERS"
        detail = d.problem or f"max abs {d.max_abs:.3g}, max rel {d.max_rel:.3g}"
        print(f"{verdict:8s} {d.name}: {detail}")
    bad = [d for d in diffs if not d.within(args.rtol)]
    print(f"{len(diffs) - len(bad)} of {len(diffs)} shared tables within relative {args.rtol:g}")
    return 1 if bad else 0


def setup_compare(p: argparse.ArgumentParser) -> None:
    """``pdgc compare A B``, a row of :data:`pdgc_core.cli.COMMANDS`."""
    p.description = "Compare every CSV table two runs' figures folders share (exit 1 if one differs)."
    p.add_argument("a", help="the reference folder, e.g. figures")
    p.add_argument("b", help="the run to check")
    p.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (default: %(default)g)")
    p.set_defaults(func=_compare)
