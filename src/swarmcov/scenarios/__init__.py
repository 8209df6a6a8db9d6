"""Scenario presets: TOML files shipped in this folder, listed by a registry.

``load_scenario("scenario1")`` reads a preset (relative paths in it, such as a world map, name
files shipped beside it); any other argument that names an existing file
(or ends in ``.toml``) is read as a user scenario of the same schema.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from ..config import Config, read_scenario
from ..config.toml import check_regular_file, load_toml, resolve_paths
from ..errors import ConfigError

__all__ = ["list_scenarios", "load_scenario", "scenario_descriptions", "scenario_seed"]

DEFAULT_SCENARIO = "scenario1"


def _preset_files() -> dict[str, str]:
    root = resources.files(__package__)
    return {
        entry.name.removesuffix(".toml"): entry.read_text(encoding="utf-8")
        for entry in sorted(root.iterdir(), key=lambda e: e.name)
        if entry.name.endswith(".toml")
    }


def list_scenarios() -> list[str]:
    """Names of the shipped presets, sorted."""
    return sorted(_preset_files())


def scenario_descriptions() -> dict[str, str]:
    """Preset name -> one-line description."""
    return {
        name: str(tomllib.loads(text).get("description", ""))
        for name, text in _preset_files().items()
    }


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO) -> Config:
    """A preset by name, or a user TOML file by path."""
    return _load(name_or_path)[0]


def scenario_seed(name_or_path: str | Path = DEFAULT_SCENARIO) -> int | None:
    """The ``seed`` a scenario file states (a run's ``config.toml`` states the run's seed),
    None for a preset or a file without one; the file is read as :func:`load_scenario` does."""
    return _load(name_or_path)[1]


def _load(name_or_path: str | Path) -> tuple[Config, int | None]:
    """The configuration of a preset or a scenario file, and the seed the file states."""
    presets = _preset_files()
    key = str(name_or_path)
    if key in presets:
        # files a preset names (a world map) ship beside it
        data = load_toml(presets[key], f"preset {key}")
        folder = Path(str(resources.files(__package__)))
        return Config.from_dict(resolve_paths(data, folder)), None
    path = check_regular_file(key, "scenario file", "scenario")
    if path.is_dir():
        raise ConfigError(f"scenario: {key} is a directory, not a scenario file")
    if path.is_file() or key.endswith(".toml") or "/" in key:
        if not path.is_file():
            raise ConfigError(f"scenario: file {key} does not exist")
        return read_scenario(path)
    raise ConfigError(
        f"scenario: unknown scenario {key!r}; presets: {', '.join(sorted(presets))}, "
        "or a path to a .toml file"
    )
