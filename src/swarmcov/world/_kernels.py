"""Numba kernels of the obstacle geometry: distances from points and segments to every edge of
the obstacles' rings, in one pass over the edges (for geometries with few edges, where a tree's
per-query overhead costs more than the search), and from segments to circle centres.

Shapes: points ``(q, 2)``; segments ``a[k] -> b[k]`` ``(n, 2)`` each; edges ``(E, 4)`` of
``(x0, y0, x1, y1)``, every one of positive length, the rings of a polygonal geometry. Strict
IEEE arithmetic (no fast-math), so results are the same on every run. The callers use these
values to decide only what is clear of a threshold by more than their round-off and leave the
rest to shapely (:mod:`swarmcov.world.shapes`).

Every kernel is self-contained: numba's on-disk cache is invalidated by changes to the file of
the cached function only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["circles_clear", "point_clearances", "segments_clear", "warm"]


@njit(cache=True, error_model="numpy", inline="always")
def _point_segment_d2(px: float, py: float, x0: float, y0: float, ex: float, ey: float) -> float:
    """Squared distance from ``(px, py)`` to the segment from ``(x0, y0)`` along ``(ex, ey)``
    (of positive length)."""
    rx = px - x0
    ry = py - y0
    t = (rx * ex + ry * ey) / (ex * ex + ey * ey)
    t = min(max(t, 0.0), 1.0)
    cx = rx - t * ex
    cy = ry - t * ey
    return cx * cx + cy * cy


@njit(cache=True, error_model="numpy", inline="always")
def _crosses_ray(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether the ray from ``(px, py)`` to ``+x`` crosses the edge ``(x0, y0) -> (x1, y1)``
    (half-open in ``y``, so that a ring's vertex on the ray counts once)."""
    return (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0)


@njit(cache=True, error_model="numpy")
def point_clearances(p: np.ndarray, e: np.ndarray, out: np.ndarray) -> None:
    """``out[k]``: the distance from ``p[k]`` to the nearest edge, negative when the ray from
    ``p[k]`` to ``+x`` crosses an odd number of edges (inside the rings). The sign is exact for
    a point off the edges by more than round-off."""
    m = e.shape[0]
    for k in range(p.shape[0]):
        px = p[k, 0]
        py = p[k, 1]
        best = math.inf
        odd = False
        for j in range(m):
            x0 = e[j, 0]
            y0 = e[j, 1]
            x1 = e[j, 2]
            y1 = e[j, 3]
            ex = x1 - x0
            ey = y1 - y0
            if _crosses_ray(px, py, x0, y0, x1, y1):
                odd = not odd
            # the edge's bounding box is at least as far as the edge: skip it when no nearer
            gx = max(min(x0, x1) - px, px - max(x0, x1), 0.0)
            gy = max(min(y0, y1) - py, py - max(y0, y1), 0.0)
            if gx * gx + gy * gy >= best:
                continue
            d2 = _point_segment_d2(px, py, x0, y0, ex, ey)
            if d2 < best:
                best = d2
        d = math.sqrt(best)
        out[k] = math.nan if px != px or py != py else (-d if odd else d)


@njit(cache=True, error_model="numpy")
def segments_clear(
    a: np.ndarray,
    b: np.ndarray,
    e: np.ndarray,
    thr: float,
    rel: float,
    scale: float,
    out: np.ndarray,
) -> int:
    """``out[k]``: whether the segment ``a[k] -> b[k]`` (a point when ``a[k] == b[k]``) keeps
    a distance greater than ``thr`` from every edge and starts outside the rings: 1 when it
    does by more than its tolerance, 0 when it does not by more than it, 2 when it is within
    it (undecided); returns how many are undecided. The tolerance is ``rel`` times the
    largest of ``scale`` and the segment's coordinates' magnitude.

    The distance to an edge is 0 where the segment crosses it, else the least of the four
    endpoint to segment distances (edges whose bounding box is farther than ``thr`` plus the
    tolerance from the segment's are clear without it); a start farther than ``thr`` from
    every edge is inside when the ray from it to ``+x`` crosses an odd number of edges."""
    m = e.shape[0]
    undecided = 0
    for k in range(a.shape[0]):
        ax = a[k, 0]
        ay = a[k, 1]
        bx = b[k, 0]
        by = b[k, 1]
        sx = bx - ax
        sy = by - ay
        moving = sx != 0.0 or sy != 0.0
        tol = rel * max(scale, abs(ax), abs(ay), abs(bx), abs(by))
        far = thr + tol  # an edge farther than this in x or y is clear of the segment
        lo_x = min(ax, bx) - far
        hi_x = max(ax, bx) + far
        lo_y = min(ay, by) - far
        hi_y = max(ay, by) + far
        state = 1
        odd = False
        for j in range(m):
            x0 = e[j, 0]
            y0 = e[j, 1]
            x1 = e[j, 2]
            y1 = e[j, 3]
            ex = x1 - x0
            ey = y1 - y0
            if _crosses_ray(ax, ay, x0, y0, x1, y1):
                odd = not odd
            if max(x0, x1) < lo_x or min(x0, x1) > hi_x or max(y0, y1) < lo_y or min(y0, y1) > hi_y:
                continue
            d2 = _point_segment_d2(ax, ay, x0, y0, ex, ey)
            if moving:
                d2 = min(d2, _point_segment_d2(bx, by, x0, y0, ex, ey))
                d2 = min(d2, _point_segment_d2(x0, y0, ax, ay, sx, sy))
                d2 = min(d2, _point_segment_d2(x1, y1, ax, ay, sx, sy))
                o0 = sx * (y0 - ay) - sy * (x0 - ax)
                o1 = sx * (y1 - ay) - sy * (x1 - ax)
                q0 = ex * (ay - y0) - ey * (ax - x0)
                q1 = ex * (by - y0) - ey * (bx - x0)
                if o0 * o1 < 0.0 and q0 * q1 < 0.0:
                    d2 = 0.0
            d = math.sqrt(d2)
            if d < thr - tol:
                state = 0
                break
            if not d > far:  # within the tolerance, or not a number: undecided
                state = 2
        if state == 1 and odd:
            state = 0
        out[k] = state
        undecided += state == 2
    return undecided


@njit(cache=True, error_model="numpy")
def circles_clear(
    a: np.ndarray,
    b: np.ndarray,
    obs: np.ndarray,
    margin: float,
    keep: float,
    rel: float,
    scale: float,
    out: np.ndarray,
) -> int:
    """``out[k]``: whether the segment ``a[k] -> b[k]`` (a point when ``a[k] == b[k]``) keeps
    a distance of at least ``keep * (r + margin)`` from the centre of every circle ``(x, y, r)``
    of ``obs``: 1 when it does by more than its tolerance, 0 when it does not by more than
    it, 2 when it is within it (undecided); returns how many are undecided. The tolerance is
    ``rel`` times the largest of ``scale`` and the segment's coordinates' magnitude."""
    m = obs.shape[0]
    undecided = 0
    for k in range(a.shape[0]):
        ax = a[k, 0]
        ay = a[k, 1]
        sx = b[k, 0] - ax
        sy = b[k, 1] - ay
        dd = sx * sx + sy * sy
        tol = rel * max(scale, abs(ax), abs(ay), abs(b[k, 0]), abs(b[k, 1]))
        state = 1
        for j in range(m):
            rx = obs[j, 0] - ax
            ry = obs[j, 1] - ay
            t = 0.0
            if dd > 0.0:
                t = min(max((rx * sx + ry * sy) / dd, 0.0), 1.0)
            cx = rx - t * sx
            cy = ry - t * sy
            d = math.sqrt(cx * cx + cy * cy)
            lim = keep * (obs[j, 2] + margin)
            if d < lim - tol:
                state = 0
                break
            if not d > lim + tol:  # within the tolerance, or not a number: undecided
                state = 2
        out[k] = state
        undecided += state == 2
    return undecided


def warm() -> None:
    """Compile (or load from the cache) the kernels for the arrays the geometry passes."""
    e = np.array([[0.0, 0.0, 1.0, 0.0]])
    p = np.zeros((1, 2))
    out = np.empty(1)
    point_clearances(p, e, out)
    status = np.empty(1, dtype=np.int8)
    segments_clear(p, p.copy(), e, 0.5, 1e-9, 1.0, status)
    circles_clear(p, p.copy(), np.array([[1.0, 1.0, 0.5]]), 0.1, 1.0, 1e-9, 1.0, status)
