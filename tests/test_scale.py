"""Any scale: a domain of any size, in any unit.

A configuration whose every length is multiplied by ``f = 2^k`` (lengths by ``f``, areas such
as the Gaussian kernel's ``scale`` by ``f^2``, speeds by ``f``, times unchanged; the table
:data:`LENGTH_POWER`) describes the same mission in another unit. Multiplying by a power of
two is exact in floating point and commutes with every ``+``, ``-``, ``*``, ``/`` and ``sqrt``
of dimensionally consistent arithmetic, so with no absolute constant anywhere the scaled run
is the original one bit for bit: positions, goals and routes times ``f``, the same
measurement values, posterior means and variances, clearances times ``f`` and coverage costs
times ``f^4`` (``|c - p|^2 dA``). Any absolute tolerance (``max(1, x)``, ``1e-12`` added to a
length) shows up as a difference.

Also two worlds in metres far from the unit square (1024 m with 8 m cells, 10 km with 50 m
cells) run missions without collisions, robots arriving within the scaled threshold.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import swarmcov
from swarmcov.config import Config, parse_toml
from swarmcov.config.schema import SECTIONS
from swarmcov.field.coverage_control import format_positions, read_positions
from swarmcov.world import World, pack_positions
from swarmcov.world.shapes import GEOM_TOL, ObstacleSet, circle_segments_clear

#: Power of the length unit in each key, for the scaled copy (``None``: not a quantity; a
#: callable: the key's own rule). Speeds count as lengths (times are unchanged).
LENGTH_POWER: dict[str, Any] = {
    "world.domain": 1,
    "world.spacing": 1,
    "world.obstacles": 1,  # x, y and radius
    "world.polygons": 1,
    "world.rectangles": 1,
    "world.walls": 1,  # ends and width
    "world.map": "map",  # the map's resolution and origin (in its YAML file)
    "field.bumps": "bumps",  # x, y; the weight is a field value
    "field.scale": 2,  # exp(-d^2 / scale)
    "field.noise_variance": 0,
    "field.kind": None,
    "field.components": "components",  # mean and sigma
    "field.file": None,  # values only (a raster); their extent is field.extent
    "field.extent": 1,
    "field.value_scale": 0,
    "field.resolution": 1,
    "field.map_size": 0,
    "field.truncation": 0,  # in standard deviations
    "field.norm": 0,
    "field.variant": None,
    "field.features": "features",  # drifting: x, y, sigma, mass (f^2), velocity
    "field.sources": "sources",  # plume: position; rate in mass per second (f^2)
    "field.wind": 1,
    "field.diffusivity": 2,
    "field.decay": 0,
    "field.flow": None,
    "field.boundary": None,
    "field.frame_s": 0,
    "field.wind_direction_sd": 0,
    "field.wind_speed_sd": 1,
    "field.wind_time_s": 0,
    "field.wind_seed": None,
    "robots.count": 0,
    "robots.radius": 1,
    "robots.clearance": 1,
    "robots.start": None,
    "robots.center": 1,
    "robots.positions": 1,
    "robots.positions_file": "positions_file",
    "robots.dynamics": None,
    "estimation.method": None,
    "estimation.kernel": None,
    "estimation.scale": "kernel",  # f^2 for exp(-d^2 / scale), f for exp(-d / scale)
    "estimation.noise_variance": 0,
    "estimation.tol": 0,
    "estimation.variance_tol": 0,
    "estimation.temporal": None,
    "estimation.process_noise": 0,  # a field value's variance per second
    "estimation.time_scale": 0,
    "estimation.time_step": 0,
    "estimation.hyperparameters": None,
    "estimation.refit_every": 0,  # iterations
    "estimation.refit_growth": 0,  # a ratio of measurement counts
    "estimation.fit_points": 0,  # a count
    "partition.generators": None,
    "partition.distance": None,
    "partition.method": None,
    "partition.cells": None,
    "navigation.navigator": None,
    "navigation.v_max": 1,
    "navigation.k_prop": 0,  # 1 / s
    "navigation.w": 1,  # w / tc + |v - v_des|: w is a length
    "navigation.dt": 0,
    "navigation.timeout": 0,
    "navigation.delta": 1,
    "navigation.neighbor_distance": 1,
    "navigation.max_neighbors": 0,
    "navigation.obstacle_horizon_s": 0,
    "navigation.robot_horizon_s": 0,
    "navigation.unstick": None,
    "mission.iterations": 0,
    "mission.strategy": None,
    "mission.var_threshold": 0,
    "mission.time_limit_s": 0,
    "mission.replan_every_steps": 0,
    "sensing.kind": None,
    "sensing.every_steps": 0,
    "sensing.shape": None,
    "sensing.size": 1,
    "sensing.radius": 1,
    "planning.method": None,
    "controller.name": None,
    "controller.probability": None,
    "controller.beta": 0,
    "controller.threshold": 0,
    "controller.unknown_importance": 0,
    "metrics.cost_every_steps": 0,
    "estimation.sharing": None,
    "communication.model": None,
    "communication.range_m": 1,
    "communication.loss_probability": 0,
    "communication.latency_steps": 0,
    "communication.bandwidth": 0,
    "communication.blocked_by_obstacles": None,
}

#: The factors tested: up and down, both exact.
FACTORS = (8.0, 0.25)

#: The navigator's numerical safety margin is ``MARGIN_REL`` times the world's scale
#: ``max(r, max |p|, max |domain|)`` (``navigate_step`` in ``swarmcov/navigation/_kernels.py``,
#: ``safety_margin`` in ``swarmcov/navigation/safety.py``): a length, so every preset's scaled
#: copy is exact, navigation included.


# ------------------------------------------------------------------------- the scaled copy
def _times(value: Any, factor: float) -> Any:
    if isinstance(value, (list, tuple)):
        return [_times(v, factor) for v in value]
    return value * factor


def scaled_config(config: Config, f: float, folder: Path) -> Config:
    """``config`` with every length times ``f`` (:data:`LENGTH_POWER`; the configuration's
    tables hold every key, defaults included); files it names (a world map, a positions
    file) are written scaled into ``folder``."""
    data = copy.deepcopy(config.to_dict(resolved=False))
    for section, table in data.items():
        if not isinstance(table, dict):
            continue
        for key, value in list(table.items()):
            rule = LENGTH_POWER[f"{section}.{key}"]
            if rule is None or value is None:
                continue
            if isinstance(rule, int):
                table[key] = _times(value, f**rule)
            elif rule == "bumps":
                table[key] = [[x * f, y * f, w] for x, y, w in value]
            elif rule == "components":
                table[key] = [
                    {**c, "mean": _times(c["mean"], f), "sigma": _times(c["sigma"], f)}
                    for c in value
                ]
            elif rule == "features":  # a density: its mass scales as an area
                table[key] = [[x * f, y * f, s * f, w * f * f, u * f, v * f]
                              for x, y, s, w, u, v in value]  # fmt: skip
            elif rule == "sources":  # the same concentration (mass per area) from f^2 the mass
                table[key] = [{**c, "position": _times(c["position"], f), "rate": c["rate"] * f * f}
                              for c in value]  # fmt: skip
            elif rule == "kernel":
                gaussian = data["estimation"].get("kernel", "gaussian") == "gaussian"
                table[key] = value * (f * f if gaussian else f)
            elif rule == "map":
                meta = yaml.safe_load(Path(value).read_text())
                meta["image"] = str(Path(value).parent / meta["image"])
                meta["resolution"] = meta["resolution"] * f
                x, y, yaw = meta["origin"]
                meta["origin"] = [x * f, y * f, yaw]
                out = folder / f"map_{f:g}.yaml"
                out.write_text(yaml.safe_dump(meta))
                table[key] = str(out)
            elif rule == "positions_file":
                out = folder / f"positions_{f:g}.pos"
                out.write_text(format_positions(read_positions(value) * f))
                table[key] = str(out)
    return Config.from_dict(data)


def reduced(name: str) -> Config:
    """A preset cut short: 3 iterations of at most 3 s, at most 32 robots."""
    config = swarmcov.load_scenario(name)
    sets = {"mission.iterations": 3, "navigation.timeout": 3.0}
    if config.robots.count > 32:
        sets["robots.count"] = 32
    return config.replace_keys(sets)


def test_every_key_has_a_unit() -> None:
    """The scaled copy knows every key of the configuration (a new key must say its unit)."""
    missing = [
        f"{name}.{key}"
        for name, cls in SECTIONS.items()
        for key in cls.allowed_keys()
        if f"{name}.{key}" not in LENGTH_POWER
    ]
    assert missing == []


@pytest.mark.parametrize("f", FACTORS)
def test_scaled_config_is_exact(f: float, tmp_path: Path) -> None:
    """Scaling and scaling back gives the configuration itself (every step exact)."""
    config = swarmcov.load_scenario("warehouse")
    back = scaled_config(scaled_config(config, f, tmp_path), 1.0 / f, tmp_path)
    assert back.to_dict() == config.to_dict()


# --------------------------------------------------------------------------- comparisons
def assert_scaled(a: swarmcov.Result, b: swarmcov.Result, f: float) -> None:
    """``b`` is ``a`` in a unit ``1 / f`` times as long, bit for bit."""
    f4 = f**4
    np.testing.assert_array_equal(b.positions / f, a.positions)
    np.testing.assert_array_equal(b.iteration, a.iteration)
    np.testing.assert_array_equal(b.time, a.time)
    np.testing.assert_array_equal(b.goals / f, a.goals)
    np.testing.assert_array_equal(b.explore, a.explore)
    ma, mb = a.measurements, b.measurements
    np.testing.assert_array_equal(mb[:, [0, 1, 4]], ma[:, [0, 1, 4]])
    np.testing.assert_array_equal(mb[:, 2:4] / f, ma[:, 2:4])
    np.testing.assert_array_equal(b.posterior_mean, a.posterior_mean)
    np.testing.assert_array_equal(b.posterior_variance, a.posterior_variance)
    np.testing.assert_array_equal(b.true_field, a.true_field)
    for name in ("labels", "mean", "variance"):
        np.testing.assert_array_equal(b.history[name], a.history[name])
    np.testing.assert_array_equal(b.history["generators"] / f, a.history["generators"])
    ra, rb = a.extras["routes"], b.extras["routes"]
    np.testing.assert_array_equal(rb[:, :3], ra[:, :3])
    np.testing.assert_array_equal(rb[:, 3:] / f, ra[:, 3:])
    for name in ("centroids", "raw_centroids"):
        np.testing.assert_array_equal(b.extras[name] / f, a.extras[name])
    for column in a.metrics:
        if column.startswith("t_"):
            continue  # wall time
        va, vb = a.metrics[column], b.metrics[column]
        if column in ("cost_true", "cost_estimated"):
            va = va * f4
        np.testing.assert_array_equal(vb, va, err_msg=column)
    ca, cb = a.cost_curve, b.cost_curve
    np.testing.assert_array_equal(cb[:, [0, 1, 3]], ca[:, [0, 1, 3]])
    np.testing.assert_array_equal(cb[:, 2], ca[:, 2] * f4)
    sa, sb = a.summary(), b.summary()
    assert sb["min_robot_clearance"] == sa["min_robot_clearance"] * f
    assert sb["min_obstacle_clearance"] == sa["min_obstacle_clearance"] * f
    assert sb["final_cost_true"] == sa["final_cost_true"] * f4
    assert sb["final_cost_estimated"] == sa["final_cost_estimated"] * f4
    for key in set(sa) - {"wall_time_s", "scenario"}:
        if "clearance" not in key and "cost_true" not in key and "cost_estimated" not in key:
            assert sb[key] == sa[key], key


_RUNS: dict[tuple[str, float], swarmcov.Result] = {}


def _run(name: str, f: float, folder: Path) -> swarmcov.Result:
    """The reduced preset ``name`` scaled by ``f`` (1: itself), seed 1; kept for the module."""
    if (name, f) not in _RUNS:
        config = reduced(name)
        if f != 1.0:
            config = scaled_config(config, f, folder)
        _RUNS[name, f] = swarmcov.run(config, seed=1)
    return _RUNS[name, f]


#: Presets whose GP fits its hyperparameters: L-BFGS-B's path through the likelihood is not
#: scale-equivariant to the last bit, so their scaled runs are compared with a tolerance
#: (:func:`test_scaled_learned_preset_first_iteration`), not bit for bit.
LEARNED = tuple(
    name
    for name in swarmcov.list_scenarios()
    if swarmcov.load_scenario(name).estimation.hyperparameters != "fixed"
)
EXACT = tuple(name for name in swarmcov.list_scenarios() if name not in LEARNED)


def _cases() -> list[Any]:
    return [pytest.param(name, f) for name in EXACT for f in FACTORS]


@pytest.mark.parametrize(("name", "f"), _cases())
def test_scaled_preset_is_the_same_run(
    name: str, f: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Every preset scaled by f: the same mission bit for bit, in the other unit."""
    folder = tmp_path_factory.mktemp("scaled")
    assert_scaled(_run(name, 1.0, folder), _run(name, f, folder), f)


@pytest.mark.parametrize("f", FACTORS)
@pytest.mark.parametrize("name", EXACT)
def test_scaled_preset_first_iteration(
    name: str, f: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Whatever the navigator: the first iteration's measurements, posterior, cells, goals
    and routes are exact (they come before any navigation), and the first navigation step
    agrees to 1e-9 of the domain's size. (Later steps are not compared with a tolerance:
    HRVO chooses among candidate velocities, and a difference in the last bits can switch a
    robot's choice, so trajectories that are not exact part by more than round-off.)"""
    folder = tmp_path_factory.mktemp("scaled")
    a, b = _run(name, 1.0, folder), _run(name, f, folder)
    first = a.measurements[:, 0] == 1
    np.testing.assert_array_equal(b.measurements[first, 4], a.measurements[first, 4])
    np.testing.assert_array_equal(b.measurements[first, 2:4] / f, a.measurements[first, 2:4])
    for key in ("mean", "variance", "labels"):
        np.testing.assert_array_equal(b.history[key][0], a.history[key][0])
    np.testing.assert_array_equal(b.extras["centroids"][0] / f, a.extras["centroids"][0])
    np.testing.assert_array_equal(b.goals[0] / f, a.goals[0])
    np.testing.assert_array_equal(b.explore[0], a.explore[0])
    routes = a.extras["routes"][:, 0] == 1
    np.testing.assert_array_equal(
        b.extras["routes"][routes, 3:] / f, a.extras["routes"][routes, 3:]
    )
    np.testing.assert_array_equal(b.positions[0] / f, a.positions[0])
    xmin, xmax, ymin, ymax = a.world.domain
    size = max(xmax - xmin, ymax - ymin)
    np.testing.assert_allclose(b.positions[1] / f, a.positions[1], rtol=0, atol=1e-9 * size)
    assert not np.array_equal(a.positions[1], a.positions[0])  # the robots moved


@pytest.mark.parametrize("f", FACTORS)
@pytest.mark.parametrize("name", LEARNED)
def test_scaled_learned_preset_first_iteration(
    name: str, f: float, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """A preset that fits its GP's hyperparameters, scaled by f: the first iteration's
    measurements exactly, its posterior and goals within 1e-9 (relative to the field's range and
    the domain's size), the same cells and decisions."""
    folder = tmp_path_factory.mktemp("scaled")
    a, b = _run(name, 1.0, folder), _run(name, f, folder)
    first = a.measurements[:, 0] == 1
    np.testing.assert_array_equal(b.measurements[first, 4], a.measurements[first, 4])
    np.testing.assert_array_equal(b.measurements[first, 2:4] / f, a.measurements[first, 2:4])
    span = float(np.ptp(a.true_field))
    np.testing.assert_allclose(b.history["mean"][0], a.history["mean"][0], atol=1e-9 * span)
    np.testing.assert_allclose(
        b.history["variance"][0], a.history["variance"][0], atol=1e-9 * span**2
    )
    np.testing.assert_array_equal(b.history["labels"][0], a.history["labels"][0])
    np.testing.assert_array_equal(b.explore[0], a.explore[0])
    xmin, xmax, ymin, ymax = a.world.domain
    size = max(xmax - xmin, ymax - ymin)
    np.testing.assert_allclose(b.goals[0] / f, a.goals[0], rtol=0, atol=1e-9 * size)


# ------------------------------------------------------------------ the geometry by itself
@pytest.mark.parametrize("f", (8.0, 0.25, 2.0**-7, 2.0**10))
def test_segment_clearance_scales(f: float) -> None:
    """Segments passing an obstacle at the required clearance short by a few GEOM_TOL (on
    either side of the tolerance): the same answers in every unit, circles and polygons."""
    rng = np.random.default_rng(5)
    n = 400

    def deficits(need: np.ndarray) -> np.ndarray:
        """Distances short of ``need`` by up to 3 tolerances, relative or absolute."""
        unit = np.where(rng.random(n) < 0.5, GEOM_TOL * need, GEOM_TOL)
        return rng.uniform(-3.0, 3.0, size=n) * unit

    centre = rng.uniform(0.3, 0.7, size=(n, 2))
    radius = rng.uniform(0.05, 0.5, size=n)
    margin = 0.03
    angle = rng.uniform(0.0, 2 * np.pi, size=n)
    normal = np.column_stack([np.cos(angle), np.sin(angle)])
    tangent = np.column_stack([-normal[:, 1], normal[:, 0]])
    need = radius + margin
    foot = centre + normal * (need - deficits(need))[:, None]
    a, b = foot - 0.2 * tangent, foot + 0.2 * tangent
    answers = []
    for k in range(n):
        obs = np.array([[*centre[k], radius[k]]])
        one = circle_segments_clear(a[k : k + 1], b[k : k + 1], obs, margin)[0]
        assert (
            circle_segments_clear(a[k : k + 1] * f, b[k : k + 1] * f, obs * f, margin * f)[0] == one
        )
        answers.append(one)
    assert 0 < sum(answers) < n  # both answers occur
    square = np.array([[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]])
    small = ObstacleSet(np.zeros((0, 3)), World(polygons=[square]).geometry)
    big = World((0.0, f, 0.0, f), 0.02 * f, polygons=[square * f]).obstacle_set
    y = 0.8 + (margin - deficits(np.full(n, margin)))
    a = np.column_stack([np.full(n, 0.1), y])
    b = np.column_stack([np.full(n, 0.9), y])
    clear = small.segment_clear(a, b, margin)
    assert 0 < clear.sum() < n
    np.testing.assert_array_equal(big.segment_clear(a * f, b * f, margin * f), clear)


@pytest.mark.parametrize("f", FACTORS)
@pytest.mark.parametrize("name", swarmcov.list_scenarios())
def test_world_scales(name: str, f: float, tmp_path: Path) -> None:
    """A preset's world scaled by f: the same masks and components, the start lattice and the
    navigator's stand-in circles times f."""
    config = reduced(name)
    big = scaled_config(config, f, tmp_path)
    w, v = World.from_config(config.world), World.from_config(big.world)
    assert v.shape == w.shape
    np.testing.assert_array_equal(v.centres / f, w.centres)
    np.testing.assert_array_equal(v.free, w.free)
    r, c = config.robots.radius, config.robots.clearance
    np.testing.assert_array_equal(v.reachable(r * f, c * f), w.reachable(r, c))
    np.testing.assert_array_equal(v.components(r * f, c * f), w.components(r, c))
    np.testing.assert_array_equal(v.navigation_obstacles / f, w.navigation_obstacles)
    centre = config.robots.center
    np.testing.assert_array_equal(
        pack_positions(
            v, config.robots.count, r * f, c * f, None if centre is None else np.array(centre) * f
        )
        / f,
        pack_positions(w, config.robots.count, r, c, centre),
    )


# --------------------------------------------------------------------- worlds in metres
def square_world(side: float, cell: float) -> Config:
    """A square of ``side`` metres with cells of ``cell`` metres: one large obstacle in the
    middle and two smaller ones, the field's bumps beyond it, 8 robots from a corner; every
    length (radius, speed, thresholds, kernels) in metres, chosen from the side and the cell."""
    s = side
    return Config.from_dict(
        {
            "name": f"square{side:g}",
            "world": {
                "domain": [0.0, s, 0.0, s],
                "spacing": cell,
                "obstacles": [
                    [0.5 * s, 0.5 * s, 0.2 * s],
                    [0.2 * s, 0.75 * s, 0.06 * s],
                    [0.8 * s, 0.3 * s, 0.05 * s],
                ],
            },
            "field": {
                "bumps": [[0.85 * s, 0.85 * s, 20.0], [0.15 * s, 0.85 * s, 7.0]],
                "scale": (0.15 * s) ** 2,
            },
            "robots": {
                "count": 8,
                "radius": 0.6 * cell,
                "clearance": 0.4 * cell,
                "center": [0.15 * s, 0.15 * s],
            },
            "estimation": {"scale": (0.1 * s) ** 2},
            # the geodesic relocation evaluates every candidate cell by Dijkstra (tens of
            # seconds on these grids); the Euclidean one gives the same kind of mission
            "partition": {"distance": "euclidean"},
            "navigation": {
                "v_max": 0.02 * s,  # the side in 50 s
                "w": 0.02 * s,
                "dt": 0.5,
                "timeout": 60.0,
                "delta": 0.5 * cell,
            },
            "mission": {"iterations": 4},
        }
    )


@pytest.mark.parametrize(("side", "cell"), [(1024.0, 8.0), (10_000.0, 50.0)])
def test_world_in_metres(side: float, cell: float) -> None:
    """A 1024 m square with 8 m cells, a 10 km square with 50 m cells: robots plan around the
    obstacles, never collide, and arrive within the threshold of half a cell."""
    config = square_world(side, cell)
    result = swarmcov.run(config, seed=1)
    world = result.world
    assert world.shape == (round(side / cell),) * 2
    assert result.collisions == 0
    assert result.min_robot_clearance >= 0 and result.min_obstacle_clearance >= 0
    assert np.all((result.positions >= 0.0) & (result.positions <= side))
    routes = result.extras["routes"]
    assert np.any(routes[:, 2] > 0), "no route went around an obstacle"
    delta = config.navigation.delta
    arrived = result.metrics["arrived"]
    assert arrived.max() == config.robots.count
    for it in range(1, result.iterations + 1):
        last = np.flatnonzero(result.iteration == it)[-1]
        gap = np.linalg.norm(result.positions[last] - result.goals[it - 1], axis=1)
        assert np.count_nonzero(gap < delta) == arrived[it - 1]
    # they moved by hundreds of metres, not by the unit square's lengths
    travel = np.linalg.norm(np.diff(result.positions, axis=0), axis=2).sum(axis=0)
    assert travel.max() > 0.1 * side


def test_docs_example_in_metres() -> None:
    """The 1024 m square of docs/configuration.md ("Units and scale") runs in metres."""
    text = (Path(__file__).parents[1] / "docs" / "configuration.md").read_text()
    section = text[text.index("## Units and scale") :]
    block = section[section.index("```toml\n") + 8 : section.index("```\n", 8)]
    config = parse_toml(block).replace_keys(
        {"mission.iterations": 2, "partition.distance": "euclidean"}
    )
    assert config.world.spacing == 8.0 and config.navigation.delta == config.world.spacing / 2
    result = swarmcov.run(config, seed=1)
    assert result.collisions == 0
    assert result.metrics["arrived"].max() == config.robots.count
