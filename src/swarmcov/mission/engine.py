"""Mission: Algorithm 1 of the paper as a steppable engine, with the strategies of Algorithm 4.

Each iteration ``j`` (:meth:`Mission.step`):

1. **Estimation**: every robot measures with the sensor at its position; the estimator is
   updated and gives the posterior mean and variance on the grid.
2. **Partition**: the partition stage (grid Voronoi of the free cells around the generators:
   the robots at ``j = 1``, then the previous centroids) gives cells, masses and centroids with
   the clipped estimate, unreachable centroids relocated.
3. **Controller**: every robot's decision and goal (the paper's: MV_i, Bernoulli(MV_i)
   explore/exploit, variance suppression, coinciding goals).
4. **Planning**: line of sight, else A* waypoints.
5. **Navigation**: navigator steps until the strategy ends the iteration or the timeout; robots
   with dynamics (``robots.dynamics``, :mod:`swarmcov.robots.dynamics`) take what their limits
   allow of the navigator's velocity, projected through the exact safety layer.

:meth:`Mission.observe` runs 1 and 2 and returns the controller's
:class:`~swarmcov.controllers.Observation`; :meth:`Mission.act` takes a decision and runs 4, 5
and the recording; :meth:`Mission.step` is ``act(controller.decide(observe()))``.

The mission ends after ``mission.iterations`` iterations, as soon as mission time reaches
``mission.time_limit_s`` (mid-iteration if need be), when the strategy says so, or right after
the measurement of an iteration whose maximum posterior variance over the swarm's reachable free
space (the reachable cells of the components the robots start in) is below
``mission.var_threshold``.

The mission owns the state and calls the stages in order; no stage reaches into another.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from .. import registry
from ..communication.network import Network
from ..communication.views import RobotEstimators, disagreement, local_views
from ..config import Config, check_resources
from ..controllers import Decision, Observation
from ..estimation import resolve_method
from ..navigation import HRVONavigator, obstacle_segments
from ..navigation.safety import MARGIN_REL, safe_velocities
from ..partition import coverage_cost
from ..planning import PaddedRoutes, segment_clear
from ..record import METRIC_COLUMNS, Result, metric_columns, provenance
from ..seeds import check_seed
from ..sensing import Measurements
from ..world.precision import check_precision
from .atomic import checkpoint, roll_back
from .blas import one_blas_thread
from .decision import check_decision
from .recorder import STALL_FRACTION, STALL_WINDOW, Recorder
from .setup import Space, build_world, grown_obstacles, start_positions
from .state import MissionState, readonly

__all__ = ["Mission", "Space", "build_world", "run", "start_positions"]

ProgressCallback = Callable[[int, int, dict[str, float]], None]

#: Navigation steps between two looks for robots held behind an obstacle (:meth:`_reroute`).
REROUTE_STEPS = STALL_WINDOW // 4


def _check_seed(seed: Any) -> int:
    return check_seed(seed, "seed")


class Mission:
    """One coverage mission, stepped iteration by iteration.

    >>> mission = Mission(load_scenario("scenario1"), seed=0)      # doctest: +SKIP
    >>> for record in mission:                                      # doctest: +SKIP
    ...     print(record["iteration"], record["max_variance"])
    >>> mission.result().save("runs/s1")                            # doctest: +SKIP

    An iteration is two halves, :meth:`observe` (the measurement, the estimate and the
    partition) and :meth:`act` (the planning, the navigation and the recording), and
    :meth:`step` is ``act(controller.decide(observe()))``; a decision made outside the mission
    (a learning agent's) goes between them:

    >>> while not mission.done:                                     # doctest: +SKIP
    ...     observation = mission.observe()
    ...     row = mission.act(my_goals(observation))                # (n, 2) goals

    The stages are built from the registry by the names in ``config``. The mission's linear
    algebra runs on one BLAS thread, whatever the process's setting: a multi-threaded BLAS may
    sum in another order, and the last bits it changes grow into other trajectories over a long
    mission. A seed thus gives the same bytes in a plain run, in a sweep's worker and under any
    ``OPENBLAS_NUM_THREADS`` (on one machine and library build); parallelism comes from running
    missions side by side (``swarmcov sweep``).
    """

    def __init__(self, config: Config, seed: int = 0) -> None:
        if not isinstance(config, Config):
            raise TypeError(f"config: must be a swarmcov.Config, got {type(config).__name__}")
        self.config = config
        self.seed = _check_seed(seed)
        check_resources(config)  # refuse, before any work, a run that cannot fit in memory
        self._wall0 = time.perf_counter()
        with one_blas_thread():
            self._build()

    # ------------------------------------------------------------------ construction
    def _build(self) -> None:
        c = self.config
        self.rng = np.random.default_rng(self.seed)
        self.world = world = build_world(c)
        check_precision(c, world.domain)  # coordinates fine enough for the clearances
        positions = start_positions(c, world)
        n = len(positions)

        def make(kind: str, name: str, key: str, *args: Any) -> Any:
            return registry.get(kind, name, key=key).factory(c, *args)

        self.field = make("field", c.field.kind, "field.kind", world)
        self.sensor = make("sensor", c.sensing.kind, "sensing.kind", world, self.field)
        # a field that moves (``time_varying``) is called as field(points, t), its sensor as
        # measure(positions, rng, t=t), and the truth follows the mission's time
        self.dynamic = bool(getattr(self.field, "time_varying", False))
        self._truth_t = 0.0
        self.truth = self._truth_at(0.0)
        self.planner = make("planner", c.planning.method, "planning.method", world)
        self.partition = make(
            "partition", c.partition.method, "partition.method", world, self.planner
        )
        self.controller = make(
            "controller", c.controller.name, "controller.name", world, self.planner
        )
        method = resolve_method(c)  # "exact" becomes "auto" where its memory would grow too far

        def new_estimator() -> Any:
            estimator = make("estimator", method, "estimation.method", world)
            estimator.attach_grid(world.centres)
            return estimator

        self._new_estimator = new_estimator
        self.estimator = new_estimator()
        # the estimator's calls in order, for a step's roll-back: (first, end) rows of the
        # recorder's measurements added, None a read of the posterior
        # (an estimator of a moving field, ``temporal``, takes the times of its measurements,
        # (first, end, times), and of its reads, a float)
        self._timed = bool(getattr(self.estimator, "temporal", False))
        self._estimator_calls: list[Any] = []
        self._broken: str | None = None
        self.dynamics = make("dynamics", c.robots.dynamics, "robots.dynamics", world)
        self.dynamics.reset(positions)
        self.dynamics.record(0)
        self.navigator = make("navigator", c.navigation.navigator, "navigation.navigator", world)
        strategy = c.mission.strategy_name
        self.strategy = registry.get("strategy", strategy, key="mission.strategy").factory(c)
        self.radio = make("communication", c.communication.model, "communication.model", world)
        # with a radio (any model but perfect): the network and each robot's own estimator
        self.network: Network | None = None
        self.robot_estimators: RobotEstimators | None = None
        if c.sharing != "central":
            self.network = Network(self.radio, positions)
            self.robot_estimators = RobotEstimators(self.network, new_estimator)
        self._views: tuple[Observation, ...] = ()  # each robot's own, between observe and act
        self._disagreement: list[float] = []

        components = self.planner.labels
        start = self.planner.components_of(positions)
        reachable = self.planner.reachable & np.isin(components, start[start > 0])
        self.space = Space(components, reachable, reachable & world.free)
        self._state = MissionState(
            positions=positions,
            velocities=np.zeros_like(positions),
            mean=np.zeros(world.shape),
            variance=np.ones(world.shape),
            labels=np.full(world.shape, -1, dtype=np.intp),
            generators=positions.copy(),
            centroids=positions.copy(),
            raw_centroids=positions.copy(),
            moved=np.zeros(n, dtype=bool),
            goals=positions.copy(),
            explore=np.zeros(n, dtype=bool),
            arrived=np.ones(n, dtype=bool),  # the status list starts all 0 ("reached")
            routes=tuple(positions[i : i + 1] for i in range(n)),
        )
        nc = c.navigation
        self.recorder = Recorder(
            positions,
            c.robots.radius,
            lambda steps: world.least_clearance(steps, c.robots.radius),
            initial_cost=float(coverage_cost(world, positions, self.truth)),
            stall_distance=STALL_FRACTION * nc.v_max * nc.dt * STALL_WINDOW,
            arrival=nc.delta,
        )
        self._below_threshold = False
        self._posterior_stale = False
        # the observation of the iteration under way and what it logs, between observe and act
        self._pending: tuple[Observation, dict[str, np.ndarray]] | None = None
        self._along: list[tuple[Measurements, float]] = []  # and their times

    # ------------------------------------------------------------------ public view
    @property
    def state(self) -> MissionState:
        """A read-only view of the current state (see :class:`MissionState`)."""
        self._check_usable()
        return self._state.view()

    def _check_usable(self) -> None:
        if self._broken is not None:
            raise RuntimeError(self._broken)

    @property
    def done(self) -> bool:
        """Whether the iteration count, the variance threshold, the time limit or the strategy
        has ended the mission (never while an observed iteration waits for :meth:`act`)."""
        s, mc = self._state, self.config.mission
        if self._pending is not None:
            return False
        if self._below_threshold or s.iteration >= mc.iterations:
            return True
        if mc.time_limit_s is not None and s.time_s >= mc.time_limit_s:
            return True
        return s.iteration > 0 and bool(self.strategy.mission_over(self.state))

    def __iter__(self) -> Iterator[dict[str, Any]]:
        while not self.done:
            yield self.step()

    # ------------------------------------------------------------------ one iteration
    def step(self) -> dict[str, Any]:
        """Run one iteration of Algorithm 1 and return its metrics row: the two halves of
        the iteration with the mission's own controller between them,
        ``act(controller.decide(observe()))`` (the controller is not asked once the variance
        threshold is met: :attr:`decision_needed`).

        A step is all or nothing: when it raises (a stage's error, a ``KeyboardInterrupt``),
        the mission is rolled back to where it was before the step (the state, the random
        generator, the recorder, the estimator, and the attributes of the stages), so that
        stepping again gives the bytes of a run that was never interrupted. The estimator, once
        the step has reached it, is rebuilt by replaying its calls (as long as the estimation
        so far took). If the roll-back itself is interrupted, the mission is broken: every
        later ``step``, ``observe``, ``act``, ``run``, ``result`` and ``state`` raises
        ``RuntimeError``.
        """
        self._check_can_observe("step")
        with one_blas_thread():
            return self._atomic(self._step)

    def observe(self) -> Observation:
        """The first half of an iteration: the measurement, the estimate and the partition.
        Returns what the controller would see (read-only views into the mission, valid until
        the :meth:`act` that completes the iteration); the iteration then waits for
        :meth:`act`. All or nothing, as :meth:`step`: when it raises, the mission is as before.

        >>> observation = mission.observe()                 # doctest: +SKIP
        >>> row = mission.act(observation.centroids)        # every robot to its centroid
        """
        self._check_can_observe("observe")
        with one_blas_thread():
            return self._atomic(self._observe)

    def act(self, decision: Decision | np.ndarray | None) -> dict[str, Any]:
        """The second half of an iteration: the planning, the navigation and the recording,
        toward ``decision``; returns the iteration's metrics row, as :meth:`step` does.

        ``decision``: a :class:`~swarmcov.controllers.Decision` (``goals (n, 2)`` real and
        finite, in domain coordinates; ``explore (n,)`` bool, recorded), or the goals alone
        (recorded with ``explore`` False). A goal that a robot cannot stand on, or that lies in
        another connected component than the robot, is moved to the nearest reachable cell
        centre of the robot's component, and the navigator keeps the robots apart and off the
        obstacles whatever the goals are. Once the variance threshold is met at the
        observation (:attr:`decision_needed` False) every robot stays: ``decision`` may be
        None, and a decision given is checked, then not used.

        The decision is checked before any work (``ValueError`` or ``TypeError`` naming what is
        wrong); ``RuntimeError`` without a pending :meth:`observe`. All or nothing, as
        :meth:`step`: when it raises, the mission is as it was after :meth:`observe`, still
        waiting for its decision.
        """
        self._check_usable()
        if self._pending is None:
            raise RuntimeError(
                "mission.act: no observation is waiting for a decision; call observe() first"
            )
        n, it = len(self._state.positions), self._state.iteration + 1
        checked = check_decision(decision, n, self.decision_needed, it)
        with one_blas_thread():
            return self._atomic(self._act, checked)

    @property
    def decision_needed(self) -> bool:
        """Whether :meth:`act` needs a decision: an observation is pending and the variance
        threshold was not met at its measurement."""
        return self._pending is not None and not self._below_threshold

    def _check_can_observe(self, call: str) -> None:
        self._check_usable()
        if self._pending is not None:
            it = self._pending[0].iteration
            raise RuntimeError(
                f"mission.{call}: iteration {it} was observed and waits for act(decision); "
                "observe() again only after act()"
            )
        if self.done:
            raise RuntimeError("mission: already done; build a new Mission to run again")

    def _atomic(self, call: Callable[..., Any], *args: Any) -> Any:
        """``call(*args)``, rolled back when it raises (see :meth:`step`)."""
        saved = checkpoint(self)
        try:
            return call(*args)
        except BaseException:
            it = saved["state"].iteration + 1
            self._broken = (
                f"mission: iteration {it} was interrupted and could not be rolled back; "
                "build a new Mission"
            )
            roll_back(self, saved)
            self._broken = None
            raise

    def _stages(self) -> tuple[Any, ...]:
        return (
            self.field,
            self.sensor,
            self.planner,
            self.partition,
            self.controller,
            self.navigator,
            self.strategy,
            self.dynamics,
        )

    def _truth_at(self, t: float) -> np.ndarray:
        w = self.world
        if not self.dynamic:
            return self.field(w.centres).reshape(w.shape)
        return np.asarray(self.field(w.centres, t), dtype=float).reshape(w.shape)

    def _follow_truth(self) -> None:
        """A time-varying field's truth at the mission's time (kept until the time moves), and
        the normaliser of ``cost_normalized`` then: the cost of the start positions on it."""
        t = self._state.time_s
        if self.dynamic and t != self._truth_t:
            self.truth, self._truth_t = self._truth_at(t), t
            start = self.recorder.positions[0]
            self.recorder.initial_cost = float(coverage_cost(self.world, start, self.truth))

    def _measure(self, positions: np.ndarray) -> Measurements:
        """The sensor's measurements at ``positions``, at the mission's time."""
        if self.dynamic:
            return self.sensor.measure(positions, self.rng, t=self._state.time_s)
        return self.sensor.measure(positions, self.rng)

    def _add_measurements(
        self, it: int, robots: Any, points: Any, values: Any, times: Any = None
    ) -> None:
        """Record measurements and add them to the estimator (a temporal one with their
        ``times``, default: the mission's time)."""
        first = len(self.recorder.measurements)
        self.recorder.measured(it, robots, points, values)
        end = len(self.recorder.measurements)
        if self._timed:
            if times is None:
                times = np.full(end - first, self._state.time_s)
            self._estimator_calls.append((first, end, times))
            self.estimator.add(points, values, times)
        else:
            self._estimator_calls.append((first, end))
            self.estimator.add(points, values)

    def _posterior(self) -> tuple[np.ndarray, np.ndarray]:
        if self._timed:  # the posterior at the mission's time
            t = float(self._state.time_s)
            self._estimator_calls.append(t)
            return self.estimator.grid_mean_variance(t)
        self._estimator_calls.append(None)
        mean, var = self.estimator.grid_mean_variance()
        return mean, var

    def _step(self) -> dict[str, Any]:
        observation = self._observe()
        decision = None
        if not self._below_threshold:
            with self.recorder.timed("partition"):
                if self.network is None:
                    decision = self.controller.decide(observation, self.rng)
                else:
                    decision = self._decide_locally()
        return self._act(decision)

    def _decide_locally(self) -> Decision:
        """Every robot decides on its own observation (:attr:`local_observations`); only its
        own goal and decision are kept."""
        n = len(self._state.positions)
        goals, explore = np.empty((n, 2)), np.zeros(n, dtype=bool)
        for i, observation in enumerate(self._views):
            d = self.controller.decide(observation, self.rng)
            goals[i], explore[i] = d.goals[i], d.explore[i]
        return Decision(goals=goals, explore=explore)

    @property
    def local_observations(self) -> tuple[Observation, ...]:
        """With a radio (``communication.model`` other than ``"perfect"``), between
        :meth:`observe` and :meth:`act`: each robot's own observation, what robot ``i``
        decides on (its own posterior, and its Voronoi cell among the generators it knows);
        otherwise empty. :meth:`observe` returns the swarm's pooled observation."""
        return self._views if self._pending is not None else ()

    def _radio_round(self) -> None:
        """The network's round at the current navigation step (:class:`Network`)."""
        s = self._state
        assert self.network is not None
        self.network.round(s.steps, s.positions, s.goals, s.generators, self.rng)

    def _radio_measured(self, it: int, m: Measurements) -> None:
        if self.network is None or not len(m.values):
            return
        rows = np.column_stack(
            [np.full(len(m.values), it), m.robots, np.asarray(m.points), m.values]
        )
        self.network.measured(rows, self._state.steps)

    def _observe(self) -> Observation:
        it = self._state.iteration + 1
        rec = self.recorder
        rec.start_iteration(self._state.positions)
        with rec.timed("estimation"):
            self._estimate(it)
        with rec.timed("partition"):
            observation, history = self._partition(it)
        self._pending = (observation, history)
        return observation

    def _act(self, decision: Decision | None) -> dict[str, Any]:
        it = self._begin_act(decision)
        with self.recorder.timed("navigation"):
            for _ in self._navigation(it):  # the mission moves the robots itself
                pass
        return self._end_act(it)

    def _begin_act(self, decision: Decision | None) -> int:
        """The decision taken, the iteration's logs and the planning; returns the iteration."""
        assert self._pending is not None  # checked by act(); step() has just observed
        it = self._state.iteration + 1
        s, rec = self._state, self.recorder
        if not self._below_threshold:  # once the threshold is met every robot stays
            assert decision is not None
            s.goals, s.explore = decision.goals, decision.explore
            s.generators = s.centroids
        rec.log(**self._pending[1])
        with rec.timed("planning"):
            self._plan(it)
        return it

    def _end_act(self, it: int) -> dict[str, Any]:
        """The measurements along the iteration's paths, and its metrics row."""
        s, rec = self._state, self.recorder
        with rec.timed("estimation"):
            self._measure_along(it)
        s.iteration = it
        self._pending = None
        self._follow_truth()  # the row's costs and error against the truth of its time
        return rec.row(self)

    def _estimate(self, it: int) -> None:
        s = self._state
        self._follow_truth()
        m = self._measure(s.positions)
        self._add_measurements(it, m.robots, m.points, m.values)
        if self.network is not None:  # the round of this step comes after its measurement
            self._radio_measured(it, m)
            self._radio_round()
        self._read_posterior()
        threshold = self.config.mission.var_threshold
        max_var = float(s.variance[self.space.reachable_free].max())
        self._below_threshold = threshold is not None and max_var < threshold

    def _read_posterior(self) -> None:
        mean, var = self._posterior()
        self._state.mean = mean.reshape(self.world.shape)
        self._state.variance = var.reshape(self.world.shape)
        self._posterior_stale = False

    def _partition(self, it: int) -> tuple[Observation, dict[str, np.ndarray]]:
        """The partition, and the observation a controller decides on; once the variance
        threshold is met every robot stays. Also what the iteration logs of them (logged by
        :meth:`_act`, so that a result taken while a decision is pending holds the completed
        iterations)."""
        s, n = self._state, len(self._state.positions)
        gens = self.partition.generators(it, s.positions, s.generators)
        robot_comp = self.planner.components_of(s.positions)
        density = np.clip(s.mean, 0.0, None)
        if self._below_threshold:
            from ..partition import voronoi

            s.labels = voronoi(self.world, gens)  # recorded for the figures; nobody moves
            s.centroids = s.raw_centroids = s.positions.copy()
            s.moved, s.explore = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            s.goals = s.positions.copy()
        else:
            cells = self.partition.split(gens, density, self.space.reachable, robot_comp)
            s.labels, s.raw_centroids = cells.labels, cells.raw_centroids
            s.centroids, s.moved = cells.centroids, cells.moved
        history = {
            "generators": np.asarray(gens, dtype=float),
            "labels": s.labels.astype(np.int32),
            "mean": s.mean.astype(np.float32),
            "variance": s.variance.astype(np.float32),
        }
        observation = self._observation(it, density, robot_comp)
        if self.network is not None:
            self._views = self._local_views(it)
        return observation, history

    def _local_views(self, it: int) -> tuple[Observation, ...]:
        """Each robot's own observation (:func:`~swarmcov.communication.views.local_views`)."""
        views, means = local_views(self, it)
        self._disagreement.append(disagreement(means, self.world.free))
        return views

    def _observation(self, it: int, density: np.ndarray, robot_comp: np.ndarray) -> Observation:
        s, rc = self._state, self.config.robots
        return Observation(
            world=self.world,
            radius=rc.radius,
            clearance=rc.clearance,
            iteration=it,
            positions=readonly(s.positions),
            mean=readonly(s.mean),
            variance=readonly(s.variance),
            density=readonly(density),
            labels=readonly(s.labels),
            centroids=readonly(s.centroids),
            raw_centroids=readonly(s.raw_centroids),
            reachable=readonly(self.space.reachable),
            components=readonly(self.space.components),
            robot_components=readonly(robot_comp),
            arrived=readonly(s.arrived),
            explore=readonly(s.explore),
            keep_decisions=bool(self.strategy.keeps_decisions and it > 1),
            truth=readonly(self.truth),
            measurements=readonly(self.recorder.measurements),
        )

    def _plan(self, it: int) -> None:
        s = self._state
        s.goals = self.planner.resolve_goals(s.positions, s.goals)
        s.routes = tuple(self.planner.plan_many(s.positions, s.goals))
        self.recorder.routes(it, s.routes)

    def _navigation(self, it: int) -> Iterator[np.ndarray]:
        """Navigator steps toward the route waypoints until the strategy ends the iteration.

        A generator: each step yields the velocities ``(n, 2)`` the robots are to take for
        ``navigation.dt`` and is sent back where they are then, ``(n, 2)`` world positions
        (:class:`~swarmcov.robots.Driver`'s robots, moved elsewhere), or None: the mission
        moves them itself (:meth:`_act`)."""
        s, nc, mc = self._state, self.config.navigation, self.config.mission
        padded = PaddedRoutes(s.routes)
        route_index = np.zeros(len(s.positions), dtype=int)
        margin = self.config.robots.radius + self.config.robots.clearance
        steps = 0 if self._below_threshold else nc.steps_per_iteration
        s.arrived = np.linalg.norm(s.positions - s.goals, axis=1) < nc.delta
        self._along = []
        every = self.config.sensing.every_steps
        budget = mc.time_limit_s
        cost_every = self.config.metrics.cost_every_steps
        origin, local = self._frame()
        mark = s.positions  # the positions REROUTE_STEPS steps ago, for _reroute
        squeeze = 0  # steps left to take with the navigator of no clearance between robots
        for step in range(1, steps + 1):
            if self.network is not None and step > 1:  # the last step's round: next observe
                self._radio_round()
            targets = padded.targets(route_index)
            preferred = -nc.k_prop * (s.positions - targets)
            speed = np.linalg.norm(preferred, axis=1, keepdims=True)
            preferred = np.where(
                speed > nc.v_max, preferred * (nc.v_max / np.maximum(speed, 1e-300)), preferred
            )
            navigator = self._squeezer() if squeeze > 0 else self.navigator
            squeeze -= 1
            here = s.positions if origin is None else local
            if self.dynamics.ideal:
                s.velocities = navigator.step(here, s.velocities, preferred)
                if navigator is not self.navigator:
                    s.velocities = self._keep_clear(here, s.velocities)
            else:
                s.velocities = self._realise(navigator, here, preferred)
            given = yield s.velocities
            if given is not None:  # where the robots are, moved by somebody else
                s.positions = given
                local = given if origin is None else given - origin
            elif origin is None:
                s.positions = s.positions + s.velocities * nc.dt
            else:  # integrated relative to the navigator's origin, rounded to the world's once
                local = local + s.velocities * nc.dt
                s.positions = origin + local
            s.steps += 1
            self.dynamics.record(s.steps)
            s.time_s = s.steps * nc.dt
            self.recorder.stepped(it, s.positions, s.goals)
            if cost_every and s.steps % cost_every == 0:
                self._follow_truth()
                cost = float(coverage_cost(self.world, s.positions, self.truth))
                self.recorder.cost(s.steps, s.time_s, cost)
            if every and step % every == 0:
                self._along.append((self._measure(s.positions), s.time_s))
                self._radio_measured(it, self._along[-1][0])
            route_index = padded.advance(
                s.positions, route_index, nc.delta, self.world.obstacle_set, margin
            )
            s.arrived = np.linalg.norm(s.positions - s.goals, axis=1) < nc.delta
            if nc.unstick and step % REROUTE_STEPS == 0:
                padded, route_index, held = self._reroute(padded, route_index, mark)
                squeeze = REROUTE_STEPS if held else squeeze
                mark = s.positions
            if self.strategy.iteration_over(s.arrived, step):
                break
            if budget is not None and s.time_s >= budget:
                break  # the time budget ends the mission mid-iteration
        if origin is not None:
            self._local = (local, s.positions)
        self.recorder.flush()  # the steps' clearances and stalls
        self.recorder.log(
            goals=s.goals,
            explore=s.explore.copy(),
            centroids=np.asarray(s.centroids),
            raw_centroids=np.asarray(s.raw_centroids),
            moved=np.asarray(s.moved),
        )

    def _reroute(
        self, padded: PaddedRoutes, index: np.ndarray, mark: np.ndarray
    ) -> tuple[PaddedRoutes, np.ndarray, bool]:
        """Unstick the robots short of their goal that moved less than a stall's speed since
        ``mark`` (:data:`REROUTE_STEPS` steps ago); returns the routes, the route index and
        whether the next steps squeeze (:meth:`_squeezer`).

        - One that no longer sees its current waypoint (the segment to it passes closer than a
          radius to an obstacle) gets a new route from where it stands. A route's waypoint is
          passed once the next one is in sight; a robot then pushed back (by the robots it
          avoids) behind the obstacle it had seen past would press against it forever, toward
          a waypoint it can no longer reach straight.
        - In a deadlock (every robot still, those at their goal too, and two or more short of
          it) those that see their waypoint are held by each other and by the clearance they
          all keep (two robots at a door, each ``r + c`` from a jamb and ``2 (r + c)`` from the
          other, neither yielding): the next :data:`REROUTE_STEPS` steps are taken without the
          clearance margin between robots, which the safety projection does not need (it keeps
          ``2 r`` between them), and with the clearance kept to obstacles (:meth:`_squeezer`).

        Checked every quarter of the stall window, a robot so held is on its way again before it
        would count as stalled."""
        s = self._state
        slow = self.recorder.stall_distance * (REROUTE_STEPS / STALL_WINDOW)
        still = np.linalg.norm(s.positions - mark, axis=1) < slow
        rows = np.flatnonzero(still & ~s.arrived)
        if not len(rows):
            return padded, index, False
        radius = self.config.robots.radius
        seen = segment_clear(
            s.positions[rows], padded.targets(index)[rows], self.world.obstacle_set, radius
        )
        squeeze = bool(np.all(still) and len(rows) >= 2 and np.any(seen))  # a deadlock
        lost = rows[~seen]
        if not len(lost):
            return padded, index, squeeze
        routes = list(s.routes)
        new = self.planner.plan_many(s.positions[lost], s.goals[lost])
        for k, route in zip(lost, new, strict=True):
            routes[k] = route
        s.routes = tuple(routes)
        index = index.copy()
        index[lost] = 0
        return PaddedRoutes(s.routes), index, squeeze

    def _squeezer(self) -> Any:
        """The navigator of a deadlock (made once): this configuration's with
        ``robots.clearance = 0`` between robots; an HRVO navigator's obstacles are those of the
        world grown by the clearance (:func:`~swarmcov.mission.setup.grown_obstacles`), so that
        it still steers every robot ``r + c`` clear of the obstacles and the domain's boundary,
        and :meth:`_keep_clear` makes that margin hard for any navigator."""
        if getattr(self, "_squeezing", None) is None:
            c = self.config
            entry = registry.get("navigator", c.navigation.navigator, key="navigation.navigator")
            nav = entry.factory(c.replace_keys({"robots.clearance": 0.0}), self.world)
            if isinstance(nav, HRVONavigator) and c.robots.clearance > 0:
                circles, segments = grown_obstacles(self.world, c.robots.clearance)
                o = np.zeros(2) if nav.origin is None else nav.origin
                circles[:, :2] -= o
                segments -= np.concatenate([o, o])
                nav.obstacles = np.ascontiguousarray(circles)
                nav.segments = np.ascontiguousarray(segments)
            self._squeezing = nav
        return self._squeezing

    def _realise(self, navigator: Any, here: np.ndarray, preferred: np.ndarray) -> np.ndarray:
        """One step of robots with dynamics (:mod:`swarmcov.robots.dynamics`): the dynamics
        turn the navigator's velocities into the centres' within the robots' limits, and the
        exact safety projection on the real discs (:meth:`_keep_clear`: ``2 r`` between
        robots, ``r`` from obstacles and walls, as the navigator's own projection keeps) has
        the last word. ``here``: the centres, relative to the navigator's origin when it has
        one."""
        dyn, dt = self.dynamics, self.config.navigation.dt
        desired = navigator.step(here, self._state.velocities, preferred)
        radius = self.config.robots.radius
        velocities = self._keep_clear(here, dyn.propose(desired, dt), radius)
        dyn.commit(velocities, dt)
        return velocities

    def _keep_clear(
        self, positions: np.ndarray, velocities: np.ndarray, keep: float | None = None
    ) -> np.ndarray:
        """A squeeze step's ``velocities`` scaled down (:func:`~swarmcov.navigation.safety.
        safe_velocities`) so that no robot comes closer than ``r + c`` to an obstacle or the
        domain's walls (nor closer than it already is), the capsules of the obstacles' edges
        exactly, while ``2 r`` is kept between robots: the squeezer's own safety projection keeps
        ``r`` from its obstacles, and a navigator other than HRVO may not know the grown ones.
        ``positions`` are relative to the navigator's origin when it has one (:meth:`_frame`);
        ``keep``: the distance kept from obstacles and walls instead of ``r + c``."""
        kept = getattr(self, "_clear_of", None)
        if kept is None:
            origin, _ = self._frame()
            ox, oy = (0.0, 0.0) if origin is None else (float(origin[0]), float(origin[1]))
            obstacles = np.array(self.world.obstacles, dtype=float)
            obstacles[:, :2] -= (ox, oy)
            segments = np.array(obstacle_segments(self.world), dtype=float)
            segments -= (ox, oy, ox, oy)
            x0, x1, y0, y1 = self.world.domain
            domain = (x0 - ox, x1 - ox, y0 - oy, y1 - oy)
            rel = float(getattr(self.navigator, "_margin_rel", MARGIN_REL))
            kept = self._clear_of = (obstacles, segments, domain, rel)
        obstacles, segments, domain, rel = kept
        rc = self.config.robots
        return safe_velocities(
            positions,
            velocities,
            radius=rc.radius,
            dt=self.config.navigation.dt,
            obstacles=obstacles,
            domain=domain,
            segments=segments,
            margin_rel=rel,
            obstacle_radius=rc.radius + rc.clearance if keep is None else keep,
        )

    def _frame(self) -> tuple[np.ndarray | None, np.ndarray]:
        """The navigator's origin (``None``: it takes world coordinates) and the positions
        relative to it. A navigator far from 0 works relative to the domain's corner
        (:class:`~swarmcov.navigation.HRVONavigator`'s ``origin``): the positions are then
        integrated relative to it, where they keep their precision, and rounded to world
        coordinates once per step, never fed back (so rounding cannot accumulate into a
        clearance below the navigator's margin). They carry over from the last iteration
        unless the world positions have changed since (a step rolled back)."""
        s = self._state
        origin = getattr(self.navigator, "origin", None)
        if origin is None or not np.any(origin):
            return None, s.positions
        kept = getattr(self, "_local", None)
        if kept is not None and kept[1] is s.positions:
            return origin, kept[0]
        return origin, s.positions - origin

    def _measure_along(self, it: int) -> None:
        """The measurements taken during navigation reach the estimator in one batch."""
        if not self._along:
            return
        points = np.concatenate([m.points for m, _ in self._along], axis=0)
        values = np.concatenate([m.values for m, _ in self._along])
        robots = np.concatenate([m.robots for m, _ in self._along])
        times = np.concatenate([np.full(len(m.values), t) for m, t in self._along])
        self._add_measurements(it, robots, points, values, times)
        self._posterior_stale = True

    # ------------------------------------------------------------------ results
    def run(self, progress: ProgressCallback | None = None) -> Result:
        """Step until done and return the :class:`Result`. ``progress(iteration, total, row)``
        is called after every iteration."""
        with one_blas_thread():
            for row in self:
                if progress is not None:
                    progress(row["iteration"], self.config.mission.iterations, row)
            return self.result()

    def result(self) -> Result:
        """The :class:`Result` of the iterations run so far."""
        self._check_usable()
        rec, s, world = self.recorder, self._state, self.world
        rec.flush()  # (a no-op unless a step was interrupted: its steps count too)
        mean, var = s.mean, s.variance
        if self._posterior_stale:  # measurements taken along the last iteration's trajectories
            with one_blas_thread():
                m, v = self._posterior()
            mean, var = m.reshape(world.shape), v.reshape(world.shape)
        logs = rec.logs
        n = len(s.positions)
        shape2 = (0, n, 2)

        def stack(name: str, dtype: Any, empty: tuple[int, ...]) -> np.ndarray:
            return np.array(logs[name], dtype=dtype) if logs[name] else np.zeros(empty, dtype)

        columns = metric_columns(rec.rows[0]) if rec.rows else METRIC_COLUMNS
        metrics = {k: np.array([row[k] for row in rec.rows]) for k in columns}
        extras = {
            "routes": np.array(rec.route_rows, dtype=float).reshape(-1, 5),
            "centroids": stack("centroids", float, shape2),
            "raw_centroids": stack("raw_centroids", float, shape2),
            "moved": stack("moved", bool, (0, n)),
        }
        if self.dynamics.headings:
            extras["heading"] = np.array(self.dynamics.headings[: len(rec.positions)])
        history = {
            "generators": stack("generators", float, shape2),
            "labels": stack("labels", np.int32, (0, *world.shape)),
            "mean": stack("mean", np.float32, (0, *world.shape)),
            "variance": stack("variance", np.float32, (0, *world.shape)),
        }
        reached = None if self.config.mission.var_threshold is None else self._below_threshold
        return Result(
            config=self.config,
            seed=self.seed,
            world=world,
            metrics=metrics,
            measurements=rec.measurements.copy(),
            posterior_mean=mean,
            posterior_variance=var,
            positions=np.array(rec.positions),
            time=np.arange(len(rec.positions)) * self.config.navigation.dt,
            iteration=np.array(rec.step_iteration, dtype=np.int64),
            goals=stack("goals", float, shape2),
            explore=stack("explore", bool, (0, n)),
            extras=extras,
            min_robot_clearance=float(rec.min_robot),
            min_obstacle_clearance=float(rec.min_obstacle),
            collisions=int(rec.collision_steps),
            reached_variance_threshold=reached,
            wall_time_s=time.perf_counter() - self._wall0,
            true_field=self.truth,
            history=history,
            provenance=provenance.collect(),
            cost_curve=np.array(rec.cost_rows, dtype=float).reshape(-1, 4),
            communication=self._communication_arrays(len(rec.rows), len(rec.positions) - 1),
        )

    def _communication_arrays(self, iterations: int, steps: int) -> dict[str, np.ndarray]:
        """The network's counts (:meth:`Network.arrays`) and the robots' disagreement at each
        iteration's decision, ``(K,)``; empty without a radio."""
        if self.network is None:
            return {}
        out = self.network.arrays(steps)
        out["disagreement"] = np.array(self._disagreement[:iterations], dtype=float)
        return out


def run(
    config: Config,
    *,
    seed: int = 0,
    progress: ProgressCallback | None = None,
) -> Result:
    """Run one coverage mission and return its :class:`~swarmcov.record.Result`:
    ``Mission(config, seed).run(progress)``."""
    return Mission(config, _check_seed(seed)).run(progress)
