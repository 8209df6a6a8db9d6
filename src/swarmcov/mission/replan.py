"""Strategy ``replan``: end every navigation phase after ``k`` steps, so the controller decides
again (and the robots measure again) every ``k * navigation.dt`` seconds of mission time.

Lloyd-type controllers are gradient descents on the coverage cost: they move toward centroids
recomputed often, not to one goal per long navigation phase. The paper's strategies end a phase
when every robot (strategy 1) or a majority (strategy 2) has arrived; :class:`ReplanEvery` ends
it after ``k`` steps (or at the navigation timeout, as always) whether or not the robots have
arrived, so decisions and measurements keep one fixed period of mission time: a swarm at rest
does not decide at every step. Robots under way do not keep their decisions.

Registered as ``mission.strategy = "replan"``, with ``k`` the strategy's parameter
``mission.replan_every_steps`` (default :data:`DEFAULT_STEPS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.rules import Count, check_arguments

if TYPE_CHECKING:
    from .state import MissionState

__all__ = ["DEFAULT_STEPS", "ReplanEvery", "ReplanParams"]

#: Steps per navigation phase when the configuration does not set ``mission.replan_every_steps``
#: (20 steps of the paper's dt = 0.05 s: one decision and one measurement per second).
DEFAULT_STEPS = 20


@dataclass(frozen=True)
class ReplanParams:
    """``replan_every_steps``: navigation steps per phase (an integer >= 1)."""

    replan_every_steps: Count = DEFAULT_STEPS


class ReplanEvery:
    """End the navigation phase after exactly ``k`` steps (or at the navigation timeout), so
    that decisions and measurements keep one period of mission time, robots at rest or not."""

    keeps_decisions = False
    Params = ReplanParams

    @check_arguments
    def __init__(self, k: Count = DEFAULT_STEPS) -> None:
        self.k = int(k)

    @classmethod
    def from_config(cls, config: Any) -> ReplanEvery:
        """The registry's factory (``mission.strategy = "replan"``): ``k`` is
        ``mission.replan_every_steps`` (default 20)."""
        return cls(config.mission.params.get("replan_every_steps", DEFAULT_STEPS))

    def iteration_over(self, arrived: np.ndarray, step: int) -> bool:
        return step >= self.k

    def mission_over(self, state: MissionState) -> bool:
        return False
