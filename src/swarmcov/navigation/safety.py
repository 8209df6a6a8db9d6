"""Exact safety projection: the last word on every velocity a navigator returns.

Given a safe state (robot centres at least ``2 r`` apart, at least ``r_o + r`` from every
obstacle centre and ``r`` from every obstacle segment, discs inside the domain) and proposed
velocities, :func:`safe_velocities`
scales each robot's velocity by a fraction ``alpha_i`` in ``[0, 1]`` so that along the straight
step ``p + s dt alpha v``, ``s`` in ``[0, 1]``, (neighbours moving too) no pair, obstacle or wall
constraint is violated. Zero velocity is always safe, so a solution exists; the pair iteration
only shrinks fractions and ends by stopping robots of pairs that do not settle.

Constraints are kept with a tiny margin ``m`` (``MARGIN_REL`` times the coordinate scale) so
that rounding in ``p + dt v`` cannot push a clearance below zero (a navigator working relative to
an origin far from 0 raises the relative margin with :func:`frame_margin_rel`, so that rounding
its positions to world coordinates cannot either); a pair or obstacle already
closer than ``threshold + m`` keeps its current distance as threshold (it may move apart or
slide, never closer).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ._kernels import _CONTACT_SLACK, compile_kernel, scale_pairs

__all__ = [
    "COORD_ULPS",
    "MARGIN_REL",
    "MAX_SWEEPS",
    "frame_margin_rel",
    "safe_velocities",
    "safety_margin",
    "segment_fractions",
    "static_fractions",
]

MARGIN_REL = 1e-9
MAX_SWEEPS = 64
#: A navigator working relative to an origin keeps a margin of at least this many float64
#: spacings (``np.spacing``) of the world's largest coordinate: the positions it returns are
#: rounded to world coordinates (at most half a spacing per coordinate, so at most 1.5
#: spacings of any distance), and the clearances recorded from them are computed there too.
COORD_ULPS = 64.0


def safety_margin(
    positions: np.ndarray,
    radius: float,
    domain: tuple[float, float, float, float] | None = None,
    rel: float = MARGIN_REL,
) -> float:
    """The numerical margin kept on top of every hard constraint: ``rel`` (``MARGIN_REL``)
    times the world's scale, the largest of ``radius``, the coordinates ``|p|`` of
    ``positions`` ``(n, 2)`` and the domain's bounds ``|x|, |y|`` (a length: a power-of-two
    scaled world has the margin scaled alike, bit for bit)."""
    scale = max(radius, float(np.max(np.abs(positions))) if positions.size else 0.0)
    if domain is not None:
        scale = max(scale, *(abs(float(x)) for x in domain))
    return rel * scale


def frame_margin_rel(
    radius: float, domain: tuple[float, float, float, float], world_scale: float
) -> float:
    """The relative margin of a navigator whose coordinates are relative to an origin:
    ``MARGIN_REL``, or more where :data:`COORD_ULPS` spacings of ``world_scale`` (the largest
    ``|x|, |y|`` of the domain in world coordinates) are more than ``MARGIN_REL`` times the
    scale of :func:`safety_margin` in the navigator's coordinates (``radius`` and the
    ``domain`` there, which holds every position). With the origin at 0 both scales are one
    and the margin is ``MARGIN_REL``'s."""
    local = max(float(radius), *(abs(float(x)) for x in domain))
    return max(MARGIN_REL, COORD_ULPS * float(np.spacing(float(world_scale))) / local)


def _dot2(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``u . w`` over the last axis (of length 2), rounded as ``ux * wx + uy * wy``."""
    return u[..., 0] * w[..., 0] + u[..., 1] * w[..., 1]


def _ray_fraction(q: np.ndarray, e: np.ndarray, thr: np.ndarray) -> np.ndarray:
    """Largest ``s`` in [0, 1] keeping ``|q + s' e| >= min(thr, |q|)`` for ``s' <= s``.

    Arrays broadcast over leading axes; ``q`` and ``e`` end in an axis of length 2.
    """
    # x * x + y * y written out, as the compiled kernels round it: einsum's loops may fuse a
    # multiply and an add (an FMA) on some CPUs and not on others
    qq = _dot2(q, q)
    c0 = np.maximum(qq - thr * thr, _CONTACT_SLACK * qq)
    b = _dot2(q, e)
    a = _dot2(e, e)
    disc = b * b - a * c0
    hit = (b < 0.0) & (a > 0.0) & (disc > 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = np.where(hit, c0 / (-b + np.sqrt(np.where(hit, disc, 0.0))), 1.0)
    return np.clip(s, 0.0, 1.0)


def segment_fractions(
    positions: np.ndarray, disp: np.ndarray, segments: np.ndarray, thr: float
) -> np.ndarray:
    """Largest ``s`` in [0, 1] for each robot ``(n,)`` and segment ``(m,)``, ``(n, m)``: along
    ``p + s' disp``, ``s' <= s``, the centre stays at least ``thr`` (or its current distance,
    when that is smaller) from the segment ``(x0, y0, x1, y1)``: the first contact with the
    capsule (an end disc, or a side of the band between the ends)."""
    p = positions[:, None, :]
    e = np.broadcast_to(disp[:, None, :], (len(positions), len(segments), 2))
    a = segments[None, :, :2]
    b = segments[None, :, 2:]
    q = p - a
    g = b - a
    gg = g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1]
    qg = q[..., 0] * g[..., 0] + q[..., 1] * g[..., 1]
    pos = gg > 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lam = np.where(pos, np.minimum(np.maximum(qg / np.where(pos, gg, 1.0), 0.0), 1.0), 0.0)
        w = q - lam[..., None] * g
        d2 = w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1]
        dd = np.sqrt(d2)
        far = dd - np.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1]) > thr
        t = np.where(d2 >= thr * thr, thr, dd)
        s = np.minimum(_ray_fraction(q, e, t), _ray_fraction(p - b, e, t))
        gl = np.sqrt(gg)
        h0 = (g[..., 0] * q[..., 1] - g[..., 1] * q[..., 0]) / gl
        h1 = (g[..., 0] * e[..., 1] - g[..., 1] * e[..., 0]) / gl
        ah = np.abs(h0)
        sf = np.maximum(ah - t, _CONTACT_SLACK * ah) / np.abs(h1)
        along = qg + sf * (e[..., 0] * g[..., 0] + e[..., 1] * g[..., 1])
        face = pos & (h0 * h1 < 0.0) & (sf < s) & (along >= 0.0) & (along <= gg)
    return np.where(far, 1.0, np.where(face, sf, s))


def static_fractions(
    positions: np.ndarray,
    disp: np.ndarray,
    radius: float,
    obstacles: np.ndarray,
    domain: tuple[float, float, float, float] | None,
    margin: float,
    segments: np.ndarray | None = None,
) -> np.ndarray:
    """Step fractions ``(n,)`` allowed by obstacle circles ``(m, 3)``, obstacle segments
    ``(ms, 4)`` and domain walls alone."""
    alpha = np.ones(len(positions))
    if len(obstacles):
        q = positions[:, None, :] - obstacles[None, :, :2]
        thr = (obstacles[:, 2] + radius + margin)[None, :]
        e = np.broadcast_to(disp[:, None, :], q.shape)
        alpha = np.minimum(alpha, _ray_fraction(q, e, thr).min(axis=1))
    if segments is not None and len(segments):
        frac = segment_fractions(positions, disp, segments, radius + margin)
        alpha = np.minimum(alpha, frac.min(axis=1))
    if domain is not None:
        lo = np.array([domain[0], domain[2]])
        hi = np.array([domain[1], domain[3]])
        gap_lo = np.maximum(positions - lo - radius - margin, 0.0)
        gap_hi = np.maximum(hi - positions - radius - margin, 0.0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lim = np.where(disp < 0.0, gap_lo / -disp, np.where(disp > 0.0, gap_hi / disp, np.inf))
        alpha = np.minimum(alpha, np.minimum(lim.min(axis=1), 1.0))
    return alpha


def safe_velocities(
    positions: np.ndarray,
    velocities: np.ndarray,
    *,
    radius: float,
    dt: float,
    obstacles: np.ndarray,
    domain: tuple[float, float, float, float] | None,
    tree: cKDTree | None = None,
    segments: np.ndarray | None = None,
    margin_rel: float = MARGIN_REL,
    obstacle_radius: float | None = None,
) -> np.ndarray:
    """Scale ``velocities`` ``(n, 2)`` so that the step ``positions + dt * v`` stays safe.

    ``positions`` must be a safe state; ``obstacles`` are circles ``(m, 3)``, ``segments``
    obstacle edges ``(ms, 4)``; ``margin_rel`` the relative margin of :func:`safety_margin`.
    ``obstacle_radius`` (default ``radius``) is the radius kept from obstacles and the domain's
    walls, ``radius`` the one of the robots among themselves (``2 radius`` between two).
    Returns new ``(n, 2)`` velocities, each a non-negative multiple (at most 1) of the
    proposed one.
    """
    p = np.ascontiguousarray(positions, dtype=float)
    v = np.ascontiguousarray(velocities, dtype=float)
    n = len(p)
    if n == 0:
        return v.copy()
    margin = safety_margin(p, radius, domain, margin_rel)
    disp = dt * v
    keep = radius if obstacle_radius is None else obstacle_radius
    alpha = static_fractions(p, disp, keep, obstacles, domain, margin, segments)
    if n > 1:
        step = float(np.sqrt(np.max(_dot2(disp, disp))))
        reach = 2.0 * radius + margin + 2.0 * step * (1.0 + 1e-9) + margin
        if tree is None:
            tree = cKDTree(p)
        pairs = tree.query_pairs(reach, output_type="ndarray")
        if len(pairs):
            pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # sweep in a fixed order
            compile_kernel(scale_pairs)
            scale_pairs(
                p,
                disp,
                alpha,
                np.ascontiguousarray(pairs[:, 0]),
                np.ascontiguousarray(pairs[:, 1]),
                2.0 * radius + margin,
                MAX_SWEEPS,
            )
    return v * alpha[:, None]
