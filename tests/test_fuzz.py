"""Missions over random worlds, checked from the files they write.

Worlds are drawn with numpy from a seeded generator: the domain, 0-6 circular obstacles, the
robot count, radius and clearance, the start centre, the strategy, the neighbour limits and the
mission seed. A draw whose start packing fails (``ConfigError``) is skipped. Missions run
through :func:`swarmcov.run` until the time budget is spent (``SWARMCOV_FUZZ_SECONDS``, default
60 s for the missions and their checks, so that the suite keeps to 5 minutes on 2 cores; set it
higher for a longer soak; at least :data:`MIN_RUNS` missions), each saved with
``result.save``; every check below reads ``trajectory.npz`` and ``summary.json`` back and
recomputes its quantity with numpy:

- clearance: every pair of robots at least ``2 r - TOL`` apart at every step, every robot at
  least ``r - TOL`` from every obstacle surface and inside the domain shrunk by ``r - TOL``;
- the summary: zero collisions, and its minimum clearances equal to the recomputed ones;
- progress (:func:`stalls`): a robot with nobody near it and a clear straight line to a
  reachable waypoint moves closer to that waypoint within :data:`STALL_BOUND` steps. This holds
  when the ray through the waypoint, continued past it, meets no obstacle or robot; when it
  does (:data:`KNOWN_STALL_HORIZON`, which stalled 189 steps before the navigator's liveness
  fix, always runs first), except with the paper's unlimited obstacle horizon
  (:data:`KNOWN_STALL`, which stays put for a whole iteration by design).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import swarmcov
from swarmcov.errors import ConfigError
from swarmcov.planning import PaddedRoutes, advance

# one worker runs the module under pytest-xdist: the missions are drawn once, in a module fixture
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("fuzz")]

BUDGET_ENV = "SWARMCOV_FUZZ_SECONDS"
BUDGET_S = 60.0
MIN_RUNS = 5
TOL = 1e-9
"""Rounding allowed below a hard clearance (coordinates are O(1))."""
NEAR = 4.0
"""A robot counts as alone while its nearest neighbour is farther than ``NEAR * (2 r + c)``."""
STALL_BOUND = 20
"""Most consecutive steps (1 s at the default ``dt``) a robot that is alone, with a clear
straight line to a reachable waypoint, may spend without getting closer to it."""
FIRST_SEED = 20260501
CHECK_S = 0.15
"""About the time the checks take per mission (reading its files back, recomputing): the
budget covers the missions and their checks."""

# A draw of FIRST_SEED's sequence (index 41) whose robot 1, alone, stays put for the whole of
# iteration 2 (steps 201-400) at (0.1354, 0.1990), 0.031 from its goal (0.13, 0.23): the line
# to the goal is clear (its goal is 0.0436 from the obstacle (0.04, 0.289, 0.064), more than
# r + c = 0.041), but the ray beyond the goal meets that obstacle's velocity obstacle, which
# counts collisions at any time (eq. 11), as do its neighbours' (0.132, 0.385, 0.098) and
# (0.236, 0.339, 0.076): together they cover the directions from 11 to 190 degrees, nearly all
# of those that approach the goal (at 100 degrees), and standing still is the free velocity
# nearest the preferred one (with the paper's infinite obstacle horizon; the mission sets it).
KNOWN_STALL = (
    "world.domain=[0.0, 0.67, 0.0, 0.6]",
    "world.obstacles=[[0.344, 0.347, 0.069], [0.04, 0.289, 0.064], [0.374, 0.069, 0.132], "
    "[0.132, 0.385, 0.098], [0.236, 0.339, 0.076], [0.367, 0.015, 0.071]]",
    "robots.count=2",
    "robots.radius=0.026",
    "robots.clearance=0.015",
    "robots.center=[0.386, 0.214]",
    "mission.strategy=1",
    "mission.iterations=3",
    "navigation.max_neighbors=1",
    "navigation.obstacle_horizon_s=inf",
)
KNOWN_STALL_SEED = 786518525

# With the 1 s obstacle horizon that first stall is gone, but draw 325 of the same sequence still
# stalls: robot 2, alone, stays put for 189 steps from step 412 (iteration 3) in front of the
# obstacles near the lower boundary. It also runs first, so the check of rays meeting an
# obstacle fails deterministically, whatever the budget, until the navigator's liveness is
# fixed (then the strict expected failure below reports the fix).
KNOWN_STALL_HORIZON = (
    "world.domain=[0.0, 1.38, 0.0, 1.35]",
    "world.obstacles=[[0.086, 1.283, 0.136], [0.641, 0.175, 0.113], [0.129, 0.986, 0.093], "
    "[0.634, 0.414, 0.109], [0.862, 0.084, 0.068]]",
    "robots.count=10",
    "robots.radius=0.028",
    "robots.clearance=0.001",
    "robots.center=[0.733, 0.322]",
    "mission.strategy=1",
    "mission.iterations=5",
    "navigation.neighbor_distance=0.26",
)
KNOWN_STALL_HORIZON_SEED = 532596711
KNOWN_STALLS = (
    (-2, KNOWN_STALL, KNOWN_STALL_SEED),
    (-1, KNOWN_STALL_HORIZON, KNOWN_STALL_HORIZON_SEED),
)


@dataclass(frozen=True)
class Draw:
    """One random mission: the overrides of the ``scenario1`` preset and the mission seed."""

    index: int
    overrides: tuple[str, ...]
    seed: int


def draw(rng: np.random.Generator, index: int) -> Draw:
    """A random world and swarm."""
    width, height = (float(x) for x in np.round(rng.uniform(0.6, 1.4, 2), 2))
    radius = float(np.round(rng.uniform(0.01, 0.04), 3))
    clearance = float(np.round(rng.uniform(0.0, 0.02), 3))
    k = int(rng.integers(0, 7))
    obstacles = [
        [
            round(float(rng.uniform(0.0, width)), 3),
            round(float(rng.uniform(0.0, height)), 3),
            round(float(rng.uniform(0.03, 0.15)), 3),
        ]
        for _ in range(k)
    ]
    centre = [
        round(float(rng.uniform(0.2, 0.8) * width), 3),
        round(float(rng.uniform(0.2, 0.8) * height), 3),
    ]
    overrides = [
        f"world.domain=[0.0, {width}, 0.0, {height}]",
        f"world.obstacles={json.dumps(obstacles)}",
        f"robots.count={int(rng.integers(1, 17))}",
        f"robots.radius={radius}",
        f"robots.clearance={clearance}",
        f"robots.center={json.dumps(centre)}",
        f"mission.strategy={int(rng.integers(1, 3))}",
        f"mission.iterations={int(rng.integers(2, 6))}",
    ]
    if rng.random() < 0.3:
        overrides.append(f"navigation.max_neighbors={int(rng.integers(1, 6))}")
    if rng.random() < 0.3:
        overrides.append(f"navigation.neighbor_distance={round(float(rng.uniform(0.1, 0.5)), 2)}")
    return Draw(index, tuple(overrides), int(rng.integers(0, 2**31)))


@dataclass
class Run:
    draw: Draw
    directory: Path


def run_missions(root: Path, budget_s: float) -> tuple[list[Run], int]:
    """Missions of successive draws until ``budget_s`` is spent (at least :data:`MIN_RUNS`);
    returns the runs and the number of draws skipped for their start packing."""
    rng = np.random.default_rng(FIRST_SEED)
    runs: list[Run] = []
    skipped = 0
    t0 = time.perf_counter()
    index = 0
    while len(runs) < MIN_RUNS or time.perf_counter() - t0 + CHECK_S * len(runs) < budget_s:
        if len(runs) < len(KNOWN_STALLS):
            d = Draw(*KNOWN_STALLS[len(runs)])
        else:
            d = draw(rng, index)
            index += 1
        try:
            config = swarmcov.apply_overrides(
                swarmcov.load_scenario("scenario1"), list(d.overrides)
            )
            result = swarmcov.run(config, seed=d.seed)
        except ConfigError:
            skipped += 1
            if skipped > 50 * (len(runs) + 1):
                raise
            continue
        runs.append(Run(d, result.save(root / f"run{d.index + 1:04d}")))
    return runs, skipped


# ------------------------------------------------------------------ recomputed from files
def load(run: Run) -> tuple[dict[str, np.ndarray], dict]:
    with np.load(run.directory / "trajectory.npz") as z:
        traj = {k: z[k] for k in z.files}
    summary = json.loads((run.directory / "summary.json").read_text())
    return traj, summary


def pair_distances(p: np.ndarray) -> np.ndarray:
    """Distances of all pairs of robots at every step, ``(S, n, n)`` (``inf`` on the diagonal)."""
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    return d


def surface_clearance(p: np.ndarray, obstacles: np.ndarray, domain: np.ndarray) -> np.ndarray:
    """Distance of every robot centre to the nearest obstacle surface or wall, ``(S, n)``."""
    xmin, xmax, ymin, ymax = domain
    walls = np.minimum.reduce(
        [p[..., 0] - xmin, xmax - p[..., 0], p[..., 1] - ymin, ymax - p[..., 1]]
    )
    if len(obstacles) == 0:
        return walls
    d = np.linalg.norm(p[..., None, :] - obstacles[:, :2], axis=-1) - obstacles[:, 2]
    return np.minimum(walls, d.min(axis=-1))


def segment_obstacle_clearance(a: np.ndarray, b: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Distance from each segment ``a[k] -> b[k]`` to the nearest obstacle surface, ``(k,)``."""
    if len(obstacles) == 0:
        return np.full(len(a), np.inf)
    ab = b - a
    ao = obstacles[None, :, :2] - a[:, None, :]
    den = np.maximum(np.einsum("kj,kj->k", ab, ab), 1e-300)[:, None]
    s = np.clip(np.einsum("koj,kj->ko", ao, ab) / den, 0.0, 1.0)
    nearest = a[:, None, :] + s[..., None] * ab[:, None, :]
    dist = np.linalg.norm(obstacles[None, :, :2] - nearest, axis=-1) - obstacles[None, :, 2]
    return dist.min(axis=1)


def waypoints(traj: dict[str, np.ndarray], delta: float) -> np.ndarray:
    """The waypoint each robot heads for during each step ``t >= 1`` (from ``t - 1`` to ``t``),
    ``(S, n, 2)`` (row 0 unused): the route of the step's iteration, followed from its first
    waypoint as the mission does (a subgoal is passed within ``delta`` or once the next
    waypoint is in sight, :func:`swarmcov.planning.advance`)."""
    p, it, routes = traj["positions"], traj["iteration"], traj["routes"]
    n = p.shape[1]
    margin = float(traj["radius"] + traj["clearance"])
    out = np.full(p.shape, np.nan)
    for k in np.unique(it[1:]):
        rows = routes[routes[:, 0] == k]
        per_robot = [rows[rows[:, 1] == i] for i in range(n)]
        padded = PaddedRoutes([r[np.argsort(r[:, 2]), 3:5] for r in per_robot])
        index = np.zeros(n, dtype=int)
        for t in np.flatnonzero(it == k):
            out[t] = padded.waypoints[np.arange(n), index]
            index = advance(p[t], padded, index, delta, traj["obstacles"], margin)
    return out


def ray_blocked(p: np.ndarray, goal: np.ndarray, obstacles: np.ndarray, r: float, c: float):
    """Whether the ray from each robot ``p`` ``(n, 2)`` through its waypoint, continued past it,
    passes within ``r + r_o + c`` of an obstacle centre or ``2 r + 2 c`` of another robot,
    ``(n,)``: the direction is then inside that obstacle's or robot's velocity obstacle of
    unlimited time horizon (HRVO by the paper's eq. 11 counts every future collision)."""
    e = goal - p
    e = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)

    def hits(centres: np.ndarray, reach: np.ndarray) -> np.ndarray:
        q = centres[None, :, :] - p[:, None, :]  # (n, m, 2)
        s = np.maximum(np.einsum("nmj,nj->nm", q, e), 0.0)
        d = np.linalg.norm(q - s[..., None] * e[:, None, :], axis=-1)
        return d < reach

    blocked = np.zeros(len(p), dtype=bool)
    if len(obstacles):
        blocked |= hits(obstacles[:, :2], r + obstacles[:, 2] + c).any(axis=1)
    if len(p) > 1:
        others = hits(p, np.full(len(p), 2 * r + 2 * c))
        others[np.arange(len(p)), np.arange(len(p))] = False
        blocked |= others.any(axis=1)
    return blocked


def stalls(
    traj: dict[str, np.ndarray], delta: float, *, blocked_rays: bool
) -> tuple[int, tuple[int, int, int]]:
    """Longest run of consecutive steps in which some robot, alone (nearest neighbour farther
    than ``NEAR * (2 r + c)``), more than ``delta`` from its waypoint, the waypoint reachable
    (clearance from obstacles and walls at least ``r + c``) and the straight line to it clear
    (at least ``r + c`` from every obstacle surface), did not get closer to that waypoint.
    Steps whose ray to the waypoint is blocked (:func:`ray_blocked`) count only with
    ``blocked_rays``. Returns the length and ``(robot, first step, iteration)`` of the longest
    run (``0, (-1, -1, -1)`` when there is none)."""
    p, it = traj["positions"], traj["iteration"]
    r, c = float(traj["radius"]), float(traj["clearance"])
    obstacles, domain = traj["obstacles"], traj["domain"]
    target = waypoints(traj, delta)
    steps, n = p.shape[0] - 1, p.shape[1]
    if steps < 1:
        return 0, (-1, -1, -1)
    near = pair_distances(p[:-1]).min(axis=2) if n > 1 else np.full((steps, n), np.inf)
    # step t (rows 0 .. steps-1 here) goes from p[t] to p[t + 1] toward target[t + 1]
    a, b, goal = p[:-1], p[1:], target[1:]
    before = np.linalg.norm(a - goal, axis=-1)
    after = np.linalg.norm(b - goal, axis=-1)
    reachable = surface_clearance(goal, obstacles, domain) >= r + c
    flat_a, flat_goal = a.reshape(-1, 2), goal.reshape(-1, 2)
    clear = (segment_obstacle_clearance(flat_a, flat_goal, obstacles) >= r + c).reshape(steps, n)
    watched = (near > NEAR * (2 * r + c)) & (before > delta) & reachable & clear
    if not blocked_rays:
        blocked = np.array([ray_blocked(a[t], goal[t], obstacles, r, c) for t in range(steps)])
        watched &= ~blocked
    stuck = watched & ~(after < before)
    best = (0, (-1, -1, -1))
    count = np.zeros(n, dtype=int)
    for t in range(steps):
        if t and it[t + 1] != it[t]:
            count[:] = 0
        count = np.where(stuck[t], count + 1, 0)
        i = int(np.argmax(count))
        if count[i] > best[0]:
            best = (int(count[i]), (i, t + 2 - int(count[i]), int(it[t + 1])))
    return best


# ----------------------------------------------------------------------------- the tests
@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Run]:
    budget = float(os.environ.get(BUDGET_ENV, BUDGET_S))
    done, skipped = run_missions(tmp_path_factory.mktemp("fuzz"), budget)
    print(f"\nfuzz: {len(done)} missions, {skipped} draws skipped (start packing)")
    return done


def test_clearance_recomputed_from_the_files(runs: list[Run]) -> None:
    assert len(runs) >= MIN_RUNS
    for run in runs:
        traj, summary = load(run)
        p, r = traj["positions"], float(traj["radius"])
        where = f"{run.draw} ({run.directory})"
        assert np.all(np.isfinite(p)), where
        robot = float(pair_distances(p).min()) - 2 * r if p.shape[1] > 1 else math.inf
        static = float(surface_clearance(p, traj["obstacles"], traj["domain"]).min()) - r
        assert robot >= -TOL, where
        assert static >= -TOL, where
        assert summary["collisions"] == 0, where
        if p.shape[1] > 1:
            assert summary["min_robot_clearance"] == pytest.approx(robot, abs=1e-12), where
        assert summary["min_obstacle_clearance"] == pytest.approx(static, abs=1e-12), where
        assert summary["steps"] == p.shape[0] - 1, where


def _delta(run: Run) -> float:
    config = swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), list(run.draw.overrides))
    return config.navigation.delta


def test_alone_robots_make_progress(runs: list[Run]) -> None:
    """Robots alone, with a clear line to a reachable waypoint and a free ray through it,
    never spend more than STALL_BOUND steps without getting closer."""
    for run in runs:
        traj, _ = load(run)
        length, (robot, step, iteration) = stalls(traj, _delta(run), blocked_rays=False)
        assert length <= STALL_BOUND, (
            f"robot {robot} stalled {length} steps from step {step} (iteration {iteration}): "
            f"{run.draw}"
        )


def test_alone_robots_make_progress_when_the_ray_meets_an_obstacle(runs: list[Run]) -> None:
    """... also when the ray beyond the waypoint meets an obstacle (KNOWN_STALL_HORIZON first),
    but with the paper's unlimited obstacle horizon (KNOWN_STALL), kept as an option, which
    stalls there by design."""
    for run in runs:
        if "navigation.obstacle_horizon_s=inf" in run.draw.overrides:
            continue
        traj, _ = load(run)
        length, (robot, step, iteration) = stalls(traj, _delta(run), blocked_rays=True)
        assert length <= STALL_BOUND, (
            f"robot {robot} stalled {length} steps from step {step} (iteration {iteration}): "
            f"{run.draw}"
        )
