"""Reading configurations: TOML text and files, ``--set`` values and overrides."""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .model import Config
from .schema import PATH_KEYS

__all__ = [
    "parse_toml",
    "read_scenario",
    "read_toml",
    "resolve_key_paths",
    "resolve_path_value",
    "resolve_paths",
    "read_text",
    "check_regular_file",
    "load_toml",
    "parse_value",
    "apply_overrides",
]


_SPECIAL = (
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def check_regular_file(path: str | Path, what: str = "file", where: str = "") -> Path:
    """``path``, unless it names something that is neither a regular file nor a directory (a
    FIFO, which would block the read forever, ``/dev/zero``, which never ends, a device or a
    socket): then a one-line ConfigError ``[WHERE: ]PATH: is a named pipe (FIFO), not a
    WHAT; give a regular file``. A missing path or a directory passes (the caller says what
    it needs); a symbolic link is judged by its target. Stat never blocks, so it is safe on
    a FIFO."""
    p = Path(path)
    try:
        mode = os.stat(p).st_mode
    except (OSError, ValueError):
        return p
    for test, kind in _SPECIAL:
        if test(mode):
            prefix = f"{where}: " if where else ""
            raise ConfigError(f"{prefix}{p}: is {kind}, not a {what}; give a regular file")
    return p


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; a missing, unreadable, binary or non-UTF-8 file (UTF-16, ...),
    a directory or a special file (:func:`check_regular_file`) raises a one-line ConfigError
    naming ``what`` (e.g. ``"scenario file"``)."""
    p = check_regular_file(path, what)
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory, not a {what}")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{p}: {what} is not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}); "
            "save it as UTF-8"
        ) from None
    if "\x00" in text:
        raise ConfigError(f"{p}: {what} is not text (it contains NUL bytes); save it as UTF-8")
    return text.removeprefix("\ufeff")


def load_toml(text: str, source: str = "<string>") -> dict[str, Any]:
    """TOML text as plain data; a syntax error names the source."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: malformed TOML: {exc}") from None


def _split_seed(data: dict[str, Any], source: str) -> tuple[dict[str, Any], int | None]:
    """``data`` without its top-level ``seed`` (a run's ``config.toml`` states the run's seed),
    and the seed (None when there is none)."""
    if "seed" not in data:
        return data, None
    from ..seeds import check_seed

    data = dict(data)
    return data, check_seed(data.pop("seed"), f"{source}: seed")


def parse_toml(text: str, source: str = "<string>") -> Config:
    """Parse TOML text into a :class:`Config`; syntax errors name the source. A top-level
    ``seed`` is checked and left out (see :func:`read_scenario`)."""
    return Config.from_dict(_split_seed(load_toml(text, source), source)[0])


def resolve_path_value(folder: str | Path | None, value: Any) -> Any:
    """A file path ``value`` joined to ``folder`` (None: the current directory) and made
    absolute when it is relative (``~`` expanded); anything but a non-empty string is returned
    as it is. The current directory is only asked for when a path is relative."""
    if not isinstance(value, str) or not value:
        return value
    path = Path(value).expanduser()
    if path.is_absolute():
        return str(path)
    return os.path.abspath(path if folder is None else Path(folder) / path)


def resolve_paths(data: dict[str, Any], folder: str | Path | None) -> dict[str, Any]:
    """``data`` with every relative path of :data:`~swarmcov.config.schema.PATH_KEYS`
    (``world.map``, ``field.file``, ``robots.positions_file``) joined to ``folder`` (None:
    the current directory) and made absolute."""
    out = dict(data)
    for section, key in PATH_KEYS:
        table = out.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str):
            out[section] = {**table, key: resolve_path_value(folder, table[key])}
    return out


def resolve_key_paths(
    pairs: list[tuple[str, Any]], folder: str | Path | None
) -> list[tuple[str, Any]]:
    """``(dotted key, value)`` pairs (canonical keys, as a sweep or benchmark file's ``set``
    and ``grid``) with the relative path of each key naming a file (``world.map``,
    ``field.file``, ``robots.positions_file``) joined to ``folder``; unchanged without one."""
    if folder is None:
        return list(pairs)
    files = {f"{section}.{key}" for section, key in PATH_KEYS}
    return [(k, resolve_path_value(folder, v) if k in files else v) for k, v in pairs]


def read_scenario(path: str | Path) -> tuple[Config, int | None]:
    """Read a scenario file (UTF-8 TOML) into a :class:`Config` and its ``seed``: the seed
    ``swarmcov run FILE`` uses when ``--seed`` is not given (a run's ``config.toml`` states
    the run's seed), None when the file has none. Relative paths in it (``world.map``,
    ``field.file``, ``robots.positions_file``) are read against the file's folder and stored
    absolute."""
    p = Path(path)
    source = str(p)
    data, seed = _split_seed(load_toml(read_text(p, "scenario file"), source), source)
    return Config.from_dict(resolve_paths(data, p.parent)), seed


def read_toml(path: str | Path) -> Config:
    """The configuration of :func:`read_scenario` (its seed left out)."""
    return read_scenario(path)[0]


def parse_value(text: str) -> Any:
    """Read a ``--set`` value as TOML (number, bool, string, array); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(config: Config, assignments: list[str] | tuple[str, ...]) -> Config:
    """Apply ``section.key=value`` strings in order, validated together at the end (so
    ``robots.count=3`` and ``robots.positions=[...]`` may be given in either order)."""
    pairs: list[tuple[str, Any]] = []
    for item in assignments:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: must be section.key=value")
        key, _, raw = item.partition("=")
        pairs.append((key.strip(), parse_value(raw.strip())))
    return config.replace_keys(pairs) if pairs else config
