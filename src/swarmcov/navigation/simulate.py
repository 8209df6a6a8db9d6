"""Navigation-only simulation: robots drive from starts to goals with the HRVO navigator.

Presets (:mod:`swarmcov.navigation.presets`): ``circle``, the HRVO literature benchmark, and
``blocks``, RVO2's Blocks example (100 robots around four square obstacles).

TOML file
---------
Every key is optional except ``robots.starts`` and ``robots.goals``; an unknown key is an error::

    [robots]
    starts = [[0.1, 0.1], [0.9, 0.9]]   # (n, 2)
    goals = [[0.9, 0.9], [0.1, 0.1]]    # (n, 2)
    radius = 0.02
    clearance = 0.01
    v_pref = 0.2                        # preferred speed
    v_max = 0.2

    [navigation]
    dt = 0.05
    neighbor_distance = 0.5             # omit for unlimited
    max_neighbors = 10                  # omit for all
    goal_radius = 0.01
    max_steps = 2000
    preferred = "constant"              # or "proportional": -k_prop (p - goal), clipped
    k_prop = 3.0
    w = 1.0
    time_horizon = 0.5                  # omit: every future collision counts (paper)
    time_horizon_obstacles = 0.5        # omit: likewise for obstacles
    unstick = true                      # a held robot sidesteps (see Sidestep)

    [world]
    domain = [0.0, 1.0, 0.0, 1.0]       # omit for unbounded
    obstacles = [[0.5, 0.5, 0.1]]       # (m, 3) of x, y, radius
    polygons = [[[0.2, 0.2], [0.3, 0.2], [0.3, 0.3]]]   # each (k, 2) of vertices in order
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .. import __version__
from ..config.resources import check_navigation
from ..config.toml import check_regular_file, load_toml, read_text
from ..errors import ConfigError
from ..io import atomic_output_dir, write_json
from ..world.shapes import ObstacleSet, shapes_geometry
from .hrvo import HRVONavigator
from .schema import PREFERRED_RULES, validate_navigation
from .segments import geometry_segments

__all__ = [
    "PREFERRED_RULES",
    "NavigationResult",
    "NavigationSpec",
    "Sidestep",
    "load_navigation",
    "preferred_velocities",
    "simulate",
]


#: The arguments of :class:`HRVONavigator` a navigation run gives (the rest keep their defaults).
_NAVIGATOR_KEYS = (
    "radius",
    "clearance",
    "v_max",
    "dt",
    "obstacles",
    "segments",
    "domain",
    "neighbor_distance",
    "max_neighbors",
    "w",
    "time_horizon",
    "time_horizon_obstacles",
)


def _plain(value: Any) -> Any:
    """Arrays as nested lists, for validation."""
    return value.tolist() if isinstance(value, np.ndarray) else value


@dataclass(frozen=True, eq=False)
class NavigationSpec:
    """A navigation run. Arrays: ``starts``, ``goals`` ``(n, 2)``; ``obstacles`` ``(m, 3)``;
    ``polygons`` a tuple of ``(k, 2)`` vertex arrays (their edges are the navigator's obstacle
    segments, :attr:`segments` ``(ms, 4)``)."""

    starts: np.ndarray
    goals: np.ndarray
    radius: float = 1.5
    clearance: float = 0.0
    v_pref: float = 1.0
    v_max: float = 2.0
    dt: float = 0.25
    neighbor_distance: float | None = 15.0
    max_neighbors: int | None = 10
    goal_radius: float = 1.5
    max_steps: int = 1000
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    polygons: Any = ()
    domain: tuple[float, float, float, float] | None = None
    preferred: str = "constant"
    k_prop: float = 3.0
    w: float = 1.0
    time_horizon: float | None = None
    time_horizon_obstacles: float | None = None
    unstick: bool = True
    name: str = "custom"

    def __post_init__(self) -> None:
        v = validate_navigation(
            {
                "robots": {k: _plain(getattr(self, k)) for k in _TOML_KEYS["robots"]},
                "navigation": {k: _plain(getattr(self, k)) for k in _TOML_KEYS["navigation"]},
                "world": {k: _plain(getattr(self, k)) for k in _TOML_KEYS["world"]},
            }
        )
        for key, value in (*v["robots"].items(), *v["navigation"].items()):
            if key not in ("starts", "goals"):
                object.__setattr__(self, key, value)
        starts = np.array(v["robots"]["starts"], dtype=float).reshape(-1, 2)
        goals = np.array(v["robots"]["goals"], dtype=float).reshape(-1, 2)
        obstacles = np.array(v["world"]["obstacles"], dtype=float).reshape(-1, 3)
        obstacles.setflags(write=False)
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "domain", v["world"]["domain"])
        polygons = tuple(np.array(q, dtype=float) for q in v["world"]["polygons"])
        for q in polygons:
            q.setflags(write=False)
        object.__setattr__(self, "polygons", polygons)
        r = self.radius
        for key, pts in (("robots.starts", starts), ("robots.goals", goals)):
            if len(self.obstacles):
                d = np.linalg.norm(pts[:, None, :] - self.obstacles[None, :, :2], axis=2)
                bad = np.argwhere(d < self.obstacles[None, :, 2] + r)
                if len(bad):
                    i, o = bad[0]
                    raise ConfigError(f"{key}[{i}]: robot disc overlaps obstacle {o}")
            if self.geometry is not None:
                inside = np.flatnonzero(self.obstacle_set.shape_clearance(pts) < r)
                if len(inside):
                    raise ConfigError(f"{key}[{inside[0]}]: robot disc overlaps a polygon")
            if self.domain is not None:
                xmin, xmax, ymin, ymax = self.domain
                inside = (
                    (pts[:, 0] - r >= xmin)
                    & (pts[:, 0] + r <= xmax)
                    & (pts[:, 1] - r >= ymin)
                    & (pts[:, 1] + r <= ymax)
                )
                if not np.all(inside):
                    i = int(np.argmin(inside))
                    raise ConfigError(f"{key}[{i}]: robot disc leaves the domain {self.domain}")
        if len(starts) > 1:
            dist, idx = cKDTree(starts).query(starts, k=2)
            if np.min(dist[:, 1]) < 2 * r:
                a = int(np.argmin(dist[:, 1]))
                # the other robot of the pair (a duplicate may list the robot itself second)
                b = int(idx[a, 1]) if int(idx[a, 1]) != a else int(idx[a, 0])
                i, j = max(a, b), min(a, b)  # the later robot overlaps the earlier one
                raise ConfigError(
                    f"robots.starts[{i}]: overlaps robot {j} "
                    f"(centres {dist[a, 1]:.6g} apart, need >= 2 * radius = {2 * r})"
                )
        starts.setflags(write=False)
        goals.setflags(write=False)
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "goals", goals)

    @property
    def robots(self) -> int:
        return len(self.starts)

    @property
    def geometry(self) -> Any:
        """The union of the polygons (a shapely geometry), or ``None``."""
        if "_geometry" not in self.__dict__:
            object.__setattr__(self, "_geometry", shapes_geometry(self.polygons))
        return self.__dict__["_geometry"]

    @property
    def obstacle_set(self) -> ObstacleSet:
        """Circles and polygons with exact signed distances."""
        if "_obstacle_set" not in self.__dict__:
            object.__setattr__(self, "_obstacle_set", ObstacleSet(self.obstacles, self.geometry))
        return self.__dict__["_obstacle_set"]

    @property
    def segments(self) -> np.ndarray:
        """The polygons' edges ``(ms, 4)`` (within the domain, when there is one)."""
        return geometry_segments(self.geometry, self.domain)

    def navigator(self) -> HRVONavigator:
        """The run's navigator: every argument of :class:`HRVONavigator` that is a key of the
        run (the spec's fields and :attr:`segments` share the navigator's names)."""
        return HRVONavigator(**{k: getattr(self, k) for k in _NAVIGATOR_KEYS})

    def parameters(self) -> dict[str, Any]:
        """Scalar parameters, JSON-friendly (for provenance)."""
        return {
            "name": self.name,
            "robots": self.robots,
            "radius": self.radius,
            "clearance": self.clearance,
            "v_pref": self.v_pref,
            "v_max": self.v_max,
            "dt": self.dt,
            "neighbor_distance": self.neighbor_distance,
            "max_neighbors": self.max_neighbors,
            "goal_radius": self.goal_radius,
            "max_steps": self.max_steps,
            "obstacles": self.obstacles.tolist(),
            "polygons": [q.tolist() for q in self.polygons],
            "domain": None if self.domain is None else list(self.domain),
            "preferred": self.preferred,
            "k_prop": self.k_prop,
            "w": self.w,
            "time_horizon": self.time_horizon,
            "time_horizon_obstacles": self.time_horizon_obstacles,
            "unstick": self.unstick,
        }


def preferred_velocities(spec: NavigationSpec, positions: np.ndarray) -> np.ndarray:
    """Preferred velocities ``(n, 2)`` toward the goals by ``spec.preferred``.

    ``constant``: speed ``v_pref`` toward the goal, ``(goal - p) / dt`` when closer than one step.
    ``proportional`` (paper eq. 16): ``-k_prop (p - goal)``, clipped to ``v_pref``.
    """
    to_goal = spec.goals - positions
    dist = np.sqrt(np.einsum("ij,ij->i", to_goal, to_goal))
    if spec.preferred == "constant":
        with np.errstate(divide="ignore", invalid="ignore"):
            far = spec.v_pref * to_goal / dist[:, None]
        near = dist <= spec.v_pref * spec.dt
        return np.where(near[:, None], to_goal / spec.dt, far)
    v = spec.k_prop * to_goal
    speed = spec.k_prop * dist
    over = speed > spec.v_pref
    v[over] *= (spec.v_pref / speed[over])[:, None]
    return v


class Sidestep:
    """The deadlock breaker of a navigation run (``navigation.unstick``, on by default).

    Every :data:`CHECK_STEPS` steps, a robot short of its goal (farther than ``goal_radius``)
    that moved less than :data:`HELD_FRACTION` of the way its preferred velocity (toward its
    goal, now) would have taken it over those steps is held;
    for the next :data:`CHECK_STEPS` steps its preferred velocity is turned 90 degrees clockwise
    (to its right), and then toward its goal again.

    Without it, straight-to-goal preferred velocities meet two deadlocks HRVO cannot leave: a
    robot pressed against a wall square to its goal direction (no tangential component to slide
    along), and two robots meeting head on along a wall (each one's admissible velocities are
    the quarter plane away from the other and from the wall, whose point nearest to its
    preferred velocity is zero). Which runs meet them depends on the last bits of the
    arithmetic, so on the CPU: RVO2's examples perturb the preferred velocities at random for the
    same reason. Turning to the right is deterministic and breaks both: the robot slides along
    the wall, and of two robots head on each yields to its own right, so they pass. A robot that
    moves is never turned, so runs without a deadlock are unchanged.
    """

    #: Steps between two checks, and the length of a turn.
    CHECK_STEPS = 5
    #: A robot is held when it moved less than this fraction of its preferred speed's way.
    HELD_FRACTION = 0.1

    def __init__(self, spec: NavigationSpec, positions: np.ndarray) -> None:
        self.spec = spec
        self.mark = np.array(positions, dtype=float)
        self.turned = np.zeros(len(self.mark), dtype=bool)
        self.steps = 0

    def preferred(self, preferred: np.ndarray) -> np.ndarray:
        """``preferred`` with the held robots' velocities turned to their right."""
        if not self.turned.any():
            return preferred
        out = preferred.copy()
        out[self.turned, 0] = preferred[self.turned, 1]
        out[self.turned, 1] = -preferred[self.turned, 0]
        return out

    def stepped(self, positions: np.ndarray) -> None:
        """Count a step taken to ``positions``; every :data:`CHECK_STEPS` steps, find the held."""
        self.steps += 1
        if self.steps % self.CHECK_STEPS:
            return
        spec = self.spec
        moved = np.linalg.norm(positions - self.mark, axis=1)
        away = np.linalg.norm(positions - spec.goals, axis=1) > spec.goal_radius
        speed = np.linalg.norm(preferred_velocities(spec, positions), axis=1)
        self.turned = away & (moved < self.HELD_FRACTION * speed * spec.dt * self.CHECK_STEPS)
        self.mark = np.array(positions, dtype=float)


_TOML_KEYS = {
    "robots": {"starts", "goals", "radius", "clearance", "v_pref", "v_max"},
    "navigation": {
        "dt",
        "neighbor_distance",
        "max_neighbors",
        "goal_radius",
        "max_steps",
        "preferred",
        "k_prop",
        "w",
        "time_horizon",
        "time_horizon_obstacles",
        "unstick",
    },
    "world": {"domain", "obstacles", "polygons"},
}


def _spec_from_toml(path: Path) -> NavigationSpec:
    data = load_toml(read_text(path, "navigation file"), source=str(path))
    tables = validate_navigation(data)
    kwargs: dict[str, Any] = {}
    for section in _TOML_KEYS:
        kwargs.update(tables[section])
    return NavigationSpec(**kwargs, name=path.stem)


def load_navigation(name_or_path: str | Path, robots: int | None = None) -> NavigationSpec:
    """A preset by name (``robots`` overrides its robot count) or a TOML file by path."""
    from .presets import PRESETS

    key = str(name_or_path)
    if key in PRESETS:
        return PRESETS[key]() if robots is None else PRESETS[key](robots=robots)
    path = check_regular_file(key, "navigation file", "navigation")
    if path.is_dir():
        raise ConfigError(f"navigation: {key} is a directory, not a navigation file")
    if not path.is_file():
        raise ConfigError(
            f"navigation: {key!r} is neither a preset ({', '.join(PRESETS)}) nor a file"
        )
    spec = _spec_from_toml(path)
    if robots is not None and robots != spec.robots:
        raise ConfigError(
            f"robots: the file {path} defines {spec.robots} robots; --robots only resizes presets"
        )
    check_navigation(spec.robots, spec.max_steps, spec.max_neighbors)
    return spec


@dataclass(frozen=True, eq=False)
class NavigationResult:
    """Outcome of :func:`simulate`. ``positions`` ``(steps + 1, n, 2)``, ``time`` ``(steps + 1,)``.

    Clearances are minima over all recorded states: ``min_robot_clearance`` of
    ``|p_i - p_j| - 2 r`` (``None`` for one robot), ``min_obstacle_clearance`` of the distance
    to obstacle surfaces and domain walls minus ``r`` (``None`` when there are neither).
    """

    spec: NavigationSpec
    positions: np.ndarray
    time: np.ndarray
    all_arrived: bool
    min_robot_clearance: float | None
    min_obstacle_clearance: float | None
    path_ratio: float | None
    wall_time_s: float
    median_step_ms: float | None
    fallback_steps: int

    @property
    def steps(self) -> int:
        return len(self.time) - 1

    def summary(self) -> dict[str, Any]:
        return {
            "robots": self.spec.robots,
            "steps": self.steps,
            "all_arrived": self.all_arrived,
            "min_robot_clearance": self.min_robot_clearance,
            "min_obstacle_clearance": self.min_obstacle_clearance,
            "path_ratio": self.path_ratio,
            "wall_time_s": self.wall_time_s,
            "median_step_ms": self.median_step_ms,
            "simulated_time_s": float(self.time[-1]),
            "fallback_robot_steps": self.fallback_steps,
            "swarmcov_version": __version__,
            "parameters": self.spec.parameters(),
        }

    def save(self, out_dir: str | Path) -> Path:
        """Write ``summary.json`` and ``trajectory.npz`` (positions, time) into a new directory,
        atomically. Returns the directory."""
        with atomic_output_dir(out_dir) as tmp:
            write_json(tmp / "summary.json", self.summary())
            np.savez_compressed(tmp / "trajectory.npz", positions=self.positions, time=self.time)
        return Path(out_dir)


def _static_clearance(spec: NavigationSpec, p: np.ndarray) -> float:
    best = math.inf
    if len(spec.obstacles):
        d = np.linalg.norm(p[:, None, :] - spec.obstacles[None, :, :2], axis=2)
        best = float(np.min(d - spec.obstacles[None, :, 2])) - spec.radius
    if spec.geometry is not None:
        best = min(best, float(np.min(spec.obstacle_set.shape_clearance(p))) - spec.radius)
    if spec.domain is not None:
        xmin, xmax, ymin, ymax = spec.domain
        wall = np.min(
            np.column_stack([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]])
        )
        best = min(best, float(wall) - spec.radius)
    return best


def simulate(
    spec: NavigationSpec, progress: Callable[[int], object] | None = None
) -> NavigationResult:
    """Run ``spec`` until every robot is within ``goal_radius`` of its goal or ``max_steps``.

    ``progress(1)`` is called after every step when given (the number of steps just done, so
    a ``tqdm`` bar's ``update`` can be passed directly; the total is ``spec.max_steps``).
    """
    check_navigation(spec.robots, spec.max_steps, spec.max_neighbors)  # refused before a step
    nav = spec.navigator()
    n = spec.robots
    pos = np.array(spec.starts, dtype=float)
    vel = np.zeros_like(pos)
    frames = [pos.copy()]
    step_s: list[float] = []
    min_rr = math.inf
    min_ob = math.inf
    fallbacks = 0
    goal_r2 = spec.goal_radius**2

    def record(p: np.ndarray) -> None:
        nonlocal min_rr, min_ob
        if n > 1:
            d, _ = cKDTree(p).query(p, k=2)
            min_rr = min(min_rr, float(np.min(d[:, 1])) - 2 * spec.radius)
        min_ob = min(min_ob, _static_clearance(spec, p))

    def arrived(p: np.ndarray) -> bool:
        diff = p - spec.goals
        return bool(np.all(np.einsum("ij,ij->i", diff, diff) <= goal_r2))

    record(pos)
    t_start = time.perf_counter()
    done = arrived(pos)
    sidestep = Sidestep(spec, pos) if spec.unstick else None
    while not done and len(frames) <= spec.max_steps:
        pref = preferred_velocities(spec, pos)
        if sidestep is not None:
            pref = sidestep.preferred(pref)
        t0 = time.perf_counter()
        vel = nav.step(pos, vel, pref)
        step_s.append(time.perf_counter() - t0)
        fallbacks += nav.fallback_count_
        pos = pos + spec.dt * vel
        if sidestep is not None:
            sidestep.stepped(pos)
        frames.append(pos)
        record(pos)
        done = arrived(pos)
        if progress is not None:
            progress(1)
    wall = time.perf_counter() - t_start
    positions = np.stack(frames)
    steps = len(frames) - 1
    seg = np.linalg.norm(np.diff(positions, axis=0), axis=2).sum()
    straight = float(np.linalg.norm(spec.goals - spec.starts, axis=1).sum())
    return NavigationResult(
        spec=spec,
        positions=positions,
        time=spec.dt * np.arange(steps + 1),
        all_arrived=done,
        min_robot_clearance=min_rr if math.isfinite(min_rr) else None,
        min_obstacle_clearance=min_ob if math.isfinite(min_ob) else None,
        path_ratio=float(seg / straight) if straight > 0 else None,
        wall_time_s=wall,
        median_step_ms=float(np.median(step_s[1:]) * 1e3) if len(step_s) > 1 else None,
        fallback_steps=fallbacks,
    )
