"""``pdgc paper``, ``pdgc book``, ``pdgc lab`` and ``pdgc compare``: the Makefile's targets reach
the package through the one command line."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from pdgc_core.cli import COMMANDS
from pdgc_core.cli import main as pdgc
from pdgc_core.publish import lab

ROOT = Path(__file__).resolve().parents[1]


def test_pdgc_lab_passes_port_address_and_browser_to_jupyter(monkeypatch):
    """``make lab LAB_FLAGS="--port 8899 --ip 0.0.0.0 --no-browser"`` reaches jupyter lab."""
    calls = []
    monkeypatch.setattr(lab, "install_kernel", lambda: ROOT / "kernel")
    monkeypatch.setattr(subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert pdgc(["lab", "--port", "8899", "--ip", "0.0.0.0", "--no-browser", "--", "--ServerApp.x=1"]) == 0
    (cmd,) = calls
    assert "--ServerApp.port=8899" in cmd and "--ServerApp.ip=0.0.0.0" in cmd and "--no-browser" in cmd
    assert cmd[-1] == "--ServerApp.x=1" and "--" not in cmd


def test_the_makefile_calls_pdgc_not_the_modules():
    makefile = (ROOT / "Makefile").read_text()
    assert "python -m pdgc_core" not in makefile
    called = set(re.findall(r"\$\(BIN\)/pdgc (\w+)", makefile))
    assert {"paper", "book", "lab", "reproduce"} <= called <= set(COMMANDS)
    assert "$(BIN)/pdgc lab $(LAB_FLAGS)" in makefile


def test_pdgc_paper_check_names_what_is_missing(tmp_path, capsys):
    figures = tmp_path / "figures"
    figures.mkdir()
    assert pdgc(["paper", "check", "--figures", str(figures), "--build", str(tmp_path / "build")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("pdgc paper: ") and "results.tex is missing" in err


@pytest.mark.parametrize("command", ["paper", "book", "lab", "compare"])
def test_every_publishing_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        pdgc([command, "--help"])
    assert done.value.code == 0 and f"usage: pdgc {command}" in capsys.readouterr().out
