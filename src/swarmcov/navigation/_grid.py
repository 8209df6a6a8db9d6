"""Uniform-grid (cell list) neighbour search in numba: the navigator's fast path.

The grid is rebuilt from the positions every step (a counting sort of the robots by cell,
``O(n + cells)``); a query visits cells in rings of growing Chebyshev distance around the
robot's cell and stops as soon as no unvisited cell can hold a closer point. The number of
cells is kept proportional to ``n`` whatever the spread of the points, so the whole step costs
``O(n)`` for bounded neighbour counts and the search stays exact.

Semantics match the ``scipy.spatial.cKDTree`` reference used by
:meth:`HRVONavigator.step_reference`:

- :func:`knn_of` with ``kmax >= 0``: the ``kmax`` nearest other robots at distance
  ``< dist`` (``cKDTree.query`` with ``distance_upper_bound``), ordered by distance, then index;
- :func:`knn_of` with ``kmax < 0``: every other robot at distance ``<= dist``
  (``cKDTree.query_pairs``), ordered by index;
- :func:`pairs_within`: the pairs ``i < j`` at distance ``<= reach``, in lexicographic order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernels import _CACHE

__all__ = ["CELLS_PER_ROBOT", "build_grid", "grid_neighbors", "knn_of", "pairs_within"]

# Upper bound on the number of grid cells per robot (memory and the cost of clearing counts).
CELLS_PER_ROBOT = 4.0


@njit(cache=_CACHE)
def build_grid(p, cell):
    """Cell list of the points ``p`` ``(n, 2)`` with cells of side at least ``cell``.

    Returns ``(x0, y0, cs, nx, ny, start, order)``: grid origin, cell side, cell counts,
    ``start`` ``(nx * ny + 1,)`` offsets into ``order`` ``(n,)`` (robots of cell ``c`` are
    ``order[start[c]:start[c + 1]]``, in increasing index; cell ``c = gx + nx * gy``).
    """
    n = p.shape[0]
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(n):
        x0 = min(x0, p[i, 0])
        x1 = max(x1, p[i, 0])
        y0 = min(y0, p[i, 1])
        y1 = max(y1, p[i, 1])
    if n == 0:
        x0 = y0 = x1 = y1 = 0.0
    w = x1 - x0
    h = y1 - y0
    budget = CELLS_PER_ROBOT * max(n, 1)
    cs = max(cell, math.sqrt(w * h / budget), w / budget, h / budget)
    if not cs > 0.0 or not math.isfinite(cs):
        cs = 1.0
    nx = int(w / cs) + 1
    ny = int(h / cs) + 1
    start = np.zeros(nx * ny + 1, np.int64)
    cell_of = np.empty(n, np.int64)
    for i in range(n):
        gx = min(int((p[i, 0] - x0) / cs), nx - 1)
        gy = min(int((p[i, 1] - y0) / cs), ny - 1)
        c = gx + nx * gy
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return x0, y0, cs, nx, ny, start, order


@njit(cache=_CACHE, inline="always")
def _before(d2a, ja, d2b, jb):
    return d2a < d2b or (d2a == d2b and ja < jb)


@njit(cache=_CACHE)
def _scan(c, i, px, py, p, start, order, kmax, d2max, count, out_j, out_d2):
    """Add the robots of cell ``c`` to robot ``i``'s neighbour list; returns its new length."""
    for q in range(start[c], start[c + 1]):
        j = order[q]
        if j == i:
            continue
        dx = p[j, 0] - px
        dy = p[j, 1] - py
        d2 = dx * dx + dy * dy
        if kmax >= 0:
            if not d2 < d2max:
                continue
            if count < kmax:
                pos = count
                count += 1
            elif _before(d2, j, out_d2[kmax - 1], out_j[kmax - 1]):
                pos = kmax - 1
            else:
                continue
            while pos > 0 and _before(d2, j, out_d2[pos - 1], out_j[pos - 1]):
                out_d2[pos] = out_d2[pos - 1]
                out_j[pos] = out_j[pos - 1]
                pos -= 1
            out_d2[pos] = d2
            out_j[pos] = j
        elif d2 <= d2max:
            out_j[count] = j
            count += 1
    return count


@njit(cache=_CACHE)
def knn_of(i, p, x0, y0, cs, nx, ny, start, order, dist, kmax, out_j, out_d2):
    """Neighbours of robot ``i`` (see the module docstring) written to ``out_j``; returns
    their number. ``out_d2`` is scratch (squared distances). ``dist`` may be ``inf``."""
    px = p[i, 0]
    py = p[i, 1]
    hx = min(int((px - x0) / cs), nx - 1)
    hy = min(int((py - y0) / cs), ny - 1)
    d2max = dist * dist
    limited = kmax >= 0
    count = 0
    if limited and kmax == 0:
        return 0
    rho = 0
    while True:
        glo = max(hy - rho, 0)
        ghi = min(hy + rho, ny - 1)
        for gy in range(glo, ghi + 1):
            if gy == hy - rho or gy == hy + rho:
                for gx in range(max(hx - rho, 0), min(hx + rho, nx - 1) + 1):
                    count = _scan(
                        gx + nx * gy, i, px, py, p, start, order, kmax, d2max, count, out_j, out_d2
                    )
            else:  # interior row of the ring: only its two end cells
                if hx - rho >= 0:
                    count = _scan(
                        hx - rho + nx * gy,
                        i,
                        px,
                        py,
                        p,
                        start,
                        order,
                        kmax,
                        d2max,
                        count,
                        out_j,
                        out_d2,
                    )
                if hx + rho <= nx - 1:
                    count = _scan(
                        hx + rho + nx * gy,
                        i,
                        px,
                        py,
                        p,
                        start,
                        order,
                        kmax,
                        d2max,
                        count,
                        out_j,
                        out_d2,
                    )
        # every point outside the visited block is at least `bound` away
        bound = np.inf
        if hx - rho > 0:
            bound = min(bound, px - (x0 + (hx - rho) * cs))
        if hx + rho < nx - 1:
            bound = min(bound, x0 + (hx + rho + 1) * cs - px)
        if hy - rho > 0:
            bound = min(bound, py - (y0 + (hy - rho) * cs))
        if hy + rho < ny - 1:
            bound = min(bound, y0 + (hy + rho + 1) * cs - py)
        # slack for the rounding of the cell assignment
        bound -= 1e-9 * cs + 1e-12 * (abs(px) + abs(py))
        if bound == np.inf or bound > dist:
            break
        if limited and count == kmax and out_d2[kmax - 1] <= bound * bound:
            break
        rho += 1
    if not limited and count > 1:
        out_j[:count] = np.sort(out_j[:count])
    return count


@njit(cache=_CACHE)
def grid_neighbors(p, dist, kmax, cell):
    """CSR ``(indptr (n+1,), indices)`` of every robot's neighbours via :func:`knn_of`."""
    n = p.shape[0]
    x0, y0, cs, nx, ny, start, order = build_grid(p, cell)
    width = n if kmax < 0 else min(kmax, n)
    buf_j = np.empty(max(width, 1), np.int64)
    buf_d2 = np.empty(max(width, 1))
    indptr = np.zeros(n + 1, np.int64)
    indices = np.empty(n * width, np.int64)
    for i in range(n):
        cnt = knn_of(i, p, x0, y0, cs, nx, ny, start, order, dist, kmax, buf_j, buf_d2)
        indices[indptr[i] : indptr[i] + cnt] = buf_j[:cnt]
        indptr[i + 1] = indptr[i] + cnt
    return indptr, indices[: indptr[n]]


@njit(cache=_CACHE)
def pairs_within(p, reach, x0, y0, cs, nx, ny, start, order):
    """Pairs ``(pi, pj)`` with ``i < j`` and ``|p_i - p_j| <= reach``, lexicographic order."""
    n = p.shape[0]
    span = int(reach / cs) + 1  # >= ceil(reach / cs), with room for rounding
    r2 = reach * reach
    cap = 8 * n + 16
    pi = np.empty(cap, np.int64)
    pj = np.empty(cap, np.int64)
    found = np.empty(n, np.int64)
    count = 0
    for i in range(n):
        px = p[i, 0]
        py = p[i, 1]
        hx = min(int((px - x0) / cs), nx - 1)
        hy = min(int((py - y0) / cs), ny - 1)
        nf = 0
        for gy in range(max(hy - span, 0), min(hy + span, ny - 1) + 1):
            for gx in range(max(hx - span, 0), min(hx + span, nx - 1) + 1):
                c = gx + nx * gy
                for q in range(start[c], start[c + 1]):
                    j = order[q]
                    if j <= i:
                        continue
                    dx = p[j, 0] - px
                    dy = p[j, 1] - py
                    if dx * dx + dy * dy <= r2:
                        found[nf] = j
                        nf += 1
        # insertion sort (lists are short: robots cannot crowd closer than 2 r)
        for a in range(1, nf):
            x = found[a]
            b = a
            while b > 0 and found[b - 1] > x:
                found[b] = found[b - 1]
                b -= 1
            found[b] = x
        if count + nf > cap:
            cap = 2 * (count + nf)
            grown_i = np.empty(cap, np.int64)
            grown_j = np.empty(cap, np.int64)
            grown_i[:count] = pi[:count]
            grown_j[:count] = pj[:count]
            pi = grown_i
            pj = grown_j
        for a in range(nf):
            pi[count] = i
            pj[count] = found[a]
            count += 1
    return pi[:count], pj[:count]
