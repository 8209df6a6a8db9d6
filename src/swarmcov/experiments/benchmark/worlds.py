"""Benchmark worlds drawn by ``swarmcov world random``: a ``[[worlds]]`` table with ``random``.

::

    [[worlds]]
    label = "cc"                                          # default "random"
    random = { features = 32, robots = 32, size = 1024 }  # keys of swarmcov world random
    seeds = 10                                            # seeds 0..9, or a list [0, 3, 9]
    set = { "sensing.kind" = "footprint" }                # overrides, as for any world

expands to one world per seed, labelled ``cc-s0 .. cc-s9``, each the folder
:func:`swarmcov.scenarios.random_world.random_world` draws from that seed (same seed, same
bytes). The worlds are drawn when the file is read (so a bad key or a swarm that does not fit
is refused before anything runs); their files are written by :func:`write_worlds` into
``DIR/worlds/<label>/`` beside the run outputs, and every run configuration reads its field
from there (``field.file``, an absolute path) and holds its start positions itself
(``robots.start = "positions"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...config import Config
from ...config.toml import resolve_paths
from ...errors import ConfigError
from ...scenarios.random_world import (
    CC_PEAK,
    CC_SIGMA,
    RandomWorld,
    check_parameters,
    random_world,
)

__all__ = ["RANDOM_KEYS", "WORLDS_DIR", "RandomWorldSpec", "parse_random", "write_worlds"]

#: The keys of a ``random`` table (those of ``swarmcov world random``).
RANDOM_KEYS = ("features", "robots", "size", "resolution", "sigma", "peak", "spacing")
#: The folder of a benchmark directory that holds its random worlds, one folder per label.
WORLDS_DIR = "worlds"
#: Placeholder folder of the worlds until the benchmark is given its directory.
UNPLACED = Path("/unplaced-benchmark-worlds")


@dataclass(frozen=True)
class RandomWorldSpec:
    """The parameters of :func:`~swarmcov.scenarios.random_world.random_world` but the seed."""

    features: int = 32
    robots: int = 32
    size: int = 1024
    resolution: float = 1.0
    sigma: tuple[float, float] = CC_SIGMA
    peak: tuple[float, float] = CC_PEAK
    spacing: float | None = None

    def draw(self, seed: int) -> RandomWorld:
        """The world drawn from ``seed``."""
        return random_world(
            self.features,
            self.robots,
            self.size,
            seed,
            resolution=self.resolution,
            sigma=self.sigma,
            peak=self.peak,
            spacing=self.spacing,
        )

    def table(self) -> dict[str, Any]:
        """The parameters as plain data (the manifest's ``random`` table)."""
        out: dict[str, Any] = {
            "features": self.features,
            "robots": self.robots,
            "size": self.size,
            "resolution": self.resolution,
            "sigma": list(self.sigma),
            "peak": list(self.peak),
        }
        return out if self.spacing is None else {**out, "spacing": self.spacing}


def _int(value: Any, low: int, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{where}: must be an integer >= {low}, got {value!r}")
    return value


def _positive(value: Any, where: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok or not (0 < value < math.inf):
        raise ConfigError(f"{where}: must be a number > 0, got {value!r}")
    return float(value)


def _pair(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f"{where}: must be [min, max] with 0 < min <= max, got {value!r}")
    lo, hi = (_positive(v, where) for v in value)
    if lo > hi:
        raise ConfigError(f"{where}: must be [min, max] with 0 < min <= max, got {value!r}")
    return lo, hi


def parse_random(value: Any, where: str) -> RandomWorldSpec:
    """A ``random`` table as a :class:`RandomWorldSpec`; an unknown key or a bad value raises a
    one-line ConfigError naming it (``where`` is the table's place, e.g. ``worlds[0].random``)."""
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: must be a table of {', '.join(RANDOM_KEYS)}, got {value!r}")
    for key in value:
        if key not in RANDOM_KEYS:
            raise ConfigError(f"{where}.{key}: unknown key; allowed: {', '.join(RANDOM_KEYS)}")
    kw: dict[str, Any] = {}
    if "features" in value:
        kw["features"] = _int(value["features"], 0, f"{where}.features")
    if "robots" in value:
        kw["robots"] = _int(value["robots"], 1, f"{where}.robots")
    if "size" in value:
        kw["size"] = _int(value["size"], 2, f"{where}.size")
    for key in ("resolution", "spacing"):
        if key in value:
            kw[key] = _positive(value[key], f"{where}.{key}")
    for key in ("sigma", "peak"):
        if key in value:
            kw[key] = _pair(value[key], f"{where}.{key}")
    spec = RandomWorldSpec(**kw)
    check_parameters(  # the ranges of swarmcov world random, between the keys too
        spec.features,
        spec.robots,
        spec.size,
        spec.resolution,
        spec.sigma,
        spec.peak,
        spec.spacing,
        names={k: f"{where}.{k}" for k in RANDOM_KEYS},
    )
    return spec


def world_config(world: RandomWorld, folder: Path) -> Config:
    """The run configuration of a drawn ``world`` whose files are (to be) in ``folder``: its
    scenario with ``field.file`` absolute and the start positions held in the configuration."""
    data = resolve_paths(dict(world.scenario), folder)
    robots = {k: v for k, v in data["robots"].items() if k != "positions_file"}
    robots.update(start="positions", positions=world.positions.tolist())
    return Config.from_dict({**data, "robots": robots})


def draw(spec: RandomWorldSpec, seed: int, where: str) -> RandomWorld:
    """:meth:`RandomWorldSpec.draw`, a world that cannot be drawn as a ConfigError."""
    try:
        return spec.draw(seed)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def write_worlds(worlds: list[tuple[str, RandomWorld, Path]]) -> None:
    """Write each ``(label, world, folder)`` atomically; a folder already there must hold the
    same bytes (a resumed benchmark), else a ConfigError names it."""
    from ...io import write_files

    for label, world, folder in worlds:
        files = world.files()
        if folder.is_dir() and any(folder.iterdir()):
            for name, data in files.items():
                path = folder / name
                if not path.is_file() or path.read_bytes() != data:
                    raise ConfigError(
                        f"world {label!r}: {path} is not the world the benchmark file draws; "
                        "use a new --out directory"
                    )
            continue
        if folder.is_dir():
            folder.rmdir()
        write_files(folder, files)
