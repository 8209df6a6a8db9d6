"""Line of sight among obstacles of every kind (the intended test of the paper's Algorithm 2).

Shapes: points ``(n, 2)``; obstacles are circles ``(m, 3)`` of ``(x, y, radius)``, or every
obstacle of a world at once (a :class:`~swarmcov.world.World` or its
:attr:`~swarmcov.world.World.obstacle_set`: circles, polygons, rectangles, walls, map cells).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..world.shapes import GEOM_TOL, ObstacleSet, circle_segments_clear

__all__ = ["GEOM_TOL", "line_of_sight", "segment_clear"]


def segment_clear(
    starts: np.ndarray, goals: np.ndarray, obstacles: Any, margin: float
) -> np.ndarray:
    """Whether each straight segment ``starts[k] -> goals[k]`` keeps clear of every obstacle.

    A segment is clear when its distance to every obstacle is ``>= margin``: for a circle, its
    distance to the centre is ``>= r_o + margin`` (point-to-segment distance; a degenerate
    segment ``start == goal`` is the point itself); for any other obstacle, its distance to the
    obstacle (0 when it enters it) is ``>= margin``. Distances short of the margin by round-off
    (a relative ``GEOM_TOL``) count as clear.

    Parameters
    ----------
    starts, goals:
        ``(n, 2)`` (a single ``(2,)`` point broadcasts against the other).
    obstacles:
        ``(m, 3)`` circles ``(x, y, radius)``, or a :class:`~swarmcov.world.World` or an
        :class:`~swarmcov.world.ObstacleSet` for every obstacle of a world.
    margin:
        Extra distance on top of each obstacle, e.g. ``r + c``.

    Returns
    -------
    ``(n,)`` boolean.
    """
    a = np.atleast_2d(np.asarray(starts, dtype=float))
    b = np.atleast_2d(np.asarray(goals, dtype=float))
    if a.shape[-1] != 2 or b.shape[-1] != 2 or a.ndim != 2 or b.ndim != 2:
        raise ValueError(
            f"segment_clear: starts and goals must be (n, 2), got {a.shape}, {b.shape}"
        )
    if a.shape != b.shape:
        a, b = np.broadcast_arrays(a, b)
    if not isinstance(obstacles, ObstacleSet):
        obstacles = getattr(obstacles, "obstacle_set", obstacles)
    if isinstance(obstacles, ObstacleSet):
        return obstacles.segment_clear(a, b, margin)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    return circle_segments_clear(a, b, obs, margin)


def line_of_sight(p: np.ndarray, goal: np.ndarray, obstacles: Any, margin: float) -> bool:
    """Scalar :func:`segment_clear`: whether the segment ``p -> goal`` is clear."""
    return bool(
        segment_clear(
            np.asarray(p, dtype=float).reshape(1, 2),
            np.asarray(goal, dtype=float).reshape(1, 2),
            obstacles,
            margin,
        )[0]
    )
