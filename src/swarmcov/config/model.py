"""The complete mission configuration, :class:`Config`: its sections, the legacy
``[decision]`` table, the checks across sections, and key-by-key replacement."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .. import registry
from ..errors import ConfigError
from .rules import Text, fail, show, to_config_error
from .schema import (
    DEFAULT_CONTROLLER,
    NOISE_FLOOR,
    SECTIONS,
    CommunicationConfig,
    ControllerConfig,
    DecisionConfig,
    EstimationConfig,
    FieldConfig,
    MetricsConfig,
    MissionConfig,
    NavigationConfig,
    PartitionConfig,
    PlanningConfig,
    RobotsConfig,
    SensingConfig,
    WorldConfig,
)
from .stages import StageSection, param_names

__all__ = ["Config", "SHORT_KEYS", "canonical_key"]

#: Short option names of ``swarmcov run`` and sweep files, and the dotted key each stands for.
SHORT_KEYS: dict[str, str] = {
    "robots": "robots.count",
    "strategy": "mission.strategy",
    "iterations": "mission.iterations",
    "var_threshold": "mission.var_threshold",
}

_LEGACY = "decision"  # [decision] probability: read into [controller], never written
_LEGACY_EVERY = "measure_every_steps"  # [mission] measure_every_steps: read into [sensing]


class Config(BaseModel):
    """A complete mission: one section per pipeline stage, plus a name and a description.

    Frozen; build a changed copy with :meth:`replace_key` / :meth:`replace_keys` (they
    validate), never with ``model_copy(update=...)`` (it does not).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: Text = "custom"
    description: Text = ""
    world: WorldConfig = Field(default_factory=WorldConfig)
    field: FieldConfig = Field(default_factory=FieldConfig)
    robots: RobotsConfig = Field(default_factory=RobotsConfig)
    estimation: EstimationConfig = Field(default_factory=EstimationConfig)
    partition: PartitionConfig = Field(default_factory=PartitionConfig)
    navigation: NavigationConfig = Field(default_factory=NavigationConfig)
    mission: MissionConfig = Field(default_factory=MissionConfig)
    sensing: SensingConfig = Field(default_factory=SensingConfig)
    planning: PlanningConfig = Field(default_factory=PlanningConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    communication: CommunicationConfig = Field(default_factory=CommunicationConfig)

    def __init__(self, /, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise to_config_error(exc, type(self)) from None

    @classmethod
    def allowed_keys(cls) -> tuple[str, ...]:
        return tuple(cls.model_fields)

    # ------------------------------------------------------------------ validation
    @model_validator(mode="before")
    @classmethod
    def _absolute_paths(cls, data: Any) -> Any:
        """A relative file path (``world.map``, ``field.file``, ``robots.positions_file``) is
        read against the current directory and stored absolute, so that the configuration (and
        a run's ``config.toml``) names the same file from any directory. A scenario file's
        relative paths are read against its folder before (:func:`~.toml.read_scenario`)."""
        if not isinstance(data, Mapping):
            return data
        from .toml import resolve_paths

        return resolve_paths(dict(data), None)

    @model_validator(mode="before")
    @classmethod
    def _legacy_decision(cls, data: Any) -> Any:
        """``[decision] probability = p`` is ``[controller] probability = p``."""
        if not isinstance(data, Mapping) or _LEGACY not in data:
            return data
        data = dict(data)
        table = data.pop(_LEGACY)
        if isinstance(table, DecisionConfig):
            table = table.table()
        if not isinstance(table, Mapping):
            raise fail(f"must be a table of keys, got {show(table)}", _LEGACY)
        for key in table:
            if key != "probability":
                raise fail(
                    "unknown key; allowed keys of [decision]: probability", f"decision.{key}"
                )
        if "probability" not in table:
            return data
        value = table["probability"]
        ctrl = data.get("controller", {})
        if isinstance(ctrl, ControllerConfig):
            ctrl = ctrl.table()
        if not isinstance(ctrl, Mapping):
            return data  # the controller's own error follows
        ctrl = dict(ctrl)
        name = ctrl.get("name", DEFAULT_CONTROLLER)
        if isinstance(name, str) and name in registry.available("controller"):
            if "probability" not in param_names(registry.get("controller", name).params):
                raise fail(
                    f"the controller {name!r} has no probability parameter, got {show(value)}",
                    "decision.probability",
                )
        if "probability" in ctrl and ctrl["probability"] != value:
            raise fail(
                f"conflicts with controller.probability = {ctrl['probability']!r}, "
                f"got {show(value)}",
                "decision.probability",
            )
        ctrl["probability"] = value
        data["controller"] = ctrl
        return data

    @model_validator(mode="before")
    @classmethod
    def _legacy_measure_every_steps(cls, data: Any) -> Any:
        """``[mission] measure_every_steps = k`` is ``[sensing] every_steps = k``."""
        if not isinstance(data, Mapping) or not isinstance(data.get("mission"), Mapping):
            return data
        mission = dict(data["mission"])
        if _LEGACY_EVERY not in mission:
            return data
        value = mission.pop(_LEGACY_EVERY)
        sensing = data.get("sensing", {})
        if isinstance(sensing, SensingConfig):
            sensing = sensing.table()
        if not isinstance(sensing, Mapping):
            return data  # the sensing table's own error follows
        sensing = dict(sensing)
        if sensing.get("every_steps", value) != value and value != 0:
            raise fail(
                f"conflicts with sensing.every_steps = {sensing['every_steps']!r}, "
                f"got {show(value)}",
                f"mission.{_LEGACY_EVERY}",
            )
        if value != 0 or "every_steps" not in sensing:
            sensing["every_steps"] = value
        return {**data, "mission": mission, "sensing": sensing}

    @model_validator(mode="after")
    def _geometry(self) -> Config:
        """The world is valid and given start positions fit in it."""
        from ..world import World, check_positions

        w, rc = self.world, self.robots
        try:
            world = World.from_config(w)
            if rc.start == "positions":
                check_positions(world, np.asarray(rc.positions).reshape(-1, 2), rc.radius)
        except ConfigError as exc:
            raise fail(str(exc), full=True) from None
        return self

    @model_validator(mode="after")
    def _sharing(self) -> Config:
        """``estimation.sharing`` fits the communication model: ``"central"`` needs
        ``perfect`` (one estimator fed by every robot at once), any other needs a radio."""
        sharing, model = self.estimation.sharing, self.communication.model
        if sharing == "central" and model != "perfect":
            raise fail(
                f"'central' needs communication.model = 'perfect', got communication.model = "
                f"{model!r}; use 'flooding' (each robot its own estimator)",
                "estimation.sharing",
            )
        temporal = self.estimation.temporal
        if model != "perfect" and temporal not in (None, "none"):
            raise fail(
                f"{temporal!r} (a field that moves) is not shared over the radio yet: each "
                f"robot's estimator takes no measurement times; got communication.model = "
                f"{model!r}",
                "estimation.temporal",
            )
        if sharing not in (None, "central") and model == "perfect":
            raise fail(
                f"{sharing!r} needs a communication model other than 'perfect' (e.g. "
                "communication.model = 'disk'), got communication.model = 'perfect'",
                "estimation.sharing",
            )
        return self

    # ------------------------------------------------------------------ derived
    @property
    def sharing(self) -> str:
        """The estimation sharing in force: ``estimation.sharing``, or the communication
        model's default (``"central"`` with ``perfect``, ``"flooding"`` with any other)."""
        if self.estimation.sharing is not None:
            return self.estimation.sharing
        return "central" if self.communication.model == "perfect" else "flooding"

    @property
    def model_noise_variance(self) -> float:
        """The GP's noise variance: ``estimation.noise_variance``, else ``field.noise_variance``
        (which must then be at least :data:`NOISE_FLOOR`)."""
        nv = self.estimation.noise_variance
        if nv is not None:
            return nv
        f = self.field.noise_variance
        if f <= 0:
            raise ConfigError(
                "estimation.noise_variance: must be set > 0 when field.noise_variance is 0"
            )
        if f < NOISE_FLOOR:
            raise ConfigError(
                f"estimation.noise_variance: must be set >= {NOISE_FLOOR:g} (the noise floor) "
                f"when field.noise_variance is below it, got field.noise_variance = {f!r}"
            )
        return f

    @property
    def decision(self) -> DecisionConfig:
        """``controller.probability`` as the former ``[decision]`` table (read-only)."""
        p = self.controller.params
        if "probability" not in p:
            raise AttributeError(
                f"decision: the controller {self.controller.name!r} has no probability "
                "parameter; read config.controller.params"
            )
        return DecisionConfig(probability=p["probability"])

    # --------------------------------------------------------------- (de)serialise
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Config:
        """Build a configuration from nested tables; unknown tables or keys raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"configuration: must be a table, got {type(data).__name__}")
        return cls(**dict(data))

    def to_dict(self, *, resolved: bool = True) -> dict[str, Any]:
        """Nested plain data. Keys whose value is None are left out; ``resolved`` fills in the
        derived defaults (the model's noise variance), as written to a run's ``config.toml``."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for key in SECTIONS:
            if key == "communication" and self.communication.is_default:
                continue  # the perfect radio is not written: files as before it existed
            out[key] = getattr(self, key).table()
        if resolved:  # the derived noise variance in its place among the table's keys
            est = {**out["estimation"], "noise_variance": self.model_noise_variance}
            order = [k for k in type(self.estimation).allowed_keys() if k in est]
            out["estimation"] = {k: est[k] for k in [*order, *(k for k in est if k not in order)]}
        return out

    def to_toml(self, seed: int | None = None) -> str:
        """The resolved configuration as TOML; with ``seed``, a top-level ``seed = N`` after
        the description (a run's ``config.toml``: reading it back gives the run's seed, see
        :func:`~.toml.read_scenario`)."""
        data = self.to_dict()
        if seed is not None:
            head = {"name": data.pop("name"), "description": data.pop("description")}
            data = {**head, "seed": int(seed), **data}
        return tomli_w.dumps(data)

    def replace_key(self, dotted: str, value: Any) -> Config:
        """A copy with one dotted key (``section.key``, or a short key) set to ``value``."""
        return self.replace_keys([(dotted, value)])

    def replace_keys(self, items: Iterable[tuple[str, Any]] | Mapping[str, Any]) -> Config:
        """A copy with every ``(dotted key, value)`` set, in order, validated once at the end.

        Setting ``robots.positions`` switches ``robots.start`` to ``"positions"`` (and
        ``robots.start = "pack"`` drops the positions) unless the other key is set too;
        choosing another stage (``controller.name``, ``field.kind``, ...) resets that stage's
        parameters to its defaults, except those set here; ``decision.probability`` is
        ``controller.probability``.
        """
        pairs = list(items.items()) if isinstance(items, Mapping) else list(items)
        data = self.to_dict(resolved=False)
        given = {canonical_key(k) for k, _ in pairs}
        for dotted, value in pairs:
            _assign(data, canonical_key(dotted), value, given)
        return Config.from_dict(data)


def canonical_key(key: str) -> str:
    """The dotted ``section.key`` a ``--set`` or sweep key stands for (short keys expanded,
    ``decision.probability`` as ``controller.probability``)."""
    key = SHORT_KEYS.get(key, key)
    return _FORMER_KEYS.get(key, key)


#: Former dotted keys and the keys they now stand for.
_FORMER_KEYS = {
    "decision.probability": "controller.probability",
    f"mission.{_LEGACY_EVERY}": "sensing.every_steps",
}


def _assign(data: dict[str, Any], dotted: str, value: Any, given: set[str]) -> None:
    parts = dotted.split(".")
    if len(parts) == 1 and parts[0] in ("name", "description"):
        data[parts[0]] = value
        return
    if len(parts) != 2 or parts[0] not in SECTIONS or not parts[1]:
        if len(parts) == 2 and parts[0] == _LEGACY:
            raise ConfigError(f"{dotted}: unknown key; allowed keys of [decision]: probability")
        raise ConfigError(
            f"{dotted}: unknown key; use section.key with section one of "
            f"{', '.join(SECTIONS)}, or one of {', '.join(SHORT_KEYS)}"
        )
    section, key = parts
    table = data.setdefault(section, {})
    cls = SECTIONS[section]
    if issubclass(cls, StageSection) and key == cls.stage_key and value != table.get(key):
        # another stage: its parameters start from its defaults, unless set here
        own = cls.allowed_keys()
        data[section] = table = {
            k: v for k, v in table.items() if k in own or f"{section}.{k}" in given
        }
    elif section == "robots" and key == "positions" and "robots.start" not in given:
        table["start"] = "positions"
    elif section == "robots" and key == "start" and value == "pack":
        if "robots.positions" not in given:
            table["positions"] = []
    if value is None:
        table.pop(key, None)
    else:
        table[key] = value
