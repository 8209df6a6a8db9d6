"""Checks for a stage written against :mod:`swarmcov.protocols`, in the spirit of Gymnasium's
``check_env``.

>>> from swarmcov.testing import check_stage
>>> check_stage("sensor", "point")                          # a registered name  # doctest: +SKIP
>>> check_stage("controller", lambda config, world, planner: MyController())  # doctest: +SKIP

:func:`check_stage` builds the stage twice with its factory (the callable given to
:func:`swarmcov.register`) in a small mission (Scenario 1 unless ``config`` says otherwise),
calls it as the mission does, and raises :class:`StageCheckError`, naming the call and the
fault, at the first of:

- a member of the kind's protocol missing (:data:`swarmcov.protocols.PROTOCOLS`), or a call
  that raises;
- a result of the wrong type, shape or dtype (float arrays are float64, integer and bool
  arrays of an integer or bool dtype), or one that is not finite where the mission needs it
  so, or out of its range (a robot index, a cell label, a negative variance);
- two stages built alike and called alike, with generators seeded alike, that give different
  bytes (the mission's seed must fix its results);
- a write into an input (every array given to the stage is read-only, as the mission's are);
- for estimators, arrays returned by one read that a later call changes (the mission keeps
  them); for planners, routes that do not end at their goal, goals moved out of the robot's
  component, and path lengths shorter than the straight line; for navigators, two robots
  overlapping or a robot entering an obstacle over a few dozen steps of crossing paths.

A stage that passes may still be wrong in what it computes; one that fails would break a
mission, or make its results depend on something other than the configuration and the seed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NoReturn

import numpy as np

from . import registry
from .protocols import PROTOCOLS, members

__all__ = ["StageCheckError", "check_stage"]

#: The dependencies each kind's factory takes after ``(config, world)`` (a strategy's takes
#: the configuration alone).
_DEPENDS = {
    "field": ("world",),
    "sensor": ("world", "field"),
    "estimator": ("world",),
    "partition": ("world", "planner"),
    "controller": ("world", "planner"),
    "planner": ("world",),
    "navigator": ("world",),
    "strategy": (),
    "dynamics": ("world",),
    "communication": ("world",),
}
#: Navigation steps of the navigator's check.
NAVIGATOR_STEPS = 40
_DTYPES = {"f": "float64", "i": "an integer dtype", "b": "bool"}


class StageCheckError(AssertionError):
    """A stage that breaks its kind's contract; the message names the kind, the call and the
    fault."""


def check_stage(
    kind: str,
    implementation: str | Callable[..., Any] | registry.Entry,
    *,
    config: Any = None,
    seed: int = 0,
) -> None:
    """Check a stage of ``kind`` (one of :data:`swarmcov.registry.KINDS`) against its protocol.

    ``implementation`` is the stage's factory, as given to :func:`swarmcov.register`
    (``factory(config, world, ...)``, returning a new stage at each call), a registry entry,
    or the name of a registered one. ``config`` (default: Scenario 1) is what the factory is
    called with and the mission the check runs in; ``seed`` seeds the generators the stage is
    given. Returns None; raises :class:`StageCheckError` at the first fault (see the module's
    documentation). ``ValueError`` or ``TypeError`` for a ``kind`` or ``implementation`` that
    is not one."""
    if kind not in PROTOCOLS:
        raise ValueError(f"check_stage: unknown kind {kind!r}; kinds: {', '.join(PROTOCOLS)}")
    factory = _factory(kind, implementation)
    bench = _Bench(kind, factory, _config(config), int(seed))
    _CHECKS[kind](bench)


def _factory(kind: str, implementation: Any) -> Callable[..., Any]:
    if isinstance(implementation, str):
        return registry.get(kind, implementation).factory
    if isinstance(implementation, registry.Entry):
        if implementation.kind != kind:
            raise ValueError(
                f"check_stage: the entry {implementation.name!r} is a {implementation.kind}, "
                f"not a {kind}"
            )
        return implementation.factory
    if not callable(implementation):
        raise TypeError(
            "check_stage: implementation must be a factory, a registry entry or a registered "
            f"name, got {type(implementation).__name__}"
        )
    return implementation


def _config(config: Any) -> Any:
    from .config import Config, apply_overrides
    from .scenarios import load_scenario

    if config is None:
        return apply_overrides(load_scenario("scenario1"), ["iterations=2"])
    if not isinstance(config, Config):
        raise TypeError(f"check_stage: config must be a swarmcov.Config, got {type(config)}")
    return config


class _Bench:
    """The mission a check runs in, the factory, and the reporting of faults."""

    def __init__(self, kind: str, factory: Callable[..., Any], config: Any, seed: int) -> None:
        from .mission import Mission

        self.kind, self.factory, self.config, self.seed = kind, factory, config, seed
        self.mission = Mission(config, seed=seed)
        self.world = self.mission.world

    def fail(self, message: str) -> NoReturn:
        raise StageCheckError(f"check_stage({self.kind!r}): {message}")

    def rng(self) -> np.random.Generator:
        return np.random.default_rng(self.seed)

    def build(self) -> Any:
        """A new stage from the factory, with its members checked."""
        m = self.mission
        deps = {"world": m.world, "field": m.field, "planner": m.planner}
        args = [deps[name] for name in _DEPENDS[self.kind]]
        stage = self.call("the factory", self.factory, self.config, *args)
        if stage is None:
            self.fail("the factory returned None; it must return the stage")
        protocol = PROTOCOLS[self.kind]
        missing = [name for name in members(protocol) if not hasattr(stage, name)]
        if missing:
            self.fail(
                f"{type(stage).__name__} lacks {', '.join(missing)} of the "
                f"swarmcov.protocols.{protocol.__name__} protocol"
            )
        for name in members(protocol):
            plain = name not in protocol.__dict__.get("__annotations__", {})
            if plain and not isinstance(protocol.__dict__.get(name), property):
                if not callable(getattr(stage, name)):
                    self.fail(f"{type(stage).__name__}.{name} must be callable")
        return stage

    def call(self, what: str, func: Callable[..., Any], *args: Any) -> Any:
        """``func(*args)``; a write into a read-only input, or any error, is a fault."""
        try:
            return func(*args)
        except StageCheckError:
            raise
        except ValueError as exc:
            if "read-only" in str(exc):
                self.fail(f"{what} wrote into a read-only input ({exc}); copy what you change")
            self.fail(f"{what} raised ValueError: {exc}")
        except Exception as exc:
            self.fail(f"{what} raised {type(exc).__name__}: {exc}")

    def array(self, what: str, value: Any, shape: tuple[int, ...], dtype: str) -> np.ndarray:
        """``value`` as checked: a numpy array of ``shape`` and ``dtype`` (``"f"`` float64,
        ``"i"`` an integer dtype, ``"b"`` bool)."""
        if not isinstance(value, np.ndarray):
            self.fail(f"{what} must be a numpy array, got {type(value).__name__}")
        if value.shape != shape:
            self.fail(f"{what} has shape {value.shape}; must be {shape}")
        ok = {
            "f": value.dtype == np.float64,
            "i": value.dtype.kind in "iu",
            "b": value.dtype == np.bool_,
        }[dtype]
        if not ok:
            self.fail(f"{what} has dtype {value.dtype}; must be {_DTYPES[dtype]}")
        return value

    def finite(self, what: str, value: np.ndarray) -> None:
        bad = np.flatnonzero(~np.isfinite(value.reshape(len(value), -1)).all(axis=1))
        if len(bad):
            self.fail(f"{what} must be finite; row {bad[0]} is {value[bad[0]].tolist()}")

    def same(self, what: str, first: Any, second: Any) -> None:
        """Two stages built alike and called alike gave the same bytes."""
        a, b = np.asarray(first), np.asarray(second)
        if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
            self.fail(
                f"{what} is not deterministic: two stages built alike, called alike with "
                f"generators seeded {self.seed}, gave different results (a stage's randomness "
                "must come from the generator it is given, and from nothing else)"
            )

    def points(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` points drawn uniformly over the domain (read-only)."""
        x0, x1, y0, y1 = self.world.domain
        pts = np.column_stack([rng.uniform(x0, x1, count), rng.uniform(y0, y1, count)])
        return _readonly(pts)


def _readonly(a: Any) -> np.ndarray:
    from .mission.state import readonly

    return readonly(np.asarray(a))


# ------------------------------------------------------------------------------ the kinds
def _check_field(b: _Bench) -> None:
    fields = b.build(), b.build()
    centres = b.world.centres
    points = _readonly(np.vstack([centres, b.points(64, b.rng())]))
    q = len(points)
    out = []
    for f in fields:
        values = b.array("field(points (q, 2))", b.call("field(points)", f, points), (q,), "f")
        b.finite("field(points)", values)
        out.append(values)
    b.same("field(points)", out[0], out[1])
    b.same("field(points), called twice,", out[0], b.call("field(points)", fields[0], points))
    one = b.array("field(points[:1])", b.call("field(points)", fields[0], points[:1]), (1,), "f")
    scale = float(np.abs(out[0]).max()) or 1.0
    if not np.allclose(one, out[0][:1], rtol=1e-9, atol=1e-12 * scale):
        b.fail(
            "field(points[:1]) differs from field(points)[:1]: a field's value at a point must "
            "not depend on the other points"
        )


def _check_sensor(b: _Bench) -> None:
    positions = b.mission.state.positions
    n = len(positions)
    x0, x1, y0, y1 = b.world.domain
    out = []
    for sensor in (b.build(), b.build()):
        m = b.call("measure(positions, rng)", sensor.measure, positions, b.rng())
        for name in ("points", "values", "robots"):
            if not hasattr(m, name):
                b.fail(f"measure(...) returned {type(m).__name__} without .{name}; return "
                       "swarmcov.sensing.Measurements(points, values, robots)")  # fmt: skip
        if not isinstance(m.values, np.ndarray) or m.values.ndim != 1:
            b.fail("measure(...).values must be a (q,) numpy array")
        values = b.array("measure(...).values", m.values, m.values.shape, "f")
        points = b.array("measure(...).points", m.points, (len(values), 2), "f")
        robots = b.array("measure(...).robots", m.robots, (len(values),), "i")
        b.finite("measure(...).values", values)
        b.finite("measure(...).points", points)
        bad = np.flatnonzero((robots < 0) | (robots >= n))
        if len(bad):
            b.fail(f"measure(...).robots[{bad[0]}] is {robots[bad[0]]}; must be a row of the "
                   f"positions, in [0, {n})")  # fmt: skip
        out_of = np.flatnonzero(
            (points[:, 0] < x0) | (points[:, 0] > x1) | (points[:, 1] < y0) | (points[:, 1] > y1)
        )
        if len(out_of):
            b.fail(f"measure(...).points[{out_of[0]}] = {points[out_of[0]].tolist()} lies "
                   f"outside the domain {list(b.world.domain)}")  # fmt: skip
        out.append((points, values, robots))
    for name, first, second in zip(("points", "values", "robots"), *out, strict=True):
        b.same(f"measure(...).{name}", first, second)


def _check_estimator(b: _Bench) -> None:
    world, field = b.world, b.mission.field
    grid = _readonly(world.centres)
    q = len(grid)
    rng = b.rng()
    free = np.flatnonzero(world.free.ravel())
    sd = float(np.sqrt(b.config.field.noise_variance))
    batches = []
    for size in (0, 5, 12):
        pts = world.centres[rng.choice(free, size=size)]
        truth = np.asarray(field(pts), dtype=float) if size else np.zeros(0)
        values = truth + sd * rng.standard_normal(size)
        batches.append((_readonly(pts.reshape(size, 2)), _readonly(values)))
    runs = []
    for est in (b.build(), b.build()):
        b.call("attach_grid(grid)", est.attach_grid, grid)
        reads = [_read(b, est, q, "before any add")]
        for points, values in batches:
            b.call(f"add(points ({len(points)}, 2), values)", est.add, points, values)
            reads.append(_read(b, est, q, f"after an add of {len(points)}"))
        for returned, kept in reads:
            for r, k in zip(returned, kept, strict=True):
                if r.tobytes() != k.tobytes():
                    b.fail("the arrays grid_mean_variance() returned were changed by a later "
                           "call; return new arrays (the mission keeps them)")  # fmt: skip
        runs.append([kept for _, kept in reads])
    for first, second in zip(*runs, strict=True):
        b.same("grid_mean_variance()", first[0], second[0])
        b.same("grid_mean_variance()'s variance", first[1], second[1])


def _read(b: _Bench, est: Any, q: int, when: str) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
    out = b.call("grid_mean_variance()", est.grid_mean_variance)
    if not isinstance(out, tuple) or len(out) != 2:
        b.fail(f"grid_mean_variance() must return (mean, variance), got {type(out).__name__}")
    mean = b.array(f"grid_mean_variance()'s mean {when}", out[0], (q,), "f")
    var = b.array(f"grid_mean_variance()'s variance {when}", out[1], (q,), "f")
    b.finite(f"grid_mean_variance()'s mean {when}", mean)
    if not np.all(var >= 0):  # (NaN fails too)
        b.fail(f"grid_mean_variance()'s variance {when} must be >= 0 and not NaN")
    return (mean, var), (mean.copy(), var.copy())


def _check_partition(b: _Bench) -> None:
    m = b.mission
    positions = m.state.positions
    n, shape = len(positions), b.world.shape
    density = _readonly(np.clip(m.truth, 0.0, None))
    reachable = _readonly(m.space.reachable)
    comp = _readonly(m.planner.components_of(positions))
    free = b.world.free
    runs = []
    for part in (b.build(), b.build()):
        first = b.call("generators(1, positions, positions)", part.generators, 1, positions,
                       positions)  # fmt: skip
        gens = b.array("generators(1, ...)", first, (n, 2), "f")
        b.finite("generators(1, ...)", gens)
        cells = b.call("split(generators, density, reachable, robot_components)", part.split,
                       _readonly(gens), density, reachable, comp)  # fmt: skip
        for name in ("labels", "raw_centroids", "centroids", "moved"):
            if not hasattr(cells, name):
                b.fail(f"split(...) returned {type(cells).__name__} without .{name}; return "
                       "swarmcov.partition.Cells")  # fmt: skip
        labels = b.array("split(...).labels", cells.labels, shape, "i")
        if labels.size and (labels.min() < -1 or labels.max() >= n):
            b.fail(f"split(...).labels must be robot indices in [0, {n}) or -1, got values in "
                   f"[{labels.min()}, {labels.max()}]")  # fmt: skip
        if np.any(labels[~free] != -1):
            b.fail("split(...).labels must be -1 on every cell outside free space")
        raw = b.array("split(...).raw_centroids", cells.raw_centroids, (n, 2), "f")
        cen = b.array("split(...).centroids", cells.centroids, (n, 2), "f")
        moved = b.array("split(...).moved", cells.moved, (n,), "b")
        b.finite("split(...).raw_centroids", raw)
        b.finite("split(...).centroids", cen)
        later = b.call("generators(2, positions, centroids)", part.generators, 2, positions,
                       _readonly(cen))  # fmt: skip
        later = b.array("generators(2, ...)", later, (n, 2), "f")
        b.finite("generators(2, ...)", later)
        runs.append((gens, labels, raw, cen, moved, later))
    names = ("generators(1, ...)", "split(...).labels", "split(...).raw_centroids",
             "split(...).centroids", "split(...).moved", "generators(2, ...)")  # fmt: skip
    for name, first, second in zip(names, *runs, strict=True):
        b.same(name, first, second)


def _check_controller(b: _Bench) -> None:
    observation = b.mission.observe()  # read-only arrays, as every observation's
    n = observation.n
    out = []
    for controller in (b.build(), b.build()):
        d = b.call("decide(observation, rng)", controller.decide, observation, b.rng())
        for name in ("goals", "explore"):
            if not hasattr(d, name):
                b.fail(f"decide(...) returned {type(d).__name__} without .{name}; return "
                       "swarmcov.controllers.Decision(goals, explore)")  # fmt: skip
        goals = b.array("decide(...).goals", d.goals, (n, 2), "f")
        explore = b.array("decide(...).explore", d.explore, (n,), "b")
        b.finite("decide(...).goals", goals)
        out.append((goals, explore))
    b.same("decide(...).goals", out[0][0], out[1][0])
    b.same("decide(...).explore", out[0][1], out[1][1])


def _check_planner(b: _Bench) -> None:
    world = b.world
    shape, centres = world.shape, world.centres
    starts = b.mission.state.positions
    n = len(starts)
    goals = b.points(n, b.rng())
    runs = []
    for planner in (b.build(), b.build()):
        rng = b.rng()
        labels = b.array("labels", planner.labels, shape, "i")
        reach = b.array("reachable", planner.reachable, shape, "b")
        if np.any(reach & ~world.free):
            b.fail("reachable must hold free cells only")
        if np.any(labels[~reach] != 0) or np.any(labels[reach] < 1):
            b.fail("labels must be 0 outside the reachable cells and >= 1 on them")
        cells = np.flatnonzero(reach.ravel())
        if not len(cells):
            b.fail("reachable holds no cell")
        sample = _readonly(np.sort(rng.choice(cells, size=min(16, len(cells)), replace=False)))
        at = b.call("components_of(points)", planner.components_of, _readonly(centres[sample]))
        at = b.array("components_of(cell centres)", at, (len(sample),), "i")
        if not np.array_equal(at, labels.ravel()[sample]):
            b.fail("components_of(points) disagrees with labels at reachable cell centres")
        comp = b.call("components_of(starts)", planner.components_of, starts)
        comp = b.array("components_of(starts)", comp, (n,), "i")
        resolved = b.call("resolve_goals(starts, goals)", planner.resolve_goals, starts, goals)
        resolved = b.array("resolve_goals(starts, goals)", resolved, (n, 2), "f")
        b.finite("resolve_goals(starts, goals)", resolved)
        where = b.call("components_of(goals)", planner.components_of, _readonly(resolved))
        moved_out = np.flatnonzero((comp > 0) & (np.asarray(where) != comp))
        if len(moved_out):
            k = moved_out[0]
            b.fail(f"resolve_goals gave robot {k} the goal {resolved[k].tolist()}, outside "
                   f"the component {comp[k]} of its start")  # fmt: skip
        routes = b.call("plan_many(starts, goals)", planner.plan_many, starts,
                        _readonly(resolved))  # fmt: skip
        if len(routes) != n:
            b.fail(f"plan_many(starts, goals) must return {n} routes, got {len(routes)}")
        scale = max(1.0, float(np.abs(world.domain).max()))
        for k, route in enumerate(routes):
            what = f"plan_many(...)[{k}]"
            if not isinstance(route, np.ndarray) or route.ndim != 2 or len(route) < 1:
                b.fail(f"{what} must be a (k, 2) array of waypoints, k >= 1")
            b.array(what, route, (len(route), 2), "f")
            b.finite(what, route)
            if not np.allclose(route[-1], resolved[k], rtol=0.0, atol=1e-9 * scale):
                b.fail(f"{what} ends at {route[-1].tolist()}, not at its goal "
                       f"{resolved[k].tolist()}")  # fmt: skip
        targets = _readonly(np.sort(rng.choice(world.nx * world.ny, size=24, replace=False)))
        sources = _readonly(sample[:4])
        d = b.call("geodesic_to_cells(sources, cells)", planner.geodesic_to_cells, sources,
                   targets)  # fmt: skip
        d = b.array("geodesic_to_cells(sources (4,), cells (24,))", d, (4, 24), "f")
        straight = np.linalg.norm(centres[sources][:, None] - centres[targets][None], axis=2)
        if np.any(np.isnan(d)) or np.any(d < straight * (1 - 1e-9) - 1e-12 * scale):
            b.fail("geodesic_to_cells(...) gave a path length shorter than the straight line "
                   "(or NaN)")  # fmt: skip
        to_self = b.call("geodesic_to_cells(sources, sources)", planner.geodesic_to_cells,
                         sources, sources)  # fmt: skip
        if np.any(np.diag(np.asarray(to_self)) != 0):
            b.fail("geodesic_to_cells(c, c) must be 0 for a reachable cell c")
        out = [labels, reach, at, comp, resolved, *routes, d]
        if hasattr(planner, "geodesic_voronoi"):
            lab = b.call("geodesic_voronoi(generators)", planner.geodesic_voronoi, starts)
            lab = b.array("geodesic_voronoi(generators)", lab, shape, "i")
            if lab.size and (lab.min() < -1 or lab.max() >= n):
                b.fail(f"geodesic_voronoi(generators) must label cells in [0, {n}) or -1")
            out.append(lab)
        runs.append(out)
    if len(runs[0]) != len(runs[1]):
        b.fail("two planners built alike gave routes or labels of different lengths")
    for first, second in zip(*runs, strict=True):
        b.same("the planner's output", first, second)


def _check_navigator(b: _Bench) -> None:
    c = b.config
    r, dt, vmax, k_prop = c.robots.radius, c.navigation.dt, c.navigation.v_max, c.navigation.k_prop
    start = _spread(b, len(b.mission.state.positions))
    n = len(start)
    goals = start[::-1]  # robot k to robot n - 1 - k's start: the paths cross
    runs = []
    for nav in (b.build(), b.build()):
        origin = getattr(nav, "origin", None)
        o = np.zeros(2) if origin is None else np.asarray(origin, dtype=float)
        local, velocities = start - o, np.zeros((n, 2))
        trajectory = []
        for step in range(1, NAVIGATOR_STEPS + 1):
            preferred = k_prop * (goals - (local + o))
            speed = np.linalg.norm(preferred, axis=1, keepdims=True)
            preferred = np.where(speed > vmax, preferred * (vmax / np.maximum(speed, 1e-300)),
                                 preferred)  # fmt: skip
            what = f"step(positions, velocities, preferred) at step {step}"
            out = b.call(what, nav.step, _readonly(local), _readonly(velocities),
                         _readonly(preferred))  # fmt: skip
            velocities = b.array(what, out, (n, 2), "f")
            b.finite(what, velocities)
            local = local + velocities * dt
            positions = o + local
            trajectory.append(velocities)
            _clear(b, positions, r, step)
        runs.append(trajectory)
    for first, second in zip(*runs, strict=True):
        b.same("step(...)", first, second)


def _spread(b: _Bench, n: int) -> np.ndarray:
    """``n`` reachable cell centres (the planner's), drawn in turn, each at least four times
    the robots' radius plus clearance from those drawn before it."""
    rc = b.config.robots
    gap = 4.0 * (rc.radius + rc.clearance)
    cells = b.world.centres[np.flatnonzero(b.mission.planner.reachable.ravel())]
    chosen: list[np.ndarray] = []
    for point in cells[b.rng().permutation(len(cells))]:
        if all(np.hypot(*(point - q)) >= gap for q in chosen):
            chosen.append(point)
            if len(chosen) == n:
                break
    return np.array(chosen)


def _clear(b: _Bench, positions: np.ndarray, r: float, step: int) -> None:
    """No two robots closer than ``2 r`` and none closer than ``r`` to an obstacle or the
    boundary (the mission's collisions)."""
    d = np.hypot(*(positions[:, None, :] - positions[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] < 2 * r:
        b.fail(f"robots {min(i, j)} and {max(i, j)} overlap after step {step}: {d[i, j]:.6g} "
               f"apart, under twice the radius ({2 * r:g})")  # fmt: skip
    clearance = b.world.clearance(positions, r)
    bad = np.flatnonzero(clearance < 0)
    if len(bad):
        b.fail(f"robot {bad[0]} enters an obstacle or leaves the domain after step {step} "
               f"(clearance {clearance[bad[0]]:.6g})")  # fmt: skip


def _check_strategy(b: _Bench) -> None:
    n = len(b.mission.state.positions)
    cases = [np.ones(n, dtype=bool), np.zeros(n, dtype=bool), np.arange(n) % 2 == 0]
    state = b.mission.state
    runs = []
    for strategy in (b.build(), b.build()):
        keeps = strategy.keeps_decisions
        if not isinstance(keeps, bool | np.bool_):
            b.fail(f"keeps_decisions must be a bool, got {type(keeps).__name__}")
        answers = [bool(keeps)]
        for arrived in cases:
            for step in (1, 2, 50):
                what = f"iteration_over(arrived, {step})"
                got = b.call(what, strategy.iteration_over, _readonly(arrived), step)
                if not isinstance(got, bool | np.bool_):
                    b.fail(f"{what} must return a bool, got {type(got).__name__}")
                answers.append(bool(got))
        over = b.call("mission_over(state)", strategy.mission_over, state)
        if not isinstance(over, bool | np.bool_):
            b.fail(f"mission_over(state) must return a bool, got {type(over).__name__}")
        runs.append([*answers, bool(over)])
    b.same("the strategy's output", np.array(runs[0]), np.array(runs[1]))


def _check_dynamics(b: _Bench) -> None:
    """Two models built alike: reset at spread centres, then :data:`NAVIGATOR_STEPS` steps of
    drawn desired velocities, each proposal realised scaled by a drawn fraction in ``[0, 1]``
    (as the safety projection does)."""
    c = b.config
    dt, vmax = c.navigation.dt, c.navigation.v_max
    start = _readonly(_spread(b, len(b.mission.state.positions)))
    n = len(start)
    runs = []
    for dyn in (b.build(), b.build()):
        ideal = dyn.ideal
        if not isinstance(ideal, bool | np.bool_):
            b.fail(f"ideal must be a bool, got {type(ideal).__name__}")
        rng = b.rng()
        b.call("reset(centres)", dyn.reset, start)
        b.call("record(0)", dyn.record, 0)
        outputs: list[np.ndarray] = []
        for step in range(1, NAVIGATOR_STEPS + 1):
            desired = _readonly(rng.uniform(-vmax, vmax, (n, 2)))
            what = f"propose(desired, dt) at step {step}"
            proposal = b.array(what, b.call(what, dyn.propose, desired, dt), (n, 2), "f")
            b.finite(what, proposal)
            realised = _readonly(proposal * rng.uniform(0.0, 1.0, (n, 1)))
            b.call(f"commit(realised, dt) at step {step}", dyn.commit, realised, dt)
            b.call(f"record({step})", dyn.record, step)
            heading = dyn.heading
            if heading is not None:
                heading = b.array(f"heading after step {step}", heading, (n,), "f")
                b.finite(f"heading after step {step}", heading)
                outputs.append(heading.copy())
            outputs.append(proposal.copy())
        headings = dyn.headings
        if not isinstance(headings, list):
            b.fail(f"headings must be a list, got {type(headings).__name__}")
        if dyn.heading is not None and len(headings) != NAVIGATOR_STEPS + 1:
            b.fail(
                f"headings has {len(headings)} entries after recording steps 0 to "
                f"{NAVIGATOR_STEPS}; must have {NAVIGATOR_STEPS + 1}"
            )
        runs.append(outputs)
    if len(runs[0]) != len(runs[1]):
        b.fail("the dynamics' output is not deterministic: two models built alike differ")
    for first, second in zip(*runs, strict=True):
        b.same("the dynamics' output", first, second)


def _check_communication(b: _Bench) -> None:
    """A perfect model needs nothing more. Any other: its message rules within their ranges,
    and ``links`` at spread positions and at a few drawn ones a symmetric bool graph, False on
    the diagonal, the same for two models built alike."""
    start = _readonly(_spread(b, len(b.mission.state.positions)))
    n = len(start)
    rng = b.rng()
    x0, x1, y0, y1 = b.world.domain
    cases = [start] + [
        _readonly(np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)]))
        for _ in range(3)
    ]
    runs = []
    for model in (b.build(), b.build()):
        perfect = model.perfect
        if not isinstance(perfect, bool | np.bool_):
            b.fail(f"perfect must be a bool, got {type(perfect).__name__}")
        if perfect:
            runs.append([np.array(True)])
            continue
        missing = [
            name
            for name in ("links", "loss_probability", "latency_steps", "bandwidth")
            if not hasattr(model, name)
        ]
        if missing:
            b.fail(f"a model that is not perfect must have {', '.join(missing)}")
        loss, latency, bandwidth = model.loss_probability, model.latency_steps, model.bandwidth
        if isinstance(loss, bool) or not (isinstance(loss, float | int) and 0 <= loss <= 1):
            b.fail(f"loss_probability must be a number in [0, 1], got {loss!r}")
        if isinstance(latency, bool) or not (isinstance(latency, int) and latency >= 0):
            b.fail(f"latency_steps must be an integer >= 0, got {latency!r}")
        if bandwidth is not None and (
            isinstance(bandwidth, bool) or not (isinstance(bandwidth, int) and bandwidth >= 1)
        ):
            b.fail(f"bandwidth must be an integer >= 1 or None, got {bandwidth!r}")
        graphs = []
        for k, positions in enumerate(cases):
            what = f"links(positions) for positions {k}"
            graph = b.array(what, b.call(what, model.links, positions), (n, n), "b")
            if not np.array_equal(graph, graph.T):
                b.fail(f"{what} is not symmetric: a link is heard both ways or not at all")
            if graph.diagonal().any():
                b.fail(f"{what} links a robot to itself (the diagonal must be False)")
            graphs.append(graph.copy())
        runs.append(graphs)
    if len(runs[0]) != len(runs[1]):
        b.fail("the model's output is not deterministic: two models built alike differ")
    for first, second in zip(*runs, strict=True):
        b.same("links(positions)", first, second)


_CHECKS: dict[str, Callable[[_Bench], None]] = {
    "field": _check_field,
    "sensor": _check_sensor,
    "estimator": _check_estimator,
    "partition": _check_partition,
    "controller": _check_controller,
    "planner": _check_planner,
    "navigator": _check_navigator,
    "strategy": _check_strategy,
    "dynamics": _check_dynamics,
    "communication": _check_communication,
}
