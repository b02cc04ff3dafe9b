"""Gymnasium environments ``pdgc/Model1-v0`` ... ``pdgc/Model4-v0``.

For agents that want a symmetric action space use gymnasium's own wrapper::

    env = gymnasium.wrappers.RescaleAction(gymnasium.make("pdgc/Model3-v0"), -1.0, 1.0)

or ``make_env("model3", symmetric=True)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pdgc_core.core.batch import FisheryBatch
from pdgc_core.core.clock import clock_setting, clock_width
from pdgc_core.core.models import ModelSpec, make_model

__all__ = ["FisheryEnv", "make_env"]


class FisheryEnv(gym.Env):
    """A fishery managed one year at a time (Models 1-4 of the study).

    **State**: populations of X (Model 1) or X, Y, Z (Models 2-4) in natural units,
    unharvested around 0.5 to 1.

    **Observation**: ``Box(0, 1, (n_species,), float32)``, the manager's estimate of the
    population / 4; with ``time_feature=True`` one more entry, the step ``min(t/200, 1)``
    (``n_species + 1`` values). Without measurement error the estimate is the population;
    with ``obs_noise=s_m`` it is ``N exp(s_m e - s_m^2/2)`` per species (a POMDP then).

    **Action**: ``Box(0, 1, (n_harvested,), float32)``, the fishing mortality M per
    harvested species (X; X and Y in Models 3-4). Finite values outside [0, 1] are clipped;
    NaN or a wrong shape raise ``ValueError``.

    **Transition**: harvest ``M X`` (and ``M Y``), then one year of growth with noise
    (:mod:`pdgc_core.core.models` has the equations), then the near-extinction check. With
    ``impl_noise=s_i`` the fleet realises ``min(M exp(s_i e' - s_i^2/2), 1)`` instead of ``M``.
    ``e`` and ``e'`` are standard normals from their own streams: the process noise of an
    episode seed is the same at every noise level.

    **Reward**: the harvested biomass, plus ``-100/(t+1)`` if any species falls to 0.05 or
    below at step ``t`` (0-based).

    **Start**: Model 1 ``X0 = 0.7``; Models 2-4 ``(0.5, 0.5, 0.7)``; each species jittered
    by N(0, 0.02^2).

    **End**: termination at a near-extinction; truncation after 200 steps
    (``truncate=False`` lets episodes run until a near-extinction, as in the study's training).

    **Info**: ``harvest`` (the step's total catch), ``catch`` (per harvested species),
    ``penalty``, ``population`` (the true state, natural units, after the step) and ``t``.

    **Arguments**: ``model`` (``"model1"`` ... ``"model4"``), ``variant`` (e.g. ``"KFLUC"``),
    ``noise`` (``"multiplicative"`` or ``"additive"``), ``truncate``, ``time_feature``,
    ``obs_noise`` and ``impl_noise`` (levels in [0, 1), default 0), ``obs_form``
    (``"lognormal"`` or ``"normal"``), and any model parameter by name (``beta=0.28``).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        model: str | ModelSpec = "model1",
        variant: str | None = None,
        *,
        noise: str = "multiplicative",
        truncate: bool = True,
        time_feature: bool | str = False,
        **params: Any,
    ) -> None:
        self.spec_model = make_model(model, variant, noise=noise, **params)
        self._batch = FisheryBatch(self.spec_model, 1, truncate=truncate)
        self.time_feature = clock_setting(time_feature)
        n, k = self.spec_model.n_species, self.spec_model.n_harvested
        n_obs = n + clock_width(self.time_feature)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(n_obs,), dtype=np.float32)
        self.action_space = spaces.Box(0.0, 1.0, shape=(k,), dtype=np.float32)
        self._started = False

    @property
    def population(self) -> np.ndarray:
        """Current populations in natural units."""
        return self._batch.pop[0].copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._batch.reset([self.np_random])
        self._started = True
        return self._batch.observe(self.time_feature)[0], {"population": self.population, "t": 0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        try:
            a = np.atleast_1d(np.asarray(action, dtype=float))
        except (TypeError, ValueError):
            raise ValueError(f"action must be numbers, got {action!r}") from None
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action has shape {np.shape(action)}; expected {self.action_space.shape} "
                f"(mortality of {', '.join(self.spec_model.harvested_names)})"
            )
        out = self._batch.step(a[None, :])
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        if terminated or truncated:
            self._started = False
        info = {
            "harvest": float(out.catch[0].sum()),
            "catch": out.catch[0].copy(),
            "penalty": float(out.penalty[0]),
            "population": self.population,
            "t": int(self._batch.t[0]),
        }
        obs = self._batch.observe(self.time_feature)[0]
        return obs, float(out.reward[0]), terminated, truncated, info


def make_env(model: str = "model1", *, symmetric: bool = False, **kwargs: Any) -> gym.Env:
    """A :class:`FisheryEnv`; ``symmetric=True`` wraps it in ``RescaleAction(-1, 1)``."""
    env: gym.Env = FisheryEnv(model, **kwargs)
    if symmetric:
        env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
    return env
