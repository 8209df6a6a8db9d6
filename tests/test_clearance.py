"""The configured clearance to obstacles is a hard margin, in a deadlock's squeeze too.

A deadlock (two robots at an office door, each ``r + c`` from a jamb and ``2 (r + c)`` from the
other) is freed by a few steps of a navigator without the clearance between robots
(``Mission._squeezer``); that navigator steers ``r + c`` clear of the obstacles and the
domain's boundary on the world's obstacles grown by ``c``
(:func:`swarmcov.mission.setup.grown_obstacles`), and its steps are scaled to keep that margin
hard. The clearances are recomputed here from the trajectory with shapely's distances, not read
from the recorder.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import swarmcov
from swarmcov.world import World

#: Rounding allowed below the clearance: the safety projection adds its own margin (1e-9 of the
#: world's 20 m scale) on top of every constraint and the grown obstacles' edges are moved in
#: float64 (about 1e-15 m here); 1e-9 m is far below the 0.053 m lost by the squeeze that
#: dropped the clearance to obstacles too (0.0966 m from the walls, 0.15 m configured).
TOL = 1e-9


def _obstacle_gaps(world: World, positions: np.ndarray, radius: float) -> np.ndarray:
    """Each disc's gap to the nearest obstacle or the domain's boundary, by shapely."""
    pts = positions.reshape(-1, 2)
    gap = np.full(len(pts), np.inf)
    if world.geometry is not None:
        gap = shapely.distance(world.geometry, shapely.points(pts))
    for x, y, r in world.obstacles:
        gap = np.minimum(gap, np.hypot(pts[:, 0] - x, pts[:, 1] - y) - r)
    x0, x1, y0, y1 = world.domain
    edge = np.min([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]], axis=0)
    return np.minimum(gap, edge) - radius


def test_office_keeps_the_clearance_to_the_walls():
    """The office preset's deadlock at its doors in its first iteration (two robots at each
    door of the corridor) is squeezed through without a stalled step and without any robot
    coming closer to a wall than ``robots.clearance`` (the squeeze without the clearance to
    obstacles came to 0.0966 m of the walls, with 0.15 m configured)."""
    config = swarmcov.apply_overrides(swarmcov.load_scenario("office"), ["iterations=2"])
    result = swarmcov.run(config, seed=0)
    rc = config.robots
    gaps = _obstacle_gaps(result.world, result.positions, rc.radius)
    assert gaps.min() >= rc.clearance - TOL
    summary = result.summary()
    assert summary["min_obstacle_clearance"] == pytest.approx(gaps.min(), abs=1e-12)
    assert summary["collisions"] == 0
    assert summary["stalled_steps"] == 0


def _feature_gaps(circles: np.ndarray, segments: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Each point's distance to the nearest circle ``(x, y, radius)`` or segment, by shapely."""
    lines = shapely.linestrings(segments.reshape(-1, 2, 2))
    gap = shapely.distance(shapely.multilinestrings(lines), shapely.points(pts))
    for x, y, r in circles:
        gap = np.minimum(gap, np.hypot(pts[:, 0] - x, pts[:, 1] - y) - r)
    return gap


@pytest.mark.parametrize("preset", ["office", "maze", "scenario2", "warehouse"])
def test_grown_obstacles_are_the_world_grown_by_the_margin(preset):
    """Outside the grown obstacles, a point's distance to them is its distance to the world's
    obstacles and boundary minus the margin (random points; shapely's distances to the world's
    geometry, plain ones to its circles and the domain's sides)."""
    from swarmcov.mission.setup import grown_obstacles

    world = World.from_config(swarmcov.load_scenario(preset).world)
    margin = 0.6 * world.spacing
    circles, segments = grown_obstacles(world, margin)
    assert len(segments) >= 4
    rng = np.random.default_rng(5)
    x0, x1, y0, y1 = world.domain
    pts = rng.uniform([x0, y0], [x1, y1], (20000, 2))
    world_gap = _obstacle_gaps(world, pts, 0.0)
    keep = world_gap >= margin
    assert keep.sum() > 1000
    np.testing.assert_allclose(
        _feature_gaps(circles, segments, pts[keep]), world_gap[keep] - margin, rtol=0, atol=1e-12
    )
