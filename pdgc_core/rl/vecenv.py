"""An SB3 ``VecEnv`` that steps all its environments through one :class:`FisheryBatch`.

``FisheryVecEnv(model, n_envs)`` behaves exactly like ``n_envs`` copies of
``RescaleAction(FisheryEnv(model), -1, 1)`` in SB3's ``DummyVecEnv``, where copy ``i``
starts its ``k``-th episode with ``reset(seed=s)``, ``s`` the ``k * n_envs + i``-th seed of
``episode_seeds(seed, ..., stream=1)`` (the training stream, disjoint from the evaluation
stream 0). One numba call advances all environments; finished ones restart at once,
with ``terminal_observation`` and ``TimeLimit.truncated`` in their info as SB3 expects.

Actions live in [-1, 1] and map linearly to mortality ``M = (a + 1) / 2`` (then clipped
to [0, 1]). With the raw [0, 1] action space, a Gaussian policy centred at 0 clips half
its samples to zero harvest and PPO stalls there.

Truncation and Model 4
----------------------
``truncate=False`` (the default, as in the study's training): an episode ends only at a
near-extinction. A policy that keeps all species alive then lives on past step 200, and
in Model 4 ``r_X(t) = max(1 - t/200, 1/2)`` stays at its floor of 1/2 from then on. Since
the agent observes populations but not ``t``, it learns one policy for a mixture of
growth rates weighted toward the late, slow-growth regime (long episodes contribute most
samples). The discount (gamma 0.99, horizon ~100 steps) keeps the value of a state finite.

``truncate=True`` cuts every episode at 200 steps, as in evaluation: the training data
then match the evaluated task (r_X falls from 1 to 1/2 over the episode), and the cut is
reported as a truncation, so PPO bootstraps the value of the last state instead of
treating it as terminal. The time is still unobserved, so the same population is worth
less late in the episode than early; the policy averages over the two.

Time-aware agents
-----------------
``time_feature=True`` appends the step ``min(t/200, 1)`` to the observation (as
``FisheryEnv(time_feature=True)``). The horizon is then part of what the agent sees, so
with ``truncate=True`` the cut at 200 steps is the true end of the finite-horizon task:
it is not reported as ``TimeLimit.truncated`` and PPO does not bootstrap past it.

Stacked observations (the filtering learner)
--------------------------------------------
``stack=k`` shows the agent its last ``k`` observations, oldest first (an episode's first
observation repeated at its start). Under measurement error (``spec.obs_noise``) a feed-forward
policy on the last ``k`` estimates can average out part of the error, as a filter would; it
is the learner chosen for the noise study over sb3-contrib's RecurrentPPO because it keeps the
batched VecEnv and PPO's cost per step (an LSTM policy costs several times more per step on
two cores and cannot use one numba call for all environments' histories).

Training across models
----------------------
``randomise=Randomisation(sigma)`` runs every episode on its own perturbed model, drawn
from the episode's seed at each episode start (:mod:`pdgc_core.rl.randomise`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from pdgc_core.core.batch import FisheryBatch, episode_seeds, rngs_from_seeds
from pdgc_core.core.clock import clock_setting, clock_width
from pdgc_core.core.models import ModelSpec, make_model
from pdgc_core.core.streams import Stream
from pdgc_core.rl.randomise import Randomisation, episode_params
from pdgc_core.utils.checks import check_int

__all__ = ["TRAINING_STREAM", "FisheryVecEnv", "action_to_mortality"]

TRAINING_STREAM = Stream.TRAINING
# The linear map of gymnasium's RescaleAction from [-1, 1] onto [0, 1], in float32 as there.
_GRADIENT = np.float32(2.0)
_INTERCEPT = np.float32(-1.0)


def action_to_mortality(action: np.ndarray) -> np.ndarray:
    """Symmetric action in [-1, 1] -> mortality in [0, 1] (before clipping)."""
    return (np.asarray(action) - _INTERCEPT) / _GRADIENT


class _EnvView:
    """What ``get_attr``/``env_method`` see of environment ``i``."""

    render_mode = None

    def __init__(self, vec: FisheryVecEnv, i: int) -> None:
        self._vec, self._i = vec, i

    @property
    def spec_model(self) -> ModelSpec:
        return self._vec.spec_model

    @property
    def population(self) -> np.ndarray:
        return self._vec.batch.pop[self._i].copy()

    @property
    def t(self) -> int:
        return int(self._vec.batch.t[self._i])

    @property
    def episode_seed(self) -> int:
        return self._vec.current_seeds[self._i]


class FisheryVecEnv(VecEnv):
    """``n_envs`` fishery environments stepped together (see the module docstring)."""

    def __init__(
        self,
        model: str | ModelSpec,
        n_envs: int = 32,
        *,
        seed: int = 0,
        truncate: bool = False,
        time_feature: bool | str = False,
        stack: int = 1,
        randomise: Randomisation | None = None,
    ) -> None:
        n_envs = check_int(n_envs, "n_envs", 1)
        self.stack = check_int(stack, "stack (observations shown)", 1)
        self.randomise = randomise  # a perturbed model per episode (pdgc_core.rl.randomise)
        self.steps_done = 0  # environment steps, for a curriculum's strength
        self.spec_model = make_model(model)
        self.truncate = bool(truncate)
        self.time_feature = clock_setting(time_feature)
        self.batch = FisheryBatch(self.spec_model, int(n_envs), truncate=self.truncate)
        n, k = self.spec_model.n_species, self.spec_model.n_harvested
        n_obs = n + clock_width(self.time_feature)
        self._history = np.zeros((int(n_envs), self.stack, n_obs), dtype=np.float32)
        obs_space = spaces.Box(0.0, 1.0, shape=(n_obs * self.stack,), dtype=np.float32)
        act_space = spaces.Box(-1.0, 1.0, shape=(k,), dtype=np.float32)
        self._views = [_EnvView(self, i) for i in range(int(n_envs))]
        super().__init__(int(n_envs), obs_space, act_space)
        self._set_seed(seed)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._t0 = time.time()

    # -- seeding ---------------------------------------------------------------------------
    def _set_seed(self, seed: int) -> None:
        episode_seeds(seed, 1, stream=TRAINING_STREAM)  # validates seed
        self.base_seed = int(seed)
        self.episodes_started = np.zeros(self.num_envs, dtype=np.int64)
        self.current_seeds = [0] * self.num_envs
        self.episode_sigmas = [0.0] * self.num_envs
        self._seed_cache: list[int] = []

    def _seed_of(self, env: int, k: int) -> int:
        index = k * self.num_envs + env
        if index >= len(self._seed_cache):  # prefixes agree, so grow the list geometrically
            size = max(2 * len(self._seed_cache), index + 1, 4 * self.num_envs)
            self._seed_cache = episode_seeds(self.base_seed, size, stream=TRAINING_STREAM)
        return self._seed_cache[index]

    def _start(self, index: Sequence[int]) -> None:
        seeds = []
        for i in index:
            s = self._seed_of(i, int(self.episodes_started[i]))
            self.episodes_started[i] += 1
            self.current_seeds[i] = s
            seeds.append(s)
        self.batch.reset(rngs_from_seeds(seeds), index=index)
        if self.randomise is not None:
            self._perturb(index, [self.randomise.sigma_at(self.steps_done)] * len(seeds))
        for i in index:
            self.reset_infos[i] = {"population": self.batch.pop[i].copy(), "t": 0}

    def _perturb(self, index: Sequence[int], sigmas: Sequence[float]) -> None:
        """Episodes ``index`` on models perturbed at ``sigmas``, drawn from their seeds."""
        for i, sigma in zip(index, sigmas, strict=True):
            self.episode_sigmas[i] = float(sigma)
            self.batch.set_params([i], episode_params(self.spec_model, sigma, [self.current_seeds[i]]))

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Restart the episode-seed sequences from ``seed`` at the next ``reset()``."""
        if seed is None:
            return [None] * self.num_envs
        self._set_seed(seed)
        return [self._seed_of(i, 0) for i in range(self.num_envs)]

    def get_state(self) -> dict[str, Any]:
        """JSON-friendly position in the seed sequences (for checkpoints)."""
        state = {"base_seed": self.base_seed, "episodes_started": self.episodes_started.tolist()}
        if self.randomise is not None:
            state["steps_done"] = int(self.steps_done)
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue the seed sequences of :meth:`get_state` (episodes restart at ``reset``)."""
        started = np.asarray(state["episodes_started"], dtype=np.int64)
        if started.shape != (self.num_envs,):
            raise ValueError(f"saved state is for {started.size} envs, this VecEnv has {self.num_envs}")
        self._set_seed(int(state["base_seed"]))
        self.episodes_started = started
        self.steps_done = int(state.get("steps_done", 0))

    def get_episodes(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """The episodes in flight, for an exact resume: JSON (generator states, seeds) and arrays."""
        rngs, arrays = self.batch.get_state()
        arrays.update(returns=self._returns.copy(), lengths=self._lengths.copy())
        if self.stack > 1:
            arrays["history"] = self._history.copy()
        episodes = {"rngs": rngs, "current_seeds": list(self.current_seeds)}
        if self.randomise is not None:
            episodes["sigmas"] = list(self.episode_sigmas)
        return episodes, arrays

    def set_episodes(self, state: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
        """Continue the episodes of :meth:`get_episodes` mid-way (after :meth:`set_state`)."""
        seeds = [int(s) for s in state["current_seeds"]]
        returns, lengths = np.asarray(arrays["returns"]), np.asarray(arrays["lengths"])
        if (
            len(seeds) != self.num_envs
            or returns.shape != self._returns.shape
            or lengths.shape != self._lengths.shape
        ):
            raise ValueError(f"saved episodes are not for {self.num_envs} envs")
        if self.stack > 1:
            history = np.asarray(arrays.get("history", np.empty(0)))
            if history.shape != self._history.shape:
                raise ValueError(f"saved episodes hold no history of {self.stack} observations per env")
            self._history = history.astype(np.float32)
        self.batch.set_state(state["rngs"], arrays)
        self.current_seeds = seeds
        self._returns = returns.astype(float)
        self._lengths = lengths.astype(np.int64)
        if self.randomise is not None:  # the models of the episodes in flight, from their seeds
            self._perturb(range(self.num_envs), [float(v) for v in state["sigmas"]])

    # -- stepping --------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        self._start(range(self.num_envs))
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._reset_seeds()
        self._reset_options()
        return self._stacked(self.batch.observe(self.time_feature), np.arange(self.num_envs))

    def _stacked(self, obs: np.ndarray, started: np.ndarray | None = None) -> np.ndarray:
        """``obs`` appended to each env's history (``started`` envs: the history is ``obs``)."""
        if self.stack == 1:
            return obs
        self._history[:, :-1] = self._history[:, 1:]
        self._history[:, -1] = obs
        if started is not None and len(started):
            self._history[started] = obs[started, None, :]
        return self._history.reshape(self.num_envs, -1).copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        k = self.spec_model.n_harvested
        actions = self._actions.reshape(self.num_envs, k) if self._actions.size == self.num_envs * k else None
        if actions is None:
            raise ValueError(f"actions have shape {self._actions.shape}; expected ({self.num_envs}, {k})")
        self._actions = None
        out = self.batch.step(action_to_mortality(actions))
        self.steps_done += self.num_envs
        obs = self._stacked(self.batch.observe(self.time_feature))
        dones = out.terminated | out.truncated
        rewards = out.reward.astype(np.float32)
        self._returns += out.reward
        self._lengths += 1
        harvest = out.catch.sum(axis=-1)
        cut = out.truncated & ~out.terminated & (not self.time_feature)
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info = {
                "harvest": float(harvest[i]),
                "catch": out.catch[i].copy(),
                "penalty": float(out.penalty[i]),
                "population": self.batch.pop[i].copy(),
                "t": int(self.batch.t[i]),
                "TimeLimit.truncated": bool(cut[i]),
            }
            if dones[i]:
                info["terminal_observation"] = obs[i].copy()
                info["episode"] = {
                    "r": float(self._returns[i]),
                    "l": int(self._lengths[i]),
                    "t": round(time.time() - self._t0, 6),
                }
            infos.append(info)
        finished = np.flatnonzero(dones)
        if finished.size:
            self._start(finished)
            self._returns[finished] = 0.0
            self._lengths[finished] = 0
            obs = self.batch.observe(self.time_feature)
            if self.stack > 1:  # the finished envs' histories restart; the others keep theirs
                self._history[finished] = obs[finished, None, :]
                obs = self._history.reshape(self.num_envs, -1).copy()
        return obs, rewards, dones, infos

    def close(self) -> None:
        pass

    # -- attribute access (SB3 API) --------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self._views[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"FisheryVecEnv environments share one batch; cannot set {attr_name!r}")

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return [
            getattr(self._views[i], method_name)(*method_args, **method_kwargs)
            for i in self._indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._indices(indices))
