"""The ten kinds of pluggable stage, one :class:`typing.Protocol` each, with exactly what the
mission and the built-in stages call on them.

A stage is built by its registry factory (:data:`swarmcov.registry.KINDS`) and called by the
mission (:class:`swarmcov.Mission`) in the order of ``docs/architecture.md``. Any object with
these members will do: the protocols are structural (``isinstance(stage, Sensor)`` checks that
the members exist) and :func:`swarmcov.testing.check_stage` checks what they return.

Shapes: points and positions ``(n, 2)`` or ``(q, 2)``, grid fields and masks ``(ny, nx)``, flat
cell indices ``j * nx + i``; arrays given to a stage are read-only (a stage copies what it
changes) and arrays it returns are new (the mission keeps them).

=============  ==========================================================================
kind           members
=============  ==========================================================================
``field``      ``field(points (q, 2)) -> (q,)``
``sensor``     ``measure(positions (n, 2), rng) -> Measurements``
``estimator``  ``attach_grid(grid)``, ``add(points, values)``, ``grid_mean_variance()``
``partition``  ``generators(iteration, positions, previous)``, ``split(...) -> Cells``
``controller`` ``decide(observation, rng) -> Decision``
``planner``    ``labels``, ``reachable``, ``components_of``, ``resolve_goals``,
               ``plan_many``, ``geodesic_to_cells``
``navigator``  ``step(positions, velocities, preferred) -> velocities``
``strategy``   ``keeps_decisions``, ``iteration_over(arrived, step)``, ``mission_over(state)``
``dynamics``   ``ideal``, ``headings``, ``reset(centres)``, ``propose(desired, dt)``,
               ``commit(realised, dt)``, ``heading``, ``record(step)``
``communication`` ``perfect``; when not perfect, ``links(positions) -> (n, n)``,
               ``loss_probability``, ``latency_steps``, ``bandwidth``
=============  ==========================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .controllers.base import Decision, Observation
    from .mission.state import MissionState
    from .partition import Cells
    from .sensing import Measurements

__all__ = [
    "PROTOCOLS",
    "Communication",
    "Controller",
    "Dynamics",
    "Estimator",
    "Field",
    "Navigator",
    "Partition",
    "Planner",
    "Sensor",
    "Strategy",
    "members",
]


@runtime_checkable
class Field(Protocol):
    """The true sensory function: ``field(points (q, 2)) -> values (q,)`` float, finite, one
    value per point whatever the other points are. The mission evaluates it once on the grid's
    cell centres (the truth the metrics compare against); the built-in sensors sample it. A
    field that moves sets ``time_varying = True`` and takes ``field(points, t)`` (mission time
    in seconds): the mission then evaluates it at the times it measures and scores
    (docs/dynamic.md)."""

    def __call__(self, points: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Sensor(Protocol):
    """``measure(positions (n, 2), rng) -> Measurements(points (q, 2), values (q,), robots
    (q,))`` (:class:`swarmcov.sensing.Measurements`): what the robots at ``positions`` measure
    and which robot (row of ``positions``) took each value. Noise comes from ``rng``, the
    mission's one generator, so that a seed gives the same measurements. On a field that moves
    the mission calls ``measure(positions, rng, t=t)``."""

    def measure(self, positions: np.ndarray, rng: np.random.Generator) -> Measurements: ...


@runtime_checkable
class Estimator(Protocol):
    """The estimate of the sensory function from the measurements.

    ``attach_grid(grid (q, 2))`` once, after the factory; ``add(points (m, 2), values (m,))``
    with every batch of measurements (``m`` may be 0); ``grid_mean_variance() -> (mean (q,),
    variance (q,))``, the posterior at the grid's points, variance >= 0. The mission reads the
    posterior once an iteration and keeps the arrays, so each read returns new ones. After a
    step that raised, the mission rebuilds the estimator by replaying these calls on a new one
    (:mod:`swarmcov.mission.atomic`): the same calls must give the same bytes.

    The built-ins offer ``predict(points) -> (mean, variance)`` and ``n_points`` too; the
    mission does not call them.
    """

    def attach_grid(self, grid: np.ndarray) -> None: ...

    def add(self, points: np.ndarray, values: np.ndarray) -> None: ...

    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class Partition(Protocol):
    """``generators(iteration, positions (n, 2), previous_centroids (n, 2)) -> (n, 2)``, the
    generators of the 1-based ``iteration``; ``split(generators (n, 2), density (ny, nx),
    reachable (ny, nx) bool, robot_components (n,) int) -> Cells`` (:class:`swarmcov.partition.
    Cells`): ``labels (ny, nx)`` int (the robot of each cell, -1 outside free space),
    ``raw_centroids (n, 2)``, ``centroids (n, 2)`` (relocated to where each robot can go) and
    ``moved (n,)`` bool (relocated)."""

    def generators(
        self, iteration: int, positions: np.ndarray, previous_centroids: np.ndarray
    ) -> np.ndarray: ...

    def split(
        self,
        generators: np.ndarray,
        density: np.ndarray,
        reachable: np.ndarray,
        robot_components: np.ndarray,
    ) -> Cells: ...


@runtime_checkable
class Controller(Protocol):
    """``decide(observation, rng) -> Decision(goals (n, 2) float, explore (n,) bool)``: every
    robot's goal from the :class:`~swarmcov.controllers.Observation` (read-only arrays, valid
    during the call only: keep copies, not references). Randomness comes from ``rng``."""

    def decide(self, observation: Observation, rng: np.random.Generator) -> Decision: ...


@runtime_checkable
class Planner(Protocol):
    """Where robots can go and the routes there.

    - ``labels (ny, nx)`` int: the connected components of the reachable cells, numbered from
      1; 0 marks cells no robot can stand on. ``reachable (ny, nx)`` bool: those cells.
    - ``components_of(points (n, 2)) -> (n,)`` int: the component of each point.
    - ``resolve_goals(starts (n, 2), goals (n, 2)) -> (n, 2)``: each goal, or the nearest
      point the robot at its start can reach when it cannot reach the goal.
    - ``plan_many(starts (n, 2), goals (n, 2)) -> routes``: one ``(k, 2)`` array of waypoints
      per robot, ``k >= 1``, the last one its (resolved) goal.
    - ``geodesic_to_cells(sources (s,), cells (t,)) -> (s, t)``: path lengths from reachable
      source cells to any cells (flat indices), never shorter than the straight line. The
      default partition and the baseline controllers take it for ``partition.distance =
      "geodesic"`` (the default); a planner without path lengths of its own can return the
      straight-line distances between the cell centres.

    Optional: ``geodesic_voronoi(generators (n, 2)) -> labels (ny, nx)``, the free cells
    labelled by the generator nearest by path, which ``partition.cells = "geodesic"`` needs.
    """

    labels: np.ndarray
    reachable: np.ndarray

    def components_of(self, points: np.ndarray) -> np.ndarray: ...

    def resolve_goals(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray: ...

    def plan_many(self, starts: np.ndarray, goals: np.ndarray) -> Sequence[np.ndarray]: ...

    def geodesic_to_cells(self, sources: np.ndarray, cells: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Navigator(Protocol):
    """``step(positions (n, 2), velocities (n, 2), preferred (n, 2)) -> (n, 2)``: the velocities
    for the next time step, from the robots' positions and velocities and the velocities they
    would like. The mission moves every robot by ``velocities * dt``; no two robots may then
    come closer than twice the radius, nor any robot closer than its radius to an obstacle or
    the domain's boundary.

    Optional: ``origin``, a ``(2,)`` array (or None): the navigator takes positions relative
    to it (:class:`~swarmcov.navigation.HRVONavigator`'s, far from 0).
    """

    def step(
        self, positions: np.ndarray, velocities: np.ndarray, preferred: np.ndarray
    ) -> np.ndarray: ...


@runtime_checkable
class Strategy(Protocol):
    """``keeps_decisions`` bool: robots not at their goal keep their decision at the next
    iteration. ``iteration_over(arrived (n,) bool, step) -> bool`` after every navigation step
    (``step``: 1-based within the iteration); ``mission_over(state) -> bool`` between
    iterations (``state``: :attr:`swarmcov.Mission.state`)."""

    keeps_decisions: bool

    def iteration_over(self, arrived: np.ndarray, step: int) -> bool: ...

    def mission_over(self, state: MissionState) -> bool: ...


@runtime_checkable
class Dynamics(Protocol):
    """How a navigator's velocity becomes the robots' motion (:mod:`swarmcov.robots.dynamics`).

    ``ideal`` bool: the navigator's velocity is the robots' (the mission then calls neither
    ``propose`` nor ``commit``). ``reset(centres (n, 2))`` at the start; every navigation step
    ``propose(desired (n, 2), dt) -> (n, 2)``, the centres' velocities the robots can take, then
    ``commit(realised (n, 2), dt)`` with the proposal after the safety projection (each row
    scaled by a fraction in ``[0, 1]``). ``heading``: the headings ``(n,)`` in radians, or None;
    ``record(step)`` keeps the heading of navigation step ``step`` in ``headings`` (a list, one
    ``(n,)`` array per recorded step; a step recorded again replaces the later ones)."""

    ideal: bool
    headings: list[np.ndarray]

    def reset(self, centres: np.ndarray) -> None: ...

    def propose(self, desired: np.ndarray, dt: float) -> np.ndarray: ...

    def commit(self, realised: np.ndarray, dt: float) -> None: ...

    @property
    def heading(self) -> np.ndarray | None: ...

    def record(self, step: int) -> None: ...


@runtime_checkable
class Communication(Protocol):
    """The radio (:mod:`swarmcov.communication.models`). ``perfect`` bool: every robot knows
    everything at once (the mission then runs centralised and calls nothing else). A model
    that is not perfect also has ``links(positions (n, 2)) -> (n, n)`` bool, symmetric and
    False on the diagonal (who hears whom at this navigation step), and the message rules
    ``loss_probability`` (in ``[0, 1]``), ``latency_steps`` (an integer >= 0) and
    ``bandwidth`` (an integer >= 1, or None: unlimited), which
    :func:`swarmcov.testing.check_stage` checks too."""

    perfect: bool


PROTOCOLS: dict[str, type] = {
    "field": Field,
    "sensor": Sensor,
    "estimator": Estimator,
    "partition": Partition,
    "controller": Controller,
    "planner": Planner,
    "navigator": Navigator,
    "strategy": Strategy,
    "dynamics": Dynamics,
    "communication": Communication,
}
"""The protocol of each kind of :data:`swarmcov.registry.KINDS`."""


def members(protocol: type) -> tuple[str, ...]:
    """The names a stage of ``protocol`` must have, attributes first, in their order."""
    names = list(protocol.__dict__.get("__annotations__", {}))
    for name, value in protocol.__dict__.items():
        public = not name.startswith("_") or name == "__call__"
        if public and (callable(value) or isinstance(value, property)) and name not in names:
            names.append(name)
    return tuple(names)
