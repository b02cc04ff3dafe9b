"""A training run in a child process killed with ``kill -9`` once it has checkpointed past a
number of steps (the resume tests of :mod:`pdgc_core.rl.train`)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def newest_checkpoint_steps(out: Path) -> int:
    names = [p.name.removeprefix("ckpt_") for p in (out / "checkpoints").glob("ckpt_*")]
    return max(map(int, names), default=0)


def kill_9_after(code: str, out: Path, steps: int, pause: float) -> None:
    """Run ``python -c code out``; ``pause`` seconds after its checkpoint at ``steps`` or
    later, kill it with SIGKILL (nothing of it runs after that)."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    child = subprocess.Popen([sys.executable, "-c", code, str(out)], env=env)
    try:
        deadline = time.monotonic() + 300  # a loaded machine starts Python slowly
        while not (out / "checkpoints").is_dir() or newest_checkpoint_steps(out) < steps:
            assert child.poll() is None and time.monotonic() < deadline, "the child ended before its kill"
            time.sleep(0.02)
        time.sleep(pause)
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
