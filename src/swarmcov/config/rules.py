"""Building blocks of the configuration schema: constrained value types and the formatting of
validation errors into one line ``section.key: <rule>, got <value>``.

Each annotated type carries a :class:`Rule`, the allowed values in words; whatever check fails
on a key, the message states that rule, so a key's message is written once, next to its type.
A ``Literal[...]`` of strings is its own rule (``one of 'a', 'b'``). A check that needs its own
words (a cross-key rule, a registry name) raises :func:`fail`.

The types are module-level aliases (``Count``, ``Natural``, ``PositiveFloat``, ``Text``, ...),
so that a parameter model of a stage declares its keys with them as plain annotations, and the
same rule checks a key of a scenario file and an argument given from Python
(:func:`check_arguments`).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import (
    Annotated,
    Any,
    Literal,
    TypeVar,
    cast,
    get_args,
    get_origin,
    get_type_hints,
)

import numpy as np
from pydantic import BaseModel, BeforeValidator, Field, TypeAdapter, ValidationError
from pydantic_core import PydanticCustomError

from ..errors import ConfigError

__all__ = [
    "Rule",
    "fail",
    "format_error",
    "to_config_error",
    "check_arguments",
    "show",
    "PositiveFloat",
    "NonNegativeFloat",
    "FiniteFloat",
    "Count",
    "Natural",
    "HorizonSeconds",
    "Text",
    "Rows2",
    "Rows3Obstacles",
    "Rows3Bumps",
    "Rows4Rectangles",
    "Rows5Walls",
    "Point2",
    "Domain",
    "integer",
    "choice",
    "rows",
    "point",
    "text",
]

_MAX_SHOWN = 120  # characters of an offending value quoted in a message


class Rule:
    """Field metadata: the allowed values in words, e.g. ``"a finite number > 0"``."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"Rule({self.text!r})"


def show(value: Any) -> str:
    """``repr(value)``, shortened to one readable piece of a message."""
    r = repr(value)
    return r if len(r) <= _MAX_SHOWN else r[: _MAX_SHOWN - 5] + " ...]"


def fail(message: str, key: str | None = None, *, full: bool = False) -> PydanticCustomError:
    """An error to raise inside a validator.

    ``message`` follows the key path (``"must be >= navigation.dt (0.05), got 0.01"``); ``key``
    names the offending key relative to the model being validated (default: the location
    pydantic reports). ``full=True``: ``message`` is a complete line already (from
    :class:`ConfigError`) and is passed on unchanged.
    """
    ctx = {"text": message, "key": key or "", "full": full}
    return PydanticCustomError("swarmcov", "{text}", ctx)


# ------------------------------------------------------------------------------ conversions
def _plain(value: Any) -> Any:
    """numpy scalars and arrays as Python values (``np.float64(1)`` -> ``1.0``)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _number(value: Any) -> Any:
    value = _plain(value)
    if isinstance(value, (bool, str, bytes)):
        raise ValueError("not a number")  # (pydantic would read "0.3" as 0.3)
    return value


def _integral(value: Any) -> Any:
    value = _plain(value)
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _float_rows(width: int) -> Callable[[Any], tuple[tuple[float, ...], ...]]:
    def convert(value: Any) -> tuple[tuple[float, ...], ...]:
        value = _plain(value)
        if isinstance(value, (str, bytes, dict)) or _has_bool(value):
            raise ValueError("not a list of numbers")
        arr = np.asarray(value, dtype=float)  # ValueError/TypeError -> the rule
        if arr.size == 0:
            return ()
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError("wrong shape")
        if not np.all(np.isfinite(arr)):
            raise fail(f"values must be finite, got {show(value)}")
        return tuple(tuple(float(x) for x in row) for row in arr)

    return convert


def _float_point(width: int) -> Callable[[Any], tuple[float, ...]]:
    convert_rows = _float_rows(width)

    def convert(value: Any) -> tuple[float, ...]:
        value = _plain(value)
        if not isinstance(value, (list, tuple)):
            raise ValueError("not a list")
        out = convert_rows([value])
        if not out:
            raise ValueError("empty")
        return out[0]

    return convert


def _has_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


def _string(value: Any) -> Any:
    if not isinstance(value, str):
        raise ValueError("not a string")
    return value


# ---------------------------------------------------------------------------- value types
PositiveFloat = Annotated[
    float,
    BeforeValidator(_number),
    Field(gt=0, allow_inf_nan=False),
    Rule("a finite number > 0"),
]
NonNegativeFloat = Annotated[
    float,
    BeforeValidator(_number),
    Field(ge=0, allow_inf_nan=False),
    Rule("a finite number >= 0"),
]
FiniteFloat = Annotated[
    float, BeforeValidator(_number), Field(allow_inf_nan=False), Rule("a finite number")
]


Count = Annotated[
    int, BeforeValidator(_integral), Field(strict=True, ge=1), Rule("an integer >= 1")
]
"""An integer >= 1 (an integral float such as ``3.0`` is taken as ``3``)."""
Natural = Annotated[
    int, BeforeValidator(_integral), Field(strict=True, ge=0), Rule("an integer >= 0")
]
"""An integer >= 0 (an integral float is taken as its integer)."""


def integer(minimum: int) -> Any:
    """An integer ``>= minimum`` (an integral float such as ``3.0`` is taken as ``3``); the
    schema's own keys use :data:`Count` and :data:`Natural`, which type checkers read as
    types."""
    return Annotated[
        int,
        BeforeValidator(_integral),
        Field(strict=True, ge=minimum),
        Rule(f"an integer >= {minimum}"),
    ]


def choice(*allowed: str) -> Any:
    """One of the strings ``allowed``; the schema's own keys are ``Literal[...]``, which type
    checkers read as types and whose rule is the same (``one of 'a', 'b'``)."""
    words = ", ".join(repr(a) for a in allowed)

    def check(value: Any) -> str:
        if not isinstance(value, str) or value not in allowed:
            raise ValueError("not allowed")
        return value

    return Annotated[str, BeforeValidator(check), Rule(f"one of {words}")]


def rows(width: int, what: str) -> Any:
    """A list of ``width``-number rows, as a tuple of tuples of floats (finite)."""
    return Annotated[
        tuple[tuple[float, ...], ...],
        BeforeValidator(_float_rows(width)),
        Rule(f"a list of {what}"),
    ]


def point(width: int, what: str) -> Any:
    """One row of ``width`` finite numbers, as a tuple of floats."""
    return Annotated[tuple[float, ...], BeforeValidator(_float_point(width)), Rule(what)]


# the same as module-level aliases, so that type checkers read them as types
Rows2 = Annotated[
    tuple[tuple[float, ...], ...], BeforeValidator(_float_rows(2)), Rule("a list of [x, y]")
]
Rows3Obstacles = Annotated[
    tuple[tuple[float, ...], ...],
    BeforeValidator(_float_rows(3)),
    Rule("a list of [x, y, radius]"),
]
Rows3Bumps = Annotated[
    tuple[tuple[float, ...], ...],
    BeforeValidator(_float_rows(3)),
    Rule("a list of [x, y, weight]"),
]
Rows4Rectangles = Annotated[
    tuple[tuple[float, ...], ...],
    BeforeValidator(_float_rows(4)),
    Rule("a list of [xmin, ymin, xmax, ymax]"),
]
Rows5Walls = Annotated[
    tuple[tuple[float, ...], ...],
    BeforeValidator(_float_rows(5)),
    Rule("a list of [x0, y0, x1, y1, width]"),
]
Point2 = Annotated[tuple[float, ...], BeforeValidator(_float_point(2)), Rule("[x, y]")]
Domain = Annotated[
    tuple[float, ...], BeforeValidator(_float_point(4)), Rule("[xmin, xmax, ymin, ymax]")
]


def _horizon(value: Any) -> Any:
    value = _plain(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("not a number")
    return value


HorizonSeconds = Annotated[
    float, BeforeValidator(_horizon), Field(gt=0), Rule("a number > 0 (seconds), or inf")
]
"""A time horizon in seconds: a number > 0, or ``inf`` (no horizon)."""

Text = Annotated[str, BeforeValidator(_string), Rule("a string")]
text = Text  # its former name


# ------------------------------------------------------------------------------- messages
def _path(parts: Iterable[Any]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p != "":
            out += f".{p}" if out else str(p)
    return out


def _walk(model: type | None, loc: tuple[Any, ...]) -> tuple[Any, type | None, int]:
    """The field info of the deepest model field on ``loc``, the model holding it, and the
    number of ``loc`` items up to and including that field."""
    info, owner, depth = None, None, 0
    current = model
    items: type | None = None  # the model of a list of models' items
    for i, part in enumerate(loc):
        if isinstance(part, int) and items is not None:  # an item of a list of models
            current, items = items, None
            continue
        fields = getattr(current, "model_fields", None) if isinstance(current, type) else None
        if not isinstance(part, str) or not fields or part not in fields:
            break
        info, owner, depth = fields[part], current, i + 1
        ann = info.annotation
        current = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
        args = [a for a in get_args(ann) if isinstance(a, type) and issubclass(a, BaseModel)]
        items = args[0] if current is None and len(args) == 1 else None
    return info, owner, depth


def _model_at(model: type | None, loc: tuple[Any, ...]) -> type | None:
    """The model class found by following the fields ``loc`` from ``model``."""
    current = model
    for part in loc:
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            return None
        ann = fields[part].annotation
        current = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return current


def _allowed_keys(owner: type | None) -> list[str]:
    keys = getattr(owner, "allowed_keys", None)
    if callable(keys):
        return list(keys())
    return list(getattr(owner, "model_fields", {}))


def _literal_rule(annotation: Any) -> Rule | None:
    """``one of 'a', 'b'`` for ``Literal["a", "b"]`` (also inside ``Optional``)."""
    for ann in (annotation, *get_args(annotation)):
        if get_origin(ann) is Literal:
            return Rule(f"one of {', '.join(repr(a) for a in get_args(ann))}")
    return None


def annotation_rule(annotation: Any) -> Rule | None:
    """The :class:`Rule` of a type (``Annotated[..., Rule]``, also inside ``Optional``), or of
    a ``Literal``; ``None`` for a type without one."""
    for ann in (annotation, *get_args(annotation)):
        for meta in getattr(ann, "__metadata__", ()):
            if isinstance(meta, Rule):
                return meta
    return _literal_rule(annotation)


def _dataclass_rule(model: type | None, loc: tuple[Any, ...]) -> Rule | None:
    """The rule of field ``loc[0]`` of a (standard library) dataclass ``model``."""
    if not (dataclasses.is_dataclass(model) and loc and isinstance(loc[0], str)):
        return None
    hints = get_type_hints(model, include_extras=True)
    return annotation_rule(hints[loc[0]]) if loc[0] in hints else None


def _rule_of(info: Any) -> Rule | None:
    """The :class:`Rule` of a field, also inside ``Optional[Annotated[..., Rule]]``, or the
    rule of a ``Literal``."""
    if info is None:
        return None
    found = [m for m in info.metadata if isinstance(m, Rule)]
    for arg in get_args(info.annotation):
        found += [m for m in getattr(arg, "__metadata__", ()) if isinstance(m, Rule)]
    return found[0] if found else _literal_rule(info.annotation)


def format_error(error: Mapping[str, Any], model: type | None, prefix: tuple[Any, ...] = ()) -> str:
    """One line for one pydantic error dict (of ``ValidationError.errors()``), key paths from
    ``model``'s fields."""
    loc = tuple(error.get("loc", ()))
    kind, ctx = error.get("type", ""), error.get("ctx") or {}
    value = error.get("input")
    if isinstance(ctx.get("error"), ConfigError):  # a section's own message, path included
        return str(ctx["error"])
    if kind == "swarmcov":
        if ctx.get("full"):
            return str(ctx["text"])
        extra = tuple(str(ctx["key"]).split(".")) if ctx.get("key") else ()
        return f"{_path(prefix + loc + extra)}: {ctx['text']}"
    path = _path(prefix + loc) or "configuration"
    if kind == "extra_forbidden":
        allowed = _allowed_keys(_model_at(model, loc[:-1]))
        if len(loc) == 1 and not prefix:
            return f"{path}: unknown table or key; allowed: {', '.join(allowed)}"
        table = _path(prefix + loc[:-1])
        return f"{path}: unknown key; allowed keys of [{table}]: {', '.join(sorted(allowed))}"
    if kind in ("model_type", "model_attributes_type", "dict_type", "dataclass_type"):
        return f"{path}: must be a table of keys, got {show(value)}"
    if kind == "missing":
        return f"{path}: required"
    info, _, depth = _walk(model, loc)
    rule = _rule_of(info)
    if rule is None and (rule := _dataclass_rule(model, loc)) is not None:
        depth = 1
    if rule is not None:
        return f"{_path(prefix + loc[:depth])}: must be {rule.text}, got {show(value)}"
    msg = str(error.get("msg", "is invalid"))
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    msg = msg.replace("Input should be", "must be", 1)
    return f"{path}: {msg}, got {show(value)}"


def to_config_error(
    exc: ValidationError, model: type | None, prefix: tuple[Any, ...] = ()
) -> ConfigError:
    """The first error of ``exc`` as a one-line :class:`ConfigError`."""
    errors = exc.errors(include_url=False)
    return ConfigError(format_error(errors[0], model, prefix) if errors else str(exc))


# ------------------------------------------------------------------- arguments from Python
_ADAPTERS: dict[int, tuple[Any, TypeAdapter[Any]]] = {}
F = TypeVar("F", bound=Callable[..., Any])


def check_value(
    annotation: Any, value: Any, where: str, error: type[Exception] = ValueError
) -> Any:
    """``value`` checked against the rule of ``annotation`` (a type of this module, a
    ``Literal``, either ``| None``) and converted as a key of a scenario file would be
    (``np.float64(2)`` -> ``2.0``); a bad value raises ``error`` with one line
    ``where: must be <rule>, got <value>``."""
    kept = _ADAPTERS.get(id(annotation))
    if kept is None or kept[0] is not annotation:
        kept = _ADAPTERS[id(annotation)] = (annotation, TypeAdapter(annotation))
    try:
        return kept[1].validate_python(value)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        ctx = err.get("ctx") or {}
        if err.get("type") == "swarmcov" and not ctx.get("key"):
            raise error(f"{where}: {ctx['text']}") from None
        rule = annotation_rule(annotation)
        what = rule.text if rule is not None else str(err.get("msg", "valid"))
        raise error(f"{where}: must be {what}, got {show(value)}") from None


def check_arguments(func: F) -> F:
    """Decorate a stage's ``__init__`` (or any function): every argument given for a parameter
    annotated with a type of this module (or a ``Literal``) is checked against its rule, as the
    key of a scenario file it stands for is, and arrives converted; a bad one raises
    ``ValueError`` (a caller's error, see :mod:`swarmcov.errors`) with one line
    ``Class: name: must be <rule>, got <value>``. Defaults are not checked."""
    signature = inspect.signature(func)
    owner = func.__qualname__.split(".")[0]
    checked: dict[str, Any] | None = None  # the annotated parameters, read at the first call

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        nonlocal checked
        if checked is None:
            hints = get_type_hints(func, include_extras=True)
            checked = {k: a for k, a in hints.items() if k != "return" and annotation_rule(a)}
        bound = signature.bind(*args, **kwargs)
        for name, value in bound.arguments.items():
            if name in checked:
                bound.arguments[name] = check_value(checked[name], value, f"{owner}: {name}")
        return func(*bound.args, **bound.kwargs)

    return cast(F, wrapper)
