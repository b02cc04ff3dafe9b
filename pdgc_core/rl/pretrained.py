"""The policies shipped with the package (``pdgc_core/pretrained/<model>/{ppo,gp}/``).

Each was produced by ``pdgc train`` with the default preset (the command and seed are in
its ``policy.json``) and smoothed by ``pdgc smooth`` (``gp.json``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..models import ModelSpec, make_model
from ..policies import Policy
from .gp import GPPolicy
from .policy import PPOPolicy

__all__ = ["PRETRAINED_DIR", "load_pretrained", "policy_kind_builder", "pretrained_dir"]

PRETRAINED_DIR = Path(__file__).resolve().parent.parent / "pretrained"
LOADERS: dict[str, Callable[[Path], Policy]] = {"ppo": PPOPolicy.load, "gp": GPPolicy.load}


def pretrained_dir(model: str | ModelSpec, kind: str = "ppo") -> Path:
    """Folder of the shipped ``kind`` policy of ``model`` (the base model, no variants)."""
    spec = make_model(model)
    if kind not in LOADERS:
        raise ValueError(f"unknown pretrained kind {kind!r}; choose one of {', '.join(LOADERS)}")
    if spec.variant is not None or spec.overrides:
        raise ValueError(
            f"pretrained policies exist for the base Models 1-4 only, not {spec.name} with "
            f"{spec.to_dict()}; train one with 'pdgc train'"
        )
    return PRETRAINED_DIR / spec.key / kind


def load_pretrained(model: str | ModelSpec, kind: str = "ppo") -> Policy:
    """The shipped PPO (``kind="ppo"``) or PPO+GP (``kind="gp"``) policy of ``model``."""
    folder = pretrained_dir(model, kind)
    if not folder.is_dir():
        raise FileNotFoundError(f"no pretrained {kind} policy for {make_model(model).name} in {folder}")
    return LOADERS[kind](folder)


def policy_kind_builder(kind: str) -> Callable[[str, ModelSpec], Policy]:
    """Builder for ``parse_policy``: ``kind:pretrained`` or ``kind:DIR``."""

    def build(args: str, spec: ModelSpec) -> Policy:
        if not args:
            raise ValueError(f"policy '{kind}:' needs a folder or 'pretrained' (e.g. {kind}:pretrained)")
        policy = load_pretrained(spec, kind) if args == "pretrained" else LOADERS[kind](Path(args))
        if (policy.spec.key, policy.spec.variant) != (spec.key, spec.variant):  # type: ignore[attr-defined]
            raise ValueError(f"policy in {args} was trained on {policy.spec.name}, not {spec.name}")  # type: ignore[attr-defined]
        return policy

    return build
