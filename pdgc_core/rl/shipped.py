"""The shipped best agents, read: ``pdgc_core/pretrained/<model>/agent/seed<S>/`` (written by
:func:`pdgc_core.study.shipped_agents.ship_agents`), and the ``agent:`` policy kind's builder.
``agent:pretrained`` loads the default seed's agent, ``agent:pretrained@3`` seed 3;
:func:`pdgc_core.study.shipped_agents.load_shipped_agent` with ``end_game=True`` wraps it in
its tuned end-game rule."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pdgc_core.core.models import ModelSpec
from pdgc_core.rl.pretrained import PRETRAINED_DIR, _base, _pretrained_arg

__all__ = [
    "AGENT_KIND",
    "END_GAME_FILE",
    "build_agent_policy",
    "load_agent_alone",
    "shipped_agent_dir",
    "shipped_agents",
]

AGENT_KIND = "agent"  # the folder under <model>/
END_GAME_FILE = "end_game.json"


def build_agent_policy(args: str, spec: ModelSpec) -> Any:
    """Builder of the ``agent:`` policy kind: ``agent:pretrained[@S]`` (the shipped best agent)
    or ``agent:DIR`` (any algorithm's saved agent)."""
    from pdgc_core.rl.algos.agent import build_agent

    if args == "pretrained" or args.startswith("pretrained@"):
        return load_agent_alone(spec, _pretrained_arg(args, "agent"))
    return build_agent(args, spec)


def _root(root: str | Path | None) -> Path:
    return PRETRAINED_DIR if root is None else Path(root)


def shipped_agents(model: str | ModelSpec, root: str | Path | None = None) -> dict[str, Any]:
    """The index (``agent/seeds.json``) of the agents shipped for ``model`` (under ``root``)."""
    spec = _base(model)
    path = _root(root) / spec.key / AGENT_KIND / "seeds.json"
    if not path.is_file():
        raise FileNotFoundError(f"no shipped agents for {spec.name}: {path} is missing")
    return json.loads(path.read_text())


def shipped_agent_dir(
    model: str | ModelSpec, seed: int | None = None, root: str | Path | None = None
) -> Path:
    """The folder of the shipped agent of ``model`` for training ``seed`` (default: the index's)."""
    spec = _base(model)
    index = shipped_agents(spec, root)
    seed = int(index["default"]) if seed is None else int(seed)
    if str(seed) not in index["scores"]:
        raise ValueError(
            f"no shipped agent seed {seed} for {spec.name}; shipped seeds: {', '.join(index['scores'])}"
        )
    return _root(root) / spec.key / AGENT_KIND / f"seed{seed}"


def load_agent_alone(model: str | ModelSpec, seed: int | None = None, root: str | Path | None = None) -> Any:
    """The shipped agent of ``model`` (an :class:`~pdgc_core.rl.algos.agent.AgentPolicy`)."""
    from pdgc_core.rl.algos.agent import AgentPolicy

    spec = _base(model)
    return AgentPolicy.load(shipped_agent_dir(spec, seed, root), spec)
