"""How a mission starts: its world, the robots' start positions and the swarm's space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..world import World, check_positions, pack_positions

__all__ = ["Space", "build_world", "start_positions"]


def build_world(config: Config) -> World:
    """The world of ``config``: domain, grid and obstacles of every kind."""
    return World.from_config(config.world)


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
