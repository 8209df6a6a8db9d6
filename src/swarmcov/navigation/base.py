"""The navigator interface, :class:`swarmcov.protocols.Navigator` (one step of velocities for
all robots at once)."""

from __future__ import annotations

from ..protocols import Navigator

__all__ = ["Navigator"]
