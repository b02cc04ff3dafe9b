"""The shipped PPO agents act bit for bit as the reading logic they were saved for: a frozen
copy of it (plain json, torch and numpy, written out below) against the package's loader, on
a fixed batch of populations and times. Any new actor class or folder format must keep this."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
import torch
from torch.nn import functional

from pdgc_core.core.models import make_model
from pdgc_core.rl.algos.agent import load_agent
from pdgc_core.rl.pretrained import PRETRAINED_DIR

SHIPPED = sorted(p.parent for p in Path(PRETRAINED_DIR).glob("*/**/policy.json"))


def frozen_actions(folder: Path, pop: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Mortalities of a saved PPO folder as its format was first read (feed-forward agents)."""
    meta = json.loads((folder / "policy.json").read_text())
    weights = torch.load(folder / "policy.pt", map_location="cpu", weights_only=True)
    spec = make_model(meta["model"])
    obs = np.clip(pop / spec.obs_bound, 0.0, 1.0).astype(np.float32)
    if meta.get("time_feature"):
        clock = np.minimum(t.astype(float)[:, None] / spec.max_steps, 1.0).astype(np.float32)
        obs = np.concatenate([obs, clock], axis=1)
    norm = meta["obs_norm"]
    mean = np.asarray(norm["mean"], dtype=float)
    scale = np.sqrt(np.asarray(norm["var"], dtype=float) + float(norm["epsilon"]))
    obs = np.clip((obs - mean) / scale, -norm["clip"], norm["clip"]).astype(np.float32)
    x, i = torch.from_numpy(obs), 0
    with torch.no_grad():
        while f"mlp_extractor.policy_net.{i}.weight" in weights:
            w, b = (
                weights[f"mlp_extractor.policy_net.{i}.weight"],
                weights[f"mlp_extractor.policy_net.{i}.bias"],
            )
            x, i = torch.tanh(functional.linear(x, w, b)), i + 2
        a = functional.linear(x, weights["action_net.weight"], weights["action_net.bias"]).numpy()
    m = (np.clip(a, -1.0, 1.0) - np.float32(-1.0)) / np.float32(2.0)
    return np.clip(m.astype(float), 0.0, 1.0)


def test_every_shipped_agent_is_found():
    assert len(SHIPPED) >= 23  # five seeds of Models 1-4 (Model 2's too) and the time-aware ones


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: str(p.relative_to(PRETRAINED_DIR)))
def test_a_shipped_agent_acts_bit_for_bit_as_its_frozen_reading(folder):
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        policy = load_agent(folder)
        rng = np.random.default_rng(7)
        pop = rng.uniform(0.0, 2.0, size=(257, policy.spec.n_species))
        t = rng.integers(0, 230, size=257)
        got = policy(pop, t) if policy.time_aware else policy(pop)
        np.testing.assert_array_equal(got, frozen_actions(folder, pop, t))
    finally:
        torch.set_num_threads(old)
