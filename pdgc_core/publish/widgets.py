"""Live knobs for the notebooks (ipywidgets), and the static figure they become headless.

A knob is a slider; moving it re-scores a policy on many episodes with the batched
simulator and redraws the readout (mean reward, survival, the optimum where one is known)
and the histogram of episode rewards. In a notebook run by papermill (``pdgc reproduce``
sets ``$PDGC_HEADLESS``), by nbconvert or a script, and so in the book, there is no live
frontend: the same call draws the histogram at the knobs' start values, once.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdgc_core.core.models import ModelSpec
from pdgc_core.core.simulate import simulate
from pdgc_core.strategies.policies import CEsc, CMort

__all__ = [
    "HEADLESS_ENV",
    "LABELS",
    "Knob",
    "Readout",
    "explore",
    "live_frontend",
    "perturbed_score",
    "policy_knobs",
    "policy_score",
]

HEADLESS_ENV = "PDGC_HEADLESS"
LABELS = {"cmort": "CMort", "cesc": "CEsc"}  # the strategies' names in titles
READOUT_CLASS = "pdgc-readout"  # the browser test reads the numbers from this element


@dataclass(frozen=True)
class Knob:
    """One slider: the value ``name`` on [low, high], starting at ``value``."""

    name: str
    label: str
    low: float
    high: float
    value: float
    step: float = 0.01


@dataclass(frozen=True)
class Readout:
    """What a setting of the knobs scores: episode rewards, survival, a reference to compare
    with (the optimum to beat, the unperturbed model)."""

    rewards: np.ndarray
    survival: float
    reference: float | None = None
    reference_label: str = "the optimum (DP)"

    def text(self) -> str:
        mean = float(np.mean(self.rewards))
        line = f"mean reward {mean:.3f}, survival {self.survival:.0%} over {len(self.rewards)} episodes"
        if self.reference is not None:
            line += f"; {self.reference_label} {self.reference:.3f}, {mean / self.reference:.1%} of it"
        return line


def live_frontend() -> bool:
    """Whether widgets can be moved here: an IPython kernel started by a Jupyter server
    (``$JPY_SESSION_NAME``, set by jupyter_server for each notebook's kernel), not a headless run."""
    if os.environ.get(HEADLESS_ENV) or not os.environ.get("JPY_SESSION_NAME"):
        return False
    try:
        import ipywidgets  # noqa: F401
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and getattr(shell, "kernel", None) is not None


def policy_knobs(spec: ModelSpec, strategy: str, start: Sequence[float]) -> list[Knob]:
    """One knob per fished species on the tuning grid's range (CMort [0, 0.5], CEsc [0, 1])."""
    if strategy not in ("cmort", "cesc"):
        raise ValueError(f"strategy must be 'cmort' or 'cesc', not {strategy!r}")
    word, top = ("mortality", 0.5) if strategy == "cmort" else ("escapement", 1.0)
    names = spec.harvested_names
    if len(start) != len(names):
        raise ValueError(f"{len(names)} start value(s) needed (one per fished species), got {len(start)}")
    return [Knob(n, f"{word} {n}", 0.0, top, float(v), 0.005) for n, v in zip(names, start, strict=True)]


def policy_score(
    spec: ModelSpec, strategy: str, episodes: int, seed: int, optimum: float | None = None
) -> Callable[[dict[str, float]], Readout]:
    """Score CMort or CEsc at the knobs' values on ``episodes`` common episodes (beside the
    DP's ``optimum``, when given)."""

    def score(values: dict[str, float]) -> Readout:
        v = [values[n] for n in spec.harvested_names]
        policy = CMort(v) if strategy == "cmort" else CEsc(v, harvested=spec.harvested)
        ep = simulate(spec, policy, episodes, seed).episodes
        return Readout(ep["reward"].to_numpy(), float(ep["survived"].mean()), optimum)

    return score


def perturbed_score(
    spec: ModelSpec, policy: Any, sets: int, episodes: int, seed: int
) -> Callable[[dict[str, float]], Readout]:
    """Score ``policy`` on ``sets`` perturbed copies of ``spec`` (the stability analysis's
    perturbation, :func:`pdgc_core.study.sweeps.stability.perturb`, at the knob ``strength``),
    ``episodes`` each, beside its mean on the unperturbed model. Set ``i`` draws the same
    normal deviates at every strength, so moving the knob only scales them."""
    from pdgc_core.core.models import make_model
    from pdgc_core.study.sweeps.stability import perturb

    nominal = float(simulate(spec, policy, episodes, seed).episodes["reward"].mean())

    def score(values: dict[str, float]) -> Readout:
        rewards, survived = [], []
        for i in range(sets):
            params = perturb(spec, values["strength"], np.random.default_rng([seed, i]))
            ep = simulate(make_model(spec, **params), policy, episodes, seed).episodes
            rewards.append(ep["reward"].to_numpy())
            survived.append(ep["survived"].to_numpy())
        survival = float(np.concatenate(survived).mean())
        return Readout(np.concatenate(rewards), survival, nominal, "the unperturbed model's mean")

    return score


def _figure(readout: Readout, title: str) -> Any:
    import matplotlib.pyplot as plt

    from pdgc_core.publish.plotting.common import READOUT_COLOURS

    fig, ax = plt.subplots(figsize=(7.6, 3.2), layout="constrained")
    ax.hist(readout.rewards, bins=40, color=READOUT_COLOURS["episodes"], alpha=0.85)
    ax.axvline(float(np.mean(readout.rewards)), color="black", lw=1.5, label="mean")
    if readout.reference is not None:
        ax.axvline(
            readout.reference,
            color=READOUT_COLOURS["reference"],
            lw=1.5,
            ls="--",
            label=readout.reference_label,
        )
    ax.set(xlabel="episode reward", ylabel="episodes")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    return fig


def _show(fig: Any) -> None:
    import matplotlib.pyplot as plt
    from IPython.display import display

    display(fig)
    plt.close(fig)


def explore(score: Callable[[dict[str, float]], Readout], knobs: Sequence[Knob], *, title: str) -> Any | None:
    """Sliders for ``knobs`` over a readout and a histogram, redrawn as a slider moves;
    headless, the histogram at the start values. Returns the widget box (None headless)."""
    start = {k.name: k.value for k in knobs}
    described = f"{title} ({', '.join(f'{k.label} {k.value:.3f}' for k in knobs)})"
    if not live_frontend():
        first = score(start)
        _show(_figure(first, f"{described}\n{first.text()}"))  # the numbers beside their plot
        return None
    import ipywidgets as w
    from IPython.display import display

    sliders = {
        k.name: w.FloatSlider(
            value=k.value,
            min=k.low,
            max=k.high,
            step=k.step,
            description=k.label,
            continuous_update=False,
            readout_format=".3f",
            style={"description_width": "initial"},
            layout=w.Layout(width="560px"),
        )
        for k in knobs
    }
    readout = w.HTML()
    readout.add_class(READOUT_CLASS)
    out = w.Output()

    def redraw(_: Any = None) -> None:
        values = {n: s.value for n, s in sliders.items()}
        result = score(values)
        readout.value = f"<b>{result.text()}</b>"
        with out:
            out.clear_output(wait=True)
            _show(_figure(result, f"{title} ({', '.join(f'{n} {v:.3f}' for n, v in values.items())})"))

    for s in sliders.values():
        s.observe(redraw, names="value")
    redraw()
    box = w.VBox([*sliders.values(), readout, out])
    display(box)
    return box
