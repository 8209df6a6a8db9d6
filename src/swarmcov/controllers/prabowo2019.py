"""The paper's controller (Prabowo & Trilaksono 2019, Algorithm 1, "Compute Goal Position").

Each robot explores with probability ``MV_i`` (the maximum posterior variance over the
reachable cells of its cell; ``probability = "squared"`` uses ``MV_i^2``, Todescato et al.'s
shaping), an explorer goes to the cell of largest variance in its cell and an exploiter to its
centroid; goals are then kept at least ``2r + c`` apart. Under strategy 2 robots still under way
keep their decision type (Algorithm 4). See :mod:`swarmcov.decision` for each step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .. import decision
from ..config.rules import check_arguments
from ..config.stages import own_params
from .base import Decision, Observation

__all__ = ["Prabowo2019", "Prabowo2019Params"]


#: How an explorer is drawn: with probability ``MV_i`` (``linear``) or ``MV_i^2``.
Shaping = Literal["linear", "squared"]


@dataclass(frozen=True)
class Prabowo2019Params:
    """``probability``: ``"linear"`` (explore with probability MV_i, the paper) or
    ``"squared"`` (MV_i^2)."""

    probability: Shaping = "linear"


class Prabowo2019:
    """The paper's rule (the module's docstring), with :class:`Prabowo2019Params`."""

    Params = Prabowo2019Params

    @check_arguments
    def __init__(self, probability: Shaping = "linear") -> None:
        self.probability = probability

    @classmethod
    def from_config(cls, config: Any, world: Any, planner: Any) -> Prabowo2019:
        """The registry's factory (``controller.name = "prabowo2019"``)."""
        return cls(**own_params(cls, config.controller))

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision:
        o = observation
        mv, _ = decision.max_variance(o.labels, o.variance, o.reachable, o.n)
        fresh = decision.draw_decisions(mv, rng, self.probability)
        explore = np.where(o.arrived, fresh, o.explore) if o.keep_decisions else fresh
        goals = decision.choose_goals(
            o.world, o.labels, o.variance, o.reachable, explore, o.centroids, o.radius, o.clearance
        )
        goals = decision.separate_goals(
            o.world,
            goals,
            o.reachable,
            2 * o.radius + o.clearance,
            o.components,
            o.robot_components,
        )
        return Decision(goals=goals, explore=np.asarray(explore, dtype=bool))
