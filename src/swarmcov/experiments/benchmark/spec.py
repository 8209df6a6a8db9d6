"""Benchmark files: worlds x controllers x seeds, and the mission times at which costs are read.

A benchmark file is TOML::

    description = "..."
    seeds = 5                          # seeds 0..4, or an explicit list [0, 3, 9]
    marks = [5.0, 15.0, 30.0]          # mission times (s) at which the cost is reported
    curve_step = 1.0                   # spacing (s) of the cost curves (optional, default 1)
    [set]                              # overrides applied to every run (optional)
    "mission.time_limit_s" = 30.0
    strategy = "replan"

    [[worlds]]                         # one table per world
    label = "s1-n8"                    # optional, default: the scenario
    scenario = "scenario1"             # a preset, or a scenario file relative to this file
    set = { robots = 8 }               # overrides of this world (optional)

    [[worlds]]                         # or worlds drawn by swarmcov world random (.worlds)
    label = "cc"                       # optional, default "random": worlds cc-s0 .. cc-s9
    random = { features = 32, robots = 32, size = 1024 }
    seeds = 10                         # the worlds' seeds: a count or a list

    [[controllers]]                    # one table per controller
    name = "ucb"                       # a registered controller
    label = "ucb-2"                    # optional, default: the name
    beta = 2.0                         # any other key is a parameter of the controller
    set = { strategy = 1 }             # overrides of this controller's runs (optional)

Each run's configuration is the world's scenario, then the file's ``[set]``, then the world's
``set``, then ``controller.name`` with the controller's parameters, then the controller's
``set``; keys are those of ``swarmcov run --set``. Every configuration is built and validated
when the file is read. Random worlds read their field from ``DIR/worlds/<label>/``: a benchmark
holding them is placed with :meth:`Benchmark.with_world_root` (``run_benchmark`` does it) and
their files written by :meth:`Benchmark.write_worlds` before it runs.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from ...config import Config, canonical_key, check_resources
from ...config.toml import resolve_key_paths
from ...errors import ConfigError
from ...io import check_distinct_names, safe_name
from ...scenarios import list_scenarios, load_scenario
from ...seeds import SEED_RANGE, is_seed
from ..sweep.spec import RunSpec, Sweep, _check_size, run_id
from .worlds import UNPLACED, RandomWorldSpec, draw, parse_random, world_config, write_worlds

__all__ = [
    "Benchmark",
    "BenchmarkSweep",
    "MAX_CURVE_POINTS",
    "MAX_MARKS",
    "ControllerEntry",
    "WorldEntry",
    "list_presets",
    "load_benchmark",
    "parse_benchmark",
]

_TOP_KEYS = ("description", "seeds", "marks", "curve_step", "set", "worlds", "controllers")
#: The most points of a run's cost curve (``0, curve_step, ...`` up to the last mark): each is a
#: coverage cost computed when the results are read, and a row of ``curves.parquet``.
MAX_CURVE_POINTS = 10_000
#: The most time marks (each a column of the tables and a coverage cost a run).
MAX_MARKS = 1_000
#: Memory a point of a cost curve takes while the tables are made (a row of six columns).
CURVE_BYTES_PER_POINT = 64
_WORLD_KEYS = ("label", "scenario", "random", "seeds", "set")
_PRESETS = "presets"


@dataclass(frozen=True)
class WorldEntry:
    """One world: its ``label``, the ``scenario`` as written (``"random"`` for a drawn world)
    and its ``config`` (scenario, the file's ``[set]`` and the world's ``set``); a drawn world
    also has its ``random`` parameters, its ``world_seed`` and the ``drawn`` world."""

    label: str
    scenario: str
    config: Config
    overrides: tuple[tuple[str, Any], ...] = ()
    random: RandomWorldSpec | None = None
    world_seed: int | None = None
    drawn: Any = None  # swarmcov.scenarios.random_world.RandomWorld

    def placed(self, root: Path, fixed: tuple[tuple[str, Any], ...]) -> WorldEntry:
        """A drawn world with its files in ``root / safe_name(label)`` (others unchanged)."""
        if self.drawn is None:
            return self
        config = _apply(world_config(self.drawn, root / safe_name(self.label)), fixed, "set")
        return replace(self, config=_apply(config, self.overrides, f"world {self.label!r}"))


@dataclass(frozen=True)
class ControllerEntry:
    """One controller: its ``label``, the registered ``name``, its ``params`` and its
    ``overrides`` (the ``set`` table), as written."""

    label: str
    name: str
    params: tuple[tuple[str, Any], ...] = ()
    overrides: tuple[tuple[str, Any], ...] = ()

    def apply(self, config: Config) -> Config:
        """``config`` with this controller, its parameters and its overrides."""
        keys = [("controller.name", self.name)]
        keys += [(f"controller.{k}", v) for k, v in self.params]
        config = config.replace_keys(keys)
        return config.replace_keys(list(self.overrides)) if self.overrides else config


@dataclass(frozen=True)
class BenchmarkSweep(Sweep):
    """A benchmark's runs as a sweep (grid ``world`` x ``controller``) for
    :func:`swarmcov.experiments.sweep.run_sweep`: resumable, fault tolerant, on Dask."""

    specs: tuple[RunSpec, ...] = ()
    info: tuple[tuple[str, Any], ...] = ()

    def runs(self) -> list[RunSpec]:
        return list(self.specs)

    def manifest(self) -> dict[str, Any]:
        return {**super().manifest(), **dict(self.info)}


@dataclass(frozen=True)
class Benchmark:
    """A parsed benchmark file."""

    worlds: tuple[WorldEntry, ...]
    controllers: tuple[ControllerEntry, ...]
    seeds: tuple[int, ...]
    marks: tuple[float, ...]
    curve_step: float = 1.0
    description: str = ""
    source: str = "<string>"
    fixed: tuple[tuple[str, Any], ...] = field(default=())
    world_root: Path | None = None

    @property
    def random_worlds(self) -> list[WorldEntry]:
        """The worlds drawn by ``swarmcov world random``."""
        return [w for w in self.worlds if w.drawn is not None]

    def with_world_root(self, root: str | Path) -> Benchmark:
        """The benchmark with its random worlds' files in ``root/<label>/`` (absolute; the label
        made a safe folder name, :func:`swarmcov.io.safe_name`)."""
        root = Path(root).absolute()
        worlds = tuple(w.placed(root, self.fixed) for w in self.worlds)
        return replace(self, worlds=worlds, world_root=root)

    def write_worlds(self) -> None:
        """Write the random worlds' folders (``swarmcov world random``'s four files) into the
        world root; folders already there must hold the same bytes."""
        if not self.random_worlds:
            return
        root = self.world_root
        if root is None:
            raise ConfigError(f"{self.source}: the random worlds have no folder yet")
        write_worlds([(w.label, w.drawn, root / safe_name(w.label)) for w in self.random_worlds])

    @property
    def horizon(self) -> float:
        """The last time mark (s): the cost curves run from 0 to it."""
        return max(self.marks)

    def with_seeds(self, count: int) -> Benchmark:
        """The same benchmark with seeds ``0..count-1``."""
        if isinstance(count, int) and not isinstance(count, bool) and count > 0:
            _check_runs(len(self.worlds), len(self.controllers), count, "--seeds")
        bench = replace(self, seeds=_seeds(count, "--seeds"))
        bench._check_curves("--seeds")
        return bench

    def _check_curves(self, where: str) -> None:
        """The cost curves of every run against the memory limit."""
        from ...config.resources import check_memory

        runs = len(self.worlds) * len(self.controllers) * len(self.seeds)
        points = _curve_points(self.horizon, self.curve_step)
        check_memory(
            runs * points * CURVE_BYTES_PER_POINT,
            f"{where}: cost curves of {points} points (curve_step {self.curve_step:g} s up to "
            f"{self.horizon:g} s) for {runs} runs",
        )

    def runs(self) -> list[RunSpec]:
        """World x controller x seed, in that order; params ``world`` and ``controller``.
        Random worlds must be placed first (:meth:`with_world_root`)."""
        if self.random_worlds and self.world_root is None:
            raise ConfigError(
                f"{self.source}: the random worlds have no folder yet; "
                "place them with Benchmark.with_world_root(folder)"
            )
        return self._runs()

    def _runs(self) -> list[RunSpec]:
        out: list[RunSpec] = []
        seen: dict[str, tuple[str, str]] = {}
        for w in self.worlds:
            for c in self.controllers:
                try:
                    config = c.apply(w.config)
                    check_resources(config)  # the memory of its runs, before any starts
                except ConfigError as exc:
                    where = f"{self.source}: world {w.label!r}, controller {c.label!r}"
                    raise ConfigError(f"{where}: {exc}") from None
                pair = (w.label, c.label)
                for seed in self.seeds:
                    rid = run_id(config, seed)
                    if rid in seen:
                        raise ConfigError(
                            f"{self.source}: world {pair[0]!r} with controller {pair[1]!r} is "
                            f"the same run as world {seen[rid][0]!r} with controller "
                            f"{seen[rid][1]!r}; remove one"
                        )
                    seen[rid] = pair
                    params = (("world", w.label), ("controller", c.label))
                    out.append(RunSpec(rid, config, seed, params))
        return out

    def sweep(self) -> BenchmarkSweep:
        """The runs as a :class:`BenchmarkSweep`."""
        specs = tuple(self.runs())
        worlds = tuple(w.label for w in self.worlds)
        controllers = tuple(c.label for c in self.controllers)
        return BenchmarkSweep(
            scenario="benchmark",
            base=self.worlds[0].config,
            fixed=self.fixed,
            grid=(("world", worlds), ("controller", controllers)),
            seeds=self.seeds,
            description=self.description,
            source=self.source,
            specs=specs,
            info=(("benchmark", self.manifest()),),
        )

    def manifest(self) -> dict[str, Any]:
        """Plain data describing the benchmark (written as ``benchmark.json``)."""
        return {
            "source": self.source,
            "description": self.description,
            "seeds": list(self.seeds),
            "marks": list(self.marks),
            "curve_step": self.curve_step,
            "set": {k: v for k, v in self.fixed},
            "worlds": [_world_manifest(w, self.world_root) for w in self.worlds],
            "controllers": [
                {"label": c.label, "name": c.name, **dict(c.params), "set": dict(c.overrides)}
                for c in self.controllers
            ],
            "runs": len(self.worlds) * len(self.controllers) * len(self.seeds),
        }


def _world_manifest(w: WorldEntry, root: Path | None) -> dict[str, Any]:
    out: dict[str, Any] = {"label": w.label, "scenario": w.scenario, "set": dict(w.overrides)}
    if w.random is not None:
        out.update(random=w.random.table(), seed=w.world_seed)
        if root is not None:
            out["folder"] = str(root / safe_name(w.label))
    return out


# ----------------------------------------------------------------------------- parsing
def _flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """``{"navigation": {"timeout": 1}}`` -> ``[("navigation.timeout", 1)]``."""
    out: list[tuple[str, Any]] = []
    for key, value in table.items():
        if isinstance(value, dict):
            out.extend(_flatten(value, f"{prefix}{key}."))
        else:
            out.append((f"{prefix}{key}", value))
    return out


def _overrides(value: Any, where: str, base: Path | None) -> tuple[tuple[str, Any], ...]:
    """A ``set`` table as canonical ``(key, value)`` pairs; a relative file path (``world.map``,
    ``field.file``, ...) is read against ``base``, the benchmark file's folder."""
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: must be a table of key = value, got {value!r}")
    pairs = [(canonical_key(k), v) for k, v in _flatten(value)]
    return tuple(resolve_key_paths(pairs, base))


def _apply(config: Config, overrides: tuple[tuple[str, Any], ...], where: str) -> Config:
    if not overrides:
        return config
    try:
        return config.replace_keys(list(overrides))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _seed_count(value: Any) -> int | None:
    """How many seeds ``value`` (a count or a list) stands for; None if it is neither."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    return len(value) if isinstance(value, list) else None


def _check_runs(worlds: int, controllers: int, seeds: int, where: str) -> None:
    """The sweep's limit on its runs (:data:`~swarmcov.experiments.sweep.spec.MAX_RUNS`)."""
    _check_size(
        worlds * controllers * seeds,
        f"{where}: {worlds} worlds x {controllers} controllers x {seeds} seeds",
    )


def _count_runs(data: dict[str, Any], source: str) -> None:
    """The runs of a benchmark file counted before anything is parsed or drawn (a random
    world stands for one world a seed), against the sweep's limit."""
    seeds, worlds, controllers = data["seeds"], data["worlds"], data["controllers"]
    if not (isinstance(worlds, list) and isinstance(controllers, list)):
        return  # refused with the reason when parsed
    n_seeds = _seed_count(seeds) or 1
    n_worlds = 0
    for item in worlds:
        drawn = isinstance(item, dict) and "random" in item
        n_worlds += max(1, (_seed_count(item.get("seeds")) or 1) if drawn else 1)
    _check_runs(n_worlds, max(1, len(controllers)), max(1, n_seeds), f"{source}: seeds")


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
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
            raise ConfigError(f"{where}: a seed is listed twice in {value!r}")
        return tuple(value)
    raise ConfigError(
        f"{where}: must be a count >= 1 or a list of seeds ({SEED_RANGE}), got {value!r}"
    )


def _curve_points(horizon: float, step: float) -> int:
    """The points of a cost curve ``0, step, ...`` up to ``horizon`` (as
    :func:`~swarmcov.experiments.benchmark.analysis.curve_times` makes them)."""
    k = math.floor(horizon / step + 1e-9)
    return k + 1 + (k * step < horizon - 1e-9)


def _check_curve_step(step: Any, horizon: float, source: str) -> float:
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not step > 0:
        raise ConfigError(f"{source}: curve_step: must be a time > 0 (s), got {step!r}")
    if not math.isfinite(step):
        raise ConfigError(f"{source}: curve_step: must be a finite time > 0 (s), got {step!r}")
    step = float(step)
    points = _curve_points(horizon, step)
    if points > MAX_CURVE_POINTS:
        least = horizon / (MAX_CURVE_POINTS - 1)
        raise ConfigError(
            f"{source}: curve_step: {step:g} s up to the last mark ({horizon:g} s) gives cost "
            f"curves of {points} points, more than {MAX_CURVE_POINTS}; set curve_step >= "
            f"{least:.6g} s or lower the marks"
        )
    return step


def _marks(value: Any, where: str) -> tuple[float, ...]:
    ok = isinstance(value, list) and len(value) > 0
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if ok and len(value) > MAX_MARKS:
        raise ConfigError(f"{where}: {len(value)} marks, more than {MAX_MARKS}")
    marks = tuple(float(v) for v in value) if ok else ()
    if not ok or any(not (m > 0 and m < float("inf")) for m in marks):
        raise ConfigError(f"{where}: must be a non-empty list of times > 0 (s), got {value!r}")
    if list(marks) != sorted(set(marks)):
        raise ConfigError(f"{where}: must be increasing without repeats, got {value!r}")
    return marks


def _scenario(name: Any, base_dir: Path | None, where: str) -> Config:
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}: must be a preset name or a path to a .toml file")
    if name in list_scenarios():
        return load_scenario(name)
    path = Path(name)
    if not path.is_absolute() and base_dir is not None and (base_dir / path).is_file():
        path = base_dir / path
    return load_scenario(str(path) if path.is_file() else name)


def _labelled(items: list[Any], where: str) -> None:
    labels = [x.label for x in items]
    for label in labels:
        if labels.count(label) > 1:
            raise ConfigError(f"{where}: label {label!r} is used twice; give each a label")


def _world(item: Any, k: int, fixed, base_dir: Path | None, source: str) -> list[WorldEntry]:
    where = f"{source}: worlds[{k}]"
    if not isinstance(item, dict):
        raise ConfigError(f"{where}: must be a table")
    for key in item:
        if key not in _WORLD_KEYS:
            raise ConfigError(f"{where}.{key}: unknown key; allowed: {', '.join(_WORLD_KEYS)}")
    if ("scenario" in item) == ("random" in item):
        raise ConfigError(
            f"{where}: give scenario (a preset name or a scenario file) or random "
            "(a table of swarmcov world random's keys), not both"
            if "scenario" in item
            else f"{where}.scenario: required (a preset name or a scenario file), or random"
        )
    overrides = _overrides(item.get("set", {}), f"{where}.set", base_dir)
    label = item.get("label", item.get("scenario", "random"))
    if not isinstance(label, str) or not label:
        raise ConfigError(f"{where}.label: must be a non-empty string, got {label!r}")
    if "random" not in item:
        if "seeds" in item:
            raise ConfigError(f"{where}.seeds: only with random (the seeds of drawn worlds)")
        config = _scenario(item["scenario"], base_dir, f"{where}.scenario")
        config = _apply(config, fixed, f"{source}: set")
        config = _apply(config, overrides, f"{where}.set")
        return [WorldEntry(label, str(item["scenario"]), config, overrides)]
    spec = parse_random(item["random"], f"{where}.random")
    if "seeds" not in item:
        raise ConfigError(f"{where}.seeds: required with random (a count or a list of seeds)")
    out = []
    for seed in _seeds(item["seeds"], f"{where}.seeds"):
        drawn = draw(spec, seed, f"{where}.random (seed {seed})")
        name = f"{label}-s{seed}"
        config = _apply(world_config(drawn, UNPLACED / safe_name(name)), fixed, f"{source}: set")
        config = _apply(config, overrides, f"{where}.set")
        out.append(WorldEntry(name, "random", config, overrides, spec, seed, drawn))
    return out


def _controller(item: Any, k: int, source: str, base: Path | None) -> ControllerEntry:
    where = f"{source}: controllers[{k}]"
    if not isinstance(item, dict):
        raise ConfigError(f"{where}: must be a table")
    name = item.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name: required, the name of a registered controller")
    label = item.get("label", name)
    if not isinstance(label, str) or not label:
        raise ConfigError(f"{where}.label: must be a non-empty string, got {label!r}")
    overrides = _overrides(item.get("set", {}), f"{where}.set", base)
    params = tuple((k2, v) for k2, v in item.items() if k2 not in ("name", "label", "set"))
    return ControllerEntry(label, name, params, overrides)


def parse_benchmark(
    text: str, *, base_dir: str | Path | None = None, source: str = "<string>"
) -> Benchmark:
    """Parse a benchmark file's text; ``base_dir`` resolves relative scenario paths."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: malformed TOML: {exc}") from None
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(f"{source}: {key}: unknown key; allowed: {', '.join(_TOP_KEYS)}")
    for key in ("seeds", "marks", "worlds", "controllers"):
        if key not in data:
            raise ConfigError(f"{source}: {key}: required")
    _count_runs(data, source)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{source}: description: must be a string, got {description!r}")
    marks = _marks(data["marks"], f"{source}: marks")
    step = _check_curve_step(data.get("curve_step", 1.0), max(marks), source)
    base = Path(base_dir) if base_dir is not None else None
    fixed = _overrides(data.get("set", {}), f"{source}: set", base)
    for key in ("worlds", "controllers"):
        if not isinstance(data[key], list) or not data[key]:
            raise ConfigError(f"{source}: {key}: must be a non-empty array of tables [[{key}]]")
    worlds = [e for k, w in enumerate(data["worlds"]) for e in _world(w, k, fixed, base, source)]
    controllers = [_controller(c, k, source, base) for k, c in enumerate(data["controllers"])]
    _labelled(worlds, f"{source}: worlds")
    # a world's label names its figure and a random world's folder: no two may share one
    check_distinct_names([w.label for w in worlds], f"{source}: worlds")
    _labelled(controllers, f"{source}: controllers")
    bench = Benchmark(
        worlds=tuple(worlds),
        controllers=tuple(controllers),
        seeds=_seeds(data["seeds"], f"{source}: seeds"),
        marks=marks,
        curve_step=step,
        description=description,
        source=source,
        fixed=fixed,
    )
    bench._check_curves(f"{source}: curve_step")
    bench._runs()  # every world x controller must be a valid, distinct configuration
    return bench


def list_presets() -> list[str]:
    """Names of the benchmark presets shipped with swarmcov, sorted."""
    root = resources.files(__package__) / _PRESETS
    return sorted(e.name.removesuffix(".toml") for e in root.iterdir() if e.name.endswith(".toml"))


def load_benchmark(name_or_path: str | Path) -> Benchmark:
    """A preset by name (``paper``), or a benchmark file by path (relative scenario paths are
    relative to the file)."""
    key = str(name_or_path)
    if key in list_presets():
        text = (resources.files(__package__) / _PRESETS / f"{key}.toml").read_text("utf-8")
        return parse_benchmark(text, source=f"preset {key}")
    from ...config import check_regular_file

    path = check_regular_file(key, "benchmark file", "benchmark")
    if not path.is_file():
        raise ConfigError(
            f"benchmark: {key} is neither a preset ({', '.join(list_presets())}) nor a file"
        )
    from ...config import read_text

    return parse_benchmark(
        read_text(path, "benchmark file"), base_dir=path.absolute().parent, source=str(path)
    )
