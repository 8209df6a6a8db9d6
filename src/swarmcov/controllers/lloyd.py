"""Lloyd's algorithm on the GP posterior mean: every robot to the centroid of its Voronoi cell.

Sources: J. Cortés, S. Martínez, T. Karataş and F. Bullo, "Coverage control for mobile sensing
networks", IEEE Transactions on Robotics and Automation 20(2), 2004 (the centroidal Voronoi
controller); M. Schwager, D. Rus and J.-J. Slotine, "Decentralized, adaptive coverage control
for networked robots", The International Journal of Robotics Research 28(3), 2009 (the same law
on an estimated density, certainty equivalence).

What is implemented (:func:`lloyd_goals`, shared by every Lloyd-type controller): the grid
Voronoi partition of the free cells around the robots' *current positions*
(:func:`swarmcov.partition.voronoi`), the centroid of each cell under a weight clipped below at
0 (:func:`swarmcov.partition.mass_centroid`; a massless cell keeps its robot's position), and
unreachable centroids moved to the best reachable cell of their cell
(:func:`swarmcov.partition.relocate_centroids`, with ``partition.distance``). ``lloyd`` uses the
posterior mean (``observation.density``, the mean clipped at 0) as the weight and never
explores. Goals are not separated: distinct Voronoi cells have distinct centroids, and the
navigator keeps the bodies apart. The mission's own partition (``observation.labels``, whose
generators are the previous centroids under Algorithm 1) is not used.

Lloyd's law is a gradient descent: it moves toward centroids recomputed often. Run it with the
``replan`` strategy (:mod:`swarmcov.mission.replan`) so that a navigation phase lasts a fixed
number of steps, not until every robot has reached a goal computed once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import partition
from ..config.rules import check_arguments
from ..partition import GeodesicFn
from .base import Decision, Distance, Observation, Relocating

__all__ = ["Lloyd", "LloydParams", "lloyd_goals"]


def lloyd_goals(
    observation: Observation,
    weight: np.ndarray,
    *,
    distance: str = "geodesic",
    geodesic: GeodesicFn | None = None,
) -> np.ndarray:
    """Centroids ``(n, 2)`` of the Voronoi cells of ``observation.positions`` under ``weight``.

    ``weight (ny, nx)`` is clipped below at 0; the cells are the free cells nearest each robot;
    a centroid the robot cannot reach moves to the reachable cell of its cell minimising
    ``sum_c weight(c) d(c, q)^2`` (``distance`` ``"geodesic"`` needs ``geodesic``, else
    ``"euclidean"`` is used).
    """
    o = observation
    positions = np.asarray(o.positions, dtype=float)
    labels = partition.voronoi(o.world, positions)
    _, raw = partition.mass_centroid(o.world, labels, weight, o.n, positions)
    if distance == "geodesic" and geodesic is None:
        distance = "euclidean"
    centroids, _ = partition.relocate_centroids(
        o.world,
        labels,
        weight,
        raw,
        o.reachable,
        o.robot_components,
        o.components,
        distance=distance,
        geodesic=geodesic,
    )
    return centroids


@dataclass(frozen=True)
class LloydParams:
    """``lloyd`` has no parameters (the relocation distance is ``partition.distance``)."""


class Lloyd(Relocating):
    """Lloyd on the posterior mean, nobody explores."""

    Params = LloydParams

    @check_arguments
    def __init__(
        self, *, distance: Distance = "geodesic", geodesic: GeodesicFn | None = None
    ) -> None:
        self.distance = distance
        self.geodesic = geodesic

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        goals = lloyd_goals(
            observation, observation.density, distance=self.distance, geodesic=self.geodesic
        )
        return Decision(goals=goals, explore=np.zeros(observation.n, dtype=bool))
