"""The controller interface: from what the swarm knows after the partition to every robot's
goal and decision.

A controller is called once per iteration with an :class:`Observation` and the mission's
random generator and returns a :class:`Decision`. It must not keep references to the arrays it
is given (they are read-only views of the mission's state).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from ..config.stages import own_params
from ..protocols import Controller
from ..world import World

__all__ = ["Controller", "Decision", "Distance", "Observation", "Relocating"]

#: How a centroid a robot cannot reach is moved (``partition.distance``).
Distance = Literal["geodesic", "euclidean"]


@dataclass(frozen=True)
class Observation:
    """What a controller sees at one iteration. Shapes: grids ``(ny, nx)``, robots ``(n, ...)``.

    - ``world``: domain, grid and obstacles; ``radius``, ``clearance``: the robots' body and
      margin.
    - ``iteration``: 1-based index of the iteration being decided.
    - ``positions (n, 2)``: where the robots are now.
    - ``mean``, ``variance``: the posterior on the grid; ``density``: the mean clipped at 0.
    - ``labels`` int: the partition (robot index per cell, -1 outside free space).
    - ``centroids (n, 2)``: the partition's centroids, relocated to reachable cells;
      ``raw_centroids``: before relocation.
    - ``reachable`` bool: cells the robots can reach; ``components`` int: their connected
      components (0: unreachable); ``robot_components (n,)``: each robot's component.
    - ``arrived (n,)`` bool: robots at their previous goal; ``explore (n,)``: their previous
      decisions; ``keep_decisions``: the strategy asks robots still under way to keep theirs.
    - ``truth``: the true field on the grid, for oracle controllers only.
    - ``measurements (M, 5)``: every measurement so far, rows iteration, robot, x, y, value.
    """

    world: World
    radius: float
    clearance: float
    iteration: int
    positions: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    density: np.ndarray
    labels: np.ndarray
    centroids: np.ndarray
    raw_centroids: np.ndarray
    reachable: np.ndarray
    components: np.ndarray
    robot_components: np.ndarray
    arrived: np.ndarray
    explore: np.ndarray
    keep_decisions: bool
    truth: np.ndarray
    measurements: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])


@dataclass(frozen=True)
class Decision:
    """``goals (n, 2)``: every robot's goal; ``explore (n,)`` bool: True for explorers."""

    goals: np.ndarray
    explore: np.ndarray


class Relocating:
    """A controller that moves the centroids its robots cannot reach to reachable cells
    (:func:`~swarmcov.partition.relocate_centroids`) with the mission's ``partition.distance``
    and the planner's geodesic distances. Its registry factory, ``from_config(config, world,
    planner)``, passes those and the controller's parameters (the keys of its ``Params``)."""

    Params: ClassVar[type | None] = None

    @classmethod
    def from_config(cls, config: Any, world: World, planner: Any) -> Any:
        make: Callable[..., Any] = cls
        return make(
            **own_params(cls, config.controller),
            distance=config.partition.distance,
            geodesic=planner.geodesic_to_cells,
        )
