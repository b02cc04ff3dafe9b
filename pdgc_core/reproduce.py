"""Run every notebook headless (papermill) and regenerate the study's figures and tables.

The notebooks are jupytext percent-format ``.py`` files in ``notebooks/``; each is read
into memory, executed with the parameters ``profile``, ``seed``, ``figures_dir`` and
``runs_dir`` and saved with its outputs to ``<build>/notebooks/``. :data:`EXPECTED_OUTPUTS`
lists the files each notebook must write; the tests, the CI and the README use it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

from .cli_common import seed_int
from .paths import output_dir, repo_root
from .profiles import PROFILES, get_profile

__all__ = [
    "EXPECTED_OUTPUTS",
    "expected_files",
    "notebook_paths",
    "reproduce",
    "run_notebook",
    "setup_reproduce",
]

FIG, TAB = ("png", "pdf"), ("csv", "tex")

# notebook -> {"always": files it always writes, "rl": files that need the RL part}
EXPECTED_OUTPUTS: dict[str, dict[str, tuple[str, ...]]] = {
    "01_classical_management": {
        "always": tuple(f"fig_model1_cmort_cesc_policies_and_trajectories.{e}" for e in FIG),
        "rl": (),
    },
    "02_models": {
        "always": tuple(
            f"{n}.{e}"
            for n, ext in (
                ("table_models", TAB),
                ("fig_model1_fixed_points_vs_predation", FIG),
                ("fig_unharvested_trajectories", FIG),
            )
            for e in ext
        ),
        "rl": (),
    },
    "03_reinforcement_learning": {
        "always": tuple(f"table_mdp.{e}" for e in TAB),
        "rl": tuple(f"fig_ppo_learning_curves.{e}" for e in FIG),
    },
    "04_methods": {
        "always": tuple(
            f"{n}.{e}"
            for n, ext in (
                ("fig_tuning_cmort_cesc_all_models", FIG),
                ("fig_model4_cesc_tuning_ridge", FIG),
                ("table_tuned_policies", TAB),
            )
            for e in ext
        )
        + ("tuned_policies.json",),
        "rl": (),
    },
    "05_results": {
        "always": tuple(
            f"{n}.{e}"
            for n, ext in (
                *((f"fig_model{i}_reward_distributions", FIG) for i in range(1, 5)),
                ("fig_model4_episode_length_reward_histograms", FIG),
                ("fig_model4_cmort_tradeoff", FIG),
                ("table_model4_cmort_tradeoff", TAB),
                ("fig_summary_models_strategies", FIG),
                ("table_results", TAB),
            )
            for e in ext
        ),
        "rl": tuple(
            f"{n}.{e}"
            for n in (
                "fig_model4_ppo_gp_policy_projections",
                "fig_model4_ppo_policy_scatter",
                "fig_model4_ppo_gp_managed_timeseries",
                "fig_model1_ppo_and_ppo_gp_policies",
                "fig_seed_means_models_strategies",
            )
            for e in FIG
        )
        + tuple(f"table_probability_of_improvement.{e}" for e in TAB),
    },
    "06_stability": {
        "always": (),
        "rl": tuple(
            f"{n}.{e}" for n, ext in (("fig_model4_stability", FIG), ("table_stability", TAB)) for e in ext
        ),
    },
}


def expected_files(notebook: str, rl: bool = True) -> list[str]:
    """Files ``notebook`` must write to the figures folder (with ``rl``: those needing PPO too)."""
    if notebook not in EXPECTED_OUTPUTS:
        raise ValueError(f"unknown notebook {notebook!r}; choose one of {', '.join(EXPECTED_OUTPUTS)}")
    entry = EXPECTED_OUTPUTS[notebook]
    return list(entry["always"]) + (list(entry["rl"]) if rl else [])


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
        hits = [p for p in paths if p.stem == name or p.stem.startswith(f"{name}_") or name in p.stem]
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
    figures_dir: Path,
    runs_dir: Path,
    kernel_name: str = "python3",
) -> Path:
    """Execute one jupytext notebook with papermill; returns the executed ``.ipynb``."""
    import jupytext
    import papermill as pm

    nb = jupytext.read(path)
    nb.metadata["kernelspec"] = {"name": kernel_name, "display_name": "Python 3", "language": "python"}
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{path.stem}.ipynb"
    pm.execute_notebook(
        nb,
        str(target),
        parameters={
            "profile": profile,
            "seed": int(seed),
            "figures_dir": str(figures_dir),
            "runs_dir": str(runs_dir),
        },
        kernel_name=kernel_name,
        cwd=str(path.parent),
        progress_bar=False,
        log_output=False,
    )
    return target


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
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    paths = notebook_paths(only)
    build = Path(build).resolve()
    figures = output_dir(figures_dir).resolve()
    runs = build / "runs"
    echo(f"pdgc reproduce: profile {prof.name} ({prof.description}), seed {seed}")
    echo(f"  notebooks -> {build / 'notebooks'}   figures and tables -> {figures}")
    times: dict[str, float] = {}
    start = time.perf_counter()
    for i, path in enumerate(paths, 1):
        echo(f"[{i}/{len(paths)}] {path.stem} ...", flush=True)
        t0 = time.perf_counter()
        try:
            run_notebook(
                path, build / "notebooks", profile=prof.name, seed=seed, figures_dir=figures, runs_dir=runs
            )
        except Exception as err:
            echo(f"    failed after {_clock(time.perf_counter() - t0)}")
            raise RuntimeError(
                f"notebook {path.stem} failed ({type(err).__name__}); "
                f"see {build / 'notebooks' / (path.stem + '.ipynb')}"
            ) from err
        times[path.stem] = time.perf_counter() - t0
        echo(f"    done in {_clock(times[path.stem])}", flush=True)
    total = time.perf_counter() - start
    echo(f"all {len(paths)} notebooks done in {_clock(total)}")
    _write_timings(build / "notebooks" / "timings.json", times, total, prof.name, seed)
    return times


def _write_timings(path: Path, times: dict[str, float], total: float, profile: str, seed: int) -> None:
    data = {"profile": profile, "seed": seed, "total_s": round(total, 1), "notebooks_s": times}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def _clock(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _command(args: argparse.Namespace) -> int:
    try:
        reproduce(args.profile, args.seed, only=args.only, build=args.build, figures_dir=args.figures)
    except RuntimeError as err:
        print(f"pdgc: error: {err}", file=sys.stderr)
        return 1
    return 0


def setup_reproduce(p: argparse.ArgumentParser) -> None:
    """``pdgc reproduce``, a row of :data:`pdgc_core.cli.COMMANDS`."""
    p.description = (
        "Execute notebooks/*.py with papermill; executed notebooks go to BUILD/notebooks, "
        "figures and tables to figures/ (or --figures / $PDGC_FIGURES)."
    )
    p.add_argument(
        "--profile", default="paper", choices=list(PROFILES), help="amount of work (default: paper)"
    )
    p.add_argument("--seed", type=seed_int, default=0, help="seed of every random stream (default: 0)")
    p.add_argument(
        "--only", nargs="+", metavar="NAME", help="run only these notebooks (name or number, e.g. 05)"
    )
    p.add_argument("--build", default="build", help="build folder (default: build)")
    p.add_argument("--figures", default=None, help="figures folder (default: figures/ or $PDGC_FIGURES)")
    p.set_defaults(func=_command)
