"""Sensing stage: what the robots measure where they stand.

A sensor turns the robots' positions into measurements: the points measured, the values and
which robot took each. Built-in sensors:

- :class:`PointSensor` (``sensing.kind = "point"``, the paper's): one noisy sample of the true
  field at each robot, ``y = phi(x) + N(0, noise_variance)`` (method notes, section 2);
- :class:`FootprintSensor` (``"footprint"``): every grid cell whose centre lies in a square of
  side ``size`` or a disc of ``radius`` around each robot, with independent noise per cell. A
  call costs O(cells in the windows): the window is indexed on the grid, never searched.

The mission calls the sensor at the start of every iteration and, with ``sensing.every_steps =
k > 0``, every ``k`` navigation steps; measurements taken during navigation reach the estimator in
one batch at the end of the iteration.

Shapes: positions ``(n, 2)``; measurements ``points (q, 2)``, ``values (q,)``, ``robots (q,)``.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np

from .config.rules import NonNegativeFloat, PositiveFloat, check_arguments
from .protocols import Sensor
from .world import World

__all__ = ["FootprintSensor", "Measurements", "PointSensor", "Sensor"]


class Measurements(NamedTuple):
    """``points (q, 2)`` measured, their ``values (q,)`` and the ``robots (q,)`` (row index of
    the positions given to the sensor) that measured them."""

    points: np.ndarray
    values: np.ndarray
    robots: np.ndarray


def _time(t: float | None) -> float | None:
    if t is None:
        return None
    if isinstance(t, bool) or not np.isfinite(t):
        raise ValueError(f"t: must be a finite time in seconds, got {t!r}")
    return float(t)


class PointSensor:
    """The field at each robot plus independent Gaussian noise of ``noise_variance``.

    ``field`` is any callable ``points (q, 2) -> (q,)``. With ``noise_variance = 0`` no random
    number is drawn. ``measure(..., t=t)`` measures a time-varying field at time ``t``
    (``field(points, t)``); without ``t`` the field is called as ``field(points)``.
    """

    @check_arguments
    def __init__(self, field, noise_variance: NonNegativeFloat) -> None:
        self.field = field
        self.noise_variance = float(noise_variance)

    @classmethod
    def from_config(cls, config: Any, world: World, field: Any) -> PointSensor:
        """The registry's factory (``sensing.kind = "point"``): ``field.noise_variance``."""
        return cls(field, config.field.noise_variance)

    def measure(
        self, positions: np.ndarray, rng: np.random.Generator, t: float | None = None
    ) -> Measurements:
        points = np.asarray(positions, dtype=float).reshape(-1, 2)
        when = _time(t)
        values = self.field(points) if when is None else self.field(points, when)
        if self.noise_variance > 0:
            values = values + rng.normal(0.0, np.sqrt(self.noise_variance), size=values.shape)
        return Measurements(points, values, np.arange(len(points)))


class FootprintSensor:
    """Every grid cell whose centre lies in each robot's window, plus independent noise.

    The window is a square of side ``size`` (``shape = "square"``) or a disc of ``radius``
    (``shape = "disc"``) centred on the robot; a cell belongs to it when its centre does
    (boundary included). The values are the field at the cell centres (evaluated once, on the
    grid; with ``measure(..., t=t)``, the time-varying field at the windows' centres at time
    ``t``). Measurements are ordered robot by robot, cells in C order within a window.
    """

    @check_arguments
    def __init__(
        self,
        world: World,
        field,
        noise_variance: NonNegativeFloat,
        *,
        shape: Literal["square", "disc"] = "square",
        size: PositiveFloat | None = None,
        radius: PositiveFloat | None = None,
    ) -> None:
        given = size if shape == "square" else radius
        if given is None:
            what = "size" if shape == "square" else "radius"
            raise ValueError(f"FootprintSensor: {what}: required for a {shape} footprint")
        self.world = world
        self.shape = shape
        self.half = float(given / 2.0 if shape == "square" else given)
        self.noise_variance = float(noise_variance)
        self.field = field
        self.truth = np.asarray(field(world.centres), dtype=float).reshape(world.shape)
        h = world.spacing
        k = int(np.ceil(self.half / h)) + 1
        di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
        self._di, self._dj = dj.ravel(), di.ravel()  # rows (y) then columns (x), C order

    @classmethod
    def from_config(cls, config: Any, world: World, field: Any) -> FootprintSensor:
        """The registry's factory (``sensing.kind = "footprint"``): ``field.noise_variance``
        and ``sensing.shape``, ``size``, ``radius``."""
        sc = config.sensing
        return cls(
            world,
            field,
            config.field.noise_variance,
            shape=sc.shape,
            size=sc.size,
            radius=sc.radius,
        )

    def measure(
        self, positions: np.ndarray, rng: np.random.Generator, t: float | None = None
    ) -> Measurements:
        w = self.world
        when = _time(t)
        pos = np.asarray(positions, dtype=float).reshape(-1, 2)
        x0, _, y0, _ = w.domain
        h = w.spacing
        ci = np.rint((pos[:, 0] - x0) / h - 0.5).astype(np.intp)
        cj = np.rint((pos[:, 1] - y0) / h - 0.5).astype(np.intp)
        jj = cj[:, None] + self._di[None, :]
        ii = ci[:, None] + self._dj[None, :]
        inside = (ii >= 0) & (ii < w.nx) & (jj >= 0) & (jj < w.ny)
        cx = x0 + (ii + 0.5) * h
        cy = y0 + (jj + 0.5) * h
        dx, dy = cx - pos[:, 0:1], cy - pos[:, 1:2]
        if self.shape == "square":
            inside &= (np.abs(dx) <= self.half) & (np.abs(dy) <= self.half)
        else:
            inside &= dx * dx + dy * dy <= self.half * self.half
        robots = np.nonzero(inside)[0]
        j, i = jj[inside], ii[inside]
        points = np.column_stack([cx[inside], cy[inside]])
        if when is None:
            values = self.truth[j, i]
        else:
            values = np.asarray(self.field(points, when), dtype=float)
        if self.noise_variance > 0:
            values = values + rng.normal(0.0, np.sqrt(self.noise_variance), size=values.shape)
        return Measurements(points, values, robots)
