"""Tuned classical policies for the notebooks: CMort and CEsc tuned on every model, and a
cache (``tuned_policies.json`` in the figures folder) that later notebooks reuse."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pdgc_core.core.models import MODEL_KEYS, MODELS, ModelSpec, make_model
from pdgc_core.strategies.policies import CEsc, CMort, Policy
from pdgc_core.strategies.tuning import TuningResult, tune
from pdgc_core.study.profiles import Profile, get_profile
from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.paths import output_dir

__all__ = ["TUNED_FILE", "classical_policies", "save_tuned", "tune_all", "tuned_policies", "tuned_summary"]

TUNED_FILE = "tuned_policies.json"


def tune_all(
    profile: str | Profile, seed: int = 0, models: Iterable[str] = MODEL_KEYS
) -> dict[str, dict[str, TuningResult]]:
    """Tune CMort and CEsc on each model with the profile's grid and episodes."""
    prof = get_profile(profile)
    return {
        key: {
            s: tune(key, s, grid=prof.grid, episodes=prof.tune_episodes, seed=seed) for s in ("cmort", "cesc")
        }
        for key in models
    }


def tuned_summary(results: Mapping[str, Mapping[str, TuningResult]]) -> pd.DataFrame:
    """Table of tuned values: one row per (model, strategy)."""
    rows = []
    for key, by_strategy in results.items():
        for strategy, res in by_strategy.items():
            best = res.best_row
            rows.append(
                {
                    "model": key,
                    "Model": MODELS[key].name,
                    "strategy": "CMort" if strategy == "cmort" else "CEsc",
                    "parameters": ", ".join(res.params),
                    "values": ", ".join(f"{v:.3f}" for v in res.best),
                    "mean_reward": float(best["mean_reward"]),
                    "se_reward": float(best["se_reward"]),
                    "survival": float(best["survival"]),
                    "grid_points": len(res.table),
                }
            )
    return pd.DataFrame(rows)


def save_tuned(
    results: Mapping[str, Mapping[str, TuningResult]], path: Path, profile: str, seed: int
) -> None:
    """Write the tuned values as JSON (atomically)."""
    data: dict[str, Any] = {"profile": profile, "seed": int(seed), "models": {}}
    for key, by_strategy in results.items():
        data["models"][key] = {
            s: {"params": r.params, "best": r.best, "mean_reward": float(r.best_row["mean_reward"])}
            for s, r in by_strategy.items()
        }
    atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2)))


def tuned_policies(
    profile: str | Profile,
    seed: int = 0,
    figures_dir: str | os.PathLike[str] | None = None,
    models: Iterable[str] = MODEL_KEYS,
) -> dict[str, dict[str, list[float]]]:
    """Tuned CMort/CEsc values per model: read from ``tuned_policies.json`` (written by the
    Methods notebook) when it matches the profile and seed, else tuned afresh and saved."""
    prof = get_profile(profile)
    models = list(models)
    path = output_dir(figures_dir) / TUNED_FILE
    if path.exists():
        data = json.loads(path.read_text())
        found = data.get("models", {})
        if (
            data.get("profile") == prof.name
            and data.get("seed") == int(seed)
            and all(k in found for k in models)
        ):
            return {k: {s: list(found[k][s]["best"]) for s in ("cmort", "cesc")} for k in models}
    results = tune_all(prof, seed, models)
    save_tuned(results, path, prof.name, seed)
    return {k: {s: r.best for s, r in v.items()} for k, v in results.items()}


def classical_policies(model: str | ModelSpec, tuned: Mapping[str, list[float]]) -> dict[str, Policy]:
    """The tuned CEsc and CMort policies of one model."""
    spec = make_model(model)
    return {
        "CEsc": CEsc(np.asarray(tuned["cesc"]), harvested=spec.harvested),
        "CMort": CMort(np.asarray(tuned["cmort"])),
    }
