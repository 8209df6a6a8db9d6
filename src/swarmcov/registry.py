"""One registry for every pluggable stage: fields, sensors, estimators, partitions, controllers,
planners, navigators, strategies, robot dynamics and communication models.

A user adds an implementation from Python and then names it in a scenario file. A stage is a
class that owns its parameters: ``Params``, a dataclass (or pydantic model) of its keys with
their defaults and rules, and ``from_config(config, world, *stages)``, the factory the mission
calls, which reads them from the stage's table (``config.controller.params``)::

    import dataclasses
    import swarmcov
    from swarmcov.config.rules import NonNegativeFloat
    from swarmcov.config.stages import own_params

    @dataclasses.dataclass(frozen=True)
    class GreedyParams:
        beta: NonNegativeFloat = 1.0        # [controller] beta = ..., checked by the config

    class Greedy:
        Params = GreedyParams

        def __init__(self, beta=1.0): ...

        @classmethod
        def from_config(cls, config, world, planner):
            return cls(**own_params(cls, config.controller))  # its keys of [controller]

        def decide(self, observation, rng): ...

    swarmcov.register("controller", "greedy", Greedy)
    config = swarmcov.load_scenario("scenario1").replace_keys(
        {"controller.name": "greedy", "controller.beta": 2.0}
    )

Any callable ``factory(config, world, *stages)`` registers as well, with ``params=`` its keys'
class when it has any (``swarmcov.register("controller", "mine", make_mine)``). An installed
package registers through the ``swarmcov.plugins`` entry-point group: each entry point names a
callable that is called once, with no arguments, and registers what it brings.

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
    keyword arguments are the implementation's configuration keys (validated by the config),
    and ``stage``: the class registered, when a class was (``factory`` is its ``from_config``).
    """

    kind: str
    name: str
    factory: Callable[..., Any]
    params: type | None = None
    description: str = ""
    stage: type | None = None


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

    ``factory`` is called as ``factory(config, world, *stages)`` (see :data:`KINDS`); a class
    with a ``from_config`` classmethod registers that classmethod, and its ``Params`` attribute
    is its ``params`` unless ``params`` is given. ``params``: the class of the stage's keys
    (their defaults and rules), which the configuration validates the stage's table against.
    Registering a name twice is an error unless ``replace=True``. Returns the entry.
    """
    stage = None
    from_config = getattr(factory, "from_config", None)
    if isinstance(factory, type) and callable(from_config):
        stage = factory
        params = params if params is not None else getattr(stage, "Params", None)
        factory = from_config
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
    entry = Entry(kind, name, factory, params, description, stage)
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
