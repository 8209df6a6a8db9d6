"""Drive robots that live elsewhere: another simulator, a testbed, real hardware.

:class:`Driver` is a :class:`~swarmcov.Mission` whose robots are moved by somebody else. At the
robots' own control rate the caller reports where they are and gets back what they are to do::

    driver = swarmcov.Driver(config, seed=0)
    while not driver.done:
        commands = driver.update(poses, t=clock())     # poses (n, 2), or (n, 3) with headings
        send(commands)                                  # velocities (n, 2), or (v, omega)

Every update runs what the mission runs: at the start of an iteration the measurement, the
estimate, the partition, the controller's decision and the planning (``Mission.observe()`` and
the first half of ``Mission.act()``), then at every navigation step the navigator (and the
robots' dynamics, ``robots.dynamics``) toward the planned waypoints; the iteration ends when
the strategy says so, as in the mission. Given the poses an ideal simulator computes from the
commands (``p + dt v``), the driver's result is the built-in mission's, bit for bit.

Time: without ``t`` every update is one navigation step of ``navigation.dt``. With ``t`` (the
caller's clock, seconds, non-decreasing) a step is taken at the first update at or after each
``navigation.dt`` of the caller's time since the first update; the updates in between return
the commands of the step under way again (a zero-order hold). The commands are safe (the exact
safety projection, :mod:`swarmcov.navigation.safety`) for robots that follow them for
``navigation.dt``: a control loop slower than that should set ``navigation.dt`` to its period.

Commands: poses ``(n, 2)`` get velocities ``(n, 2)`` (m/s, world frame). Poses ``(n, 3)``
(``x, y, heading`` in radians) need ``robots.dynamics = "unicycle"`` and get ``(v, omega)``
``(n, 2)``: the forward speed within ``navigation.v_max`` and the turn rate within
``robots.omega_max`` (:class:`~swarmcov.robots.Unicycle`: the navigator's velocity realised
through the point ahead of the axle, the straight motion along the reported heading projected
through the safety layer).

Measurements: with ``sensing="model"`` (the default) the driver measures with the
configuration's sensor model at the reported positions, as the mission does (a field known to
the simulation). With ``sensing="external"`` the robots measure: ``update(...,
measurements=rows)`` takes rows ``(m, 4)`` of ``robot, x, y, value``, filed with the next
measurement of the mission (the start of the next iteration, or the next ``sensing.every_steps``
along the way).

A driver is not all or nothing as a mission's step is: an error inside :meth:`Driver.update`
leaves it broken (every later call raises ``RuntimeError``); build a new one.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from ..config import Config
from ..mission.blas import one_blas_thread
from ..record import Result
from ..sensing import Measurements
from .dynamics import Unicycle

__all__ = ["Driver"]


class _ExternalSensor:
    """The robots' own measurements, handed over by :meth:`Driver.update`: each measurement
    of the mission files those queued since the last."""

    def __init__(self) -> None:
        self.queued: list[np.ndarray] = []

    def measure(self, positions: np.ndarray, rng: np.random.Generator) -> Measurements:
        rows = np.concatenate(self.queued) if self.queued else np.zeros((0, 4))
        self.queued = []
        return Measurements(
            np.ascontiguousarray(rows[:, 1:3]),
            np.ascontiguousarray(rows[:, 3]),
            rows[:, 0].astype(np.intp),
        )


class Driver:
    """A mission whose robots move elsewhere (see the module's docstring).

    ``config``: a :class:`~swarmcov.Config`; ``seed``: the mission's seed; ``sensing``:
    ``"model"`` or ``"external"``.
    """

    def __init__(
        self, config: Config, seed: int = 0, *, sensing: Literal["model", "external"] = "model"
    ) -> None:
        from ..mission import Mission

        if sensing not in ("model", "external"):
            raise ValueError(f"sensing: must be 'model' or 'external', got {sensing!r}")
        self._make = lambda c: Mission(c, seed)
        self.sensing = sensing
        self._build(config)
        self._steps: Any = None  # the navigation of the iteration under way (a generator)
        self._held = np.zeros((self.n, 2))
        self._next_t: float | None = None
        self._t: float | None = None
        self._broken = False

    def _build(self, config: Config) -> None:
        self.mission = self._make(config)
        self.n = len(self.mission.recorder.positions[0])  #: the number of robots
        if self.sensing == "external":
            self.mission.sensor = _ExternalSensor()

    # ------------------------------------------------------------------ public view

    @property
    def start_positions(self) -> np.ndarray:
        """Where the configuration starts the robots ``(n, 2)`` (a copy)."""
        return np.array(self.mission.recorder.positions[0])

    @property
    def done(self) -> bool:
        """Whether the mission is over (every later update returns zero commands)."""
        return self._steps is None and self.mission.done

    @property
    def iteration(self) -> int:
        """The iteration under way (0 before the first update)."""
        return self.mission._state.iteration + (self._steps is not None)

    def result(self) -> Result:
        """The :class:`~swarmcov.record.Result` so far: the positions are those reported at
        every navigation step."""
        return self.mission.result()

    # ------------------------------------------------------------------ the loop
    def update(self, poses: Any, measurements: Any = None, t: float | None = None) -> np.ndarray:
        """The commands ``(n, 2)`` for robots at ``poses`` (see the module's docstring).

        ``poses``: ``(n, 2)`` positions or ``(n, 3)`` positions and headings, in the
        configuration's frame; ``measurements``: rows ``(m, 4)`` ``robot, x, y, value``
        (``sensing="external"`` only); ``t``: the caller's clock in seconds (non-decreasing;
        None: every update is one step). Bad input raises ``ValueError`` or ``TypeError``
        naming it, before anything changes."""
        if self._broken:
            raise RuntimeError("driver: an earlier update failed; build a new Driver")
        positions, heading = self._check_poses(poses)
        rows = self._check_measurements(measurements)
        t = self._check_time(t)
        if rows is not None:
            self.mission.sensor.queued.append(rows)
        if t is not None and self._next_t is not None and t < self._next_t:
            return self._held.copy()  # within the step under way
        try:
            with one_blas_thread():
                commands = self._advance(positions, heading)
        except BaseException:
            self._broken = True
            raise
        if t is not None:
            dt = self.mission.config.navigation.dt
            self._next_t = t + dt if self._next_t is None else self._next_t + dt
        self._held = commands
        return commands.copy()

    def _advance(self, positions: np.ndarray, heading: np.ndarray | None) -> np.ndarray:
        """One navigation step from ``positions``: the next iteration's first if the last has
        ended."""
        m = self.mission
        if heading is not None:
            dyn = m.dynamics
            assert isinstance(dyn, Unicycle)
            dyn.theta = heading
        if self._steps is not None:
            try:
                return self._commands(self._steps.send(positions), heading)
            except StopIteration:
                self._steps = None
                m._end_act(m._state.iteration + 1)
        elif self.iteration == 0:
            m = self._start(positions, heading)
        else:
            m._state.positions = positions  # where the robots are at the iteration's start
        while not m.done:
            observation = m.observe()
            decision = None
            if m.decision_needed:
                with m.recorder.timed("partition"):
                    decision = m.controller.decide(observation, m.rng)
            it = m._begin_act(decision)
            self._steps = m._navigation(it)
            try:
                return self._commands(next(self._steps), heading)
            except StopIteration:  # an iteration without a step (the threshold was met)
                self._steps = None
                m._end_act(it)
        return np.zeros((self.n, 2))

    def _start(self, positions: np.ndarray, heading: np.ndarray | None) -> Any:
        """The mission, from where the robots are at the first update: one started at
        ``robots.positions`` (checked by the configuration) when they are not where the
        configuration starts them."""
        m = self.mission
        if not np.array_equal(positions, m.recorder.positions[0]):
            self._build(m.config.replace_keys({"robots.positions": positions.tolist()}))
            m = self.mission
        if heading is not None:
            m.dynamics.theta = heading
            m.dynamics.record(0)
        return m

    def _commands(self, velocities: np.ndarray, heading: np.ndarray | None) -> np.ndarray:
        if heading is None:
            return np.array(velocities, dtype=float)
        dyn = self.mission.dynamics
        assert isinstance(dyn, Unicycle)
        return np.column_stack([dyn.v, dyn.omega])  # the committed (realised) commands

    # ------------------------------------------------------------------ checks
    def _check_poses(self, poses: Any) -> tuple[np.ndarray, np.ndarray | None]:
        n = self.n
        try:
            p = np.array(poses, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(
                f"driver.update: poses must be real numbers ({n}, 2) or ({n}, 3): {exc}"
            ) from None
        if p.ndim != 2 or p.shape[0] != n or p.shape[1] not in (2, 3):
            raise ValueError(
                f"driver.update: poses must have shape ({n}, 2) or ({n}, 3), got {p.shape}"
            )
        bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
        if len(bad):
            raise ValueError(
                f"driver.update: poses must be finite, got {p[bad[0]].tolist()} for robot {bad[0]}"
            )
        unicycle = isinstance(self.mission.dynamics, Unicycle)
        if p.shape[1] == 3 and not unicycle:
            raise ValueError(
                "driver.update: poses (n, 3) carry headings: set robots.dynamics = 'unicycle' "
                f"(got {self.mission.config.robots.dynamics!r}) or give positions (n, 2)"
            )
        if p.shape[1] == 2 and unicycle:
            raise ValueError(
                "driver.update: robots.dynamics = 'unicycle' needs poses (n, 3): x, y, heading"
            )
        positions = np.ascontiguousarray(p[:, :2])
        heading = None if p.shape[1] == 2 else np.ascontiguousarray(p[:, 2])
        return positions, heading

    def _check_measurements(self, measurements: Any) -> np.ndarray | None:
        if measurements is None:
            return None
        if self.sensing != "external":
            raise ValueError(
                "driver.update: measurements given to a driver that measures with the sensor "
                "model; build it with sensing='external'"
            )
        try:
            rows = np.array(measurements, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"driver.update: measurements must be rows (m, 4): {exc}") from None
        rows = rows.reshape(0, 4) if rows.size == 0 else rows
        if rows.ndim != 2 or rows.shape[1] != 4:
            raise ValueError(
                f"driver.update: measurements must be rows (m, 4) of robot, x, y, value, got "
                f"shape {rows.shape}"
            )
        if not np.isfinite(rows).all():
            raise ValueError("driver.update: measurements must be finite")
        robot = rows[:, 0]
        if np.any((robot != np.round(robot)) | (robot < 0) | (robot >= self.n)):
            raise ValueError(
                f"driver.update: measurements' robot column must hold robot indices 0 to "
                f"{self.n - 1}"
            )
        return rows

    def _check_time(self, t: Any) -> float | None:
        if t is None:
            if self._t is not None:
                raise ValueError("driver.update: t must be given at every update once given")
            return None
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise TypeError(f"driver.update: t must be a number of seconds, got {t!r}")
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"driver.update: t must be finite, got {t}")
        if self._t is not None and t < self._t:
            raise ValueError(f"driver.update: t must not decrease, got {t} after {self._t}")
        if self._t is None and self.iteration > 0:
            raise ValueError("driver.update: t must be given at every update or never")
        self._t = t
        return t
