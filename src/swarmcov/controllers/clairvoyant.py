"""The clairvoyant oracle: Lloyd's algorithm on the *true* density.

Source: S. Agarwal, "CoverageControl" library (Kumar Robotics, University of Pennsylvania,
2024), class ``ClairvoyantCVT``: centroidal Voronoi tessellation computed on the true
importance density; used as the oracle baseline of S. Agarwal, R. Muthukrishnan, W. Gosrich,
V. Kumar and A. Ribeiro, "LPAC: Learnable Perception-Action-Communication Loops with
Applications to Coverage Control" (2024). The law itself is Lloyd's, as in J. Cortés et al.,
"Coverage control for mobile sensing networks", IEEE Transactions on Robotics and Automation
20(2), 2004.

What is implemented: :func:`swarmcov.controllers.lloyd.lloyd_goals` with the truth on the grid
(``observation.truth``) as the weight, so each robot goes to the truth-weighted centroid of its
Voronoi cell (free cells nearest its current position; unreachable centroids relocated as in
the partition stage). It ignores the estimate and never explores: no controller that learns
the field can do better for long, so its coverage cost is the benchmark's lower reference.

Restarts (``restarts = K > 0``, off by default): online Lloyd stops in the local minimum its
start leads to. Following CoverageControl's ``NearOptimalCVT`` (``NearOptimalCVTAlgorithm``:
Lloyd offline from ``pLloydNumTries`` random starts of at most ``pLloydMaxIterations`` steps,
the configuration of least objective kept, robots assigned to its points by the Hungarian
algorithm on Euclidean distance), the first decision runs :func:`offline_lloyd` on the truth
from the current positions and from ``K`` starts drawn from the mission's random generator,
keeps the configuration of least true coverage cost
(:func:`swarmcov.partition.coverage_cost`), assigns robots to its points by
:func:`assign_points` and sends every robot to its assigned point at every later decision (no
online Lloyd step afterwards: the point is already a fixed point of the same step, up to the
iteration cap). Differences from the source: the current positions are one of the starts (so
the result is never worse than plain Lloyd's limit), random starts are distinct reachable cell
centres (CoverageControl draws anywhere in the square map), a start ends when no site moves
(not when every move is below one cell), and with ``partition.distance = "geodesic"`` the
assignment cost is the path length.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import partition
from ..config.rules import Count, Natural, check_arguments
from ..partition import GeodesicFn
from .base import Decision, Distance, Observation, Relocating
from .lloyd import lloyd_goals

__all__ = ["Clairvoyant", "ClairvoyantParams", "assign_points", "offline_lloyd"]


@dataclass(frozen=True)
class ClairvoyantParams:
    """``restarts``: random starts of the offline Lloyd run at the first decision, ``>= 0``
    (default 0: plain online Lloyd, CoverageControl's ``ClairvoyantCVT``; ``> 0``: its
    ``NearOptimalCVT``, ``pLloydNumTries``); ``lloyd_iterations``: Lloyd steps per start,
    ``>= 1`` (default 100, ``pLloydMaxIterations``)."""

    restarts: Natural = 0
    lloyd_iterations: Count = 100


def offline_lloyd(
    observation: Observation,
    start: np.ndarray,
    iterations: int,
    *,
    distance: str = "geodesic",
    geodesic: GeodesicFn | None = None,
) -> np.ndarray:
    """Lloyd on ``observation.truth`` from ``start (n, 2)``, at most ``iterations`` steps.

    Each step is :func:`swarmcov.controllers.lloyd.lloyd_goals` with the sites as positions and
    every site's component unknown (a site is not yet any robot's); the run ends early when no
    site moves. Returns the sites ``(n, 2)``, all on reachable cells once a step has run.
    """
    sites = np.asarray(start, dtype=float)
    unknown = np.zeros(len(sites), dtype=np.intp)
    for _ in range(iterations):
        o = dataclasses.replace(observation, positions=sites, robot_components=unknown)
        new = lloyd_goals(o, observation.truth, distance=distance, geodesic=geodesic)
        if np.array_equal(new, sites):
            break
        sites = new
    return sites


def assign_points(
    observation: Observation,
    points: np.ndarray,
    *,
    distance: str = "geodesic",
    geodesic: GeodesicFn | None = None,
) -> np.ndarray:
    """``points (n, 2)`` reordered so that row ``i`` is robot ``i``'s point, ``(n, 2)``.

    Minimum total distance assignment (:func:`scipy.optimize.linear_sum_assignment`) from the
    robots' positions; the distance is the path length (``geodesic`` between grid cells) when
    ``distance`` is ``"geodesic"`` and ``geodesic`` is given, else Euclidean (also for a robot
    whose cell is not reachable).
    """
    o = observation
    pos = np.asarray(o.positions, dtype=float)
    pts = np.asarray(points, dtype=float)
    cost = np.linalg.norm(pos[:, None, :] - pts[None, :, :], axis=2)
    if distance == "geodesic" and geodesic is not None:
        src = o.world.flat_index(pos)
        ok = np.asarray(o.reachable, dtype=bool).ravel()[src]
        if ok.any():
            d = np.asarray(geodesic(src[ok], o.world.flat_index(pts)), dtype=float)
            cost[ok] = np.where(np.isfinite(d), d, cost[ok])
    rows, cols = linear_sum_assignment(cost)
    out = np.empty_like(pts)
    out[rows] = pts[cols]
    return out


class Clairvoyant(Relocating):
    """Lloyd on ``observation.truth``; ``explore`` all False; see the module docstring."""

    Params = ClairvoyantParams

    @check_arguments
    def __init__(
        self,
        restarts: Natural = 0,
        lloyd_iterations: Count = 100,
        *,
        distance: Distance = "geodesic",
        geodesic: GeodesicFn | None = None,
    ) -> None:
        self.restarts = int(restarts)
        self.lloyd_iterations = int(lloyd_iterations)
        self.distance = distance
        self.geodesic = geodesic
        self._goals: np.ndarray | None = None

    def plan(self, observation: Observation, rng: np.random.Generator) -> np.ndarray:
        """The restarts' goals ``(n, 2)``: best offline Lloyd configuration, assigned, every goal
        reachable from its robot (relocated as in :func:`lloyd_goals` otherwise)."""
        o = observation
        n = o.n
        cells = np.flatnonzero(np.asarray(o.reachable, dtype=bool).ravel())
        starts = [np.asarray(o.positions, dtype=float)]
        if cells.size:
            for _ in range(self.restarts):
                pick = rng.choice(cells, size=n, replace=cells.size < n)
                starts.append(o.world.centres[pick])
        ends = [
            offline_lloyd(
                o, start, self.lloyd_iterations, distance=self.distance, geodesic=self.geodesic
            )
            for start in starts
        ]
        costs = [float(partition.coverage_cost(o.world, p, o.truth)) for p in ends]
        best = ends[int(np.argmin(costs))]  # the first of equal costs
        goals = assign_points(o, best, distance=self.distance, geodesic=self.geodesic)
        distance = self.distance
        if distance == "geodesic" and self.geodesic is None:
            distance = "euclidean"
        labels = partition.voronoi(o.world, goals)
        goals, _ = partition.relocate_centroids(
            o.world,
            labels,
            o.truth,
            goals,
            o.reachable,
            o.robot_components,
            o.components,
            distance=distance,
            geodesic=self.geodesic,
        )
        return goals

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        o = observation
        if self.restarts == 0:
            goals = lloyd_goals(o, o.truth, distance=self.distance, geodesic=self.geodesic)
        else:
            if self._goals is None or o.iteration <= 1 or len(self._goals) != o.n:
                self._goals = self.plan(o, rng)
            goals = self._goals.copy()
        return Decision(goals=goals, explore=np.zeros(o.n, dtype=bool))
