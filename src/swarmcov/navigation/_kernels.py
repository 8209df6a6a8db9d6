"""Numba kernels of the HRVO navigator: cone construction, velocity choice, safety scaling,
uniform-grid neighbour search and the whole step in one call (:func:`navigate_step`).

All kernels live in this one file: numba's on-disk cache is invalidated by changes to the file
of the cached function only, so a kernel calling kernels of another file could be loaded stale.

Regions are the columns of one per-robot buffer (one row per quantity, so that loops over the
regions read contiguous memory and vectorise; one array also keeps the cost of passing buffers
between compiled functions low). Each region is described by an apex ``a`` and two unit side
directions ``s1`` (right side) and ``s2`` (left side); a velocity ``v`` lies strictly inside when
``det(s1, v - a) > 0`` and ``det(s2, v - a) < 0``. A half-plane is the degenerate cone
``s2 = -s1``. For the time-to-collision of the fallback each region also keeps a ``kind``:

- ``CONE``: ray from the origin with direction ``v - a`` against the disc of centre ``cen`` and
  radius ``rad`` (inside the cone exactly when the ray hits the disc);
- ``DISC``: the same test for a pair already inside its clearance band (``rad`` is the hard
  contact radius);
- ``WALL``: outward normal ``cen`` and gap ``rad``; collision after ``gap / (v . n)``;
- ``SEG``: an obstacle segment from ``cen`` to ``b`` (relative to the robot, apex 0), inflated
  by ``rad`` (a capsule): ``v`` is inside when the ray ``t v``, ``0 < t < hor``, meets the
  capsule. The sides are the legs (the outer tangents of the two end discs); ``nrm`` is the unit
  normal of the segment's line toward the robot and ``hf`` the distance of the capsule's near
  face from the robot (``nrm = 0`` when the face is not the part seen first). With a finite
  horizon the cap is ``1 / hor`` times the capsule's near boundary: the two end circles and the
  face between them (as RVO2 truncates the velocity obstacle of an obstacle segment by
  ``timeHorizonObst``).

With a finite horizon the nearest admissible velocity may lie where a cap meets a side, another
cap or the speed circle; those points are candidates too (:func:`_cap_candidates`).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit, types

__all__ = [
    "COMPILE_SECONDS",
    "compile_kernel",
    "compile_kernels",
    "compile_notice",
    "kernel_cached",
    "kernel_signature",
    "kernels_cached",
]

# Compiled kernels are cached next to this file (or in the user cache when that is read-only);
# numba recompiles when this file changes, so a stale or missing cache only costs compile time.
_CACHE = True

# ------------------------------------------------------------------------ compilation
# Every kernel but the inlined ones is compiled for one list of argument types (given to
# _kernel), by compile_kernel on first use, callees first, and is then closed to other types.
# numba would otherwise compile a kernel once for each type combination its callers pass,
# including literal constants (``f(buf, 0)`` and ``f(buf, row)`` are two compilations), and
# each compilation of a callee is optimised again inside every caller. Arrays the kernel only
# reads are declared read-only, which accepts writable arrays too.
_F8 = types.float64
_I8 = types.int64
_B1 = types.boolean
_F1 = types.Array(_F8, 1, "C")
_F2 = types.Array(_F8, 2, "C")
_I1 = types.Array(_I8, 1, "C")
_I2 = types.Array(_I8, 2, "C")
_B1A = types.Array(_B1, 1, "C")
_F1R = types.Array(_F8, 1, "C", readonly=True)
_F2R = types.Array(_F8, 2, "C", readonly=True)
_I1R = types.Array(_I8, 1, "C", readonly=True)
_I2R = types.Array(_I8, 2, "C", readonly=True)

_SIGNATURES: dict[Any, tuple[Any, ...]] = {}
_PENDING: set[Any] = set()


def _kernel(
    *argtypes: Any, allocates: bool = False, **options: Any
) -> Callable[[Callable[..., Any]], Any]:
    """``njit(cache=True, **options)`` compiled for the argument types ``argtypes`` only.

    A kernel that does not allocate arrays (``allocates=False``) is compiled without numba's
    reference counting: otherwise each call of it counts its array arguments up on entry and
    down on exit (atomic operations: about 4% of the Blocks benchmark's step time, results
    unchanged). Compiling fails with a typing error if such a kernel does allocate."""

    def wrap(func: Callable[..., Any]) -> Any:
        nrt = {} if allocates else {"_nrt": False}
        disp = njit(cache=_CACHE, **options, **nrt)(func)  # type: ignore[call-overload]
        _SIGNATURES[disp] = tuple(argtypes)
        _PENDING.add(disp)
        return disp

    return wrap


def kernel_signature(kernel: Any) -> tuple[Any, ...]:
    """The argument types ``kernel`` is compiled for."""
    return _SIGNATURES[kernel]


def kernel_cached(kernel: Any, signature: tuple[Any, ...] | None = None) -> bool:
    """Whether ``kernel`` (a numba dispatcher) is compiled for ``signature`` (default: its
    declared one) in this process or found in numba's on-disk cache index for this numba
    version, machine and source. Reads one small index file; ``False`` when in doubt."""
    sig = _SIGNATURES.get(kernel) if signature is None else tuple(signature)
    if sig is None:
        return False
    if sig in kernel.overloads:
        return True
    try:  # numba's cache index (not a public interface: any failure means "not cached")
        cache = kernel._cache
        key = cache._index_key(sig, kernel.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:
        return False


def _callees(kernel: Any) -> list[Any]:
    names = kernel.py_func.__code__.co_names
    return [g for g in (globals().get(n) for n in names) if g in _SIGNATURES]


def compile_kernel(kernel: Any) -> None:
    """Compile ``kernel`` for its declared types (or load it from the cache), then close it to
    other types. Its callees are compiled first unless the kernel itself is cached (its cached
    code holds theirs) and not inlined (its callers are compiled from its source, so they call
    its callees themselves). Cheap once done."""
    if kernel not in _PENDING:
        return
    sig = _SIGNATURES[kernel]
    if not kernel_cached(kernel) or kernel.targetoptions.get("inline") == "always":
        for callee in _callees(kernel):
            compile_kernel(callee)
    kernel.compile(sig)
    kernel.disable_compile()
    _PENDING.discard(kernel)


CONE = 0
DISC = 1
WALL = 2
SEG = 3

# A neighbour moving at most this fraction of v_max is at rest (see build_regions).
_STILL = 0.01
# Below this value of sin(2 * half-angle) a cone is treated as the half-plane of an overlap:
# the apex formula divides by it.
_MIN_CONE_SIN = 1e-9
# Relative tolerance of the speed limit for candidates lying on the speed circle.
_SPEED_TOL = 1e-12
# A pair's contact time must be below 1 - _STEP_TOL to count as a violation (avoids endless
# rescaling by rounding noise; the endpoint error it allows is _STEP_TOL * |displacement|).
_STEP_TOL = 1e-12
# Pairs in contact keep |q|^2 (1 - _CONTACT_SLACK) as floor, so that sliding along a neighbour
# with rounding noise in the normal component is not mistaken for approach (the distance may
# dip by at most _CONTACT_SLACK / 2 relative).
_CONTACT_SLACK = 1e-20
# A candidate on a truncated cone's cap (collision exactly at the horizon) counts as free.
_HORIZON_TOL = 1e-9
# Relative margin of the bounds that drop a side from the pairwise intersections (the
# intersections and their distances are rounded).
_BOUND_TOL = 1e-9
# Region buffers are padded to a multiple of this many regions (with empty ones), so that the
# branch-free validity test runs in whole vector lanes.
_PAD = 8
# The fallback ranks its samples by this many nearest regions first.
_FALLBACK_FIRST = 4
# Vector lanes of the intersection rows (4 doubles in 256 bits).
_LANES = 4
# Rows of the region buffer (one column per region): apex, right side, left side, centre
# (or wall normal, or a segment's first end), radius (or wall gap), time horizon, kind; a
# segment's second end (the centre again for the other kinds), the unit normal of its line
# toward the robot and the distance of its capsule's near face (zero for the other kinds).
_AX, _AY, _S1X, _S1Y, _S2X, _S2Y, _UX, _UY, _RAD, _HOR, _KIND, _BX, _BY, _NX, _NY, _HF = range(16)
_NREG = 16
# Rows after _NREG: compact copies of the truncated cones' rows _AX .. _HOR (row _TRUNC + r
# holds row r; columns 0 .. nt - 1, padded to whole vector lanes with empty regions), tested
# apart from the plain ones; _TJ: their index.
_TRUNC = _NREG
_TAX, _TAY, _TS1X, _TS1Y, _TS2X, _TS2Y, _TUX, _TUY, _TRAD, _THOR = range(_TRUNC, _TRUNC + _HOR + 1)
_TJ = _THOR + 1
# Then, when some regions are truncated or segments, a copy of rows _AX .. _S2Y (from row
# _PLAIN on) where only the plain regions (no horizon, no segment) keep their sides and the
# others are empty: their plain test is that of the regions without a horizon.
_PLAIN = _TJ + 1
_NREG_ALL = _PLAIN + _S2Y + 1
# Rows of the float scratch buffer of the choice: kept sides (direction, apex, distance bound),
# candidates (point, squared distance to v_des) and one row of pair intersections; of the
# integer one: kept sides' cones, candidates' regions.
_LX, _LY, _LAX, _LAY, _LB, _CX, _CY, _CD, _PX, _PY, _PD = range(11)
_NWORK = 11
_LC, _CE, _CF = range(3)
_NIWORK = 3
# Fast-math flags for the HRVO choice (not for the safety kernels, which stay strict IEEE);
# no "nnan"/"ninf": infinities mark "no collision" and "nothing found yet".
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
_STRICT = {"nsz", "arcp", "afn", "reassoc"}


@_kernel(_F8, _F8, _F8, _F8, error_model="numpy", fastmath=_FAST)
def _det(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


@_kernel(_F8, _F8, _F8, error_model="numpy", fastmath=_FAST)
def cone_sides(ux: float, uy: float, radius: float):
    """Right and left unit sides of the cone from the origin tangent to the disc ``D(u, R)``,
    and ``sin(2 * half-angle)``. Requires ``|u| > R``; no trigonometric calls."""
    dist = math.sqrt(ux * ux + uy * uy)
    ex = ux / dist
    ey = uy / dist
    sn = radius / dist
    cs = math.sqrt(max(1.0 - sn * sn, 0.0))
    return (
        ex * cs + ey * sn,
        -ex * sn + ey * cs,
        ex * cs - ey * sn,
        ex * sn + ey * cs,
        2.0 * sn * cs,
    )


@_kernel(*(_F8,) * 11, error_model="numpy", fastmath=_FAST)
def hrvo_apex(vax, vay, vbx, vby, ux, uy, s1x, s1y, s2x, s2y, sin2):
    """Apex of HRVO_{A|B} (Snape et al. 2011).

    The VO of B has apex ``v_B``; the RVO has apex ``(v_A + v_B) / 2`` and the same sides. When
    ``v_A`` lies left of the RVO centre line (``det(u, v_A - v_B) > 0``) the HRVO keeps the RVO's
    left side and the VO's right side, so its apex is their intersection; otherwise the mirror.
    """
    d = sin2
    wx = vax - vbx
    wy = vay - vby
    if _det(ux, uy, wx, wy) > 0.0:
        s = 0.5 * _det(wx, wy, s2x, s2y) / d
        return vbx + s * s1x, vby + s * s1y
    s = 0.5 * _det(s1x, s1y, wx, wy) / d
    return vbx + s * s2x, vby + s * s2y


@njit(cache=_CACHE, error_model="numpy", inline="always")
def _put_empty(reg, base, j):
    """Column ``j`` of rows ``base + _AX .. base + _S2Y``: apex 0 and equal sides, so that no
    point is strictly inside."""
    reg[base + _AX, j] = 0.0
    reg[base + _AY, j] = 0.0
    reg[base + _S1X, j] = 1.0
    reg[base + _S1Y, j] = 0.0
    reg[base + _S2X, j] = 1.0
    reg[base + _S2Y, j] = 0.0


@njit(cache=_CACHE, error_model="numpy", fastmath=_FAST, inline="always")
def _at_or_beyond(cc, lim, wu, disc):
    """``cc >= lim * (wu + sqrt(disc))`` for ``lim > 0``, ``disc >= 0``, without the root:
    the first collision of a ray ``t w`` with a disc (``wu = w . u``, ``cc = |u|^2 - R^2``,
    ``disc = wu^2 - |w|^2 cc``), at ``t = cc / (wu + sqrt(disc))``, comes at ``lim`` or later."""
    a = cc - lim * wu
    return (a >= 0.0) & (a * a >= lim * lim * disc)


@_kernel(_F2, _I8, _I8, _I8, _F2R, error_model="numpy", fastmath=_FAST)
def _inverse_collision_times(buf, row, nq, k, reg):
    """``buf[row + 2, q] = 1 / tc(v_q)`` for ``q < nq``: inverse of the earliest collision
    time of velocity ``v_q = (buf[row, q], buf[row + 1, q])`` over the ``k`` regions ``reg``
    (0: never; ``inf``: in contact and approaching)."""
    for q in range(nq):
        buf[row + 2, q] = 0.0
    _inverse_times_over(buf, row, nq, 0, k, reg)


@_kernel(_F2, _I8, _I8, _I8, _I8, _F2R, error_model="numpy", fastmath=_FAST)
def _inverse_times_over(buf, row, nq, j0, j1, reg):
    """``buf[row + 2, q]`` raised to the inverse collision time of ``v_q`` with the regions
    ``j0 .. j1 - 1`` where that is larger (:func:`_inverse_collision_times`; the maximum is
    exact, so the regions may come in any grouping).

    Inverse times need no division per velocity, and the loops vectorise.
    """
    for j in range(j0, j1):
        ux = reg[_UX, j]
        uy = reg[_UY, j]
        rj = reg[_RAD, j]
        if reg[_KIND, j] == WALL:
            inv_gap = 1.0 / rj if rj > 0.0 else np.inf
            for q in range(nq):
                vn = buf[row, q] * ux + buf[row + 1, q] * uy
                buf[row + 2, q] = max(buf[row + 2, q], vn * inv_gap if vn > 0.0 else 0.0)
            continue
        ax = reg[_AX, j]
        ay = reg[_AY, j]
        cc = ux * ux + uy * uy - rj * rj
        inv_cc = 1.0 / cc if cc > 0.0 else np.inf
        cc = max(cc, 0.0)
        for q in range(nq):
            wx = buf[row, q] - ax
            wy = buf[row + 1, q] - ay
            wu = wx * ux + wy * uy
            disc = wu * wu - (wx * wx + wy * wy) * cc
            # 1 / t = (wu + sqrt(disc)) / cc for the smaller root t = cc / (wu + sqrt(disc))
            inv = (wu + math.sqrt(max(disc, 0.0))) * inv_cc
            buf[row + 2, q] = max(buf[row + 2, q], inv if (wu > 0.0) & (disc >= 0.0) else 0.0)
        if reg[_KIND, j] == SEG:  # a capsule: the second end disc and the face too
            _capsule_inverse_times(buf, row, nq, j, reg)


@_kernel(_F2, _I8, _I8, _I8, _F2R, error_model="numpy", fastmath=_FAST)
def _capsule_inverse_times(buf, row, nq, j, reg):
    """The inverse collision times of :func:`_inverse_collision_times` raised to those of the
    second end disc and the near face of segment region ``j`` (apex 0)."""
    ux = reg[_UX, j]
    uy = reg[_UY, j]
    bx = reg[_BX, j]
    by = reg[_BY, j]
    rj = reg[_RAD, j]
    cc = bx * bx + by * by - rj * rj
    inv_cc = 1.0 / cc if cc > 0.0 else np.inf
    cc = max(cc, 0.0)
    nx = reg[_NX, j]
    ny = reg[_NY, j]
    hf = reg[_HF, j]
    inv_hf = 1.0 / hf if hf > 0.0 else 0.0
    gx = bx - ux
    gy = by - uy
    gg = gx * gx + gy * gy
    ag = ux * gx + uy * gy
    for q in range(nq):
        wx = buf[row, q]
        wy = buf[row + 1, q]
        wu = wx * bx + wy * by
        disc = wu * wu - (wx * wx + wy * wy) * cc
        inv = (wu + math.sqrt(max(disc, 0.0))) * inv_cc
        inv = inv if (wu > 0.0) & (disc >= 0.0) else 0.0
        wn = -(wx * nx + wy * ny)
        lam = hf * (wx * gx + wy * gy) - ag * wn  # (position along the face) * wn * |g|^2
        face = (wn > 0.0) & (lam >= 0.0) & (lam <= gg * wn)
        inv = max(inv, wn * inv_hf if face else 0.0)
        buf[row + 2, q] = max(buf[row + 2, q], inv)


@njit(cache=_CACHE, error_model="numpy", fastmath=_FAST, inline="always")
def _put_region(reg, k, ax, ay, s1x, s1y, s2x, s2y, ux, uy, rad, hor, kind):
    reg[_AX, k] = ax
    reg[_AY, k] = ay
    reg[_S1X, k] = s1x
    reg[_S1Y, k] = s1y
    reg[_S2X, k] = s2x
    reg[_S2Y, k] = s2y
    reg[_UX, k] = ux
    reg[_UY, k] = uy
    reg[_RAD, k] = rad
    reg[_HOR, k] = hor
    reg[_KIND, k] = kind
    reg[_BX, k] = ux
    reg[_BY, k] = uy
    reg[_NX, k] = 0.0
    reg[_NY, k] = 0.0
    reg[_HF, k] = 0.0


@_kernel(_F8, _F8, _F2R, _F8, _F8, _F8, _F8, _F2, _I8, error_model="numpy", fastmath=_FAST)
def _segment_regions(pix, piy, seg, r, r_s, reach, tau_o, reg, k):
    """The regions of the obstacle segments ``seg`` for a robot at ``(pix, piy)`` (combined
    radius ``r_s``, none beyond ``reach``) written from column ``k`` of ``reg``; returns the
    number of regions then (see :func:`build_regions`)."""
    for o in range(seg.shape[0]):
        ax = seg[o, 0] - pix
        ay = seg[o, 1] - piy
        bx = seg[o, 2] - pix
        by = seg[o, 3] - piy
        # out of reach of the bounding box: no region (and no division or root)
        if (
            min(ax, bx) > reach
            or max(ax, bx) < -reach
            or min(ay, by) > reach
            or max(ay, by) < -reach
        ):
            continue
        gx = bx - ax
        gy = by - ay
        gg = gx * gx + gy * gy
        lam = 0.0
        if gg > 0.0:
            lam = min(max(-(ax * gx + ay * gy) / gg, 0.0), 1.0)
        wx = ax + lam * gx  # nearest point of the segment
        wy = ay + lam * gy
        dist = math.sqrt(wx * wx + wy * wy)
        if dist > reach:
            continue
        if dist <= r_s:
            _put_region(
                reg, k, 0.0, 0.0, wy / dist, -wx / dist, -wy / dist, wx / dist, wx, wy, r,
                np.inf, DISC,
            )  # fmt: skip
            k += 1
            continue
        a1x, a1y, a2x, a2y, _ = cone_sides(ax, ay, r_s)
        b1x, b1y, b2x, b2y, _ = cone_sides(bx, by, r_s)
        # right leg: the more clockwise right tangent; left leg: the more counter-clockwise
        if _det(a1x, a1y, b1x, b1y) < 0.0:
            a1x = b1x
            a1y = b1y
        if _det(a2x, a2y, b2x, b2y) > 0.0:
            a2x = b2x
            a2y = b2y
        _put_region(reg, k, 0.0, 0.0, a1x, a1y, a2x, a2y, ax, ay, r_s, tau_o, SEG)
        reg[_BX, k] = bx
        reg[_BY, k] = by
        if gg > 0.0:
            ln = math.sqrt(gg)
            nx = gy / ln
            ny = -gx / ln
            if nx * ax + ny * ay > 0.0:
                nx = -nx
                ny = -ny
            hf = -(nx * ax + ny * ay) - r_s
            if hf > 0.0:  # the face is seen first (else only an end disc is)
                reg[_NX, k] = nx
                reg[_NY, k] = ny
                reg[_HF, k] = hf
        k += 1
    return k


@_kernel(
    _I8, _F2R, _F2R, _F2R, _I1R, _I8, _F2R, _F2R, _F1R, _B1, *(_F8,) * 7, _F2,
    error_model="numpy", fastmath=_FAST,
)  # fmt: skip
def build_regions(
    i, p, v, pref, nbr, nn, obs, seg, dom, has_dom, r, c, pad, vmax, dt, tau_r, tau_o, reg
):  # fmt: skip
    """Regions of robot ``i`` (neighbours ``nbr[:nn]``, obstacle circles, domain walls,
    obstacle segments ``seg`` ``(ms, 4)``) written into the columns of ``reg`` (rows ``_AX`` ...
    ``_HF``), padded with empty regions to a multiple of ``_PAD`` columns; returns their number
    ``k``. A segment farther than ``vmax * tau_o`` plus the combined radius cannot be reached
    within the horizon and gives no region. With a finite ``tau_o`` a neighbour at rest (speed
    at most ``_STILL * vmax``: it waits, it will not share the avoidance) is an obstacle: its
    VO with apex at its velocity, cut by ``tau_o``, instead of the reciprocal HRVO; else a goal
    lying in front of a waiting robot could not be reached. Likewise a domain wall then lets
    the robot into its clearance band as far as its preferred velocity ``pref[i]`` (clipped to
    ``vmax``) takes it in a step, never closer than ``r`` (the planner's goals may lie there)."""
    m = obs.shape[0]
    r_rr = 2.0 * r + 2.0 * c + pad
    still2 = (_STILL * vmax) ** 2
    k = 0
    pix = p[i, 0]
    piy = p[i, 1]
    vix = v[i, 0]
    viy = v[i, 1]
    # ---- robot-robot: HRVO cones, or a half-plane inside the clearance band
    for jj in range(nn):
        j = nbr[jj]
        ux = p[j, 0] - pix
        uy = p[j, 1] - piy
        dist = math.sqrt(ux * ux + uy * uy)
        made = False
        if dist > r_rr:
            a1x, a1y, a2x, a2y, sin2 = cone_sides(ux, uy, r_rr)
            if sin2 > _MIN_CONE_SIN:
                vjx = v[j, 0]
                vjy = v[j, 1]
                if tau_o < np.inf and vjx * vjx + vjy * vjy <= still2:
                    # a robot at rest is an obstacle: its VO, cut by the obstacle horizon
                    _put_region(reg, k, vjx, vjy, a1x, a1y, a2x, a2y, ux, uy, r_rr, tau_o, CONE)
                else:
                    ax, ay = hrvo_apex(vix, viy, vjx, vjy, ux, uy, a1x, a1y, a2x, a2y, sin2)
                    _put_region(reg, k, ax, ay, a1x, a1y, a2x, a2y, ux, uy, r_rr, tau_r, CONE)
                made = True
        if not made:
            _put_region(
                reg, k, 0.5 * (vix + v[j, 0]), 0.5 * (viy + v[j, 1]),
                uy / dist, -ux / dist, -uy / dist, ux / dist, ux, uy, 2.0 * r, np.inf, DISC,
            )  # fmt: skip
        k += 1
    # ---- static obstacles: VO with apex 0
    for o in range(m):
        ux = obs[o, 0] - pix
        uy = obs[o, 1] - piy
        big = r + obs[o, 2] + c + pad
        dist = math.sqrt(ux * ux + uy * uy)
        made = False
        if dist > big:
            a1x, a1y, a2x, a2y, sin2 = cone_sides(ux, uy, big)
            if sin2 > _MIN_CONE_SIN:
                _put_region(reg, k, 0.0, 0.0, a1x, a1y, a2x, a2y, ux, uy, big, tau_o, CONE)
                made = True
        if not made:
            _put_region(
                reg, k, 0.0, 0.0, uy / dist, -ux / dist, -uy / dist, ux / dist, ux, uy,
                r + obs[o, 2], np.inf, DISC,
            )  # fmt: skip
        k += 1
    # ---- domain walls: forbid v . n_out > max(gap, 0) / dt
    pdx = pref[i, 0]
    pdy = pref[i, 1]
    sp = math.sqrt(pdx * pdx + pdy * pdy)
    if sp > vmax:
        pdx *= vmax / sp
        pdy *= vmax / sp
    if has_dom:
        for wall in range(4):
            if wall == 0:
                nx, ny, gap = -1.0, 0.0, pix - dom[0]
            elif wall == 1:
                nx, ny, gap = 1.0, 0.0, dom[1] - pix
            elif wall == 2:
                nx, ny, gap = 0.0, -1.0, piy - dom[2]
            else:
                nx, ny, gap = 0.0, 1.0, dom[3] - piy
            gap = gap - r - c - pad
            b = max(gap, 0.0) / dt
            if tau_o < np.inf:
                want = min((pdx * nx + pdy * ny) * dt, gap + c)
                b = max(b, want / dt)
            _put_region(reg, k, b * nx, b * ny, ny, -nx, -ny, nx, nx, ny, gap, np.inf, WALL)
            k += 1
    # ---- obstacle segments: capsule VOs with apex 0, or a half-plane inside the band
    k = _segment_regions(pix, piy, seg, r, r + c + pad, vmax * tau_o + r + c + pad, tau_o, reg, k)
    # ---- padding: equal sides, so that no point is strictly inside
    for j in range(k, (k + _PAD - 1) // _PAD * _PAD):
        _put_region(reg, j, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, np.inf, DISC)
    return k


@_kernel(_F8, _F8, _I8, _F2R, _F8, _F8, _F2, _I2, error_model="numpy", fastmath=_FAST)
def _single_candidates(vdx, vdy, k, reg, vmax, vmax2, work, iwork):
    """Candidates of eq. 18-19 that involve one region, in the order they are tried: the
    projections of ``v_des`` on every side, on every truncated cone's cap, and the sides'
    intersections with the speed circle. Written to ``work[_CX]``, ``work[_CY]`` (the point),
    ``work[_CD]`` (its squared distance to ``v_des``), ``iwork[_CE]`` and ``iwork[_CF]`` (both
    the region it lies on, -1: none); returns their number."""
    m = 0
    # projections of v_des on each side
    for j in range(k):
        ax = reg[_AX, j]
        ay = reg[_AY, j]
        qx = vdx - ax
        qy = vdy - ay
        for side in range(2):
            if side == 0:
                sx = reg[_S1X, j]
                sy = reg[_S1Y, j]
                dot = qx * sx + qy * sy
                inner = _det(sx, sy, qx, qy) > 0.0
            else:
                sx = reg[_S2X, j]
                sy = reg[_S2Y, j]
                dot = qx * sx + qy * sy
                inner = _det(sx, sy, qx, qy) < 0.0
            px = ax + dot * sx
            py = ay + dot * sy
            work[_CX, m] = px
            work[_CY, m] = py
            work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
            iwork[_CE, m] = j
            iwork[_CF, m] = j
            m += (dot > 0.0) & inner & (px * px + py * py <= vmax2)
    # truncated cones: projection of v_des on the cap circle D(a + u / tau, R / tau)
    for j in range(k):
        hj = reg[_HOR, j]
        if hj == np.inf:
            continue
        qx = reg[_AX, j] + reg[_UX, j] / hj
        qy = reg[_AY, j] + reg[_UY, j] / hj
        lx0 = vdx - qx
        ly0 = vdy - qy
        ln = math.sqrt(lx0 * lx0 + ly0 * ly0)
        if ln == 0.0:
            continue
        rho = reg[_RAD, j] / hj
        px = qx + rho * lx0 / ln
        py = qy + rho * ly0 / ln
        work[_CX, m] = px
        work[_CY, m] = py
        work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
        iwork[_CE, m] = -1
        iwork[_CF, m] = -1
        m += px * px + py * py <= vmax2
    # sides against the speed circle
    for j in range(k):
        ax = reg[_AX, j]
        ay = reg[_AY, j]
        for side in range(2):
            if side == 0:
                sx = reg[_S1X, j]
                sy = reg[_S1Y, j]
            else:
                sx = reg[_S2X, j]
                sy = reg[_S2Y, j]
            dsc = vmax * vmax - _det(ax, ay, sx, sy) ** 2
            if dsc <= 0.0:
                continue
            root = math.sqrt(dsc)
            base = -(ax * sx + ay * sy)
            for sign in range(2):
                t = base + root if sign == 0 else base - root
                px = ax + t * sx
                py = ay + t * sy
                work[_CX, m] = px
                work[_CY, m] = py
                work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
                iwork[_CE, m] = j
                iwork[_CF, m] = j
                m += t >= 0.0
    # truncated segments: the cap's second end circle and its near face
    for j in range(k):
        hj = reg[_HOR, j]
        if reg[_KIND, j] != SEG or hj == np.inf:
            continue
        qx = reg[_BX, j] / hj
        qy = reg[_BY, j] / hj
        lx0 = vdx - qx
        ly0 = vdy - qy
        ln = math.sqrt(lx0 * lx0 + ly0 * ly0)
        if ln > 0.0:
            rho = reg[_RAD, j] / hj
            px = qx + rho * lx0 / ln
            py = qy + rho * ly0 / ln
            work[_CX, m] = px
            work[_CY, m] = py
            work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
            iwork[_CE, m] = -1
            iwork[_CF, m] = -1
            m += px * px + py * py <= vmax2
        fx, fy, ex, ey, fl = _face(reg, j)
        if fl > 0.0:
            t = min(max((vdx - fx) * ex + (vdy - fy) * ey, 0.0), fl)
            px = fx + t * ex
            py = fy + t * ey
            work[_CX, m] = px
            work[_CY, m] = py
            work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
            iwork[_CE, m] = -1
            iwork[_CF, m] = -1
            m += px * px + py * py <= vmax2
            dsc = vmax * vmax - _det(fx, fy, ex, ey) ** 2
            if dsc > 0.0:
                root = math.sqrt(dsc)
                base = -(fx * ex + fy * ey)
                for sign in range(2):
                    t = base + root if sign == 0 else base - root
                    px = fx + t * ex
                    py = fy + t * ey
                    work[_CX, m] = px
                    work[_CY, m] = py
                    work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
                    iwork[_CE, m] = -1
                    iwork[_CF, m] = -1
                    m += (t >= 0.0) & (t <= fl)
    return m


@njit(cache=_CACHE, error_model="numpy", fastmath=_FAST, inline="always")
def _face(reg, j):
    """The near face of truncated segment region ``j`` in velocity space: start point,
    unit direction and length ``(fx, fy, ex, ey, length)``; length 0 when there is none."""
    nx = reg[_NX, j]
    ny = reg[_NY, j]
    hj = reg[_HOR, j]
    if (nx == 0.0 and ny == 0.0) or hj == np.inf:
        return 0.0, 0.0, 1.0, 0.0, 0.0
    rad = reg[_RAD, j]
    gx = reg[_BX, j] - reg[_UX, j]
    gy = reg[_BY, j] - reg[_UY, j]
    ln = math.sqrt(gx * gx + gy * gy)
    return (
        (reg[_UX, j] + rad * nx) / hj,
        (reg[_UY, j] + rad * ny) / hj,
        gx / ln,
        gy / ln,
        ln / hj,
    )


@_kernel(_F8, _F8, _I8, _F2R, _F8, _F8, _F2, _I2, error_model="numpy", fastmath=_FAST)
def _kept_sides(vdx, vdy, k, reg, vmax2, best, work, iwork):
    """Sides that can hold an intersection nearer to ``v_des`` than ``best``, in their order,
    written to ``work[_LX]`` ... ``work[_LB]`` (direction, apex, lower bound of the squared
    distance) and ``iwork[_LC]`` (cone); returns their number.

    A side can only give a candidate better than the best so far if it enters the speed disc
    and its nearest point to ``v_des`` is nearer than the best (every intersection lies on
    it); the bounds have a margin for rounding. A truncated segment's near face is a third
    side (a ray from the face's start, :func:`_face`)."""
    na = 0
    for j in range(k):
        nsides = 2
        if reg[_KIND, j] == SEG and reg[_HOR, j] < np.inf and reg[_HF, j] > 0.0:
            nsides = 3
        for side in range(nsides):
            ax = reg[_AX, j]
            ay = reg[_AY, j]
            if side == 0:
                sx = reg[_S1X, j]
                sy = reg[_S1Y, j]
            elif side == 1:
                sx = reg[_S2X, j]
                sy = reg[_S2Y, j]
            else:
                ax, ay, sx, sy, _ = _face(reg, j)
            slack = _BOUND_TOL * (ax * ax + ay * ay + vmax2)
            qx = vdx - ax
            qy = vdy - ay
            t = max(-(ax * sx + ay * sy), 0.0)
            # (kept when the ray meets the speed disc; written always, counted if kept)
            meets = not (ax + t * sx) ** 2 + (ay + t * sy) ** 2 > vmax2 + slack
            t = max(qx * sx + qy * sy, 0.0)
            lb = (qx - t * sx) ** 2 + (qy - t * sy) ** 2
            lbm = lb - slack - _BOUND_TOL * lb
            work[_LX, na] = sx
            work[_LY, na] = sy
            work[_LAX, na] = ax
            work[_LAY, na] = ay
            work[_LB, na] = lbm
            iwork[_LC, na] = j
            na += meets & (not lbm > best)
    # empty sides after the last (parallel to everything: no intersection), so that rows of
    # intersections can run in whole vector lanes
    for q in range(na, na + _LANES):
        work[_LX, q] = 1.0
        work[_LY, q] = 0.0
        work[_LAX, q] = 0.0
        work[_LAY, q] = 0.0
        work[_LB, q] = np.inf
        iwork[_LC, q] = -1
    return na


@_kernel(_I8, _I8, _F8, _F8, _F8, _F8, _F2, _I2, error_model="numpy", fastmath=_FAST)
def _pair_candidates(ia, na, vdx, vdy, vmax2, best, work, iwork):
    """Intersections of kept sides ``ia, ia + 1, ...`` with the later kept sides of other
    cones that lie in the speed disc and nearer to ``v_des`` than ``best``, in their order,
    written as in :func:`_single_candidates` (``iwork[_CE]``, ``iwork[_CF]``: the two cones).
    Stops before a row that might not fit; returns ``(number written, next ia)``."""
    cap = work.shape[1]
    m = np.uint64(0)  # (unsigned: the stores below need no wraparound)
    while ia < na - 1 and m + np.uint64(na) <= np.uint64(cap):
        if work[_LB, ia] <= best:
            ca = iwork[_LC, ia]
            ax = work[_LAX, ia]
            ay = work[_LAY, ia]
            ex = work[_LX, ia]
            ey = work[_LY, ia]
            lo2 = ia + 1
            if iwork[_LC, lo2] == ca:
                lo2 += 1
            # the row's intersections, in whole vector lanes (the sides after the last are
            # empty): no scalar remainder loop (vectorised: unsigned indices need no wraparound)
            hi = lo2 + (na - lo2 + _LANES - 1) // _LANES * _LANES
            for ib in range(np.uint64(lo2), np.uint64(hi)):
                fx = work[_LX, ib]
                fy = work[_LY, ib]
                d = ex * fy - ey * fx
                dax = work[_LAX, ib] - ax
                day = work[_LAY, ib] - ay
                sn = dax * fy - day * fx
                tn = dax * ey - day * ex
                ok = (d != 0.0) & (sn * d >= 0.0) & (tn * d >= 0.0)
                sv = sn / d if d != 0.0 else 0.0
                px = ax + sv * ex
                py = ay + sv * ey
                ok = ok & (px * px + py * py <= vmax2)
                work[_PX, ib] = px
                work[_PY, ib] = py
                work[_PD, ib] = (px - vdx) ** 2 + (py - vdy) ** 2 if ok else np.inf
            # the ones nearer than the best, in their order
            for ib in range(np.uint64(lo2), np.uint64(na)):
                dd = work[_PD, ib]
                work[_CX, m] = work[_PX, ib]
                work[_CY, m] = work[_PY, ib]
                work[_CD, m] = dd
                iwork[_CE, m] = ca
                iwork[_CF, m] = iwork[_LC, ib]
                m += np.uint64(dd < best)
        ia += 1
    return np.int64(m), ia


@_kernel(_F8, _F8, _I8, _I8, _I8, _I8, _F2R, error_model="numpy", fastmath=_STRICT)
def _capsule_hits(cx, cy, e1, e2, lo, hi, reg):
    """Number of the regions ``lo .. hi - 1`` but ``e1``, ``e2`` holding the velocity
    ``(cx, cy)`` strictly inside, where some regions are segments (branch-free loop): a
    truncated region counts the first collision with its capsule (both end discs and the face)
    within its horizon (a circle's capsule is its disc)."""
    hit = 0
    # from a whole vector lane on (the regions before lo masked): no scalar remainder loop
    for j in range(lo // _LANES * _LANES, hi):
        px = cx - reg[_AX, j]
        py = cy - reg[_AY, j]
        inside = (_det(reg[_S2X, j], reg[_S2Y, j], px, py) < 0.0) & (
            _det(reg[_S1X, j], reg[_S1Y, j], px, py) > 0.0
        )
        inside = inside & (j >= lo)
        hj = reg[_HOR, j]
        lim = hj * (1.0 - _HORIZON_TOL)
        r2 = reg[_RAD, j] * reg[_RAD, j]
        ww = px * px + py * py
        ux = reg[_UX, j]
        uy = reg[_UY, j]
        wu = px * ux + py * uy
        cc = ux * ux + uy * uy - r2
        disc = wu * wu - ww * cc
        early = (wu > 0.0) & (cc > 0.0) & (disc >= 0.0)
        early = early & (not _at_or_beyond(cc, lim, wu, disc))
        vx = reg[_BX, j]
        vy = reg[_BY, j]
        wu = px * vx + py * vy
        cc = vx * vx + vy * vy - r2
        disc = wu * wu - ww * cc
        early_b = (wu > 0.0) & (cc > 0.0) & (disc >= 0.0)
        early = early | (early_b & (not _at_or_beyond(cc, lim, wu, disc)))
        # the face: reached after hf / wn, at a point between the ends
        hf = reg[_HF, j]
        wn = -(px * reg[_NX, j] + py * reg[_NY, j])
        gx = vx - ux
        gy = vy - uy
        lam = hf * (px * gx + py * gy) - (ux * gx + uy * gy) * wn
        early_f = (wn > 0.0) & (hf < lim * wn) & (lam >= 0.0) & (lam <= (gx * gx + gy * gy) * wn)
        counted = inside & ((hj == np.inf) | early | early_f)
        hit += 1 if counted & (j != e1) & (j != e2) else 0
    return hit


@_kernel(
    _F8, _F8, _F8, _F8, _F8, _I8, _I8, _F2R, _F8, _F8, _F2, _I2,
    error_model="numpy", fastmath=_STRICT,
)  # fmt: skip
def _cap_candidates(qx, qy, rho, vdx, vdy, j, k, reg, vmax, vmax2, work, iwork):
    """Points where the cap circle ``D(q, rho)`` of truncated region ``j`` meets a side (or a
    face) of any of the ``k`` regions, a cap circle of a later region or the speed circle,
    inside the speed disc; written as in :func:`_single_candidates` (``iwork[_CE]``: the side's
    region, else -1; ``iwork[_CF]`` -1: the caps are tested with the horizon's tolerance);
    returns their number (at most ``10 k + 2``)."""
    m = 0
    r2 = rho * rho
    hi = np.inf
    for i in range(k):
        nsides = 2
        if reg[_KIND, i] == SEG and reg[_HOR, i] < np.inf and reg[_HF, i] > 0.0:
            nsides = 3
        for side in range(nsides):
            ax = reg[_AX, i]
            ay = reg[_AY, i]
            tmax = np.inf
            if side == 0:
                sx = reg[_S1X, i]
                sy = reg[_S1Y, i]
            elif side == 1:
                sx = reg[_S2X, i]
                sy = reg[_S2Y, i]
            else:
                ax, ay, sx, sy, tmax = _face(reg, i)
            # |a + t s - q|^2 = rho^2 with |s| = 1
            dx = ax - qx
            dy = ay - qy
            b = sx * dx + sy * dy
            disc = b * b - (dx * dx + dy * dy - r2)
            if disc >= 0.0:
                root = math.sqrt(disc)
                for sign in range(2):
                    t = -b + root if sign == 0 else -b - root
                    px = ax + t * sx
                    py = ay + t * sy
                    work[_CX, m] = px
                    work[_CY, m] = py
                    work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
                    iwork[_CE, m] = i
                    iwork[_CF, m] = -1
                    m += (t >= 0.0) & (t <= tmax) & (px * px + py * py <= vmax2)
    # the caps of later regions, then the speed circle (centre 0, radius vmax)
    for i in range(j + 1, k + 1):
        ncirc = 1
        if i < k:
            kind = reg[_KIND, i]
            hi = reg[_HOR, i]
            ncirc = 0
            if hi < np.inf and (kind == CONE or kind == SEG):
                ncirc = 2 if kind == SEG else 1
        for which in range(ncirc):
            if i == k:
                ox = 0.0
                oy = 0.0
                orad = vmax
            elif which == 0:
                ox = reg[_AX, i] + reg[_UX, i] / hi
                oy = reg[_AY, i] + reg[_UY, i] / hi
                orad = reg[_RAD, i] / hi
            else:
                ox = reg[_BX, i] / hi
                oy = reg[_BY, i] / hi
                orad = reg[_RAD, i] / hi
            dx = ox - qx
            dy = oy - qy
            d2 = dx * dx + dy * dy
            if d2 > 0.0:
                # along the centre line at a, across it at +-h
                a = 0.5 * (d2 + r2 - orad * orad) / d2
                h2 = r2 / d2 - a * a
                if h2 >= 0.0:
                    h = math.sqrt(h2)
                    for sign in range(2):
                        hs = h if sign == 0 else -h
                        px = qx + a * dx - hs * dy
                        py = qy + a * dy + hs * dx
                        work[_CX, m] = px
                        work[_CY, m] = py
                        work[_CD, m] = (px - vdx) ** 2 + (py - vdy) ** 2
                        iwork[_CE, m] = -1
                        iwork[_CF, m] = -1
                        m += px * px + py * py <= vmax2
    return m


@_kernel(_F8, _F8, _I8, _F2, _F8, _F8, _F2, _F2, _I2, error_model="numpy", fastmath=_FAST)
def choose_velocity(pref_x, pref_y, k, reg, vmax, w, samp, work, iwork):
    """HRVO choice (eq. 18-19) with the penalty fallback (eq. 20-21) among the ``k`` regions
    ``reg`` (as written by :func:`build_regions`). Returns ``(vx, vy, fell_back)``.

    ``samp`` ``(3, ns + 1)`` holds ``v_max`` times the fallback samples from column 1 on (rows
    x, y) and scratch; ``work`` (float) and ``iwork`` (integer) are scratch buffers from
    :func:`region_buffers`.

    The chosen velocity is the nearest free candidate to ``v_des`` (of equally near ones,
    the first generated). Candidates are generated in batches, in a fixed order; each one
    nearer than the best so far is tested against all regions at once, without branches
    (the loop vectorises).
    """
    ns = samp.shape[1] - 1
    vmax2 = vmax * vmax * (1.0 + _SPEED_TOL)
    kp = (k + _PAD - 1) // _PAD * _PAD
    trunc = False
    s0 = kp  # the first segment region (they come last), kp: none
    for j in range(k):
        if reg[_HOR, j] < np.inf:
            trunc = True
        if reg[_KIND, j] == SEG and s0 == kp:
            s0 = j
    # the truncated cones before the segments, copied together (their test is the costly one)
    nt = 0
    for j in range(s0):
        if reg[_HOR, j] < np.inf:
            for row in range(_HOR + 1):
                reg[_TRUNC + row, nt] = reg[row, j]
            reg[_TJ, nt] = j
            nt += 1
    ntp = (nt + _LANES - 1) // _LANES * _LANES
    for j in range(nt, ntp):
        _put_empty(reg, _TRUNC, j)
        reg[_TUX, j] = 0.0
        reg[_TUY, j] = 0.0
        reg[_TRAD, j] = 0.0
        reg[_THOR, j] = np.inf
        reg[_TJ, j] = -1.0
    pb = 0  # the first row of the plain regions' apex and sides
    if trunc:
        pb = _PLAIN
        for j in range(kp):
            if j < s0 and reg[_HOR, j] == np.inf:
                for row in range(_S2Y + 1):
                    reg[_PLAIN + row, j] = reg[row, j]
            else:
                _put_empty(reg, _PLAIN, j)
    vdx = pref_x
    vdy = pref_y
    fell = False
    # ---- candidates (eq. 18-19), nearest valid one to v_des
    sp2 = vdx * vdx + vdy * vdy
    if sp2 > vmax * vmax:
        f = vmax / math.sqrt(sp2)
        vdx *= f
        vdy *= f
    best = np.inf
    bx = 0.0
    by = 0.0
    # stages: 0 = v_des itself, 1 = single-region candidates, 2 = pair intersections of sides
    # (batches), 3 = the truncated regions' cap circles against everything (one circle per
    # batch: circle jc % 2 of region jc // 2); no break or continue in this loop: numba then
    # drops the reference counting of the buffers, which costs as much as a validity test
    stage = 0
    ia = 0
    na = 0
    jc = 0
    going = True
    while going:
        m = 0
        if stage == 0:
            work[_CX, 0] = vdx
            work[_CY, 0] = vdy
            work[_CD, 0] = 0.0
            iwork[_CE, 0] = -1
            iwork[_CF, 0] = -1
            m = 1
            stage = 1
        elif stage == 1:
            m = _single_candidates(vdx, vdy, k, reg, vmax, vmax2, work, iwork)
            stage = 2
            ia = -1
        elif stage == 2:
            if ia < 0:
                na = _kept_sides(vdx, vdy, k, reg, vmax2, best, work, iwork)
                ia = 0
            if ia < na - 1:
                m, ia = _pair_candidates(ia, na, vdx, vdy, vmax2, best, work, iwork)
            else:
                stage = 3 if trunc else 4
        elif stage == 3:
            j = jc // 2
            if j < k:
                hj = reg[_HOR, j]
                kind = reg[_KIND, j]
                use = (hj < np.inf) & ((kind == CONE) | (kind == SEG))
                use = use & ((jc % 2 == 0) | (kind == SEG))
                if use:
                    if jc % 2 == 0:
                        qx = reg[_AX, j] + reg[_UX, j] / hj
                        qy = reg[_AY, j] + reg[_UY, j] / hj
                    else:
                        qx = reg[_BX, j] / hj
                        qy = reg[_BY, j] / hj
                    rho = reg[_RAD, j] / hj
                    gap = math.sqrt((vdx - qx) ** 2 + (vdy - qy) ** 2) - rho
                    if gap * gap * (1.0 - _BOUND_TOL) <= best:
                        m = _cap_candidates(
                            qx, qy, rho, vdx, vdy, j, k, reg, vmax, vmax2, work, iwork
                        )  # fmt: skip
                jc += 1
            else:
                stage = 4
        else:
            going = False
        for q in range(m):
            if work[_CD, q] < best:
                cx = work[_CX, q]
                cy = work[_CY, q]
                e1 = iwork[_CE, q]
                e2 = iwork[_CF, q]
                # number of regions but e1, e2 holding (cx, cy) strictly inside: the plain
                # ones first, the first _LANES (the nearest neighbours, which block about 80%
                # of the points tested on the Blocks benchmark) before the others, then the
                # truncated cones, which only count the collisions within their horizon, then
                # the segments
                hit = 0
                for j in range(min(kp, _LANES)):
                    px = cx - reg[pb + _AX, j]
                    py = cy - reg[pb + _AY, j]
                    inside = (_det(reg[pb + _S2X, j], reg[pb + _S2Y, j], px, py) < 0.0) & (
                        _det(reg[pb + _S1X, j], reg[pb + _S1Y, j], px, py) > 0.0
                    )
                    hit += 1 if inside & (j != e1) & (j != e2) else 0
                if hit == 0:
                    for j in range(_LANES, kp):
                        px = cx - reg[pb + _AX, j]
                        py = cy - reg[pb + _AY, j]
                        inside = (_det(reg[pb + _S2X, j], reg[pb + _S2Y, j], px, py) < 0.0) & (
                            _det(reg[pb + _S1X, j], reg[pb + _S1Y, j], px, py) > 0.0
                        )
                        hit += 1 if inside & (j != e1) & (j != e2) else 0
                if hit == 0 and nt > 0:
                    f1 = float(e1)
                    f2 = float(e2)
                    for j in range(ntp):
                        px = cx - reg[_TAX, j]
                        py = cy - reg[_TAY, j]
                        inside = (_det(reg[_TS2X, j], reg[_TS2Y, j], px, py) < 0.0) & (
                            _det(reg[_TS1X, j], reg[_TS1Y, j], px, py) > 0.0
                        )
                        ux = reg[_TUX, j]
                        uy = reg[_TUY, j]
                        hj = reg[_THOR, j]
                        wu = px * ux + py * uy
                        cc = ux * ux + uy * uy - reg[_TRAD, j] * reg[_TRAD, j]
                        disc = wu * wu - (px * px + py * py) * cc
                        late = (
                            (hj < np.inf)
                            & (wu > 0.0)
                            & (cc > 0.0)
                            & (disc >= 0.0)
                            & _at_or_beyond(cc, hj * (1.0 - _HORIZON_TOL), wu, disc)
                        )
                        tj = reg[_TJ, j]
                        hit += 1 if inside & (not late) & (tj != f1) & (tj != f2) else 0
                if hit == 0 and trunc and s0 < kp:
                    hit = _capsule_hits(cx, cy, e1, e2, s0, kp, reg)
                if hit == 0:
                    best = work[_CD, q]
                    bx = cx
                    by = cy
        if best == 0.0:
            going = False
    if best == np.inf:
        # ---- fallback (eq. 20-21): least penalty over v_des and sampled admissible
        # velocities; standstill (bx, by = 0) if every one collides at once
        fell = True
        samp[0, 0] = vdx
        samp[1, 0] = vdy
        # v_des and the standstill first: their least penalty bounds the rest, and a sample
        # whose distance to v_des alone exceeds it cannot win (the collision term is >= 0);
        # the others are gathered in their order, so ties go to the same sample
        n1 = min(2, ns + 1)
        _inverse_collision_times(samp, 0, n1, k, reg)
        bestp = np.inf
        for q in range(n1):
            if samp[2, q] != np.inf:
                pen = w * samp[2, q] + math.sqrt((samp[0, q] - vdx) ** 2 + (samp[1, q] - vdy) ** 2)
                if pen < bestp:
                    bestp = pen
                    bx = samp[0, q]
                    by = samp[1, q]
        cut = bestp * (1.0 + _BOUND_TOL)
        m = 0
        for q in range(n1, ns + 1):
            sx = samp[0, q]
            sy = samp[1, q]
            dist = math.sqrt((sx - vdx) ** 2 + (sy - vdy) ** 2)
            work[0, m] = sx
            work[1, m] = sy
            work[6, m] = dist
            m += not dist > cut
        # (rows 0, 1: the samples, 2: their inverse collision time, 6: their distance to
        # v_des; rows 3 to 5 of column 0: one sample with every region)
        # the nearest regions first (the neighbours come nearest first); a sample whose
        # penalty with them alone exceeds a penalty reached already cannot win (the
        # penalty only grows with more regions, rounding included)
        kf = min(k, _FALLBACK_FIRST)
        _inverse_collision_times(work, 0, m, kf, reg)
        if kf < k and m > 0:
            qs = -1
            low = np.inf
            for q in range(m):
                pen = w * work[2, q] + work[6, q]
                if pen < low:
                    low = pen
                    qs = q
            bound = bestp
            if qs >= 0:
                work[3, 0] = work[0, qs]
                work[4, 0] = work[1, qs]
                _inverse_collision_times(work, 3, 1, k, reg)
                if work[5, 0] != np.inf:
                    bound = min(bound, w * work[5, 0] + work[6, qs])
            mm = 0
            for q in range(m):
                pen = w * work[2, q] + work[6, q]
                work[0, mm] = work[0, q]
                work[1, mm] = work[1, q]
                work[2, mm] = work[2, q]
                work[6, mm] = work[6, q]
                mm += not pen > bound
            m = mm
            _inverse_times_over(work, 0, m, kf, k, reg)
        for q in range(m):
            if work[2, q] != np.inf:
                pen = w * work[2, q] + work[6, q]
                if pen < bestp:
                    bestp = pen
                    bx = work[0, q]
                    by = work[1, q]
    return bx, by, fell


@_kernel(_I8, _F2R, _F8, _B1, error_model="numpy", fastmath=_FAST, allocates=True)
def region_buffers(cap, samples, vmax, segments):
    """Buffers of :func:`build_regions` and :func:`choose_velocity` for up to ``cap`` regions
    (``segments``: some may be segments or truncated): ``(reg, samp, work, iwork)``."""
    capp = (cap + _PAD - 1) // _PAD * _PAD
    reg = np.empty((_NREG_ALL, capp))
    ns = samples.shape[0]
    samp = np.empty((3, ns + 1))
    for q in range(ns):  # (loops, not slice assignments: those compile a shape check)
        samp[0, q + 1] = vmax * samples[q, 0]
        samp[1, q + 1] = vmax * samples[q, 1]
    # candidates: every pair of sides when that is small, else batches of at least 7 cap
    # (11 per segment region among the single ones, 10 cap + 2 per cap circle)
    width = max(7 * capp, min(capp * (2 * capp - 1), 4096), ns + 1)
    if segments:
        width = max(width, 11 * capp + 2)
    work = np.empty((_NWORK, width))
    iwork = np.empty((_NIWORK, width), np.int64)
    return reg, samp, work, iwork


@_kernel(
    _F2R, _F2R, _F2R, _I1R, _I1R, _F2R, _F2R, _F1R, _B1, *(_F8,) * 6, _F2R, _F8, _F8,
    error_model="numpy", fastmath=_FAST, allocates=True,
)  # fmt: skip
def hrvo_select(
    p, v, pref, indptr, indices, obs, seg, dom, has_dom, r, c, pad, vmax, dt, w, samples, tau_r,
    tau_o,
):  # fmt: skip
    """New velocities ``(n, 2)`` by HRVO (eq. 18-19), with the penalty fallback (eq. 20-21),
    for neighbour lists in CSR form ``(indptr, indices)``; obstacle circles ``obs`` ``(m, 3)``
    and segments ``seg`` ``(ms, 4)``.

    ``pad`` is added to every combined radius (and wall gap): it must exceed the safety
    projection's margin, so that HRVO's grazing velocities are accepted by it.

    Also returns a boolean ``(n,)`` telling which robots used the fallback.
    """
    n = p.shape[0]
    m = obs.shape[0]
    maxdeg = 0
    for i in range(n):
        deg = indptr[i + 1] - indptr[i]
        if deg > maxdeg:
            maxdeg = deg
    cap = maxdeg + m + 4 + seg.shape[0]
    reg, samp, work, iwork = region_buffers(cap, samples, vmax, seg.shape[0] > 0)
    out = np.empty((n, 2))
    fell_back = np.zeros(n, np.bool_)
    for i in range(n):
        nbr = indices[indptr[i] : indptr[i + 1]]
        k = build_regions(
            i, p, v, pref, nbr, nbr.shape[0], obs, seg, dom, has_dom, r, c, pad, vmax, dt,
            tau_r, tau_o, reg,
        )  # fmt: skip
        bx, by, fell = choose_velocity(pref[i, 0], pref[i, 1], k, reg, vmax, w, samp, work, iwork)
        out[i, 0] = bx
        out[i, 1] = by
        fell_back[i] = fell
    return out, fell_back


@_kernel(_I2R, allocates=True)
def csr_from_knn(idx):
    """CSR ``(indptr (n+1,), indices)`` from a k-nearest query ``idx`` ``(n, k)`` of the
    points themselves (missing neighbours are ``n``; each point's own index is dropped)."""
    n, kk = idx.shape
    indptr = np.zeros(n + 1, np.int64)
    indices = np.empty(n * kk, np.int64)
    c = 0
    for i in range(n):
        for q in range(kk):
            j = idx[i, q]
            if j < n and j != i:
                indices[c] = j
                c += 1
        indptr[i + 1] = c
    return indptr, indices[:c]


@_kernel(_F8, _F8, _F8, _F8, _F8, error_model="numpy")
def _pair_contact(qx, qy, ex, ey, c0):
    """Largest ``s`` in [0, 1] with ``|q + s' e|^2 - thr^2 >= 0`` for all ``s' <= s``.

    ``c0 = |q|^2 - thr^2 >= 0``. Returns 1.0 when the whole segment is clear.
    """
    b = qx * ex + qy * ey
    if b >= 0.0:
        return 1.0
    a = ex * ex + ey * ey
    if a == 0.0:
        return 1.0
    disc = b * b - a * c0
    if disc <= 0.0:
        return 1.0
    s = c0 / (-b + math.sqrt(disc))
    if s >= 1.0 - _STEP_TOL:
        return 1.0
    return max(s, 0.0)


@_kernel(_F2R, _F2R, _F1, _I1R, _I1R, _F8, _I8, error_model="numpy", allocates=True)
def scale_pairs(p, d, alpha, pi, pj, thr, max_sweeps):
    """Shrink the step fractions ``alpha`` (in place) until no listed pair comes closer than
    ``thr`` (or its current distance, when that is smaller) along the straight step.

    ``p`` positions ``(n, 2)``, ``d`` full-step displacements ``(n, 2)``. Sweeps scale both robots
    of a violating pair to its contact fraction; if ``max_sweeps`` do not settle, robots of
    still-violating pairs are stopped, which terminates because stopping both robots of a pair
    restores its safe current state. Returns the number of sweeps used.
    """
    npairs = pi.shape[0]
    c0 = np.empty(npairs)
    thr2 = thr * thr
    for k in range(npairs):
        qx = p[pi[k], 0] - p[pj[k], 0]
        qy = p[pi[k], 1] - p[pj[k], 1]
        qq = qx * qx + qy * qy
        c0[k] = max(qq - thr2, _CONTACT_SLACK * qq)
    sweeps = 0
    changed = True
    while changed and sweeps < max_sweeps:
        changed = False
        sweeps += 1
        for k in range(npairs):
            i = pi[k]
            j = pj[k]
            ex = alpha[i] * d[i, 0] - alpha[j] * d[j, 0]
            ey = alpha[i] * d[i, 1] - alpha[j] * d[j, 1]
            s = _pair_contact(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], ex, ey, c0[k])
            if s < 1.0:
                alpha[i] *= s
                alpha[j] *= s
                changed = True
    while changed:
        changed = False
        sweeps += 1
        for k in range(npairs):
            i = pi[k]
            j = pj[k]
            ex = alpha[i] * d[i, 0] - alpha[j] * d[j, 0]
            ey = alpha[i] * d[i, 1] - alpha[j] * d[j, 1]
            s = _pair_contact(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], ex, ey, c0[k])
            if s < 1.0:
                alpha[i] = 0.0
                alpha[j] = 0.0
                changed = True
    return sweeps


# =========================================================================== neighbour grid
# Uniform-grid (cell list) neighbour search in numba: the navigator's fast path.
#
# The grid is rebuilt from the positions every step (a counting sort of the robots by cell,
# ``O(n + cells)``); a query visits cells in rings of growing Chebyshev distance around the
# robot's cell and stops as soon as no unvisited cell can hold a closer point. The number of
# cells is kept proportional to ``n`` whatever the spread of the points, so the whole step costs
# ``O(n)`` for bounded neighbour counts and the search stays exact.
#
# Semantics match the ``scipy.spatial.cKDTree`` reference used by
# :meth:`HRVONavigator.step_reference`:
#
# - :func:`knn_of` with ``kmax >= 0``: the ``kmax`` nearest other robots at distance
#   ``< dist`` (``cKDTree.query`` with ``distance_upper_bound``), ordered by distance, then index;
# - :func:`knn_of` with ``kmax < 0``: every other robot at distance ``<= dist``
#   (``cKDTree.query_pairs``), ordered by index;
# - :func:`pairs_within`: the pairs ``i < j`` at distance ``<= reach``, in lexicographic order.

# Upper bound on the number of grid cells per robot (memory and the cost of clearing counts).
CELLS_PER_ROBOT = 4.0


@_kernel(_F2R, _F8, allocates=True)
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


# Candidate lists longer than this are ranked by partial selection instead of all-pairs ranks.
_RANK_MAX = 64
# Index lists longer than this are sorted by heapsort instead of insertion sort.
_INSERTION_MAX = 24


@_kernel(_F2R, _I1R, allocates=True)
def sorted_points(p, order):
    """Coordinates of the points in cell order, ``(2, n)``: the robots of a cell (and of a
    row of cells) are contiguous in it."""
    n = order.shape[0]
    sxy = np.empty((2, n))
    for q in range(n):
        sxy[0, q] = p[order[q], 0]
        sxy[1, q] = p[order[q], 1]
    return sxy


# (inlined into its callers: seven arrays per call would be reference-counted otherwise)
@_kernel(
    _I8, _F2R, _F8, _F8, _F8, _I8, _I8, _I1R, _I1R, _F2R, _F8, _I8, _I1, _F1, _I1, inline="always"
)
def knn_of(i, p, x0, y0, cs, nx, ny, start, order, sxy, dist, kmax, out_j, buf_d2, buf_j):
    """Neighbours of robot ``i`` (see the module docstring) written to ``out_j``; returns
    their number. ``sxy`` are the points in cell order (:func:`sorted_points`); ``buf_d2``,
    ``buf_j`` are scratch of length ``n``. ``dist`` may be ``inf``.

    The candidates of each ring of cells are appended (a row of cells at a time) and counted;
    the nearest are picked once the search stops. (One exit and no break: numba then drops
    the reference counting of the arrays.)
    """
    px = p[i, 0]
    py = p[i, 1]
    hx = min(int((px - x0) / cs), nx - 1)
    hy = min(int((py - y0) / cs), ny - 1)
    d2max = dist * dist
    limited = kmax >= 0
    m = 0
    lim = np.inf
    rho = 0
    searching = not (limited and kmax == 0)
    while searching:
        # ring rho: its top and bottom rows whole, the rows between by their two end cells
        xlo = max(hx - rho, 0)
        xhi = min(hx + rho, nx - 1)
        for gy in range(max(hy - rho, 0), min(hy + rho, ny - 1) + 1):
            row = nx * gy
            # the row's cells of the ring: one run (top and bottom rows) or its two ends
            whole = gy == hy - rho or gy == hy + rho
            for part in range(1 if whole else 2):
                q0 = 0
                q1 = 0
                if whole:
                    q0 = start[row + xlo]
                    q1 = start[row + xhi + 1]
                elif part == 0:
                    if hx - rho >= 0:
                        q0 = start[row + hx - rho]
                        q1 = start[row + hx - rho + 1]
                elif hx + rho <= nx - 1:
                    q0 = start[row + hx + rho]
                    q1 = start[row + hx + rho + 1]
                # append the robots but i within d2max (branch-free; closed: d2max included)
                for q in range(np.uint64(q0), np.uint64(q1)):
                    dx = sxy[0, q] - px
                    dy = sxy[1, q] - py
                    d2 = dx * dx + dy * dy
                    j = order[q]
                    buf_d2[m] = d2
                    buf_j[m] = j
                    m += ((d2 < d2max) | ((not limited) & (d2 == d2max))) & (j != i)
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
            searching = False
        elif limited and m >= kmax:
            # done when kmax candidates lie within the bound: the nearest are among them
            b2 = bound * bound
            inside = 0
            for t in range(m):
                inside += buf_d2[t] <= b2
            if inside >= kmax:
                lim = b2
                searching = False
        rho += 1
    count = m
    if not limited:
        for t in range(m):
            out_j[t] = buf_j[t]
        _sort_ints(out_j, m)
    else:
        if lim < np.inf:  # keep the candidates within the bound
            mm = 0
            for t in range(m):
                d2 = buf_d2[t]
                buf_d2[mm] = d2
                buf_j[mm] = buf_j[t]
                mm += d2 <= lim
            m = mm
        # the kmax first by (distance, index)
        count = min(m, kmax)
        if m <= _RANK_MAX:
            # rank of each candidate (the keys are distinct: so are the indices)
            for q in range(m):
                dq = buf_d2[q]
                jq = buf_j[q]
                rank = 0
                for t in range(m):
                    rank += (buf_d2[t] < dq) | ((buf_d2[t] == dq) & (buf_j[t] < jq))
                if rank < count:
                    out_j[rank] = jq
        else:
            # partial selection sort
            for rank in range(count):
                bq = rank
                bd = buf_d2[rank]
                bj = buf_j[rank]
                for t in range(rank + 1, m):
                    if buf_d2[t] < bd or (buf_d2[t] == bd and buf_j[t] < bj):
                        bq = t
                        bd = buf_d2[t]
                        bj = buf_j[t]
                buf_d2[bq] = buf_d2[rank]
                buf_j[bq] = buf_j[rank]
                buf_d2[rank] = bd
                buf_j[rank] = bj
                out_j[rank] = bj
    return count


@_kernel(_I1, _I8)
def _sort_ints(a, m):
    """Sort ``a[:m]`` in place: insertion sort for short lists, else heapsort (numba's own
    sort compiles a quicksort several times larger than this)."""
    if m <= _INSERTION_MAX:
        for t in range(1, m):
            x = a[t]
            b = t
            while b > 0 and a[b - 1] > x:
                a[b] = a[b - 1]
                b -= 1
            a[b] = x
        return
    for top in range(m // 2 - 1, -1, -1):
        _sift_down(a, top, m)
    for end in range(m - 1, 0, -1):
        x = a[0]
        a[0] = a[end]
        a[end] = x
        _sift_down(a, 0, end)


@_kernel(_I1, _I8, _I8)
def _sift_down(a, root, end):
    """Restore the max-heap order of ``a[:end]`` below ``root``."""
    x = a[root]
    child = 2 * root + 1
    while child < end:
        if child + 1 < end and a[child + 1] > a[child]:
            child += 1
        if a[child] <= x:
            end = child  # stop (single exit: no break)
        else:
            a[root] = a[child]
            root = child
            child = 2 * root + 1
    a[root] = x


@_kernel(_F2R, _F8, _I8, _F8, allocates=True)
def grid_neighbors(p, dist, kmax, cell):
    """CSR ``(indptr (n+1,), indices)`` of every robot's neighbours via :func:`knn_of`."""
    n = p.shape[0]
    x0, y0, cs, nx, ny, start, order = build_grid(p, cell)
    sxy = sorted_points(p, order)
    width = n if kmax < 0 else min(kmax, n)
    out_j = np.empty(max(n, 1), np.int64)
    buf_d2 = np.empty(max(n, 1))
    buf_j = np.empty(max(n, 1), np.int64)
    indptr = np.zeros(n + 1, np.int64)
    indices = np.empty(n * width, np.int64)
    for i in range(n):
        cnt = knn_of(i, p, x0, y0, cs, nx, ny, start, order, sxy, dist, kmax, out_j, buf_d2, buf_j)
        for t in range(cnt):
            indices[indptr[i] + t] = out_j[t]
        indptr[i + 1] = indptr[i] + cnt
    return indptr, indices[: indptr[n]]


@_kernel(_F2R, _F8, _F8, _F8, _F8, _I8, _I8, _I1R, _I1R, allocates=True)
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
            for a in range(count):
                grown_i[a] = pi[a]
                grown_j[a] = pj[a]
            pi = grown_i
            pj = grown_j
        for a in range(nf):
            pi[count] = i
            pj[count] = found[a]
            count += 1
    return pi[:count], pj[:count]


# ============================================================================= one step
# One whole navigator step in a single numba call: grid neighbour search, HRVO choice for
# every robot, and the exact safety projection.
#
# It computes what :meth:`HRVONavigator.step_reference` computes with ``cKDTree``,
# :func:`~swarmcov.navigation._kernels.hrvo_select` and
# :func:`~swarmcov.navigation.safety.safe_velocities` (same neighbour lists in the same order, same
# pair order in the safety sweeps), without Python overhead or per-robot allocations.

# Grid cells are this much wider than the largest safety reach, so pair queries look at the
# 3 x 3 cells around a robot only.
_CELL_SLACK = 1.0 + 1e-6


@_kernel(_F8, _F8, _F8, _F8, _F8, error_model="numpy")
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


@_kernel(*(_F8,) * 9, error_model="numpy")
def _segment_fraction(px, py, ex, ey, ax, ay, bx, by, thr):
    """Largest ``s`` in [0, 1] keeping the point ``p + s' e``, ``s' <= s``, at least ``thr``
    (or its current distance, when that is smaller) from the segment ``a b``: the first
    contact with its capsule, an end disc (:func:`_ray_fraction`) or a side of the band
    between them. Scalar form of :func:`swarmcov.navigation.safety.segment_fractions`."""
    qx = px - ax
    qy = py - ay
    gx = bx - ax
    gy = by - ay
    gg = gx * gx + gy * gy
    qg = qx * gx + qy * gy
    lam = 0.0
    if gg > 0.0:
        lam = min(max(qg / gg, 0.0), 1.0)
    wx = qx - lam * gx
    wy = qy - lam * gy
    d2 = wx * wx + wy * wy
    dd = math.sqrt(d2)
    if dd - math.sqrt(ex * ex + ey * ey) > thr:
        return 1.0  # out of reach during the step
    t = thr if d2 >= thr * thr else dd
    s = min(_ray_fraction(qx, qy, ex, ey, t), _ray_fraction(px - bx, py - by, ex, ey, t))
    if gg > 0.0:
        gl = math.sqrt(gg)
        h0 = (gx * qy - gy * qx) / gl  # signed distance from the segment's line
        h1 = (gx * ey - gy * ex) / gl  # its change over the step
        if h0 * h1 < 0.0:
            ah = abs(h0)
            sf = max(ah - t, _CONTACT_SLACK * ah) / abs(h1)
            along = qg + sf * (ex * gx + ey * gy)  # where the band is met, times |g|
            if sf < s and along >= 0.0 and along <= gg:
                s = sf
    return s


@_kernel(_F2R, _F2R, _F8, _F2R, _F2R, _F1R, _B1, _F8, _F1, error_model="numpy")
def static_fractions_into(p, disp, radius, obs, seg, dom, has_dom, margin, alpha):
    """Step fractions allowed by obstacle circles, obstacle segments ``seg`` ``(ms, 4)`` and
    walls (as :func:`swarmcov.navigation.safety.static_fractions`), written to ``alpha``."""
    n = p.shape[0]
    m = obs.shape[0]
    ms = seg.shape[0]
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
        # a segment whose bounding box lies farther than the step's reach along an axis
        # gives 1 (with a margin for the rounding of the distance)
        px = p[i, 0]
        py = p[i, 1]
        reach = (radius + margin + abs(disp[i, 0]) + abs(disp[i, 1])) * (1.0 + 1e-9)
        for o in range(ms):
            x0 = min(seg[o, 0], seg[o, 2])
            x1 = max(seg[o, 0], seg[o, 2])
            y0 = min(seg[o, 1], seg[o, 3])
            y1 = max(seg[o, 1], seg[o, 3])
            slack = reach + 1e-12 * (abs(px) + abs(py) + max(abs(x0), abs(x1), abs(y0), abs(y1)))
            if px < x0 - slack or px > x1 + slack or py < y0 - slack or py > y1 + slack:
                continue
            s = _segment_fraction(
                px, py, disp[i, 0], disp[i, 1],
                seg[o, 0], seg[o, 1], seg[o, 2], seg[o, 3], radius + margin,
            )  # fmt: skip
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


@_kernel(
    _I8, _I8, _F2R, _F2R, _F2R, _F2R, _F2R, _F1R, _B1, *(_F8,) * 6, _F2R, _F8, _F8, _F8, _I8,
    _F8, _F8, _F8, _I8, _I8, _I1R, _I1R, _F2R, _F2, _B1A, _I1, _F1, _I1, _F2, _F2, _F2, _I2,
    error_model="numpy",
)  # fmt: skip
def _select_stripe(
    first, stride, p, v, pref, obs, seg, dom, has_dom, r, c, pad, vmax, dt, w, samples, tau_r,
    tau_o, dist, kmax, x0, y0, cs, nx, ny, start, order, sxy, out, fell, nb_j, buf_d2, buf_j,
    reg, samp, work, iwork,
):  # fmt: skip
    """HRVO velocities (clipped, finite) of robots ``first, first + stride, ...`` into ``out``,
    fallback flags into ``fell``; ``v`` and ``pref`` ``(n, 2)`` are clipped to ``vmax``.
    ``nb_j``, ``buf_d2``, ``buf_j`` (length ``n``) are the neighbour search's scratch, ``reg``,
    ``samp``, ``work``, ``iwork`` the choice's (:func:`region_buffers`): allocated by the caller,
    so that this loop runs without reference counting."""
    n = p.shape[0]
    for i in range(first, n, stride):
        nn = 0
        if n > 1 and kmax != 0:
            nn = knn_of(
                i, p, x0, y0, cs, nx, ny, start, order, sxy, dist, kmax, nb_j, buf_d2, buf_j
            )
        k = build_regions(
            i, p, v, pref, nb_j, nn, obs, seg, dom, has_dom, r, c, pad, vmax, dt, tau_r, tau_o,
            reg,
        )  # fmt: skip
        bx, by, fb = choose_velocity(pref[i, 0], pref[i, 1], k, reg, vmax, w, samp, work, iwork)
        fell[i] = fb
        if not (math.isfinite(bx) and math.isfinite(by)):
            bx = 0.0
            by = 0.0
        out[i, 0], out[i, 1] = _clip(bx, by, vmax)


@_kernel(
    _F2R, _F2R, _F2R, _F2R, _F2R, _F1R, _B1, *(_F8,) * 7, _F2R, _F8, _F8, _F8, _I8, _I8, _F2,
    error_model="numpy", allocates=True,
)  # fmt: skip
def navigate_step(
    p,
    v_in,
    pref,
    obs,
    seg,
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
    robots that used the fallback, or ``-1 - q`` (nothing written) when input ``q`` (0: ``p``,
    1: ``v_in``, 2: ``pref``) holds a non-finite value.

    ``obs`` are the obstacle circles ``(m, 3)``, ``seg`` the obstacle segments ``(ms, 4)``
    (``x0, y0, x1, y1``). ``dist`` is the neighbour distance (``inf``: unlimited), ``kmax`` the
    neighbour limit (``< 0``: unlimited). ``margin_rel`` and ``max_sweeps`` are the safety
    projection's.
    """
    n = p.shape[0]
    for which, arr in enumerate((p, v_in, pref)):
        for i in range(n):
            if not (math.isfinite(arr[i, 0]) and math.isfinite(arr[i, 1])):
                return -1 - which
    if n == 0:
        return 0
    # numerical margin of the safety projection (safety.safety_margin)
    scale = r
    for i in range(n):
        scale = max(scale, abs(p[i, 0]), abs(p[i, 1]))
    if has_dom:
        for k in range(4):
            scale = max(scale, abs(dom[k]))
    margin = margin_rel * scale
    pad = pad_margins * margin
    v = np.empty((n, 2))
    pref_c = np.empty((n, 2))  # clipped here, as the reference stages get them
    for i in range(n):
        v[i, 0], v[i, 1] = _clip(v_in[i, 0], v_in[i, 1], vmax)
        pref_c[i, 0], pref_c[i, 1] = _clip(pref[i, 0], pref[i, 1], vmax)
    reach_max = 2.0 * r + margin + 2.0 * vmax * dt * (1.0 + 1e-9) + margin
    x0, y0, cs, nx, ny, start, order = build_grid(p, reach_max * _CELL_SLACK)
    # the neighbour search has a grid of its own, of cells as wide as the neighbour distance
    # (where that is finite and larger): a query then visits 3 x 3 cells, which costs less
    # than the rings of the safety's finer cells (same neighbours)
    gx0, gy0, gcs, gnx, gny, gstart, gorder = x0, y0, cs, nx, ny, start, order
    if dist < np.inf and dist > reach_max:
        gx0, gy0, gcs, gnx, gny, gstart, gorder = build_grid(p, dist * _CELL_SLACK)
    sxy = sorted_points(p, gorder)
    if kmax >= n - 1:
        kmax = -1  # everyone within the distance, as the reference does
    fell = np.zeros(n, np.bool_)
    width = n if kmax < 0 else kmax
    nb_j = np.empty(max(n, 1), np.int64)
    buf_d2 = np.empty(max(n, 1))
    buf_j = np.empty(max(n, 1), np.int64)
    cap = min(width, n - 1) + obs.shape[0] + 4 + seg.shape[0]
    reg, samp, work, iwork = region_buffers(cap, samples, vmax, seg.shape[0] > 0)
    _select_stripe(
        0, 1, p, v, pref_c, obs, seg, dom, has_dom, r, c, pad, vmax, dt, w, samples, tau_r, tau_o,
        dist, kmax, gx0, gy0, gcs, gnx, gny, gstart, gorder, sxy, out, fell, nb_j, buf_d2, buf_j,
        reg, samp, work, iwork,
    )  # fmt: skip
    fallbacks = 0
    for i in range(n):
        if fell[i]:
            fallbacks += 1
    # ---- safety projection (safety.safe_velocities)
    disp = np.empty((n, 2))
    step2 = 0.0
    for i in range(n):
        disp[i, 0] = dt * out[i, 0]
        disp[i, 1] = dt * out[i, 1]
        step2 = max(step2, disp[i, 0] * disp[i, 0] + disp[i, 1] * disp[i, 1])
    alpha = np.empty(n)
    static_fractions_into(p, disp, r, obs, seg, dom, has_dom, margin, alpha)
    if n > 1:
        reach = 2.0 * r + margin + 2.0 * math.sqrt(step2) * (1.0 + 1e-9) + margin
        pi, pj = pairs_within(p, reach, x0, y0, cs, nx, ny, start, order)
        if pi.shape[0]:
            scale_pairs(p, disp, alpha, pi, pj, 2.0 * r + margin, max_sweeps)
    for i in range(n):
        out[i, 0] *= alpha[i]
        out[i, 1] *= alpha[i]
    return fallbacks


# ============================================================================ first run
COMPILE_SECONDS = 40
"""About how long :func:`compile_kernels` takes from an empty cache (2 cores; see
``bench/bench_compile.py``: 37 s of wall time, 60 s of CPU on an AMD EPYC of the first Zen
generation)."""


def _mission_kernels() -> list[tuple[Any, tuple[Any, ...] | None]]:
    """The compiled kernels a mission calls: the navigator's step, the exact GP's forward
    substitution (:mod:`swarmcov.estimation._linalg`) and the obstacle geometry's passes over
    its edges (:mod:`swarmcov.world._kernels`), with the types they are called for."""
    from ..estimation import _linalg
    from ..world import _kernels as geometry

    status = types.Array(types.int8, 1, "C")
    return [
        (navigate_step, None),
        (_linalg._solve_block, (_F2, _F2, _I8, _F2)),
        (geometry.point_clearances, (_F2, _F2, _F1)),
        (geometry.segments_clear, (_F2, _F2, _F2, _F8, _F8, _F8, status)),
        (geometry.circles_clear, (_F2, _F2, _F2, _F8, _F8, _F8, _F8, status)),
    ]


def kernels_cached() -> bool:
    """Whether the kernels a mission calls are compiled in this process or in numba's cache
    (for this numba version, machine and source): if not, the first mission compiles them
    (:data:`COMPILE_SECONDS`). Reads a few small index files."""
    return all(kernel_cached(k, sig) for k, sig in _mission_kernels())


def compile_notice() -> str:
    """The one line a command prints before :func:`compile_kernels` on a first run."""
    return (
        "swarmcov: compiling the navigation kernels once for this installation "
        f"(about {COMPILE_SECONDS} s)..."
    )


def _warm_kernels_elsewhere() -> None:
    """Compile (or load) the mission's kernels outside this file: the forward substitution
    and the obstacle geometry's."""
    from ..estimation._linalg import forward_rows
    from ..world import _kernels as geometry

    # one 4 x 4 block: compiles the forward substitution for the types the factor passes
    forward_rows([(0, 4, np.zeros((4, 0)), np.eye(4))], np.ones((4, 4)))
    geometry.warm()


# compile_kernels splits a cold compilation over two processes: a helper compiles these (the
# neighbour grid, the safety projection, the forward substitution, the obstacle geometry's
# kernels) into the cache while this process compiles the HRVO choice; navigate_step then
# loads the helper's from the cache.
_HELPER_KERNELS = (
    "build_grid", "sorted_points", "knn_of", "pairs_within", "scale_pairs",
    "static_fractions_into",
)  # fmt: skip
_HELPER_TIMEOUT_S = 600.0
_HELPER = """
import sys
sys.path.insert(0, sys.argv[1])
from swarmcov.navigation import _kernels as K
for name in K._HELPER_KERNELS:
    K.compile_kernel(getattr(K, name))
K._warm_kernels_elsewhere()
"""


def _start_helper() -> subprocess.Popen[bytes] | None:
    root = str(Path(__file__).resolve().parents[2])  # the directory holding the package
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _HELPER, root],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None


def compile_kernels(*, processes: int = 2) -> float:
    """Compile (or load from the cache) the kernels a mission calls; returns the seconds
    spent. Missions do this on first use anyway; calling it first moves the wait before them.

    With ``processes = 2`` and kernels missing from the cache, a helper process compiles part
    of them into the cache meanwhile (the results are the same: a kernel loaded from the cache
    is the one compiled); if it fails, this process compiles everything itself."""
    t0 = time.perf_counter()
    helper = _start_helper() if processes > 1 and not kernels_cached() else None
    if helper is not None:
        try:
            for kernel in _callees(_select_stripe):
                if kernel.py_func.__name__ != "knn_of":
                    compile_kernel(kernel)
        finally:
            try:
                helper.wait(timeout=_HELPER_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                helper.kill()
                helper.wait()
    compile_kernel(navigate_step)
    _warm_kernels_elsewhere()
    return time.perf_counter() - t0
