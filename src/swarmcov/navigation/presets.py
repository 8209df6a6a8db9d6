"""Navigation presets (``swarmcov navigate PRESET``).

``circle``: the HRVO literature benchmark. ``robots`` (default 250) robots evenly on a circle of
radius 200 (enlarged to keep an arc spacing of at least ``3 r`` when there are too many robots
for it), each going to the antipodal point; radius 1.5, clearance 0, preferred speed 1 toward
the goal (distance / dt when closer than one step), maximum speed 2, dt 0.25, neighbour distance
15, at most 10 neighbours, arrived within 1.5 of the goal, no obstacles, unbounded domain; the
run ends when all robots are within the goal radius or after 4 times the straight-line time.

``blocks``: RVO2's Blocks example (``examples/Blocks.cc``). Four groups of 25 robots on 5 x 5
lattices of pitch 10 in the corners (``(+-(55 + 10 i), +-(55 + 10 j))``, ``i, j = 0 .. 4``), each
group going to the opposite corner (``(-+75, -+75)``, one goal for the whole group), around four
30 x 30 square obstacles (``[10, 40]`` and ``[-40, -10]`` in each coordinate) with corridors 20
wide between them; radius 2, clearance 0, preferred speed 1 toward the goal, maximum speed 2, dt
0.25, neighbour distance 15, at most 10 neighbours, arrived within 20 of the goal (RVO2's test),
unbounded domain; step cap 4 times the longest straight-line time. The example's time horizons
(5 s for agents and obstacles) belong to ORCA; here robots count every future collision (the
paper's HRVO) and obstacles those within 1 s (``navigation.obstacle_horizon_s``'s default). RVO2
perturbs the preferred velocities at random to break symmetries; this preset does not: a robot
held short of its goal turns its preferred velocity to its right for a few steps
(:class:`~swarmcov.navigation.simulate.Sidestep`, ``navigation.unstick``, on for every run), so
the runs are deterministic. ``robots`` must be ``4 k^2`` (``k x k`` lattices, default 100).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..config.resources import check_navigation
from ..errors import ConfigError
from .simulate import NavigationSpec

__all__ = ["BLOCKS", "PRESETS", "blocks_spec", "circle_spec"]

BLOCKS = (
    ((-10.0, 40.0), (-40.0, 40.0), (-40.0, 10.0), (-10.0, 10.0)),
    ((10.0, 40.0), (10.0, 10.0), (40.0, 10.0), (40.0, 40.0)),
    ((10.0, -40.0), (40.0, -40.0), (40.0, -10.0), (10.0, -10.0)),
    ((-10.0, -40.0), (-10.0, -10.0), (-40.0, -10.0), (-40.0, -40.0)),
)
"""The four square obstacles of RVO2's Blocks example, vertices counter-clockwise as there."""


def _count(robots: object) -> int:
    if isinstance(robots, bool) or not isinstance(robots, (int, np.integer)) or robots < 1:
        raise ConfigError(f"robots: must be an integer >= 1, got {robots!r}")
    return int(robots)


def circle_spec(robots: int = 250, circle_radius: float = 200.0) -> NavigationSpec:
    """The ``circle`` preset (see the module docstring)."""
    robots = _count(robots)
    radius = 1.5
    circle_radius = max(circle_radius, robots * 3 * radius / (2 * math.pi))
    v_pref, dt = 1.0, 0.25
    straight_steps = 2 * circle_radius / v_pref / dt
    check_navigation(robots, int(math.ceil(4 * straight_steps)), 10)  # before any array
    ang = 2 * math.pi * np.arange(robots) / robots
    starts = circle_radius * np.column_stack([np.cos(ang), np.sin(ang)])
    return NavigationSpec(
        starts=starts,
        goals=-starts,
        radius=radius,
        clearance=0.0,
        v_pref=v_pref,
        v_max=2.0,
        dt=dt,
        neighbor_distance=15.0,
        max_neighbors=10,
        goal_radius=1.5,
        max_steps=int(math.ceil(4 * straight_steps)),
        name="circle",
    )


def blocks_spec(robots: int = 100) -> NavigationSpec:
    """The ``blocks`` preset (see the module docstring): ``robots = 4 k^2``."""
    n = _count(robots)
    k = math.isqrt(n // 4)
    if 4 * k * k != n:
        raise ConfigError(f"robots: the blocks preset needs 4 k^2 robots (4, 16, 36, ...), got {n}")
    far = math.hypot(130.0 + 10.0 * (k - 1), 130.0 + 10.0 * (k - 1))  # the longest way, below
    check_navigation(n, int(math.ceil(4 * far / 0.25)), 10)  # before any array
    starts, goals = [], []
    for i in range(k):  # the order of Blocks.cc: four robots per lattice point
        for j in range(k):
            a, b = 55.0 + 10.0 * i, 55.0 + 10.0 * j
            for sx, sy in ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)):
                starts.append((sx * a, sy * b))
                goals.append((-sx * 75.0, -sy * 75.0))
    start_arr, goal_arr = np.array(starts), np.array(goals)
    v_pref, dt = 1.0, 0.25
    longest = float(np.max(np.linalg.norm(goal_arr - start_arr, axis=1)))
    return NavigationSpec(
        starts=start_arr,
        goals=goal_arr,
        radius=2.0,
        clearance=0.0,
        v_pref=v_pref,
        v_max=2.0,
        dt=dt,
        neighbor_distance=15.0,
        max_neighbors=10,
        goal_radius=20.0,
        max_steps=int(math.ceil(4 * longest / v_pref / dt)),
        polygons=[np.array(block) for block in BLOCKS],
        time_horizon=None,
        time_horizon_obstacles=1.0,
        name="blocks",
    )


PRESETS: dict[str, Callable[..., NavigationSpec]] = {"circle": circle_spec, "blocks": blocks_spec}
