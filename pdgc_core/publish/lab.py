"""JupyterLab for the course, as a teacher expects it (``make lab``).

* The server is rooted at the project folder, where ``jupytext.toml`` is: jupytext pairs each
  ``notebooks/NN_name.py`` with ``NN_name.ipynb``, so a save writes both.
* ``jupyter/lab/settings/overrides.json`` (the project's Lab settings) makes jupytext the
  default viewer of ``.py`` files: a double-click opens a notebook as a notebook.
* A kernel named for the project (``pdgc``, "Python 3 (pdgc)") is registered in the virtual
  environment; the notebooks' headers name it, so a save leaves an unchanged notebook's
  ``.py`` as it was.
* As root (containers, CI) the server needs ``--allow-root``.

``pdgc lab [--port N] [--ip IP] [--no-browser] [-- JUPYTER LAB OPTIONS]`` (``make lab
LAB_FLAGS="--port 8888 --no-browser"``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path

from pdgc_core.utils.paths import repo_root

__all__ = ["KERNEL_DISPLAY", "KERNEL_NAME", "SETTINGS", "install_kernel", "lab_command"]

KERNEL_NAME = "pdgc"
KERNEL_DISPLAY = "Python 3 (pdgc)"
SETTINGS = Path("jupyter") / "lab" / "settings"  # under the project folder


def install_kernel(prefix: str | os.PathLike[str] | None = None) -> Path:
    """Register the ``pdgc`` kernel (this Python) under ``prefix`` (default: this environment)."""
    from ipykernel.kernelspec import install

    where = install(kernel_name=KERNEL_NAME, display_name=KERNEL_DISPLAY, prefix=str(prefix or sys.prefix))
    return Path(where)


def lab_command(
    root: str | os.PathLike[str] | None = None,
    *,
    port: int | None = None,
    ip: str | None = None,
    token: str | None = None,
    browser: bool = True,
    extra: Sequence[str] = (),
) -> list[str]:
    """The ``jupyter lab`` command line for the project folder ``root`` (default: this one)."""
    root = Path(root or repo_root()).resolve()
    cmd = [
        sys.executable,
        "-m",
        "jupyterlab",
        f"--ServerApp.root_dir={root}",
        f"--LabApp.app_settings_dir={root / SETTINGS}",
        "--LabApp.default_url=/lab/tree/notebooks",
    ]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # JupyterLab refuses root without it
    if port is not None:
        cmd += [f"--ServerApp.port={int(port)}", "--ServerApp.port_retries=0"]
    if ip is not None or port is not None:
        cmd.append(f"--ServerApp.ip={ip or '127.0.0.1'}")
    if token is not None:
        cmd.append(f"--IdentityProvider.token={token}")
    if not browser:
        cmd.append("--no-browser")
    return [*cmd, *extra]
