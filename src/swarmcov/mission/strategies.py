"""Strategy stage: when a navigation phase ends, and whether the mission ends early.

The paper's two termination strategies (Algorithm 4):

- ``all_arrived`` (strategy 1): the iteration's navigation ends when every robot is at its goal
  (or at the timeout);
- ``majority_arrived`` (strategy 2): it ends when more than half of the robots are at their
  goals; robots still under way keep their decision type at the next iteration.

A strategy may also end the whole mission (:meth:`Strategy.mission_over`); neither of the
paper's does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..protocols import Strategy

if TYPE_CHECKING:
    from .state import MissionState

__all__ = ["AllArrived", "MajorityArrived", "Strategy"]


class Parameterless:
    """A strategy without parameters: its registry factory ``from_config(config)`` is the
    class itself."""

    @classmethod
    def from_config(cls, config: Any) -> Any:
        return cls()


class AllArrived(Parameterless):
    """Strategy 1: navigate until every robot has arrived."""

    keeps_decisions = False

    def iteration_over(self, arrived: np.ndarray, step: int) -> bool:
        return bool(arrived.all())

    def mission_over(self, state: MissionState) -> bool:
        return False


class MajorityArrived(Parameterless):
    """Strategy 2: navigate until more than half of the robots have arrived."""

    keeps_decisions = True

    def iteration_over(self, arrived: np.ndarray, step: int) -> bool:
        return bool(arrived.sum() > len(arrived) // 2)

    def mission_over(self, state: MissionState) -> bool:
        return False
