"""swarmcov.protocols and swarmcov.testing.check_stage: every built-in passes, and a stage broken
on purpose fails with a message naming its fault, for each of the eight kinds."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import swarmcov
from swarmcov import protocols, registry
from swarmcov.controllers import Decision
from swarmcov.partition import Cells
from swarmcov.sensing import Measurements
from swarmcov.testing import StageCheckError, check_stage

KEYS = {
    "field": "field.kind",
    "sensor": "sensing.kind",
    "estimator": "estimation.method",
    "partition": "partition.method",
    "controller": "controller.name",
    "planner": "planning.method",
    "navigator": "navigation.navigator",
    "strategy": "mission.strategy",
    "dynamics": "robots.dynamics",
    "communication": "communication.model",
}
#: Further keys a built-in needs to be chosen (its required parameters).
EXTRA: dict[tuple[str, str], dict[str, Any]] = {("sensor", "footprint"): {"sensing.size": 0.1}}
#: Built-ins checked under Scenario 1's configuration (a bumps field), which their factories
#: convert to their own form: their own keys name a file.
#: The other fields (terrain, drifting, plume, ...) are checked with a table of their own keys,
#: at their defaults.
UNCHOSEN = {("field", "gaussian_mixture"), ("field", "coverage_control")}
BUILTINS = [(kind, name) for kind in KEYS for name in registry.available(kind)]


def _base() -> swarmcov.Config:
    return swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), ["iterations=2"])


def test_one_protocol_per_kind_with_the_members_the_mission_calls() -> None:
    assert set(protocols.PROTOCOLS) == set(registry.KINDS)
    assert protocols.members(protocols.Planner) == (
        "labels", "reachable", "components_of", "resolve_goals", "plan_many",
        "geodesic_to_cells",
    )  # fmt: skip
    assert protocols.members(protocols.Estimator) == ("attach_grid", "add", "grid_mean_variance")
    assert protocols.members(protocols.Field) == ("__call__",)
    assert protocols.members(protocols.Communication) == ("perfect",)
    assert protocols.members(protocols.Dynamics) == (
        "ideal", "headings", "reset", "propose", "commit", "heading", "record",
    )  # fmt: skip
    assert protocols.members(protocols.Strategy) == (
        "keeps_decisions", "iteration_over", "mission_over",
    )  # fmt: skip
    # the former homes of the protocols hand out the same classes
    from swarmcov.controllers import Controller
    from swarmcov.estimation import Estimator
    from swarmcov.mission import Strategy
    from swarmcov.navigation import Navigator
    from swarmcov.sensing import Sensor

    assert (Controller, Estimator, Strategy, Navigator, Sensor) == (
        protocols.Controller, protocols.Estimator, protocols.Strategy, protocols.Navigator,
        protocols.Sensor,
    )  # fmt: skip


def test_the_mission_builds_stages_of_every_protocol() -> None:
    mission = swarmcov.Mission(_base(), seed=0)
    stages = {
        "field": mission.field, "sensor": mission.sensor, "estimator": mission.estimator,
        "partition": mission.partition, "controller": mission.controller,
        "planner": mission.planner, "navigator": mission.navigator, "strategy": mission.strategy,
        "dynamics": mission.dynamics,
        "communication": mission.radio,
    }  # fmt: skip
    for kind, stage in stages.items():
        assert isinstance(stage, protocols.PROTOCOLS[kind]), kind


@pytest.mark.parametrize(("kind", "name"), BUILTINS)
def test_every_builtin_passes(kind: str, name: str, tmp_path) -> None:
    config = _base()
    if (kind, name) == ("field", "raster"):
        world = swarmcov.Mission(config, seed=0).world
        values = registry.get("field", "bumps").factory(config, world)(world.centres)
        np.save(tmp_path / "field.npy", values.reshape(world.shape))
        data = config.to_dict(resolved=False)
        noise = config.field.noise_variance
        data["field"] = {
            "kind": "raster",
            "file": str(tmp_path / "field.npy"),
            "noise_variance": noise,
        }
        config = swarmcov.Config.from_dict(data)
    elif kind == "field" and name != "bumps" and (kind, name) not in UNCHOSEN:
        # a table of its own keys (their defaults), no bumps
        data = config.to_dict(resolved=False)
        data["field"] = {"kind": name, "noise_variance": config.field.noise_variance}
        config = swarmcov.Config.from_dict(data)
    elif (kind, name) not in UNCHOSEN:
        config = config.replace_keys({KEYS[kind]: name, **EXTRA.get((kind, name), {})})
    check_stage(kind, name, config=config, seed=3)


def test_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="unknown kind 'teleporter'; kinds: field, sensor"):
        check_stage("teleporter", "x")
    with pytest.raises(TypeError, match="implementation must be a factory"):
        check_stage("sensor", 3)
    with pytest.raises(ValueError, match="the entry 'point' is a sensor, not a field"):
        check_stage("field", registry.get("sensor", "point"))
    with pytest.raises(swarmcov.ConfigError, match="sensor: must be one of 'point'"):
        check_stage("sensor", "no-such-sensor")


# ------------------------------------------------------------------ stages broken on purpose
def _builtin(kind: str, name: str, *args: Any) -> Any:
    return registry.get(kind, name).factory(*args)


class _Wrap:
    """A built-in stage with some members replaced."""

    def __init__(self, inner: Any, **members: Any) -> None:
        self._inner = inner
        for name, value in members.items():
            setattr(self, name, value)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def _field(change):
    def factory(config, world):
        inner = _builtin("field", "bumps", config, world)
        return lambda points: change(inner, points)

    return factory


def _writes(points):
    points[:, 0] += 0.0
    return points[:, 0]


def _sensor(change):
    def factory(config, world, field):
        inner = _builtin("sensor", "point", config, world, field)
        return _Wrap(inner, measure=lambda positions, rng: change(inner.measure(positions, rng)))

    return factory


class _Aliasing:
    """Returns its own buffers, then updates them in place."""

    def attach_grid(self, grid):
        self.mean, self.var = np.zeros(len(grid)), np.ones(len(grid))

    def add(self, points, values):
        self.mean += len(values)
        self.var *= 0.5

    def grid_mean_variance(self):
        return self.mean, self.var


class _NegativeVariance(_Aliasing):
    def grid_mean_variance(self):
        return self.mean.copy(), self.var - 2.0


class _WritesValues(_Aliasing):
    def add(self, points, values):
        values -= 1.0


class _NoGrid:
    def add(self, points, values):
        pass

    def grid_mean_variance(self):
        return np.zeros(1), np.ones(1)


def _partition(change):
    def factory(config, world, planner):
        inner = _builtin("partition", "voronoi", config, world, planner)
        return _Wrap(inner, split=lambda *args: change(inner.split(*args)))

    return factory


def _cells(cells, **changes):
    return Cells(**{**vars(cells), **changes})


def _controller(change):
    def factory(config, world, planner):
        inner = _builtin("controller", "prabowo2019", config, world, planner)
        return _Wrap(inner, decide=lambda o, rng: change(o, inner.decide(o, rng)))

    return factory


def _write_observation(o, d):
    o.positions[0, 0] = 0.0
    return d


def _planner(**changes):
    def factory(config, world):
        inner = _builtin("planner", "astar", config, world)
        return _Wrap(inner, **{k: v(inner) for k, v in changes.items()})

    return factory


class _PlannerWithout:
    """The documented members of a planner before geodesic_to_cells joined them."""

    def __init__(self, inner):
        self.labels, self.reachable = inner.labels, inner.reachable
        self.components_of, self.resolve_goals = inner.components_of, inner.resolve_goals
        self.plan_many = inner.plan_many


def _navigator(change):
    def factory(config, world):
        inner = _builtin("navigator", "hrvo", config, world)
        return _Wrap(inner, step=lambda p, v, pref: change(inner, p, v, pref))

    return factory


def _write_velocities(inner, p, v, pref):
    v *= 1.0
    return inner.step(p, v, pref)


def _strategy(**changes):
    def factory(config):
        return _Wrap(_builtin("strategy", "all_arrived", config), **changes)

    return factory


class _NoKeeps:
    def iteration_over(self, arrived, step):
        return bool(arrived.all())

    def mission_over(self, state):
        return False


def _dynamics(name="double_integrator", **changes):
    """A built-in dynamics model with members replaced (``change(inner) -> member``)."""

    def factory(config, world):
        if name != "single_integrator":
            config = config.replace_keys({"robots.dynamics": name})
        inner = _builtin("dynamics", name, config, world)
        return _Wrap(inner, **{k: v(inner) for k, v in changes.items()})

    return factory


def _radio(**changes):
    """The disk model (range 0.3) with members replaced (``change(inner) -> member``)."""

    def factory(config, world):
        config = config.replace_keys({"communication.model": "disk", "communication.range_m": 0.3})
        inner = _builtin("communication", "disk", config, world)
        return _Wrap(inner, **{k: v(inner) for k, v in changes.items()})

    return factory


class _NotPerfect:
    perfect = False


def _clamp_in_place(desired, dt):
    np.clip(desired, -0.1, 0.1, out=desired)
    return desired


class _NoIdeal:
    def reset(self, centres):
        pass

    def propose(self, desired, dt):
        return np.array(desired)

    def commit(self, realised, dt):
        pass

    heading = None

    def record(self, step):
        pass


_global = np.random.default_rng()  # a generator of the stage's own, never the one it is given

BROKEN = {
    "field: shape": (
        "field",
        _field(lambda f, p: f(p)[:, None]),
        r"has shape \(\d+, 1\); must be \(\d+,\)",
    ),
    "field: dtype": (
        "field",
        _field(lambda f, p: f(p).astype(np.float32)),
        r"dtype float32; must be float64",
    ),
    "field: random": ("field", _field(lambda f, p: f(p) + _global.random()), "not deterministic"),
    "field: writes": ("field", _field(lambda f, p: _writes(p)), "wrote into a read-only input"),
    "field: not pointwise": (
        "field",
        _field(lambda f, p: f(p) - f(p).mean()),
        "must not depend on the other points",
    ),
    "sensor: robots dtype": (
        "sensor",
        _sensor(lambda m: m._replace(robots=m.robots.astype(float))),
        r"\.robots has dtype float64; must be an integer dtype",
    ),
    "sensor: robots range": (
        "sensor",
        _sensor(lambda m: m._replace(robots=m.robots + 1)),
        r"\.robots\[7\] is 8; must be a row of the positions, in \[0, 8\)",
    ),
    "sensor: outside": (
        "sensor",
        _sensor(lambda m: m._replace(points=m.points + 5.0)),
        "lies outside the domain",
    ),
    "sensor: random": (
        "sensor",
        _sensor(lambda m: m._replace(values=m.values + _global.random())),
        r"measure\(\.\.\.\)\.values is not deterministic",
    ),
    "sensor: type": (
        "sensor",
        _sensor(lambda m: (m.points, m.values, m.robots)),
        "returned tuple without .points",
    ),
    "estimator: aliasing": (
        "estimator",
        lambda config, world: _Aliasing(),
        "changed by a later call; return new arrays",
    ),
    "estimator: variance": (
        "estimator",
        lambda config, world: _NegativeVariance(),
        "variance before any add must be >= 0",
    ),
    "estimator: writes": (
        "estimator",
        lambda config, world: _WritesValues(),
        r"add\(points \(\d+, 2\), values\) wrote into a read-only input",
    ),
    "estimator: members": (
        "estimator",
        lambda config, world: _NoGrid(),
        "_NoGrid lacks attach_grid of the swarmcov.protocols.Estimator protocol",
    ),
    "partition: labels dtype": (
        "partition",
        _partition(lambda c: _cells(c, labels=c.labels.astype(float))),
        r"split\(\.\.\.\)\.labels has dtype float64; must be an integer dtype",
    ),
    "partition: moved dtype": (
        "partition",
        _partition(lambda c: _cells(c, moved=c.moved.astype(int))),
        r"split\(\.\.\.\)\.moved has dtype int64; must be bool",
    ),
    "partition: labels range": (
        "partition",
        _partition(lambda c: _cells(c, labels=c.labels + 1)),
        "must be -1 on every cell outside free space|robot indices in",
    ),
    "partition: random": (
        "partition",
        _partition(lambda c: _cells(c, centroids=c.centroids + _global.random() * 1e-9)),
        r"split\(\.\.\.\)\.centroids is not deterministic",
    ),
    "controller: explore dtype": (
        "controller",
        _controller(lambda o, d: Decision(d.goals, d.explore.astype(int))),
        r"explore has dtype int64; must be bool",
    ),
    "controller: goals shape": (
        "controller",
        _controller(lambda o, d: Decision(d.goals[:-1], d.explore)),
        r"goals has shape \(7, 2\); must be \(8, 2\)",
    ),
    "controller: nan": (
        "controller",
        _controller(lambda o, d: Decision(d.goals * np.nan, d.explore)),
        r"goals must be finite; row 0 is \[nan, nan\]",
    ),
    "controller: random": (
        "controller",
        _controller(lambda o, d: Decision(d.goals + _global.random() * 1e-9, d.explore)),
        r"goals is not deterministic",
    ),
    "controller: writes": (
        "controller",
        _controller(_write_observation),
        "decide.* wrote into a read-only input",
    ),
    "planner: no geodesic": (
        "planner",
        lambda config, world: _PlannerWithout(_builtin("planner", "astar", config, world)),
        "_PlannerWithout lacks geodesic_to_cells of the swarmcov.protocols.Planner",
    ),
    "planner: route end": (
        "planner",
        _planner(plan_many=lambda p: lambda s, g: [np.array(q[None]) for q in s]),
        r"plan_many\(\.\.\.\)\[0\] ends at .*, not at its goal",
    ),
    "planner: geodesic short": (
        "planner",
        _planner(geodesic_to_cells=lambda p: lambda s, c: np.zeros((len(s), len(c)))),
        "shorter than the straight line",
    ),
    "planner: labels dtype": (
        "planner",
        _planner(labels=lambda p: p.labels.astype(float)),
        r"labels has dtype float64; must be an integer dtype",
    ),
    "navigator: enters": (
        "navigator",
        _navigator(lambda nav, p, v, pref: np.array(pref)),
        r"robot \d enters an obstacle or leaves the domain after step \d+",
    ),
    "navigator: overlaps": (
        "navigator",
        _navigator(lambda nav, p, v, pref: (p[0] - p) / 0.05),
        r"robots 0 and \d overlap after step 1: [0-9.e-]+ apart, under twice the radius",
    ),
    "navigator: shape": (
        "navigator",
        _navigator(lambda nav, p, v, pref: np.zeros((len(p), 3))),
        r"has shape \(8, 3\); must be \(8, 2\)",
    ),
    "navigator: writes": (
        "navigator",
        _navigator(_write_velocities),
        "step.* wrote into a read-only input",
    ),
    "navigator: random": (
        "navigator",
        _navigator(lambda nav, p, v, pref: nav.step(p, v, pref) * (1 - 1e-3 * _global.random())),
        r"step\(\.\.\.\) is not deterministic",
    ),
    "strategy: members": ("strategy", lambda config: _NoKeeps(), "_NoKeeps lacks keeps_decisions"),
    "strategy: not bool": (
        "strategy",
        _strategy(iteration_over=lambda arrived, step: arrived),
        r"iteration_over\(arrived, 1\) must return a bool, got ndarray",
    ),
    "strategy: random": (
        "strategy",
        _strategy(
            mission_over=lambda state: bool(_global.random() < 0.5),
            iteration_over=lambda a, s: bool(_global.random() < 0.5),
        ),
        "the strategy's output is not deterministic",
    ),
    "strategy: factory": ("strategy", lambda config: None, "the factory returned None"),
    "dynamics: shape": (
        "dynamics",
        _dynamics(propose=lambda inner: lambda desired, dt: desired[:, :1].copy()),
        r"propose\(desired, dt\) at step 1 has shape \(\d+, 1\); must be \(\d+, 2\)",
    ),
    "dynamics: writes": (
        "dynamics",
        _dynamics(propose=lambda inner: _clamp_in_place),
        "propose\\(desired, dt\\) at step 1 wrote into a read-only input",
    ),
    "dynamics: random": (
        "dynamics",
        _dynamics(propose=lambda inner: lambda desired, dt: desired * _global.random()),
        "the dynamics' output is not deterministic",
    ),
    "dynamics: heading": (
        "dynamics",
        _dynamics(name="unicycle", heading=lambda inner: np.zeros(1)),
        r"heading after step 1 has shape \(1,\); must be \(\d+,\)",
    ),
    "communication: asymmetric": (
        "communication",
        _radio(links=lambda inner: lambda p: np.triu(inner.links(p))),
        r"links\(positions\) for positions 0 is not symmetric",
    ),
    "communication: self": (
        "communication",
        _radio(links=lambda inner: lambda p: inner.links(p) | np.eye(len(p), dtype=bool)),
        "links a robot to itself",
    ),
    "communication: dtype": (
        "communication",
        _radio(links=lambda inner: lambda p: inner.links(p).astype(float)),
        "has dtype float64; must be bool",
    ),
    "communication: loss": (
        "communication",
        _radio(loss_probability=lambda inner: 1.5),
        r"loss_probability must be a number in \[0, 1\], got 1.5",
    ),
    "communication: random": (
        "communication",
        _radio(links=lambda inner: lambda p: inner.links(p) & (_global.random() < 0.5)),
        "not deterministic",
    ),
    "communication: members": (
        "communication",
        lambda config, world: _NotPerfect(),
        "must have links, loss_probability, latency_steps, bandwidth",
    ),
    "dynamics: members": (
        "dynamics",
        lambda config, world: _NoIdeal(),
        "_NoIdeal lacks ideal, headings",
    ),
}


@pytest.mark.parametrize("case", BROKEN)
def test_a_broken_stage_fails_naming_its_fault(case: str) -> None:
    kind, factory, fault = BROKEN[case]
    with pytest.raises(StageCheckError, match=fault) as info:
        check_stage(kind, factory, seed=5)
    assert str(info.value).startswith(f"check_stage({kind!r}): ")


def test_every_kind_has_broken_stages() -> None:
    assert {kind for kind, _, _ in BROKEN.values()} == set(registry.KINDS)


def test_a_measurements_class_is_not_required() -> None:
    """Any object with the protocol's members passes: here a sensor returning a Measurements
    built by hand and a strategy without a base class."""

    class Exact:
        def __init__(self, field):
            self.field = field

        def measure(self, positions, rng):
            return Measurements(
                np.array(positions), self.field(positions), np.arange(len(positions))
            )

    check_stage("sensor", lambda config, world, field: Exact(field))
    check_stage("strategy", lambda config: _NoKeepsButKeeps())


class _NoKeepsButKeeps(_NoKeeps):
    keeps_decisions = False
