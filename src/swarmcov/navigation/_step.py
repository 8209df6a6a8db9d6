"""One whole navigator step in a single numba call: grid neighbour search, HRVO choice for
every robot, and the exact safety projection.

It computes what :meth:`HRVONavigator.step_reference` computes with ``cKDTree``,
:func:`~swarmcov.navigation._kernels.hrvo_select` and
:func:`~swarmcov.navigation.safety.safe_velocities` (same neighbour lists in the same order, same
pair order in the safety sweeps), without Python overhead or per-robot allocations.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._grid import build_grid, knn_of, pairs_within
from ._kernels import (
    _CACHE,
    _CONTACT_SLACK,
    build_regions,
    choose_velocity,
    region_buffers,
    scale_pairs,
)

__all__ = ["navigate_step", "static_fractions_into"]

# Grid cells are this much wider than the largest safety reach, so pair queries look at the
# 3 x 3 cells around a robot only.
_CELL_SLACK = 1.0 + 1e-6


@njit(cache=_CACHE, error_model="numpy")
def _ray_fraction(qx, qy, ex, ey, thr):
    """Scalar form of :func:`swarmcov.navigation.safety._ray_fraction`."""
    qq = qx * qx + qy * qy
    c0 = max(qq - thr * thr, _CONTACT_SLACK * qq)
    b = qx * ex + qy * ey
    a = ex * ex + ey * ey
    disc = b * b - a * c0
    if b < 0.0 and a > 0.0 and disc > 0.0:
        s = c0 / (-b + math.sqrt(disc))
        return min(max(s, 0.0), 1.0)
    return 1.0


@njit(cache=_CACHE, error_model="numpy")
def static_fractions_into(p, disp, radius, obs, dom, has_dom, margin, alpha):
    """Step fractions allowed by obstacles and walls (as
    :func:`swarmcov.navigation.safety.static_fractions`), written to ``alpha``."""
    n = p.shape[0]
    m = obs.shape[0]
    for i in range(n):
        a = 1.0
        for o in range(m):
            s = _ray_fraction(
                p[i, 0] - obs[o, 0],
                p[i, 1] - obs[o, 1],
                disp[i, 0],
                disp[i, 1],
                obs[o, 2] + radius + margin,
            )
            a = min(a, s)
        if has_dom:
            lim = np.inf
            for ax in range(2):
                lo = dom[2 * ax]
                hi = dom[2 * ax + 1]
                d = disp[i, ax]
                if d < 0.0:
                    lim = min(lim, max(p[i, ax] - lo - radius - margin, 0.0) / -d)
                elif d > 0.0:
                    lim = min(lim, max(hi - p[i, ax] - radius - margin, 0.0) / d)
            a = min(a, min(lim, 1.0))
        alpha[i] = a


@njit(cache=_CACHE, error_model="numpy", inline="always")
def _clip(x, y, vmax):
    speed = math.sqrt(x * x + y * y)
    if speed > vmax:
        f = vmax / speed
        return x * f, y * f
    return x, y


@njit(cache=_CACHE, error_model="numpy")
def navigate_step(
    p,
    v_in,
    pref,
    obs,
    dom,
    has_dom,
    r,
    c,
    pad_margins,
    margin_rel,
    vmax,
    dt,
    w,
    samples,
    tau_r,
    tau_o,
    dist,
    kmax,
    max_sweeps,
    out,
):
    """Safe velocities of all robots written to ``out`` ``(n, 2)``; returns the number of
    robots that used the fallback.

    ``dist`` is the neighbour distance (``inf``: unlimited), ``kmax`` the neighbour limit
    (``< 0``: unlimited). ``margin_rel`` and ``max_sweeps`` are the safety projection's.
    """
    n = p.shape[0]
    m = obs.shape[0]
    if n == 0:
        return 0
    # numerical margin of the safety projection (safety.safety_margin)
    scale = r
    for i in range(n):
        scale = max(scale, abs(p[i, 0]), abs(p[i, 1]))
    margin = margin_rel * max(scale, 1.0)
    pad = pad_margins * margin
    v = np.empty((n, 2))
    for i in range(n):
        v[i, 0], v[i, 1] = _clip(v_in[i, 0], v_in[i, 1], vmax)
    reach_max = 2.0 * r + margin + 2.0 * vmax * dt * (1.0 + 1e-9) + margin
    x0, y0, cs, nx, ny, start, order = build_grid(p, reach_max * _CELL_SLACK)
    if kmax >= n - 1:
        kmax = -1  # everyone within the distance, as the reference does
    width = n if kmax < 0 else kmax
    nb_j = np.empty(max(width, 1), np.int64)
    nb_d2 = np.empty(max(width, 1))
    cap = min(width, n - 1) + m + 4
    apex, s1, s2, cen, rad, kind, hor, cand_x, cand_y, inv_tc, work = region_buffers(
        cap, samples, vmax
    )
    fallbacks = 0
    for i in range(n):
        nn = 0
        if n > 1 and kmax != 0:
            nn = knn_of(i, p, x0, y0, cs, nx, ny, start, order, dist, kmax, nb_j, nb_d2)
        k = build_regions(
            i, p, v, nb_j, nn, obs, dom, has_dom, r, c, pad, dt, tau_r, tau_o,
            apex, s1, s2, cen, rad, kind, hor,
        )  # fmt: skip
        px, py = _clip(pref[i, 0], pref[i, 1], vmax)
        bx, by, fell = choose_velocity(
            px, py, k, apex, s1, s2, cen, rad, kind, hor, vmax, w, cand_x, cand_y, inv_tc, work
        )
        if fell:
            fallbacks += 1
        if not (math.isfinite(bx) and math.isfinite(by)):
            bx = 0.0
            by = 0.0
        out[i, 0], out[i, 1] = _clip(bx, by, vmax)
    # ---- safety projection (safety.safe_velocities)
    disp = np.empty((n, 2))
    step2 = 0.0
    for i in range(n):
        disp[i, 0] = dt * out[i, 0]
        disp[i, 1] = dt * out[i, 1]
        step2 = max(step2, disp[i, 0] * disp[i, 0] + disp[i, 1] * disp[i, 1])
    alpha = np.empty(n)
    static_fractions_into(p, disp, r, obs, dom, has_dom, margin, alpha)
    if n > 1:
        reach = 2.0 * r + margin + 2.0 * math.sqrt(step2) * (1.0 + 1e-9) + margin
        pi, pj = pairs_within(p, reach, x0, y0, cs, nx, ny, start, order)
        if pi.shape[0]:
            scale_pairs(p, disp, alpha, pi, pj, 2.0 * r + margin, max_sweeps)
    for i in range(n):
        out[i, 0] *= alpha[i]
        out[i, 1] *= alpha[i]
    return fallbacks
