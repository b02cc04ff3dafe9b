"""A batch of episodes stepped together: the engine under every env and simulator.

Each episode owns a numpy ``Generator``. At reset it draws the start-state jitter and
then a block of standard normal noise, one row per step; longer episodes (training
without truncation) draw further blocks. An optional leading ``batch_shape`` replicates
every episode across many policies (grid tuning), which then share the same random
streams: common random numbers by construction.

With measurement or implementation noise (``spec.obs_noise``, ``spec.impl_noise``) each
episode also gets two generators of its own, derived from its generator's seed sequence
without drawing from it (:func:`noise_generators`): the process noise is the same as
without them, at every noise level.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from pdgc_core.core.clock import clock_inputs, clock_kind
from pdgc_core.core.dynamics import PARAM_ORDER, measured
from pdgc_core.core.dynamics import step as dynamics_step
from pdgc_core.core.models import STEP_LIMIT, ModelSpec
from pdgc_core.core.streams import Stream
from pdgc_core.utils.checks import check_int

__all__ = [
    "BatchStep",
    "FisheryBatch",
    "check_mortality",
    "episode_seeds",
    "noise_generators",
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


def noise_generators(rng: np.random.Generator) -> tuple[np.random.Generator, np.random.Generator]:
    """The measurement and implementation error generators of the episode that ``rng`` runs.

    A child of ``rng``'s seed sequence (spawning does not advance ``rng``), then spawn keys
    :attr:`Stream.OBSERVATION` and :attr:`Stream.IMPLEMENTATION` under it: the same episode
    seed gives the same errors, and a generator reused for another episode gives new ones.
    """
    child = rng.bit_generator.seed_seq.spawn(1)[0]
    keys = [child.spawn_key + (int(s),) for s in (Stream.OBSERVATION, Stream.IMPLEMENTATION)]
    obs, impl = (np.random.default_rng(np.random.SeedSequence(child.entropy, spawn_key=k)) for k in keys)
    return obs, impl


def param_row(spec: ModelSpec, values: dict[str, float] | None = None) -> np.ndarray:
    """One ``(1, P)`` row of ``spec``'s parameters before schedules, ``values`` replacing some."""
    merged = {**spec.params, **(values or {})}
    return np.array([[float(merged[k]) for k in PARAM_ORDER[spec.growth]]])


# what get_state saves besides the generators: key -> attribute
_STATE_ARRAYS = {"pop": "pop", "t": "t", "noise": "_noise", "block_start": "_block_start"}
_NOISE_ARRAYS = {"obs_noise": "_obs_noise", "impl_noise": "_impl_noise"}


def _generator(state: dict[str, Any]) -> np.random.Generator:
    """A generator continuing from ``bit_generator.state`` (numpy refuses another kind's)."""
    gen = np.random.Generator(np.random.PCG64())
    gen.bit_generator.state = state
    return gen


def _words(value: int) -> list[int]:
    return [(value >> (32 * k)) & 0xFFFFFFFF for k in range(4)]


def _pack(pair: tuple[np.random.Generator, np.random.Generator] | None) -> list[list[int]]:
    """Two PCG64 states as 11 small integers each (int64 survives a torch checkpoint):
    state and increment in 32-bit words, the buffered uint32 (flag, value), and 1 for a
    generator that exists."""
    if pair is None:
        return [[0] * 11, [0] * 11]
    out = []
    for g in pair:
        st = g.bit_generator.state
        words = _words(st["state"]["state"]) + _words(st["state"]["inc"])
        out.append([*words, st["has_uint32"], st["uinteger"], 1])
    return out


def _unpack(packed: np.ndarray) -> tuple[np.random.Generator, np.random.Generator] | None:
    if not int(packed[0, 10]):
        return None
    gens = []
    for row in packed:
        v = [int(x) for x in row]
        state = {
            "state": sum(w << (32 * k) for k, w in enumerate(v[:4])),
            "inc": sum(w << (32 * k) for k, w in enumerate(v[4:8])),
        }
        gens.append(
            _generator({"bit_generator": "PCG64", "state": state, "has_uint32": v[8], "uinteger": v[9]})
        )
    return gens[0], gens[1]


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
        # measurement noise has one more row: the observation after a block's last step
        self._obs_noise = np.zeros((e, self._block + 1, n)) if spec.obs_noise > 0 else None
        self._impl_noise = np.zeros((e, self._block, spec.n_harvested)) if spec.impl_noise > 0 else None
        self._noise_rngs: list[tuple[np.random.Generator, np.random.Generator] | None] = [None] * e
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
            if self.spec.noisy:
                self._noise_rngs[i] = noise_generators(rng)
                self._draw_errors(i)
        x0 = np.asarray(self.spec.x0)
        self.pop[..., index, :] = np.maximum(x0 + self.spec.init_sd * jitter, 0.0)
        self._block_start[index] = 0
        self.t[index] = 0

    def _draw_errors(self, i: int) -> None:
        """Episode ``i``'s next block of measurement and implementation errors."""
        pair = self._noise_rngs[i]
        assert pair is not None, "episode stepped before reset"
        if self._obs_noise is not None:
            pair[0].standard_normal(out=self._obs_noise[i])
        if self._impl_noise is not None:
            pair[1].standard_normal(out=self._impl_noise[i])

    def _arrays(self) -> dict[str, str]:
        extra = {k: a for k, a in _NOISE_ARRAYS.items() if getattr(self, a) is not None}
        return {**_STATE_ARRAYS, **extra}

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
        arrays = {key: getattr(self, attr).copy() for key, attr in self._arrays().items()}
        if self.spec.noisy:  # the error generators' states as numbers (checkpoints hold tensors)
            arrays["noise_rngs"] = np.array([_pack(p) for p in self._noise_rngs], dtype=np.int64)
        return rngs, arrays

    def set_state(self, rngs: Sequence[dict[str, Any] | None], arrays: dict[str, np.ndarray]) -> None:
        """Continue the episodes of :meth:`get_state` exactly where they were."""
        if len(rngs) != self.n_episodes:
            raise ValueError(f"saved state has {len(rngs)} episodes, this batch has {self.n_episodes}")
        gens = [None if state is None else _generator(state) for state in rngs]
        new: dict[str, Any] = {}
        if self.spec.noisy:
            if "noise_rngs" not in arrays:
                raise ValueError("saved state has no measurement/implementation error generators")
            packed = np.asarray(arrays["noise_rngs"])
            if packed.shape != (self.n_episodes, 2, 11):
                raise ValueError(
                    f"saved error generators have shape {packed.shape}, not {(self.n_episodes, 2, 11)}"
                )
            new["_noise_rngs"] = [_unpack(p) for p in packed]
        for key, attr in self._arrays().items():
            now, value = getattr(self, attr), np.asarray(arrays[key])
            if value.shape != now.shape or value.dtype != now.dtype:
                want, got = f"{now.dtype}{list(now.shape)}", f"{value.dtype}{list(value.shape)}"
                raise ValueError(f"saved {key} is {got}, expected {want}")
            new[attr] = value.copy()
        self._rngs = gens
        for attr, value in new.items():
            setattr(self, attr, value)

    @property
    def estimate(self) -> np.ndarray:
        """What the manager sees of :attr:`pop` (natural units): ``pop`` itself without
        measurement error, else its estimate at the current step (the same on every call)."""
        if self._obs_noise is None:
            return self.pop
        offset = np.minimum(self.t - self._block_start, self._block)
        e = self._obs_noise[self._rows, offset]
        return measured(self.pop, self.spec.obs_noise, e, self.spec.obs_form)

    @property
    def observation(self) -> np.ndarray:
        """Estimated population / bound as float32, inside [0, 1] (the agent's view)."""
        return np.clip(self.estimate / self.spec.obs_bound, 0.0, 1.0).astype(np.float32)

    def observe(self, time_feature: object = False) -> np.ndarray:
        """:attr:`observation`, with the clock ``time_feature`` appended (``True``: the step
        ``min(t / max_steps, 1)``; the kinds of :mod:`pdgc_core.core.clock`)."""
        obs = self.observation
        if clock_kind(time_feature) is None:
            return obs
        clock = clock_inputs(self.t, self.spec.max_steps, time_feature)
        clock = np.broadcast_to(clock, obs.shape[:-1] + clock.shape[-1:])
        return np.concatenate([obs, clock], axis=-1)

    def _noise_now(self) -> np.ndarray:
        offset = self.t - self._block_start
        for i in np.flatnonzero(offset >= self._block):  # long episodes: next block
            rng = self._rngs[i]
            assert rng is not None, "episode stepped before reset"
            rng.standard_normal(out=self._noise[i])
            if self.spec.noisy:
                self._draw_errors(i)
            self._block_start[i] = self.t[i]
            offset[i] = 0
        if np.all(offset == offset[0]):
            return self._noise[:, offset[0]]
        return self._noise[self._rows, offset]

    def _impl_now(self) -> np.ndarray | None:
        """This step's implementation-error normals ``(E, k)`` (after :meth:`_noise_now`)."""
        if self._impl_noise is None:
            return None
        return self._impl_noise[self._rows, self.t - self._block_start]

    def step(self, mortality: object) -> BatchStep:
        """Advance every episode one year under ``mortality`` (shape ``action_shape``)."""
        m = check_mortality(mortality, self.action_shape)
        # one shared step index (the usual case) keeps per-step parameters scalar
        t = int(self.t[0]) if np.all(self.t == self.t[0]) else self.t
        outcome = dynamics_step(self.pop, m, t, self.spec, self._noise_now(), self._impl_now(), self.params)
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
