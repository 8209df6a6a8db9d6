"""Tables of the configuration, and tables that choose a registered stage.

:class:`Section` is a frozen pydantic model that rejects unknown keys and raises one-line
:class:`~swarmcov.errors.ConfigError`. :class:`StageSection` is a table with a key naming a
stage of :mod:`swarmcov.registry` (``[controller] name``, ``[field] kind``, ...), checked
against the names registered for its kind: the table's other keys beyond its own are that
stage's parameters, validated against the registry entry's ``params`` class (a dataclass or
pydantic model whose fields have defaults, typed with the rules of :mod:`.rules`) in
:func:`validate_params`, the one place a stage's keys are checked, and kept, defaults filled in,
in ``section.params`` (read-only; also readable as attributes, ``config.navigation.w``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from functools import cache
from typing import Annotated, Any, ClassVar

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PlainValidator,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from .. import registry
from .rules import Rule, fail, format_error, show, to_config_error

__all__ = [
    "Params",
    "Section",
    "StageSection",
    "check_registered",
    "own_params",
    "param_names",
    "registered",
    "validate_params",
]


class Params(Mapping[str, Any]):
    """A read-only mapping of a stage's parameters (hashable when its values are)."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | None = None) -> None:
        self._data = dict(data or {})

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(tuple(self._data.items()))

    def __repr__(self) -> str:
        return f"Params({self._data!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Params, (self._data,))


def check_registered(kind: str, value: Any, key: str | None = None) -> str:
    """``value`` if it is a name registered in :mod:`swarmcov.registry` for ``kind``, else
    :func:`fail` listing them (``key``: the key it is the value of)."""
    names = registry.available(kind)
    if isinstance(value, str) and value in names:
        return value
    raise fail(f"must be one of {', '.join(repr(n) for n in names)}, got {show(value)}", key)


def registered(kind: str) -> Any:
    """A name registered in :mod:`swarmcov.registry` for ``kind``, checked at validation (a
    :class:`StageSection` checks its own stage key; this is for other keys naming a stage)."""

    def check(value: Any) -> str:
        return check_registered(kind, value)

    return Annotated[str, BeforeValidator(check), Rule(f"a registered {kind} name")]


@cache
def _adapter(params: type) -> TypeAdapter[Any]:
    return TypeAdapter(params)


def param_names(params: type | None) -> tuple[str, ...]:
    """The parameter names of a registry entry's ``params`` class (dataclass, model, ...)."""
    if params is None:
        return ()
    fields = getattr(params, "model_fields", None) or getattr(params, "__dataclass_fields__", None)
    if fields is None:
        fields = getattr(params, "__annotations__", {})
    return tuple(fields)


def own_params(stage: type, section: Any) -> dict[str, Any]:
    """The parameters of a configuration's ``section`` (a :class:`StageSection`) that are the
    keys of ``stage.Params``: all of them when the section chooses ``stage``, its keyword
    arguments for a ``from_config``."""
    names = param_names(getattr(stage, "Params", None))
    return {k: v for k, v in section.params.items() if k in names}


def validate_params(
    params: type | None, values: Mapping[str, Any], table: str, own: tuple[str, ...] = ()
) -> dict[str, Any]:
    """``values`` checked against the ``params`` class, defaults filled in; unknown keys and
    bad values raise :func:`fail` naming ``table.key`` (``own``: the table's other keys, listed
    as allowed)."""
    names = param_names(params)
    for key in values:
        if key not in names:
            allowed = ", ".join(sorted((*own, *names)))
            raise fail(f"unknown key; allowed keys of [{table}]: {allowed}", key)
    if params is None:
        return {}
    adapter = _adapter(params)
    try:
        instance = adapter.validate_python(dict(values))
    except ValidationError as exc:
        line = format_error(exc.errors(include_url=False)[0], params, (table,))
        raise fail(line, full=True) from None
    dumped = adapter.dump_python(instance)
    return {k: dumped[k] for k in names if k in dumped}


def _plain_data(value: Any) -> Any:
    if isinstance(value, (tuple, list)):
        return [_plain_data(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain_data(v) for k, v in value.items()}
    return value


class Section(BaseModel):
    """A table of the configuration: frozen, unknown keys rejected, errors as ConfigError."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    section: ClassVar[str] = ""

    def __init__(self, /, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise to_config_error(exc, type(self), (self.section,)) from None

    @classmethod
    def allowed_keys(cls) -> tuple[str, ...]:
        return tuple(k for k in cls.model_fields if k != "params")

    def table(self) -> dict[str, Any]:
        """The keys with a value (``None`` left out), as plain TOML-ready data, in order."""
        out: dict[str, Any] = {}
        for key in self.allowed_keys():
            value = getattr(self, key)
            if value is not None:
                out[key] = _plain_data(value)
        return out


def _to_params(value: Any) -> Params:
    if isinstance(value, Params):
        return value
    if isinstance(value, Mapping):
        return Params(value)
    raise ValueError("not a mapping")


class StageSection(Section):
    """A table whose key :attr:`stage_key` names a registered stage of kind
    :attr:`stage_kind`; the stage's parameters are the table's further keys (written after
    the table's own keys, or in the order of :attr:`key_order`)."""

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)
    stage_kind: ClassVar[str] = ""
    stage_key: ClassVar[str] = ""
    #: The order the table's keys are written in, its own and its stage's (keys not listed
    #: follow): a table whose keys moved to its stage keeps the order its files had.
    key_order: ClassVar[tuple[str, ...]] = ()
    params: Annotated[Params, PlainValidator(_to_params)] = Field(default_factory=Params)

    @classmethod
    def entry_name(cls, value: Any) -> str | None:
        """The registry name the stage key's ``value`` stands for (None: not a name)."""
        return value if isinstance(value, str) else None

    @classmethod
    def check_stage_name(cls, value: Any) -> None:
        """Refuse a stage key's ``value`` that names no registered stage (a section whose key
        has a type of its own, ``mission.strategy``, checks it there)."""
        check_registered(cls.stage_kind, value, cls.stage_key)

    @model_validator(mode="before")
    @classmethod
    def _stage_params(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        own = cls.allowed_keys()
        data = dict(data)
        given = data.pop("params", None)
        extra = {k: data.pop(k) for k in list(data) if k not in own}
        if isinstance(given, Mapping):
            extra = {**given, **extra}
        if cls.stage_key in data:
            cls.check_stage_name(data[cls.stage_key])
        name = cls.entry_name(data.get(cls.stage_key, cls.model_fields[cls.stage_key].default))
        if name is None or name not in registry.available(cls.stage_kind):
            data["params"] = Params()  # the stage key's own check reports the name
            return data
        entry = registry.get(cls.stage_kind, name)
        data["params"] = Params(validate_params(entry.params, extra, cls.section, own))
        return data

    def table(self) -> dict[str, Any]:
        out = super().table()
        out.update((k, _plain_data(v)) for k, v in self.params.items() if v is not None)
        if self.key_order:
            rank = {k: i for i, k in enumerate(self.key_order)}
            out = dict(sorted(out.items(), key=lambda kv: rank.get(kv[0], len(rank))))
        return out

    def __getattr__(self, name: str) -> Any:
        try:
            return super().__getattr__(name)  # type: ignore[misc]
        except AttributeError:
            params = self.__dict__.get("params")
            if params is not None and name in params:
                return params[name]
            raise
