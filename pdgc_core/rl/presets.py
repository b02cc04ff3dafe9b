"""PPO hyperparameter presets: ``default`` (ours, chosen by measurement) and ``paper``.

Both use SB3's PPO with separate policy and value networks of two hidden layers of 64
tanh units and a state-independent Gaussian over actions in [-1, 1] (mapped linearly to
mortality in [0, 1]).

``paper`` mirrors the study's RLlib run (its defaults of the time) as far as SB3 allows:
4000 environment steps per iteration (8 environments x 500 steps), minibatch 128, 30
passes, learning rate 5e-5, gamma 0.99, GAE lambda 1.0, clip 0.3, value-loss weight 1,
no entropy bonus, no gradient clipping. What SB3 cannot mirror:

* RLlib added an adaptive KL penalty (coefficient 0.2) to the loss; SB3's PPO has no KL
  penalty (its ``target_kl`` stops an update early instead, a different mechanism), so
  none is used.
* RLlib's value-function clip (50) clipped the squared value error itself; SB3's
  ``clip_range_vf`` clips the change of the predicted value, so it is left off.
* RLlib's Gaussian took its log standard deviation from the network (state-dependent);
  SB3's is a free parameter per action.
* Initialisation differs (SB3 uses orthogonal initialisation).

``default`` (chosen by measured runs, the same for all four models): 256 environments x
32 steps per rollout (8192), minibatch 2048, 5 passes, learning rate 1e-3, GAE lambda
0.95, clip 0.2, plus three remedies for Model 1, where plain settings never learn to fish
(held-out honest reward -0.02 after 200 k steps: early noisy policies push the stock over
the tipping point and PPO retreats to zero mortality, where clipped actions give no
gradient):

* ``log_std_init=-2``: exploration noise of about 0.07 in mortality instead of 0.5, so
  exploring does not by itself crash a stock that tolerates little fishing;
* ``init_mortality=0.05``: the first policy fishes lightly instead of at M = 0.5;
* ``normalize_obs`` and ``normalize_reward``: observations (pop/4, all near 0.15) and
  rewards (Model 1 catches ~0.01 a year against a penalty up to -100) standardised by
  running statistics, which are stored with the policy.

Why these sizes: SB3's own work per environment step (policy forward pass in the rollout,
gradient passes in the update) is the same whichever VecEnv feeds it, so it caps the
speed-up of the batched VecEnv. Many environments per rollout spread SB3's per-call
rollout overhead; large minibatches and 5 passes cut the optimizer steps per sample, and
the higher learning rate keeps the learning per sample. Measured (seed 0, Model 3, one
torch thread, 65 k steps; speed-up of our VecEnv over DummyVecEnv in the same run, and the
held-out honest reward of the best evaluation in 1.2 M training steps):

* former default, 64 x 64, minibatch 256, 10 passes, lr 3e-4: 2.2 x; Model 3 70.6;
* 256 x 64, minibatch 2048, 10 passes, lr 3e-4: 4.4 x;
* 256 x 64, minibatch 4096, 10 passes, lr 3e-4: 5.0 x;
* 256 x 32, minibatch 2048, 8 passes, lr 1e-3: 4.8 x; Model 3 67.7;
* 256 x 16, minibatch 2048, 5 passes, lr 1e-3: 5.7 x; Model 3 68.6, Model 4 48.5;
* 256 x 32, minibatch 2048, 5 passes, lr 1e-3 (this preset): 5.8-6.6 x; Model 3 68.0,
  Model 4 52.5.

Held-out honest reward of the best evaluation (seed 0) of this preset: Model 1 1.62 at
0.4 M steps (256 x 64 with lr 3e-4: 1.16, lr 1e-3: 1.29), Model 2 19.80, Model 3 68.0,
Model 4 52.5 at 1.2 M; a Model 3 training takes about 25 s instead of 160 s. On 1000 evaluation
episodes (seed 0, honest; benchmarks/rl_quality.py) the shipped policies trained with it
score PPO / PPO+GP: Model 1 1.596 / 1.588 (tuned CEsc 1.624; GP on 401 points), Model 2
19.99 / 19.99 (CMort 19.82; trained for 2.4 M steps, learning rate decaying linearly),
Model 3 67.8 / 67.6 (CMort 62.8), Model 4 52.4 / 51.9 (CMort 43.7). The former default
(64 environments x 64 steps,
minibatch 256, 10 passes, learning rate 3e-4, the same remedies) scored Model 1 1.63,
Model 2 19.9, Model 3 70.6, Model 4 52.6. Earlier measurements that chose the remedies
(with the former sizes): Model 1 at 200 k steps: plain -0.02; with the normalisations only
-0.02; normalisations + log_std -1: 1.27; all remedies: 1.69 (tuned CEsc: 1.67). Model 3
at 600 k steps: all remedies 69.1 (log_std -1: 70.4; tuned CMort 63.0), so the remedies
cost the three-species models nothing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from typing import Any

__all__ = [
    "ACTIVATIONS",
    "FLAG_FIELDS",
    "PRESETS",
    "SCHEDULES",
    "Preset",
    "activation_class",
    "complete_hyperparameters",
    "field_range",
    "get_preset",
]

# activation name -> the torch.nn class (by name: torch is imported only when one is built)
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU"}


def activation_class(name: str) -> Any:
    """The ``torch.nn`` module class of activation ``name`` (one of :data:`ACTIVATIONS`)."""
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; known: {', '.join(ACTIVATIONS)}")
    from torch import nn

    return getattr(nn, ACTIVATIONS[name])


class _Linear:
    """SB3 learning-rate schedule ``lr * progress_remaining`` (a class, so that it pickles)."""

    def __init__(self, lr: float) -> None:
        self.lr = lr

    def __call__(self, progress_remaining: float) -> float:
        return self.lr * progress_remaining


SCHEDULES = ("constant", "linear")
_NO_RANGE = {"low": None, "high": None, "open_low": False}


def _schedule(lr: float, kind: str) -> Any:
    if kind not in SCHEDULES:
        raise ValueError(f"unknown lr_schedule {kind!r}; choose one of {', '.join(SCHEDULES)}")
    return _Linear(lr) if kind == "linear" else lr


def _field(
    default: Any,
    help: str,
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    open_high: bool = False,
    **more: Any,
) -> Any:
    """A settings field with its help text (shown by ``pdgc train --help``) and its range:
    ``low <= value <= high`` (``open_low=True``: ``low < value``; ``open_high=True``:
    ``value < high``); checked by :func:`_check_field` (:meth:`Preset.__post_init__`).
    ``more``: more of its flag (``choices``, ``metavar``). ``default=MISSING``: required."""
    rng = {"low": low, "high": high, "open_low": open_low, "open_high": open_high}
    return field(default=default, metadata={"help": help, "range": rng, **more})


def field_range(name: str) -> str:
    """The range of preset field ``name`` in words (e.g. ``in [0, 1]``); empty if it has none."""
    rng = next(f for f in fields(Preset) if f.name == name).metadata.get("range", _NO_RANGE)
    return _range_text(rng) if rng["low"] is not None else ""


def _range_text(rng: Mapping[str, Any]) -> str:
    low, high = rng["low"], rng["high"]
    left = "(" if rng["open_low"] else "["
    if high is None:
        return f"{'>' if rng['open_low'] else '>='} {low:g}"
    right = ")" if rng.get("open_high") else "]"
    return f"in {left}{low:g}, {high:g}{right}"


def _check_field(
    name: str, kind: str, value: Any, rng: Mapping[str, Any], label: str = "preset field"
) -> None:
    """Refuse ``value`` of field ``name`` (of a ``label``: a preset field, a train setting)
    unless it has the field's type and lies in its range."""
    name = f"{label} {name}"
    optional = kind.endswith("| None")
    if value is None and optional:
        return
    base = kind.removesuffix("| None").strip()
    if base == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        return
    if base == "str":
        if not isinstance(value, str):
            raise ValueError(f"{name} must be text, got {value!r}")
        return
    if base == "tuple[int, ...]":
        ok = isinstance(value, tuple) and value and all(_is_int(v) and v >= 1 for v in value)
        if not ok:
            raise ValueError(f"{name} must be one or more layer sizes >= 1, got {value!r}")
        return
    low, high = rng["low"], rng["high"]
    inside = _is_int(value) if base == "int" else _is_real(value)
    if inside and low is not None:
        below = high is None or (value < high if rng.get("open_high") else value <= high)
        inside = (value > low if rng["open_low"] else value >= low) and below
    if not inside:
        what = "an integer" if base == "int" else "a number"
        where = f" {_range_text(rng)}" if rng["low"] is not None else " (finite)"
        none = " or none" if optional else ""
        raise ValueError(f"{name} must be {what}{where}{none}, got {value!r}")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Preset:
    """Everything PPO is configured with, apart from the model and the seed. Every field
    but ``name`` and ``description`` is also a ``pdgc train`` flag (``n_envs`` ->
    ``--n-envs``), documented here where it is declared."""

    name: str
    n_envs: int = _field(64, "environments stepped together", 1)
    n_steps: int = _field(64, "steps per environment and rollout", 1)
    batch_size: int = _field(256, "minibatch size of the PPO update", 2)
    n_epochs: int = _field(10, "passes over each rollout", 1)
    learning_rate: float = _field(3e-4, "Adam learning rate", 0, 1, open_low=True)
    lr_schedule: str = _field(
        "constant",
        "learning-rate schedule: constant, or linear (decays to 0 at the last step)",
        choices=SCHEDULES,
    )
    gamma: float = _field(0.99, "discount factor", 0, 1)
    gae_lambda: float = _field(0.95, "GAE lambda", 0, 1)
    clip_range: float = _field(0.2, "PPO's clip of the probability ratio", 0, 1, open_low=True)
    clip_range_vf: float | None = _field(None, "clip of the value change (none: off)", 0, open_low=True)
    ent_coef: float = _field(0.0, "entropy bonus weight", 0)
    vf_coef: float = _field(0.5, "value-loss weight", 0)
    max_grad_norm: float = _field(0.5, "gradient-norm clip", 0, open_low=True)
    target_kl: float | None = _field(
        None, "stop an update past this KL divergence (none: off)", 0, open_low=True
    )
    log_std_init: float = _field(0.0, "initial log standard deviation of the action noise", -20, 2)
    init_mortality: float | None = _field(
        None,
        "initial mean mortality: the action head's bias starts at 2 M - 1 (none: SB3's M = 0.5)",
        0,
        1,
    )
    normalize_reward: bool = _field(
        False, "divide rewards by a running estimate of the return's spread (SB3 VecNormalize)"
    )
    normalize_obs: bool = _field(
        False,
        "standardise observations by running mean and variance (SB3 VecNormalize); the "
        "statistics are saved with the policy and applied by AgentPolicy",
    )
    net_arch: tuple[int, ...] = _field((64, 64), "hidden layer sizes of the policy and value networks")
    activation: str = _field("tanh", "activation of the hidden layers", choices=tuple(ACTIVATIONS))
    description: str = ""

    def __post_init__(self) -> None:
        """Refuse, naming the field and its range, any value outside its meaning (a discount
        above 1, a negative count, NaN ...): the library and ``pdgc train`` alike."""
        for f in fields(self):
            _check_field(f.name, str(f.type), getattr(self, f.name), f.metadata.get("range", _NO_RANGE))
        if self.lr_schedule not in SCHEDULES:
            raise ValueError(
                f"unknown lr_schedule {self.lr_schedule!r}; choose one of {', '.join(SCHEDULES)}"
            )
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; known: {', '.join(ACTIVATIONS)}")

    @property
    def rollout_size(self) -> int:
        return self.n_envs * self.n_steps

    def ppo_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``stable_baselines3.PPO``."""
        act = activation_class(self.activation)
        return {
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "learning_rate": _schedule(self.learning_rate, self.lr_schedule),
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range,
            "clip_range_vf": self.clip_range_vf,
            "ent_coef": self.ent_coef,
            "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
            "target_kl": self.target_kl,
            "policy_kwargs": {
                "net_arch": {"pi": list(self.net_arch), "vf": list(self.net_arch)},
                "activation_fn": act,
                "log_std_init": self.log_std_init,
            },
        }

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d


PAPER = Preset(
    name="paper",
    n_envs=8,
    n_steps=500,
    batch_size=128,
    n_epochs=30,
    learning_rate=5e-5,
    gamma=0.99,
    gae_lambda=1.0,
    clip_range=0.3,
    clip_range_vf=None,
    ent_coef=0.0,
    vf_coef=1.0,
    max_grad_norm=1e10,
    description="the study's RLlib settings as far as SB3 allows (see the module docstring)",
)

DEFAULT = Preset(
    name="default",
    n_envs=256,
    n_steps=32,
    batch_size=2048,
    n_epochs=5,
    learning_rate=1e-3,
    log_std_init=-2.0,
    init_mortality=0.05,
    normalize_reward=True,
    normalize_obs=True,
    description="chosen by measurement for all four models alike (see the module docstring)",
)

PRESETS: dict[str, Preset] = {p.name: p for p in (DEFAULT, PAPER)}

# the fields that are also ``pdgc train`` flags
FLAG_FIELDS = tuple(f for f in fields(Preset) if f.name not in ("name", "description"))


def get_preset(name: str | Preset | Mapping[str, Any], **overrides: Any) -> Preset:
    """A preset by name, with optional field overrides (``get_preset("default", n_envs=8)``);
    also a :class:`Preset` itself or its :meth:`Preset.to_dict` (as the task runner passes it)."""
    known = {f.name for f in fields(Preset)}
    if isinstance(name, Mapping):
        bad = sorted(set(name) - known)
        if bad:
            raise ValueError(f"unknown preset field(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
        name = Preset(**{**name, "net_arch": tuple(name.get("net_arch", Preset.net_arch))})
    if isinstance(name, Preset):
        preset = name
    elif name in PRESETS:
        preset = PRESETS[name]
    else:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    bad = sorted(set(overrides) - known)
    if bad:
        raise ValueError(f"unknown preset field(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    return replace(preset, **overrides) if overrides else preset


def complete_hyperparameters(recorded: Mapping[str, Any]) -> dict[str, Any]:
    """Recorded hyperparameters (JSON) with the fields they predate filled in with their
    defaults, so that adding a preset field does not make every saved agent look different."""
    defaults = {f.name: f.default for f in fields(Preset) if f.default is not MISSING}
    defaults["net_arch"] = list(defaults["net_arch"])
    return json.loads(json.dumps({**defaults, **dict(recorded)}))
