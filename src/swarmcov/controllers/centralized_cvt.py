"""Centralised CVT on the map sensed so far: Lloyd's algorithm without a model of the field.

Source: S. Agarwal, "CoverageControl" library (Kumar Robotics, University of Pennsylvania,
2024), class ``CentralizedCVT``: Lloyd's algorithm on the swarm's accumulated map
(``CoverageSystem::GetSystemExploredIDFMap``), "a robot has knowledge only about the regions it
has visited"; baseline of S. Agarwal et al., "LPAC: Learnable Perception-Action-Communication
Loops with Applications to Coverage Control" (2024).

In CoverageControl that map starts at 0 everywhere and takes the true density inside each
robot's sensor window as it passes; the library's ``pUnknownImportance`` (0.5 of the normalised
density's peak) only initialises the robots' own maps when ``pRobotMapUseUnknownImportance`` is
set, which is off by default and not read by ``CentralizedCVT``. Unknown cells therefore weigh
0 there, and ``unknown_importance`` defaults to 0 here (in the field's own units; the
normalised 0.5 would be half the field's peak).

What is implemented: a weight map with every cell measured so far at the mean of its
measurements (clipped below at 0) and every other cell at ``unknown_importance``, then
:func:`swarmcov.controllers.lloyd.lloyd_goals` on it; nobody is marked as exploring. The
measurements are ``observation.measurements`` (``(M, 5)`` rows ``iteration, robot, x, y,
value``, every measurement of the mission so far, from whatever sensor the mission has: the
footprint sensor gives CoverageControl's sensed map, the point sensor one cell per robot per
measurement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.rules import NonNegativeFloat, check_arguments
from ..partition import GeodesicFn
from .base import Decision, Distance, Observation, Relocating
from .lloyd import lloyd_goals

__all__ = ["CentralizedCVT", "CentralizedCVTParams", "sensed_map"]


@dataclass(frozen=True)
class CentralizedCVTParams:
    """``unknown_importance``: weight of a cell not measured yet, ``>= 0`` (default 0, as
    CoverageControl's ``CentralizedCVT``)."""

    unknown_importance: NonNegativeFloat = 0.0


def sensed_map(
    shape: tuple[int, int], total: np.ndarray, count: np.ndarray, unknown_importance: float
) -> np.ndarray:
    """The weight map ``(ny, nx)``: ``total / count`` clipped at 0 where ``count > 0``, else
    ``unknown_importance``; ``total`` and ``count`` are flat ``(ny * nx,)`` sums per cell."""
    out = np.full(int(np.prod(shape)), float(unknown_importance))
    seen = count > 0
    out[seen] = np.clip(total[seen] / count[seen], 0.0, None)
    return out.reshape(shape)


class CentralizedCVT(Relocating):
    """Lloyd on the sensed map; ``explore`` all False."""

    Params = CentralizedCVTParams

    @check_arguments
    def __init__(
        self,
        unknown_importance: NonNegativeFloat = 0.0,
        *,
        distance: Distance = "geodesic",
        geodesic: GeodesicFn | None = None,
    ) -> None:
        self.unknown_importance = float(unknown_importance)
        self.distance = distance
        self.geodesic = geodesic

    def weight(self, observation: Observation) -> np.ndarray:
        """The sensed map ``(ny, nx)`` of this decision (see the module docstring)."""
        o = observation
        size = o.world.nx * o.world.ny
        m = np.asarray(o.measurements, dtype=float).reshape(-1, 5)
        cells = o.world.flat_index(m[:, 2:4])
        total = np.bincount(cells, weights=m[:, 4], minlength=size)
        count = np.bincount(cells, minlength=size)
        return sensed_map(o.world.shape, total, count, self.unknown_importance)

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        weight = self.weight(observation)
        goals = lloyd_goals(observation, weight, distance=self.distance, geodesic=self.geodesic)
        return Decision(goals=goals, explore=np.zeros(observation.n, dtype=bool))
