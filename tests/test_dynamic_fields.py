"""Fields that move: drifting features against a step-by-step billiard and scipy's normal
density, the plume solver against exact mass balances, walls and the analytic Gaussian puff of
the advection-diffusion equation, and both in a mission."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import multivariate_normal

import swarmcov
from swarmcov import registry
from swarmcov.errors import ConfigError
from swarmcov.experiments.dynamic import (
    cost_curve,
    dynamic_regret,
    estimate_rmse,
    time_averaged_cost,
)
from swarmcov.field import GaussianMixtureField, SensoryField
from swarmcov.field.drifting import DriftingField, reflect
from swarmcov.field.plume import PlumeField, PlumeSolver, WindProcess
from swarmcov.mission import build_world


# ------------------------------------------------------------------------------ static
def test_static_fields_ignore_the_time() -> None:
    pts = np.random.default_rng(0).uniform(0, 1, (50, 2))
    bumps = SensoryField(np.array([[0.3, 0.4, 2.0], [0.7, 0.2, 1.0]]), 0.04)
    mix = GaussianMixtureField(np.array([[0.5, 0.5, 0.1, 0.2, 0.3, 1.0]]))
    for f in (bumps, mix):
        assert np.array_equal(f(pts, 123.4), f(pts))
        assert not getattr(f, "time_varying", False)


# ---------------------------------------------------------------------------- drifting
def _billiard(start: float, v: float, lo: float, hi: float, t: float, steps: int) -> float:
    """A point moved in ``steps`` equal steps, each overshoot past an edge folded back and the
    velocity reversed: the direct simulation of an elastic reflection."""
    x, dt = start, t / steps
    for _ in range(steps):
        x += v * dt
        while x < lo or x > hi:
            if x > hi:
                x, v = 2 * hi - x, -v
            else:
                x, v = 2 * lo - x, -v
    return x


@pytest.mark.parametrize("v", [0.37, -1.9, 5.3, 0.0])
def test_reflection_matches_a_step_by_step_billiard(v: float) -> None:
    lo, hi, start = -1.0, 2.5, 0.4
    for t in (0.0, 0.3, 1.7, 9.1, 40.0):
        direct = _billiard(start, v, lo, hi, t, 997)
        assert reflect(np.array(start), np.array(v), t, lo, hi) == pytest.approx(direct, abs=1e-9)
        assert lo <= reflect(np.array(start), np.array(v), t, lo, hi) <= hi


def test_drifting_field_is_the_mixture_of_its_moved_means() -> None:
    rows = np.array([[0.2, 0.3, 0.1, 2.0, 0.5, -0.2], [0.8, 0.9, 0.05, 1.0, -0.1, 0.7]])
    field = DriftingField(rows, (0.0, 1.0, 0.0, 1.0))
    pts = np.random.default_rng(1).uniform(0, 1, (40, 2))
    for t in (0.0, 0.7, 3.2):
        expected = np.zeros(len(pts))
        for x, y, sigma, w, vx, vy in rows:
            mx = _billiard(x, vx, 0.0, 1.0, t, 500)
            my = _billiard(y, vy, 0.0, 1.0, t, 500)
            expected += w * multivariate_normal([mx, my], sigma**2 * np.eye(2)).pdf(pts)
        assert np.allclose(field(pts, t), expected, rtol=1e-8, atol=1e-10)
    assert not np.allclose(field(pts, 0.0), field(pts, 1.0))


def _drifting_config(**keys):
    base = {
        "field.kind": "drifting",
        "field.bumps": [],
        "field.features": [[0.3, 0.3, 0.1, 1.0, 0.05, 0.02], [0.7, 0.6, 0.08, 0.5, -0.03, 0.04]],
        "field.noise_variance": 0.0,
        "estimation.noise_variance": 0.01,
        "mission.iterations": 3,
        "navigation.timeout": 1.0,
    }
    return swarmcov.load_scenario("scenario1").replace_keys({**base, **keys})


@pytest.mark.parametrize("sensor", ["point", "footprint"])
def test_a_mission_measures_and_scores_the_field_of_its_time(sensor: str) -> None:
    keys = {"sensing.kind": sensor, "sensing.size": 0.1} if sensor == "footprint" else {}
    mission = swarmcov.Mission(_drifting_config(**keys), seed=2)
    world, field = mission.world, mission.field
    times = [0.0]
    for row in mission:
        times.append(row["mission_time_s"])
        # the row's truth is the field at the row's time
        expected = field(world.centres, row["mission_time_s"]).reshape(world.shape)
        assert np.array_equal(mission.truth, expected)
    rows = mission.recorder.measurements
    for it in (1, 2, 3):  # each iteration measures at its start, the time of the last row
        mine = rows[rows[:, 0] == it]
        assert np.array_equal(mine[:, 4], field(mine[:, 2:4], times[it - 1]))
    assert not np.array_equal(field(world.centres, times[0]), field(world.centres, times[-1]))


def test_drifting_features_must_start_inside_the_box() -> None:
    config = _drifting_config(**{"field.features": [[1.5, 0.3, 0.1, 1.0, 0.0, 0.0]]})
    with pytest.raises(ConfigError, match=r"^field\.features\[0\]: the mean must start inside"):
        swarmcov.Mission(config, seed=0)


# ------------------------------------------------------------------------------- plume
def _box(n: int = 30) -> np.ndarray:
    free = np.ones((n, n), dtype=bool)
    free[8:20, 12:15] = False  # a building in the way
    return free


@pytest.mark.parametrize("flow", ["uniform", "potential"])
def test_a_closed_box_keeps_exactly_the_mass_released(flow: str) -> None:
    free = _box()
    solver = PlumeSolver(free, 0.1, 0.02, boundary="closed", flow=flow)
    h2 = 0.01
    sources = ((3, 3, 2.0, 0.0, 1.5), (25, 20, 0.5, 0.7, math.inf))
    c = np.zeros(free.shape)
    t = 0.0
    for k in range(12):
        wind = (0.8 * math.cos(k), 0.8 * math.sin(k))  # a new wind each interval
        c = solver.advance(c, wind, t, 0.5, sources)
        t += 0.5
        released = 2.0 * min(t, 1.5) + 0.5 * max(0.0, t - 0.7)
        assert c.sum() * h2 == pytest.approx(released, rel=1e-12)
        assert c.min() >= 0.0 and np.all(c[~free] == 0.0)


def test_decay_takes_exactly_its_share() -> None:
    free = _box()
    solver = PlumeSolver(free, 0.1, 0.05, boundary="closed", flow="uniform", decay=0.3)
    c = np.zeros(free.shape)
    c[5, 5] = 100.0
    mass = c.sum()
    c = solver.advance(c, (0.4, -0.2), 0.0, 2.0)
    assert c.sum() == pytest.approx(mass * math.exp(-0.3 * 2.0), rel=1e-12)


def test_no_gas_passes_a_wall() -> None:
    free = np.ones((20, 24), dtype=bool)
    free[:, 11] = False  # a wall from edge to edge
    for boundary in ("open", "closed"):
        solver = PlumeSolver(free, 0.1, 0.05, boundary=boundary, flow="uniform")
        c = solver.advance(np.zeros(free.shape), (1.0, 0.0), 0.0, 5.0, ((10, 5, 1.0, 0, 9),))
        assert np.all(c[:, 11:] == 0.0)  # the wind blows at the wall: nothing goes through
        assert c[:, :11].sum() > 0


def test_potential_flow_is_divergence_free_and_goes_through_a_door() -> None:
    free = np.ones((24, 30), dtype=bool)
    free[:, 14] = False
    free[10:13, 14] = True  # a door
    free[3:6, 4:8] = False  # a building
    solver = PlumeSolver(free, 0.1, 0.01, flow="potential")
    ux, uy = solver.face_velocities((0.5, 0.1))
    div = ux[:, 1:] - ux[:, :-1] + uy[1:, :] - uy[:-1, :]
    assert np.abs(div[free]).max() < 1e-9
    assert np.all(ux[~solver.open_x] == 0) and np.all(uy[~solver.open_y] == 0)
    # all the wind crossing the wall's line goes through the door, faster than outside
    assert ux[10:13, 14].min() > 0.5 and np.all(ux[:10, 14] == 0)
    # the flow entering the west edge leaves through the door: the same volume per second
    assert ux[10:13, 14].sum() == pytest.approx(ux[:, 15].sum(), rel=1e-9)


def _puff(x, y, mass, d, t, x0, u):
    r2 = (x - x0[0] - u[0] * t) ** 2 + (y - x0[1] - u[1] * t) ** 2
    return mass / (4 * math.pi * d * t) * np.exp(-r2 / (4 * d * t))


def _puff_error(h: float) -> float:
    side, d, u, x0, t0, t1 = 6.0, 0.05, (0.4, 0.2), (2.0, 2.0), 1.0, 3.0
    n = round(side / h)
    xs = (np.arange(n) + 0.5) * h
    x, y = np.meshgrid(xs, xs)
    solver = PlumeSolver(np.ones((n, n), dtype=bool), h, d, flow="uniform")
    c = solver.advance(_puff(x, y, 1.0, d, t0, x0, u), u, t0, t1 - t0)
    exact = _puff(x, y, 1.0, d, t1, x0, u)
    assert c.sum() * h * h == pytest.approx(1.0, abs=1e-3)  # next to nothing left by the edges
    return float(np.abs(c - exact).sum() * h * h)  # L1 error, relative to the mass 1


def test_the_solver_converges_to_the_analytic_puff_at_first_order() -> None:
    e1, e2 = _puff_error(0.05), _puff_error(0.025)
    assert e2 < e1 < 0.1
    order = math.log2(e1 / e2)  # upwind and explicit Euler: first order (0.92 here)
    assert 0.8 < order < 1.2, (e1, e2, order)


def test_the_plume_is_a_function_of_time_alone() -> None:
    free = _box()
    solver = PlumeSolver(free, 0.1, 0.02)
    wind = WindProcess((0.5, 0.0), 0.5, direction_sd=30.0, speed_sd=0.2, time_s=5.0, seed=4)
    field = PlumeField(solver, (0.0, 0.0), ((3, 3, 1.0, 0.0, math.inf),), wind, 0.5)
    pts = np.random.default_rng(0).uniform(0, 3, (60, 2))
    late = field(pts, 7.3)
    early = field(pts, 2.05)
    again = PlumeField(
        PlumeSolver(free, 0.1, 0.02),
        (0.0, 0.0),
        ((3, 3, 1.0, 0.0, math.inf),),
        WindProcess((0.5, 0.0), 0.5, direction_sd=30.0, speed_sd=0.2, time_s=5.0, seed=4),
        0.5,
    )
    assert np.array_equal(again(pts, 2.05), early) and np.array_equal(field(pts, 7.3), late)
    # between two frames the field is their linear interpolation
    g0, g1, gm = field.grid(2.0), field.grid(2.5), field.grid(2.2)
    assert np.allclose(gm, 0.6 * g0 + 0.4 * g1, rtol=1e-12, atol=1e-15)
    assert wind(3) != wind(4)  # the wind varies ...
    assert WindProcess((0.5, 0.0), 0.5)(7) == (0.5, 0.0)  # ... only when asked to


def _plume_config(**keys):
    base = {
        "field.kind": "plume",
        "field.bumps": [],
        "field.sources": [{"position": [3.3, 2.4], "rate": 2.0}],
        "field.wind": [0.3, 0.0],
        "mission.iterations": 2,
        "navigation.timeout": 5.0,
        "estimation.method": "cells",
    }
    return swarmcov.load_scenario("office").replace_keys({**base, **keys})


def test_plume_in_the_closed_office_goes_through_a_door_and_keeps_its_mass() -> None:
    config = _plume_config(**{"field.boundary": "closed"})
    world = build_world(config)
    field = registry.get("field", "plume").factory(config, world)
    g = field.grid(40.0)
    assert g.sum() * world.spacing**2 == pytest.approx(80.0, rel=1e-12)
    # gas reached the corridor (y in 5..7) through the room's door; none is in the walls
    corridor = (world.ys > 5.0) & (world.ys < 7.0)
    assert g[corridor].sum() > 0
    assert np.all(g[~world.free] == 0.0) and g.min() >= 0.0


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"field.sources": [{"position": [6.7, 2.0], "rate": 1.0}]}, r"in an obstacle cell"),
        ({"field.sources": [{"position": [30.0, 2.0], "rate": 1.0}]}, r"must lie in the domain"),
        (
            {"field.sources": [{"position": [3.0, 2.0], "rate": 1.0, "start": 5, "stop": 2}]},
            r"^field\.sources\[0\]\.stop: must be > start",
        ),
    ],
)
def test_bad_sources_are_refused_before_the_mission(keys, message) -> None:
    with pytest.raises(ConfigError, match=message):
        swarmcov.Mission(_plume_config(**keys), seed=0)


def test_a_plume_mission_runs_and_rolls_back() -> None:
    config = _plume_config()
    a = swarmcov.Mission(config, seed=1)
    rows_a = list(a)
    b = swarmcov.Mission(config, seed=1)
    b.step()
    truth = b.truth
    original = b.navigator.step
    b.navigator.step = lambda *args: (_ for _ in ()).throw(KeyboardInterrupt)
    with pytest.raises(KeyboardInterrupt):
        b.step()
    b.navigator.step = original
    assert b.truth is truth
    rows_b = [rows_a[0], b.step()]
    for ra, rb in zip(rows_a, rows_b, strict=True):
        assert {k: v for k, v in ra.items() if not k.startswith("t_")} == {
            k: v for k, v in rb.items() if not k.startswith("t_")
        }
    assert rows_a[-1]["cost_true"] > 0


# ----------------------------------------------------------------------------- metrics
def _fake_result(times, costs, start):
    costs = np.asarray(costs, dtype=float)
    normalized = costs / start
    curve = np.column_stack([np.arange(1, len(times) + 1), times, costs, normalized])
    metrics = {
        "mission_time_s": np.asarray(times, dtype=float),
        "cost_true": costs,
        "cost_normalized": normalized,
        "mse": np.full(len(times), 0.25),
    }
    return SimpleNamespace(cost_curve=curve, metrics=metrics)


def test_time_averaged_cost_and_regret_of_linear_curves() -> None:
    t = np.arange(1.0, 11.0)
    a = _fake_result(t, 2.0 + t, 2.0)  # H(t) = 2 + t, normalised 1 + t / 2
    tb = np.arange(0.5, 12.0, 1.5)
    b = _fake_result(tb, 1.0 + tb, 1.0)  # H*(t) = 1 + t
    # (1 / 9) integral_1^10 (1 + t / 2) dt = 1 + 11 / 4
    assert time_averaged_cost(a) == pytest.approx(3.75, rel=1e-14)
    times, values = cost_curve(a)
    assert np.array_equal(times, t) and np.array_equal(values, 1.0 + t / 2)
    # integral_1^10 ((2 + t) - (1 + t)) dt: where both curves are
    assert dynamic_regret(a, b) == pytest.approx(9.0, rel=1e-12)
    assert dynamic_regret(b, a) == pytest.approx(-9.0, rel=1e-12)
    assert dynamic_regret(a, a) == 0.0
    assert np.array_equal(estimate_rmse(a), np.full(10, 0.5))
    # without a cost curve, the metrics rows
    rows = SimpleNamespace(cost_curve=np.zeros((0, 4)), metrics=a.metrics)
    assert time_averaged_cost(rows) == pytest.approx(3.75, rel=1e-14)


def test_the_cost_curve_is_against_the_truth_of_each_step() -> None:
    from swarmcov.partition import coverage_cost

    config = _drifting_config(**{"metrics.cost_every_steps": 3, "mission.iterations": 2})
    result = swarmcov.run(config, seed=3)
    world, field = result.world, swarmcov.Mission(config, seed=3).field
    assert len(result.cost_curve) > 3
    for step, t, cost, normalized in result.cost_curve:
        truth = field(world.centres, t).reshape(world.shape)
        assert cost == coverage_cost(world, result.positions[int(step)], truth)
        # normalised by the start positions' cost on the same truth
        assert normalized == cost / coverage_cost(world, result.positions[0], truth)
        assert t == pytest.approx(step * config.navigation.dt, rel=1e-12)
    assert 0 < time_averaged_cost(result) < 10
