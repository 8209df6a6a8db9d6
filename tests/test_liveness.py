"""Liveness: a robot with nobody near it always progresses to its goal.

A robot is stalled in a step when it is not at its goal, nobody is within ``ISOLATION_RADII``
radii and it moved less than ``STALL_FRACTION * v_max * dt`` per step over the last
``STALL_WINDOW`` steps (:mod:`swarmcov.mission.recorder`, the ``stalled_steps`` metric). With
the paper's unlimited horizon (``navigation.obstacle_horizon_s = inf``) a goal wedged between an
obstacle and the boundary, or lying in front of a waiting robot, is not reached: every velocity
toward it is inside a velocity obstacle counting collisions at any time. With the paper's
unlimited robot horizon a robot near its goal can hover there, held back by the cone of a
moving robot 6 or 7 radii away: the default robot horizon is a few obstacle horizons
(``navigation.robot_horizon_s``).
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import swarmcov
from swarmcov.mission.recorder import ISOLATION_RADII, STALL_FRACTION, STALL_WINDOW
from swarmcov.navigation import HRVONavigator, NavigationSpec, simulate
from swarmcov.navigation.hrvo import ROBOT_HORIZON_FACTOR, HRVOParams
from swarmcov.planning import GridPlanner


def stalled_steps(spec: NavigationSpec, positions: np.ndarray) -> int:
    """Stalled robot-steps of a navigation run ``(steps + 1, n, 2)`` by the mission's rule."""
    p = np.asarray(positions)
    if len(p) <= STALL_WINDOW:
        return 0
    moved = np.linalg.norm(p[STALL_WINDOW:] - p[:-STALL_WINDOW], axis=2)
    away = np.linalg.norm(p[STALL_WINDOW:] - spec.goals, axis=2) >= spec.goal_radius
    d = np.linalg.norm(p[STALL_WINDOW:, :, None] - p[STALL_WINDOW:, None, :], axis=3)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    alone = d.min(axis=2) > ISOLATION_RADII * spec.radius
    limit = STALL_FRACTION * spec.v_max * spec.dt * STALL_WINDOW
    return int(np.count_nonzero((moved < limit) & away & alone))


def wedge(horizon: float | None, unstick: bool = True) -> NavigationSpec:
    """Scenario 3's corner pocket: a goal 0.03 below the top wall (the robot's radius plus
    clearance) just before the obstacle (0.85, 0.8, 0.15), whose inflated disc meets the line
    along the wall 0.0008 past the goal; the robot comes along the wall."""
    return NavigationSpec(
        starts=[[0.55, 0.97]],
        goals=[[0.79, 0.97]],
        radius=0.02,
        clearance=0.01,
        v_pref=0.2,
        v_max=0.2,
        dt=0.05,
        goal_radius=0.01,
        max_steps=600,
        obstacles=[[0.85, 0.8, 0.15]],
        domain=(0.0, 1.0, 0.0, 1.0),
        preferred="proportional",
        k_prop=3.0,
        time_horizon_obstacles=horizon,
        unstick=unstick,
    )


def test_goal_between_an_obstacle_and_the_wall_is_reached():
    """The obstacle's truncated velocity obstacle only slows the robot down (the velocity along
    the wall reaching its disc at the horizon: where its cap meets the wall's half-plane)."""
    res = simulate(wedge(1.0))
    assert res.all_arrived
    assert stalled_steps(res.spec, res.positions) == 0
    assert res.min_obstacle_clearance >= 0.0
    # straight along the wall
    assert np.max(np.abs(res.positions[:, 0, 1] - 0.97)) < 1e-9


def test_unlimited_horizon_stalls_in_the_wedge():
    """The paper's reading (every future collision counts) keeps the robot short of the goal:
    the navigator alone, without the run's deadlock breaker."""
    res = simulate(wedge(None, unstick=False))
    assert not res.all_arrived
    assert stalled_steps(res.spec, res.positions) > 0


def test_sidestep_frees_the_wedge_of_the_unlimited_horizon():
    """The run's deadlock breaker (``navigation.unstick``) turns the held robot to its right,
    away from the wall, and it then reaches the goal, clear of the obstacle and the wall."""
    res = simulate(wedge(None))
    assert res.all_arrived
    assert res.min_obstacle_clearance >= 0.0


@pytest.mark.parametrize("horizon", [1.0, None])
def test_goal_in_front_of_a_waiting_robot(horizon):
    """Robot 0, at rest, heads for a goal 0.07 in front of robot 1, which waits at rest: with a
    finite obstacle horizon robot 1 is an obstacle (it will not share the avoidance) whose
    velocity obstacle only counts collisions within the horizon, so robot 0 drives straight at
    its preferred velocity (it would reach robot 1 after 1.6 s); the reciprocal HRVO counting
    collisions at any time turns it aside."""
    nav = HRVONavigator(
        radius=0.02,
        clearance=0.01,
        v_max=0.2,
        dt=0.05,
        domain=(0.0, 1.0, 0.0, 1.0),
        time_horizon_obstacles=horizon,
    )
    p = np.array([[0.6, 0.5], [0.8, 0.5]])
    pref = np.array([[3.0 * 0.03, 0.0], [0.0, 0.0]])  # proportional, 0.03 from the goal
    out = nav.step(p, np.zeros((2, 2)), pref)
    if horizon is None:
        assert out[0, 0] < pref[0, 0] and abs(out[0, 1]) > 0.0
    else:
        np.testing.assert_array_equal(out[0], pref[0])


# Scenario 3 runs (robots, strategy, seed) where robots stalled with the unlimited horizon:
# at the wedge (0.79, 0.97) (9, 1, 0), (9, 1, 1), (4, 1, 0), (4, 2, 0); along the left wall
# under the large obstacle (16, 1, 0); in front of waiting robots (12, 1, 0).
STALLED_BEFORE = [(9, 1, 0), (9, 1, 1), (4, 1, 0), (4, 2, 0), (16, 1, 0), (12, 1, 0)]


def _scenario3(n: int, strategy: int, extra: tuple[str, ...] = ()) -> swarmcov.Config:
    return swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario3"),
        [f"robots.count={n}", f"mission.strategy={strategy}", *extra],
    )


@pytest.mark.parametrize(("n", "strategy", "seed"), STALLED_BEFORE)
def test_scenario3_without_stalls(n, strategy, seed):
    result = swarmcov.run(_scenario3(n, strategy), seed=seed)
    assert int(np.sum(result.metrics["stalled_steps"])) == 0
    assert result.collisions == 0


# Scenario 3 runs where a robot, its goal 0.01 to 0.02 away, hovered 20 steps with the paper's
# unlimited robot horizon (the obstacle horizon 1 s): the cone of a moving robot 6 to 7 radii
# away, counting collisions at any time, holds every slow velocity toward the goal.
def _horizon(config):
    """The robot horizon in force of ``config``'s HRVO navigator (its [navigation] keys)."""
    return HRVOParams(**config.navigation.params).robot_horizon


HOVERED_BEFORE = [(10, 1, 1), (16, 1, 5)]


@pytest.mark.parametrize(("n", "strategy", "seed"), HOVERED_BEFORE)
def test_scenario3_robot_horizon_removes_the_hovering(n, strategy, seed):
    """With the default robot horizon (ROBOT_HORIZON_FACTOR obstacle horizons) no robot-step
    stalls; with the unlimited one (robot_horizon_s = inf) the same run stalls."""
    config = _scenario3(n, strategy)
    assert _horizon(config) == ROBOT_HORIZON_FACTOR * 1.0
    result = swarmcov.run(config, seed=seed)
    assert int(np.sum(result.metrics["stalled_steps"])) == 0
    assert result.collisions == 0
    unlimited = _scenario3(n, strategy, ("navigation.robot_horizon_s=inf",))
    assert int(np.sum(swarmcov.run(unlimited, seed=seed).metrics["stalled_steps"])) > 0


def test_robot_horizon_follows_the_obstacle_horizon():
    """Unset, the robot horizon is ROBOT_HORIZON_FACTOR obstacle horizons (inf with the paper's
    unlimited obstacle horizon: the regions of the code before); set, it is its own."""
    assert _horizon(_scenario3(4, 1, ("navigation.obstacle_horizon_s=0.5",))) == (
        ROBOT_HORIZON_FACTOR * 0.5
    )
    assert _horizon(_scenario3(4, 1, ("navigation.obstacle_horizon_s=inf",))) == np.inf
    assert _horizon(_scenario3(4, 1, ("navigation.robot_horizon_s=3",))) == 3.0
    world = swarmcov.World.from_config(_scenario3(4, 1).world)
    navigator = HRVONavigator.from_config(_scenario3(4, 1), world)
    assert navigator.time_horizon == ROBOT_HORIZON_FACTOR * 1.0
    inf = _scenario3(4, 1, ("navigation.obstacle_horizon_s=inf",))
    assert HRVONavigator.from_config(inf, world).time_horizon is None


def test_scenario3_stalls_with_the_unlimited_horizon():
    """The metric sees the stall the default horizon removes."""
    result = swarmcov.run(_scenario3(9, 1, ("navigation.obstacle_horizon_s=inf",)), seed=0)
    assert int(np.sum(result.metrics["stalled_steps"])) > 0


@pytest.mark.parametrize("preset", ["office", "warehouse", "maze", "scenario1", "scenario2"])
def test_presets_without_stalls(preset):
    config = swarmcov.apply_overrides(swarmcov.load_scenario(preset), ["iterations=10"])
    result = swarmcov.run(config, seed=0)
    assert int(np.sum(result.metrics["stalled_steps"])) == 0
    assert result.collisions == 0


def _random_polygon_world(rng: np.random.Generator) -> list[str]:
    """Overrides of ``scenario1`` for a unit square with 2-5 random convex polygons (no
    circles) and 1-3 robots packed in the free space."""
    polys = []
    while len(polys) < int(rng.integers(2, 6)):
        pts = rng.uniform(0.0, 1.0, 2) + rng.uniform(-0.15, 0.15, (int(rng.integers(3, 7)), 2))
        hull = shapely.convex_hull(shapely.multipoints(pts))
        if hull.geom_type == "Polygon" and hull.area > 0.002:
            polys.append(np.round(np.asarray(hull.exterior.coords)[:-1], 3).tolist())
    free = shapely.box(0, 0, 1, 1).difference(
        shapely.union_all([shapely.Polygon(q) for q in polys])
    )
    centre = shapely.get_coordinates(free.representative_point())[0]
    return [
        "world.obstacles=[]",
        f"world.polygons={polys}",
        f"robots.count={int(rng.integers(1, 4))}",
        f"robots.center={np.round(centre, 4).tolist()}",
        "iterations=6",
    ]


@pytest.mark.parametrize("seed", range(6))
def test_random_polygon_worlds_without_stalls(seed):
    """Robots among random polygons keep moving to their goals and never touch a polygon."""
    rng = np.random.default_rng(1000 + seed)
    try:
        config = swarmcov.apply_overrides(
            swarmcov.load_scenario("scenario1"), _random_polygon_world(rng)
        )
        result = swarmcov.run(config, seed=seed)
    except swarmcov.ConfigError as exc:  # no room for the start lattice
        pytest.skip(str(exc))
    assert int(np.sum(result.metrics["stalled_steps"])) == 0
    p = result.positions.reshape(-1, 2)
    clearance = result.world.obstacle_clearance(p) - config.robots.radius
    assert clearance.min() >= -1e-12
    assert result.collisions == 0


# ------------------------------------------------ a waypoint passed, then lost behind a wall
class _PassedDoor:
    """A* routes, except that each iteration's first plan is the bare goal: the route of a
    robot that saw its goal past the door, passed the door's waypoint and was then pushed back
    behind the wall (in the office, by the robots coming the other way)."""

    def __init__(self, planner):
        self._planner, self._first = planner, True

    def __getattr__(self, name):
        return getattr(self._planner, name)

    def plan_many(self, starts, goals):
        if self._first:
            self._first = False
            return [np.asarray(g, dtype=float).reshape(1, 2) for g in goals]
        return self._planner.plan_many(starts, goals)


class _GoalAbove:
    """Every robot's goal is (1, 3), above the wall."""

    def decide(self, observation, rng):
        from swarmcov.controllers import Decision

        n = observation.n
        return Decision(goals=np.tile([1.0, 3.0], (n, 1)), explore=np.zeros(n, dtype=bool))


@pytest.fixture()
def door_world():
    swarmcov.register(
        "planner", "passed-door", lambda c, w: _PassedDoor(GridPlanner.from_config(c, w))
    )
    swarmcov.register("controller", "goal-above", lambda c, w, p: _GoalAbove())
    yield swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"),
        [
            "world.domain=[0.0, 4.0, 0.0, 4.0]",
            "world.spacing=0.1",
            "world.obstacles=[]",
            "world.rectangles=[[0.0, 1.9, 3.0, 2.1]]",  # a wall, and a door at x = 3 .. 4
            "field.bumps=[[1.0, 3.0, 10.0]]",
            "field.scale=0.5",
            "robots.count=1",
            "robots.radius=0.1",
            "robots.clearance=0.05",
            "robots.start='positions'",
            "robots.positions=[[1.0, 1.0]]",
            "navigation.v_max=0.5",
            "navigation.timeout=30.0",
            "planning.method='passed-door'",
            "controller.name='goal-above'",
            "iterations=1",
        ],
    )
    swarmcov.registry.unregister("planner", "passed-door")
    swarmcov.registry.unregister("controller", "goal-above")


def test_robot_behind_the_wall_from_its_waypoint_is_rerouted(door_world):
    """A robot whose current waypoint lies behind a wall (straight toward it, it presses
    against the wall) gets a new route from where it stands, through the door, and arrives:
    no stalled step (the office's 222 stalled robot-steps, robots 16, seed 0, came so)."""
    result = swarmcov.run(door_world, seed=0)
    end = result.positions[-1, 0]
    assert np.linalg.norm(end - [1.0, 3.0]) < door_world.navigation.delta
    assert int(np.sum(result.metrics["stalled_steps"])) == 0
    assert result.collisions == 0
    # it went through the door (x >= 3), not through the wall
    crossing = result.positions[:, 0]
    at_wall = np.abs(crossing[:, 1] - 2.0) < 0.1 + 0.1
    assert np.all(crossing[at_wall, 0] > 3.0)
