"""One registry for every pluggable stage: fields, sensors, estimators, partitions, controllers,
planners, navigators, strategies, robot dynamics and communication models.

A user adds an implementation from Python and then names it in a scenario file::

    import swarmcov

    def make_greedy(config, world, **stages):
        return GreedyController(...)

    swarmcov.register("controller", "greedy", make_greedy)
    config = swarmcov.load_scenario("scenario1").replace_key("controller.name", "greedy")

or, for an installed package, through the ``swarmcov.plugins`` entry-point group: each entry
point names a callable that is called once, with no arguments, and registers what it brings.

The shipped stages are the table :data:`swarmcov.builtins.BUILTINS`, registered the first time
the registry is used. The configuration takes its choices from here, so an unknown name is an
error that lists every registered one. What each kind's factory receives and must return is
documented in ``docs/architecture.md`` and in :data:`KINDS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from .errors import ConfigError

__all__ = ["KINDS", "Entry", "available", "get", "register", "unregister"]

KINDS: dict[str, str] = {
    "field": "factory(config, world) -> Field: values(points (q, 2)[, t]) -> (q,)",
    "sensor": "factory(config, world, field) -> Sensor: measure(positions, rng[, t]) -> "
    "Measurements",
    "estimator": "factory(config, world) -> Estimator: attach_grid, add, grid_mean_variance",
    "partition": "factory(config, world, planner) -> Partition: split(...) -> Cells",
    "controller": "factory(config, world, planner) -> Controller: decide(observation, rng)",
    "planner": "factory(config, world) -> Planner: resolve_goals, plan_many, components_of, "
    "geodesic_to_cells",
    "navigator": "factory(config, world) -> Navigator: step(positions, velocities, preferred)",
    "strategy": "factory(config) -> Strategy: iteration_over(arrived, step), mission_over",
    "dynamics": "factory(config, world) -> Dynamics: reset, propose, commit (swarmcov.robots)",
    "communication": "factory(config, world) -> Model: perfect; links(positions) -> (n, n)",
}
"""The pluggable kinds and the shape of their factories; the stages' protocols are in
:mod:`swarmcov.protocols`."""

ENTRY_POINT_GROUP = "swarmcov.plugins"


@dataclass(frozen=True)
class Entry:
    """A registered implementation: its ``factory`` and, optionally, ``params``: a class whose
    keyword arguments are the implementation's configuration keys (validated by the config)."""

    kind: str
    name: str
    factory: Callable[..., Any]
    params: type | None = None
    description: str = ""


_REGISTRY: dict[str, dict[str, Entry]] = {kind: {} for kind in KINDS}
_loaded = {"builtins": False}


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; kinds: {', '.join(KINDS)}")


def register(
    kind: str,
    name: str,
    factory: Callable[..., Any],
    *,
    params: type | None = None,
    description: str = "",
    replace: bool = False,
) -> Entry:
    """Register ``factory`` as the ``kind`` implementation called ``name``.

    Registering a name twice is an error unless ``replace=True``. Returns the entry.
    """
    _check_kind(kind)
    if not isinstance(name, str) or not name or name != name.strip():
        raise ValueError(f"register: name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"register: factory for {kind} {name!r} must be callable")
    _ensure_loaded()
    if name in _REGISTRY[kind] and not replace:
        raise ValueError(
            f"register: a {kind} named {name!r} is already registered; pass replace=True"
        )
    entry = Entry(kind, name, factory, params, description)
    _REGISTRY[kind][name] = entry
    return entry


def unregister(kind: str, name: str) -> None:
    """Remove a registered implementation (for tests and interactive use)."""
    _check_kind(kind)
    _ensure_loaded()
    _REGISTRY[kind].pop(name, None)


def available(kind: str) -> tuple[str, ...]:
    """The names registered for ``kind``, in registration order (built-ins first)."""
    _check_kind(kind)
    _ensure_loaded()
    return tuple(_REGISTRY[kind])


def get(kind: str, name: str, *, key: str | None = None) -> Entry:
    """The entry registered as ``name``; an unknown name raises :class:`ConfigError` naming the
    configuration ``key`` and every valid name."""
    _check_kind(kind)
    _ensure_loaded()
    try:
        return _REGISTRY[kind][name]
    except (KeyError, TypeError):
        names = ", ".join(repr(k) for k in _REGISTRY[kind])
        where = key or kind
        raise ConfigError(f"{where}: must be one of {names}; got {name!r}") from None


def _ensure_loaded() -> None:
    """Register the built-ins, then the installed plugins, once (re-entrant: the built-ins'
    own ``register`` calls find the loading under way and go on)."""
    if _loaded["builtins"]:
        return
    _loaded["builtins"] = True
    from . import builtins  # noqa: F401  (registers the built-in stages)

    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        hook = ep.load()
        if callable(hook):
            hook()
