"""Freed memory is reused: a loop of large temporaries stops page-faulting once the
allocator keeps what it frees (measured as minor page faults in a fresh process)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

CHURN = """
import json, resource, sys
import numpy as np
if sys.argv[1] == "reuse":
    from pdgc_core.utils.allocator import reuse_freed_memory
    assert reuse_freed_memory()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for i in range(400):  # temporaries of 0.8 to 16 MB, as batches of changing size make
    a = np.ones((i % 20 + 1) * 100_000)
    del a
print(json.dumps(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before))
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", CHURN, mode], capture_output=True, text=True, check=True)
    return int(json.loads(out.stdout))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_reusing_freed_memory_ends_the_page_faults_of_a_churning_loop():
    plain, reused = _faults("plain"), _faults("reuse")
    # glibc's threshold follows the largest block freed so far, so each cycle of growing sizes
    # maps (and faults in) fresh pages again; reused, the pages of the largest block (16 MB)
    # fault in once
    largest = 2_000_000 * 8 // 4096
    assert reused < 1.5 * largest
    assert plain > 3 * largest


TURNED_ON = """
import sys
sys.path.insert(0, "tests")
from pdgc_core.utils import allocator, runner
assert allocator.reuse_freed_memory.cache_info().currsize == 0
runner._execute("runner_tasks:draw", {"seed": 1}, 1)
print(allocator.reuse_freed_memory.cache_info().currsize)
"""


def test_every_runner_task_turns_it_on():
    out = subprocess.run([sys.executable, "-c", TURNED_ON], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"
