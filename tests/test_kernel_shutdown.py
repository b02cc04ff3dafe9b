"""A finished notebook's kernel is stopped without SIGINT (else the error line
"KeyboardInterrupt caught in kernel." in a successful ``make``)."""

from __future__ import annotations

import contextlib
import os
import signal
import time

import pytest

from pdgc_core.publish.reproduce import run_notebook

# A child of the kernel, in the kernel's process group (as a sweep's worker pool is), that
# writes a file when SIGINT reaches it and exits after 60 s.
_CHILD = """
import signal, sys, time
def hit(*_):
    open(sys.argv[1], "w").write("SIGINT")
    sys.exit(0)
signal.signal(signal.SIGINT, hit)
open(sys.argv[2], "w").write(str(__import__("os").getpid()))
time.sleep(60)
"""


@pytest.mark.slow
def test_shutdown_sends_no_interrupt_to_the_kernels_process_group(tmp_path):
    hit, ready = tmp_path / "sigint", tmp_path / "pid"
    (tmp_path / "child.py").write_text(_CHILD)
    nb = tmp_path / "nb.py"
    nb.write_text(
        '# %% tags=["parameters"]\nprofile = None\nseed = None\nfigures_dir = None\nruns_dir = None\n'
        "# %%\nimport subprocess, sys, time, os\n"
        f"args = [{str(tmp_path / 'child.py')!r}, {str(hit)!r}, {str(ready)!r}]\n"
        "child = subprocess.Popen([sys.executable, *args])\n"
        f"while not os.path.exists({str(ready)!r}):\n    time.sleep(0.05)\n"
    )
    try:
        run_notebook(nb, tmp_path / "out", profile="smoke", seed=0, figures_dir=tmp_path, runs_dir=tmp_path)
        time.sleep(1.0)  # a signal sent at shutdown has arrived by now
        assert not hit.exists(), "the kernel's shutdown sent SIGINT to its process group"
    finally:
        if ready.exists():
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(ready.read_text()), signal.SIGKILL)


def test_the_manager_still_interrupts_outside_shutdown():
    from pdgc_core.publish.reproduce import _quiet_shutdown_manager

    manager = _quiet_shutdown_manager()()
    sent = []

    async def record(signum):
        sent.append(signum)

    manager._async_signal_kernel = record  # what an interrupt (a cell's timeout) would send
    manager.provisioner = type("Running", (), {"has_process": True})()  # has_kernel
    manager._kernel_spec = type("Spec", (), {"interrupt_mode": "signal"})()
    import asyncio

    asyncio.run(manager._async_interrupt_kernel())
    manager.shutting_down = True
    asyncio.run(manager._async_interrupt_kernel())
    assert sent == [signal.SIGINT]
