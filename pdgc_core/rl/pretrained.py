"""The policies shipped with the package: ``pdgc_core/pretrained/<model>/seed<S>/{ppo,gp}/``.

Each model ships one PPO agent per training seed, produced by ``pdgc train`` with the default
preset (the command and seed are in its metadata, ``policy.json`` for the agents shipped so
far, saved in the first PPO format, ``agent.json`` for any trained since) and smoothed by
``pdgc smooth`` (``gp.json``). Both formats load as
:class:`~pdgc_core.rl.algos.agent.AgentPolicy`. ``seeds.json`` beside them lists the seeds,
each seed's PPO score on held-out episodes and the default seed.

The default (``ppo:pretrained``, ``gp:pretrained``) is chosen by :func:`median_seed`: the seed
whose PPO agent has the median honest mean reward on :data:`SELECTION_EPISODES` held-out
episodes (seed stream 2, the same episodes for every seed; never the evaluation episodes),
so that the default is a typical run of the method, not its luckiest. ``ppo:pretrained@3``
picks seed 3. Finding a folder needs no torch; loading a policy imports it.

Beside them, ``pdgc_core/pretrained/<model>/ppo-t/`` holds one time-aware PPO agent (trained
with the time feature, seed 0; ``ppo-t:pretrained``), and ``model1/optimal/`` the optimal
Model 1 policy of ``pdgc optimal`` (``optimal:pretrained``).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.simulate import Policy
from pdgc_core.rl.filenames import AGENT_META, AGENT_WEIGHTS, PPO_META, PPO_WEIGHTS, agent_metadata
from pdgc_core.utils.files import atomic_write

__all__ = [
    "KINDS",
    "PRETRAINED_DIR",
    "SELECTION_EPISODES",
    "build_gp",
    "build_ppo",
    "build_ppo_t",
    "default_seed",
    "load_pretrained",
    "median_seed",
    "pretrained_dir",
    "pretrained_seeds",
    "selection_scores",
    "ship_pretrained",
]

PRETRAINED_DIR = Path(__file__).resolve().parent.parent / "pretrained"
KINDS = ("ppo", "gp", "ppo-t")
SINGLE_SEED = {"ppo-t": 0}  # kinds shipped for one training seed, in <model>/<kind>/
SEEDS_FILE = "seeds.json"
SAVED = (AGENT_WEIGHTS, AGENT_META)  # the files of an agent trained in the one format
SELECTION_EPISODES = 1000
SELECTION_SEED = 0  # episode seed of the held-out selection episodes (stream 2)
RULE = (
    "the seed whose PPO agent has the median honest mean reward on {n} held-out episodes "
    "(episode seed {seed}, stream 2; the lower of the two middle ones for an even count)"
)


def _loader(kind: str) -> Callable[..., Policy]:
    """``load(folder, spec=None)`` of the ``kind`` policy class."""
    if kind in ("ppo", "ppo-t"):  # ppo-t: trained with the time feature, a time-aware policy
        from pdgc_core.rl.algos.agent import AgentPolicy

        return AgentPolicy.load
    from pdgc_core.rl.gp import GPPolicy

    return GPPolicy.load


def median_seed(scores: Mapping[int, float]) -> int:
    """The seed with the median score: seeds sorted by (score, seed), the middle one, the
    lower middle one for an even count. Never the best unless there are at most two."""
    if not scores:
        raise ValueError("median_seed needs at least one seed")
    ranked = sorted(scores, key=lambda s: (float(scores[s]), int(s)))
    return int(ranked[(len(ranked) - 1) // 2])


def selection_scores(
    model: str | ModelSpec, policies: Mapping[int, Policy], n_episodes: int = SELECTION_EPISODES
) -> dict[int, float]:
    """Honest mean reward of each seed's policy on the same held-out episodes (stream 2)."""
    from pdgc_core.rl.train import evaluate_held_out

    spec = make_model(model)
    return {
        int(s): evaluate_held_out(spec, p, SELECTION_SEED, n_episodes)["eval_mean_reward"]
        for s, p in policies.items()
    }


def _base(model: str | ModelSpec) -> ModelSpec:
    spec = make_model(model)
    if spec.variant is not None or spec.overrides:
        raise ValueError(
            f"pretrained policies exist for the base Models 1-4 only, not {spec.name} with "
            f"{spec.to_dict()}; train one with 'pdgc train'"
        )
    return spec


def _index(spec: ModelSpec) -> dict[str, Any]:
    path = PRETRAINED_DIR / spec.key / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no pretrained policies for {spec.name}: {path} is missing")
    return json.loads(path.read_text())


def pretrained_seeds(model: str | ModelSpec) -> list[int]:
    """The training seeds shipped for ``model``."""
    return [int(s) for s in _index(_base(model))["scores"]]


def default_seed(model: str | ModelSpec) -> int:
    """The seed ``ppo:pretrained`` and ``gp:pretrained`` use (see :func:`median_seed`)."""
    return int(_index(_base(model))["default"])


def pretrained_dir(model: str | ModelSpec, kind: str = "ppo", seed: int | None = None) -> Path:
    """Folder of the shipped ``kind`` policy of ``model`` for training ``seed`` (default:
    :func:`default_seed`); base models only, no variants."""
    spec = _base(model)
    if kind not in KINDS:
        raise ValueError(f"unknown pretrained kind {kind!r}; choose one of {', '.join(KINDS)}")
    if kind in SINGLE_SEED:
        if seed is not None and int(seed) != SINGLE_SEED[kind]:
            raise ValueError(f"the pretrained {kind} agent of {spec.name} is seed {SINGLE_SEED[kind]} only")
        return PRETRAINED_DIR / spec.key / kind
    if seed is None:
        seed = default_seed(spec)
    elif int(seed) not in pretrained_seeds(spec):
        shipped = ", ".join(map(str, pretrained_seeds(spec)))
        raise ValueError(f"no pretrained seed {seed} for {spec.name}; shipped seeds: {shipped}")
    return PRETRAINED_DIR / spec.key / f"seed{int(seed)}" / kind


def load_pretrained(model: str | ModelSpec, kind: str = "ppo", seed: int | None = None) -> Policy:
    """The shipped PPO (``kind="ppo"``), PPO+GP (``kind="gp"``) or time-aware PPO
    (``kind="ppo-t"``) policy of ``model``."""
    spec = make_model(model)
    folder = pretrained_dir(spec, kind, seed)
    if not folder.is_dir():
        raise FileNotFoundError(f"no pretrained {kind} policy for {spec.name} in {folder}")
    return _loader(kind)(folder, spec)


def _pretrained_arg(args: str, kind: str) -> int | None:
    """``pretrained`` -> None (the default seed), ``pretrained@3`` -> 3."""
    _, _, seed = args.partition("@")
    if not seed:
        return None
    if not seed.strip().isdigit():
        raise ValueError(f"policy '{kind}:{args}': the seed after @ must be a non-negative integer")
    return int(seed)


def _builder(kind: str) -> Callable[[str, ModelSpec], Policy]:
    """Builder for the ``kind`` row of :data:`pdgc_core.strategies.policies.POLICY_KINDS`:
    ``kind:pretrained``, ``kind:pretrained@S`` or ``kind:DIR``."""

    def build(args: str, spec: ModelSpec) -> Policy:
        if not args:
            raise ValueError(f"policy '{kind}:' needs a folder or 'pretrained' (e.g. {kind}:pretrained@0)")
        if args == "pretrained" or args.startswith("pretrained@"):
            policy = load_pretrained(spec, kind, _pretrained_arg(args, kind))
        else:
            policy = _loader(kind)(Path(args))
            algo = getattr(policy, "algo", "ppo")
            if algo != "ppo":
                raise ValueError(f"{args} holds a {policy.label} agent, not PPO: use --policy agent:{args}")
        if (policy.spec.key, policy.spec.variant) != (spec.key, spec.variant):  # type: ignore[attr-defined]
            raise ValueError(f"policy in {args} was trained on {policy.spec.name}, not {spec.name}")  # type: ignore[attr-defined]
        return policy

    return build


build_ppo = _builder("ppo")
build_gp = _builder("gp")
build_ppo_t = _builder("ppo-t")


def ship_pretrained(
    runs: str | Path,
    models: Iterable[str],
    seeds: Iterable[int],
    dest: str | Path = PRETRAINED_DIR,
    n_episodes: int = SELECTION_EPISODES,
) -> dict[str, dict[str, Any]]:
    """Copy the agents trained under ``runs/seed<S>/<model>/{ppo,gp}`` into ``dest`` and
    write each model's ``seeds.json`` with the held-out scores and the default seed."""
    from pdgc_core.core.artifacts import write_folder
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.rl.gp import GPPolicy

    out = {}
    seeds = sorted(int(s) for s in seeds)
    for model in models:
        spec = _base(model)
        ppo = {s: AgentPolicy.load(Path(runs) / f"seed{s}" / spec.key / "ppo", spec) for s in seeds}
        scores = selection_scores(spec, ppo, n_episodes)
        target = Path(dest) / spec.key
        for old in target.glob("seed*"):  # other shipped kinds (ppo-t, optimal) stay
            if old.is_dir() and old.name.removeprefix("seed").isdigit():  # not seeds.json
                shutil.rmtree(old)
        for s in seeds:
            src, dst = Path(runs) / f"seed{s}" / spec.key, target / f"seed{s}"
            # weights and metadata as one all-or-nothing folder, the learning curve beside it
            first_format = getattr(agent_metadata(src / "ppo"), "name", None) == PPO_META
            names = (PPO_WEIGHTS, PPO_META) if first_format else SAVED
            write_folder(dst / "ppo", {n: (src / "ppo" / n).read_bytes() for n in names})
            shutil.copy2(src / "ppo" / "progress.csv", dst / "ppo" / "progress.csv")
            # saved afresh in the current format, without the scatter table
            GPPolicy.load(src / "gp", spec).save(dst / "gp")
        index = {
            "model": spec.key,
            "rule": RULE.format(n=n_episodes, seed=SELECTION_SEED),
            "selection_episodes": n_episodes,
            "selection_stream": 2,
            "scores": {str(s): scores[s] for s in seeds},
            "default": median_seed(scores),
        }
        atomic_write(target / SEEDS_FILE, lambda p, d=index: p.write_text(json.dumps(d, indent=2)))
        out[spec.key] = index
    return out
