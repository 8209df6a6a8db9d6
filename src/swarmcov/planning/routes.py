"""Route following during navigation: the current waypoint of every robot, and advancing past
the subgoals a robot has passed.

Shapes: positions ``(n, 2)``; routes: one ``(k, 2)`` waypoint array per robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .sight import segment_clear

__all__ = ["PaddedRoutes", "advance", "current_targets"]


class PaddedRoutes:
    """Routes stacked into one array for fast per-step lookups: ``waypoints (n, kmax, 2)``, each
    route padded with its last waypoint, and ``lengths (n,)``. Build it once per iteration.

    :meth:`targets` and :meth:`advance` are :func:`current_targets` and :func:`advance`
    without their checks of the index, for a navigation loop whose index only ever comes from
    :meth:`advance` (or starts at 0)."""

    def __init__(self, routes: Sequence[np.ndarray]) -> None:
        lengths = np.array([len(r) for r in routes], dtype=int)
        if np.any(lengths < 1):
            raise ValueError("routes: every route needs at least one waypoint (its goal)")
        n = len(routes)
        kmax = int(lengths.max()) if n else 1
        pad = np.zeros((n, kmax, 2))
        for k, r in enumerate(routes):
            rr = np.asarray(r, dtype=float).reshape(-1, 2)
            pad[k, : len(rr)] = rr
            pad[k, len(rr) :] = rr[-1]
        self.waypoints = pad
        self.lengths = lengths
        self._rows = np.arange(n)
        self._last = lengths - 1

    def __len__(self) -> int:
        return len(self.lengths)

    def targets(self, index: np.ndarray) -> np.ndarray:
        """The current waypoint of every robot, ``(n, 2)`` (``index`` unchecked)."""
        return self.waypoints[self._rows, index]

    def advance(
        self, positions: np.ndarray, index: np.ndarray, delta: float, obstacles: Any, margin: float
    ) -> np.ndarray:
        """:func:`advance` with ``index`` unchecked (a new array is returned)."""
        pad, rows = self.waypoints, self._rows
        idx = index.copy()
        while True:
            a = rows[idx < self._last]
            if not len(a):
                return idx
            d = positions[a] - pad[a, idx[a]]
            # the distance as np.linalg.norm computes it, bit for bit
            passed = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) <= delta
            rest = np.flatnonzero(~passed)
            if len(rest):
                r = a[rest]
                passed[rest] = segment_clear(positions[r], pad[r, idx[r] + 1], obstacles, margin)
            if not passed.any():
                return idx
            idx[a[passed]] += 1


def current_targets(routes: Sequence[np.ndarray] | PaddedRoutes, index: np.ndarray) -> np.ndarray:
    """The current waypoint of every robot, ``routes[k][index[k]]``, ``(n, 2)``."""
    padded = routes if isinstance(routes, PaddedRoutes) else PaddedRoutes(routes)
    idx = np.asarray(index, dtype=int).reshape(len(routes))
    if np.any((idx < 0) | (idx >= padded.lengths)):
        raise ValueError("current_targets: index out of range of its route")
    return padded.targets(idx)


def advance(
    positions: np.ndarray,
    routes: Sequence[np.ndarray] | PaddedRoutes,
    index: np.ndarray,
    delta: float,
    obstacles: Any,
    margin: float,
) -> np.ndarray:
    """Move each robot's waypoint index past the subgoals it has passed, ``(n,)`` int.

    A subgoal is passed when the robot is within ``delta`` of it or when the next waypoint is
    in line of sight (:func:`segment_clear` with ``margin``; ``obstacles`` as there). Several
    subgoals may be passed in one call. The last waypoint (the goal) is never passed.
    """
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    n = len(pos)
    if len(routes) != n:
        raise ValueError(f"advance: {n} positions but {len(routes)} routes")
    padded = routes if isinstance(routes, PaddedRoutes) else PaddedRoutes(routes)
    idx = np.array(index, dtype=int).reshape(n)
    if np.any((idx < 0) | (idx >= padded.lengths)):
        raise ValueError("advance: index out of range of its route")
    return padded.advance(pos, idx, delta, obstacles, margin)
