"""The tuned settings of each model: the best trial of its committed Optuna study.

Each model's study (``pdgc tune-agent``, committed as ``figures/agents/tune-<model>.db``) searched
the PPO space of :func:`pdgc_core.rl.algos.tune.search_space` with 1 M-step trials scored on
held-out episodes. :data:`TUNED` writes its best trial out, so that training with the tuned
settings needs no study file and a reader sees what was chosen, and on what evidence.
:func:`tuned_from_study` reads the same record from a study file; the test suite checks that
the two agree, so a study resumed or redone cannot silently part from the settings used.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

__all__ = ["TUNED", "Tuned", "tuned_for", "tuned_from_study"]


@dataclass(frozen=True)
class Tuned:
    """The best trial of one model's study: what it trains with and the evidence for it."""

    model: str
    algo: str
    overrides: Mapping[str, Any]  # preset overrides of the best trial
    flags: Mapping[str, Any] = field(default_factory=dict)  # the study's truncate, time_feature
    study: str = ""  # the study file's name in figures/agents/
    trial: int = -1  # the best trial's number
    value: float = float("nan")  # its held-out honest mean (stream 2)
    trials: int = 0  # finished trials of the study
    steps: int = 0  # training steps per trial
    cpu_s: float = 0.0  # CPU seconds of all its trials


def tuned_from_study(storage: str | Path) -> Tuned:
    """The :class:`Tuned` record of the study in SQLite file ``storage`` (its best complete trial,
    ties to the earlier one, as :func:`pdgc_core.rl.algos.tune.summary` chooses)."""
    import optuna
    from optuna.trial import TrialState

    path = Path(storage)
    if not path.is_file():
        raise FileNotFoundError(f"no tuning study in {path}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    (name,) = optuna.get_all_study_names(f"sqlite:///{path}")
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{path}")
    settings = study.user_attrs["settings"]
    done = [t for t in study.trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)]
    complete = [t for t in done if t.state == TrialState.COMPLETE]
    if not complete:
        raise ValueError(f"the study in {path} has no complete trial")
    best = max(complete, key=lambda t: (t.value, -t.number))
    flags = {k: settings[k] for k in ("truncate", "time_feature") if settings.get(k)}
    return Tuned(
        model=settings["model"],
        algo=settings["algo"],
        overrides=dict(best.user_attrs["overrides"]),
        flags=flags,
        study=path.name,
        trial=best.number,
        value=float(best.value),
        trials=len(done),
        steps=int(settings["steps"]),
        cpu_s=round(sum(float(t.user_attrs.get("cpu_s", 0.0)) for t in done), 1),
    )


# model -> its tuned settings (written out from tuned_from_study of figures/agents/tune-<model>.db)
TUNED: Mapping[str, Tuned] = MappingProxyType(
    {
        # PPO seeing the last three years one-hot, on 200-year training episodes (the clock
        # that Model 1 learned the final sell-off with); otherwise as Model 4's study
        "model1": Tuned(
            model="model1",
            algo="ppo",
            overrides={
                "n_envs": 256,
                "n_steps": 32,
                "batch_size": 1024,
                "n_epochs": 10,
                "learning_rate": 0.00024109776647645404,
                "lr_schedule": "constant",
                "gamma": 0.99,
                "gae_lambda": 0.98,
                "clip_range": 0.3,
                "ent_coef": 0.001,
                "log_std_init": -1.9544118812404372,
                "net_arch": [256, 256],
                "activation": "relu",
            },
            flags={"truncate": True, "time_feature": "last3"},
            study="tune-model1.db",
            trial=14,
            value=2.07823826323098,
            trials=30,
            steps=1000000,
            cpu_s=1684.4,
        ),
        # as Model 4's study: 16 complete, 14 pruned
        "model2": Tuned(
            model="model2",
            algo="ppo",
            overrides={
                "n_envs": 256,
                "n_steps": 64,
                "batch_size": 2048,
                "n_epochs": 5,
                "learning_rate": 0.0016266250318039796,
                "lr_schedule": "linear",
                "gamma": 0.99,
                "gae_lambda": 0.9,
                "clip_range": 0.2,
                "ent_coef": 0.001,
                "log_std_init": -0.9072210594083132,
                "net_arch": [64, 64, 64],
                "activation": "relu",
            },
            flags={},
            study="tune-model2.db",
            trial=23,
            value=20.00408844668937,
            trials=30,
            steps=1000000,
            cpu_s=1077.9,
        ),
        # as Model 4's study
        "model3": Tuned(
            model="model3",
            algo="ppo",
            overrides={
                "n_envs": 256,
                "n_steps": 16,
                "batch_size": 1024,
                "n_epochs": 10,
                "learning_rate": 0.00016204828082429451,
                "lr_schedule": "constant",
                "gamma": 0.99,
                "gae_lambda": 0.98,
                "clip_range": 0.2,
                "ent_coef": 0.0,
                "log_std_init": -1.2420475423829491,
                "net_arch": [128, 128],
                "activation": "relu",
            },
            flags={},
            study="tune-model3.db",
            trial=22,
            value=70.70895021693843,
            trials=30,
            steps=1000000,
            cpu_s=1381.1,
        ),
        # PPO, 1 M steps a trial, n_envs fixed at 256, 200 held-out episodes a check, 8 random
        # trials first, pruning after 3 checks: 20 complete, 10 pruned
        "model4": Tuned(
            model="model4",
            algo="ppo",
            overrides={
                "n_envs": 256,
                "n_steps": 32,
                "batch_size": 2048,
                "n_epochs": 10,
                "learning_rate": 0.0005783837264393703,
                "lr_schedule": "constant",
                "gamma": 0.99,
                "gae_lambda": 0.9,
                "clip_range": 0.2,
                "ent_coef": 0.0001,
                "log_std_init": -0.6874154597160518,
                "net_arch": [128, 128],
                "activation": "relu",
            },
            flags={},
            study="tune-model4.db",
            trial=22,
            value=52.9420142009556,
            trials=30,
            steps=1000000,
            cpu_s=1262.4,
        ),
    }
)


def tuned_for(model: str) -> Tuned:
    """The tuned settings of ``model`` (a key of :data:`TUNED`), or one line saying there are none."""
    if model not in TUNED:
        known = ", ".join(TUNED) or "none yet"
        raise ValueError(f"no tuned settings for {model} (tuned: {known}); run pdgc tune-agent {model}")
    return TUNED[model]
