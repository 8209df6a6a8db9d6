"""Mission configuration: frozen dataclasses with the paper's defaults, read from and written to
TOML.

A configuration file has one table per pipeline stage; every key is optional and defaults to
the paper's value (Section 4 and the method notes). An unknown table or key is an error that
names it. See ``docs/configuration.md`` for every key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from dataclasses import field as dc_field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from .errors import ConfigError

__all__ = [
    "Config",
    "WorldConfig",
    "FieldConfig",
    "RobotsConfig",
    "EstimationConfig",
    "PartitionConfig",
    "DecisionConfig",
    "NavigationConfig",
    "MissionConfig",
    "parse_toml",
    "apply_overrides",
    "SHORT_KEYS",
]


def _positive(section: str, name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{section}.{name}: must be a number > 0, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{section}.{name}: must be a finite number > 0, got {value!r}")
    return v


def _nonneg(section: str, name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{section}.{name}: must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{section}.{name}: must be a finite number >= 0, got {value!r}")
    return v


def _int(section: str, name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ConfigError(f"{section}.{name}: must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ConfigError(f"{section}.{name}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _choice(section: str, name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ConfigError(f"{section}.{name}: must be one of {', '.join(allowed)}; got {value!r}")
    return str(value)


def _rows(
    section: str, name: str, value: Any, width: int, what: str
) -> tuple[tuple[float, ...], ...]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{section}.{name}: must be a list of {what}, got {value!r}") from None
    if arr.size == 0:
        return ()
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ConfigError(f"{section}.{name}: must be a list of {what}, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{section}.{name}: values must be finite, got {value!r}")
    return tuple(tuple(float(x) for x in row) for row in arr)


@dataclass(frozen=True)
class WorldConfig:
    """Domain ``[xmin, xmax, ymin, ymax]``, grid spacing and circular obstacles ``[x, y, r]``."""

    domain: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0)
    spacing: float = 0.02
    obstacles: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        dom = _rows("world", "domain", [self.domain], 4, "[xmin, xmax, ymin, ymax]")
        object.__setattr__(self, "domain", dom[0])
        object.__setattr__(self, "spacing", _positive("world", "spacing", self.spacing))
        object.__setattr__(
            self, "obstacles", _rows("world", "obstacles", self.obstacles, 3, "[x, y, radius]")
        )


@dataclass(frozen=True)
class FieldConfig:
    """True sensory function: a sum of weighted bumps ``w * exp(-|x - m|^2 / scale)``."""

    bumps: tuple[tuple[float, float, float], ...] = ()
    scale: float = 0.04
    noise_variance: float = 0.01

    def __post_init__(self) -> None:
        object.__setattr__(self, "bumps", _rows("field", "bumps", self.bumps, 3, "[x, y, weight]"))
        object.__setattr__(self, "scale", _positive("field", "scale", self.scale))
        object.__setattr__(
            self, "noise_variance", _nonneg("field", "noise_variance", self.noise_variance)
        )


@dataclass(frozen=True)
class RobotsConfig:
    """Swarm size, body radius, clearance margin and start positions.

    ``start = "pack"`` places ``count`` robots on a hexagonal lattice of pitch
    ``2 * (radius + clearance)`` nearest to ``center`` (default: the domain centre);
    ``start = "positions"`` takes ``positions`` as given.
    """

    count: int = 8
    radius: float = 0.02
    clearance: float = 0.01
    start: str = "pack"
    center: tuple[float, float] | None = None
    positions: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "count", _int("robots", "count", self.count, 1))
        object.__setattr__(self, "radius", _positive("robots", "radius", self.radius))
        object.__setattr__(self, "clearance", _nonneg("robots", "clearance", self.clearance))
        object.__setattr__(
            self, "start", _choice("robots", "start", self.start, ("pack", "positions"))
        )
        if self.center is not None:
            object.__setattr__(
                self, "center", _rows("robots", "center", [self.center], 2, "[x, y]")[0]
            )
        pos = _rows("robots", "positions", self.positions, 2, "[x, y]")
        object.__setattr__(self, "positions", pos)
        if self.start == "positions":
            if not pos:
                raise ConfigError(
                    "robots.positions: required (a list of [x, y]) when start = 'positions'"
                )
            if len(pos) != self.count:
                raise ConfigError(
                    f"robots.count: must equal the number of robots.positions ({len(pos)}), "
                    f"got {self.count}"
                )


@dataclass(frozen=True)
class EstimationConfig:
    """Gaussian Process: kernel ``gaussian`` exp(-d^2/scale) or ``exponential`` exp(-d/scale).

    ``noise_variance`` is the model's; when absent it equals ``field.noise_variance``.
    """

    method: str = "exact"
    kernel: str = "gaussian"
    scale: float = 0.04
    noise_variance: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "kernel",
            _choice("estimation", "kernel", self.kernel, ("gaussian", "exponential")),
        )
        object.__setattr__(self, "scale", _positive("estimation", "scale", self.scale))
        if self.noise_variance is not None:
            object.__setattr__(
                self,
                "noise_variance",
                _positive("estimation", "noise_variance", self.noise_variance),
            )
        if not isinstance(self.method, str):
            raise ConfigError(f"estimation.method: must be a string, got {self.method!r}")


@dataclass(frozen=True)
class PartitionConfig:
    """Voronoi generators (``centroids``: the previous centroids, as Algorithm 1; ``positions``)
    and the distance for relocating unreachable centroids (``geodesic`` or ``euclidean``)."""

    generators: str = "centroids"
    distance: str = "geodesic"

    def __post_init__(self) -> None:
        _choice("partition", "generators", self.generators, ("centroids", "positions"))
        _choice("partition", "distance", self.distance, ("geodesic", "euclidean"))


@dataclass(frozen=True)
class DecisionConfig:
    """Explore with probability MV_i (``linear``, the paper) or MV_i^2 (``squared``)."""

    probability: str = "linear"

    def __post_init__(self) -> None:
        _choice("decision", "probability", self.probability, ("linear", "squared"))


@dataclass(frozen=True)
class NavigationConfig:
    """HRVO parameters of the paper (Section 4): v_max, k_prop, w, dt, timeout, delta."""

    navigator: str = "hrvo"
    v_max: float = 0.2
    k_prop: float = 3.0
    w: float = 1.0
    dt: float = 0.05
    timeout: float = 10.0
    delta: float = 0.01
    neighbor_distance: float | None = None
    max_neighbors: int | None = None

    def __post_init__(self) -> None:
        for name in ("v_max", "k_prop", "dt", "timeout", "delta"):
            object.__setattr__(self, name, _positive("navigation", name, getattr(self, name)))
        object.__setattr__(self, "w", _nonneg("navigation", "w", self.w))
        if self.neighbor_distance is not None:
            object.__setattr__(
                self,
                "neighbor_distance",
                _positive("navigation", "neighbor_distance", self.neighbor_distance),
            )
        if self.max_neighbors is not None:
            object.__setattr__(
                self, "max_neighbors", _int("navigation", "max_neighbors", self.max_neighbors, 1)
            )
        if self.timeout < self.dt:
            raise ConfigError(
                f"navigation.timeout: must be >= navigation.dt ({self.dt}), got {self.timeout}"
            )
        if not isinstance(self.navigator, str):
            raise ConfigError(f"navigation.navigator: must be a string, got {self.navigator!r}")

    @property
    def steps_per_iteration(self) -> int:
        return max(1, int(round(self.timeout / self.dt)))


@dataclass(frozen=True)
class MissionConfig:
    """Algorithm 1: ``iterations`` (N_total), ``strategy`` 1 or 2 (Algorithm 4) and the optional
    stop rule ``var_threshold`` (stop once max posterior variance over reachable space is below).

    ``measure_every_steps = k > 0`` also measures along the trajectories, every ``k`` navigation
    steps (an option beyond the paper, which measures once per iteration: ``0``)."""

    iterations: int = 100
    strategy: int = 1
    var_threshold: float | None = None
    measure_every_steps: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "iterations", _int("mission", "iterations", self.iterations, 1))
        object.__setattr__(
            self,
            "measure_every_steps",
            _int("mission", "measure_every_steps", self.measure_every_steps, 0),
        )
        if self.strategy not in (1, 2) or isinstance(self.strategy, bool):
            raise ConfigError(f"mission.strategy: must be 1 or 2, got {self.strategy!r}")
        if self.var_threshold is not None:
            object.__setattr__(
                self, "var_threshold", _positive("mission", "var_threshold", self.var_threshold)
            )


_SECTIONS: dict[str, type] = {
    "world": WorldConfig,
    "field": FieldConfig,
    "robots": RobotsConfig,
    "estimation": EstimationConfig,
    "partition": PartitionConfig,
    "decision": DecisionConfig,
    "navigation": NavigationConfig,
    "mission": MissionConfig,
}

#: Short option names of ``swarmcov run`` and sweep files, and the dotted key each stands for.
SHORT_KEYS: dict[str, str] = {
    "robots": "robots.count",
    "strategy": "mission.strategy",
    "iterations": "mission.iterations",
    "var_threshold": "mission.var_threshold",
}


@dataclass(frozen=True)
class Config:
    """A complete mission: one section per pipeline stage, plus a name and a description."""

    name: str = "custom"
    description: str = ""
    world: WorldConfig = dc_field(default_factory=WorldConfig)
    field: FieldConfig = dc_field(default_factory=FieldConfig)
    robots: RobotsConfig = dc_field(default_factory=RobotsConfig)
    estimation: EstimationConfig = dc_field(default_factory=EstimationConfig)
    partition: PartitionConfig = dc_field(default_factory=PartitionConfig)
    decision: DecisionConfig = dc_field(default_factory=DecisionConfig)
    navigation: NavigationConfig = dc_field(default_factory=NavigationConfig)
    mission: MissionConfig = dc_field(default_factory=MissionConfig)

    # ------------------------------------------------------------------ derived
    @property
    def model_noise_variance(self) -> float:
        nv = self.estimation.noise_variance
        if nv is not None:
            return nv
        if self.field.noise_variance <= 0:
            raise ConfigError(
                "estimation.noise_variance: must be set > 0 when field.noise_variance is 0"
            )
        return self.field.noise_variance

    # --------------------------------------------------------------- (de)serialise
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Config:
        """Build a configuration from nested tables; unknown tables or keys raise ConfigError."""
        if not isinstance(data, dict):
            raise ConfigError(f"configuration: must be a table, got {type(data).__name__}")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in ("name", "description"):
                if not isinstance(value, str):
                    raise ConfigError(f"{key}: must be a string, got {value!r}")
                kwargs[key] = value
            elif key in _SECTIONS:
                section_cls = _SECTIONS[key]
                if not isinstance(value, dict):
                    raise ConfigError(f"{key}: must be a table of keys, got {value!r}")
                allowed = {f.name for f in fields(section_cls)}
                for sub in value:
                    if sub not in allowed:
                        raise ConfigError(
                            f"{key}.{sub}: unknown key; allowed keys of [{key}]: "
                            f"{', '.join(sorted(allowed))}"
                        )
                try:
                    kwargs[key] = section_cls(**value)
                except TypeError as exc:  # pragma: no cover - guarded by the check above
                    raise ConfigError(f"{key}: {exc}") from None
            else:
                raise ConfigError(
                    f"{key}: unknown table or key; allowed: name, description, "
                    f"{', '.join(_SECTIONS)}"
                )
        return cls(**kwargs)

    def to_dict(self, *, resolved: bool = True) -> dict[str, Any]:
        """Nested plain data. Keys whose value is None are left out; ``resolved`` fills in the
        derived defaults (the model's noise variance), as written to a run's ``config.toml``."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for key in _SECTIONS:
            section = asdict(getattr(self, key))
            clean: dict[str, Any] = {}
            for k, v in section.items():
                if v is None:
                    continue
                if isinstance(v, tuple):
                    v = [list(r) if isinstance(r, tuple) else r for r in v]
                clean[k] = v
            out[key] = clean
        if resolved:
            out["estimation"]["noise_variance"] = self.model_noise_variance
        return out

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace_key(self, dotted: str, value: Any) -> Config:
        """A copy with one dotted key (``section.key``, or a short key) set to ``value``."""
        dotted = SHORT_KEYS.get(dotted, dotted)
        parts = dotted.split(".")
        if len(parts) == 1 and parts[0] in ("name", "description"):
            return replace(self, **{parts[0]: value})
        if len(parts) != 2 or parts[0] not in _SECTIONS:
            raise ConfigError(
                f"{dotted}: unknown key; use section.key with section one of "
                f"{', '.join(_SECTIONS)}, or one of {', '.join(SHORT_KEYS)}"
            )
        section, key = parts
        data = self.to_dict(resolved=False)
        data[section][key] = value
        if section == "robots" and key == "positions" and "start" not in data[section]:
            data[section]["start"] = "positions"
        return Config.from_dict(data)


def parse_toml(text: str, source: str = "<string>") -> Config:
    """Parse TOML text into a :class:`Config`; syntax errors name the source."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: malformed TOML: {exc}") from None
    return Config.from_dict(data)


def read_toml(path: str | Path) -> Config:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read scenario file: {exc.strerror}") from None
    return parse_toml(text, source=str(p))


def parse_value(text: str) -> Any:
    """Read a ``--set`` value as TOML (number, bool, string, array); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(config: Config, assignments: list[str] | tuple[str, ...]) -> Config:
    """Apply ``section.key=value`` strings in order."""
    for item in assignments:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: must be section.key=value")
        key, _, raw = item.partition("=")
        config = config.replace_key(key.strip(), parse_value(raw.strip()))
    return config
