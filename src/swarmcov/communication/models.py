"""Communication models: which robots hear each other at a navigation step, and what a message
suffers on the way (loss, latency, the sender's bandwidth).

A model is the stage ``communication.model`` of :mod:`swarmcov.registry`: a factory
``factory(config, world) -> model`` whose model has ``perfect`` (bool) and, when not perfect,
``links(positions) -> (n, n) bool`` and the message rules ``loss_probability``,
``latency_steps`` and ``bandwidth`` (None: unlimited).

- :class:`Perfect` (``"perfect"``, the default): every robot knows everything the instant it
  happens; the mission runs as it always has (one estimator, every position and goal known).
- :class:`Disk` (``"disk"``): robots ``i`` and ``j`` hear each other while
  ``|p_i - p_j| <= range_m`` and, with ``blocked_by_obstacles``, while the segment between them
  touches no obstacle's interior (circles, polygons, walls and a map's occupied cells: the
  world's own :meth:`~swarmcov.world.World.segment_clear` with margin 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, Field

from ..config.stages import own_params

__all__ = ["Disk", "DiskParams", "Perfect", "PerfectParams", "disk_links"]


@dataclass(frozen=True)
class PerfectParams:
    """``perfect`` has no parameters."""


class Perfect:
    """Every message arrives at once, everywhere: the centralised mission of the paper."""

    perfect = True
    Params = PerfectParams

    @classmethod
    def from_config(cls, config: Any, world: Any) -> Perfect:
        """The registry's factory (``communication.model = "perfect"``)."""
        return cls()


def _not_nan(value: float) -> float:
    if math.isnan(value):
        raise ValueError("must be a number >= 0 (metres; inf: unlimited), got nan")
    return value


@dataclass(frozen=True)
class DiskParams:
    """The keys of ``[communication]`` with ``model = "disk"``:

    - ``range_m``: the radio's range in world units (a number >= 0, or ``inf``; default
      ``inf``): ``i`` and ``j`` are linked while ``|p_i - p_j| <= range_m``;
    - ``loss_probability``: each message is dropped independently with this probability (in
      ``[0, 1]``; default 0), drawn from the mission's seeded generator;
    - ``latency_steps``: a message sent at navigation step ``t`` is delivered at step
      ``t + latency_steps`` (an integer >= 0; default 0);
    - ``bandwidth``: the most messages a robot sends per navigation step (an integer >= 1;
      unset: unlimited); what does not fit waits in the robot's queue, oldest first;
    - ``blocked_by_obstacles``: an obstacle between two robots cuts their link (default
      false).
    """

    range_m: Annotated[float, Field(ge=0.0, strict=True), AfterValidator(_not_nan)] = math.inf
    loss_probability: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False, strict=True)] = (
        0.0
    )
    latency_steps: Annotated[int, Field(ge=0, strict=True)] = 0
    bandwidth: Annotated[int, Field(ge=1, strict=True)] | None = None
    blocked_by_obstacles: Annotated[bool, Field(strict=True)] = False


def disk_links(positions: np.ndarray, range_m: float, world: Any | None = None) -> np.ndarray:
    """The link graph ``(n, n)`` bool of robots at ``positions (n, 2)``: ``|p_i - p_j| <=
    range_m`` (``sqrt(dx * dx + dy * dy)``), and with ``world`` the segment ``p_i -> p_j``
    clear of its obstacles (margin 0). Symmetric, False on the diagonal."""
    p = np.asarray(positions, dtype=float)
    n = len(p)
    dx = p[:, None, 0] - p[None, :, 0]
    dy = p[:, None, 1] - p[None, :, 1]
    linked = np.sqrt(dx * dx + dy * dy) <= range_m
    np.fill_diagonal(linked, False)
    if world is not None and n > 1:
        i, j = np.nonzero(np.triu(linked, 1))
        if len(i):
            clear = world.segment_clear(p[i], p[j], 0.0)
            linked[i[~clear], j[~clear]] = False
            linked[j[~clear], i[~clear]] = False
    return linked


class Disk:
    """The disk model: links within ``range_m`` (and, with ``blocked_by_obstacles``, in sight
    through the world's obstacles), and the message rules of :class:`DiskParams`."""

    perfect = False
    Params = DiskParams

    def __init__(
        self,
        world: Any,
        *,
        range_m: float = math.inf,
        loss_probability: float = 0.0,
        latency_steps: int = 0,
        bandwidth: int | None = None,
        blocked_by_obstacles: bool = False,
    ) -> None:
        if not range_m >= 0:
            raise ValueError(f"range_m: must be a number >= 0, got {range_m!r}")
        if not 0.0 <= loss_probability <= 1.0:
            raise ValueError(f"loss_probability: must be in [0, 1], got {loss_probability!r}")
        if (
            isinstance(latency_steps, bool)
            or int(latency_steps) != latency_steps
            or latency_steps < 0
        ):
            raise ValueError(f"latency_steps: must be an integer >= 0, got {latency_steps!r}")
        if bandwidth is not None and (isinstance(bandwidth, bool) or bandwidth < 1):
            raise ValueError(f"bandwidth: must be an integer >= 1 or None, got {bandwidth!r}")
        self.world = world
        self.range_m = float(range_m)
        self.loss_probability = float(loss_probability)
        self.latency_steps = int(latency_steps)
        self.bandwidth = None if bandwidth is None else int(bandwidth)
        self.blocked_by_obstacles = bool(blocked_by_obstacles)

    @classmethod
    def from_config(cls, config: Any, world: Any) -> Disk:
        """The registry's factory (``communication.model = "disk"``): the world, and the keys
        of :class:`DiskParams`."""
        return cls(world, **own_params(cls, config.communication))

    def links(self, positions: np.ndarray) -> np.ndarray:
        """The link graph at ``positions`` (:func:`disk_links`)."""
        world = self.world if self.blocked_by_obstacles and _has_obstacles(self.world) else None
        return disk_links(positions, self.range_m, world)


def _has_obstacles(world: Any) -> bool:
    return bool(len(world.obstacles)) or world.geometry is not None
