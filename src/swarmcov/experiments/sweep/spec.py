"""Sweep files: a scenario, fixed overrides, a parameter grid and seeds, expanded into runs.

A sweep file is TOML::

    scenario = "scenario3"      # a preset, or a scenario file relative to the sweep file
    seeds = 10                  # seeds 0..9, or an explicit list [1, 5, 7]
    [set]                       # fixed overrides (optional)
    iterations = 60
    "navigation.timeout" = 2.0  # dotted keys quoted, or written as navigation.timeout = 2.0
    [grid]                      # key -> list of values; the runs are the full cross product
    robots = [3, 6, 9, 12, 16]
    strategy = [1, 2]

Keys are those of ``swarmcov run --set`` (``section.key``) and the short keys of
:data:`swarmcov.config.SHORT_KEYS`. Every run's configuration is built and validated when the
file is read, stage names against the registry and the memory it needs against the limit of
:func:`swarmcov.config.check_resources`, so an invalid sweep fails before anything is started.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...config import SHORT_KEYS, Config, check_regular_file, check_resources, read_text
from ...config import canonical_key as config_canonical_key
from ...config.schema import SECTIONS, check_section_key
from ...config.toml import resolve_key_paths
from ...errors import ConfigError
from ...scenarios import list_scenarios, load_scenario
from ...seeds import SEED_RANGE, is_seed

__all__ = [
    "MAX_RUNS",
    "Sweep",
    "RunSpec",
    "load_sweep",
    "parse_sweep",
    "run_id",
    "canonical_key",
]

_TOP_KEYS = ("scenario", "seeds", "set", "grid", "description")
RUN_ID_LENGTH = 16  # hex digits of sha256: 64 bits, collisions negligible for any sweep size
#: Most runs one sweep may have (seeds times grid combinations), checked before expanding.
MAX_RUNS = 100_000


def canonical_key(key: str) -> str:
    """The dotted ``section.key`` a sweep or ``--set`` key stands for (short keys expanded,
    ``decision.probability`` as ``controller.probability``)."""
    return config_canonical_key(key)


def run_id(config: Config, seed: int) -> str:
    """Stable identifier of a run: sha256 of the resolved configuration TOML and the seed.

    Equal configurations (however they were written) and seeds give equal ids, so a run done by
    any sweep is recognised by any other.
    """
    return _hash(config.to_toml(), seed)


def _hash(config_toml: str, seed: int) -> str:
    text = f"{config_toml}\n# seed\n{int(seed)}\n"
    return hashlib.sha256(text.encode()).hexdigest()[:RUN_ID_LENGTH]


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, the resolved configuration, the seed and the swept values
    (canonical dotted key -> value as written in the sweep file)."""

    run_id: str
    config: Config
    seed: int
    params: tuple[tuple[str, Any], ...]

    def param_dict(self) -> dict[str, Any]:
        return dict(self.params)


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file. ``grid`` keys and ``fixed`` keys are canonical dotted keys."""

    scenario: str
    base: Config
    fixed: tuple[tuple[str, Any], ...]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    seeds: tuple[int, ...]
    description: str = ""
    source: str = "<string>"

    @property
    def swept_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.grid)

    @property
    def size(self) -> int:
        n = len(self.seeds)
        for _, values in self.grid:
            n *= len(values)
        return n

    def runs(self) -> list[RunSpec]:
        """The full cross product, grid keys in file order then seeds, each config validated."""
        keys = self.swept_keys
        out: list[RunSpec] = []
        seen: dict[str, RunSpec] = {}
        for combo in itertools.product(*(values for _, values in self.grid)):
            params = tuple(zip(keys, combo, strict=True))
            try:  # the combination's keys together (e.g. robots.count with robots.positions)
                config = self.base.replace_keys(params)
            except ConfigError as exc:
                raise ConfigError(f"{self.source}: grid {_show_params(params)}: {exc}") from None
            try:
                toml = config.to_toml()
                check_resources(config)
            except ConfigError as exc:
                raise ConfigError(f"{self.source}: grid {_show_params(params)}: {exc}") from None
            for seed in self.seeds:
                spec = RunSpec(_hash(toml, seed), config, seed, params)
                if spec.run_id in seen:
                    other = dict(seen[spec.run_id].params)
                    raise ConfigError(
                        f"{self.source}: grid values {dict(params)} and {other} give the same "
                        "configuration; remove one"
                    )
                seen[spec.run_id] = spec
                out.append(spec)
        return out

    def manifest(self) -> dict[str, Any]:
        """Plain data describing the sweep (written as ``sweep.json`` next to the results)."""
        return {
            "source": self.source,
            "scenario": self.scenario,
            "description": self.description,
            "set": {k: _json_value(v) for k, v in self.fixed},
            "grid": {k: [_json_value(x) for x in v] for k, v in self.grid},
            "swept_keys": list(self.swept_keys),
            "seeds": list(self.seeds),
            "runs": self.size,
        }


def _json_value(value: Any) -> Any:
    """``value`` for ``sweep.json``: a non-finite float (``inf`` is a valid horizon) as its
    TOML spelling, which JSON has no number for."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # "inf", "-inf", "nan"
    if isinstance(value, (list, tuple)):
        return [_json_value(x) for x in value]
    return value


def _show_params(params: tuple[tuple[str, Any], ...]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in params) or "(no grid)"


def _flatten(table: dict[str, Any], where: str, prefix: str = "") -> list[tuple[str, Any]]:
    """``{"navigation": {"timeout": 1}}`` and ``{"navigation.timeout": 1}`` -> one dotted key.

    Configuration values are never tables, so a nested table is always a dotted key.
    """
    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        full = f"{prefix}{key}"
        if isinstance(value, dict):
            if not value:
                raise ConfigError(f"{where}.{full}: empty table; expected key = value")
            out.extend(_flatten(value, where, prefix=f"{full}."))
        else:
            out.append((full, value))
    return out


def _check_key(key: str, where: str) -> str:
    """The canonical dotted key, or a ConfigError naming the unknown key and what is allowed.

    A ``[controller]`` key other than ``name`` is a parameter of the chosen controller; it is
    checked when the run's configuration is validated."""
    dotted = canonical_key(key)
    if dotted in ("name", "description"):
        return dotted
    section, _, name = dotted.partition(".")
    if section not in SECTIONS or not name or "." in name:
        raise ConfigError(
            f"{where}: unknown key; use section.key with section one of {', '.join(SECTIONS)}, "
            f"or one of {', '.join(SHORT_KEYS)}"
        )
    check_section_key(section, name, where)
    return dotted


def _check_size(runs: int, where: str) -> None:
    if runs > MAX_RUNS:
        raise ConfigError(
            f"{where}: {runs} runs exceed the limit of {MAX_RUNS} runs per sweep; "
            "split it into several sweeps"
        )


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, bool):
        raise ConfigError(
            f"{where}: must be a count >= 1 or a list of seeds ({SEED_RANGE}), got {value!r}"
        )
    if isinstance(value, int):
        if value < 1:
            raise ConfigError(f"{where}: a count must be >= 1, got {value}")
        _check_size(value, where)
        return tuple(range(value))
    if isinstance(value, list) and value:
        _check_size(len(value), where)
        bad = [s for s in value if not is_seed(s)]
        if bad:
            raise ConfigError(f"{where}: each seed must be {SEED_RANGE}, got {bad[0]!r}")
        if len(set(value)) != len(value):
            dup = next(s for s in value if value.count(s) > 1)
            raise ConfigError(f"{where}: seed {dup} is listed twice")
        return tuple(value)
    raise ConfigError(
        f"{where}: must be a count >= 1 or a non-empty list of seeds ({SEED_RANGE}), got {value!r}"
    )


def _value_key(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def _resolve_scenario(name: Any, base_dir: Path | None, where: str) -> Config:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: must be a preset name or a path to a .toml file")
    if name in list_scenarios():
        return load_scenario(name)
    path = Path(name)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    check_regular_file(path, "scenario file", where)
    if path.is_dir():
        raise ConfigError(f"{where}: {path} is a directory, not a scenario file")
    if path.is_file() or name.endswith(".toml") or "/" in name:
        if not path.is_file():
            raise ConfigError(f"{where}: file {path} does not exist")
        return load_scenario(str(path))
    return load_scenario(name)  # raises the "unknown scenario" error listing the presets


def parse_sweep(
    text: str, *, base_dir: str | Path | None = None, source: str = "<string>"
) -> Sweep:
    """Parse a sweep file's text; ``base_dir`` resolves a relative scenario path."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: malformed TOML: {exc}") from None
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(f"{source}: {key}: unknown key; allowed: {', '.join(_TOP_KEYS)}")
    if "scenario" not in data:
        raise ConfigError(f"{source}: scenario: required (a preset name or a scenario file)")
    if "seeds" not in data:
        raise ConfigError(f"{source}: seeds: required (a count, or a list of seeds)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{source}: description: must be a string, got {description!r}")
    base_path = Path(base_dir) if base_dir is not None else None
    config = _resolve_scenario(data["scenario"], base_path, f"{source}: scenario")
    seeds = _seeds(data["seeds"], f"{source}: seeds")

    tables: dict[str, list[tuple[str, Any]]] = {}
    for name in ("set", "grid"):
        table = data.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {name}: must be a table, got {table!r}")
        tables[name] = _flatten(table, f"{source}: {name}")

    owner: dict[str, str] = {}
    fixed: list[tuple[str, Any]] = []
    for key, value in tables["set"]:
        dotted = _check_key(key, f"{source}: set.{key}")
        if dotted in owner:
            raise ConfigError(f"{source}: set.{key}: {dotted} is already set as {owner[dotted]}")
        owner[dotted] = f"set.{key}"
        fixed.extend(resolve_key_paths([(dotted, value)], base_path))
    try:  # together, so that keys that depend on each other may come in any order
        config = config.replace_keys(fixed)
    except ConfigError as exc:
        raise ConfigError(f"{source}: set: {exc}") from None

    grid: list[tuple[str, tuple[Any, ...]]] = []
    size = len(seeds)  # runs so far: the product of the lengths, known before any expansion
    for key, values in tables["grid"]:
        where = f"{source}: grid.{key}"
        dotted = _check_key(key, where)
        if dotted in owner:
            raise ConfigError(f"{where}: {dotted} is already given as {owner[dotted]}")
        owner[dotted] = f"grid.{key}"
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}: must be a non-empty list of values, got {values!r}")
        size *= len(values)
        _check_size(size, f"{source}: {len(seeds)} seeds x grid up to {key}")
        keys = [_value_key(v) for v in values]
        if len(set(keys)) != len(keys):
            dup = next(v for v, k in zip(values, keys, strict=True) if keys.count(k) > 1)
            raise ConfigError(f"{where}: value {dup!r} is listed twice")
        values = [v for _, v in resolve_key_paths([(dotted, v) for v in values], base_path)]
        for value in values:
            try:
                config.replace_key(dotted, value)
            except ConfigError as exc:
                raise ConfigError(f"{where}: value {value!r}: {exc}") from None
        grid.append((dotted, tuple(values)))

    sweep = Sweep(
        scenario=str(data["scenario"]),
        base=config,
        fixed=tuple(fixed),
        grid=tuple(grid),
        seeds=seeds,
        description=description,
        source=source,
    )
    sweep.runs()  # every combination must be a valid configuration
    return sweep


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; a relative scenario path is relative to the file."""
    p = Path(path)
    text = read_text(p, "sweep file")
    return parse_sweep(text, base_dir=p.absolute().parent, source=str(p))
