"""JupyterLab as a teacher meets it (``make lab``), in headless Chromium: a double-click opens a
notebook as a notebook with the project's kernel, its cells run, a slider re-scores the rule,
and a save writes the paired .ipynb while the unchanged .py stays byte for byte the same.

The server runs on a copy of the project's notebook in a temporary folder (bound to
127.0.0.1 on a free port, with a token) and is stopped by the test. Screenshots go to
build/lab-screenshots/.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from pdgc_core import make_model
from pdgc_core.publish import book, lab
from pdgc_core.publish.outputs import LAB
from pdgc_core.publish.widgets import READOUT_CLASS, policy_score

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = "01_classical_management.py"
SHOTS = ROOT / "build" / "lab-screenshots"


def _ready() -> str | None:
    if not Path(book.CHROMIUM).exists():
        return "needs Debian's chromium (make test installs it as root)"
    for module in ("playwright", "jupyterlab", "jupytext", "ipywidgets"):
        try:
            __import__(module)
        except ImportError:
            return f"needs {module}"
    return None


pytestmark = [pytest.mark.slow, pytest.mark.skipif(_ready() is not None, reason=str(_ready()))]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _project_copy(tmp: Path) -> Path:
    """A checkout-like folder: what Lab needs of the project, and one notebook."""
    root = tmp / "clone"
    (root / "notebooks").mkdir(parents=True)
    for name in ("pyproject.toml", "jupytext.toml"):
        shutil.copy(ROOT / name, root / name)
    shutil.copytree(ROOT / lab.SETTINGS, root / lab.SETTINGS)
    shutil.copy(ROOT / "notebooks" / NOTEBOOK, root / "notebooks" / NOTEBOOK)
    return root


@pytest.fixture
def server(tmp_path):
    root = _project_copy(tmp_path)
    prefix = tmp_path / "prefix"
    lab.install_kernel(prefix)
    home = tmp_path / "home"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PDGC_", "JUPYTER"))}
    env.update(
        PYTHONPATH=str(ROOT),  # the kernel imports this checkout's package
        JUPYTER_PATH=str(prefix / "share" / "jupyter"),
        JUPYTER_CONFIG_DIR=str(home / "config"),
        JUPYTER_DATA_DIR=str(home / "data"),
        JUPYTER_RUNTIME_DIR=str(home / "runtime"),
        JUPYTERLAB_SETTINGS_DIR=str(home / "user-settings"),
        JUPYTERLAB_WORKSPACES_DIR=str(home / "workspaces"),
        HOME=str(home),
    )
    port, token = _free_port(), secrets.token_hex(16)
    log = (tmp_path / "lab.log").open("w")
    cmd = lab.lab_command(root, port=port, token=token, browser=False)
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                with urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("JupyterLab did not start:\n" + (tmp_path / "lab.log").read_text()[-3000:])
            time.sleep(0.5)
        yield {"base": base, "token": token, "root": root}
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


READOUT = f".{READOUT_CLASS}"
# every code cell has run: a number in its prompt
ALL_RAN = """() => [...document.querySelectorAll('.jp-NotebookPanel .jp-CodeCell .jp-InputPrompt')]
  .every(p => /\\[\\d+\\]/.test(p.textContent))"""


def _wait_all_ran(page, server: dict, timeout_s: float = 240) -> None:
    """Every cell has run and the server says the kernel is idle."""
    page.wait_for_function(ALL_RAN, timeout=timeout_s * 1000)
    deadline = time.monotonic() + timeout_s
    url = f"{server['base']}/api/kernels?token={server['token']}"
    while time.monotonic() < deadline:
        with urllib.request.urlopen(url, timeout=5) as r:
            if all(k["execution_state"] == "idle" for k in json.loads(r.read())):
                return
        time.sleep(0.5)
    raise TimeoutError("the kernel stayed busy")


def test_lab_opens_runs_moves_a_slider_and_saves_without_a_diff(server):
    from playwright.sync_api import sync_playwright

    root = server["root"]
    py = root / "notebooks" / NOTEBOOK
    before, written = py.read_bytes(), py.stat().st_mtime_ns
    SHOTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=book.CHROMIUM, args=list(book.CHROMIUM_ARGS))
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.set_default_timeout(60_000)
        page.goto(f"{server['base']}/lab/tree/notebooks?token={server['token']}")
        item = page.locator(".jp-DirListing-item", has_text=NOTEBOOK)
        item.dblclick()
        cells = page.locator(".jp-NotebookPanel .jp-Cell")
        cells.nth(10).wait_for()  # a notebook, not a text editor
        kernel = page.locator(".jp-NotebookPanel .jp-KernelName, .jp-NotebookPanel .jp-Toolbar-kernelName")
        page.wait_for_function(
            "t => [...document.querySelectorAll('.jp-KernelName, .jp-Toolbar-kernelName')]"
            ".some(e => e.textContent.includes(t))",
            arg=lab.KERNEL_DISPLAY,
        )
        assert lab.KERNEL_DISPLAY in kernel.first.inner_text()
        page.screenshot(path=str(SHOTS / "lab-opened.png"))
        page.locator(".lm-MenuBar-itemLabel", has_text=re.compile(r"^Run$")).click()
        page.locator(".lm-Menu-itemLabel", has_text=re.compile(r"^Run All Cells$")).click()
        readouts = page.locator(READOUT)
        readouts.nth(3).wait_for(timeout=240_000)  # the four sliders of Models 1 and 3
        _wait_all_ran(page, server)
        first = readouts.first
        shown = first.inner_text()
        value = page.locator(".widget-slider .widget-readout").first
        start = value.inner_text()
        handle = page.locator(".widget-slider .noUi-handle").first
        handle.scroll_into_view_if_needed()
        box = handle.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] / 2 + 25, box["y"] + box["height"] / 2, steps=5)
        page.mouse.up()
        changed = "([e, old]) => e.textContent.trim() !== old"
        page.wait_for_function(changed, arg=[value.element_handle(), start])
        level = float(value.inner_text())
        # the known truth: the package's own score at the slider's new level (seed 0, 1000 episodes)
        want = policy_score(make_model("model1"), "cesc", 1000, 0)({"X": level}).text()
        page.wait_for_function("([e, t]) => e.textContent.includes(t)", arg=[first.element_handle(), want])
        _wait_all_ran(page, server)
        page.wait_for_timeout(500)  # the histogram follows the readout
        page.screenshot(path=str(SHOTS / "lab-slider-moved.png"))
        moved = first.inner_text()
        cells.first.click()
        page.keyboard.press("Control+s")
        ipynb = py.with_suffix(".ipynb")
        deadline = time.monotonic() + 30
        while not (ipynb.exists() and py.stat().st_mtime_ns > written) and time.monotonic() < deadline:
            time.sleep(0.5)
        browser.close()
    assert ipynb.exists(), "saving did not write the paired .ipynb"
    assert py.stat().st_mtime_ns > written, "saving did not write the .py"
    saved = json.loads(ipynb.read_text())
    assert saved["metadata"]["kernelspec"]["name"] == lab.KERNEL_NAME
    assert any(c.get("outputs") for c in saved["cells"] if c["cell_type"] == "code")
    assert py.read_bytes() == before, "a save changed the unchanged notebook's .py"
    # its figure went to the working copy's build/lab/figures/: not to the committed figures/,
    # nor to the package's checkout
    assert (root / LAB / "fig_model1_cmort_cesc_policies_and_trajectories.png").is_file()
    assert not (root / "figures").exists()
    assert shown != moved and start != f"{level:.3f}"


def test_every_notebook_names_the_project_kernel():
    for path in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py")):
        header = path.read_text().split("# ---", 2)[1]
        assert f"#     name: {lab.KERNEL_NAME}\n" in header, path.name
        assert f"#     display_name: {lab.KERNEL_DISPLAY}\n" in header, path.name


def test_lab_runs_at_the_project_root_with_jupytext_as_the_default_viewer():
    cmd = lab.lab_command(ROOT, port=8888, token="t", browser=False)
    assert f"--ServerApp.root_dir={ROOT}" in cmd and (ROOT / "jupytext.toml").is_file()
    assert ("--allow-root" in cmd) == (os.geteuid() == 0)
    settings = json.loads((ROOT / lab.SETTINGS / "overrides.json").read_text())
    viewers = settings["@jupyterlab/docmanager-extension:plugin"]["defaultViewers"]
    assert viewers["python"] == "Jupytext Notebook"
