"""The registry of the DRL algorithms on the batched VecEnv: PPO, SAC, TD3, TQC and RecurrentPPO.

:data:`ALGORITHMS` is the registry: each row names its SB3 (or sb3-contrib) class and its
presets (frozen dataclasses, every field with a range, recorded in the saved folder as PPO's
preset is). :func:`pdgc_core.rl.train.train`, the one training loop, trains any of them on
:class:`~pdgc_core.rl.vecenv.FisheryVecEnv`, scores the deterministic policy every
``eval_every`` steps on held-out episodes (seed stream 2), keeps the best one and resumes
after a stop (the off-policy ones with their replay buffer). The saved folder (``agent.pt``:
the actor's weights as tensors, ``agent.json``: what they mean, ``manifest.json``) loads
without unpickling as :class:`~pdgc_core.rl.algos.agent.AgentPolicy`, which maps a batch of
populations to a batch of mortalities. Nothing here imports torch.

Off-policy algorithms (SAC, TD3, TQC) step many environments together: each call of the
VecEnv adds ``n_envs`` transitions to the replay buffer, ``train_freq`` such calls are made
between updates and each update takes ``gradient_steps`` gradient steps, so the ratio of
gradient steps to transitions is ``gradient_steps / (train_freq * n_envs)`` (1/8 in the
defaults, against SAC's usual 1). The defaults were reasoned; their evidence is the algorithm
screen at equal CPU budgets (``pdgc screen``, rows in ``figures/screen/``, one seed, held-out
best within 100 and 400 CPU-s of a 2-core machine at load 3-6). On Model 4 (DP value 55.1):
PPO 53.0 and 53.3 (58 k steps per CPU-s), SAC with 256 envs 45.8 and 52.8 (1.3 k), SAC with
64 envs 50.5 and 51.9 (340), TQC with 256 envs 30.0 and 50.6 (620), TQC with 64 envs 30.4 and
49.2 (190), RecurrentPPO 49.7 and 52.2 (8.5 k), TD3 10.2 and 10.2 (520: it never left a
collapsing policy). SAC's knobs, on 64 envs: updating every 4th VecEnv step 51.5 and 52.9
(1.3 k), 2 gradient steps per update 49.5 and 52.0 (1.4 k; both 1 gradient step per 32
transitions), minibatches of 128 50.5 and 50.8 (810). Fewer updates per transition (256
envs, or the same 64 updated less often) let SAC and TQC see more transitions in the same
time and end higher, but start slower; none reaches PPO at either budget. On Model 1
PPO reaches 1.61 (DP value 2.07), RecurrentPPO 1.64, and SAC, TQC and TD3 never leave a
collapsing policy, with any of the knobs above or with 256 envs (held-out best -5.4 to 0.0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from pdgc_core.rl.presets import (
    _NO_RANGE,
    ACTIVATIONS,
    PRESETS,
    Preset,
    _check_field,
    _field,
    activation_class,
    get_preset,
)

__all__ = [
    "ALGORITHMS",
    "Algorithm",
    "OffPolicyPreset",
    "RecurrentPreset",
    "algorithm_preset",
]


def _check_fields(preset: Any) -> None:
    for f in fields(preset):
        _check_field(f.name, str(f.type), getattr(preset, f.name), f.metadata.get("range", _NO_RANGE))
    if preset.activation not in ACTIVATIONS:
        raise ValueError(f"unknown activation {preset.activation!r}; known: {', '.join(ACTIVATIONS)}")


@dataclass(frozen=True)
class OffPolicyPreset:
    """The settings of SAC, TD3 and TQC (one dataclass: most fields are shared; fields an
    algorithm does not use are recorded but ignored, e.g. ``policy_delay`` by SAC)."""

    name: str
    n_envs: int = _field(64, "environments stepped together", 1)
    learning_rate: float = _field(1e-3, "Adam learning rate", 0, 1, open_low=True)
    buffer_size: int = _field(300_000, "replay buffer size (transitions)", 1)
    learning_starts: int = _field(10_000, "transitions collected before the first update", 0)
    batch_size: int = _field(512, "minibatch size of each gradient step", 2)
    tau: float = _field(0.005, "soft update rate of the target networks", 0, 1, open_low=True)
    gamma: float = _field(0.99, "discount factor", 0, 1)
    train_freq: int = _field(1, "VecEnv steps (n_envs transitions each) between updates", 1)
    gradient_steps: int = _field(8, "gradient steps per update", 1)
    net_arch: tuple[int, ...] = _field((256, 256), "hidden layer sizes of actor and critics")
    activation: str = _field("relu", f"activation of the hidden layers: {', '.join(ACTIVATIONS)}")
    ent_coef: float | None = _field(None, "SAC/TQC entropy weight (none: learned, 'auto')", 0)
    action_noise: float = _field(0.1, "TD3: std of the Gaussian exploration noise on actions", 0)
    policy_delay: int = _field(2, "TD3: critic updates per actor update", 1)
    target_policy_noise: float = _field(0.2, "TD3: std of the target policy smoothing noise", 0)
    n_quantiles: int = _field(25, "TQC: quantiles per critic", 1)
    top_quantiles_to_drop: int = _field(2, "TQC: top quantiles dropped per critic", 0)
    init_mortality: float | None = _field(
        0.05, "initial mean mortality of the actor (none: the algorithm's own, M = 0.5)", 0, 1
    )
    normalize_reward: bool = _field(True, "divide rewards by a running estimate of the return's spread")
    normalize_obs: bool = _field(True, "standardise observations (statistics saved with the agent)")
    description: str = ""

    def __post_init__(self) -> None:
        _check_fields(self)
        if self.top_quantiles_to_drop >= self.n_quantiles:
            raise ValueError(
                f"preset field top_quantiles_to_drop must be below n_quantiles ({self.n_quantiles}): "
                f"dropping {self.top_quantiles_to_drop} of {self.n_quantiles} quantiles per critic "
                "leaves TQC's critics nothing to learn from"
            )

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    def sb3_kwargs(self, algo: str) -> dict[str, Any]:
        """Keyword arguments of the SB3 (or sb3-contrib) class of ``algo``."""
        kw: dict[str, Any] = {
            "learning_rate": self.learning_rate,
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "train_freq": self.train_freq,
            "gradient_steps": self.gradient_steps,
        }
        policy_kwargs: dict[str, Any] = {
            "net_arch": list(self.net_arch),
            "activation_fn": activation_class(self.activation),
        }
        if algo in ("sac", "tqc"):
            kw["ent_coef"] = "auto" if self.ent_coef is None else self.ent_coef
        if algo == "td3":
            kw.update(policy_delay=self.policy_delay, target_policy_noise=self.target_policy_noise)
        if algo == "tqc":
            kw["top_quantiles_to_drop_per_net"] = self.top_quantiles_to_drop
            policy_kwargs["n_quantiles"] = self.n_quantiles
        kw["policy_kwargs"] = policy_kwargs
        return kw


@dataclass(frozen=True)
class RecurrentPreset(Preset):
    """PPO's settings plus the LSTM of sb3-contrib's RecurrentPPO (``MlpLstmPolicy``)."""

    lstm_hidden_size: int = _field(64, "LSTM hidden units (actor and critic each)", 1)
    n_lstm_layers: int = _field(1, "stacked LSTM layers", 1)

    def ppo_kwargs(self) -> dict[str, Any]:
        kw = super().ppo_kwargs()
        kw["policy_kwargs"].update(lstm_hidden_size=self.lstm_hidden_size, n_lstm_layers=self.n_lstm_layers)
        return kw


_PPO_LIKE = {
    "n_envs": 256,
    "n_steps": 32,
    "batch_size": 2048,
    "n_epochs": 5,
    "learning_rate": 1e-3,
    "log_std_init": -2.0,
    "init_mortality": 0.05,
    "normalize_reward": True,
    "normalize_obs": True,
}
_WHY = "reasoned from PPO's measured default; the screen above found none better at equal CPU"
OFF_POLICY_DEFAULT = OffPolicyPreset(name="default", description=_WHY)
RECURRENT_DEFAULT = RecurrentPreset(name="default", description=_WHY, **_PPO_LIKE)


@dataclass(frozen=True)
class Algorithm:
    """One row of :data:`ALGORITHMS`."""

    name: str
    sb3_class: str  # "module:attr"
    presets: Mapping[str, Any]
    policy: str  # SB3's policy name
    summary: str
    label: str  # the agent's name in tables and figures

    @property
    def preset_class(self) -> type:
        return type(next(iter(self.presets.values())))

    def cls(self) -> Any:
        module, _, attr = self.sb3_class.partition(":")
        try:
            return getattr(__import__(module, fromlist=[attr]), attr)
        except ImportError:
            raise ValueError(f"--algo {self.name} needs sb3-contrib: install the 'rl' extra") from None


ALGORITHMS: Mapping[str, Algorithm] = {
    "ppo": Algorithm("ppo", "stable_baselines3:PPO", PRESETS, "MlpPolicy", "PPO (stable-baselines3)", "PPO"),
    "sac": Algorithm(
        "sac",
        "stable_baselines3:SAC",
        {"default": OFF_POLICY_DEFAULT},
        "MlpPolicy",
        "soft actor-critic",
        "SAC",
    ),
    "td3": Algorithm(
        "td3",
        "stable_baselines3:TD3",
        {"default": OFF_POLICY_DEFAULT},
        "MlpPolicy",
        "twin delayed DDPG",
        "TD3",
    ),
    "tqc": Algorithm(
        "tqc",
        "sb3_contrib:TQC",
        {"default": OFF_POLICY_DEFAULT},
        "MlpPolicy",
        "truncated quantile critics",
        "TQC",
    ),
    "recurrent-ppo": Algorithm(
        "recurrent-ppo",
        "sb3_contrib:RecurrentPPO",
        {"default": RECURRENT_DEFAULT},
        "MlpLstmPolicy",
        "PPO with an LSTM (sb3-contrib)",
        "RecurrentPPO",
    ),
}


def _algorithm(algo: str) -> Algorithm:
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[algo]


def algorithm_preset(algo: str, preset: str | Any = "default", **overrides: Any) -> Any:
    """The preset of ``algo`` by name (or itself, or its ``to_dict()`` as the task runner passes
    it), with field overrides; PPO's is :func:`pdgc_core.rl.presets.get_preset`'s."""
    row = _algorithm(algo)
    if "net_arch" in overrides:  # JSON gives a list
        overrides["net_arch"] = tuple(overrides["net_arch"])
    if algo == "ppo":
        return get_preset(preset, **overrides)
    if isinstance(preset, Mapping):  # every field recorded: a replace of the default
        overrides = {**preset, **overrides}
        preset = "default"
    base = preset if isinstance(preset, row.preset_class) else row.presets.get(preset)
    if base is None:
        raise ValueError(f"unknown {algo} preset {preset!r}; choose one of {', '.join(row.presets)}")
    known = {f.name for f in fields(base)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise ValueError(f"{algo} has no setting {', '.join(bad)}; its settings: {', '.join(sorted(known))}")
    if "net_arch" in overrides:
        overrides["net_arch"] = tuple(overrides["net_arch"])
    return replace(base, **overrides) if overrides else base
