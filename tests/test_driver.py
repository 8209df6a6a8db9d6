"""The external driver, :class:`swarmcov.Driver`: a mission whose robots move elsewhere.

An ideal single-integrator simulator written here (``p + dt v``) driven by the driver gives the
built-in mission's files bit for bit; a unicycle simulator gets ``(v, omega)`` within bounds and
its discs never overlap; the caller's clock holds commands between steps; the robots' own
measurements are filed; bad input is refused, naming it, before anything changes.
"""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.results import assert_same_files, files_without_clock

import swarmcov
from swarmcov.config import apply_overrides
from swarmcov.scenarios import load_scenario

FAST = ["iterations=3", "navigation.timeout=2.0", "sensing.every_steps=5"]


def _config(*extra: str, scenario: str = "scenario1") -> swarmcov.Config:
    return apply_overrides(load_scenario(scenario), [*FAST, *extra])


def _ideal(driver: swarmcov.Driver, dt: float) -> np.ndarray:
    """An ideal single integrator: every robot takes the velocity it is given for ``dt``."""
    p = driver.start_positions
    trajectory = [p]
    while not driver.done:
        v = driver.update(p)
        if driver.done:
            assert not v.any()  # the mission is over: everybody stops
            break
        p = p + v * dt
        trajectory.append(p)
    return np.array(trajectory)


@pytest.mark.parametrize(
    "extra",
    [(), ("var_threshold=0.3", "iterations=50"), ("mission.strategy=2", "robots.count=5")],
    ids=["iterations", "variance-threshold", "strategy-2"],
)
def test_an_ideal_simulator_gives_the_mission_bit_for_bit(extra):
    config = _config(*extra)
    plain = swarmcov.run(config, seed=4)
    driver = swarmcov.Driver(config, seed=4)
    trajectory = _ideal(driver, config.navigation.dt)
    assert trajectory.tobytes() == plain.positions.tobytes()
    assert_same_files(files_without_clock(plain), files_without_clock(driver.result()))


def test_a_double_integrator_team_is_driven_as_the_mission_moves_it():
    config = _config("robots.dynamics=double_integrator", "robots.a_max=0.8")
    plain = swarmcov.run(config, seed=1)
    trajectory = _ideal(swarmcov.Driver(config, seed=1), config.navigation.dt)
    assert trajectory.tobytes() == plain.positions.tobytes()


def test_the_callers_clock_holds_commands_between_steps():
    """Updates every quarter step: a step at every fourth; the held commands are the step's."""
    config = _config("iterations=1")
    dt = config.navigation.dt
    driver = swarmcov.Driver(config, seed=0)
    p, tick = driver.start_positions, dt / 4
    steps, held = 0, None
    for k in range(40):
        v = driver.update(p, t=k * tick)
        if k % 4 == 0:
            steps += 1
            held = v
        else:
            np.testing.assert_array_equal(v, held)
        p = p + v * tick
    assert driver.mission.state.steps == steps - 1  # the last step's poses are not in yet
    with pytest.raises(ValueError, match="t must not decrease, got 0.1 after"):
        driver.update(p, t=0.1)
    with pytest.raises(ValueError, match="t must be given at every update once given"):
        driver.update(p)


def _unicycle_sim(config, driver, rate_steps: int = 1):
    """A unicycle moved by ``(v, omega)``: the exact arc of constant commands, in
    ``rate_steps`` sub-steps of the driver's step."""
    dt = config.navigation.dt / rate_steps
    pose = np.column_stack([driver.start_positions, np.full(driver.n, 0.3)])
    poses = [pose]
    commands = []
    t = 0.0
    for _ in range(5000):
        if driver.done:
            break
        u = driver.update(pose, t=t)
        commands.append(u)
        v, w = u[:, 0], u[:, 1]
        x, y, th = pose.T
        turn = w * dt
        # along the arc: the chord of length 2 (v / w) sin(turn / 2) at the half-turn heading
        chord = np.where(
            np.abs(turn) > 1e-12, 2 * v / np.where(w == 0, 1, w) * np.sin(turn / 2), v * dt
        )
        pose = np.column_stack(
            [x + chord * np.cos(th + turn / 2), y + chord * np.sin(th + turn / 2), th + turn]
        )
        poses.append(pose)
        t += dt
    return np.array(poses), np.array(commands)


def test_a_unicycle_simulator_gets_commands_within_bounds_and_keeps_clear():
    config = _config(
        "robots.dynamics=unicycle", "robots.omega_max=3.0", "iterations=2", scenario="scenario2"
    )
    driver = swarmcov.Driver(config, seed=0)
    poses, commands = _unicycle_sim(config, driver)
    assert driver.done
    v, w = commands[..., 0], commands[..., 1]
    assert np.abs(v).max() <= config.navigation.v_max and np.abs(w).max() <= 3.0
    assert np.abs(v).max() > 0.5 * config.navigation.v_max and np.abs(w).max() > 1.0
    p = poses[..., :2]
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(driver.n), np.arange(driver.n)] = np.inf
    # the safety projection is exact for the straight drive it assumes; the arc of the same
    # commands bulges from that chord by at most v dt * (omega dt) / 8
    bulge = config.navigation.v_max * config.navigation.dt * 3.0 * config.navigation.dt / 8
    assert d.min() >= 2 * config.robots.radius - 2 * bulge
    result = driver.result()
    np.testing.assert_array_equal(result.positions, p[: len(result.positions)])
    np.testing.assert_array_equal(result.extras["heading"], poses[: len(result.positions), :, 2])


def test_external_measurements_are_filed():
    config = _config("iterations=2")
    driver = swarmcov.Driver(config, seed=0, sensing="external")
    p = driver.start_positions
    rows = [[0, 0.5, 0.5, 1.25], [3, 0.25, 0.75, -0.5]]
    driver.update(p, measurements=rows)
    # the first iteration started with nothing measured; the rows reach the next measurement
    while driver.iteration < 2 and not driver.done:
        p = p + driver.update(p) * config.navigation.dt
    m = driver.result().measurements
    np.testing.assert_array_equal(m[:, 1:], np.array(rows)[:, [0, 1, 2, 3]])
    with pytest.raises(
        ValueError, match="measurements' robot column must hold robot indices 0 to 7"
    ):
        driver.update(p, measurements=[[8, 0.5, 0.5, 1.0]])
    with pytest.raises(
        ValueError, match=r"rows \(m, 4\) of robot, x, y, value, got shape \(1, 3\)"
    ):
        driver.update(p, measurements=[[0.5, 0.5, 1.0]])


def test_robots_elsewhere_at_the_start_start_there():
    config = _config("iterations=1")
    driver = swarmcov.Driver(config, seed=0)
    p = driver.start_positions + 0.01
    driver.update(p)
    assert driver.mission.config.robots.start == "positions"
    np.testing.assert_array_equal(driver.result().positions[0], p)


BAD = {
    "shape": (
        np.zeros((3, 2)),
        ValueError,
        r"poses must have shape \(8, 2\) or \(8, 3\), got \(3, 2\)",
    ),
    "nan": (
        np.full((8, 2), np.nan),
        ValueError,
        r"poses must be finite, got \[nan, nan\] for robot 0",
    ),
    "strings": ([["a", "b"]] * 8, TypeError, "poses must be real numbers"),
    "heading": (
        np.zeros((8, 3)),
        ValueError,
        "poses \\(n, 3\\) carry headings: set robots.dynamics",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_poses_are_refused_before_anything_changes(case):
    poses, error, message = BAD[case]
    config = _config("iterations=1")
    driver = swarmcov.Driver(config, seed=0)
    with pytest.raises(error, match=message):
        driver.update(poses)
    assert driver.iteration == 0
    with pytest.raises(ValueError, match="build it with sensing='external'"):
        driver.update(driver.start_positions, measurements=[[0, 0.5, 0.5, 1.0]])
    _ideal(driver, config.navigation.dt)  # still usable, and the run of a driver never refused
    assert_same_files(
        files_without_clock(swarmcov.run(config, seed=0)), files_without_clock(driver.result())
    )
