"""Todescato et al.'s explore/exploit rule, with the probability of exploring ``MV_i^2``.

Source: M. Todescato, A. Carron, R. Carli, G. Pillonetto and L. Schenato, "Multi-robots
Gaussian estimation and coverage control: from client-server to peer-to-peer architectures",
Automatica 80, 2017 (after A. Carron, M. Todescato, R. Carli, L. Schenato and G. Pillonetto,
"Multi-agents adaptive estimation and coverage control using Gaussian regression", ECC 2015).
It is the rule the paper's controller (``prabowo2019``) adapts.

What is implemented, step by step (every step but the first is a function of
:mod:`swarmcov.decision`):

0. the cells: the Voronoi partition of the free cells around the robots' *current positions*,
   as the authors' code does (``VoronoiMode = 'Positions'``), each cell's centroid under the
   clipped posterior mean and an unreachable centroid relocated, by the mission's partition
   rules (``partition.cells``, ``partition.distance``: the ``partition`` the factory passes,
   whose generator rule is not used). The mission's own partition (``observation.labels``
   and ``observation.centroids``) follows the paper's Algorithm 1 instead, around the previous
   centroids from the second iteration on; this controller reads it only when it is the same
   (``partition.generators = "positions"``);
1. ``MV_i``: the maximum posterior variance over the reachable cells of robot ``i``'s cell, 0
   for a cell with none (:func:`~swarmcov.decision.max_variance`);
2. robot ``i`` explores with probability ``clip(MV_i, 0, 1)^2`` (the prior variance is 1): one
   ``rng.random(n)`` draw (:func:`~swarmcov.decision.draw_decisions`, ``"squared"``); under a
   strategy that keeps decisions, robots still under way keep theirs;
3. an explorer goes to the cell of largest variance in its cell, an exploiter to its centroid
   (step 0's centroid of the posterior mean); picks in index order, the variance suppressed
   within ``2r + c`` of each explorer's goal
   (:func:`~swarmcov.decision.choose_goals`);
4. goals kept at least ``2r + c`` apart (:func:`~swarmcov.decision.separate_goals`), since
   the robots here have bodies.

On the cells of the current positions this is ``prabowo2019`` with ``probability =
"squared"``, draw for draw (so the two are the same run under ``partition.generators =
"positions"``); the squared shaping belongs to this controller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import decision
from ..partition import Cells, VoronoiPartition
from .base import Decision, Observation

__all__ = ["Todescato2017", "Todescato2017Params", "explore_exploit_goals"]


@dataclass(frozen=True)
class Todescato2017Params:
    """``todescato2017`` has no parameters."""


def explore_exploit_goals(
    observation: Observation,
    explore: np.ndarray,
    labels: np.ndarray | None = None,
    centroids: np.ndarray | None = None,
) -> np.ndarray:
    """Goals ``(n, 2)``: explorers to the largest-variance reachable cell of their cell
    (suppression ``2r + c``), exploiters to their centroid, then separated by ``2r + c``.
    The cells and centroids are ``labels`` and ``centroids`` (default: the observation's)."""
    o = observation
    labels = o.labels if labels is None else labels
    centroids = o.centroids if centroids is None else centroids
    goals = decision.choose_goals(
        o.world, labels, o.variance, o.reachable, explore, centroids, o.radius, o.clearance
    )
    return decision.separate_goals(
        o.world, goals, o.reachable, 2 * o.radius + o.clearance, o.components, o.robot_components
    )


class Todescato2017:
    """Explore with probability ``MV_i^2`` over the cells of the current positions; explorers
    to maximum variance, exploiters to the centroid.

    ``partition``: how the cells around the positions are made (a
    :class:`~swarmcov.partition.VoronoiPartition`, whose generator rule is not used; default:
    Euclidean cells and relocation distance). ``observation_cells``: the observation's cells are
    already those of the positions (``partition.generators = "positions"``), so they are read
    instead of made again (the same arrays).
    """

    Params = Todescato2017Params

    def __init__(
        self, partition: VoronoiPartition | None = None, *, observation_cells: bool = False
    ) -> None:
        self.partition = partition
        self.observation_cells = bool(observation_cells)

    @classmethod
    def from_config(cls, config: Any, world: Any, planner: Any) -> Todescato2017:
        """The registry's factory (``controller.name = "todescato2017"``): the cells of the
        robots' current positions, made by the mission's partition rules
        (:meth:`VoronoiPartition.from_config`: ``partition.cells``, ``partition.distance``)."""
        return cls(
            VoronoiPartition.from_config(config, world, planner),
            observation_cells=config.partition.generators == "positions",
        )

    def cells(self, observation: Observation) -> Cells:
        """The cells and centroids of the posterior mean around ``observation.positions``."""
        o = observation
        part = self.partition
        if part is None:
            part = VoronoiPartition(o.world, o.components, distance="euclidean")
        positions = np.asarray(o.positions, dtype=float)
        return part.split(positions, o.density, o.reachable, o.robot_components)

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        o = observation
        if self.observation_cells:
            labels, centroids = o.labels, o.centroids  # already those of the positions
        else:
            cells = self.cells(o)
            labels, centroids = cells.labels, cells.centroids
        mv, _ = decision.max_variance(labels, o.variance, o.reachable, o.n)
        fresh = decision.draw_decisions(mv, rng, "squared")
        explore = np.where(o.arrived, fresh, o.explore) if o.keep_decisions else fresh
        explore = np.asarray(explore, dtype=bool)
        goals = explore_exploit_goals(o, explore, labels, centroids)
        return Decision(goals=goals, explore=explore)
