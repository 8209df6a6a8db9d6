"""The baseline controllers and the replan strategy: each one's defining property, checked
against brute-force references computed cell by cell."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import swarmcov
from swarmcov import registry
from swarmcov.config import parse_toml
from swarmcov.controllers import (
    UCB,
    CentralizedCVT,
    Clairvoyant,
    ExploreThenExploit,
    Lloyd,
    Observation,
    Prabowo2019,
    Todescato2017,
)
from swarmcov.errors import ConfigError
from swarmcov.field import SensoryField
from swarmcov.mission import Mission
from swarmcov.mission.replan import DEFAULT_STEPS, ReplanEvery
from swarmcov.partition import mass_centroid, relocate_centroids, voronoi
from swarmcov.planning import GridPlanner
from swarmcov.world import World

BASELINES = (
    "clairvoyant",
    "lloyd",
    "todescato2017",
    "ucb",
    "explore_then_exploit",
    "centralized_cvt",
)


def _truth(world: World) -> np.ndarray:
    bumps = np.array([[0.3, 0.7, 20.0], [0.75, 0.25, 12.0], [0.6, 0.65, 6.0]])
    return SensoryField(bumps, 0.04)(world.centres).reshape(world.shape)


def _observation(
    world: World,
    positions: np.ndarray,
    *,
    mean: np.ndarray | None = None,
    variance: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    radius: float = 0.02,
    clearance: float = 0.01,
    iteration: int = 1,
    cls: type = Observation,
    **extra,
) -> Observation:
    """An observation as the mission builds it, the partition's generators at the positions."""
    planner = GridPlanner(world, radius, clearance)
    truth = _truth(world) if truth is None else truth
    mean = truth if mean is None else mean
    variance = np.ones(world.shape) if variance is None else variance
    density = np.clip(mean, 0.0, None)
    n = len(positions)
    labels = voronoi(world, positions)
    robot_comp = planner.components_of(positions)
    _, raw = mass_centroid(world, labels, density, n, positions)
    cen, _ = relocate_centroids(
        world,
        labels,
        density,
        raw,
        planner.reachable,
        robot_comp,
        planner.labels,
        distance="euclidean",
    )
    return cls(
        world=world,
        radius=radius,
        clearance=clearance,
        iteration=iteration,
        positions=np.asarray(positions, dtype=float),
        mean=mean,
        variance=variance,
        density=density,
        labels=labels,
        centroids=cen,
        raw_centroids=raw,
        reachable=planner.reachable,
        components=planner.labels,
        robot_components=robot_comp,
        arrived=np.ones(n, dtype=bool),
        explore=np.zeros(n, dtype=bool),
        keep_decisions=False,
        truth=truth,
        **extra,
    )


def brute_centroids(world: World, positions: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Weighted centroid of each robot's Voronoi cell (free cells), one cell at a time."""
    n = len(positions)
    mass, moment = np.zeros(n), np.zeros((n, 2))
    w = np.clip(weight, 0.0, None).ravel()
    for k, c in enumerate(world.centres):
        if not world.free.ravel()[k]:
            continue
        i = int(np.argmin([np.hypot(*(c - p)) for p in positions]))
        mass[i] += w[k]
        moment[i] += w[k] * c
    out = np.asarray(positions, dtype=float).copy()
    out[mass > 0] = moment[mass > 0] / mass[mass > 0, None]
    return out


def _open_world() -> World:
    return World(spacing=0.02)


def _random_positions(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.1, 0.9, size=(n, 2))


# ---------------------------------------------------------------------------- clairvoyant
@pytest.mark.parametrize("obstacles, seed", [(False, 0), (False, 1), (True, 0), (True, 1)])
def test_clairvoyant_fixed_point_is_a_centroidal_voronoi_tessellation(obstacles, seed) -> None:
    # With obstacles, Lloyd with relocated centroids may also end in a cycle (e.g. from seeds 3
    # and 4 here); seed 1 converges to a CVT with one centroid relocated.
    world = (
        Mission(swarmcov.load_scenario("scenario1"), seed=0).world if obstacles else (_open_world())
    )
    planner = GridPlanner(world, 0.02, 0.01)
    truth = _truth(world)
    p = _random_positions(seed, 6)
    p = planner.resolve_goals(p, p)  # standable start positions
    for _ in range(500):  # Lloyd on the truth to convergence, with swarmcov.partition
        labels = voronoi(world, p)
        _, raw = mass_centroid(world, labels, truth, len(p), p)
        new, _ = relocate_centroids(
            world,
            labels,
            truth,
            raw,
            planner.reachable,
            planner.components_of(p),
            planner.labels,
            distance="geodesic",
            geodesic=planner.geodesic_to_cells,
        )
        if np.array_equal(new, p):
            break
        p = new
    else:
        pytest.fail("Lloyd on the truth did not reach a fixed point in 500 steps")
    controller = Clairvoyant(geodesic=planner.geodesic_to_cells)
    decision = controller.decide(_observation(world, p, truth=truth), np.random.default_rng(0))
    np.testing.assert_allclose(decision.goals, p, atol=1e-12)
    assert not decision.explore.any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_clairvoyant_goals_are_truth_weighted_centroids(seed: int) -> None:
    world = _open_world()
    p = _random_positions(seed, 7)
    # the estimate is wrong on purpose: the clairvoyant must ignore it
    o = _observation(world, p, mean=np.ones(world.shape), radius=0.005, clearance=0.0)
    goals = Clairvoyant(distance="euclidean").decide(o, np.random.default_rng(0)).goals
    np.testing.assert_allclose(goals, brute_centroids(world, p, o.truth), atol=1e-12)


# ---------------------------------------------------------------------------------- lloyd
@pytest.mark.parametrize("seed", [0, 1])
def test_lloyd_goals_are_mean_weighted_centroids_and_nobody_explores(seed: int) -> None:
    world = _open_world()
    p = _random_positions(seed, 6)
    rng = np.random.default_rng(seed + 10)
    mean = _truth(world) + rng.normal(0.0, 2.0, world.shape)  # negative in places: clipped
    o = _observation(world, p, mean=mean, radius=0.005, clearance=0.0)
    d = Lloyd(distance="euclidean").decide(o, np.random.default_rng(0))
    np.testing.assert_allclose(d.goals, brute_centroids(world, p, mean), atol=1e-12)
    assert d.explore.dtype == bool and d.explore.shape == (6,) and not d.explore.any()


def test_lloyd_goals_are_reachable_around_obstacles() -> None:
    config = swarmcov.load_scenario("scenario1")
    world = Mission(config, seed=0).world
    planner = GridPlanner(world, config.robots.radius, config.robots.clearance)
    p = planner.resolve_goals(_random_positions(4, 8), _random_positions(4, 8))
    o = _observation(world, p)
    goals = Lloyd(geodesic=planner.geodesic_to_cells).decide(o, np.random.default_rng(0)).goals
    assert planner.reachable.ravel()[world.flat_index(goals)].all()


# -------------------------------------------------------------------------- todescato2017
def test_todescato_nobody_explores_without_variance_and_everyone_with_full_variance() -> None:
    config = swarmcov.load_scenario("scenario1")
    world = Mission(config, seed=0).world
    planner = GridPlanner(world, 0.02, 0.01)
    p = planner.resolve_goals(_random_positions(5, 8), _random_positions(5, 8))
    controller = Todescato2017()
    for seed in range(5):
        none = _observation(world, p, variance=np.zeros(world.shape))
        assert not controller.decide(none, np.random.default_rng(seed)).explore.any()
        full = _observation(world, p, variance=np.ones(world.shape))
        assert controller.decide(full, np.random.default_rng(seed)).explore.all()


def test_todescato_is_prabowo2019_with_the_squared_probability() -> None:
    world = _open_world()
    p = _random_positions(7, 8)
    variance = np.random.default_rng(1).uniform(0.0, 1.0, world.shape)
    o = _observation(world, p, variance=variance)
    for seed in range(10):
        a = Todescato2017().decide(o, np.random.default_rng(seed))
        b = Prabowo2019("squared").decide(o, np.random.default_rng(seed))
        np.testing.assert_array_equal(a.explore, b.explore)
        np.testing.assert_array_equal(a.goals, b.goals)


def test_todescato_partitions_around_the_current_positions_not_the_observations_cells() -> None:
    # the mission's cells from the second iteration on are those of the previous centroids;
    # Todescato et al.'s code (VoronoiMode = 'Positions') partitions around the positions
    world = _open_world()
    p = _random_positions(7, 8)
    variance = np.random.default_rng(1).uniform(0.0, 1.0, world.shape)
    around = _observation(world, p, variance=variance)
    elsewhere = _observation(world, _random_positions(8, 8), variance=variance)
    o = dataclasses.replace(
        around,
        iteration=2,
        labels=elsewhere.labels,
        centroids=elsewhere.centroids,
        raw_centroids=elsewhere.raw_centroids,
    )
    differs = False
    for seed in range(10):
        a = Todescato2017().decide(o, np.random.default_rng(seed))
        b = Prabowo2019("squared").decide(around, np.random.default_rng(seed))
        np.testing.assert_array_equal(a.explore, b.explore)
        np.testing.assert_array_equal(a.goals, b.goals)
        c = Prabowo2019("squared").decide(o, np.random.default_rng(seed))
        differs |= not np.array_equal(a.goals, c.goals)
    assert differs  # the observation's cells would have given other goals
    # told that the observation's cells are the positions', it reads them as they are
    told = Todescato2017(observation_cells=True).decide(o, np.random.default_rng(0))
    np.testing.assert_array_equal(
        told.goals, Prabowo2019("squared").decide(o, np.random.default_rng(0)).goals
    )


def test_todescato_in_a_mission_partitioning_positions_is_prabowo2019_squared() -> None:
    base = [
        "strategy=replan",
        "iterations=4",
        "robots=5",
        "partition.generators=positions",
    ]
    results = [
        Mission(
            swarmcov.apply_overrides(swarmcov.load_scenario("scenario2"), base + keys), seed=2
        ).run()
        for keys in (
            ["controller.name=todescato2017"],
            ["controller.name=prabowo2019", "controller.probability=squared"],
        )
    ]
    np.testing.assert_array_equal(results[0].goals, results[1].goals)
    np.testing.assert_array_equal(results[0].positions, results[1].positions)


# ------------------------------------------------------------------------------------ ucb
def test_ucb_with_beta_zero_is_lloyd() -> None:
    world = _open_world()
    p = _random_positions(2, 6)
    variance = np.random.default_rng(3).uniform(0.0, 1.0, world.shape)
    mean = _truth(world) - 1.0  # negative away from the bumps
    o = _observation(world, p, mean=mean, variance=variance, radius=0.005, clearance=0.0)
    a = UCB(beta=0.0, distance="euclidean").decide(o, np.random.default_rng(0))
    b = Lloyd(distance="euclidean").decide(o, np.random.default_rng(0))
    np.testing.assert_array_equal(a.goals, b.goals)
    np.testing.assert_array_equal(a.explore, b.explore)


def test_larger_beta_pulls_every_goal_toward_the_uncertain_part_of_its_cell() -> None:
    world = _open_world()
    p = _random_positions(6, 5)
    mean = _truth(world) + 1.0  # positive: mean + beta * std is never clipped
    x = world.centres[:, 0].reshape(world.shape)
    variance = np.clip(x, 0.0, 1.0) ** 4  # uncertain on the right
    o = _observation(world, p, mean=mean, variance=variance, radius=0.005, clearance=0.0)
    std_centroids = brute_centroids(world, p, np.sqrt(variance))
    last = None
    for beta in (0.0, 0.5, 1.0, 2.0, 4.0, 16.0):
        goals = UCB(beta=beta, distance="euclidean").decide(o, np.random.default_rng(0)).goals
        np.testing.assert_allclose(
            goals, brute_centroids(world, p, mean + beta * np.sqrt(variance)), atol=1e-12
        )
        dist = np.linalg.norm(goals - std_centroids, axis=1)
        if last is not None:
            assert np.all(dist <= last + 1e-12)
            assert np.any(dist < last - 1e-6)
        last = dist


def test_ucb_beta_from_toml_and_set_and_rejected_when_negative() -> None:
    config = parse_toml('[controller]\nname = "ucb"\nbeta = 2.0\n')
    assert config.controller.name == "ucb" and config.controller.params["beta"] == 2.0
    base = swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), ["controller.name=ucb"])
    assert base.controller.params["beta"] == 1.0
    set2 = swarmcov.apply_overrides(base, ["controller.beta=2"])
    assert set2.controller.params["beta"] == 2.0
    with pytest.raises(ConfigError, match="beta"):
        swarmcov.apply_overrides(base, ["controller.beta=-1"])


# ------------------------------------------------------------------- explore_then_exploit
def test_explore_then_exploit_explores_to_the_largest_variance_of_each_cell() -> None:
    world = _open_world()
    p = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])
    rng = np.random.default_rng(0)
    variance = rng.uniform(0.2, 1.0, world.shape)
    o = _observation(world, p, variance=variance)
    d = ExploreThenExploit(threshold=0.1).decide(o, np.random.default_rng(0))
    assert d.explore.all()
    labels = voronoi(world, p)
    expected = []
    for i in range(len(p)):  # brute force: the reachable cell of largest variance in the cell
        cells = [k for k in range(labels.size) if labels.ravel()[k] == i and o.reachable.ravel()[k]]
        expected.append(world.centres[max(cells, key=lambda k: variance.ravel()[k])])
    expected = np.array(expected)
    gaps = np.linalg.norm(expected[:, None] - expected[None], axis=2)[np.triu_indices(4, 1)]
    assert gaps.min() > 2 * o.radius + o.clearance  # so suppression and separation keep them
    np.testing.assert_array_equal(d.goals, expected)


def test_explore_then_exploit_exploits_with_lloyd_below_the_threshold() -> None:
    world = _open_world()
    p = _random_positions(8, 6)
    variance = np.full(world.shape, 0.05)
    o = _observation(world, p, variance=variance)
    controller = ExploreThenExploit(threshold=0.1, distance="euclidean")
    d = controller.decide(o, np.random.default_rng(0))
    assert not d.explore.any()
    np.testing.assert_array_equal(
        d.goals, Lloyd(distance="euclidean").decide(o, np.random.default_rng(0)).goals
    )
    at = _observation(world, p, variance=np.full(world.shape, 0.1))
    assert controller.exploring(at)  # the threshold itself still explores
    assert controller.decide(at, np.random.default_rng(0)).explore.all()


# ------------------------------------------------------------------------ centralized_cvt
def test_centralized_cvt_weights_measured_cells_by_their_mean_and_unknown_by_a_constant() -> None:
    world = _open_world()
    p = _random_positions(9, 5)
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.0, 1.0, size=(60, 2))
    pts = np.vstack([pts, pts[:10]])  # cells measured twice
    values = rng.normal(5.0, 4.0, len(pts))  # some negative: clipped
    meas = np.column_stack([np.ones(len(pts)), np.zeros(len(pts)), pts, values])
    o = _observation(world, p, measurements=meas, radius=0.005, clearance=0.0)
    controller = CentralizedCVT(unknown_importance=0.7, distance="euclidean")
    weight = np.full(world.shape, 0.7).ravel()
    for k in set(world.flat_index(pts).tolist()):
        here = world.flat_index(pts) == k
        weight[k] = max(values[here].mean(), 0.0)
    weight = weight.reshape(world.shape)
    np.testing.assert_allclose(controller.weight(o), weight, atol=1e-12)
    d = controller.decide(o, np.random.default_rng(0))
    np.testing.assert_allclose(d.goals, brute_centroids(world, p, weight), atol=1e-12)
    assert not d.explore.any()


def test_centralized_cvt_default_unknown_importance_leaves_robots_on_their_cells() -> None:
    world = _open_world()
    p = _random_positions(4, 5)
    o = _observation(
        world,
        p,
        measurements=np.column_stack([np.ones(5), np.arange(5), p, np.full(5, 3.0)]),
    )
    d = CentralizedCVT(distance="euclidean").decide(o, np.random.default_rng(0))
    # only each robot's own cell is known: its goal is that cell's centre
    np.testing.assert_allclose(d.goals, world.centres[world.flat_index(p)], atol=1e-12)


def test_centralized_cvt_sees_every_measurement_of_the_mission_so_far() -> None:
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"),
        [
            "controller.name=centralized_cvt",
            "sensing.kind=footprint",
            "sensing.size=0.06",
            "iterations=3",
            "navigation.timeout=0.5",
        ],
    )
    mission = Mission(config, seed=0)
    seen = []
    decide = mission.controller.decide

    def spy(observation, rng):
        seen.append(np.array(observation.measurements))
        return decide(observation, rng)

    mission.controller.decide = spy
    result = mission.run()
    it = result.measurements[:, 0]
    for k, measurements in enumerate(seen, start=1):
        # the decision of iteration k sees every earlier measurement and the start-of-iteration
        # measurement of k, not those its navigation takes later
        assert np.array_equal(measurements, result.measurements[: len(measurements)])
        assert np.count_nonzero(it < k) < len(measurements) <= np.count_nonzero(it <= k)
        assert np.all(measurements[:, 0] <= k)


# ------------------------------------------------------------------------------- strategy
def test_replan_every_ends_a_phase_after_exactly_k_steps() -> None:
    strategy = ReplanEvery(3)
    for arrived in (np.zeros(4, dtype=bool), np.ones(4, dtype=bool)):
        over = [strategy.iteration_over(arrived, step) for step in range(1, 6)]
        assert over == [False, False, True, True, True]
    assert strategy.mission_over(None) is False  # type: ignore[arg-type]
    assert not strategy.keeps_decisions
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError):
            ReplanEvery(bad)  # type: ignore[arg-type]


def test_replan_strategy_in_a_mission_gives_phases_of_k_steps() -> None:
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"),
        ["strategy=replan", "iterations=5", "controller.name=lloyd"],
    )
    mission = Mission(config, seed=0)
    assert isinstance(mission.strategy, ReplanEvery) and mission.strategy.k == DEFAULT_STEPS
    result = mission.run()
    steps = np.bincount(result.iteration[1:], minlength=6)[1:]
    np.testing.assert_array_equal(steps, np.full(5, DEFAULT_STEPS))


# ------------------------------------------------------------------------ every baseline
@pytest.mark.parametrize("name", BASELINES)
def test_every_baseline_is_registered_with_params_and_runs_a_mission(name: str) -> None:
    entry = registry.get("controller", name)
    assert entry.params is not None
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario2"),
        [f"controller.name={name}", "strategy=replan", "iterations=6", "robots=5"],
    )
    mission = Mission(config, seed=1)
    result = mission.run()
    assert result.iterations == 6 and result.collisions == 0
    assert result.goals.shape == (6, 5, 2) and np.isfinite(result.goals).all()
    if name not in ("todescato2017", "explore_then_exploit"):
        assert not result.explore.any()


# ------------------------------------------------------------- clairvoyant with restarts
def _two_features() -> tuple[World, np.ndarray, np.ndarray]:
    """Two equal features far apart, four robots in a column on the left one: online Lloyd
    splits the square into horizontal strips and stops with every robot between the two."""
    world = _open_world()
    bumps = np.array([[0.2, 0.5, 10.0], [0.8, 0.5, 10.0]])
    truth = SensoryField(bumps, 0.05)(world.centres).reshape(world.shape)
    packed = np.array([[0.2, 0.35], [0.2, 0.45], [0.2, 0.55], [0.2, 0.65]])
    return world, truth, packed


def _reference_cost(world: World, p: np.ndarray, truth: np.ndarray) -> float:
    """Coverage cost with numpy alone: every free cell to its nearest point."""
    c = world.centres[world.free.ravel()]
    d2 = np.min(np.sum((c[:, None, :] - p[None]) ** 2, axis=2), axis=1)
    return float(d2 @ truth.ravel()[world.free.ravel()] * world.spacing**2)


def _reference_lloyd(world: World, p: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Plain Lloyd with numpy alone (no obstacles), to a fixed point."""
    c = world.centres[world.free.ravel()]
    w = truth.ravel()[world.free.ravel()]
    p = np.asarray(p, dtype=float)
    for _ in range(500):
        owner = np.argmin(np.sum((c[:, None, :] - p[None]) ** 2, axis=2), axis=1)
        mass = np.bincount(owner, weights=w, minlength=len(p))
        moment = np.stack([np.bincount(owner, w * c[:, k], len(p)) for k in (0, 1)], axis=1)
        new = np.where(mass[:, None] > 0, moment / np.maximum(mass, 1e-300)[:, None], p)
        if np.allclose(new, p, rtol=0.0, atol=1e-12):
            return new
        p = new
    raise AssertionError("reference Lloyd did not converge")


def test_clairvoyant_restarts_escape_the_trap_and_match_the_best_of_many_starts() -> None:
    world, truth, packed = _two_features()
    o = _observation(world, packed, truth=truth, radius=0.005, clearance=0.0)
    plain = Clairvoyant(distance="euclidean")
    p = packed
    for _ in range(200):  # online Lloyd (restarts = 0) to its fixed point
        g = plain.decide(dataclasses.replace(o, positions=p), np.random.default_rng(0)).goals
        if np.array_equal(g, p):
            break
        p = g
    trapped = _reference_cost(world, p, truth)
    starts = [packed, np.array([[0.2, 0.4], [0.2, 0.6], [0.8, 0.4], [0.8, 0.6]])]
    starts += list(np.random.default_rng(7).uniform(0.05, 0.95, size=(4, 4, 2)))
    best = min(_reference_cost(world, _reference_lloyd(world, s, truth), truth) for s in starts)
    controller = Clairvoyant(restarts=5, distance="euclidean")
    goals = controller.decide(o, np.random.default_rng(0)).goals
    cost = _reference_cost(world, goals, truth)
    assert cost < trapped - 0.1 * trapped
    assert cost <= best * (1 + 1e-9)
    assert np.all(o.reachable.ravel()[world.flat_index(goals)])
    # the same seed gives the same goals; later decisions keep them
    again = Clairvoyant(restarts=5, distance="euclidean").decide(o, np.random.default_rng(0))
    np.testing.assert_array_equal(again.goals, goals)
    later = dataclasses.replace(o, positions=goals, iteration=2)
    np.testing.assert_array_equal(controller.decide(later, np.random.default_rng(1)).goals, goals)
    assert not again.explore.any()


def test_clairvoyant_restarts_assign_robots_by_least_total_distance() -> None:
    world, truth, packed = _two_features()
    o = _observation(world, packed, truth=truth, radius=0.005, clearance=0.0)
    goals = Clairvoyant(restarts=3, distance="euclidean").decide(o, np.random.default_rng(2)).goals
    total = np.linalg.norm(goals - packed, axis=1).sum()
    for perm in itertools.permutations(range(len(goals))):
        assert total <= np.linalg.norm(goals[list(perm)] - packed, axis=1).sum() + 1e-12


def test_clairvoyant_without_restarts_draws_nothing_and_rejects_bad_params() -> None:
    world, truth, packed = _two_features()
    o = _observation(world, packed, truth=truth, radius=0.005, clearance=0.0)
    rng = np.random.default_rng(3)
    Clairvoyant(distance="euclidean").decide(o, rng)
    assert rng.random() == np.random.default_rng(3).random()
    for kw in ({"restarts": -1}, {"restarts": 1.5}, {"lloyd_iterations": 0}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            Clairvoyant(**kw)
    base = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"), ["controller.name=clairvoyant"]
    )
    assert base.controller.params["restarts"] == 0
    with pytest.raises(ConfigError, match="restarts"):
        swarmcov.apply_overrides(base, ["controller.restarts=-1"])
    with pytest.raises(ConfigError, match="lloyd_iterations"):
        swarmcov.apply_overrides(base, ["controller.lloyd_iterations=0"])


def test_clairvoyant_restarts_run_a_mission_with_obstacles_on_reachable_goals() -> None:
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario2"),
        ["controller.name=clairvoyant", "controller.restarts=2", "strategy=replan"]
        + ["iterations=4", "robots=5"],
    )
    mission = Mission(config, seed=1)
    result = mission.run()
    assert result.collisions == 0
    np.testing.assert_array_equal(result.goals, np.repeat(result.goals[:1], 4, axis=0))
    cells = mission.world.flat_index(result.goals[0])
    assert np.all(mission.planner.reachable.ravel()[cells])
