"""Print every case of the command-line probe (tests/test_cli_bad_inputs.py) with its message.

    python scripts/probe_report.py [--markdown]

Each case runs in-process on copies of the shipped Model 1 agents (some damaged) in a
temporary folder; a line reads ``case | exit code | command line | stderr``, paths shown
relative to that folder (TMP) and to the repository (REPO).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_cli_bad_inputs import CASES, make_saved, run_case  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--markdown", action="store_true", help="a markdown table")
    args = parser.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        saved = make_saved(Path(tmp))
        if args.markdown:
            print("| # | case | exit | command | message |\n|---|---|---|---|---|")
        for i, (case, argv) in enumerate(CASES, 1):
            code, err = run_case(argv, saved)
            line = " / ".join(err.splitlines()) or "(nothing on stderr)"
            command = " ".join(["pdgc", *(a.format(**saved) for a in argv)])
            text = [_short(s, tmp) for s in (command, line)]
            ok = code == 2 and len(err.splitlines()) == 1 and line.startswith("pdgc: error: ")
            bad += not ok
            mark = "" if ok else " NOT REFUSED AS IT SHOULD BE"
            if args.markdown:
                cells = [str(i), case, str(code), f"`{text[0]}`", text[1].replace("|", "\\|") + mark]
                print("| " + " | ".join(cells) + " |")
            else:
                print(f"{i:3d} {case} | {code} | {text[0]} | {text[1]}{mark}")
    print(f"\n{len(CASES)} cases, {bad} not refused with one error line", file=sys.stderr)
    return 1 if bad else 0


def _short(text: str, tmp: str) -> str:
    return text.replace(str(Path(tmp).resolve()), "TMP").replace(tmp, "TMP").replace(str(ROOT), "REPO")


if __name__ == "__main__":
    raise SystemExit(main())
