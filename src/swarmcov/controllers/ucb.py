"""Upper confidence bound coverage: Lloyd's algorithm on ``mean + beta * std``.

Sources: N. Srinivas, A. Krause, S. Kakade and M. Seeger, "Gaussian Process Optimization in the
Bandit Setting: No Regret and Experimental Design", ICML 2010 (GP-UCB, the optimism in the face
of uncertainty rule); applied to Voronoi coverage by A. Benevento, M. Santos, G. Notarstefano,
K. Paynabar, M. Bloch and M. Egerstedt, "Multi-Robot Coordination for Estimation and Coverage of
Unknown Spatial Fields", ICRA 2020.

What is implemented: :func:`swarmcov.controllers.lloyd.lloyd_goals` with the weight
``mean + beta * sqrt(variance)`` of the GP posterior on the grid (clipped below at 0 when the
centroids are taken), ``beta >= 0`` constant over the mission (Srinivas et al.'s schedule
``beta_t`` is not used); nobody is marked as exploring. ``beta = 0`` is ``lloyd``; a larger
``beta`` pulls every centroid toward the uncertain part of its cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.rules import NonNegativeFloat, check_arguments
from ..partition import GeodesicFn
from .base import Decision, Distance, Observation, Relocating
from .lloyd import lloyd_goals

__all__ = ["UCB", "UCBParams"]


@dataclass(frozen=True)
class UCBParams:
    """``beta``: weight of the posterior standard deviation, ``>= 0`` (default 1)."""

    beta: NonNegativeFloat = 1.0


class UCB(Relocating):
    """Lloyd on ``mean + beta * std``; ``explore`` all False."""

    Params = UCBParams

    @check_arguments
    def __init__(
        self,
        beta: NonNegativeFloat = 1.0,
        *,
        distance: Distance = "geodesic",
        geodesic: GeodesicFn | None = None,
    ) -> None:
        self.beta = float(beta)
        self.distance = distance
        self.geodesic = geodesic

    def weight(self, observation: Observation) -> np.ndarray:
        """The UCB weight ``(ny, nx)``: ``mean + beta * sqrt(max(variance, 0))``."""
        o = observation
        return np.asarray(o.mean) + self.beta * np.sqrt(np.clip(o.variance, 0.0, None))

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        goals = lloyd_goals(
            observation, self.weight(observation), distance=self.distance, geodesic=self.geodesic
        )
        return Decision(goals=goals, explore=np.zeros(observation.n, dtype=bool))
