"""A resumable task runner: many independent tasks, one JSON row each, on a process pool or Ray.

Each :class:`Task` names a function (``"module:function"``, imported in the worker) and its
JSON keyword arguments; the function returns a JSON-serialisable dict, which the driver
writes to ``out_dir/<key>.json`` (temporary file, then rename) as soon as the task ends.
A rerun skips every key whose file is there, so stopping a sweep (Ctrl-C, kill -9, a lost
machine) loses at most the tasks in flight; a caller's ``reject`` hook may refuse a row that
is there (other settings, a field missing), which is then run again and reported.

Backends:

* ``"local"``: a pool of ``workers`` processes on this machine (spawned, not forked).
* ``"ray"``: one Ray task per :class:`Task`, declaring ``num_cpus``, retried up to
  ``retries`` times when its worker is lost, results taken as they finish (``ray.wait``).
  ``address="auto"`` (or ``host:port``) joins a running cluster; ``None`` starts a local
  Ray. Needs the ``distributed`` extra.

A task's function runs with its thread pools (BLAS, OpenMP, torch) limited to
``max(1, int(num_cpus))`` threads on every backend, so that its numbers do not depend on
where it ran.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pdgc_core.utils.allocator import reuse_freed_memory
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.lazy import resolve

__all__ = [
    "BACKENDS",
    "RunReport",
    "Runner",
    "Task",
    "check_backend",
    "check_ray_address",
    "host",
    "load_rows",
    "read_row",
    "row_paths",
    "run_tasks",
]

BACKENDS = ("local", "ray")
_KEY = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+-]*$")


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn`` (``"module:function"``) called with ``kwargs``."""

    key: str  # unique and filename-safe: the row goes to <out_dir>/<key>.json
    fn: str
    kwargs: dict = field(default_factory=dict)
    num_cpus: float = 1.0


@dataclass
class RunReport:
    """What a call of :func:`run_tasks` did: keys finished now, skipped (already there),
    failed (key -> one-line message) and redone (key -> why the row there did not count)."""

    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0
    redone: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failed

    def __str__(self) -> str:
        redone = f" ({len(self.redone)} redone: their rows did not count)" if self.redone else ""
        return (
            f"{len(self.done)} done{redone}, {len(self.skipped)} already there, {len(self.failed)} failed "
            f"in {self.seconds:.1f} s"
        )


# --- in the worker -------------------------------------------------------------------------


def _limit_threads(threads: int) -> Any:
    """Cap BLAS/OpenMP pools (threadpoolctl, which scikit-learn brings) and torch."""
    try:
        import torch

        torch.set_num_threads(threads)
    except ImportError:
        pass
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn depends on it
        return None
    return threadpool_limits(limits=threads)


def _execute(fn: str, kwargs: dict, threads: int) -> dict:
    """Run one task in the worker; the row must be a JSON-serialisable dict."""
    reuse_freed_memory()
    limits = _limit_threads(threads)
    try:
        row = resolve(fn, "a runner task")(**kwargs)
    finally:
        if limits is not None:
            limits.restore_original_limits()
    if not isinstance(row, dict):
        raise TypeError(f"{fn} returned {type(row).__name__}, not a dict")
    json.dumps(row)  # fail in the worker, with the task's name, if it cannot be written
    return row


def _exit_with_parent(parent: int, every_s: float = 0.5) -> None:
    """Pool initialiser: end this worker when its driver (``parent``) dies. A killed driver
    leaves its workers blocked on the task queue, whose pipe never closes (each worker holds
    its write end), so they watch the parent's pid from a daemon thread instead."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="pdgc-parent-watch", daemon=True).start()


# --- in the driver -------------------------------------------------------------------------


def _threads(task: Task) -> int:
    return max(1, int(task.num_cpus))


def _check(tasks: list[Task]) -> None:
    seen: set[str] = set()
    for t in tasks:
        if not isinstance(t, Task):
            raise TypeError(f"run_tasks needs Task objects, got {type(t).__name__}")
        if not _KEY.match(t.key):
            raise ValueError(f"task key {t.key!r} is not filename-safe (letters, digits, _ . = + -)")
        if t.key in seen:
            raise ValueError(f"task key {t.key!r} appears twice")
        seen.add(t.key)
        module, sep, name = t.fn.partition(":")
        if not sep or not module or not name:
            raise ValueError(f"task {t.key}: fn must be 'module:function', got {t.fn!r}")
        if not t.num_cpus > 0:
            raise ValueError(f"task {t.key}: num_cpus must be > 0, got {t.num_cpus!r}")
        try:
            json.dumps(t.kwargs)
        except TypeError as err:
            raise ValueError(f"task {t.key}: kwargs are not JSON-serialisable ({err})") from None


Reject = Callable[[Task, dict], str | None]


def _redo(path: Path, task: Task, reject: Reject | None) -> str | None:
    """Why ``task`` must run: ``""`` when it has no row, the reason when its row does not
    count, ``None`` when the row there stands."""
    if not path.is_file():
        return ""
    try:
        row = read_row(path)
    except ValueError as err:
        return str(err)
    return reject(task, row) if reject is not None else None


def read_row(path: str | os.PathLike[str]) -> dict:
    """One row file; a one-line ``ValueError`` naming it when it is no JSON object."""
    try:
        row = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"{path} is not readable JSON ({_message(err)})") from None
    if not isinstance(row, dict):
        raise ValueError(f"{path} holds {type(row).__name__}, not a JSON object")
    return row


def _message(err: BaseException) -> str:
    text = f"{type(err).__name__}: {err}".strip().splitlines()
    return text[0] if text else type(err).__name__


def row_paths(out_dir: str | os.PathLike[str]) -> list[Path]:
    """The row files of ``out_dir`` (``<key>.json``), ordered by key; files whose name is no
    task key (starting with ``_`` or ``.``, e.g. a file of settings named _sweep.json) are not."""
    return [p for p in sorted(Path(out_dir).glob("*.json")) if _KEY.match(p.stem)]


def load_rows(out_dir: str | os.PathLike[str]) -> list[dict]:
    """Every readable row in ``out_dir``, ordered by key (:func:`row_paths`)."""
    rows = []
    for path in row_paths(out_dir):
        try:
            rows.append(read_row(path))
        except ValueError:
            continue
    return rows


RAY_CLIENT_PORT = 10001  # the port of a ray://HOST address without one


def _ray_endpoint(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a Ray address; ``auto`` is the cluster this machine last started
    (RAY_ADDRESS, else Ray's ``ray_current_cluster`` file); None when there is none to name."""
    text = address.strip()
    if text == "auto":
        text = os.environ.get("RAY_ADDRESS", "auto")
    if text == "auto":
        temp = os.environ.get("RAY_TMPDIR") or os.environ.get("TMPDIR") or "/tmp"  # as Ray looks
        current = Path(temp) / "ray" / "ray_current_cluster"
        try:
            text = current.read_text().strip()
        except OSError:
            return None  # Ray itself says at once that no instance runs here
    client = text.startswith("ray://")
    text = text.removeprefix("ray://")
    host_part, sep, port = text.rpartition(":")
    if not sep:
        return (text, RAY_CLIENT_PORT) if client else None
    if not port.isdigit():
        raise ValueError(f"Ray address {address!r} needs HOST:PORT (or auto), got port {port!r}")
    return host_part.strip("[]"), int(port)


def check_ray_address(address: str, timeout_s: float = 3.0) -> None:
    """Refuse (ValueError ``no Ray cluster at ADDRESS``) an address where nothing listens,
    in seconds and before anything is written: Ray's own connection retries for minutes,
    or, with token authentication on, blames the token."""
    endpoint = _ray_endpoint(address)
    if endpoint is None:
        return
    try:
        with socket.create_connection(endpoint, timeout=timeout_s):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        where = f"{endpoint[0]}:{endpoint[1]}"
        raise ValueError(
            f"no Ray cluster at {address} ({where}: {reason})"
            if where != address
            else f"no Ray cluster at {address} ({reason})"
        ) from None


def check_backend(backend: str, workers: int | None = None, address: str | None = None) -> None:
    """Refuse, before anything is written, a runner that cannot run: an unknown backend, a
    bad worker count, an address without the Ray backend, the Ray backend without Ray, or an
    address where no Ray cluster listens."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("--address is for --backend ray (the local backend runs on this machine)")
    if backend == "ray":
        if address is not None:
            check_ray_address(address)
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("--backend ray needs Ray: install the 'distributed' extra") from None


@dataclass(frozen=True)
class Runner:
    """Where and how tasks run: the backend, its workers (default: all cores of this machine,
    or of a Ray started here), a Ray cluster's address, and the progress bar."""

    backend: str = "local"
    workers: int | None = None
    address: str | None = None
    progress: bool = True

    def check(self) -> None:
        """One line, before anything is written, when this runner cannot run (:func:`check_backend`)."""
        check_backend(self.backend, self.workers, self.address)

    def run(
        self, tasks: Iterable[Task], out_dir: str | os.PathLike[str], reject: Reject | None = None
    ) -> RunReport:
        """:func:`run_tasks` with these settings."""
        return run_tasks(
            tasks, out_dir, backend=self.backend, workers=self.workers, address=self.address,
            progress=self.progress, reject=reject,
        )  # fmt: skip


def run_tasks(
    tasks: Iterable[Task],
    out_dir: str | os.PathLike[str],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retries: int = 2,
    progress: bool = True,
    reject: Reject | None = None,
) -> RunReport:
    """Run every task whose row is not yet in ``out_dir``; write each row as it finishes.

    ``reject(task, row)``: why a row already there does not count (``None``: it does); such
    a task runs again and ``report.redone`` says why. An unreadable row is always redone.

    ``workers``: processes of the local pool (default: the CPU count); with Ray, the CPUs
    of a Ray started here (default: all). ``retries``: new attempts for a task whose worker
    died (a task that raises fails at once, with its message in the report).
    """
    check_backend(backend, workers, address)
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries!r}")
    tasks = list(tasks)
    _check(tasks)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = RunReport()
    todo = []
    for t in tasks:
        why = _redo(out / f"{t.key}.json", t, reject)
        if why is None:
            report.skipped.append(t.key)
        else:
            if why:
                report.redone[t.key] = why
            todo.append(t)
    start = time.perf_counter()
    bar = _Bar(len(tasks), len(report.skipped), progress)
    try:
        if todo:
            run = _run_local if backend == "local" else _run_ray
            run(todo, out, report, bar, workers=workers, address=address, retries=retries)
    finally:
        bar.close()
        report.seconds = time.perf_counter() - start
    return report


class _Bar:
    """tqdm bar: tasks done (of all), failed, ETA from this run's pace."""

    def __init__(self, total: int, already: int, enabled: bool) -> None:
        from pdgc_core.utils.progress import progress_bar

        self.bar = progress_bar(total, desc="tasks", enabled=enabled, initial=already, unit="task")
        self.failed = 0

    def done(self) -> None:
        self.bar.update(1)

    def fail(self) -> None:
        self.failed += 1
        self.bar.set_postfix(failed=self.failed)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _record(out: Path, key: str, row: dict, report: RunReport, bar: _Bar) -> None:
    text = json.dumps(row, indent=1, sort_keys=True)
    atomic_write(out / f"{key}.json", lambda p: p.write_text(text + "\n"))
    report.done.append(key)
    bar.done()


def _fail(key: str, message: str, report: RunReport, bar: _Bar) -> None:
    report.failed[key] = message
    bar.fail()


def _run_local(
    todo: list[Task],
    out: Path,
    report: RunReport,
    bar: _Bar,
    *,
    workers: int | None,
    address: str | None,
    retries: int,
) -> None:
    import multiprocessing

    n = int(workers or os.cpu_count() or 1)
    context = multiprocessing.get_context("spawn")

    def new_pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(n, context, initializer=_exit_with_parent, initargs=(os.getpid(),))

    pending = deque(todo)
    attempts: dict[str, int] = {}
    pool = new_pool()
    flying: dict[Future, Task] = {}
    try:
        while pending or flying:
            # no more in flight than workers: a kill loses at most these
            while pending and len(flying) < n:
                t = pending.popleft()
                flying[pool.submit(_execute, t.fn, t.kwargs, _threads(t))] = t
            finished, _ = wait(list(flying), return_when=FIRST_COMPLETED)
            broken = False
            for fut in finished:
                t = flying.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    broken = True
                    attempts[t.key] = attempts.get(t.key, 0) + 1
                    if attempts[t.key] > retries:
                        _fail(t.key, f"worker lost {attempts[t.key]} times", report, bar)
                    else:
                        pending.appendleft(t)
                except Exception as err:
                    _fail(t.key, _message(err), report, bar)
                else:
                    _record(out, t.key, row, report, bar)
            if broken:
                # every task of a broken pool is lost; start a fresh pool for the rest
                for fut, t in list(flying.items()):
                    fut.cancel()
                    pending.appendleft(t)
                flying.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = new_pool()
    finally:
        pool.shutdown(wait=not flying, cancel_futures=True)


def _run_ray(
    todo: list[Task],
    out: Path,
    report: RunReport,
    bar: _Bar,
    *,
    workers: int | None,
    address: str | None,
    retries: int,
) -> None:
    try:
        import ray
        from ray.exceptions import RayError, RayTaskError
    except ImportError:
        raise RuntimeError("the ray backend needs Ray: install the 'distributed' extra") from None
    started = False
    if not ray.is_initialized():
        opts: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None:
            opts.update(address="local", num_cpus=workers)
        else:
            opts.update(address=address)
        # the driver imports "module:function" targets from the same code as the workers
        ray.init(**opts)
        started = True
    try:
        remote = ray.remote(_execute)
        refs = {
            remote.options(num_cpus=t.num_cpus, max_retries=retries, name=t.key).remote(
                t.fn, t.kwargs, _threads(t)
            ): t
            for t in todo
        }
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                t = refs.pop(ref)
                try:
                    row = ray.get(ref)
                except RayTaskError as err:
                    cause = getattr(err, "cause", None) or err
                    _fail(t.key, _message(cause), report, bar)
                except RayError as err:
                    _fail(t.key, f"lost after {retries} retries: {_message(err)}", report, bar)
                else:
                    _record(out, t.key, row, report, bar)
    finally:
        if started:
            ray.shutdown()


def host() -> str:
    """This machine's name, for rows that say where they ran."""
    return socket.gethostname()
