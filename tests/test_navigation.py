"""Navigation: HRVO geometry, the safety invariant (circles, polygons, walls), the presets."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

import swarmcov
from swarmcov import registry
from swarmcov.errors import ConfigError
from swarmcov.navigation import (
    BLOCKS,
    HRVONavigator,
    NavigationSpec,
    Navigator,
    blocks_spec,
    circle_spec,
    geometry_segments,
    hrvo_cone,
    load_navigation,
    obstacle_segments,
    preferred_velocities,
    simulate,
)
from swarmcov.navigation._kernels import build_grid, grid_neighbors, pairs_within
from swarmcov.navigation.simulate import Sidestep
from swarmcov.world import World

# Allowed rounding below a hard constraint (positions are O(1)-O(100)).
TOL = 1e-12


def clearances(p, radius, obstacles, domain):
    """(min robot-robot clearance, min obstacle/wall clearance), brute force."""
    rr = pdist(p).min() - 2 * radius if len(p) > 1 else math.inf
    ob = math.inf
    if len(obstacles):
        d = np.linalg.norm(p[:, None, :] - obstacles[None, :, :2], axis=2)
        ob = float(np.min(d - obstacles[None, :, 2] - radius))
    if domain is not None:
        xmin, xmax, ymin, ymax = domain
        ob = min(
            ob,
            float(np.min([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]]))
            - radius,
        )
    return rr, ob


# --------------------------------------------------------------------------- registry
def test_registry_builds_conforming_navigators():
    config = swarmcov.Config(world={"domain": [-1.0, 2.0, -1.0, 1.0], "spacing": 0.05})
    world = World.from_config(config.world)
    for name in registry.available("navigator"):
        nav = registry.get("navigator", name).factory(config, world)
        assert isinstance(nav, Navigator)
        out = nav.step(np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)), np.zeros((2, 2)))
        assert out.shape == (2, 2)


def test_unknown_navigator_lists_allowed_names():
    with pytest.raises(ConfigError, match="navigation.navigator: must be one of 'hrvo'"):
        swarmcov.Config(navigation={"navigator": "nope"})


# --------------------------------------------------------------------------- geometry
def test_hrvo_cone_matches_direct_construction():
    p_a, p_b = np.array([0.0, 0.0]), np.array([4.0, 1.0])
    v_a, v_b = np.array([0.2, 1.0]), np.array([-0.5, 0.2])
    big_r = 1.2
    apex, right, left = hrvo_cone(p_a, v_a, p_b, v_b, big_r)
    u = p_b - p_a
    half = math.asin(big_r / np.linalg.norm(u))
    base = math.atan2(u[1], u[0])
    want_right = np.array([math.cos(base - half), math.sin(base - half)])
    want_left = np.array([math.cos(base + half), math.sin(base + half)])
    np.testing.assert_allclose(right, want_right, atol=1e-14)
    np.testing.assert_allclose(left, want_left, atol=1e-14)
    # v_a - v_b is left of u here: RVO left side (through (v_a+v_b)/2) meets the VO right side
    # (through v_b); solve the two lines directly.
    assert u[0] * (v_a - v_b)[1] - u[1] * (v_a - v_b)[0] > 0
    rvo_apex = 0.5 * (v_a + v_b)
    st_ = np.linalg.solve(np.column_stack([want_right, -want_left]), rvo_apex - v_b)
    np.testing.assert_allclose(apex, v_b + st_[0] * want_right, atol=1e-12)
    # mirror case: swap the velocities' relative side
    apex2, _, _ = hrvo_cone(p_a, v_b, p_b, v_a, big_r)
    rvo_apex2 = 0.5 * (v_a + v_b)
    st2 = np.linalg.solve(np.column_stack([want_left, -want_right]), rvo_apex2 - v_a)
    np.testing.assert_allclose(apex2, v_a + st2[0] * want_left, atol=1e-12)


def test_equal_velocities_give_the_vo():
    v = np.array([0.3, -0.2])
    apex, _, _ = hrvo_cone(np.zeros(2), v, np.array([3.0, 0.0]), v, 1.0)
    np.testing.assert_allclose(apex, v, atol=1e-15)


# --------------------------------------------------------------------------- basic motion
def test_single_robot_moves_exactly_at_preferred_velocity():
    nav = HRVONavigator(
        radius=0.1, v_max=1.0, dt=0.1, domain=(0, 10, 0, 10), obstacles=[[8.0, 8.0, 0.5]]
    )
    pref = np.array([[0.6, -0.3]])
    out = nav.step(np.array([[3.0, 5.0]]), np.zeros((1, 2)), pref)
    np.testing.assert_array_equal(out, pref)


def test_speed_never_exceeds_v_max():
    rng = np.random.default_rng(1)
    nav = HRVONavigator(radius=0.5, v_max=1.0, dt=0.2)
    p = np.column_stack([np.arange(10) * 1.5, np.zeros(10)])
    out = nav.step(p, rng.normal(size=(10, 2)) * 5, rng.normal(size=(10, 2)) * 50)
    assert np.all(np.linalg.norm(out, axis=1) <= 1.0 * (1 + 1e-12))


def test_head_on_swap():
    spec = NavigationSpec(
        starts=[[-10.0, 0.0], [10.0, 0.0]],
        goals=[[10.0, 0.0], [-10.0, 0.0]],
        radius=1.0,
        v_pref=1.0,
        v_max=1.5,
        dt=0.1,
        goal_radius=0.1,
        max_steps=1000,
    )
    res = simulate(spec)
    assert res.all_arrived
    assert res.min_robot_clearance >= -TOL
    # they swerve: the straight line would need them to pass through each other
    assert np.max(np.abs(res.positions[:, :, 1])) > 0.5


def test_goes_around_obstacle():
    spec = NavigationSpec(
        starts=[[0.0, 0.0]],
        goals=[[10.0, 0.3]],
        radius=0.5,
        v_pref=1.0,
        v_max=1.0,
        dt=0.1,
        goal_radius=0.05,
        max_steps=2000,
        obstacles=[[5.0, 0.0, 2.0]],
        domain=(-3, 13, -6, 6),
    )
    res = simulate(spec)
    assert res.all_arrived
    assert res.min_obstacle_clearance >= -TOL
    d = np.linalg.norm(res.positions[:, 0] - [5.0, 0.0], axis=1)
    assert d.min() >= 2.5 - TOL


def test_time_horizon_drives_straight_to_a_goal_in_front_of_an_obstacle():
    """The goal lies between the robot and an obstacle, inside the obstacle's cone: the paper's
    unbounded VO only gets there by zig-zag detours; a truncated VO drives straight up to it."""
    steps = {}
    for horizon in (None, 0.5):
        spec = NavigationSpec(
            starts=[[0.0, 0.0]],
            goals=[[1.7, 0.0]],
            radius=0.2,
            clearance=0.05,
            v_pref=1.0,
            v_max=1.0,
            dt=0.05,
            goal_radius=0.02,
            max_steps=400,
            obstacles=[[3.0, 0.0, 1.0]],
            preferred="proportional",
            k_prop=3.0,
            time_horizon_obstacles=horizon,
        )
        res = simulate(spec)
        assert res.all_arrived
        assert res.min_obstacle_clearance >= -TOL
        steps[horizon] = res.steps
        if horizon is not None:
            assert np.max(np.abs(res.positions[:, 0, 1])) < 1e-9  # straight line
    assert steps[0.5] < steps[None]


@pytest.mark.parametrize("robots", [8, 16, 32])
def test_circle_small_all_arrive_without_overlap(robots):
    res = simulate(circle_spec(robots=robots, circle_radius=30.0))
    assert res.all_arrived
    assert res.min_robot_clearance >= -TOL
    p = res.positions
    for k in range(0, len(p), 25):
        assert pdist(p[k]).min() >= 2 * 1.5 - TOL


# --------------------------------------------------------------------------- safety
@st.composite
def worlds(draw):
    """A bounded world with obstacles and a dense valid crowd."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    radius = draw(st.floats(0.02, 0.2))
    clearance = draw(st.sampled_from([0.0, 0.5 * radius]))
    side = draw(st.floats(1.0, 3.0))
    domain = (0.0, side, 0.0, side)
    m = draw(st.integers(0, 4))
    obstacles = np.column_stack([rng.uniform(0, side, (m, 2)), rng.uniform(0.05, 0.3, m)])
    # rejection-sample a dense crowd: touching is allowed (exactly 2r apart is valid)
    want = draw(st.integers(2, 40))
    pts: list[np.ndarray] = []
    for cand in rng.uniform(radius, side - radius, (40 * want, 2)):
        if len(obstacles) and np.any(
            np.linalg.norm(obstacles[:, :2] - cand, axis=1) < obstacles[:, 2] + radius
        ):
            continue
        if pts and np.min(np.linalg.norm(np.array(pts) - cand, axis=1)) < 2 * radius:
            continue
        pts.append(cand)
        if len(pts) == want:
            break
    p = np.array(pts).reshape(-1, 2)
    v_max = draw(st.floats(0.05, 2.0))
    dt = draw(st.floats(0.01, 0.5))
    return seed, radius, clearance, domain, obstacles, p, v_max, dt


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(worlds(), st.sampled_from(["goals", "random", "adversarial"]), st.integers(5, 40))
def test_safety_invariant_random_worlds(world, mode, steps):
    seed, radius, clearance, domain, obstacles, p, v_max, dt = world
    assume(len(p) >= 2)
    rng = np.random.default_rng(seed + 1)
    nav = HRVONavigator(
        radius=radius,
        clearance=clearance,
        v_max=v_max,
        dt=dt,
        obstacles=obstacles,
        domain=domain,
        neighbor_distance=rng.choice([None, 10 * radius]),
        max_neighbors=rng.choice([None, 3]),
        time_horizon=rng.choice([None, 5 * dt]),
        time_horizon_obstacles=rng.choice([None, 5 * dt]),
    )
    goals = rng.uniform(0, domain[1], p.shape)
    v = np.zeros_like(p)
    rr0, ob0 = clearances(p, radius, obstacles, domain)
    assert rr0 >= 0 and ob0 >= 0
    for _ in range(steps):
        if mode == "goals":
            pref = 3.0 * (goals - p)
        elif mode == "random":
            pref = rng.normal(scale=2 * v_max, size=p.shape)
        else:  # everyone drives at its nearest neighbour / at the nearest obstacle, faster
            d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(len(p)) * 1e9
            pref = 10 * v_max * (p[np.argmin(d, axis=1)] - p)
        v = nav.step(p, v, pref)
        assert np.all(np.linalg.norm(v, axis=1) <= v_max * (1 + 1e-12))
        p = p + dt * v
        rr, ob = clearances(p, radius, obstacles, domain)
        assert rr >= -TOL
        assert ob >= -TOL


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.floats(0.05, 0.2),
    st.integers(0, 3),
    st.sampled_from([0.0, 0.02]),
)
def test_safety_invariant_touching_hex_crowd(seed, radius, m, clearance):
    """Robots packed on a hexagonal lattice with centres exactly 2r apart (every neighbour in
    contact), obstacles and walls touching, everyone driven toward random points or each other."""
    rng = np.random.default_rng(seed)
    side = 2.0
    domain = (0.0, side, 0.0, side)
    rows = np.arange(radius, side - radius + 1e-12, math.sqrt(3) * radius)
    pts = [
        (radius + (j % 2) * radius + 2 * radius * i, y)
        for j, y in enumerate(rows)
        for i in range(int((side - 2 * radius) / (2 * radius)) + 1)
    ]
    p = np.array([q for q in pts if q[0] <= side - radius])
    obstacles = np.column_stack([rng.uniform(0.3, 1.7, (m, 2)), rng.uniform(0.05, 0.25, m)])
    if m:
        d = np.linalg.norm(p[:, None] - obstacles[None, :, :2], axis=2)
        p = p[np.all(d >= obstacles[None, :, 2] + radius, axis=1)]
    assume(len(p) >= 2)
    v_max, dt = 1.0, 0.1
    nav = HRVONavigator(
        radius=radius,
        clearance=clearance,
        v_max=v_max,
        dt=dt,
        obstacles=obstacles,
        domain=domain,
        neighbor_distance=6 * radius,
        max_neighbors=6,
    )
    v = np.zeros_like(p)
    targets = rng.uniform(0, side, p.shape)
    for k in range(15):
        pref = 10.0 * (targets - p) if k % 2 else rng.normal(scale=3.0, size=p.shape)
        v = nav.step(p, v, pref)
        p = p + dt * v
        rr, ob = clearances(p, radius, obstacles, domain)
        assert rr >= -TOL
        assert ob >= -TOL


def test_safety_touching_ring_pushed_inward():
    """A ring of touching robots all driving to the centre: no one may overlap."""
    n, radius = 24, 0.5
    ring = 1.0 / math.sin(math.pi / n) * radius  # chord exactly 2r
    ang = 2 * math.pi * np.arange(n) / n
    p = ring * np.column_stack([np.cos(ang), np.sin(ang)])
    p *= 1 + 1e-15
    nav = HRVONavigator(radius=radius, v_max=1.0, dt=0.5)
    v = np.zeros_like(p)
    for _ in range(30):
        v = nav.step(p, v, -p)
        p = p + 0.5 * v
        assert pdist(p).min() - 2 * radius >= -TOL


# --------------------------------------------------------------------------- specs and IO
def test_circle_preset_matches_literature():
    spec = load_navigation("circle")
    assert spec.robots == 250
    np.testing.assert_allclose(np.linalg.norm(spec.starts, axis=1), 200.0)
    np.testing.assert_allclose(spec.goals, -spec.starts)
    assert (spec.radius, spec.v_pref, spec.v_max, spec.dt) == (1.5, 1.0, 2.0, 0.25)
    assert (spec.neighbor_distance, spec.max_neighbors, spec.goal_radius) == (15.0, 10, 1.5)
    assert spec.max_steps >= 4 * 400 / 0.25


def test_preferred_velocity_slows_in_last_step():
    spec = circle_spec(robots=2)
    p = spec.goals + np.array([[0.1, 0.0], [0.0, -3.0]])
    pref = preferred_velocities(spec, p)
    np.testing.assert_allclose(pref[0], [-0.1 / spec.dt, 0.0])
    np.testing.assert_allclose(pref[1], [0.0, 1.0])


def test_result_save(tmp_path):
    ticks: list[int] = []
    res = simulate(circle_spec(robots=4, circle_radius=10.0), progress=ticks.append)
    assert sum(ticks) == res.steps
    out = res.save(tmp_path / "run")
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "robots",
        "steps",
        "all_arrived",
        "min_robot_clearance",
        "min_obstacle_clearance",
        "path_ratio",
        "wall_time_s",
        "median_step_ms",
    ):
        assert key in summary
    assert summary["min_obstacle_clearance"] is None
    data = np.load(out / "trajectory.npz")
    assert data["positions"].shape == (summary["steps"] + 1, 4, 2)
    assert data["time"].shape == (summary["steps"] + 1,)


def test_toml_spec(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(
        "[robots]\nstarts = [[0.2, 0.5], [0.8, 0.5]]\ngoals = [[0.8, 0.5], [0.2, 0.5]]\n"
        "radius = 0.02\nclearance = 0.01\nv_pref = 0.2\nv_max = 0.2\n"
        "[navigation]\ndt = 0.05\ngoal_radius = 0.01\nmax_steps = 400\n"
        "preferred = 'proportional'\nk_prop = 3.0\n"
        "[world]\ndomain = [0.0, 1.0, 0.0, 1.0]\n"
    )
    res = simulate(load_navigation(path))
    assert res.all_arrived
    assert res.min_robot_clearance >= -TOL and res.min_obstacle_clearance >= -TOL


def test_toml_unknown_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[robots]\nstarts = [[0, 0]]\ngoals = [[1, 1]]\nspeed = 3\n")
    with pytest.raises(ConfigError, match="robots.speed"):
        load_navigation(path)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"radius": -1.0}, "radius"),
        ({"v_max": 0.0}, "v_max"),
        ({"dt": 0.0}, "dt"),
        ({"starts": [[0.0, 0.0], [1.0, 0.0]]}, "robots.starts"),
        ({"obstacles": [[5.0, 0.0, 1.0]]}, "robots.starts"),
        ({"preferred": "fast"}, "preferred"),
    ],
)
def test_bad_spec_raises(kwargs, key):
    base = {"starts": [[0.0, 5.0], [5.0, 0.0]], "goals": [[10.0, 5.0], [5.0, 10.0]]}
    base.update(kwargs)
    with pytest.raises(ConfigError, match=key):
        NavigationSpec(**base)


def test_bad_navigator_inputs_raise():
    # a value the configuration would refuse, given from Python: a caller's ValueError
    for key, value, rule in (
        ("radius", 0.0, "a finite number > 0"),
        ("v_max", float("nan"), "a finite number > 0"),
        ("dt", True, "a finite number > 0"),
        ("w", -1.0, "a finite number >= 0"),
        ("max_neighbors", 1.5, "an integer >= 0"),
        ("samples", 0, "an integer >= 1"),
        ("time_horizon", "soon", "a finite number > 0"),
    ):
        args = {"radius": 0.1, "v_max": 1.0, "dt": 0.1, key: value}
        with pytest.raises(ValueError, match=f"^HRVONavigator: {key}: must be {rule}, got") as e:
            HRVONavigator(**args)
        assert not isinstance(e.value, ConfigError), key
    nav = HRVONavigator(radius=0.1, v_max=1.0, dt=0.1)
    with pytest.raises(ConfigError, match="preferred"):
        nav.step(np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((2, 2)))
    with pytest.raises(ConfigError, match="positions"):
        nav.step(np.array([[np.nan, 0.0]]), np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ConfigError, match="robots"):
        load_navigation("circle", robots=0)


# --------------------------------------------------------------------------- fast path
def _separated_cloud(rng, n, side, radius):
    """Up to ``n`` random points in ``[0, side]^2`` at least ``2 radius`` apart."""
    p = rng.uniform(0, side, (n, 2))
    keep = np.ones(len(p), dtype=bool)
    for i in range(len(p)):
        if keep[i]:
            d = np.linalg.norm(p[i + 1 :] - p[i], axis=1)
            keep[i + 1 :] &= d >= 2 * radius
    return p[keep]


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 200),
    st.sampled_from([None, 0.3, 2.0, 50.0]),
    st.sampled_from([None, 0, 1, 4, 10]),
)
def test_grid_neighbours_equal_kdtree(seed, n, dist, kmax):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, rng.uniform(0.5, 20.0), (n, 2))
    if rng.random() < 0.2:
        p[:, 1] = 0.0  # degenerate spread: all on a line
    nav = HRVONavigator(radius=0.01, v_max=1.0, dt=0.1, neighbor_distance=dist, max_neighbors=kmax)
    want_ptr, want_idx = nav._neighbors(cKDTree(p), p)
    k = -1 if kmax is None or kmax >= n - 1 else kmax
    p.setflags(write=False)  # as the navigator passes them (one compiled signature)
    got_ptr, got_idx = grid_neighbors(p, math.inf if dist is None else dist, k, 0.0)
    if k == 0 or n < 2:
        assert len(got_idx) == 0 and len(want_idx) == 0
        return
    np.testing.assert_array_equal(got_ptr, want_ptr)
    np.testing.assert_array_equal(got_idx, want_idx)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 300), st.floats(0.05, 5.0))
def test_grid_pairs_equal_kdtree(seed, n, reach):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, rng.uniform(1.0, 30.0), (n, 2))
    # arrays read-only, as the recorder passes them: writable ones would compile the kernels for
    # a second signature, which tests/test_first_run.py checks no caller makes
    p.setflags(write=False)
    grid = build_grid(p, rng.uniform(0.0, 2.0) * reach)
    for part in grid:
        if isinstance(part, np.ndarray):
            part.setflags(write=False)
    pi, pj = pairs_within(p, reach, *grid)
    want = cKDTree(p).query_pairs(reach, output_type="ndarray")
    want = want[np.lexsort((want[:, 1], want[:, 0]))] if len(want) else want.reshape(0, 2)
    np.testing.assert_array_equal(np.column_stack([pi, pj]), want)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 150),
    st.sampled_from([None, 0.5, 3.0]),
    st.sampled_from([None, 0, 3, 10]),
    st.booleans(),
    st.sampled_from([None, 0.5]),
)
# robots near a wall with a finite horizon, where the step before 9843a9b differed from the
# stages in the last bit (it clipped the preferred velocity after building the regions): about
# 3 in 1000 random examples, so the test failed now and then
@example(2567773750, 99, None, 10, True, 0.5)
@example(1259017115, 129, 0.5, 10, True, 0.5)
@example(346108774, 75, None, 10, True, 0.5)
@example(4130585029, 26, 0.5, None, True, 0.5)
@example(141221205, 73, 3.0, 10, True, 0.5)
@example(2087886328, 118, None, None, True, 0.5)
def test_fused_step_equals_reference_stages(seed, n, dist, kmax, bounded, horizon):
    """The one-call step computes exactly what cKDTree + HRVO + safety projection compute."""
    rng = np.random.default_rng(seed)
    radius, side = 0.1, rng.uniform(2.0, 12.0)
    p = _separated_cloud(rng, n, side, radius)
    obstacles = np.column_stack([rng.uniform(0, side, (2, 2)), [0.2, 0.3]])
    if len(obstacles):
        d = np.linalg.norm(p[:, None] - obstacles[None, :, :2], axis=2)
        p = p[np.all(d >= obstacles[None, :, 2] + radius, axis=1)]
    if bounded:
        p = p[np.all((p >= radius) & (p <= side - radius), axis=1)]
    nav = HRVONavigator(
        radius=radius,
        clearance=0.02,
        v_max=1.0,
        dt=0.2,
        obstacles=obstacles,
        domain=(0.0, side, 0.0, side) if bounded else None,
        neighbor_distance=dist,
        max_neighbors=kmax,
        time_horizon=horizon,
        time_horizon_obstacles=horizon,
    )
    v = rng.normal(size=p.shape)
    pref = rng.normal(size=p.shape) * 2
    fast = nav.step(p, v, pref)
    fast_fallbacks = nav.fallback_count_
    ref = nav.step_reference(p, v, pref)
    np.testing.assert_array_equal(fast, ref)
    assert fast_fallbacks == nav.fallback_count_


# --------------------------------------------------------------------------- polygons
def polygon_clearance(p, geometry):
    """Signed distance of each point ``(q, 2)`` to the polygons' surface (shapely, exact)."""
    d = shapely.distance(geometry.boundary, shapely.points(p))
    inside = shapely.contains_xy(geometry, p[:, 0], p[:, 1])
    return np.where(inside, -d, d)


@st.composite
def polygon_worlds(draw):
    """A square domain with random convex polygons (hulls of random points, some reaching past
    the boundary, some overlapping) and circles, and robots outside every obstacle."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    radius = draw(st.floats(0.02, 0.12))
    side = draw(st.floats(1.0, 3.0))
    polys = []
    for _ in range(draw(st.integers(1, 5))):
        centre = rng.uniform(-0.1, side + 0.1, 2)
        pts = centre + rng.uniform(-0.4, 0.4, (int(rng.integers(3, 8)), 2)) * side / 2
        hull = shapely.convex_hull(shapely.multipoints(pts))
        if hull.geom_type == "Polygon" and hull.area > 1e-3:
            polys.append(np.asarray(hull.exterior.coords)[:-1])
    assume(polys)
    geometry = shapely.union_all([shapely.Polygon(q) for q in polys])
    circles = np.column_stack([rng.uniform(0, side, (2, 2)), rng.uniform(0.05, 0.2, 2)])
    circles = circles[: int(rng.integers(0, 3))]
    want = draw(st.integers(1, 25))
    cand = rng.uniform(radius, side - radius, (60 * want, 2))
    ok = polygon_clearance(cand, geometry) >= radius
    if len(circles):
        d = np.linalg.norm(cand[:, None] - circles[None, :, :2], axis=2)
        ok &= np.all(d >= circles[None, :, 2] + radius, axis=1)
    pts: list[np.ndarray] = []
    for c in cand[ok]:
        if not pts or np.min(np.linalg.norm(np.array(pts) - c, axis=1)) >= 2 * radius:
            pts.append(c)
        if len(pts) == want:
            break
    assume(pts)
    return seed, radius, (0.0, side, 0.0, side), geometry, circles, np.array(pts)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    polygon_worlds(),
    st.sampled_from(["goals", "random", "adversarial"]),
    st.sampled_from([None, 0.5, 2.0]),
    st.integers(5, 40),
)
def test_safety_invariant_polygon_worlds(world, mode, horizon, steps):
    """No robot ever comes closer than its radius to a polygon (exact shapely distance to the
    union, from the positions), to a circle, another robot or the boundary, whatever it wants."""
    seed, radius, domain, geometry, circles, p = world
    rng = np.random.default_rng(seed + 1)
    v_max, dt = float(rng.uniform(0.1, 2.0)), float(rng.uniform(0.02, 0.3))
    nav = HRVONavigator(
        radius=radius,
        clearance=float(rng.choice([0.0, 0.5 * radius])),
        v_max=v_max,
        dt=dt,
        obstacles=circles,
        segments=geometry_segments(geometry, domain),
        domain=domain,
        max_neighbors=int(rng.choice([3, 10])),
        time_horizon_obstacles=horizon,
    )
    corners = shapely.get_coordinates(geometry.boundary)
    goals = rng.uniform(0, domain[1], p.shape)
    v = np.zeros_like(p)
    for _ in range(steps):
        if mode == "goals":
            pref = 3.0 * (goals - p)
        elif mode == "random":
            pref = rng.normal(scale=2 * v_max, size=p.shape)
        else:  # at the nearest polygon vertex, faster than allowed
            d = np.linalg.norm(p[:, None] - corners[None], axis=2)
            pref = 10 * v_max * (corners[np.argmin(d, axis=1)] - p)
        v = nav.step(p, v, pref)
        assert np.all(np.linalg.norm(v, axis=1) <= v_max * (1 + 1e-12))
        p = p + dt * v
        assert polygon_clearance(p, geometry).min() - radius >= -TOL
        rr, ob = clearances(p, radius, circles, domain)
        assert rr >= -TOL
        assert ob >= -TOL


def _free(v, tau, radius, circles, segments, walls, dt):
    """Whether the straight motion at velocity ``v`` from the origin for ``tau`` (a long way for
    None) keeps at least the combined radius from every circle and segment (shapely), and one
    step keeps the radius from each wall ``(normal, distance)``."""
    if any(dt * (v @ n) > gap - radius + 1e-9 for n, gap in walls):
        return False
    reach = 1e6 if tau is None else tau
    path = shapely.LineString([(0.0, 0.0), (reach * v[0], reach * v[1])])
    if np.all(v == 0):
        path = shapely.Point(0.0, 0.0)
    for x, y, r_o in circles:
        if path.distance(shapely.Point(x, y)) < radius + r_o - 1e-9:
            return False
    for x0, y0, x1, y1 in segments:
        if path.distance(shapely.LineString([(x0, y0), (x1, y1)])) < radius - 1e-9:
            return False
    return True


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([None, 0.5, 2.0]),
    st.integers(0, 4),
    st.booleans(),
)
def test_velocity_choice_is_free_and_nearest(seed, horizon, nseg, walls):
    """One robot among random segments, circles and domain walls (outside their bands): the
    velocity it gets keeps clear of every capsule within the horizon (checked with shapely) and
    of the walls for a step, and no sampled free velocity is nearer to the preferred one (the
    candidates cover every vertex of the free set: sides, caps, faces, walls and the speed
    circle, and their crossings)."""
    rng = np.random.default_rng(seed)
    radius, v_max, dt = 0.1, 1.0, 0.1
    segments = rng.uniform(-0.8, 0.8, (nseg, 4))
    circles = np.column_stack([rng.uniform(-0.8, 0.8, (2, 2)), rng.uniform(0.05, 0.3, 2)])
    circles = circles[: int(rng.integers(0 if nseg else 1, 3))]
    domain = None
    wall_list = []
    if walls:  # each wall between the band's edge and 2 steps of v_max beyond it
        gaps = radius + rng.uniform(0.0, 2 * v_max * dt, 4)
        domain = (-gaps[0], gaps[1], -gaps[2], gaps[3])
        normals = ([-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0])
        wall_list = [(np.array(n), g) for n, g in zip(normals, gaps, strict=True)]
    origin = shapely.Point(0.0, 0.0)
    assume(
        all(origin.distance(shapely.LineString(q.reshape(2, 2))) > radius + 1e-3 for q in segments)
    )
    assume(all(np.hypot(x, y) > radius + r + 1e-3 for x, y, r in circles))
    pref = rng.normal(size=2)
    pref *= rng.uniform(0.2, 1.0) * v_max / np.linalg.norm(pref)
    nav = HRVONavigator(
        radius=radius,
        v_max=v_max,
        dt=dt,
        obstacles=circles,
        segments=segments,
        domain=domain,
        time_horizon_obstacles=horizon,
    )
    got = nav.step(np.zeros((1, 2)), np.zeros((1, 2)), pref[None])[0]
    assume(nav.fallback_count_ == 0)
    free = lambda v: _free(v, horizon, radius, circles, segments, wall_list, dt)  # noqa: E731
    assert free(got)
    # samples of the speed disc nearer to the preferred velocity than the choice: none free
    gap = np.linalg.norm(got - pref) - 1e-6
    if gap <= 0:
        return  # the preferred velocity itself
    rho = np.sqrt(rng.uniform(0, 1, 4000)) * gap
    ang = rng.uniform(0, 2 * np.pi, 4000)
    near = pref + np.column_stack([rho * np.cos(ang), rho * np.sin(ang)])
    near = near[np.linalg.norm(near, axis=1) <= v_max]
    assert not any(free(v) for v in near)


def test_world_segments_are_the_obstacle_boundary_inside_the_domain():
    world = World(
        domain=(0.0, 2.0, 0.0, 1.0),
        rectangles=[[0.5, -0.2, 0.8, 0.4], [0.7, 0.3, 1.2, 0.6]],
        polygons=[[[1.5, 0.5], [2.5, 0.7], [1.6, 1.2]]],
        walls=[[0.1, 0.9, 0.4, 0.9, 0.05]],
    )
    seg = obstacle_segments(world)
    box = shapely.box(0.0, 0.0, 2.0, 1.0)
    boundary = shapely.intersection(world.geometry, box).boundary
    lines = shapely.linestrings(seg.reshape(-1, 2, 2))
    # every segment lies on the clipped geometry's boundary, none on the domain's
    assert np.all(shapely.distance(lines, boundary) < 1e-12)
    mids = 0.5 * (seg[:, :2] + seg[:, 2:])
    assert np.all(world.boundary_clearance(mids) > 1e-12)
    # and together they are that boundary without its part on the domain's boundary
    on_domain = shapely.intersection(boundary, box.boundary).length
    np.testing.assert_allclose(shapely.length(lines).sum(), boundary.length - on_domain)
    assert obstacle_segments(World(obstacles=[[0.5, 0.5, 0.1]])).shape == (0, 4)


@pytest.mark.parametrize("preset", ["office", "warehouse", "maze"])
def test_missions_keep_clear_of_the_exact_geometry(preset):
    """The navigator gets the polygons' edges (not stand-in circles): clearance recomputed from
    the trajectory against the exact shapely geometry, the boundary and the other robots."""
    config = swarmcov.apply_overrides(swarmcov.load_scenario(preset), ["iterations=3"])
    result = swarmcov.run(config, seed=0)
    world, r = result.world, config.robots.radius
    p = result.positions.reshape(-1, 2)
    static = np.minimum(world.obstacle_clearance(p), world.boundary_clearance(p)) - r
    assert static.min() >= -TOL
    assert result.min_obstacle_clearance == pytest.approx(static.min(), abs=1e-12)
    assert min(pdist(q).min() for q in result.positions) - 2 * r >= -TOL
    assert result.collisions == 0
    # the robots keep their clearance from the walls too (HRVO's band), not just their radius
    assert static.min() >= config.robots.clearance - 1e-6


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 80),
    st.sampled_from([None, 0.5, 2.0]),
    st.sampled_from([None, 1.0]),
    st.booleans(),
)
def test_fused_step_equals_reference_stages_with_segments(seed, n, horizon, robot_horizon, rest):
    """With obstacle segments, truncated cones and robots at rest, the one-call step computes
    exactly what the separate stages compute."""
    rng = np.random.default_rng(seed)
    radius, side = 0.1, 6.0
    boxes = [shapely.box(*xy, *(xy + rng.uniform(0.3, 1.5, 2))) for xy in rng.uniform(0, 5, (3, 2))]
    geometry = shapely.union_all(boxes)
    p = _separated_cloud(rng, n, side, radius)
    p = p[polygon_clearance(p, geometry) >= radius]
    p = p[np.all((p >= radius) & (p <= side - radius), axis=1)]
    assume(len(p))
    nav = HRVONavigator(
        radius=radius,
        clearance=0.02,
        v_max=1.0,
        dt=0.2,
        obstacles=np.array([[3.0, 3.0, 0.2]]),
        segments=geometry_segments(geometry, (0.0, side, 0.0, side)),
        domain=(0.0, side, 0.0, side),
        max_neighbors=6,
        time_horizon=robot_horizon,
        time_horizon_obstacles=horizon,
    )
    v = rng.normal(size=p.shape)
    if rest:
        v[rng.random(len(p)) < 0.5] = 0.0
    pref = rng.normal(size=p.shape) * 2
    fast = nav.step(p, v, pref)
    fast_fallbacks = nav.fallback_count_
    ref = nav.step_reference(p, v, pref)
    np.testing.assert_array_equal(fast, ref)
    assert fast_fallbacks == nav.fallback_count_


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 120),
    st.sampled_from([None, 0.5, 3.0]),
    st.sampled_from([None, 3, 10]),
    st.integers(1, 200),
)
def test_step_does_not_depend_on_buffer_capacity(seed, n, dist, kmax, extra):
    """The fused step sizes the choice's buffers for every robot as a neighbour of each (or
    ``max_neighbors``), the reference stages for the largest neighbour list; the candidates come
    in batches as large as the buffers. Far obstacle segments (beyond the obstacle horizon's
    reach: no region, only wider buffers) change neither step's velocities, in the last bit."""
    rng = np.random.default_rng(seed)
    radius = 0.1
    p = _separated_cloud(rng, n, rng.uniform(1.0, 12.0), radius)
    ys = np.arange(extra, dtype=float)
    far = np.column_stack([np.full(extra, 1e3), ys, np.full(extra, 1e3 + 1.0), ys + 0.5])
    kw = dict(
        radius=radius,
        clearance=0.02,
        v_max=1.0,
        dt=0.2,
        neighbor_distance=dist,
        max_neighbors=kmax,
        time_horizon=0.5,
        time_horizon_obstacles=0.5,
    )
    narrow, wide = HRVONavigator(**kw), HRVONavigator(**kw, segments=far)
    v = rng.normal(size=p.shape)
    pref = rng.normal(size=p.shape) * 2
    fast = narrow.step(p, v, pref)
    np.testing.assert_array_equal(wide.step(p, v, pref), fast)
    np.testing.assert_array_equal(wide.step_reference(p, v, pref), fast)
    np.testing.assert_array_equal(narrow.step_reference(p, v, pref), fast)


# --------------------------------------------------------------------------- blocks
def test_blocks_preset_is_rvo2s_blocks_example():
    spec = load_navigation("blocks")
    assert spec.robots == 100
    # 5 x 5 lattices of pitch 10 from (55, 55) in each corner, goals in the opposite corner
    for sx in (1, -1):
        for sy in (1, -1):
            mine = (np.sign(spec.starts[:, 0]) == sx) & (np.sign(spec.starts[:, 1]) == sy)
            lattice = np.abs(spec.starts[mine])
            assert sorted(map(tuple, lattice)) == sorted(
                (55.0 + 10 * i, 55.0 + 10 * j) for i in range(5) for j in range(5)
            )
            np.testing.assert_array_equal(spec.goals[mine], [[-75 * sx, -75 * sy]] * 25)
    squares = [shapely.Polygon(b) for b in BLOCKS]
    assert all(q.exterior.is_ccw and q.area == 900.0 for q in squares)
    assert shapely.union_all(squares).equals(spec.geometry)
    assert (spec.radius, spec.v_pref, spec.v_max, spec.dt) == (2.0, 1.0, 2.0, 0.25)
    assert (spec.neighbor_distance, spec.max_neighbors, spec.goal_radius) == (15.0, 10, 20.0)
    assert len(spec.segments) == 16
    with pytest.raises(ConfigError, match="4 k"):
        blocks_spec(robots=10)


def test_blocks_all_arrive_without_overlap():
    spec = load_navigation("blocks")
    res = simulate(spec)
    assert res.all_arrived
    p = res.positions.reshape(-1, 2)
    assert polygon_clearance(p, spec.geometry).min() - spec.radius >= -1e-9
    assert res.min_obstacle_clearance >= -1e-9
    assert res.min_robot_clearance >= -1e-9


def test_toml_polygons(tmp_path):
    path = tmp_path / "corridor.toml"
    path.write_text(
        "[robots]\nstarts = [[0.5, 1.0]]\ngoals = [[3.5, 1.0]]\nradius = 0.2\n"
        "[navigation]\ndt = 0.1\ngoal_radius = 0.05\nmax_steps = 400\n"
        "time_horizon_obstacles = 1.0\n"
        "[world]\ndomain = [0.0, 4.0, 0.0, 2.0]\n"
        "polygons = [[[1.5, 0.0], [2.5, 0.0], [2.5, 1.2], [1.5, 1.2]]]\n"
    )
    spec = load_navigation(path)
    assert len(spec.polygons) == 1 and len(spec.segments) == 3  # the base lies on the boundary
    res = simulate(spec)
    assert res.all_arrived
    assert res.min_obstacle_clearance >= -TOL
    assert polygon_clearance(res.positions[:, 0], spec.geometry).min() >= spec.radius - TOL
    bad = path.read_text().replace("[2.5, 1.2], [1.5, 1.2]", "[1.5, 1.2], [2.5, 1.2]")
    path.write_text(bad)
    with pytest.raises(ConfigError, match="world.polygons"):
        load_navigation(path)


# ---- the run's deadlock breaker (navigation.unstick, Sidestep)

#: Two deadlocks along the left face (x = 10) of Blocks' lower-right block: robots going to
#: the lower-right corner pressed against the face meet robots going to the upper-right one.
#: ``five`` is where 5 of the 100 robots of ``blocks`` stopped for good when the kernels were
#: compiled for a generic x86-64 CPU (``NUMBA_CPU_NAME=generic``), rounded.
HEAD_ON = {
    "pair": ([[8.0, -21.0], [8.0, -25.01]], [[75.0, -75.0], [75.0, 75.0]]),
    "five": (
        [[8.0, -20.93], [8.0, -28.93], [4.87, -18.42], [8.0, -24.93], [4.27, -22.39]],
        [[75.0, -75.0], [75.0, 75.0], [75.0, -75.0], [75.0, -75.0], [75.0, 75.0]],
    ),
}


def head_on(name: str, unstick: bool) -> NavigationSpec:
    starts, goals = HEAD_ON[name]
    return NavigationSpec(
        starts=starts,
        goals=goals,
        polygons=[np.array(b) for b in BLOCKS],
        radius=2.0,
        goal_radius=20.0,
        max_steps=1500,
        time_horizon_obstacles=1.0,
        neighbor_distance=15.0,
        max_neighbors=10,
        unstick=unstick,
    )


@pytest.mark.parametrize("name", sorted(HEAD_ON))
def test_head_on_along_a_wall_is_a_deadlock_of_the_navigator(name):
    """Without the breaker the robots stay where they are: each one's admissible velocities are
    the quarter plane away from the wall and from the robot ahead, whose point nearest to its
    preferred velocity (into the wall and forward) is zero."""
    res = simulate(head_on(name, unstick=False))
    assert not res.all_arrived
    # over the last 500 steps no robot moves 1% of the way its preferred speed would take it
    moved = np.linalg.norm(res.positions[-1] - res.positions[-501], axis=1)
    assert np.all(moved < 0.01 * res.spec.v_pref * res.spec.dt * 500)
    assert res.min_robot_clearance >= -1e-9 and res.min_obstacle_clearance >= -1e-9


@pytest.mark.parametrize("name", sorted(HEAD_ON))
def test_sidestep_clears_the_head_on_deadlock(name):
    res = simulate(head_on(name, unstick=True))
    assert res.all_arrived
    assert res.min_robot_clearance >= -1e-9 and res.min_obstacle_clearance >= -1e-9
    p = res.positions.reshape(-1, 2)
    assert polygon_clearance(p, res.spec.geometry).min() - res.spec.radius >= -1e-9


def test_sidestep_turns_the_held_robots_to_their_right():
    """Held: short of the goal and moved less than a tenth of its preferred way over the last
    ``CHECK_STEPS`` steps; a held robot's preferred velocity (x, y) becomes (y, -x)."""
    spec = head_on("pair", unstick=True)
    start = np.array(spec.starts)
    side = Sidestep(spec, start)
    pref = preferred_velocities(spec, start)
    moved = start.copy()
    moved[1] += 0.5 * spec.v_pref * spec.dt * Sidestep.CHECK_STEPS * np.array([0.0, 1.0])
    for _ in range(Sidestep.CHECK_STEPS):
        np.testing.assert_array_equal(side.preferred(pref), pref)  # nobody held yet
        side.stepped(moved)
    np.testing.assert_array_equal(side.turned, [True, False])  # robot 1 moved half its way
    out = side.preferred(pref)
    np.testing.assert_array_equal(out[0], [pref[0, 1], -pref[0, 0]])
    np.testing.assert_array_equal(out[1], pref[1])
    assert pref[0, 0] * out[0, 1] - pref[0, 1] * out[0, 0] < 0  # clockwise


def test_sidestep_changes_no_run_without_a_held_robot():
    """8 robots on a circle cross its centre without anyone held: the same trajectories with
    and without the breaker, bit for bit."""
    on = simulate(circle_spec(robots=8, circle_radius=20.0))
    off = simulate(dataclasses.replace(circle_spec(robots=8, circle_radius=20.0), unstick=False))
    np.testing.assert_array_equal(on.positions, off.positions)
    assert on.all_arrived
