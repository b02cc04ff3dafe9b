"""Run every notebook headless (papermill) and regenerate the study's figures and tables.

The notebooks are jupytext percent-format ``.py`` files in ``notebooks/``; each is read
into memory, executed with the parameters ``profile``, ``seed``, ``figures_dir`` and
``runs_dir`` and saved with its outputs to ``<build>/notebooks/``. :data:`EXPECTED_OUTPUTS`
(from :data:`pdgc_core.publish.outputs.OUTPUTS`) lists the files each notebook must write; each
notebook's files are then entered into ``provenance.json`` beside them
(:mod:`pdgc_core.publish.provenance`). Kernels talk to papermill over IPC (local sockets), not TCP.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from unittest import mock

from pdgc_core.publish.outputs import expected_outputs, files_of, profile_figures, shown
from pdgc_core.publish.provenance import git_commit, record_outputs
from pdgc_core.publish.widgets import HEADLESS_ENV
from pdgc_core.study.profiles import get_profile
from pdgc_core.utils.checks import check_int
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.paths import repo_root

__all__ = [
    "EXPECTED_OUTPUTS",
    "expected_files",
    "notebook_paths",
    "previous_timings",
    "reproduce",
    "run_notebook",
]

# notebook -> {"always": files it always writes, "rl": files that need the RL part}
EXPECTED_OUTPUTS: dict[str, dict[str, tuple[str, ...]]] = expected_outputs()


def expected_files(notebook: str, rl: bool = True) -> list[str]:
    """Files ``notebook`` must write to the figures folder (with ``rl``: those needing PPO too)."""
    return files_of(notebook, rl)


def notebook_dir() -> Path:
    return repo_root() / "notebooks"


def notebook_paths(only: Iterable[str] | None = None, folder: Path | None = None) -> list[Path]:
    """The notebooks in run order; ``only`` picks some by name or number (``05``, ``results``)."""
    folder = folder or notebook_dir()
    paths = sorted(p for p in folder.glob("[0-9][0-9]_*.py"))
    if not paths:
        raise FileNotFoundError(f"no notebooks (NN_name.py) in {folder}")
    if not only:
        return paths
    chosen = []
    for name in only:
        # exact: the whole name, its number (05) or the name after the number (results)
        hits = [p for p in paths if name in (p.stem, p.stem[:2], p.stem[3:])]
        if not hits:
            raise ValueError(f"no notebook matches {name!r}; notebooks: {', '.join(p.stem for p in paths)}")
        chosen.extend(h for h in hits if h not in chosen)
    return sorted(chosen)


def run_notebook(
    path: Path,
    out_dir: Path,
    *,
    profile: str,
    seed: int,
    figures_dir: Path | None,
    runs_dir: Path | None,
    kernel_name: str = "python3",
    progress: bool = False,
) -> Path:
    """Execute one jupytext notebook with papermill; returns the executed ``.ipynb``.
    ``figures_dir`` or ``runs_dir`` None: the notebook's own default, as a run by hand has it.
    ``progress``: papermill's bar of cells on stderr, named for the notebook."""
    import jupytext
    import papermill as pm
    from traitlets.config import Config

    nb = jupytext.read(path)
    nb.metadata["kernelspec"] = {"name": kernel_name, "display_name": "Python 3", "language": "python"}
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{path.stem}.ipynb"
    # the kernel inherits $PDGC_HEADLESS: its widget cells draw a static figure
    with mock.patch.dict(os.environ, {HEADLESS_ENV: "1"}):
        pm.execute_notebook(
            nb,
            str(target),
            parameters={
                "profile": profile,
                "seed": int(seed),
                **({} if figures_dir is None else {"figures_dir": str(figures_dir)}),
                **({} if runs_dir is None else {"runs_dir": str(runs_dir)}),
            },
            kernel_name=kernel_name,
            cwd=str(path.parent),
            progress_bar={"desc": path.stem, "leave": True, "file": sys.stderr} if progress else False,
            log_output=False,
            # local sockets instead of TCP: nothing listens on the network, and the kernel does
            # not warn about unencrypted TCP at every start
            config=Config({"KernelManager": {"transport": "ipc"}}),
            kernel_manager_class=_quiet_shutdown_manager(),
        )
    return target


def _quiet_shutdown_manager() -> type:
    """A kernel manager that stops a kernel by request only.

    jupyter_client's shutdown first sends SIGINT to the kernel's whole process group, even
    when every cell has finished. ipykernel logs "KeyboardInterrupt caught in kernel." if it
    lands while a message is being handled, and the signal also reaches any process a cell
    started (a sweep's worker pool). A finished notebook has nothing to interrupt, so the
    shutdown skips it; an interrupt outside shutdown (a cell's timeout) is sent as before, and
    a kernel that does not stop on request is still killed.
    """
    from jupyter_client.manager import AsyncKernelManager

    class QuietShutdownKernelManager(AsyncKernelManager):
        async def _async_interrupt_kernel(self) -> None:
            if self.shutting_down:
                return
            await super()._async_interrupt_kernel()

    return QuietShutdownKernelManager


def reproduce(
    profile: str = "paper",
    seed: int = 0,
    *,
    only: Sequence[str] | None = None,
    build: str | os.PathLike[str] = "build",
    figures_dir: str | os.PathLike[str] | None = None,
    echo=print,
) -> dict[str, float]:
    """Run the notebooks in order; returns seconds per notebook. Stops at the first failure
    (the executed notebook, with its error, is still saved in the build folder)."""
    prof = get_profile(profile)
    seed = check_int(seed, "seed")
    paths = notebook_paths(only)
    build = Path(build).resolve()
    figures = profile_figures(prof.name, figures_dir, build).resolve()
    figures.mkdir(parents=True, exist_ok=True)
    runs = build / "runs"
    echo(f"pdgc reproduce: profile {prof.name} ({prof.description}), seed {seed}")
    where = {"notebooks": shown(build / "notebooks", page=False), "figures": shown(figures, page=False)}
    echo(f"  notebooks -> {where['notebooks']}   figures and tables -> {where['figures']}")
    times: dict[str, float] = {}
    commit = git_commit(repo_root())
    before = previous_timings(build / "notebooks" / "timings.json", prof.name)
    progress = sys.stderr.isatty()
    start = time.perf_counter()
    for i, path in enumerate(paths, 1):
        echo(f"[{i}/{len(paths)}] {path.stem} ...{_time_left(before, paths[i - 1 :])}", flush=True)
        t0 = time.perf_counter()
        since = time.time() - 1.0  # file times may be rounded down
        try:
            run_notebook(
                path,
                build / "notebooks",
                profile=prof.name,
                seed=seed,
                figures_dir=figures,
                runs_dir=runs,
                progress=progress,
            )
        except Exception as err:
            echo(f"    failed after {_clock(time.perf_counter() - t0)}")
            raise RuntimeError(
                f"notebook {path.stem} failed ({type(err).__name__}); "
                f"see {build / 'notebooks' / (path.stem + '.ipynb')}"
            ) from err
        times[path.stem] = time.perf_counter() - t0
        record_outputs(
            figures, path.stem, files_of(path.stem), profile=prof.name, seed=seed, commit=commit, since=since
        )
        echo(f"    done in {_clock(times[path.stem])}", flush=True)
    total = time.perf_counter() - start
    echo(f"all {len(paths)} notebooks done in {_clock(total)}")
    _write_timings(build / "notebooks" / "timings.json", {**before, **times}, total, prof.name, seed, commit)
    return times


def previous_timings(path: Path, profile: str) -> dict[str, float]:
    """Seconds per notebook of the previous run of ``profile`` in this build folder (empty if
    none, of another profile, or unreadable)."""
    try:
        data = json.loads(path.read_text())
        if data["profile"] != profile:
            return {}
        return {str(k): float(v) for k, v in data["notebooks_s"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _time_left(before: dict[str, float], remaining: Sequence[Path]) -> str:
    """`` (last run: 2.7 min; about 9.1 min left)`` from the previous run's times, if it had them all."""
    if not remaining or any(p.stem not in before for p in remaining):
        return ""
    left = sum(before[p.stem] for p in remaining)
    return f" (last run {_clock(before[remaining[0].stem])}; about {_clock(left)} left)"


def _write_timings(
    path: Path, times: dict[str, float], total: float, profile: str, seed: int, commit: str | None
) -> None:
    """The one record of the last run (in the build folder, not in the committed outputs):
    profile, seed, commit, when it finished and seconds per notebook."""
    finished = datetime.now(UTC).isoformat(timespec="seconds")
    data = {
        "profile": profile,
        "seed": seed,
        "commit": commit,
        "finished": finished,
        "total_s": round(total, 1),
        "notebooks_s": times,
    }
    atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2)))


def _clock(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min"
