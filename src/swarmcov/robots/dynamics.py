"""Robot dynamics: how a navigator's velocity becomes the robot's motion (``robots.dynamics``).

A dynamics model stands between the navigator and the robots' positions in every navigation
step of a :class:`~swarmcov.Mission`:

1. the navigator (HRVO) chooses a velocity for every robot's disc, as for ideal robots;
2. :meth:`Dynamics.propose` turns it into a velocity of the robot's centre that the robot can
   take (within its speed, turn-rate or acceleration limits);
3. the mission projects those through the exact safety layer
   (:func:`~swarmcov.navigation.safety.safe_velocities`) on the robots' real discs, which only
   scales each centre's velocity down (a fraction in ``[0, 1]``): no two centres come closer
   than ``2 r`` and no centre closer than ``r`` to an obstacle or a wall (the discs never
   overlap nor enter an obstacle), during the whole step, the motion the robot really makes;
4. :meth:`Dynamics.commit` takes the realised velocities (the robot's new velocity, heading).

``single_integrator`` (the default) is the ideal point of the paper: it sets :attr:`ideal`, and
the mission then takes the navigator's velocity as it is, as it always has (the same bytes).

The models
----------
- ``single_integrator``: ``x' = u``.
- ``double_integrator`` (``a_max``, m/s^2, default 1): the velocity changes by at most
  ``a_max * dt`` a step toward the navigator's. The safety projection has the last word: where
  it must slow a robot more than ``a_max`` allows (an emergency stop) it does, and
  :attr:`DoubleIntegrator.hard_brakes` counts those robot-steps.
- ``unicycle`` (``omega_max`` rad/s, default 4; ``lookahead`` m, default half the radius;
  ``heading`` rad, the start heading of every robot, default 0): the pose ``(x, y, theta)``,
  commands a forward speed ``v`` in ``[-v_max, v_max]`` (``navigation.v_max``) and a turn rate
  ``omega`` in ``[-omega_max, omega_max]``. A step drives ``v dt`` straight along the heading,
  then turns by ``omega dt`` (the disc is round: the turn itself moves nothing), so the
  projection in step 3 is exact for the motion the robot makes.

The unicycle: the near-identity diffeomorphism, and why
-------------------------------------------------------
The unicycle's centre ``c`` cannot move sideways, but the point ``p = c + l h`` at distance
``l = lookahead`` ahead of the wheel axle (``h = (cos theta, sin theta)``) can move in any
direction: its velocity is ``v h + l omega h_perp``, so a velocity ``u`` is realised exactly
for it by ``v = u . h`` and ``omega = (u . h_perp) / l`` (within the bounds). As ``l`` shrinks
the point comes to the centre (the map is near the identity); Snape et al.'s effective centre
of a differential-drive robot (HRVO, IEEE T-RO 27(4), 2011) is the same point, planned with the
radius grown to ``r + l``.

swarmcov gives HRVO the robots' real discs (centre ``c``, radius ``r``, the planner's and the
goals' geometry) and realises its velocity ``u`` through the point ahead: the centre then moves
at ``(u . h) h``, turning toward ``u`` at up to ``omega_max``. Planning the effective centres
with discs grown by ``l`` was measured and rejected: HRVO then keeps the point ``r + l + c``
from the obstacles, a goal resolved ``r + c`` from one (as the planner and the partition place
them) is out of the point's reach, and isolated robots stalled (Scenario 2, five iterations:
399 stalled robot-steps grown, 30 with the points ahead at radius ``r``, none with the centres).
The realised motion differs from HRVO's by its sideways part; the safety projection on the
real discs (step 3), not a grown radius, is the guarantee. With ``u = k (g - c)`` (the
mission's preferred velocity, free of neighbours) ``d |g - c|^2 / dt = -2 k ((g - c) . h)^2``
and the heading turns toward the goal, so a free robot comes to its goal.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..config.rules import FiniteFloat, PositiveFloat, check_arguments
from ..config.stages import own_params

__all__ = [
    "DoubleIntegrator",
    "DoubleIntegratorParams",
    "Dynamics",
    "SingleIntegrator",
    "Unicycle",
    "UnicycleParams",
]


class Dynamics:
    """The interface of a dynamics model (see the module's docstring), and the ideal one's
    defaults. Arrays handed in are never changed; the model replaces its own arrays, never
    changes them in place (a mission's roll-back restores a shallow copy of its attributes)."""

    #: True: the navigator's velocity is the robots' (the mission's own step, the same bytes).
    ideal = False

    def __init__(self) -> None:
        self.headings: list[np.ndarray] = []  # the heading at every recorded step

    @classmethod
    def from_config(cls, config: Any, world: Any) -> Any:
        """The registry's factory (``robots.dynamics``): a model without parameters."""
        return cls()

    def reset(self, centres: np.ndarray) -> None:
        """Start from rest at ``centres (n, 2)``."""

    def propose(self, desired: np.ndarray, dt: float) -> np.ndarray:
        """The centres' velocities ``(n, 2)`` the robots can take toward the navigator's
        ``desired (n, 2)``."""
        return desired

    def commit(self, realised: np.ndarray, dt: float) -> None:
        """The centres moved at ``realised (n, 2)`` (the proposal, each scaled by a fraction in
        ``[0, 1]``) for ``dt``."""

    @property
    def heading(self) -> np.ndarray | None:
        """The robots' headings ``(n,)`` in radians, or None for a model without one."""
        return None

    def record(self, step: int) -> None:
        """Keep the heading of navigation step ``step`` (0: the start) for the trajectory;
        a step recorded again (after a roll-back) replaces the later ones."""
        h = self.heading
        if h is None:
            return
        del self.headings[step:]
        self.headings.append(h)


class SingleIntegrator(Dynamics):
    """The ideal point: it takes the navigator's velocity at once."""

    ideal = True


@dataclass(frozen=True)
class DoubleIntegratorParams:
    """``a_max``: the largest change of velocity per second (m/s^2, a number > 0)."""

    a_max: PositiveFloat = 1.0


class DoubleIntegrator(Dynamics):
    """``x'' = a``, ``|a| <= a_max``: each step the velocity moves toward the navigator's by at
    most ``a_max * dt``. :attr:`hard_brakes` counts the robot-steps where the safety projection
    slowed a robot more than ``a_max`` allows."""

    Params = DoubleIntegratorParams

    @check_arguments
    def __init__(self, a_max: PositiveFloat) -> None:
        super().__init__()
        self.a_max = float(a_max)
        self.velocity = np.zeros((0, 2))
        self.hard_brakes = 0

    @classmethod
    def from_config(cls, config: Any, world: Any) -> DoubleIntegrator:
        """``robots.dynamics = "double_integrator"`` with ``a_max``."""
        return cls(**own_params(cls, config.robots))

    def reset(self, centres: np.ndarray) -> None:
        self.velocity = np.zeros_like(centres, dtype=float)
        self.hard_brakes = 0

    def propose(self, desired: np.ndarray, dt: float) -> np.ndarray:
        change = desired - self.velocity
        size = np.sqrt(change[:, 0] * change[:, 0] + change[:, 1] * change[:, 1])
        limit = self.a_max * dt
        scale = np.where(size > limit, limit / np.maximum(size, 1e-300), 1.0)
        return self.velocity + change * scale[:, None]

    def commit(self, realised: np.ndarray, dt: float) -> None:
        change = np.linalg.norm(realised - self.velocity, axis=1)
        self.hard_brakes += int(np.count_nonzero(change > self.a_max * dt * (1.0 + 1e-9)))
        self.velocity = np.array(realised, dtype=float)


@dataclass(frozen=True)
class UnicycleParams:
    """``omega_max``: the largest turn rate (rad/s, > 0); ``lookahead``: the distance of the
    steered point ahead of the wheel axle (m, > 0; default half of ``robots.radius``);
    ``heading``: every robot's heading at the start (rad, counter-clockwise from +x)."""

    omega_max: PositiveFloat = 4.0
    lookahead: PositiveFloat | None = None
    heading: FiniteFloat = 0.0


class Unicycle(Dynamics):
    """The unicycle (differential drive), the navigator's velocities realised by the point
    ``lookahead`` ahead of its axle (see the module's docstring): pose ``(x, y, theta)``,
    commands ``v`` in ``[-v_max, v_max]`` and ``omega`` in ``[-omega_max, omega_max]``."""

    Params = UnicycleParams

    @check_arguments
    def __init__(
        self,
        v_max: PositiveFloat,
        omega_max: PositiveFloat,
        lookahead: PositiveFloat,
        heading: FiniteFloat = 0.0,
    ) -> None:
        super().__init__()
        self.v_max, self.omega_max = float(v_max), float(omega_max)
        self.lookahead = float(lookahead)
        self.start_heading = float(heading)
        self.theta = np.zeros(0)
        self.v = np.zeros(0)
        self.omega = np.zeros(0)

    @classmethod
    def from_config(cls, config: Any, world: Any) -> Unicycle:
        """``robots.dynamics = "unicycle"`` with ``omega_max``, ``lookahead`` (default half of
        ``robots.radius``) and ``heading``, at the mission's speed limit."""
        rc = config.robots
        p = {**asdict(UnicycleParams()), **own_params(cls, rc)}
        lookahead = p["lookahead"] if p["lookahead"] is not None else 0.5 * rc.radius
        return cls(config.navigation.v_max, p["omega_max"], lookahead, p["heading"])

    def reset(self, centres: np.ndarray) -> None:
        n = len(centres)
        self.theta = np.full(n, _wrap(self.start_heading))
        self.v = np.zeros(n)
        self.omega = np.zeros(n)

    @property
    def heading(self) -> np.ndarray:
        return self.theta

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        h = np.column_stack([np.cos(self.theta), np.sin(self.theta)])
        return h, np.column_stack([-h[:, 1], h[:, 0]])

    def commands(self, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(v, omega)`` ``(n,)`` each, within the bounds, that move the point ahead at
        ``desired (n, 2)``."""
        h, side = self._axes()
        v = np.clip(desired[:, 0] * h[:, 0] + desired[:, 1] * h[:, 1], -self.v_max, self.v_max)
        along = desired[:, 0] * side[:, 0] + desired[:, 1] * side[:, 1]
        omega = np.clip(along / self.lookahead, -self.omega_max, self.omega_max)
        return v, omega

    def propose(self, desired: np.ndarray, dt: float) -> np.ndarray:
        v, self.omega = self.commands(desired)
        h, _ = self._axes()
        return v[:, None] * h

    def commit(self, realised: np.ndarray, dt: float) -> None:
        h, _ = self._axes()
        forward = realised[:, 0] * h[:, 0] + realised[:, 1] * h[:, 1]
        self.v = np.clip(forward, -self.v_max, self.v_max)  # (v h) . h rounded within bounds
        self.theta = _wrap(self.theta + self.omega * dt)


def _wrap(angle: Any) -> Any:
    """``angle`` in ``[-pi, pi)``."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi
