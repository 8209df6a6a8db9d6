"""How a mission starts: its world, the robots' start positions and the swarm's space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ..config import Config
from ..errors import ConfigError
from ..world import World, check_positions, pack_positions

__all__ = ["Space", "build_world", "grown_obstacles", "start_positions"]


def build_world(config: Config) -> World:
    """The world of ``config``: domain, grid and obstacles of every kind."""
    return World.from_config(config.world)


def grown_obstacles(world: World, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The obstacles of ``world`` grown by ``margin``, exactly, as a navigator's circles
    ``(k, 3)`` and segments ``(m, 4)``: the world's circles with ``margin`` added to their
    radii and a circle of radius ``margin`` at every vertex of the obstacle edges
    (:func:`~swarmcov.navigation.obstacle_segments`), the edges moved ``margin`` out of their
    obstacle, and the domain's boundary moved ``margin`` in. A point is ``d >= 0`` from these
    exactly when it is ``d + margin`` from the world's obstacles and boundary (the grown
    obstacles are the Minkowski sum of the obstacles and a disc of radius ``margin``): a robot
    of radius ``r`` that keeps ``r`` from them keeps ``r + margin`` from the world."""
    from ..navigation import obstacle_segments

    circles = np.array(world.obstacles, dtype=float).reshape(-1, 3)
    circles[:, 2] += margin
    edges = np.array(obstacle_segments(world), dtype=float).reshape(-1, 4)
    x0, x1, y0, y1 = world.domain
    moved = np.zeros((0, 4))
    corners = np.zeros((0, 3))
    if len(edges):
        d = edges[:, 2:] - edges[:, :2]
        n = np.column_stack([d[:, 1], -d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
        mid = 0.5 * (edges[:, :2] + edges[:, 2:])
        probe = mid + n * (1e-6 * min(x1 - x0, y1 - y0))
        inside = shapely.contains_xy(world.geometry, probe[:, 0], probe[:, 1])
        n[inside] *= -1.0  # out of the obstacle
        moved = edges + margin * np.hstack([n, n])
        ends = np.unique(np.vstack([edges[:, :2], edges[:, 2:]]), axis=0)
        corners = np.column_stack([ends, np.full(len(ends), float(margin))])
    a, b, c, e = x0 + margin, x1 - margin, y0 + margin, y1 - margin
    inner = np.array([[a, c, b, c], [b, c, b, e], [b, e, a, e], [a, e, a, c]], dtype=float)
    return np.vstack([circles, corners]), np.vstack([moved, inner])


def start_positions(config: Config, world: World) -> np.ndarray:
    """The robots' start positions ``(n, 2)``, validated (``start = "file"``: read from
    ``robots.positions_file``, whose number of positions must equal ``robots.count``)."""
    rc = config.robots
    if rc.start == "positions":
        pos = np.asarray(rc.positions, dtype=float).reshape(-1, 2)
    elif rc.start == "file":
        from ..field.coverage_control import read_positions

        if rc.positions_file is None:
            raise ConfigError("robots.positions_file: required with robots.start = 'file'")
        pos = read_positions(rc.positions_file, "robots.positions_file")
        if len(pos) != rc.count:
            raise ConfigError(
                f"robots.count: must equal the number of positions in robots.positions_file "
                f"{rc.positions_file} ({len(pos)}), got {rc.count}"
            )
    else:
        center = None if rc.center is None else np.asarray(rc.center, dtype=float)
        pos = pack_positions(world, rc.count, rc.radius, rc.clearance, center)
    try:
        check_positions(world, pos, rc.radius)
    except ConfigError as exc:
        if rc.start != "file":
            raise
        where = f"robots.positions_file: {rc.positions_file}: position "
        raise ConfigError(str(exc).replace("robots.positions", where, 1)) from None
    return pos


@dataclass(frozen=True)
class Space:
    """The swarm's space: ``components (ny, nx)`` int (the planner's, 0 unreachable),
    ``reachable`` bool (reachable cells of the components the robots start in: a pocket cut off
    by obstacles can be neither explored nor exploited, and its prior variance would otherwise
    block the variance threshold forever) and ``reachable_free`` (reachable and free)."""

    components: np.ndarray
    reachable: np.ndarray
    reachable_free: np.ndarray
