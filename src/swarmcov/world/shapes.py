"""Obstacles of every kind as one set: circles (exact) and the union of every other obstacle
(polygons, rectangles, thick walls, occupied map cells) as one shapely geometry.

Shapes: points ``(q, 2)``; circles ``(m, 3)`` of ``(x, y, radius)``; a polygon ``(k, 2)`` of its
vertices in order (either orientation, convex or not, at least 3); a rectangle ``(xmin, ymin,
xmax, ymax)``; a wall ``(x0, y0, x1, y1, width)``: the segment thickened by ``width / 2`` on
every side, ends included (square caps), so walls meeting at a point close the corner.

Distances are Euclidean; the signed distance of a point to an obstacle is its distance to the
obstacle's surface, negative strictly inside. A segment is clear with ``margin`` when its
distance to every obstacle is at least ``margin``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from ..errors import ConfigError
from . import _kernels

__all__ = [
    "GEOM_TOL",
    "ObstacleSet",
    "circle_segments_clear",
    "parse_polygons",
    "parse_rectangles",
    "parse_walls",
    "polygon_edges",
    "polygons_of",
    "shapes_geometry",
]

# Distances equal to the required clearance up to round-off count as clear: a segment that
# touches the inflated obstacle tangentially is not blocked. Relative to the clearance
# required, so that the test is the same in every unit (a world scaled by a power of two
# gives the same answers bit for bit).
GEOM_TOL = 1e-12


# --------------------------------------------------------------------------- parsing
def _finite_rows(value: Any, width: int, key: str, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float) if len(value) else np.zeros((0, width))
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ConfigError(f"{key}: must be a list of {what}, got shape {arr.shape}")
    for k, row in enumerate(arr):
        if not np.all(np.isfinite(row)):
            raise ConfigError(f"{key}[{k}]: values must be finite, got {row.tolist()}")
    return arr


def parse_polygons(value: Sequence[Any], key: str = "world.polygons") -> tuple[np.ndarray, ...]:
    """Each polygon as a read-only ``(k, 2)`` array, checked: at least 3 finite vertices, a
    simple ring (no self-intersection) of positive area. Raises :class:`ConfigError`."""
    out = []
    for k, poly in enumerate(value):
        try:
            arr = np.asarray(poly, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}[{k}]: must be a list of [x, y] vertices") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 3:
            raise ConfigError(
                f"{key}[{k}]: must be a list of at least 3 [x, y] vertices, got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{key}[{k}]: vertices must be finite")
        if np.array_equal(arr[0], arr[-1]):
            arr = arr[:-1]  # a closed ring written with its first vertex repeated
        geom = shapely.Polygon(arr) if len(arr) >= 3 else shapely.Polygon()
        if geom.is_empty or not geom.is_valid or geom.area <= 0:
            reason = shapely.is_valid_reason(geom) if not geom.is_empty else "too few vertices"
            raise ConfigError(
                f"{key}[{k}]: must be a simple polygon of positive area (vertices in order, "
                f"edges not crossing), got {reason}"
            )
        arr = arr.copy()
        arr.setflags(write=False)
        out.append(arr)
    return tuple(out)


def parse_rectangles(value: Sequence[Any], key: str = "world.rectangles") -> np.ndarray:
    """``(k, 4)`` read-only array of ``(xmin, ymin, xmax, ymax)`` with ``xmin < xmax`` and
    ``ymin < ymax``."""
    arr = _finite_rows(value, 4, key, "[xmin, ymin, xmax, ymax]")
    for k, (x0, y0, x1, y1) in enumerate(arr):
        if not (x1 > x0 and y1 > y0):
            raise ConfigError(
                f"{key}[{k}]: need xmin < xmax and ymin < ymax, got {[x0, y0, x1, y1]}"
            )
    arr.setflags(write=False)
    return arr


def parse_walls(value: Sequence[Any], key: str = "world.walls") -> np.ndarray:
    """``(k, 5)`` read-only array of ``(x0, y0, x1, y1, width)`` with ``width > 0``."""
    arr = _finite_rows(value, 5, key, "[x0, y0, x1, y1, width]")
    for k, row in enumerate(arr):
        if row[4] <= 0:
            raise ConfigError(f"{key}[{k}]: width must be > 0, got {row[4]}")
    arr.setflags(write=False)
    return arr


def _wall_polygon(x0: float, y0: float, x1: float, y1: float, width: float) -> shapely.Polygon:
    """The wall's rectangle: the segment extended by ``width / 2`` past each end and thickened
    by ``width / 2`` on each side (a square of side ``width`` for a zero-length wall)."""
    h = 0.5 * width
    d = np.array([x1 - x0, y1 - y0])
    length = float(np.hypot(*d))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]])
    a = np.array([x0, y0]) - h * u
    b = np.array([x1, y1]) + h * u
    return shapely.Polygon([a - h * n, b - h * n, b + h * n, a + h * n])


def shapes_geometry(
    polygons: Sequence[np.ndarray] = (),
    rectangles: np.ndarray | None = None,
    walls: np.ndarray | None = None,
    extra: Sequence[BaseGeometry] = (),
) -> BaseGeometry | None:
    """The union of every polygon, rectangle, wall and ``extra`` geometry, or ``None`` when
    there are none. Polygonal (a Polygon or MultiPolygon)."""
    parts: list[BaseGeometry] = [shapely.Polygon(p) for p in polygons]
    if rectangles is not None:
        parts += [shapely.box(*row) for row in rectangles]
    if walls is not None:
        parts += [_wall_polygon(*row) for row in walls]
    parts += [g for g in extra if g is not None and not g.is_empty]
    if not parts:
        return None
    geom = shapely.union_all(parts)
    geom = shapely.make_valid(geom) if not geom.is_valid else geom
    polys = polygons_of(geom)
    if not polys:
        return None
    return shapely.MultiPolygon(polys) if len(polys) > 1 else polys[0]


def polygons_of(geometry: BaseGeometry | None) -> list[shapely.Polygon]:
    """The non-empty polygons of a geometry (collections flattened; points and lines, e.g.
    where a clipped geometry touches the clip, left out)."""
    if geometry is None or geometry.is_empty:
        return []
    if isinstance(geometry, shapely.Polygon):
        return [geometry] if geometry.area > 0 else []
    if isinstance(geometry, (shapely.MultiPolygon, shapely.GeometryCollection)):
        return [p for g in shapely.get_parts(geometry) for p in polygons_of(g)]
    return []


def polygon_edges(geometry: BaseGeometry | None) -> np.ndarray:
    """Every edge of the rings of a polygonal geometry, ``(e, 4)`` of ``(x0, y0, x1, y1)``,
    oriented so that the obstacle lies to the left (exteriors counter-clockwise, holes
    clockwise)."""
    if geometry is None or geometry.is_empty:
        return np.zeros((0, 4))
    out = []
    for poly in polygons_of(geometry):
        poly = shapely.geometry.polygon.orient(poly, sign=1.0)
        for ring in [poly.exterior, *poly.interiors]:
            c = np.asarray(ring.coords, dtype=float)
            out.append(np.column_stack([c[:-1], c[1:]]))
    if not out:
        return np.zeros((0, 4))
    edges = np.vstack(out)
    return edges[np.any(edges[:, :2] != edges[:, 2:], axis=1)]


# ------------------------------------------------------------------ one pass over the edges
# Up to these many edges a compiled pass over every (query, edge) pair costs less than shapely's
# tree queries, which are mostly call overhead for a few queries at a time (measured by
# bench/bench_geometry.py; the line-of-sight pass skips the edges whose bounding box is out of
# reach, the clearance pass cannot skip as many). Its distances only decide the queries clearly
# on one side of a threshold: those within _FILTER_REL of the coordinates' magnitude of it go
# to shapely, so every answer is shapely's.
_SIGHT_EDGES = 16384
_CLEARANCE_EDGES = 1024
_FILTER_REL = 1e-9


def _c(x: np.ndarray) -> np.ndarray:
    """A writable C-ordered float copy (the one array type the kernels are compiled for)."""
    return np.array(x, dtype=float, order="C")


# --------------------------------------------------------------------------- circles
def circle_segments_clear(
    a: np.ndarray, b: np.ndarray, obs: np.ndarray, margin: float
) -> np.ndarray:
    """Whether each segment ``a[k] -> b[k]`` (``(n, 2)`` each) keeps a distance ``>= r_o +
    margin`` from every circle centre of ``obs`` ``(m, 3)``, ``(n,)`` bool.

    A compiled pass decides the segments clear of every circle's limit by more than round-off
    (:data:`_FILTER_REL` of the coordinates' magnitude) either way; the rest get the exact
    numpy test, so every answer is that test's."""
    n = len(a)
    if len(obs) == 0 or n == 0:
        return np.ones(n, dtype=bool)
    obs_c = _c(obs)
    scale = max(1.0, float(np.abs(obs_c).max()), abs(float(margin)))
    status = np.empty(n, dtype=np.int8)
    undecided = _kernels.circles_clear(
        _c(a), _c(b), obs_c, float(margin), 1.0 - GEOM_TOL, _FILTER_REL, scale, status
    )
    if not undecided:
        return status.view(bool)  # only 0 and 1
    clear = status == 1
    rows = np.flatnonzero(status == 2)
    clear[rows] = _circle_segments_clear_exact(a[rows], b[rows], obs, margin)
    return clear


def _circle_segments_clear_exact(
    a: np.ndarray, b: np.ndarray, obs: np.ndarray, margin: float
) -> np.ndarray:
    """:func:`circle_segments_clear` in numpy alone (the reference of its compiled pass)."""
    if len(obs) == 0:
        return np.ones(len(a), dtype=bool)
    d = b - a  # (n, 2)
    dd = np.einsum("ij,ij->i", d, d)  # (n,)
    rel = obs[None, :, :2] - a[:, None, :]  # (n, m, 2)
    proj = np.einsum("nmk,nk->nm", rel, d)
    safe_dd = np.where(dd > 0.0, dd, 1.0)
    t = np.where(dd[:, None] > 0.0, np.clip(proj / safe_dd[:, None], 0.0, 1.0), 0.0)
    closest = rel - t[:, :, None] * d[:, None, :]  # obstacle centre minus nearest segment point
    dist = np.sqrt(np.einsum("nmk,nmk->nm", closest, closest))
    need = obs[None, :, 2] + float(margin)
    return np.all(dist >= need - GEOM_TOL * need, axis=1)


def _circle_clearance(pts: np.ndarray, obs: np.ndarray) -> np.ndarray:
    if len(obs) == 0:
        return np.full(len(pts), np.inf)
    d = np.linalg.norm(pts[:, None, :] - obs[None, :, :2], axis=2)
    return np.min(d - obs[None, :, 2], axis=1)


# --------------------------------------------------------------------------- the set
class ObstacleSet:
    """Circles ``(m, 3)`` and the union of the other obstacles (a polygonal shapely geometry,
    or ``None``), with vectorised signed distances and segment tests.

    Circles keep their exact arithmetic: with ``geometry = None`` every result is bit for bit
    that of the circles alone.
    """

    def __init__(self, circles: np.ndarray, geometry: BaseGeometry | None = None) -> None:
        obs = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.circles = obs
        self.geometry = None if geometry is None or geometry.is_empty else geometry
        if self.geometry is not None:
            shapely.prepare(self.geometry)

    def __getstate__(self) -> dict[str, Any]:
        return {"circles": self.circles, "geometry": self.geometry}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["circles"], state["geometry"])  # type: ignore[misc]

    @property
    def has_shapes(self) -> bool:
        """Whether there is any obstacle besides the circles."""
        return self.geometry is not None

    @cached_property
    def edges(self) -> np.ndarray:
        """The geometry's edges ``(e, 4)``, obstacle on the left (:func:`polygon_edges`)."""
        return polygon_edges(self.geometry)

    @cached_property
    def _edges_c(self) -> np.ndarray:
        return _c(self.edges)

    @cached_property
    def _tree(self) -> shapely.STRtree:
        e = self.edges
        return shapely.STRtree(shapely.linestrings(e.reshape(-1, 2, 2)))

    # ------------------------------------------------------------------ points
    def shape_clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of each point to the geometry's surface (negative strictly inside),
        ``(q,)``; ``+inf`` without a geometry."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.geometry is None:
            return np.full(len(pts), np.inf)
        out = np.empty(len(pts))
        if len(pts) == 0:
            return out
        (rows, _), dist = self._tree.query_nearest(
            shapely.points(pts), return_distance=True, all_matches=False
        )
        out[rows] = dist
        inside = shapely.contains_xy(self.geometry, pts[:, 0], pts[:, 1])
        out[inside] = -out[inside]
        return out

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance from each point to the nearest obstacle surface of any kind,
        ``(q,)``; ``+inf`` without obstacles."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        d = _circle_clearance(pts, self.circles)
        if self.geometry is not None:
            d = np.minimum(d, self.shape_clearance(pts))
        return d

    def clearance_near(self, points: np.ndarray) -> tuple[np.ndarray, float] | None:
        """:meth:`clearance` within an error bound: the values ``(q,)`` and the bound, from a
        compiled pass over every edge, or ``None`` when the geometry has too many edges for
        that to pay (:data:`_CLEARANCE_EDGES`). The circles' values are exact; a point's sign may
        be wrong only within the bound of an edge."""
        pts = _c(np.asarray(points, dtype=float).reshape(-1, 2))
        d = _circle_clearance(pts, self.circles)
        if self.geometry is None:
            return d, 0.0
        if len(self.edges) > _CLEARANCE_EDGES:
            return None
        near = np.empty(len(pts))
        _kernels.point_clearances(pts, self._edges_c, near)
        scale = max(self._scale, float(np.abs(pts).max()) if len(pts) else 0.0)
        return np.minimum(d, near), 3.0 * _FILTER_REL * scale

    @cached_property
    def _scale(self) -> float:
        """The magnitude of the edges' coordinates (at least 1): their distances' round-off,
        and shapely's, is a few units in the last place of it and of the query's."""
        return max(1.0, float(np.abs(self.edges).max())) if len(self.edges) else 1.0

    # ---------------------------------------------------------------- segments
    def shapes_clear(self, a: np.ndarray, b: np.ndarray, margin: float) -> np.ndarray:
        """Whether each segment ``a[k] -> b[k]`` keeps distance ``>= margin`` from the
        geometry (the circles aside), ``(n,)`` bool. A segment inside an obstacle has distance
        0; with ``margin = 0`` a segment is blocked when it crosses an obstacle's interior.

        With few edges the segments clearly farther or nearer than the margin are decided by
        a compiled pass over every edge, the rest by shapely: the answers are shapely's."""
        n = len(a)
        if self.geometry is None or n == 0:
            return np.ones(n, dtype=bool)
        need = float(margin)
        thr = need - GEOM_TOL * need
        e = self.edges
        if thr <= 0.0 or len(e) > _SIGHT_EDGES:
            return self._shapes_clear_exact(a, b, thr)
        status = np.empty(n, dtype=np.int8)
        undecided = _kernels.segments_clear(
            _c(a), _c(b), self._edges_c, thr, _FILTER_REL, max(thr, self._scale), status
        )
        if not undecided:
            return status.view(bool)  # only 0 and 1
        clear = status == 1
        unsure = np.flatnonzero(status == 2)
        clear[unsure] = self._shapes_clear_exact(a[unsure], b[unsure], thr)
        return clear

    def _shapes_clear_exact(self, a: np.ndarray, b: np.ndarray, thr: float) -> np.ndarray:
        """:meth:`shapes_clear` by shapely alone, with the threshold ``thr`` (the margin less
        its tolerance)."""
        n = len(a)
        clear = np.ones(n, dtype=bool)
        point = np.all(a == b, axis=1)
        seg = np.flatnonzero(~point)
        pt = np.flatnonzero(point)
        if thr <= 0.0:
            lines = shapely.linestrings(np.stack([a[seg], b[seg]], axis=1))
            crosses = shapely.intersects(lines, self.geometry) & ~shapely.touches(
                lines, self.geometry
            )
            clear[seg[crosses]] = False
            clear[pt[shapely.contains_xy(self.geometry, a[pt, 0], a[pt, 1])]] = False
            return clear
        clear &= ~shapely.contains_xy(self.geometry, a[:, 0], a[:, 1])
        if len(seg):
            lines = shapely.linestrings(np.stack([a[seg], b[seg]], axis=1))
            hit = self._tree.query(lines, predicate="dwithin", distance=thr)[0]
            clear[seg[hit]] = False
        if len(pt):
            hit = self._tree.query(shapely.points(a[pt]), predicate="dwithin", distance=thr)[0]
            clear[pt[hit]] = False
        return clear

    def segment_clear(self, starts: np.ndarray, goals: np.ndarray, margin: float) -> np.ndarray:
        """Whether each segment ``starts[k] -> goals[k]`` (``(n, 2)``) keeps a distance
        ``>= margin`` from every obstacle (``r_o + margin`` from each circle centre), ``(n,)``."""
        if self.geometry is None:
            return circle_segments_clear(starts, goals, self.circles, margin)
        clear = self.shapes_clear(starts, goals, margin)
        if len(self.circles):
            clear &= circle_segments_clear(starts, goals, self.circles, margin)
        return clear
