"""The mission engine: stepping, the read-only state, termination, and the registry's stages
(a conformance test that runs on every registered implementation of every kind)."""

from __future__ import annotations

import numpy as np
import pytest

import swarmcov
from swarmcov import registry
from swarmcov.controllers import Controller, Observation
from swarmcov.mission import Mission, Strategy
from swarmcov.record import METRIC_COLUMNS


def _config(*sets: str) -> swarmcov.Config:
    base = ["iterations=4", "navigation.timeout=1.0"]
    return swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), [*base, *sets])


def test_step_returns_the_metrics_row_and_advances() -> None:
    mission = Mission(_config(), seed=2)
    assert mission.state.iteration == 0 and not mission.done
    row = mission.step()
    assert tuple(row) == METRIC_COLUMNS
    assert row["iteration"] == 1 == mission.state.iteration
    assert row["mission_time_s"] == pytest.approx(mission.state.time_s)
    rows = list(mission)
    assert [r["iteration"] for r in rows] == [2, 3, 4]
    assert mission.done
    with pytest.raises(RuntimeError, match="already done"):
        mission.step()


def test_state_is_a_read_only_view_with_documented_shapes() -> None:
    mission = Mission(_config(), seed=0)
    mission.step()
    s = mission.state
    n, shape = 8, mission.world.shape
    assert s.positions.shape == s.velocities.shape == s.goals.shape == s.centroids.shape == (n, 2)
    assert s.mean.shape == s.variance.shape == s.labels.shape == shape
    assert s.explore.shape == (n,) and s.explore.dtype == bool
    assert len(s.routes) == n and all(r.shape[1] == 2 for r in s.routes)
    for array in (s.positions, s.mean, s.variance, s.labels, s.goals, s.routes[0]):
        with pytest.raises(ValueError):
            array[...] = 0
    # the labels partition exactly the free cells
    assert np.array_equal(s.labels >= 0, mission.world.free)
    # the state's posterior is the estimator's at the iteration's measurement
    mean, var = mission.estimator.grid_mean_variance()
    assert np.array_equal(s.mean.ravel(), mean) and np.array_equal(s.variance.ravel(), var)


class _Writer:
    """A controller that tries to write every array of its observation (re-enabling writing
    first), then decides as the scenario's controller does."""

    def __init__(self, inner: Controller, seen: dict[str, str]) -> None:
        self.inner, self.seen = inner, seen

    def decide(self, observation: Observation, rng: np.random.Generator):
        for name in ("positions", "mean", "variance", "labels", "explore", "measurements"):
            a = getattr(observation, name)
            try:
                a.flags.writeable = True
                a[...] = 0
                self.seen[name] = "written"
            except ValueError:
                self.seen[name] = "refused"
        return self.inner.decide(observation, rng)


def test_handed_out_arrays_cannot_be_made_writable_again() -> None:
    config = _config()
    plain = Mission(config, seed=0)
    plain.step()
    plain.step()
    mission = Mission(config, seed=0)
    mission.step()
    s = mission.state
    arrays = (s.positions, s.velocities, s.goals, s.mean, s.labels, s.explore, s.routes[0])
    for array in arrays:
        chain = [array]
        while isinstance(chain[-1], np.ndarray):
            chain.append(chain[-1].base)
        for a in chain[:-1]:  # neither the array nor any array it views can be made writable
            with pytest.raises(ValueError):
                a.flags.writeable = True
        assert isinstance(chain[-1], bytes)  # an immutable copy: nothing leads to the mission
    mission.step()  # the refused writes moved nothing
    assert np.array_equal(mission.state.positions, plain.state.positions)
    assert np.array_equal(mission.state.mean, plain.state.mean)
    # a controller's observation: the same
    seen: dict[str, str] = {}
    inner = registry.get("controller", config.controller.name).factory
    registry.register("controller", "writer", lambda c, w, p: _Writer(inner(c, w, p), seen))
    try:
        hostile = Mission(config.replace_key("controller.name", "writer"), seed=0)
        hostile.step()
        hostile.step()
    finally:
        registry.unregister("controller", "writer")
    assert set(seen.values()) == {"refused"} and len(seen) == 6
    assert np.array_equal(hostile.state.positions, plain.state.positions)


def test_result_so_far_and_run_agree() -> None:
    config = _config()
    a = Mission(config, seed=5)
    a.step()
    a.step()
    partial = a.result()
    assert partial.iterations == 2 and partial.positions.shape[0] == partial.steps + 1
    a.run()
    b = swarmcov.run(config, seed=5)
    assert np.array_equal(a.result().positions, b.positions)


def test_bad_arguments() -> None:
    with pytest.raises(TypeError, match="swarmcov.Config"):
        Mission({"robots": {}})  # type: ignore[arg-type]
    with pytest.raises(swarmcov.ConfigError, match="seed"):
        Mission(_config(), seed=-1)


def test_time_budget_ends_the_mission_mid_iteration() -> None:
    config = _config("iterations=50", "mission.time_limit_s=2.0", "navigation.timeout=1.5")
    mission = Mission(config, seed=1)
    rows = list(mission)
    dt = config.navigation.dt
    assert rows[-1]["mission_time_s"] == pytest.approx(2.0, abs=dt / 2)
    assert all(r["mission_time_s"] < 2.0 for r in rows[:-1])
    assert len(rows) < 50 and mission.done


class _StopAfterTwo:
    keeps_decisions = False

    def iteration_over(self, arrived: np.ndarray, step: int) -> bool:
        return bool(arrived.all())

    def mission_over(self, state) -> bool:
        return state.iteration >= 2


def test_a_registered_strategy_can_end_the_mission() -> None:
    registry.register("strategy", "stop_after_two", lambda config: _StopAfterTwo())
    try:
        config = _config("mission.strategy=stop_after_two")
        assert isinstance(_StopAfterTwo(), Strategy)
        assert swarmcov.run(config, seed=0).iterations == 2
    finally:
        registry.unregister("strategy", "stop_after_two")


def test_registry_errors_name_every_choice() -> None:
    with pytest.raises(swarmcov.ConfigError, match="'exact', 'cells', 'auto'"):
        registry.get("estimator", "bogus", key="estimation.method")
    with pytest.raises(ValueError, match="already registered"):
        registry.register("navigator", "hrvo", lambda config, world: None)
    with pytest.raises(ValueError, match="unknown kind"):
        registry.available("teleporter")


# ---------------------------------------------------------------- conformance of every stage
#: Further keys that a stage needs to be built (its required parameters), by stage.
EXAMPLE_KEYS: dict[tuple[str, str], dict[str, object]] = {
    ("sensing.kind", "footprint"): {"sensing.size": 0.1},
}


def _example_keys(key: str, name: str) -> dict[str, object]:
    return {key: name, **EXAMPLE_KEYS.get((key, name), {})}


@pytest.fixture(scope="module")
def mission() -> Mission:
    m = Mission(_config(), seed=4)
    m.step()
    return m


def _observation(m: Mission) -> Observation:
    s = m.state
    return Observation(
        world=m.world, radius=0.02, clearance=0.01, iteration=2, positions=s.positions,
        mean=s.mean, variance=s.variance, density=np.clip(s.mean, 0, None), labels=s.labels,
        centroids=s.centroids, raw_centroids=s.raw_centroids, reachable=m.space.reachable,
        components=m.space.components,
        robot_components=m.planner.components_of(s.positions), arrived=s.arrived,
        explore=s.explore, keep_decisions=False, truth=m.truth,
    )  # fmt: skip


@pytest.mark.parametrize("name", registry.available("controller"))
def test_every_controller_conforms(mission: Mission, name: str) -> None:
    config = mission.config.replace_keys(_example_keys("controller.name", name))
    ctl = registry.get("controller", name).factory(config, mission.world, mission.planner)
    assert isinstance(ctl, Controller)
    d = ctl.decide(_observation(mission), np.random.default_rng(0))
    assert d.goals.shape == (8, 2) and np.all(np.isfinite(d.goals))
    assert d.explore.shape == (8,) and d.explore.dtype == bool
    assert np.all(mission.world.clearance(d.goals, 0.02) >= 0)


@pytest.mark.parametrize("name", registry.available("estimator"))
def test_every_estimator_conforms(mission: Mission, name: str) -> None:
    est = registry.get("estimator", name).factory(mission.config, mission.world)
    est.attach_grid(mission.world.centres)
    mean, var = est.grid_mean_variance()
    assert mean.shape == var.shape == (mission.world.centres.shape[0],)
    pts = np.array([[0.5, 0.5], [0.3, 0.6]])
    est.add(pts, np.array([1.0, 2.0]))
    assert est.n_points == 2
    m, v = est.predict(pts)
    assert m.shape == v.shape == (2,) and np.all((v >= 0) & (v <= 1))
    _, after = est.grid_mean_variance()
    assert np.all(after <= var + 1e-12)  # data never increase the posterior variance


@pytest.mark.parametrize("name", registry.available("sensor"))
def test_every_sensor_conforms(mission: Mission, name: str) -> None:
    make = registry.get("sensor", name).factory
    config = mission.config.replace_keys(_example_keys("sensing.kind", name))
    sensor = make(config, mission.world, mission.field)
    positions = np.array(mission.state.positions)
    a = sensor.measure(positions, np.random.default_rng(1))
    b = sensor.measure(positions, np.random.default_rng(1))
    q = len(a.values)
    assert q >= 1 and a.points.shape == (q, 2) and a.robots.shape == (q,)
    assert set(a.robots.tolist()) <= set(range(len(positions)))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name", registry.available("partition"))
def test_every_partition_conforms(mission: Mission, name: str) -> None:
    part = registry.get("partition", name).factory(mission.config, mission.world, mission.planner)
    s = mission.state
    cells = part.split(s.positions, np.clip(s.mean, 0, None), mission.space.reachable,
                       mission.planner.components_of(s.positions))  # fmt: skip
    assert np.array_equal(cells.labels >= 0, mission.world.free)
    assert set(np.unique(cells.labels[cells.labels >= 0])) <= set(range(8))
    assert cells.centroids.shape == cells.raw_centroids.shape == (8, 2)


@pytest.mark.parametrize("name", registry.available("navigator"))
def test_every_navigator_conforms(mission: Mission, name: str) -> None:
    nav = registry.get("navigator", name).factory(mission.config, mission.world)
    s = mission.state
    v = nav.step(np.array(s.positions), np.zeros((8, 2)), np.ones((8, 2)))
    assert v.shape == (8, 2)
    assert np.all(np.linalg.norm(v, axis=1) <= mission.config.navigation.v_max * (1 + 1e-9))


@pytest.mark.parametrize("name", registry.available("strategy"))
def test_every_strategy_conforms(mission: Mission, name: str) -> None:
    config = mission.config.replace_keys(_example_keys("mission.strategy", name))
    strategy = registry.get("strategy", name).factory(config)
    assert isinstance(strategy, Strategy)
    for arrived in (np.ones(8, dtype=bool), np.zeros(8, dtype=bool)):
        assert strategy.iteration_over(arrived, 1) in (True, False)
    assert strategy.mission_over(mission.state) in (True, False)


@pytest.mark.parametrize("name", registry.available("field"))
def test_every_field_conforms(mission: Mission, name: str) -> None:
    field = registry.get("field", name).factory(mission.config, mission.world)
    values = field(mission.world.centres)
    assert values.shape == (mission.world.centres.shape[0],) and np.all(np.isfinite(values))


@pytest.mark.parametrize("name", registry.available("planner"))
def test_every_planner_conforms(mission: Mission, name: str) -> None:
    planner = registry.get("planner", name).factory(mission.config, mission.world)
    s = mission.state
    goals = planner.resolve_goals(s.positions, s.goals)
    routes = planner.plan_many(s.positions, goals)
    assert len(routes) == 8
    for route, goal in zip(routes, goals, strict=True):
        assert np.allclose(route[-1], goal)


def test_normalized_cost_is_the_true_cost_over_its_start_value() -> None:
    from swarmcov.partition import coverage_cost

    mission = Mission(_config(), seed=3)
    start = coverage_cost(mission.world, np.array(mission.state.positions), mission.truth)
    rows = list(mission)
    for row in rows:
        assert row["cost_normalized"] == pytest.approx(row["cost_true"] / start, rel=1e-12)
    assert rows[-1]["cost_normalized"] < 1.0  # the swarm spreads out from its packed start


class _Frozen:
    def step(self, positions, velocities, preferred):
        return np.zeros_like(positions)


def test_a_robot_that_cannot_move_is_counted_stalled() -> None:
    registry.register("navigator", "frozen", lambda config, world: _Frozen())
    try:
        config = _config("robots=1", 'navigation.navigator="frozen"', "navigation.timeout=2.0")
        result = swarmcov.run(config, seed=0)
    finally:
        registry.unregister("navigator", "frozen")
    from swarmcov.mission.recorder import STALL_WINDOW

    steps = np.bincount(result.iteration[1:], minlength=result.iterations + 1)[1:]
    goals = result.goals
    away = np.linalg.norm(goals[:, 0] - result.positions[0, 0], axis=1) >= config.navigation.delta
    # counted from the step that completes the first window of STALL_WINDOW steps
    expected = np.where(away, np.maximum(steps - STALL_WINDOW + 1, 0), 0)
    np.testing.assert_array_equal(result.metrics["stalled_steps"], expected)
    assert result.summary()["stalled_steps"] == int(expected.sum()) > 0


@pytest.mark.parametrize("n", [1, 2, 5, 16, 40, 70])
def test_nearest_distances_of_steps_equal_the_kd_tree_of_each_step(monkeypatch, n) -> None:
    """The batched robot distances are cKDTree's, to the bit, with blocks of a few steps and
    repeated points (70 robots: step by step, by the tree itself)."""
    from scipy.spatial import cKDTree

    from swarmcov.mission import recorder

    monkeypatch.setattr(recorder, "_PAIRS_PER_BLOCK", 3 * n * n)  # blocks of 3 steps
    rng = np.random.default_rng(n)
    steps = rng.uniform(-5.0, 5.0, (11, n, 2)) * 10.0 ** rng.uniform(-3, 3, (11, 1, 1))
    if n > 2:
        steps[4, 1] = steps[4, 0]  # two robots at one point
    got = recorder.nearest_distances_of_steps(steps)
    for q, row in zip(steps, got, strict=True):
        want = cKDTree(q).query(q, k=2)[0][:, 1] if n > 1 else np.full(1, np.inf)
        np.testing.assert_array_equal(row, want)


def test_recorder_counts_the_same_whether_flushed_each_step_or_once(monkeypatch) -> None:
    """Clearances, collisions and stalls of a random walk (some steps overlapping, some
    robots still) are the same counted step by step or all at once, and equal a direct count
    step by step."""
    from swarmcov.mission import recorder

    monkeypatch.setattr(recorder, "_PAIRS_PER_BLOCK", 4 * 36)  # blocks of 4 steps
    rng = np.random.default_rng(7)
    walk = np.cumsum(rng.normal(0.0, 0.05, (60, 6, 2)), axis=0)
    walk[:, 2] = walk[0, 2]  # a robot that never moves
    goals = rng.uniform(-1.0, 1.0, (6, 2))

    def clearance(steps):  # the least of each step: inside the unit disc
        return 1.0 - np.linalg.norm(steps, axis=2).max(axis=1)

    def counted(flush_each_step):
        rec = recorder.Recorder(
            walk[0], 0.02, clearance, initial_cost=1.0, stall_distance=0.01, arrival=0.05
        )
        for k, p in enumerate(walk[1:]):
            if k % 25 == 0:
                rec.start_iteration(p)
            rec.stepped(k // 25 + 1, p, goals)
            if flush_each_step:
                rec.flush()
        rec.flush()
        return rec.min_robot, rec.min_obstacle, rec.collision_steps, rec.stalled_steps

    def reference():  # step by step: a k-d tree per step, the window as a list
        from scipy.spatial import cKDTree

        start = walk[0]  # the recorder starts from the clearances of the start
        min_robot = cKDTree(start).query(start, k=2)[0][:, 1].min() - 0.04
        min_obstacle = 1.0 - np.linalg.norm(start, axis=1).max()
        collisions = stalls = 0
        window = [start]
        for k, p in enumerate(walk[1:]):
            if k % 25 == 0:
                window = [p]
            window.append(p)
            nearest = cKDTree(p).query(p, k=2)[0][:, 1]
            if len(window) > recorder.STALL_WINDOW:
                old = window.pop(0)
                stalls += int(
                    np.sum(
                        (np.linalg.norm(p - old, axis=1) < 0.01)
                        & (np.linalg.norm(p - goals, axis=1) >= 0.05)
                        & (nearest > recorder.ISOLATION_RADII * 0.02)
                    )
                )
            robot = nearest.min() - 0.04
            obstacle = 1.0 - np.linalg.norm(p, axis=1).max()
            min_robot, min_obstacle = min(min_robot, robot), min(min_obstacle, obstacle)
            collisions += robot < 0 or obstacle < 0
        return min_robot, min_obstacle, collisions, stalls

    one_by_one = counted(True)
    assert one_by_one == counted(False) == reference()
    assert one_by_one[2] > 0 and one_by_one[3] > 0  # the walk collides and stalls somewhere


def test_cost_every_k_steps_is_the_true_coverage_cost_of_those_positions(tmp_path) -> None:
    from swarmcov.partition import coverage_cost

    result = swarmcov.run(_config("metrics.cost_every_steps=7"), seed=2)
    curve = result.cost_curve
    assert curve.shape[1] == 4 and len(curve) == result.steps // 7
    np.testing.assert_array_equal(curve[:, 0], np.arange(7, result.steps + 1, 7))
    start = coverage_cost(result.world, result.positions[0], result.true_field)
    for step, t, cost, normalized in curve:
        k = int(step)
        assert t == pytest.approx(k * result.config.navigation.dt)
        assert cost == coverage_cost(result.world, result.positions[k], result.true_field)
        assert normalized == pytest.approx(cost / start, rel=1e-12)
    out = result.save(tmp_path / "run", snapshot=False)
    assert (out / "cost.csv").is_file()
    assert np.array_equal(swarmcov.load_run(out).cost_curve, curve)
    assert not (swarmcov.run(_config(), seed=2).cost_curve.size)
