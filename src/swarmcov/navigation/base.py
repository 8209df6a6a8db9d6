"""The navigator interface: one step of velocities for all robots at once."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Navigator"]


@runtime_checkable
class Navigator(Protocol):
    """Turns preferred velocities into safe velocities.

    ``step(positions (n, 2), velocities (n, 2), preferred (n, 2)) -> (n, 2)``: current
    positions and velocities of all robots and the velocities they would like; returns the
    velocities to apply during the next time step.
    """

    def step(
        self, positions: np.ndarray, velocities: np.ndarray, preferred: np.ndarray
    ) -> np.ndarray: ...
