"""A two-node Ray cluster for tests, inside a loopback-only network namespace.

The script runs under ``unshare --net --pid --fork --mount-proc``: its network has only
``lo`` (no traffic leaves the machine), and in its own process namespace ``ray stop`` sees
only this cluster's processes, which all end with the namespace."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

PORT = 6379

SCRIPT = textwrap.dedent(
    """
    set -eu
    ip link set lo up
    export RAY_USAGE_STATS_ENABLED=0 RAY_AUTH_TOKEN_PATH="$TMPD/token" PYTHONPATH="$EXTRA_PATH"
    "$PY" -c "import secrets; print(secrets.token_hex(32))" > "$RAY_AUTH_TOKEN_PATH"
    common="--node-ip-address 127.0.0.1 --num-cpus 1 --object-store-memory 80000000 --disable-usage-stats"
    trap '"$RAY" stop --force > /dev/null 2>&1 || true' EXIT
    "$RAY" start --head --port {port} --include-dashboard false --temp-dir "$RAYTMP" $common \
        > "$TMPD/head.log" 2>&1
    "$RAY" start --address 127.0.0.1:{port} $common > "$TMPD/node.log" 2>&1
    "$PY" "$DRIVER"
    """
)


def ray_cluster_available() -> str | None:
    """None when the test can start a cluster here, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs unshare and ip (util-linux, iproute2)"
    if not (Path(sys.executable).parent / "ray").exists():
        return "Ray (the 'distributed' extra) is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root here"
    return None


def run_on_cluster(driver: str, tmp_path: Path, extra_path: str = "", timeout: float = 600) -> str:
    """Run python code ``driver`` against a fresh two-node cluster at 127.0.0.1:PORT; return
    its output. The driver connects with ``address=ADDRESS`` (in its globals)."""
    reason = ray_cluster_available()
    if reason:
        pytest.skip(reason)
    tmpd = Path(tmp_path) / "rc"
    tmpd.mkdir()
    driver_file = tmpd / "driver.py"
    driver_file.write_text(f"ADDRESS = '127.0.0.1:{PORT}'\n" + textwrap.dedent(driver))
    script = tmpd / "cluster.sh"
    script.write_text(SCRIPT.format(port=PORT))
    env = {
        **os.environ,
        "TMPD": str(tmpd),
        "PY": sys.executable,
        "RAY": str(Path(sys.executable).parent / "ray"),
        "DRIVER": str(driver_file),
        "EXTRA_PATH": extra_path,
    }
    # Ray's socket paths must stay under 108 bytes: a short folder of its own in /tmp
    raytmp = tempfile.mkdtemp(prefix="pdgc-ray-", dir="/tmp")
    env["RAYTMP"] = raytmp
    cmd = ["unshare", "--net", "--pid", "--fork", "--kill-child", "--mount-proc", "bash", str(script)]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    finally:
        shutil.rmtree(raytmp, ignore_errors=True)
    if proc.returncode != 0:
        logs = "".join(p.read_text()[-2000:] for p in (tmpd / "head.log", tmpd / "node.log") if p.exists())
        raise AssertionError(f"cluster run failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}\n{logs}")
    return proc.stdout
