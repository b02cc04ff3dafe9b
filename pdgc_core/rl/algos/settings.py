"""What a training run is made with: :class:`TrainSettings`, one frozen dataclass.

Every field carries its help text and its range (the metadata of
:func:`~pdgc_core.rl.presets._field`, as the presets' fields do), so that ``pdgc train``'s
flags are made from these fields (:func:`pdgc_core.cli.flags.add_settings_flags`: ``stack``
-> ``--stack K``, ``time_feature`` -> ``--time-feature``) and a value outside its range is
refused here, in one line naming the setting, for the library and the command line alike.
Nothing here imports torch.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields
from numbers import Integral
from typing import Any

from pdgc_core.core.clock import CLOCKS, clock_setting
from pdgc_core.rl.algos.registry import ALGORITHMS, algorithm_preset
from pdgc_core.rl.presets import _NO_RANGE, PRESETS, _check_field, _field

__all__ = ["TrainSettings", "train_field"]

_LABEL = "train setting"
_ALGOS = tuple(ALGORITHMS)


@dataclass(frozen=True)
class TrainSettings:
    """The settings of one training run (:func:`pdgc_core.rl.train.train`): what is trained
    and how it is scored while it trains. ``preset`` is a preset's name (of ``algo``), a
    preset, or its ``to_dict()``; it is kept as the resolved preset of ``algo``."""

    steps: int = _field(MISSING, "environment steps (the cap with --converge)", 1, metavar="N")
    seed: int = _field(0, "training seed", 0, metavar="S")
    # a name, a preset or its dict; resolved to a frozen preset by __post_init__
    preset: Any = _field("default", "hyperparameters (the flags below override each)", choices=list(PRESETS))  # noqa: RUF009
    algo: str = _field("ppo", "training algorithm (the others have one preset, 'default')", choices=_ALGOS)
    truncate: bool = _field(False, "cut training episodes at 200 steps")
    time_feature: bool | str = _field(
        False,
        "show the agent the time too (a time-aware agent): the step t/200, or the clock KIND "
        f"({', '.join(CLOCKS)}: pdgc_core.core.clock)",
        choices=list(CLOCKS),
        const=True,
        metavar="KIND",
    )
    stack: int = _field(
        1, "show the agent its last K observations (the filtering learner under --obs-noise)", 1, metavar="K"
    )
    randomise: float | None = _field(
        None,
        "train across models: each episode on its own model perturbed at strength SIGMA (as Sec. 4)",
        0,
        1,
        open_high=True,
        metavar="SIGMA",
    )
    curriculum: bool = _field(False, "raise the --randomise strength from 0 over half the steps")
    eval_every: int | None = _field(
        None, "steps between held-out scores (default: about 1/40 of --steps)", 1, metavar="N"
    )
    eval_episodes: int = _field(500, "held-out episodes per score", 1, metavar="N")
    converge: bool = _field(
        False,
        "stop when the held-out curve has plateaued: the best score of the last third of the "
        "evaluations no better than the earlier best beyond its 95 %% interval (--steps is the cap)",
    )

    def __post_init__(self) -> None:
        """Refuse, naming the setting and its range, any value outside its meaning, and the
        pairs that cannot train together; resolve ``preset`` to the preset of ``algo``."""
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(ALGORITHMS)}")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Integral) and not isinstance(value, bool):  # numpy's integers too
                object.__setattr__(self, f.name, value := int(value))
            if f.name not in ("preset", "algo", "time_feature"):
                _check_field(f.name, str(f.type), value, f.metadata.get("range", _NO_RANGE), _LABEL)
        object.__setattr__(self, "time_feature", clock_setting(self.time_feature))  # True for t/T
        if self.randomise is not None:
            object.__setattr__(self, "randomise", float(self.randomise))
        if self.curriculum and self.randomise is None:
            raise ValueError("--curriculum raises the strength of --randomise SIGMA: give it too")
        if self.algo == "recurrent-ppo" and self.stack > 1:
            raise ValueError(
                "--algo recurrent-ppo --stack: the LSTM keeps its own history; use one or the other"
            )
        object.__setattr__(self, "preset", algorithm_preset(self.algo, self.preset))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as a runner's task carries it); ``TrainSettings(**d)`` rebuilds it."""
        d = asdict(self)
        d["preset"] = self.preset.to_dict()
        return d


def train_field(name: str) -> Any:
    """A new field for another settings dataclass, the same as :class:`TrainSettings`' field
    ``name`` (its default, help text and range), so that a setting passed on to training is
    described once."""
    f = next(f for f in fields(TrainSettings) if f.name == name)
    return field(default=f.default, metadata=dict(f.metadata))
