"""GP smoothing: the old hyperparameter search (sklearn's optimiser) against the new one
(:mod:`pdgc_core.rl.gpfit`), in one run, on the shipped PPO policies of Models 1-4.

Usage: ``python benchmarks/gp_fit.py [--models model1 ...] [--episodes 1000] [--out FILE.json]``;
``--new-only [--repeat K]`` times only the new fit (K times, the fastest and the median), for a
quick reading on an idle machine.

Per model, on the points and PPO actions the shipped PPO+GP was fitted to (the G_X, G_Y,
G_Z grids of App. C, rebuilt here by ``fit_gp``'s own steps):

* ``old_s``: sklearn ``GaussianProcessRegressor`` with ``fmin_l_bfgs_b`` from the study's
  kernel (3 random restarts up to 1000 points, none above: the code before), wall seconds
  for every harvested species, plus building the policy;
* ``new_s``: ``GPPolicy.fit`` as it is now, the same work;
* ``max_abs``: largest difference of the two smoothed policies' mortalities on the grids;
* PPO+GP mean reward on ``--episodes`` episodes (seed 0): the shipped policy ("today")
  with its 95 % interval, the new fit, and whether the new mean lies inside that interval.

CPU seconds are reported beside wall seconds, with the load average: on a busy machine
wall time says little.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor

from pdgc_core.rl import GPPolicy, load_pretrained
from pdgc_core.rl.gp import grids, study_kernel
from pdgc_core.strategies.evaluate import evaluate

MODELS = ["model1", "model2", "model3", "model4"]


def old_fit(spec, inputs: np.ndarray, targets: np.ndarray, seed: int) -> GPPolicy:
    """The search as it was: sklearn's optimiser, restarts only on small grids."""
    import warnings

    restarts = 3 if len(inputs) <= 1000 else 0
    thetas = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        for j in range(targets.shape[1]):
            gpr = GaussianProcessRegressor(
                kernel=study_kernel(), n_restarts_optimizer=restarts, random_state=seed
            ).fit(inputs, targets[:, j])
            thetas.append(gpr.kernel_.theta)
    return GPPolicy(spec, inputs, targets, thetas)


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def one_model(model: str, episodes: int) -> dict:
    shipped = load_pretrained(model, "gp")
    ppo = load_pretrained(model, "ppo")
    spec = shipped.spec
    seed = int(shipped.metadata.get("window_seed", 0))
    windows = {k: tuple(v) for k, v in shipped.metadata["windows"].items()}
    points, names = grids(spec, windows)
    assert np.allclose(points, shipped.inputs), "grid points differ from the shipped fit's"
    actions = np.asarray(ppo(points), dtype=float)
    old, old_s, old_cpu = timed(lambda: old_fit(spec, points, actions, seed))
    new, new_s, new_cpu = timed(lambda: GPPolicy.fit(spec, points, actions, seed=seed, groups=names))
    max_abs = float(np.abs(new(points) - old(points)).max())
    ev = evaluate(spec, {"today": shipped, "new": new, "old refit": old}, episodes, seed=0).summary
    ev = ev.set_index("policy")
    lo, hi = float(ev.loc["today", "ci_low"]), float(ev.loc["today", "ci_high"])
    new_mean = float(ev.loc["new", "mean_reward"])
    return {
        "model": model,
        "points": len(points),
        "species_fitted": spec.n_harvested,
        "old_s": round(old_s, 2),
        "old_cpu_s": round(old_cpu, 2),
        "new_s": round(new_s, 2),
        "new_cpu_s": round(new_cpu, 2),
        "old_kernels": old.kernels,
        "new_kernels": new.kernels,
        "max_abs_mortality": max_abs,
        "today_mean": float(ev.loc["today", "mean_reward"]),
        "today_ci": [lo, hi],
        "old_refit_mean": float(ev.loc["old refit", "mean_reward"]),
        "new_mean": new_mean,
        "new_within_today_ci": lo <= new_mean <= hi,
    }


def new_only(model: str, repeat: int) -> dict:
    """Wall and CPU seconds of the new fit alone, ``repeat`` times on the shipped grids."""
    shipped = load_pretrained(model, "gp")
    ppo = load_pretrained(model, "ppo")
    windows = {k: tuple(v) for k, v in shipped.metadata["windows"].items()}
    points, names = grids(shipped.spec, windows)
    actions = np.asarray(ppo(points), dtype=float)
    seed = int(shipped.metadata.get("window_seed", 0))
    runs = [
        timed(lambda: GPPolicy.fit(shipped.spec, points, actions, seed=seed, groups=names))[1:]
        for _ in range(repeat)
    ]
    walls = sorted(w for w, _ in runs)
    return {
        "model": model,
        "points": len(points),
        "new_s_min": round(walls[0], 2),
        "new_s_median": round(float(np.median(walls)), 2),
        "new_cpu_s_median": round(float(np.median([c for _, c in runs])), 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=MODELS)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--out", help="write the results as JSON")
    parser.add_argument("--new-only", action="store_true", help="time only the new fit")
    parser.add_argument("--repeat", type=int, default=3, help="runs per model with --new-only")
    args = parser.parse_args()
    if args.new_only:
        for model in args.models:
            row = new_only(model, args.repeat)
            row["load_average"] = [round(x, 2) for x in os.getloadavg()]
            print(json.dumps(row), flush=True)
        return
    rows = []
    for model in args.models:
        row = one_model(model, args.episodes)
        row["load_average"] = [round(x, 2) for x in os.getloadavg()]
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=2)
    print(f"{'model':8} {'points':>6} {'old s':>7} {'new s':>7} {'max|dM|':>8} {'today [CI]':>24} {'new':>7}")
    for r in rows:
        ci = f"{r['today_mean']:.2f} [{r['today_ci'][0]:.2f}, {r['today_ci'][1]:.2f}]"
        print(
            f"{r['model']:8} {r['points']:6d} {r['old_s']:7.1f} {r['new_s']:7.1f} "
            f"{r['max_abs_mortality']:8.4f} {ci:>24} {r['new_mean']:7.2f}"
            f"{'' if r['new_within_today_ci'] else '  (outside)'}"
        )


if __name__ == "__main__":
    main()
