"""A batch of episodes stepped together: the engine under every env and simulator.

Each episode owns a numpy ``Generator``. At reset it draws the start-state jitter and
then a block of standard normal noise, one row per step; longer episodes (training
without truncation) draw further blocks. An optional leading ``batch_shape`` replicates
every episode across many policies (grid tuning), which then share the same random
streams: common random numbers by construction.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from pdgc_core.core.dynamics import PARAM_ORDER
from pdgc_core.core.dynamics import step as dynamics_step
from pdgc_core.core.models import STEP_LIMIT, ModelSpec
from pdgc_core.core.streams import Stream
from pdgc_core.utils.checks import check_int

__all__ = [
    "BatchStep",
    "FisheryBatch",
    "check_mortality",
    "episode_seeds",
    "param_row",
    "rngs_from_seeds",
    "total_catch",
]


class BatchStep(NamedTuple):
    reward: np.ndarray  # (*batch_shape, E) harvest + penalty
    catch: np.ndarray  # (*batch_shape, E, k) harvest per harvested species
    penalty: np.ndarray  # (*batch_shape, E)
    terminated: np.ndarray  # (*batch_shape, E)
    truncated: np.ndarray  # (*batch_shape, E)


def episode_seeds(seed: int, n: int, stream: int = Stream.EVALUATION) -> list[int]:
    """``n`` independent episode seeds derived from one ``seed``.

    ``stream`` (:class:`~pdgc_core.core.streams.Stream`) separates uses: 0 evaluation, 1 training,
    2 held-out checks during training,
    so that evaluation episodes are never the ones an agent trained on.
    """
    seed = check_int(seed, "seed")
    n = check_int(n, "number of episodes", 1)
    if n > 1 << 26:  # above 64 M seeds (4 GiB as Python ints), check that they fit
        from pdgc_core.core.memory import check_fits

        check_fits(n * 64, f"{n} episode seeds")
    ss = np.random.SeedSequence(seed, spawn_key=(int(stream),))
    return [int(s) for s in ss.generate_state(n, dtype=np.uint64) >> np.uint64(1)]


def rngs_from_seeds(seeds: Sequence[int]) -> list[np.random.Generator]:
    """One generator per episode seed, as ``env.reset(seed=s)`` would make it."""
    return [np.random.default_rng(int(s)) for s in seeds]


def check_mortality(mortality: object, shape: tuple[int, ...]) -> np.ndarray:
    """Validate an action batch: finite numbers broadcastable to ``shape``; clip to [0, 1]."""
    try:
        m = np.asarray(mortality, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"mortality must be numbers, got {mortality!r}") from None
    try:
        np.broadcast_shapes(m.shape, shape)
    except ValueError:
        raise ValueError(
            f"mortality has shape {m.shape}; expected {shape} (one value per harvested species)"
        ) from None
    if not np.isfinite(m.sum()):  # one pass finds NaN and inf alike
        raise ValueError("mortality contains NaN or infinite values")
    # validate and clip before broadcasting: a grid of CMort policies stays small
    return np.broadcast_to(np.clip(m, 0.0, 1.0), shape)


def total_catch(catch: np.ndarray) -> np.ndarray:
    """Catch summed over harvested species (the last axis).

    Column adds give the same numbers as ``catch.sum(axis=-1)`` for a handful of species
    but run many times faster: numpy reduces a short last axis slowly.
    """
    total = catch[..., 0].copy()
    for j in range(1, catch.shape[-1]):
        total += catch[..., j]
    return total


def param_row(spec: ModelSpec, values: dict[str, float] | None = None) -> np.ndarray:
    """One ``(1, P)`` row of ``spec``'s parameters before schedules, ``values`` replacing some."""
    merged = {**spec.params, **(values or {})}
    return np.array([[float(merged[k]) for k in PARAM_ORDER[spec.growth]]])


# what get_state saves besides the generators: key -> attribute
_STATE_ARRAYS = {"pop": "pop", "t": "t", "noise": "_noise", "block_start": "_block_start"}


def _generator(state: dict[str, Any]) -> np.random.Generator:
    """A generator continuing from ``bit_generator.state`` (numpy refuses another kind's)."""
    gen = np.random.Generator(np.random.PCG64())
    gen.bit_generator.state = state
    return gen


class FisheryBatch:
    """``n_episodes`` episodes of one model, optionally replicated over ``batch_shape``.

    The engine under the public doors: it takes a resolved :class:`ModelSpec` only."""

    def __init__(
        self,
        spec: ModelSpec,
        n_episodes: int,
        *,
        batch_shape: tuple[int, ...] = (),
        truncate: bool = True,
        block: int = STEP_LIMIT,
    ) -> None:
        if not isinstance(spec, ModelSpec):
            raise TypeError(f"FisheryBatch needs a ModelSpec (resolve names with make_model), got {spec!r}")
        self.spec = spec
        self.n_episodes = int(n_episodes)
        self.batch_shape = tuple(batch_shape)
        self.truncate = truncate
        self._block = int(block)
        n = self.spec.n_species
        e = self.n_episodes
        self.pop = np.zeros(self.batch_shape + (e, n))
        self.t = np.zeros(e, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * e
        self._noise = np.zeros((e, self._block, n))
        self._block_start = np.zeros(e, dtype=np.int64)
        self._rows = np.arange(e)
        self.params: np.ndarray | None = None  # per-episode parameters (set_params), else spec's
        self.action_shape = self.batch_shape + (e, self.spec.n_harvested)

    def reset(self, rngs: Sequence[np.random.Generator], index: Sequence[int] | None = None) -> None:
        """Start episodes ``index`` (default all) afresh, each with its generator.

        Each generator draws the start jitter, then one block of per-step noise.
        """
        index = np.arange(self.n_episodes) if index is None else np.asarray(index, dtype=np.int64)
        rngs = list(rngs)
        if len(rngs) != len(index):
            raise ValueError(f"reset needs one generator per episode: {len(rngs)} for {len(index)}")
        if not len(index):
            return
        n = self.spec.n_species
        jitter = np.empty((len(index), n))
        for j, (i, rng) in enumerate(zip(index, rngs, strict=True)):
            self._rngs[i] = rng
            rng.standard_normal(out=jitter[j])
            rng.standard_normal(out=self._noise[i])  # drawn in place: no copies of the block
        x0 = np.asarray(self.spec.x0)
        self.pop[..., index, :] = np.maximum(x0 + self.spec.init_sd * jitter, 0.0)
        self._block_start[index] = 0
        self.t[index] = 0

    def set_params(self, index: Sequence[int], rows: np.ndarray) -> None:
        """Give episodes ``index`` their own parameter values (``(len(index), P)``, in
        :data:`~pdgc_core.core.dynamics.PARAM_ORDER`, before schedules); the others keep theirs,
        at first the model's own."""
        if self.params is None:
            self.params = np.repeat(param_row(self.spec), self.n_episodes, axis=0)
        self.params[np.asarray(index, dtype=np.int64)] = rows

    def get_state(self) -> tuple[list[dict[str, Any] | None], dict[str, np.ndarray]]:
        """The episodes in flight: each generator's state (JSON) and copies of the arrays."""
        rngs = [None if g is None else g.bit_generator.state for g in self._rngs]
        return rngs, {key: getattr(self, attr).copy() for key, attr in _STATE_ARRAYS.items()}

    def set_state(self, rngs: Sequence[dict[str, Any] | None], arrays: dict[str, np.ndarray]) -> None:
        """Continue the episodes of :meth:`get_state` exactly where they were."""
        if len(rngs) != self.n_episodes:
            raise ValueError(f"saved state has {len(rngs)} episodes, this batch has {self.n_episodes}")
        gens = [None if state is None else _generator(state) for state in rngs]
        new = {}
        for key, attr in _STATE_ARRAYS.items():
            now, value = getattr(self, attr), np.asarray(arrays[key])
            if value.shape != now.shape or value.dtype != now.dtype:
                want, got = f"{now.dtype}{list(now.shape)}", f"{value.dtype}{list(value.shape)}"
                raise ValueError(f"saved {key} is {got}, expected {want}")
            new[attr] = value.copy()
        self._rngs = gens
        for attr, value in new.items():
            setattr(self, attr, value)

    @property
    def observation(self) -> np.ndarray:
        """Population / bound as float32, inside [0, 1] (the agent's view)."""
        return np.clip(self.pop / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)

    def observe(self, time_feature: bool = False) -> np.ndarray:
        """:attr:`observation`, with ``time_feature`` the step ``min(t / max_steps, 1)`` appended."""
        obs = self.observation
        if not time_feature:
            return obs
        clock = np.minimum(self.t / self.spec.max_steps, 1.0).astype(np.float32)
        clock = np.broadcast_to(clock[:, None], obs.shape[:-1] + (1,))
        return np.concatenate([obs, clock], axis=-1)

    def _noise_now(self) -> np.ndarray:
        offset = self.t - self._block_start
        for i in np.flatnonzero(offset >= self._block):  # long episodes: next block
            rng = self._rngs[i]
            assert rng is not None, "episode stepped before reset"
            rng.standard_normal(out=self._noise[i])
            self._block_start[i] = self.t[i]
            offset[i] = 0
        if np.all(offset == offset[0]):
            return self._noise[:, offset[0]]
        return self._noise[self._rows, offset]

    def step(self, mortality: object) -> BatchStep:
        """Advance every episode one year under ``mortality`` (shape ``action_shape``)."""
        m = check_mortality(mortality, self.action_shape)
        # one shared step index (the usual case) keeps per-step parameters scalar
        t = int(self.t[0]) if np.all(self.t == self.t[0]) else self.t
        outcome = dynamics_step(self.pop, m, t, self.spec, self._noise_now(), self.params)
        penalty = outcome.penalty
        self.pop = outcome.pop
        self.t += 1
        if self.truncate:
            truncated = np.broadcast_to(self.t >= self.spec.max_steps, outcome.terminated.shape)
            truncated = truncated & ~outcome.terminated
        else:
            truncated = np.zeros_like(outcome.terminated)
        reward = total_catch(outcome.catch) + penalty
        return BatchStep(reward, outcome.catch, penalty, outcome.terminated, truncated)
