"""The one implementation of the fishery dynamics.

Every caller (the gymnasium env, the batched simulator, grid tuning and the RL VecEnv)
steps populations through :func:`step`, a numba kernel that fuses the year's three
stages per episode: harvest, growth with noise, near-extinction check. Arrays are
species-last: ``pop[..., e, i]`` is species ``i`` (X, Y, Z) of episode ``e``; any leading
axes replicate the episodes (one copy per policy in grid tuning) and share their noise,
so that all copies see the same random streams.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from pdgc_core.core.models import ModelSpec

__all__ = [
    "PARAM_ORDER",
    "StepOutcome",
    "episode_param_table",
    "flags_of",
    "growth_parts",
    "measured",
    "param_table",
    "realised_mortality",
    "step",
]

PARAM_ORDER = {
    "may": ("r", "K", "beta", "c", "sigma"),
    "three_species": (
        "r_X", "K_X", "r_Y", "K_Y", "beta", "c", "c_XY", "b", "D", "d_Z", "alpha",
        "sigma_X", "sigma_Y", "sigma_Z",
    ),
}  # fmt: skip


class StepOutcome(NamedTuple):
    pop: np.ndarray  # (..., E, n) populations after the step
    catch: np.ndarray  # (..., E, k) harvested biomass per harvested species
    penalty: np.ndarray  # (..., E) near-extinction penalty (0 or -penalty/(t+1))
    terminated: np.ndarray  # (..., E) a near-extinction happened this step


@numba.njit(cache=True, nogil=True, inline="always")
def growth_parts(x, y, z, p, flags, t):
    """The year's growth from post-harvest ``(x, y, z)``, split as ``new_i = max(det_i + scale_i xi_i, 0)``.

    Returns ``(det_x, det_y, det_z, scale_x, scale_y, scale_z)``: the deterministic part of
    each species' update and the factor of its standard normal shock ``xi_i``. Every update
    is linear in its own shock, so the kernel (simulation) and the dynamic programme
    (quadrature, exact near-extinction probabilities) share these equations. Model 1 uses
    ``x`` only and returns zeros for Y and Z.
    """
    multiplicative, klimit, abiotic_y, abiotic_z, may = flags
    if may:
        x2 = x * x
        det = x + p[0] * x * (1.0 - x / p[1]) - p[2] * x2 / (p[3] * p[3] + x2)
        return det, 0.0, 0.0, p[4] * (x if multiplicative else 1.0), 0.0, 0.0
    r_x, k_x, r_y, k_y, beta, c, c_xy, b, d, d_z, alpha = (
        p[0],
        p[1],
        p[2],
        p[3],
        p[4],
        p[5],
        p[6],
        p[7],
        p[8],
        p[9],
        p[10],
    )
    sx = p[11]
    sy = p[12]
    sz = p[13]
    if multiplicative:
        sx *= x
        sy *= y
        sz *= z
    x2 = x * x
    y2 = y * y
    c2 = c * c
    if klimit:  # competition lowers each carrying capacity instead
        gx = r_x * x * (1.0 - x / (k_x - c_xy * y))
        gy = r_y * y * (1.0 - y / (k_y - c_xy * x))
    else:
        gx = r_x * x * (1.0 - x / k_x) - c_xy * x * y
        gy = r_y * y * (1.0 - y / k_y) - c_xy * x * y
    det_x = x + gx - beta * z * x2 / (c2 + x2)
    if abiotic_y:
        det_y = 0.4 * (1.0 + np.sin(2.0 * np.pi * t / 50.0))
        sy = 0.0
    else:
        det_y = y + gy - d * beta * z * y2 / (c2 + y2)
    if abiotic_z:
        det_z = z + 0.02 * z * np.cos(2.0 * np.pi * t / 50.0)
        sz = 0.0
    else:
        det_z = z + alpha * z * (b * (x + d * y) - d_z)
        sz *= alpha
    return det_x, det_y, det_z, sx, sy, sz


@numba.njit(cache=True, nogil=True, inline="always")
def realised_mortality(m, s_i, e):
    """The mortality a fleet achieves when it aims at ``m``: ``min(m exp(s_i e - s_i^2/2), 1)``.

    ``e`` is a standard normal draw; the factor has mean one (lognormal implementation error).
    ``s_i = 0`` returns ``m`` itself (bit-identical to no implementation error).
    """
    if s_i == 0.0:
        return m
    return min(m * np.exp(s_i * e - 0.5 * s_i * s_i), 1.0)


def measured(pop: np.ndarray, s_m: float, e: np.ndarray, form: str = "lognormal") -> np.ndarray:
    """The manager's estimate of ``pop`` under measurement error ``s_m`` (``e`` standard normals).

    ``"lognormal"``: ``pop exp(s_m e - s_m^2/2)`` (positive, unbiased); ``"normal"``:
    ``max(pop (1 + s_m e), 0)``. ``s_m = 0`` returns ``pop`` itself.
    """
    if s_m == 0.0:
        return pop
    if form == "normal":
        return np.maximum(pop * (1.0 + s_m * e), 0.0)
    return pop * np.exp(s_m * e - 0.5 * s_m * s_m)


@numba.njit(cache=True, nogil=True)
def _kernel(pop, mort, harvested, noise, prm, t, flags, threshold, checked, new, catch, term, s_i, impl):
    """Each row's year: harvest, growth with noise, near-extinction check.

    Rows are ``(copy, episode)`` pairs flattened copy-major, so episode ``e`` of every copy
    reads the same noise and parameters. Releases the GIL: callers may run chunks on threads.
    ``impl`` (episodes, harvested) holds the implementation error's normals (unread when
    ``s_i`` is 0).
    """
    n = pop.shape[1]
    n_ep = noise.shape[0]
    shared = prm.shape[0] == 1  # one parameter row when every episode is at the same step
    for row in range(pop.shape[0]):
        e = row % n_ep
        p = prm[0] if shared else prm[e]
        # 1. harvest
        x = pop[row, 0]
        y = pop[row, 1] if n > 1 else 0.0
        z = pop[row, 2] if n > 2 else 0.0
        for j in range(harvested.shape[0]):
            s = harvested[j]
            amount = realised_mortality(mort[row, j], s_i, impl[e, j] if s_i > 0.0 else 0.0) * pop[row, s]
            catch[row, j] = amount
            if s == 0:
                x = max(x - amount, 0.0)
            else:
                y = max(y - amount, 0.0)
        # 2. growth and interaction, all species from the same pre-growth values
        dx, dy, dz, sx, sy, sz = growth_parts(x, y, z, p, flags, t[0 if shared else e])
        new[row, 0] = max(dx + sx * noise[e, 0], 0.0)
        if n > 1:
            new[row, 1] = max(dy + sy * noise[e, 1], 0.0)
            new[row, 2] = max(dz + sz * noise[e, 2], 0.0)
        # 3. near-extinction check
        ended = False
        for s in range(n):
            if checked[s] and new[row, s] <= threshold:
                ended = True
        term[row] = ended


def flags_of(spec: ModelSpec) -> tuple[bool, bool, bool, bool, bool]:
    """The equation switches of :func:`growth_parts` for ``spec``."""
    return (
        spec.noise == "multiplicative",
        spec.competition == "carrying_capacity",
        spec.abiotic_y,
        spec.abiotic_z,
        spec.growth == "may",
    )


def param_table(spec: ModelSpec, t: np.ndarray | int) -> np.ndarray:
    """Parameter rows in kernel order: one row for a shared step ``t``, else one per episode."""
    values = spec.params_at(t)
    rows = np.size(t)
    cols = [np.broadcast_to(np.asarray(values[k], dtype=float), (rows,)) for k in PARAM_ORDER[spec.growth]]
    return np.ascontiguousarray(np.stack(cols, axis=1))


def episode_param_table(spec: ModelSpec, base: np.ndarray, t: np.ndarray | int) -> np.ndarray:
    """Parameter rows in kernel order, one per episode, from per-episode values before the
    schedules (``base``, ``(E, P)`` in :data:`PARAM_ORDER`): ``spec``'s schedules applied to
    each row at its step, as :meth:`ModelSpec.params_at` does for one model."""
    names = PARAM_ORDER[spec.growth]
    table = np.array(base, dtype=float, copy=True)
    for s in spec.schedules:
        j = names.index(s.param)
        table[:, j] = s(table[:, j], t)
    return np.ascontiguousarray(table)


def step(
    pop: np.ndarray,
    mortality: np.ndarray,
    t: np.ndarray | int,
    spec: ModelSpec,
    noise: np.ndarray,
    impl: np.ndarray | None = None,
    params: np.ndarray | None = None,
) -> StepOutcome:
    """One year for every episode: harvest, growth with noise, near-extinction check.

    ``pop`` is ``(..., E, n)``, ``mortality`` ``(..., E, k)`` in [0, 1], ``noise`` ``(E, n)``
    standard normal draws, ``t`` the 0-based step index (scalar or one per episode).
    Harvest takes ``M * pop`` from each harvested species; growth updates all species
    from the same post-harvest values; a checked species at or below ``spec.threshold``
    ends the episode with a penalty of ``-spec.penalty / (t + 1)``. With
    ``spec.impl_noise > 0``, ``impl`` ``(E, k)`` standard normals make the realised mortality
    :func:`realised_mortality` of the chosen one (the catch is what was realised). ``params`` (optional,
    ``(E, P)``) gives each episode its own parameter values (:func:`episode_param_table`).
    """
    n_ep, n = noise.shape
    shape = pop.shape
    flat = np.ascontiguousarray(pop, dtype=float).reshape(-1, n)
    m = np.ascontiguousarray(np.broadcast_to(mortality, shape[:-1] + (spec.n_harvested,)), dtype=float)
    m = m.reshape(-1, spec.n_harvested)
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    if tt.shape not in ((1,), (n_ep,)):
        raise ValueError(f"t must be one step index or one per episode ({n_ep}), got shape {tt.shape}")
    flags = flags_of(spec)
    checked = np.array([i in spec.checked for i in range(n)])
    new = np.empty_like(flat)
    catch = np.empty((flat.shape[0], spec.n_harvested))
    term = np.empty(flat.shape[0], dtype=np.bool_)
    harvested = np.asarray(spec.harvested, dtype=np.int64)
    noise = np.ascontiguousarray(noise, dtype=float)
    s_i = float(spec.impl_noise)
    if s_i > 0.0:
        if impl is None or np.shape(impl) != (n_ep, spec.n_harvested):
            raise ValueError(f"implementation noise needs impl of shape {(n_ep, spec.n_harvested)}")
        impl = np.ascontiguousarray(impl, dtype=float)
    else:
        impl = np.zeros((1, spec.n_harvested))
    if params is None:
        prm = param_table(spec, t)
    else:
        prm = episode_param_table(spec, params, t)
        tt = np.ascontiguousarray(np.broadcast_to(tt, (n_ep,)))  # the kernel reads t per episode
    _kernel(
        flat,
        m,
        harvested,
        noise,
        prm,
        tt,
        flags,
        float(spec.threshold),
        checked,
        new,
        catch,
        term,
        s_i,
        impl,
    )
    term = term.reshape(shape[:-1])
    penalty = np.where(term, -spec.penalty / (np.asarray(t) + 1.0), 0.0)
    return StepOutcome(new.reshape(shape), catch.reshape(shape[:-1] + (-1,)), penalty, term)
