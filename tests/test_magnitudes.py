"""The clearance guarantee at every magnitude a configuration accepts: Scenario 1 scaled by
``s`` and translated by ``t``, for ``s`` and ``t`` across ``1e-6 .. 1e8``, either is refused
with an error naming the too coarse coordinates (exactly where
:func:`swarmcov.world.precision.check_precision` says, a bound computed here from
``np.spacing``) or runs with no collision: the run's own clearances and the ones recomputed
from its trajectory (``cKDTree`` pair distances; circle and boundary distances by their
formula) are never negative, and the robots move toward their goals (a frozen swarm fails).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fixtures.worlds import scenario1_moved
from scipy.spatial import cKDTree

import swarmcov
from swarmcov.mission import Mission
from swarmcov.world.precision import MIN_SPACINGS

SCALES = (1e-6, 1e-3, 1.0, 1e4, 1e8)
SHIFTS = (0.0, 1e-6, 1e3, 1e6, 1e8)


def scenario1(s: float, t: float) -> swarmcov.Config:
    """Scenario 1, two short iterations, every length times ``s`` (areas ``s**2``, speeds
    ``s``, times unchanged), then every position plus ``t`` in x and y."""
    return scenario1_moved(s, t).replace_keys({"mission.iterations": 2, "navigation.timeout": 1.5})


def refused_by_the_bound(config: swarmcov.Config) -> bool:
    """Whether a length spans fewer than MIN_SPACINGS float64 spacings of the largest
    coordinate (recomputed here from the configuration)."""
    u = np.spacing(max(abs(x) for x in config.world.domain))
    rc, nc = config.robots, config.navigation
    smallest = min(rc.radius, rc.clearance, config.world.spacing, nc.delta, nc.v_max * nc.dt)
    return smallest < MIN_SPACINGS * u


def recomputed_clearances(result: swarmcov.Result, config: swarmcov.Config) -> tuple[float, float]:
    """Least robot-robot and robot-obstacle (circles and boundary) clearance over the
    trajectory, from the positions alone."""
    r = config.robots.radius
    robot = math.inf
    for step in result.positions:
        d, _ = cKDTree(step).query(step, k=2)
        robot = min(robot, float(d[:, 1].min()) - 2 * r)
    p = result.positions.reshape(-1, 2)
    obs = np.asarray(config.world.obstacles, dtype=float)
    centre = np.hypot(p[:, None, 0] - obs[None, :, 0], p[:, None, 1] - obs[None, :, 1])
    xmin, xmax, ymin, ymax = config.world.domain
    wall = np.minimum.reduce([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]])
    obstacle = min(float((centre - obs[None, :, 2]).min()), float(wall.min())) - r
    return robot, obstacle


@pytest.mark.parametrize("t", SHIFTS)
@pytest.mark.parametrize("s", SCALES)
def test_clearance_or_refusal_at_every_magnitude(s: float, t: float) -> None:
    config = scenario1(s, t)
    if refused_by_the_bound(config):
        with pytest.raises(
            swarmcov.ConfigError,
            match=r"^world\.domain: coordinates up to .* "
            r"apart in float64, too coarse for ",
        ):
            Mission(config, seed=0)
        return
    result = Mission(config, seed=0).run()
    summary = result.summary()
    assert summary["collisions"] == 0
    assert summary["min_robot_clearance"] >= 0
    assert summary["min_obstacle_clearance"] >= 0
    robot, obstacle = recomputed_clearances(result, config)
    assert robot >= 0
    assert obstacle >= 0
    # the robots move: the farthest of them went at least a quarter of the domain's side
    # toward its goal (a swarm frozen by rounding moves a tiny fraction of that)
    travelled = np.linalg.norm(result.positions[-1] - result.positions[0], axis=1)
    assert travelled.max() > 0.25 * s


def test_the_grid_holds_both_outcomes() -> None:
    """The grid above is not all refusals: Scenario 1 at 1e8 runs, Scenario 1 scaled by 1e-6
    at 1e8 is refused."""
    assert not refused_by_the_bound(scenario1(1.0, 1e8))
    assert not refused_by_the_bound(scenario1(1e-6, 0.0))
    assert not refused_by_the_bound(scenario1(1e8, 1e8))
    assert refused_by_the_bound(scenario1(1e-6, 1e8))
    assert refused_by_the_bound(scenario1(1e-3, 1e8))
