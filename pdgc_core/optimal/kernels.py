"""numba kernels of the dynamic programme: one backward step, and the greedy decision.

States live on a tensor grid (one sorted axis per species); values between grid points are
multilinear interpolations, and beyond the ends the end values are kept. The transition
is :func:`pdgc_core.core.dynamics.growth_parts`, the function the simulation kernel calls.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from pdgc_core.core.dynamics import growth_parts, realised_mortality

SQRT2 = math.sqrt(2.0)
INV_SQRT2PI = 1.0 / math.sqrt(2.0 * math.pi)
# shocks beyond this many standard deviations are left out of the exact expectation: the work
# a state grows with the cube of it, and 4 moved Model 3's V_0 by 0.013 % against 6 (41x41x61)
SPAN = 4.0


@numba.njit(cache=True, inline="always")
def locate(grid, v):
    """Cell ``i`` and weight ``w`` with ``v ~ (1 - w) grid[i] + w grid[i + 1]`` (clamped)."""
    n = grid.shape[0]
    if v <= grid[0]:
        return 0, 0.0
    if v >= grid[n - 1]:
        return n - 2, 1.0
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if grid[mid] <= v:
            lo = mid
        else:
            hi = mid
    return lo, (v - grid[lo]) / (grid[lo + 1] - grid[lo])


@numba.njit(cache=True, inline="always")
def interp1(grid, f, v):
    i, w = locate(grid, v)
    return (1.0 - w) * f[i] + w * f[i + 1]


@numba.njit(cache=True, inline="always")
def interp3(gx, gy, gz, f, x, y, z):
    i, wx = locate(gx, x)
    j, wy = locate(gy, y)
    k, wz = locate(gz, z)
    c00 = (1.0 - wz) * f[i, j, k] + wz * f[i, j, k + 1]
    c01 = (1.0 - wz) * f[i, j + 1, k] + wz * f[i, j + 1, k + 1]
    c10 = (1.0 - wz) * f[i + 1, j, k] + wz * f[i + 1, j, k + 1]
    c11 = (1.0 - wz) * f[i + 1, j + 1, k] + wz * f[i + 1, j + 1, k + 1]
    c0 = (1.0 - wy) * c00 + wy * c01
    c1 = (1.0 - wy) * c10 + wy * c11
    return (1.0 - wx) * c0 + wx * c1


@numba.njit(cache=True, inline="always")
def below(det, scale, threshold):
    """P(max(det + scale xi, 0) <= threshold), xi standard normal."""
    if scale <= 0.0:
        return 1.0 if det <= threshold else 0.0
    return 0.5 * math.erfc(-(threshold - det) / (scale * SQRT2))


@numba.njit(cache=True, inline="always")
def survival_3d(dx, dy, dz, sx, sy, sz, threshold, checked):
    """Probability that no checked species ends at or below ``threshold`` (independent shocks)."""
    p = 1.0
    if checked[0]:
        p *= 1.0 - below(dx, sx, threshold)
    if checked[1]:
        p *= 1.0 - below(dy, sy, threshold)
    if checked[2]:
        p *= 1.0 - below(dz, sz, threshold)
    return p


@numba.njit(cache=True, parallel=True)
def backward_1d(g, v_next, prm, flags, t, threshold, pen, nodes, weights, w_out):
    """Post-decision values ``w_out[i]`` of Model 1 at ``a = g[i]`` for step ``t``.

    ``w = p pen + (1 - p) E[V_next(X') | X' > threshold]``: the near-extinction probability
    ``p`` is exact, the conditional mean comes from Gauss-Hermite nodes above the threshold
    (no nodes: from :func:`exact_axis_weights`).
    """
    for i in numba.prange(g.shape[0]):
        dx, _, _, sx, _, _ = growth_parts(g[i], 0.0, 0.0, prm, flags, t)
        p = below(dx, sx, threshold)
        acc = 0.0
        wsum = 0.0
        if nodes.shape[0] == 0:  # the exact expectation of the interpolant
            idx = np.empty(g.shape[0] + 1, dtype=np.int64)
            wt = np.empty(g.shape[0] + 1)
            m, wsum = exact_axis_weights(g, dx, sx, True, threshold, idx, wt)
            for r in range(m):
                acc += wt[r] * v_next[idx[r]]
        for q in range(nodes.shape[0]):
            x1 = max(dx + sx * nodes[q], 0.0)
            if x1 > threshold:
                acc += weights[q] * interp1(g, v_next, x1)
                wsum += weights[q]
        cont = (1.0 - p) * acc / wsum if wsum > 0.0 else 0.0
        w_out[i] = p * pen + cont


@numba.njit(cache=True, inline="always")
def axis_weights(grid, det, scale, nodes, weights, check, threshold, idx, wt):
    """One axis of the expectation: the quadrature weight that lands on each grid point.

    Node ``q`` puts the species at ``max(det + scale nodes[q], 0)``; linear interpolation
    splits its weight between the two grid points around it. Nodes at or below
    ``threshold`` are left out where ``check``. Fills ``idx[:m]`` (ascending grid indices,
    ``m <= 2 len(nodes)``) and ``wt[:m]``; returns ``m`` and the weight kept.
    """
    m = 0
    mass = 0.0
    for q in range(nodes.shape[0]):
        v = max(det + scale * nodes[q], 0.0)
        if check and v <= threshold:
            continue
        c, f = locate(grid, v)
        wq = weights[q]
        mass += wq
        # scale >= 0 and the nodes ascend, so the cell c never decreases and the list
        # always ends with (previous c, previous c + 1)
        if m >= 2 and idx[m - 2] == c:
            wt[m - 2] += wq * (1.0 - f)
            wt[m - 1] += wq * f
        elif m >= 1 and idx[m - 1] == c:
            wt[m - 1] += wq * (1.0 - f)
            idx[m] = c + 1
            wt[m] = wq * f
            m += 1
        else:
            idx[m] = c
            wt[m] = wq * (1.0 - f)
            idx[m + 1] = c + 1
            wt[m + 1] = wq * f
            m += 2
    return m, mass


@numba.njit(cache=True, inline="always")
def _ncdf(z):
    return 0.5 * math.erfc(-z / SQRT2)


@numba.njit(cache=True, inline="always")
def _npdf(z):
    return math.exp(-0.5 * z * z) * INV_SQRT2PI


@numba.njit(cache=True, inline="always")
def _cell_split(grid, c, pm, m1):
    """The interpolant's split of a cell's mass ``pm`` (mean level ``m1 / pm``) onto its two ends."""
    h = grid[c + 1] - grid[c]
    return (grid[c + 1] * pm - m1) / h, (m1 - grid[c] * pm) / h


@numba.njit(cache=True)
def exact_axis_weights(grid, det, scale, check, threshold, idx, wt):
    """As :func:`axis_weights` with the Gaussian integral done exactly, not by nodes.

    The interpolant is linear in the shock on each grid cell, so each cell's share is a
    difference of normal CDFs and densities; beyond the grid ends the end values hold.
    Shocks beyond ``SPAN`` standard deviations are left out (6e-5 of the mass; the caller
    divides by the mass kept), as are levels at or below ``threshold`` where ``check``. ``idx``/``wt`` need
    ``len(grid)`` entries.
    """
    n = grid.shape[0]
    if scale <= 0.0:
        v = max(det, 0.0)
        if check and v <= threshold:
            return 0, 0.0
        c, f = locate(grid, v)
        idx[0], wt[0], idx[1], wt[1] = c, 1.0 - f, c + 1, f
        return 2, 1.0
    lo = det - SPAN * scale
    if check:
        lo = max(lo, threshold)
    hi = det + SPAN * scale
    if hi <= lo:
        return 0, 0.0
    first, _ = locate(grid, max(lo, grid[0]))
    last, _ = locate(grid, min(hi, grid[n - 1]))
    m = last - first + 2
    for p in range(m):
        idx[p] = first + p
        wt[p] = 0.0
    mass = 0.0
    zlo = (lo - det) / scale
    if lo < grid[0]:  # levels below the first point (a clamp to 0 included) count as it
        pm = _ncdf((grid[0] - det) / scale) - _ncdf(zlo)
        wt[0] += pm
        mass += pm
    for c in range(first, last + 1):
        a = max(grid[c], lo)
        b = min(grid[c + 1], hi)
        if b <= a:
            continue
        za = (a - det) / scale
        zb = (b - det) / scale
        pm = _ncdf(zb) - _ncdf(za)
        m1 = det * pm + scale * (_npdf(za) - _npdf(zb))  # E[level; level in (a, b)]
        wl, wr = _cell_split(grid, c, pm, m1)
        wt[c - first] += wl
        wt[c - first + 1] += wr
        mass += wl + wr
    if hi > grid[n - 1]:  # levels above the last point count as it
        pm = _ncdf((hi - det) / scale) - _ncdf((max(lo, grid[n - 1]) - det) / scale)
        wt[m - 1] += pm
        mass += pm
    return m, mass


@numba.njit(cache=True, parallel=True)
def backward_3d(gx, gy, gz, v_next, prm, flags, t, threshold, checked, pen, nodes, weights, w_out):
    """Post-decision values ``w_out[i, j, k]`` at ``(gx[i], gy[j], gz[k])`` for step ``t``.

    As :func:`backward_1d` with a product Gauss-Hermite rule over the three independent
    shocks; ``p = 1 - prod(1 - p_s)`` over the checked species. Each shock moves one
    species only and the interpolation is multilinear, so the product rule's sum over node
    triples factorises: per axis, the weight each grid point gets (:func:`axis_weights`),
    then one contraction with ``v_next`` over the grid points touched. The work per state
    is at most ``(2 nodes)**3`` and stops growing once the nodes are denser than the grid.
    """
    nx, ny, nz = gx.shape[0], gy.shape[0], gz.shape[0]
    nq = nodes.shape[0]
    for flat in numba.prange(nx * ny):
        i = flat // ny
        j = flat % ny
        ix = np.empty(max(2 * nq, nx + 1), dtype=np.int64)
        iy = np.empty(max(2 * nq, ny + 1), dtype=np.int64)
        iz = np.empty(max(2 * nq, nz + 1), dtype=np.int64)
        wx = np.empty(ix.shape[0])
        wy = np.empty(iy.shape[0])
        wz = np.empty(iz.shape[0])
        for k in range(nz):
            dx, dy, dz, sx, sy, sz = growth_parts(gx[i], gy[j], gz[k], prm, flags, t)
            survive = survival_3d(dx, dy, dz, sx, sy, sz, threshold, checked)
            if nq == 0:
                mx, px = exact_axis_weights(gx, dx, sx, checked[0], threshold, ix, wx)
                my, py = exact_axis_weights(gy, dy, sy, checked[1], threshold, iy, wy)
                mz, pz = exact_axis_weights(gz, dz, sz, checked[2], threshold, iz, wz)
            else:
                mx, px = axis_weights(gx, dx, sx, nodes, weights, checked[0], threshold, ix, wx)
                my, py = axis_weights(gy, dy, sy, nodes, weights, checked[1], threshold, iy, wy)
                mz, pz = axis_weights(gz, dz, sz, nodes, weights, checked[2], threshold, iz, wz)
            wsum = px * py * pz
            acc = 0.0
            if wsum > 0.0:
                for p in range(mx):
                    a = ix[p]
                    sb = 0.0
                    for r in range(my):
                        b = iy[r]
                        sc = 0.0
                        for s in range(mz):
                            sc += wz[s] * v_next[a, b, iz[s]]
                        sb += wy[r] * sc
                    acc += wx[p] * sb
            cont = survive * acc / wsum if wsum > 0.0 else 0.0
            w_out[i, j, k] = (1.0 - survive) * pen + cont


@numba.njit(cache=True, parallel=True)
def backward_3d_product(gx, gy, gz, v_next, prm, flags, t, threshold, checked, pen, nodes, weights, w_out):
    """:func:`backward_3d` as the plain product rule: each of the ``nodes**3`` node triples
    interpolated on its own. The reference :func:`backward_3d` is tested against; slower
    from a few nodes per axis on.
    """
    nx, ny, nz = gx.shape[0], gy.shape[0], gz.shape[0]
    nq = nodes.shape[0]
    for flat in numba.prange(nx * ny):
        i = flat // ny
        j = flat % ny
        ok = np.empty((3, nq), dtype=np.bool_)
        cell = np.empty((3, nq), dtype=np.int64)
        frac = np.empty((3, nq))
        for k in range(nz):
            dx, dy, dz, sx, sy, sz = growth_parts(gx[i], gy[j], gz[k], prm, flags, t)
            survive = survival_3d(dx, dy, dz, sx, sy, sz, threshold, checked)
            # each shock moves one species: locate its nodes once (not once per node triple)
            for q in range(nq):
                x1 = max(dx + sx * nodes[q], 0.0)
                y1 = max(dy + sy * nodes[q], 0.0)
                z1 = max(dz + sz * nodes[q], 0.0)
                ok[0, q] = not (checked[0] and x1 <= threshold)
                ok[1, q] = not (checked[1] and y1 <= threshold)
                ok[2, q] = not (checked[2] and z1 <= threshold)
                cell[0, q], frac[0, q] = locate(gx, x1)
                cell[1, q], frac[1, q] = locate(gy, y1)
                cell[2, q], frac[2, q] = locate(gz, z1)
            acc = 0.0
            wsum = 0.0
            for qx in range(nq):
                if not ok[0, qx]:
                    continue
                a, wa = cell[0, qx], frac[0, qx]
                for qy in range(nq):
                    if not ok[1, qy]:
                        continue
                    bb, wb = cell[1, qy], frac[1, qy]
                    wxy = weights[qx] * weights[qy]
                    for qz in range(nq):
                        if not ok[2, qz]:
                            continue
                        c, wc = cell[2, qz], frac[2, qz]
                        c00 = (1.0 - wc) * v_next[a, bb, c] + wc * v_next[a, bb, c + 1]
                        c01 = (1.0 - wc) * v_next[a, bb + 1, c] + wc * v_next[a, bb + 1, c + 1]
                        c10 = (1.0 - wc) * v_next[a + 1, bb, c] + wc * v_next[a + 1, bb, c + 1]
                        c11 = (1.0 - wc) * v_next[a + 1, bb + 1, c] + wc * v_next[a + 1, bb + 1, c + 1]
                        f = (1.0 - wa) * ((1.0 - wb) * c00 + wb * c01) + wa * ((1.0 - wb) * c10 + wb * c11)
                        w = wxy * weights[qz]
                        acc += w * f
                        wsum += w
            cont = survive * acc / wsum if wsum > 0.0 else 0.0
            w_out[i, j, k] = (1.0 - survive) * pen + cont


@numba.njit(cache=True)
def harvest_max_1d(g, w, v_out):
    """``v(g_i) = g_i + max_{i' <= i} (w_i' - g_i')``: the best post-harvest level below."""
    best = -np.inf
    for i in range(g.shape[0]):
        best = max(best, w[i] - g[i])
        v_out[i] = g[i] + best


@numba.njit(cache=True, parallel=True)
def harvest_max_3d(gx, gy, w, two, v_out):
    """Pre-harvest values from post-harvest ones by a running maximum (no inner optimiser).

    ``two``: X and Y harvested, a 2-D prefix maximum over ``(a <= x, b <= y)``; otherwise
    X only, a running maximum along X.
    """
    nx, ny, nz = w.shape
    for k in numba.prange(nz):
        if two:
            col = np.empty(ny)
            for i in range(nx):
                run = -np.inf
                for j in range(ny):
                    g = w[i, j, k] - gx[i] - gy[j]
                    if i > 0:
                        col[j] = max(col[j], g)
                    else:
                        col[j] = g
                    run = max(run, col[j])
                    v_out[i, j, k] = gx[i] + gy[j] + run
        else:
            for j in range(ny):
                best = -np.inf
                for i in range(nx):
                    best = max(best, w[i, j, k] - gx[i])
                    v_out[i, j, k] = gx[i] + best


@numba.njit(cache=True)
def decide_1d(g, w, x):
    """Best post-harvest level ``a <= x`` for Model 1: grid points below ``x``, or ``x`` itself."""
    best_a = x
    best = interp1(g, w, x)
    for i in range(g.shape[0]):
        if g[i] >= x:
            break
        v = (x - g[i]) + w[i]
        if v > best:
            best, best_a = v, g[i]
    return best_a


@numba.njit(cache=True)
def decide_3d(gx, gy, gz, w, x, y, z, two):
    """Best post-harvest ``(a, b)``: ``a`` a grid point below ``x`` or ``x``; ``b`` likewise.

    ``w`` is interpolated in Z (and in X, Y where the candidate is off the grid). Without
    ``two`` only X is harvested and ``b = y``.
    """
    k, wz = locate(gz, z)
    nx = gx.shape[0]
    ny = gy.shape[0]
    best_a, best_b = x, y
    best = interp3(gx, gy, gz, w, x, y, z)
    if two:
        iy, wy = locate(gy, y)
        for i in range(nx):
            if gx[i] >= x:
                break
            for j in range(ny):
                if gy[j] >= y:
                    break
                v = (x - gx[i]) + (y - gy[j]) + (1.0 - wz) * w[i, j, k] + wz * w[i, j, k + 1]
                if v > best:
                    best, best_a, best_b = v, gx[i], gy[j]
            # b = y (no harvest of Y): interpolate along Y
            c0 = (1.0 - wz) * w[i, iy, k] + wz * w[i, iy, k + 1]
            c1 = (1.0 - wz) * w[i, iy + 1, k] + wz * w[i, iy + 1, k + 1]
            v = (x - gx[i]) + (1.0 - wy) * c0 + wy * c1
            if v > best:
                best, best_a, best_b = v, gx[i], y
        ix, wx = locate(gx, x)
        for j in range(ny):  # a = x (no harvest of X)
            if gy[j] >= y:
                break
            c0 = (1.0 - wz) * w[ix, j, k] + wz * w[ix, j, k + 1]
            c1 = (1.0 - wz) * w[ix + 1, j, k] + wz * w[ix + 1, j, k + 1]
            v = (y - gy[j]) + (1.0 - wx) * c0 + wx * c1
            if v > best:
                best, best_a, best_b = v, x, gy[j]
    else:
        iy, wy = locate(gy, y)
        for i in range(nx):
            if gx[i] >= x:
                break
            c0 = (1.0 - wz) * w[i, iy, k] + wz * w[i, iy, k + 1]
            c1 = (1.0 - wz) * w[i, iy + 1, k] + wz * w[i, iy + 1, k + 1]
            v = (x - gx[i]) + (1.0 - wy) * c0 + wy * c1
            if v > best:
                best, best_a = v, gx[i]
    return best_a, best_b


@numba.njit(cache=True, parallel=True)
def policy_1d(g, w_all, t, x, s_i, nodes, weights, out):
    """Mortality for each episode ``e`` at step ``t[e]`` (Model 1); with implementation
    error ``s_i > 0`` and its ``nodes``, the decision takes the expectation over it."""
    last = w_all.shape[0] - 1
    for e in numba.prange(x.shape[0]):
        xe = x[e]
        if xe <= 0.0:
            out[e] = 0.0
            continue
        if s_i > 0.0 and nodes.shape[0] > 0:
            a = decide_noisy_1d(g, w_all[min(t[e], last)], xe, s_i, nodes, weights)
        else:
            a = decide_1d(g, w_all[min(t[e], last)], xe)
        out[e] = max(1.0 - a / xe, 0.0)


@numba.njit(cache=True, parallel=True)
def policy_3d(gx, gy, gz, w_all, t, pop, two, out):
    """Mortalities ``out[e, :]`` at step ``t[e]`` (Models 2-4)."""
    last = w_all.shape[0] - 1
    for e in numba.prange(pop.shape[0]):
        x, y, z = pop[e, 0], pop[e, 1], pop[e, 2]
        a, b = decide_3d(gx, gy, gz, w_all[min(t[e], last)], x, y, z, two)
        out[e, 0] = max(1.0 - a / x, 0.0) if x > 0.0 else 0.0
        if two:
            out[e, 1] = max(1.0 - b / y, 0.0) if y > 0.0 else 0.0


@numba.njit(cache=True, parallel=True)
def post_values_1d(g, w_all, t, post, out):
    """``W_t(u)`` of Model 1 at post-decision levels ``post[e]`` and steps ``t[e]``."""
    last = w_all.shape[0] - 1
    for e in numba.prange(post.shape[0]):
        out[e] = interp1(g, w_all[min(t[e], last)], post[e])


@numba.njit(cache=True, parallel=True)
def post_values_3d(gx, gy, gz, w_all, t, post, out):
    """``W_t(u)`` of Models 2-4 at post-decision states ``post[e]`` and steps ``t[e]``."""
    last = w_all.shape[0] - 1
    for e in numba.prange(post.shape[0]):
        out[e] = interp3(gx, gy, gz, w_all[min(t[e], last)], post[e, 0], post[e, 1], post[e, 2])


# the fast solver's normal CDF and density: a table on [-NORMAL_Z, NORMAL_Z] with step
# 1/NORMAL_STEPS, read by cubic Hermite interpolation (derivatives known exactly); beyond it
# 0 or 1. Error at most 3e-12 (tests/test_optimal.py), against 40 ns of erfc and exp a point.
NORMAL_Z = 8.5
NORMAL_STEPS = 256


def normal_table() -> np.ndarray:
    """``(n, 2)``: the standard normal CDF and density at ``-NORMAL_Z + k / NORMAL_STEPS``."""
    z = np.linspace(-NORMAL_Z, NORMAL_Z, int(2 * NORMAL_Z * NORMAL_STEPS) + 1)
    cdf = np.array([0.5 * math.erfc(-v / SQRT2) for v in z])
    return np.stack([cdf, np.exp(-0.5 * z * z) * INV_SQRT2PI], axis=1)


@numba.njit(cache=True, inline="always")
def normal_at(tab, z):
    """``(Phi(z), phi(z))`` from :func:`normal_table` by cubic Hermite interpolation."""
    u = (z + NORMAL_Z) * NORMAL_STEPS
    if u <= 0.0:
        return 0.0, 0.0
    n = tab.shape[0]
    if u >= n - 1:
        return 1.0, 0.0
    k = int(u)
    s = u - k
    h = 1.0 / NORMAL_STEPS
    z0 = -NORMAL_Z + k * h
    f0, d0 = tab[k, 0], tab[k, 1]
    f1, d1 = tab[k + 1, 0], tab[k + 1, 1]
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    cdf = h00 * f0 + h10 * h * d0 + h01 * f1 + h11 * h * d1
    pdf = h00 * d0 - h10 * h * z0 * d0 + h01 * d1 - h11 * h * (z0 + h) * d1  # phi' = -z phi
    return cdf, pdf


@numba.njit(cache=True, inline="always")
def exact_axis_block(grid, det, scale, check, threshold, tab, wt):
    """:func:`exact_axis_weights` as a block: returns ``(first, m, mass)``, the weights of
    grid points ``first .. first + m - 1`` in ``wt[:m]``.

    The same formulas, with the normal CDF and density from the table ``tab``
    (:func:`normal_at`), each cell boundary's computed once, not once for each of the two
    cells that share it.
    """
    n = grid.shape[0]
    if scale <= 0.0:
        v = max(det, 0.0)
        if check and v <= threshold:
            return 0, 0, 0.0
        c, f = locate(grid, v)
        wt[0], wt[1] = 1.0 - f, f
        return c, 2, 1.0
    lo = det - SPAN * scale
    if check:
        lo = max(lo, threshold)
    hi = det + SPAN * scale
    if hi <= lo:
        return 0, 0, 0.0
    first, _ = locate(grid, max(lo, grid[0]))
    last, _ = locate(grid, min(hi, grid[n - 1]))
    m = last - first + 2
    for p in range(m):
        wt[p] = 0.0
    mass = 0.0
    if lo < grid[0]:  # levels below the first point (a clamp to 0 included) count as it
        pm = normal_at(tab, (grid[0] - det) / scale)[0] - normal_at(tab, (lo - det) / scale)[0]
        wt[0] += pm
        mass += pm
    prev = np.nan  # the last upper boundary, with its CDF and density
    cdf_b = 0.0
    pdf_b = 0.0
    for c in range(first, last + 1):
        a = max(grid[c], lo)
        b = min(grid[c + 1], hi)
        if b <= a:
            continue
        if a == prev:
            cdf_a, pdf_a = cdf_b, pdf_b
        else:
            cdf_a, pdf_a = normal_at(tab, (a - det) / scale)
        cdf_b, pdf_b = normal_at(tab, (b - det) / scale)
        prev = b
        pm = cdf_b - cdf_a
        m1 = det * pm + scale * (pdf_a - pdf_b)  # E[level; level in (a, b)]
        wl, wr = _cell_split(grid, c, pm, m1)
        wt[c - first] += wl
        wt[c - first + 1] += wr
        mass += wl + wr
    if hi > grid[n - 1]:  # levels above the last point count as it
        top = normal_at(tab, (hi - det) / scale)[0]
        pm = top - normal_at(tab, (max(lo, grid[n - 1]) - det) / scale)[0]
        wt[m - 1] += pm
        mass += pm
    return first, m, mass


@numba.njit(cache=True, parallel=True)
def backward_3d_fast(gx, gy, gz, v_next, prm, flags, t, threshold, checked, pen, tab, w_out):
    """:func:`backward_3d` with the exact expectation (no nodes), organised for speed.

    The exact weights of an axis cover a contiguous run of grid points
    (:func:`exact_axis_block`), so the contraction is a dense block: the X and Y weights
    are applied first as ``col[s] += w_x w_y v[., ., s]`` along Z (contiguous, no
    dependency between the terms, so SIMD), then one dot product with the Z weights.
    Values differ from :func:`backward_3d` by rounding and the table's error
    (``tests/test_optimal.py`` bounds it). ``v_next`` may be float32 or float64.
    """
    nx, ny, nz = gx.shape[0], gy.shape[0], gz.shape[0]
    for flat in numba.prange(nx * ny):
        i = flat // ny
        j = flat % ny
        wx = np.empty(nx + 1)
        wy = np.empty(ny + 1)
        wz = np.empty(nz + 1)
        col = np.empty(nz + 1)
        for k in range(nz):
            dx, dy, dz, sx, sy, sz = growth_parts(gx[i], gy[j], gz[k], prm, flags, t)
            survive = survival_3d(dx, dy, dz, sx, sy, sz, threshold, checked)
            fx, mx, px = exact_axis_block(gx, dx, sx, checked[0], threshold, tab, wx)
            fy, my, py = exact_axis_block(gy, dy, sy, checked[1], threshold, tab, wy)
            fz, mz, pz = exact_axis_block(gz, dz, sz, checked[2], threshold, tab, wz)
            wsum = px * py * pz
            acc = 0.0
            if wsum > 0.0:
                for s in range(mz):
                    col[s] = 0.0
                for p in range(mx):
                    for r in range(my):
                        wpr = wx[p] * wy[r]
                        row = v_next[fx + p, fy + r, fz : fz + mz]
                        for s in range(mz):
                            col[s] += wpr * row[s]
                for s in range(mz):
                    acc += wz[s] * col[s]
            cont = survive * acc / wsum if wsum > 0.0 else 0.0
            w_out[i, j, k] = (1.0 - survive) * pen + cont


# -- implementation error: the harvest step and the decision take the expectation over it ----
# Aiming at the post-harvest level ``a`` from ``s`` is mortality ``M = 1 - a / s``; the fleet
# realises ``M' = realised_mortality(M, s_i, e)``, catches ``s M'`` and leaves ``s (1 - M')``.
# The expectation over ``e`` is a Gauss-Hermite rule; the post-decision values ``W_t`` (of
# the realised level) are unchanged, only the maximisation over the aim sees the noise.


@numba.njit(cache=True, inline="always")
def aim_nodes(grid, s, a, s_i, nodes, weights, idx, wt):
    """Grid weights of the realised level when aiming at ``a`` from ``s`` (``2 len(nodes)``
    entries in ``idx``/``wt``, repeats allowed), and the expected catch."""
    m = 1.0 - a / s if s > 0.0 else 0.0
    catch = 0.0
    for q in range(nodes.shape[0]):
        mr = realised_mortality(m, s_i, nodes[q])
        catch += weights[q] * s * mr
        c, f = locate(grid, s * (1.0 - mr))
        idx[2 * q], wt[2 * q] = c, weights[q] * (1.0 - f)
        idx[2 * q + 1], wt[2 * q + 1] = c + 1, weights[q] * f
    return catch


@numba.njit(cache=True, parallel=True)
def aim_table(grid, s_i, nodes, weights, idx, wt, catch):
    """:func:`aim_nodes` for every state ``grid[i]`` and aim ``grid[a]``, ``a < i``."""
    for i in numba.prange(grid.shape[0]):
        for a in range(i):
            catch[i, a] = aim_nodes(grid, grid[i], grid[a], s_i, nodes, weights, idx[i, a], wt[i, a])


@numba.njit(cache=True, parallel=True)
def harvest_noisy_1d(g, w, idx, wt, catch, v_out):
    """Model 1's ``V(g_i) = max_a E[catch + W(realised level)]`` over aims ``g_a <= g_i``
    (``a = i``: no harvest, no noise), from :func:`aim_table`."""
    for i in numba.prange(g.shape[0]):
        best = w[i]
        for a in range(i):
            val = catch[i, a]
            for r in range(idx.shape[2]):
                val += wt[i, a, r] * w[idx[i, a, r]]
            best = max(best, val)
        v_out[i] = best


@numba.njit(cache=True, parallel=True)
def harvest_noisy_3d(w, two, ix, wx, cx, iy, wy, cy, v_out):
    """:func:`harvest_max_3d` under implementation error: for each ``(i, j, k)`` the best
    aim ``(a <= i, b <= j)`` (``b = j`` unless ``two``) of ``E[catch + W]``, the X and Y
    errors independent (a product rule, summed per axis)."""
    nx, ny, nz = w.shape
    nq = ix.shape[2]
    for k in numba.prange(nz):
        # u[i, a, r] = E over X's error of W(., gy[r], gz[k]) when aiming at a from i
        u = np.empty((nx, nx, ny))
        for i in range(nx):
            for a in range(i + 1):
                for r in range(ny):
                    if a == i:
                        u[i, a, r] = w[i, r, k]
                        continue
                    acc = 0.0
                    for q in range(nq):
                        acc += wx[i, a, q] * w[ix[i, a, q], r, k]
                    u[i, a, r] = acc
        for i in range(nx):
            for j in range(ny):
                best = -np.inf
                for a in range(i + 1):
                    ca = cx[i, a] if a < i else 0.0
                    if not two:
                        best = max(best, ca + u[i, a, j])
                        continue
                    for b in range(j + 1):
                        if b == j:
                            val = ca + u[i, a, j]
                        else:
                            val = ca + cy[j, b]
                            for q in range(nq):
                                val += wy[j, b, q] * u[i, a, iy[j, b, q]]
                        best = max(best, val)
                v_out[i, j, k] = best


@numba.njit(cache=True)
def decide_noisy_1d(g, w, x, s_i, nodes, weights):
    """Model 1's best aim ``a <= x`` under implementation error: grid points below ``x``, or
    ``x`` itself (no harvest), each scored by ``E[catch + W]`` at ``x``."""
    nq = nodes.shape[0]
    idx = np.empty(2 * nq, dtype=np.int64)
    wt = np.empty(2 * nq)
    best_a = x
    best = interp1(g, w, x)
    for i in range(g.shape[0]):
        if g[i] >= x:
            break
        val = aim_nodes(g, x, g[i], s_i, nodes, weights, idx, wt)
        for r in range(2 * nq):
            val += wt[r] * w[idx[r]]
        if val > best:
            best, best_a = val, g[i]
    return best_a


@numba.njit(cache=True, inline="always")
def _aims_below(grid, level, n, s_i, nodes, weights):
    """:func:`aim_nodes` for aims ``grid[:n]`` and, last, ``level`` itself (no harvest)."""
    nq = nodes.shape[0]
    idx = np.empty((n + 1, 2 * nq), dtype=np.int64)
    wt = np.empty((n + 1, 2 * nq))
    catch = np.empty(n + 1)
    for a in range(n + 1):
        target = grid[a] if a < n else level
        catch[a] = aim_nodes(grid, level, target, s_i, nodes, weights, idx[a], wt[a])
    return idx, wt, catch


@numba.njit(cache=True)
def decide_noisy_3d(gx, gy, gz, w, x, y, z, two, s_i, nodes, weights):
    """:func:`decide_3d` under implementation error: aims at grid points below ``x`` (and
    ``y`` where ``two``) or the level itself, each scored by ``E[catch + W]`` with ``W``
    interpolated in Z. The X and Y errors are independent: the expectation over X's error
    is taken once per X aim for every Y grid level, then over Y's for each Y aim."""
    k, fz = locate(gz, z)
    nx, ny = gx.shape[0], gy.shape[0]
    nq = nodes.shape[0]
    wz = (1.0 - fz) * w[:, :, k] + fz * w[:, :, k + 1]
    # aim ``n`` of each axis: grid points below the level, the last one the level itself
    na = 0
    while na < nx and gx[na] < x:
        na += 1
    nb = 0
    if two:
        while nb < ny and gy[nb] < y:
            nb += 1
    ax, awx, acx = _aims_below(gx, x, na, s_i, nodes, weights)
    ay, awy, acy = _aims_below(gy, y, nb, s_i, nodes, weights)
    best = -np.inf
    best_a, best_b = x, y
    ux = np.empty(ny)  # E over X's error of W(., gy[j]) for one aim a, every j
    for a in range(na + 1):
        for j in range(ny):
            acc = 0.0
            for p in range(2 * nq):
                acc += awx[a, p] * wz[ax[a, p], j]
            ux[j] = acc
        for b in range(nb + 1):
            val = acx[a] + acy[b]
            for r in range(2 * nq):
                val += awy[b, r] * ux[ay[b, r]]
            if val > best:
                best = val
                best_a = gx[a] if a < na else x
                best_b = gy[b] if b < nb else y
    return best_a, best_b


@numba.njit(cache=True, parallel=True)
def policy_noisy_3d(gx, gy, gz, w_all, t, pop, two, s_i, nodes, weights, out):
    """Mortalities ``out[e, :]`` at step ``t[e]`` under implementation error (Models 2-4)."""
    last = w_all.shape[0] - 1
    for e in numba.prange(pop.shape[0]):
        x, y, z = pop[e, 0], pop[e, 1], pop[e, 2]
        a, b = decide_noisy_3d(gx, gy, gz, w_all[min(t[e], last)], x, y, z, two, s_i, nodes, weights)
        out[e, 0] = max(1.0 - a / x, 0.0) if x > 0.0 else 0.0
        if two:
            out[e, 1] = max(1.0 - b / y, 0.0) if y > 0.0 else 0.0
