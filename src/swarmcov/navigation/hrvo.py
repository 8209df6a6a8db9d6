"""HRVO navigation (paper Sections 2C and 3C, method notes section 6) with a safety projection.

One call of :meth:`HRVONavigator.step` does, for all robots at once:

1. neighbour search (``scipy.spatial.cKDTree``: the ``max_neighbors`` nearest within
   ``neighbor_distance``);
2. regions: for each neighbour B the HRVO of Snape et al. (combined radius ``R = 2 r + 2 c``, VO
   apex ``v_B``, half-angle ``asin(R / |u|)``, RVO apex ``(v_A + v_B) / 2``, HRVO apex where the
   RVO side on the side of the RVO centre line holding ``v_A`` meets the VO side on the other);
   a pair already closer than ``R`` gets the half-plane ``(v - (v_A + v_B)/2) . u > 0`` as in the
   reference library. Every obstacle (combined radius ``r + r_o + c``) is a VO with apex 0, never
   crowded out by the neighbour limit. Every obstacle segment (an edge of a polygon, wall or map;
   combined radius ``r + c``) is the VO of its capsule with apex 0, bounded by the outer
   tangents (legs) of its end discs, as RVO2 builds it for its obstacle lines; a robot already
   closer than ``r + c`` gets the half-plane that forbids approaching the segment's nearest
   point. Each domain wall forbids ``v . n_out > max(gap, 0) / dt``
   (``gap`` = distance to the wall minus ``r + c``): the wall is not reached within one step.
   Time horizons truncate the robot and obstacle cones (only collisions within the horizon
   count; a truncated segment VO is cut by ``1 / tau`` times its capsule's near boundary, two
   arcs and a face, as in RVO2). A mission's navigator has them by default
   (``navigation.obstacle_horizon_s = 1`` s and a robot horizon of 4 times that,
   ``navigation.robot_horizon_s``); ``inf`` for both, which is also this class's own default
   (``None``), counts every future collision, as in the paper's eq. (11);
3. choice (eq. 18-19): ``v_des`` if free, else the free candidate nearest to it among the
   projections of ``v_des`` on every side, the sides' intersections with the speed circle and
   with each other (the candidate set of the reference HRVO library);
4. fallback (eq. 20-21), when no candidate is free: the admissible velocity minimising
   ``w / tc(v) + |v - v_des|`` over a fixed sample of the speed disc plus ``v_des``;
   ``tc`` is the time to first collision with any region's disc, capsule (or wall);
5. safety projection (:mod:`swarmcov.navigation.safety`): each velocity is scaled down so that no
   two robots come closer than ``2 r``, no robot closer than ``r_o + r`` to an obstacle centre
   or ``r`` to an obstacle segment and no disc leaves the domain, during the whole step. This is
   the guarantee; HRVO alone does not give it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..config.rules import (
    Count,
    HorizonSeconds,
    Natural,
    NonNegativeFloat,
    PositiveFloat,
    check_arguments,
)
from ..errors import ConfigError
from ._kernels import (
    compile_kernel,
    cone_sides,
    csr_from_knn,
    hrvo_apex,
    hrvo_select,
    navigate_step,
)
from .safety import (
    MARGIN_REL,
    MAX_SWEEPS,
    _dot2,
    frame_margin_rel,
    safe_velocities,
    safety_margin,
)
from .segments import obstacle_segments

__all__ = ["HRVONavigator", "HRVOParams", "ROBOT_HORIZON_FACTOR", "hrvo_cone", "fallback_samples"]

#: The robot horizon of a navigation table that sets none, in obstacle horizons.
ROBOT_HORIZON_FACTOR = 4.0


@dataclass(frozen=True)
class HRVOParams:
    """The ``hrvo`` navigator's keys of the ``[navigation]`` table (the table's other keys, the
    speed limit, gain, time step, timeout and arrival distance, are the mission's and serve any
    navigator): ``w``, the weight of ``1 / tc`` in the fallback penalty (eq. 20);
    ``neighbor_distance`` and ``max_neighbors``, which robots count as neighbours (unset: all);
    ``obstacle_horizon_s``, only collisions with obstacles within this time restrict a robot's
    velocity (``inf``: every future collision, the paper's eq. 11, under which a robot can stall
    short of a goal lying in front of an obstacle); ``robot_horizon_s``, likewise for the other
    robots (unset: :data:`ROBOT_HORIZON_FACTOR` times the obstacle horizon, so ``inf`` with the
    paper's, under which a robot can hover short of its goal, held back by the cone of a
    moving robot 6 or 7 radii away)."""

    w: NonNegativeFloat = 1.0
    neighbor_distance: PositiveFloat | None = None
    max_neighbors: Count | None = None
    obstacle_horizon_s: HorizonSeconds = 1.0
    robot_horizon_s: HorizonSeconds | None = None

    @property
    def robot_horizon(self) -> float:
        """The robot horizon in force: ``robot_horizon_s``, or when unset
        :data:`ROBOT_HORIZON_FACTOR` times ``obstacle_horizon_s`` (``inf`` when that is)."""
        if self.robot_horizon_s is not None:
            return float(self.robot_horizon_s)
        return ROBOT_HORIZON_FACTOR * float(self.obstacle_horizon_s)

    def navigator_keywords(self) -> dict[str, Any]:
        """These keys as :class:`HRVONavigator`'s keyword arguments (an infinite horizon is
        ``None``: every future collision counts)."""
        keys = asdict(self)
        horizons = {
            "time_horizon_obstacles": float(keys.pop("obstacle_horizon_s")),
            "time_horizon": self.robot_horizon,
        }
        keys.pop("robot_horizon_s")
        return {**keys, **{k: v if math.isfinite(v) else None for k, v in horizons.items()}}


# HRVO pads every combined radius by this many safety margins, so that the velocities it
# chooses (tangent to its regions) keep more than the margin the safety projection enforces.
_PAD_MARGINS = 4.0


def fallback_samples(count: int) -> np.ndarray:
    """``count`` points spread evenly over the unit disc (Vogel's spiral), ``(count, 2)``.

    The first point is the origin (the always-admissible standstill).
    """
    k = np.arange(count)
    rho = np.sqrt(k / max(count - 1, 1))
    theta = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([rho * np.cos(theta), rho * np.sin(theta)])


def hrvo_cone(
    p_a: np.ndarray, v_a: np.ndarray, p_b: np.ndarray, v_b: np.ndarray, combined_radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """HRVO_{A|B} of two robots farther apart than ``combined_radius``.

    Returns ``(apex, right_side, left_side)``, each ``(2,)``; sides are unit vectors.
    """
    u = np.asarray(p_b, dtype=float) - np.asarray(p_a, dtype=float)
    if float(np.hypot(*u)) <= combined_radius:
        raise ConfigError(
            f"hrvo_cone: robots {float(np.hypot(*u))} apart, need > combined radius "
            f"{combined_radius}"
        )
    compile_kernel(cone_sides)
    compile_kernel(hrvo_apex)
    s1x, s1y, s2x, s2y, sin2 = cone_sides(float(u[0]), float(u[1]), float(combined_radius))
    ax, ay = hrvo_apex(
        float(v_a[0]),
        float(v_a[1]),
        float(v_b[0]),
        float(v_b[1]),
        float(u[0]),
        float(u[1]),
        s1x,
        s1y,
        s2x,
        s2y,
        sin2,
    )
    return np.array([ax, ay]), np.array([s1x, s1y]), np.array([s2x, s2y])


def _shaped_points(name: str, value: Any, n: int | None = None) -> np.ndarray:
    """``value`` as a C-contiguous float ``(n, 2)`` array (shape checked, values not)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and len(arr) != n):
        want = "(n, 2)" if n is None else f"({n}, 2)"
        raise ConfigError(f"{name}: must have shape {want}, got {arr.shape}")
    return arr if arr.flags.c_contiguous else np.ascontiguousarray(arr)


def _as_points(name: str, value: Any, n: int | None = None) -> np.ndarray:
    arr = _shaped_points(name, value, n)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: values must be finite")
    return arr


# Names of the inputs of HRVONavigator.step, in the order of navigate_step's error codes.
_INPUT_NAMES = ("positions", "velocities", "preferred")


class HRVONavigator:
    """Hybrid Reciprocal Velocity Obstacle navigator with an exact safety projection.

    Parameters
    ----------
    radius, clearance:
        Robot radius ``r`` and planning clearance ``c`` (HRVO uses ``R = 2 r + 2 c``; the safety
        projection guarantees ``2 r``).
    v_max, dt:
        Speed limit and time step.
    obstacles:
        ``(m, 3)`` array of ``(x, y, radius)``.
    segments:
        ``(ms, 4)`` array of obstacle segments ``(x0, y0, x1, y1)``: the edges of polygonal
        obstacles (:func:`~swarmcov.navigation.segments.obstacle_segments`).
    domain:
        ``(xmin, xmax, ymin, ymax)`` the discs must stay inside, or ``None`` (unbounded).
    neighbor_distance:
        Only robots closer than this are neighbours; ``None`` means unlimited.
    max_neighbors:
        At most this many nearest neighbours; ``None`` means all within ``neighbor_distance``.
    w:
        Weight of ``1 / tc`` in the fallback penalty (eq. 20).
    samples:
        Number of sampled velocities of the fallback.
    time_horizon, time_horizon_obstacles:
        Only collisions with robots / obstacles within this time count (truncated cones);
        ``None`` (the paper's reading, eq. 11: any ``t > 0``) counts every future collision.
        With ``None`` a goal lying in front of an obstacle or a parked robot (inside its
        cone) is only reached by detours; a finite horizon lets robots drive up to it. The
        circle benchmark runs best with ``None`` (it is tuned for it).
    origin:
        ``(x0, y0)`` or ``None``. When given, ``obstacles``, ``segments`` and ``domain`` are in
        world coordinates and the navigator works relative to ``origin``: it keeps them
        translated by ``-origin`` (:attr:`obstacles`, :attr:`segments` and :attr:`domain` hold
        them so), and :meth:`step` takes positions relative to ``origin``. Far from 0 (a domain
        at ``1e8``) world coordinates are spaced ``1.5e-8`` apart, while positions relative to
        the domain's corner keep their precision; the safety margin is then raised to cover the
        rounding to world coordinates (:func:`~swarmcov.navigation.safety.frame_margin_rel`).
    """

    Params = HRVOParams

    @check_arguments
    def __init__(
        self,
        *,
        radius: PositiveFloat,
        clearance: NonNegativeFloat = 0.0,
        v_max: PositiveFloat,
        dt: PositiveFloat,
        obstacles: Any = None,
        segments: Any = None,
        domain: tuple[float, float, float, float] | None = None,
        neighbor_distance: PositiveFloat | None = None,
        max_neighbors: Natural | None = None,
        w: NonNegativeFloat = 1.0,
        samples: Count = 128,
        time_horizon: PositiveFloat | None = None,
        time_horizon_obstacles: PositiveFloat | None = None,
        origin: Any = None,
    ) -> None:
        self.radius, self.clearance = float(radius), float(clearance)
        self.v_max, self.dt, self.w = float(v_max), float(dt), float(w)
        obs = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, dtype=float)
        if obs.size == 0:
            obs = np.zeros((0, 3))
        if obs.ndim != 2 or obs.shape[1] != 3 or not np.all(np.isfinite(obs)):
            raise ConfigError(f"obstacles: must be finite (m, 3) [x, y, radius], got {obs.shape}")
        if np.any(obs[:, 2] <= 0):
            raise ConfigError("obstacles: every radius must be > 0")
        self.obstacles = np.ascontiguousarray(obs)
        seg = np.zeros((0, 4)) if segments is None else np.asarray(segments, dtype=float)
        if seg.size == 0:
            seg = np.zeros((0, 4))
        if seg.ndim != 2 or seg.shape[1] != 4 or not np.all(np.isfinite(seg)):
            raise ConfigError(
                f"segments: must be finite (m, 4) [x0, y0, x1, y1], got shape {seg.shape}"
            )
        self.segments = np.ascontiguousarray(seg)
        if domain is not None:
            dom = tuple(float(x) for x in domain)
            if len(dom) != 4 or not all(math.isfinite(x) for x in dom):
                raise ConfigError(f"domain: must be finite (xmin, xmax, ymin, ymax), got {domain}")
            if not (dom[1] - dom[0] > 2 * self.radius and dom[3] - dom[2] > 2 * self.radius):
                raise ConfigError(f"domain: must be wider and taller than a robot, got {domain}")
            self.domain: tuple[float, float, float, float] | None = dom  # type: ignore[assignment]
        else:
            self.domain = None
        self.neighbor_distance = neighbor_distance
        self.max_neighbors = max_neighbors
        self.samples = samples
        self.time_horizon = time_horizon
        self.time_horizon_obstacles = time_horizon_obstacles
        self._samples = fallback_samples(self.samples)
        self.origin: np.ndarray | None = None
        self._margin_rel = MARGIN_REL
        if origin is not None:
            self._to_frame(origin)
        self._dom_arr = np.zeros(4) if self.domain is None else np.array(self.domain)
        self._tau_r = math.inf if self.time_horizon is None else self.time_horizon
        self._tau_o = (
            math.inf if self.time_horizon_obstacles is None else self.time_horizon_obstacles
        )
        self._dist = math.inf if self.neighbor_distance is None else self.neighbor_distance
        self._kmax = -1 if self.max_neighbors is None else self.max_neighbors
        self.fallback_count_ = 0

    @classmethod
    def from_config(cls, config: Any, world: Any) -> HRVONavigator:
        """The registry's factory (``navigation.navigator = "hrvo"``): the robots' radius and
        clearance, the mission's speed limit and time step, the world's obstacles and edges
        relative to the domain's corner, and the ``[navigation]`` table's :class:`HRVOParams`."""
        nc, rc = config.navigation, config.robots
        return cls(
            radius=rc.radius,
            clearance=rc.clearance,
            v_max=nc.v_max,
            dt=nc.dt,
            obstacles=world.obstacles,
            segments=obstacle_segments(world),
            domain=world.domain,
            origin=(world.domain[0], world.domain[2]),
            **HRVOParams(**nc.params).navigator_keywords(),
        )

    def _to_frame(self, origin: Any) -> None:
        """Keep the obstacles, segments and domain relative to ``origin`` (see the class)."""
        o = np.asarray(origin, dtype=float)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise ConfigError(f"origin: must be a finite [x, y], got {origin!r}")
        world_scale = float(np.max(np.abs(o)))
        obs = self.obstacles.copy()
        obs[:, :2] -= o
        seg = self.segments.copy()
        seg[:, 0:2] -= o
        seg[:, 2:4] -= o
        self.obstacles, self.segments = obs, seg
        local: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        if self.domain is not None:
            world_scale = max(world_scale, *(abs(x) for x in self.domain))
            x0, x1, y0, y1 = self.domain
            ox, oy = float(o[0]), float(o[1])
            local = self.domain = (x0 - ox, x1 - ox, y0 - oy, y1 - oy)
        self._margin_rel = frame_margin_rel(self.radius, local, world_scale)
        self.origin = o

    # ----------------------------------------------------------------- neighbours
    def _neighbors(self, tree: cKDTree, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CSR ``(indptr (n+1,), indices)`` of each robot's neighbours."""
        n = len(p)
        dist = math.inf if self.neighbor_distance is None else self.neighbor_distance
        if n < 2 or self.max_neighbors == 0:
            return np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if self.max_neighbors is not None and self.max_neighbors < n - 1:
            _, idx = tree.query(p, k=self.max_neighbors + 1, distance_upper_bound=dist)
            compile_kernel(csr_from_knn)
            return csr_from_knn(np.ascontiguousarray(idx, dtype=np.int64))
        elif math.isinf(dist):
            full = np.broadcast_to(np.arange(n), (n, n))
            keep = ~np.eye(n, dtype=bool)
            counts = np.full(n, n - 1)
            indices = full[keep]
        else:
            pairs = tree.query_pairs(dist, output_type="ndarray")
            both = np.concatenate([pairs, pairs[:, ::-1]]) if len(pairs) else pairs
            order = np.lexsort((both[:, 1], both[:, 0])) if len(both) else np.zeros(0, int)
            both = both[order]
            counts = np.bincount(both[:, 0], minlength=n) if len(both) else np.zeros(n, int)
            indices = both[:, 1] if len(both) else np.zeros(0, int)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=indptr[1:])
        return indptr, np.ascontiguousarray(indices, dtype=np.int64)

    # ----------------------------------------------------------------------- step
    def _inputs(
        self, positions: Any, velocities: Any, preferred: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = _as_points("positions", positions)
        n = len(p)
        return p, _as_points("velocities", velocities, n), _as_points("preferred", preferred, n)

    def step(self, positions: Any, velocities: Any, preferred: Any) -> np.ndarray:
        """New velocities ``(n, 2)`` for robots at ``positions`` ``(n, 2)`` (relative to
        :attr:`origin` when it is set) moving at ``velocities`` ``(n, 2)`` and wishing
        ``preferred`` ``(n, 2)``.

        If ``positions`` is a safe state, ``positions + dt * result`` is safe too and every
        result speed is at most ``v_max``. One compiled call does the whole step (grid
        neighbour search, HRVO, safety projection); it computes what :meth:`step_reference`
        computes.
        """
        p = _shaped_points("positions", positions)
        n = len(p)
        v = _shaped_points("velocities", velocities, n)
        pref = _shaped_points("preferred", preferred, n)
        out = np.empty_like(p)
        compile_kernel(navigate_step)
        fallbacks = navigate_step(
            p,
            v,
            pref,
            self.obstacles,
            self.segments,
            self._dom_arr,
            self.domain is not None,
            self.radius,
            self.clearance,
            _PAD_MARGINS,
            self._margin_rel,
            self.v_max,
            self.dt,
            self.w,
            self._samples,
            self._tau_r,
            self._tau_o,
            self._dist,
            self._kmax,
            MAX_SWEEPS,
            out,
        )
        if fallbacks < 0:  # the kernel checks the values: -1 - index of the non-finite input
            raise ConfigError(f"{_INPUT_NAMES[-1 - fallbacks]}: values must be finite")
        self.fallback_count_ = fallbacks
        return out

    def step_reference(self, positions: Any, velocities: Any, preferred: Any) -> np.ndarray:
        """:meth:`step` by separate stages: ``cKDTree`` neighbour search, HRVO choice,
        :func:`~swarmcov.navigation.safety.safe_velocities` (the tested reference)."""
        p, v, pref = self._inputs(positions, velocities, preferred)
        v = _clip_speed(v, self.v_max)
        pref = _clip_speed(pref, self.v_max)
        if len(p) == 0:
            return np.zeros((0, 2))
        tree = cKDTree(p)
        indptr, indices = self._neighbors(tree, p)
        compile_kernel(hrvo_select)
        chosen, fell_back = hrvo_select(
            p,
            v,
            pref,
            indptr,
            indices,
            self.obstacles,
            self.segments,
            self._dom_arr,
            self.domain is not None,
            self.radius,
            self.clearance,
            _PAD_MARGINS * safety_margin(p, self.radius, self.domain, self._margin_rel),
            self.v_max,
            self.dt,
            self.w,
            self._samples,
            self._tau_r,
            self._tau_o,
        )
        self.fallback_count_ = int(np.count_nonzero(fell_back))
        chosen[~np.all(np.isfinite(chosen), axis=1)] = 0.0
        chosen = _clip_speed(chosen, self.v_max)
        return safe_velocities(
            p,
            chosen,
            radius=self.radius,
            dt=self.dt,
            obstacles=self.obstacles,
            domain=self.domain,
            tree=tree,
            segments=self.segments,
            margin_rel=self._margin_rel,
        )


def _clip_speed(v: np.ndarray, vmax: float) -> np.ndarray:
    speed = np.sqrt(_dot2(v, v))  # x * x + y * y as the kernels round it
    over = speed > vmax
    if not np.any(over):
        return v
    out = v.copy()
    out[over] *= (vmax / speed[over])[:, None]
    return out
