"""The task runner: rows independent of the number of workers, reruns skip finished
tasks, a killed sweep keeps every row it wrote, failures are reported with their message."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from pdgc_core.utils.runner import Task, load_rows, run_tasks

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))  # runner_tasks, for this process and the spawned workers

import runner_tasks  # noqa: E402


def _tasks(n: int, sleep: float = 0.0) -> list[Task]:
    return [Task(f"t{i:02d}", "runner_tasks:draw", {"seed": 100 + i, "sleep": sleep}) for i in range(n)]


def _expected(n: int) -> list[dict]:
    return [runner_tasks.draw(100 + i) for i in range(n)]


def test_one_worker_equals_two(tmp_path):
    one = run_tasks(_tasks(4), tmp_path / "one", workers=1, progress=False)
    two = run_tasks(_tasks(4), tmp_path / "two", workers=2, progress=False)
    assert one.ok and two.ok and sorted(one.done) == sorted(two.done) == [f"t{i:02d}" for i in range(4)]
    assert load_rows(tmp_path / "one") == load_rows(tmp_path / "two") == _expected(4)


def test_rerun_skips_finished_tasks(tmp_path):
    first = run_tasks(_tasks(2), tmp_path, workers=1, progress=False)
    again = run_tasks(_tasks(3), tmp_path, workers=1, progress=False)
    assert first.done == ["t00", "t01"]
    assert again.skipped == ["t00", "t01"] and again.done == ["t02"]
    assert load_rows(tmp_path) == _expected(3)


def test_a_rejected_or_unreadable_row_is_redone_and_said(tmp_path):
    run_tasks(_tasks(3), tmp_path, workers=1, progress=False)
    (tmp_path / "t01.json").write_text('{"x": ')  # truncated
    edited = {**_expected(3)[2], "edited": True}
    (tmp_path / "t02.json").write_text(json.dumps(edited))

    def reject(task: Task, row: dict) -> str | None:
        return "edited by hand" if row.get("edited") else None

    again = run_tasks(_tasks(3), tmp_path, workers=1, progress=False, reject=reject)
    assert again.skipped == ["t00"] and sorted(again.done) == ["t01", "t02"]
    assert again.redone["t02"] == "edited by hand" and "t01.json is not readable JSON" in again.redone["t01"]
    assert "2 done (2 redone" in str(again)
    assert load_rows(tmp_path) == _expected(3)


def test_failures_are_reported_and_others_finish(tmp_path):
    tasks = [
        *_tasks(2),
        Task("bad", "runner_tasks:fail", {"message": "no fish today"}),
        Task("list", "runner_tasks:not_a_row"),
        Task("missing", "runner_tasks:no_such_function"),
    ]
    report = run_tasks(tasks, tmp_path, workers=2, progress=False)
    assert sorted(report.done) == ["t00", "t01"]
    assert report.failed["bad"] == "RuntimeError: no fish today"
    assert "not a dict" in report.failed["list"]
    assert "no_such_function" in report.failed["missing"]
    assert not (tmp_path / "bad.json").exists()
    # a failed task is tried again by the next run
    assert sorted(run_tasks(tasks, tmp_path, workers=1, progress=False).failed) == ["bad", "list", "missing"]


def test_lost_worker_is_retried(tmp_path):
    marker = tmp_path / "died"
    tasks = [Task("phoenix", "runner_tasks:die_once", {"marker": str(marker), "seed": 7}), *_tasks(2)]
    report = run_tasks(tasks, tmp_path / "out", workers=2, progress=False)
    assert marker.exists() and report.ok
    assert json.loads((tmp_path / "out" / "phoenix.json").read_text()) == runner_tasks.draw(7)
    no_retry = run_tasks(
        [Task("p2", "runner_tasks:die_once", {"marker": str(tmp_path / "d2"), "seed": 7})],
        tmp_path / "out2",
        workers=1,
        retries=0,
        progress=False,
    )
    assert "worker lost" in no_retry.failed["p2"]


@pytest.mark.parametrize(
    ("task", "message"),
    [
        (Task("a/b", "runner_tasks:draw"), "filename-safe"),
        (Task("k", "runner_tasks.draw"), "module:function"),
        (Task("k", "runner_tasks:draw", {"seed": object()}), "JSON"),
        (Task("k", "runner_tasks:draw", num_cpus=0), "num_cpus"),
    ],
)
def test_bad_tasks_are_refused(tmp_path, task, message):
    with pytest.raises(ValueError, match=message):
        run_tasks([task], tmp_path, progress=False)


def test_duplicate_keys_and_bad_options_are_refused(tmp_path):
    with pytest.raises(ValueError, match="twice"):
        run_tasks([*_tasks(1), *_tasks(1)], tmp_path, progress=False)
    with pytest.raises(ValueError, match="backend"):
        run_tasks(_tasks(1), tmp_path, backend="dask", progress=False)
    with pytest.raises(ValueError, match="workers"):
        run_tasks(_tasks(1), tmp_path, workers=0, progress=False)


KILLED_SWEEP = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {here!r})
    from pdgc_core.utils.runner import Task, run_tasks
    tasks = [Task(f"t{{i:02d}}", "runner_tasks:draw", {{"seed": 100 + i, "sleep": 0.5}}) for i in range(8)]
    if __name__ == "__main__":
        run_tasks(tasks, {out!r}, workers=2, progress=False)
    """
)


def test_killed_sweep_keeps_its_rows_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    script = tmp_path / "sweep.py"
    script.write_text(KILLED_SWEEP.format(here=str(HERE), out=str(out)))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(out.glob("t*.json"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, as a kill -9 would
        proc.wait()
    kept = sorted(p.stem for p in out.glob("t*.json"))
    assert 2 <= len(kept) < 8
    assert len(load_rows(out)) == len(kept)  # every row written is whole
    report = run_tasks(_tasks(8), out, workers=2, progress=False)
    assert report.skipped == kept and sorted(report.done + report.skipped) == [f"t{i:02d}" for i in range(8)]
    assert load_rows(out) == _expected(8)


def test_ray_cluster_rows_equal_local_rows(tmp_path):
    from raycluster import run_on_cluster

    local = run_tasks(_tasks(4), tmp_path / "local", workers=2, progress=False)
    out = run_on_cluster(
        f"""
        import json, sys
        sys.path.insert(0, {str(HERE)!r})
        from pdgc_core.utils.runner import Task, run_tasks
        tasks = [Task(f"t{{i:02d}}", "runner_tasks:draw", {{"seed": 100 + i}}) for i in range(4)]
        tasks.append(Task("bad", "runner_tasks:fail", {{"message": "no fish"}}))
        report = run_tasks(tasks, {str(tmp_path / "ray")!r}, backend="ray", address=ADDRESS, progress=False)
        print(json.dumps(report.failed))
        """,
        tmp_path,
        extra_path=str(HERE),
    )
    assert local.ok
    assert json.loads(out.strip().splitlines()[-1]) == {"bad": "RuntimeError: no fish"}
    assert load_rows(tmp_path / "ray") == load_rows(tmp_path / "local") == _expected(4)


ORPHANED_SWEEP = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {here!r})
    from pdgc_core.utils.runner import Task, run_tasks
    tasks = [Task(f"t{{i}}", "runner_tasks:record_pid", {{"folder": {pids!r}, "seed": i, "sleep": 60}})
             for i in range(4)]
    if __name__ == "__main__":
        run_tasks(tasks, {out!r}, workers=2, progress=False)
    """
)


def test_workers_exit_when_their_driver_is_killed(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    script = tmp_path / "sweep.py"
    script.write_text(ORPHANED_SWEEP.format(here=str(HERE), pids=str(pids), out=str(tmp_path / "out")))
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(pids.glob("*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        workers = [int(p.stem) for p in pids.glob("*.pid")]
        assert len(workers) == 2, "the workers did not start"
        os.kill(proc.pid, signal.SIGKILL)  # the driver alone: its workers are orphaned
        proc.wait()
        deadline = time.monotonic() + 10
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in workers), "workers outlived their driver"
    finally:
        for pid in [int(p.stem) for p in pids.glob("*.pid")]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)  # only this test's workers, by their pid
        if proc.poll() is None:
            proc.kill()


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, dead but not yet reaped by init, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _closed_port() -> int:
    """A loopback port where nothing listens (bound, then released)."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_sweep_on_a_dead_ray_address_fails_in_seconds_and_writes_nothing(tmp_path):
    address = f"127.0.0.1:{_closed_port()}"
    out = tmp_path / "sweep"
    argv = ["stability", "--strengths", "0.04", "--sets", "1", "--train-steps", "1000"]
    argv += ["--backend", "ray", "--address", address, "--out", str(out), "--quiet"]
    start = time.monotonic()
    # Ray's own connection retried for minutes here: a timeout fails the test instead
    proc = subprocess.run(
        [sys.executable, "-m", "pdgc_core", *argv], capture_output=True, text=True, timeout=90
    )
    assert time.monotonic() - start < 30
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith(f"pdgc: error: no Ray cluster at {address}")
    assert not out.exists()  # no _sweep.json, no folder


def test_ray_address_is_checked_before_ray_or_the_folder(tmp_path, monkeypatch):
    import socket

    from pdgc_core.utils.runner import check_ray_address

    dead = f"127.0.0.1:{_closed_port()}"
    monkeypatch.setitem(sys.modules, "ray", None)  # no Ray traffic at all: importing it fails
    with pytest.raises(ValueError, match=f"no Ray cluster at {dead}"):
        run_tasks(_tasks(1), tmp_path / "rows", backend="ray", address=dead, progress=False)
    assert not (tmp_path / "rows").exists()
    with pytest.raises(ValueError, match=f"no Ray cluster at ray://{dead}"):
        check_ray_address(f"ray://{dead}")
    monkeypatch.setenv("RAY_ADDRESS", dead)
    with pytest.raises(ValueError, match=f"no Ray cluster at auto \\({dead}: "):
        check_ray_address("auto")
    with socket.socket() as listening:  # something listens: the check lets Ray take over
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        check_ray_address(f"127.0.0.1:{listening.getsockname()[1]}")
    with pytest.raises(ValueError, match="HOST:PORT"):
        check_ray_address("127.0.0.1:port")
    with pytest.raises(ValueError, match="needs Ray"):  # no Ray here, no address: refused up front
        run_tasks(_tasks(1), tmp_path / "rows", backend="ray", progress=False)
    assert not (tmp_path / "rows").exists()
