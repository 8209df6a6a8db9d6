"""World: the rectangular domain, its grid and its obstacles.

Shapes used throughout swarmcov:

- grid fields and masks are ``(ny, nx)`` arrays, row ``j`` is ``y = ys[j]``, column ``i`` is
  ``x = xs[i]``;
- flattened cell arrays are in C order of that grid: cell ``k = j * nx + i``;
- positions are ``(n, 2)`` arrays of ``(x, y)``;
- circular obstacles are an ``(m, 3)`` array of ``(x, y, radius)``; polygons ``(k, 2)`` arrays
  of vertices in order, rectangles ``(xmin, ymin, xmax, ymax)``, thick walls ``(x0, y0, x1,
  y1, width)`` and occupancy-grid maps (:mod:`swarmcov.world.occupancy`) are united into one
  shapely geometry (:attr:`World.geometry`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry.base import BaseGeometry

from ..config.rules import Domain, PositiveFloat, Rows3Obstacles, check_value
from ..errors import ConfigError
from .cover import circle_cover
from .occupancy import OccupancyMap, read_map
from .shapes import ObstacleSet, parse_polygons, parse_rectangles, parse_walls, shapes_geometry

__all__ = ["CONTACT_TOLERANCE", "World", "pack_positions", "check_positions"]

CONTACT_TOLERANCE = 1e-9
"""Discs whose gap (to another robot, an obstacle or a wall) is at most ``CONTACT_TOLERANCE``
times the robot radius are in contact. Start positions must keep a larger gap: a start that
touches would otherwise be reported with a negative clearance (the round-off of the touching
distance) before the robots have moved."""

_UNIT = (0.0, 1.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class World:
    """A rectangular domain ``[xmin, xmax] x [ymin, ymax]`` with obstacles of any kind.

    Parameters
    ----------
    domain:
        ``(xmin, xmax, ymin, ymax)``; default the map's extent with a ``map``, else the unit
        square.
    spacing:
        Grid spacing; cell centres lie at ``xmin + (i + 0.5) * spacing``.
    obstacles:
        Circles, ``(m, 3)`` array-like of ``(x, y, radius)``.
    polygons:
        Polygons, each ``(k, 2)`` of vertices in order (either orientation, convex or not).
    rectangles:
        ``(k, 4)`` of ``(xmin, ymin, xmax, ymax)``.
    walls:
        ``(k, 5)`` of ``(x0, y0, x1, y1, width)``: the segment thickened by ``width / 2`` on
        every side, ends included.
    map:
        A ROS ``map_server`` YAML file (:func:`~swarmcov.world.occupancy.read_map`) or an
        :class:`~swarmcov.world.occupancy.OccupancyMap`; occupied and unknown cells are
        obstacles, and so is the part of the domain the map does not cover.

    Obstacles may overlap each other and the domain's boundary; every shape must meet the
    domain.
    """

    # None (the default) stands for the map's extent or the unit square; after construction
    # the domain is always the 4-tuple
    domain: tuple[float, float, float, float] = None  # type: ignore[assignment]
    spacing: float = 0.02
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polygons: Any = ()
    rectangles: Any = ()
    walls: Any = ()
    map: Any = None

    def __post_init__(self) -> None:
        occupancy = self.map
        if occupancy is not None and not isinstance(occupancy, OccupancyMap):
            if not isinstance(occupancy, (str, os.PathLike)):
                raise ConfigError(
                    f"world.map: must be a path to a map YAML file, got {occupancy!r}"
                )
            occupancy = read_map(occupancy)
        object.__setattr__(self, "map", occupancy)
        # each key's own rule is the configuration's ([world], swarmcov.config.rules); the checks
        # across keys (an ordered domain, a grid finer than it, shapes inside it) are the world's
        given = self.domain
        if given is None:
            given = occupancy.extent if occupancy is not None else _UNIT
        dom = check_value(Domain, given, "world.domain", ConfigError)
        xmin, xmax, ymin, ymax = dom
        if not (xmax > xmin and ymax > ymin):
            raise ConfigError(
                f"world.domain: need finite xmin < xmax and ymin < ymax, got {list(dom)}"
            )
        object.__setattr__(self, "domain", dom)
        spacing = check_value(PositiveFloat, self.spacing, "world.spacing", ConfigError)
        if spacing > min(xmax - xmin, ymax - ymin):
            raise ConfigError(
                f"world.spacing: must not exceed the domain's smaller side, got {spacing}"
            )
        object.__setattr__(self, "spacing", spacing)
        rows = check_value(Rows3Obstacles, self.obstacles, "world.obstacles", ConfigError)
        obs = np.array(rows, dtype=float).reshape(-1, 3)
        for k, (x, y, r) in enumerate(obs):
            if r <= 0:
                raise ConfigError(f"world.obstacles[{k}]: radius must be > 0, got {r}")
            if not (xmin <= x <= xmax and ymin <= y <= ymax):
                raise ConfigError(
                    f"world.obstacles[{k}]: centre ({x}, {y}) lies outside the domain {list(dom)}"
                )
        obs.setflags(write=False)
        object.__setattr__(self, "obstacles", obs)
        polygons = parse_polygons(self.polygons)
        rectangles = parse_rectangles(self.rectangles)
        walls = parse_walls(self.walls)
        box = shapely.box(xmin, ymin, xmax, ymax)
        for key, shapes in (
            ("world.polygons", [shapely.Polygon(p) for p in polygons]),
            ("world.rectangles", [shapely.box(*r) for r in rectangles]),
            ("world.walls", [shapes_geometry(walls=w[None]) for w in walls]),
        ):
            for k, shape in enumerate(shapes):
                if shape is None or not shape.intersects(box):
                    raise ConfigError(f"{key}[{k}]: lies outside the domain {list(dom)}")
        object.__setattr__(self, "polygons", polygons)
        object.__setattr__(self, "rectangles", rectangles)
        object.__setattr__(self, "walls", walls)

    def __getstate__(self) -> dict[str, Any]:
        """The fields only (the masks and geometries are computed again after unpickling)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_config(cls, world: Any) -> World:
        """The world of a configuration's ``[world]`` table (a
        :class:`~swarmcov.config.WorldConfig`; keys it lacks take their defaults)."""

        def rows(key: str) -> Any:
            value = getattr(world, key, None)
            return () if value is None else value

        return cls(
            domain=world.domain,
            spacing=world.spacing,
            obstacles=np.asarray(rows("obstacles"), dtype=float).reshape(-1, 3),
            polygons=rows("polygons"),
            rectangles=rows("rectangles"),
            walls=rows("walls"),
            map=getattr(world, "map", None),
        )

    # ----------------------------------------------------------------- grid
    @cached_property
    def nx(self) -> int:
        return max(1, int(round((self.domain[1] - self.domain[0]) / self.spacing)))

    @cached_property
    def ny(self) -> int:
        return max(1, int(round((self.domain[3] - self.domain[2]) / self.spacing)))

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(ny, nx)``."""
        return (self.ny, self.nx)

    @cached_property
    def xs(self) -> np.ndarray:
        """Cell-centre x coordinates, ``(nx,)``."""
        return self.domain[0] + (np.arange(self.nx) + 0.5) * self.spacing

    @cached_property
    def ys(self) -> np.ndarray:
        """Cell-centre y coordinates, ``(ny,)``."""
        return self.domain[2] + (np.arange(self.ny) + 0.5) * self.spacing

    @cached_property
    def centres(self) -> np.ndarray:
        """Cell centres flattened in C order, ``(ny * nx, 2)``."""
        gx, gy = np.meshgrid(self.xs, self.ys)
        out = np.column_stack([gx.ravel(), gy.ravel()])
        out.setflags(write=False)
        return out

    @property
    def cell_area(self) -> float:
        return self.spacing * self.spacing

    # ----------------------------------------------------------- geometry
    @cached_property
    def geometry(self) -> BaseGeometry | None:
        """The union of every obstacle that is not a circle (polygons, rectangles, walls, the
        map's blocked cells and the part of the domain the map leaves out) as one polygonal
        shapely geometry, or ``None`` when the obstacles are circles only."""
        extra: list[BaseGeometry] = []
        if self.map is not None:
            if self.map.geometry is not None:
                extra.append(self.map.geometry)
            mx0, mx1, my0, my1 = self.map.extent
            x0, x1, y0, y1 = self.domain
            outside = shapely.box(x0, y0, x1, y1).difference(shapely.box(mx0, my0, mx1, my1))
            extra.append(outside)
        return shapes_geometry(self.polygons, self.rectangles, self.walls, extra)

    @cached_property
    def obstacle_set(self) -> ObstacleSet:
        """Every obstacle as one :class:`~swarmcov.world.shapes.ObstacleSet` (signed distances
        and segment tests against circles and the :attr:`geometry`)."""
        return ObstacleSet(self.obstacles, self.geometry)

    @property
    def has_shapes(self) -> bool:
        """Whether there are obstacles other than circles."""
        return self.geometry is not None

    def obstacle_clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance from each point to the nearest obstacle surface of any kind (negative
        inside an obstacle), ``(q,)``.

        ``+inf`` when there are no obstacles. The boundary is not included.
        """
        return self.obstacle_set.clearance(points)

    def segment_clear(self, starts: np.ndarray, goals: np.ndarray, margin: float) -> np.ndarray:
        """Whether each segment ``starts[k] -> goals[k]`` (``(n, 2)``) keeps distance ``>=
        margin`` from every obstacle, ``(n,)`` bool (:func:`swarmcov.planning.segment_clear`)."""
        a = np.asarray(starts, dtype=float).reshape(-1, 2)
        b = np.asarray(goals, dtype=float).reshape(-1, 2)
        return self.obstacle_set.segment_clear(a, b, margin)

    def circle_cover(self, tolerance: float | None = None) -> np.ndarray:
        """Discs ``(k, 3)`` covering the surface of :attr:`geometry` inside the domain, none
        farther than ``tolerance`` (default ``spacing / 2``) from it
        (:func:`~swarmcov.world.cover.circle_cover`); ``(0, 3)`` for circles only."""
        tol = 0.5 * self.spacing if tolerance is None else float(tolerance)
        return circle_cover(self.geometry, tol, self.domain)

    @cached_property
    def navigation_obstacles(self) -> np.ndarray:
        """The obstacles as circles for a navigator that knows only circles, ``(k, 3)``: the
        circles themselves (the same array when there is nothing else), then
        :meth:`circle_cover` of every other obstacle. A robot that keeps out of every disc
        keeps out of every obstacle; the discs stand out at most ``spacing / 2``."""
        if self.geometry is None:
            return self.obstacles
        out = np.vstack([self.obstacles, self.circle_cover()])
        out.setflags(write=False)
        return out

    def boundary_clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point to the domain boundary (negative outside), ``(q,)``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        xmin, xmax, ymin, ymax = self.domain
        return np.min(
            np.column_stack(
                [pts[:, 0] - xmin, xmax - pts[:, 0], pts[:, 1] - ymin, ymax - pts[:, 1]]
            ),
            axis=1,
        )

    def clearance(self, points: np.ndarray, radius: float) -> np.ndarray:
        """Clearance of discs of ``radius`` centred at ``points`` from obstacles and boundary.

        ``min(|p - o| - r_o - radius, distance to boundary - radius)``; negative means the disc
        enters an obstacle or leaves the domain. ``(q,)``.
        """
        return np.minimum(self.obstacle_clearance(points), self.boundary_clearance(points)) - radius

    def least_clearance(self, points: np.ndarray, radius: float) -> np.ndarray:
        """The least :meth:`clearance` of each row of ``points`` ``(s, n, 2)``, ``(s,)``: the
        same values as ``clearance(points.reshape(-1, 2), radius).reshape(s, n).min(axis=1)``.

        With few obstacle edges, a close estimate of every point's clearance
        (:meth:`ObstacleSet.clearance_near`) leaves only the points within its tolerance of
        their row's least value to be computed exactly."""
        p = np.asarray(points, dtype=float)
        s, n = p.shape[:2]
        pts = p.reshape(-1, 2)
        near = self.obstacle_set.clearance_near(pts)
        if near is None:
            return self.clearance(pts, radius).reshape(s, n).min(axis=1)
        approx, err = near
        total = (np.minimum(approx, self.boundary_clearance(pts)) - radius).reshape(s, n)
        # a row's least point is within 2 err of the least estimate (its own errs by err, and
        # so does that of the point estimated least)
        low = total.min(axis=1)
        pick = total <= low[:, None] + 2.0 * err
        pick[~np.isfinite(low)] = True  # a point not finite: the whole row exactly
        rows, cols = np.nonzero(pick)
        out = np.full(s, np.inf)
        with np.errstate(invalid="ignore"):  # a point not a number gives its row nan, as min does
            np.minimum.at(out, rows, self.clearance(p[rows, cols], radius))
        return out

    # -------------------------------------------------------------- masks
    @cached_property
    def _centre_clearance(self) -> np.ndarray:
        return self.obstacle_clearance(self.centres)

    @cached_property
    def free(self) -> np.ndarray:
        """Cells whose centre lies outside every obstacle, boolean ``(ny, nx)``."""
        m = self._centre_clearance >= 0.0
        m = m.reshape(self.shape)
        m.setflags(write=False)
        return m

    def reachable(self, radius: float, clearance: float = 0.0) -> np.ndarray:
        """Cells where a robot of ``radius`` can stand with ``clearance`` to obstacles.

        Obstacles are inflated by ``radius + clearance`` and the boundary by ``radius``.
        Boolean ``(ny, nx)``.
        """
        key = (float(radius), float(clearance))
        cache = self.__dict__.setdefault("_reach_cache", {})
        if key not in cache:
            c = self.centres
            ok = (self._centre_clearance >= radius + clearance) & (
                self.boundary_clearance(c) >= radius
            )
            ok = ok.reshape(self.shape)
            ok.setflags(write=False)
            cache[key] = ok
        return cache[key]

    def components(self, radius: float, clearance: float = 0.0) -> np.ndarray:
        """Connected components (8-connected) of the reachable cells, int ``(ny, nx)``.

        Label 0 marks unreachable cells; components are numbered from 1.
        """
        key = (float(radius), float(clearance))
        cache = self.__dict__.setdefault("_comp_cache", {})
        if key not in cache:
            labels, _ = ndimage.label(
                self.reachable(radius, clearance), structure=np.ones((3, 3), dtype=int)
            )
            labels.setflags(write=False)
            cache[key] = labels
        return cache[key]

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """Grid index ``(j, i)`` of the cell holding each point, clipped to the grid, ``(q, 2)``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        i = np.floor((pts[:, 0] - self.domain[0]) / self.spacing).astype(int)
        j = np.floor((pts[:, 1] - self.domain[2]) / self.spacing).astype(int)
        return np.column_stack([np.clip(j, 0, self.ny - 1), np.clip(i, 0, self.nx - 1)])

    def flat_index(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index ``j * nx + i`` of the cell containing each point, ``(q,)``."""
        ji = self.cell_index(points)
        return ji[:, 0] * self.nx + ji[:, 1]


def pack_positions(
    world: World, count: int, radius: float, clearance: float, center: np.ndarray | None = None
) -> np.ndarray:
    """``count`` start positions on a hexagonal lattice of pitch ``2 (radius + clearance)``.

    The lattice points nearest ``center`` (default: the domain centre) where a robot keeps
    ``clearance`` to every obstacle and stays inside the domain are taken, nearest first. Raises
    :class:`ConfigError` when fewer than ``count`` fit. Returns ``(count, 2)``.
    """
    xmin, xmax, ymin, ymax = world.domain
    c = (
        np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
        if center is None
        else np.asarray(center, dtype=float)
    )
    if not (xmin <= c[0] <= xmax and ymin <= c[1] <= ymax):  # as obstacles are refused
        raise ConfigError(
            f"robots.center: ({c[0]:g}, {c[1]:g}) lies outside the domain {list(world.domain)}"
        )
    pitch = 2.0 * (radius + clearance) * (1.0 + 1e-9)
    row = pitch * np.sqrt(3.0) / 2.0
    nj = int(np.ceil(max(c[1] - ymin, ymax - c[1]) / row)) + 1
    ni = int(np.ceil(max(c[0] - xmin, xmax - c[0]) / pitch)) + 2
    j, i = np.meshgrid(np.arange(-nj, nj + 1), np.arange(-ni, ni + 1), indexing="ij")
    pts = np.column_stack([(c[0] + (i + 0.5 * (j % 2)) * pitch).ravel(), (c[1] + j * row).ravel()])
    tol = CONTACT_TOLERANCE * radius
    obstacle_gap = world.obstacle_clearance(pts) - radius
    ok = (obstacle_gap >= clearance) & (obstacle_gap > tol)
    ok &= world.boundary_clearance(pts) - radius > tol
    pts = pts[ok]
    # nearest first, distances equal up to round-off (12 digits, in units of the pitch: the
    # same order in every unit) tied, then by x and y
    near = np.round(np.linalg.norm(pts - c, axis=1) / pitch, 12)
    order = np.lexsort((pts[:, 1], pts[:, 0], near))
    if len(order) < count:
        raise ConfigError(
            f"robots.count: {count} robots of radius {radius} with clearance {clearance} do not "
            f"fit in the free space (at most {len(order)} on the start lattice)"
        )
    return pts[order[:count]]


def check_positions(world: World, positions: np.ndarray, radius: float) -> None:
    """Raise :class:`ConfigError` if robots touch or overlap each other, an obstacle or the
    domain's boundary: every gap must exceed ``CONTACT_TOLERANCE * radius``. ``positions``
    ``(n, 2)``."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    tol = CONTACT_TOLERANCE * radius
    out = world.boundary_clearance(pos) - radius <= tol
    if np.any(out):
        k = int(np.argmax(out))
        raise ConfigError(
            f"robots.positions[{k}]: robot at {pos[k].tolist()} of radius {radius} touches or "
            f"leaves the boundary of the domain {list(world.domain)}"
        )
    inside = world.obstacle_clearance(pos) - radius <= tol
    if np.any(inside):
        k = int(np.argmax(inside))
        raise ConfigError(
            f"robots.positions[{k}]: robot at {pos[k].tolist()} of radius {radius} touches or "
            "overlaps an obstacle"
        )
    if len(pos) > 1:
        from scipy.spatial import cKDTree

        pairs = cKDTree(pos).query_pairs(2.0 * radius + tol, output_type="ndarray")
        if len(pairs):
            a, b = sorted(int(v) for v in pairs[0])
            raise ConfigError(
                f"robots.positions[{b}]: robots {a} and {b} touch or overlap (centres at most "
                f"2 * radius = {2 * radius} apart)"
            )
