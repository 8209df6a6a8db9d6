"""The reader: :func:`load_run` reads a run directory back into the
:class:`~swarmcov.record.Result` that was saved there.

Every file is checked against :mod:`swarmcov.record.schema`, then its values and its agreement
with the other files (:mod:`.checks`); a missing, truncated, malformed or damaged file, or one
of another run, is one :class:`~swarmcov.errors.ConfigError` naming the file and what is wrong.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config, read_scenario
from ..errors import ConfigError
from ..world import World
from . import schema
from .checks import check_run
from .result import Result

__all__ = ["load_run", "read_table", "read_npz", "read_json"]

# What a damaged file raises while it is parsed.
_DAMAGED = (zipfile.BadZipFile, zlib.error, EOFError, ValueError, KeyError, OSError)


def read_table(path: Path, columns: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """A CSV file with a header line as ``column -> float64 array``; when ``columns`` is given
    the header must be exactly those columns."""
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().rstrip("\n").split(",")
        if header == [""]:
            raise ConfigError(f"{path}: empty file, expected a header line")
        if columns is not None and tuple(header) != tuple(columns):
            raise ConfigError(
                f"{path}: columns must be {','.join(columns)}, got {','.join(header)}"
            )
        data = _arrow_table(path, len(header))
        if data is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # a header without rows is allowed
                data = np.loadtxt(
                    path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64, encoding="utf-8"
                )
    except (ValueError, OSError) as exc:
        if isinstance(exc, ConfigError):
            raise
        reason = str(exc).split(";")[0]  # numpy appends advice on its own arguments
        raise ConfigError(f"{path}: malformed CSV table ({reason})") from None
    if data.size == 0:
        data = data.reshape(0, len(header))
    if data.shape[1] != len(header):
        raise ConfigError(f"{path}: rows have {data.shape[1]} values, the header {len(header)}")
    return {name: data[:, k] for k, name in enumerate(header)}


def _arrow_table(path: Path, width: int) -> np.ndarray | None:
    """The rows of a CSV table as ``(rows, width)`` float64, parsed by pyarrow (some ten times
    faster than ``np.loadtxt`` on a footprint sensor's measurements); ``None`` for anything but
    plain numbers in ``width`` columns (quotes, comments, blanks, ragged rows), which
    ``np.loadtxt`` then reads or rejects with its own message, and when pyarrow is not
    installed (it comes with the ``sweep`` extra). Both parsers round correctly, so a table
    reads to the same bits either way."""
    try:
        import pyarrow as pa
        from pyarrow import csv
    except ImportError:
        return None

    names = [f"c{k}" for k in range(width)]
    try:
        table = csv.read_csv(
            path,
            read_options=csv.ReadOptions(skip_rows=1, column_names=names),
            parse_options=csv.ParseOptions(quote_char=False, ignore_empty_lines=False),
            convert_options=csv.ConvertOptions(
                column_types={n: pa.float64() for n in names},
                null_values=[],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, OSError):
        return None
    if table.num_rows == 0:
        return None  # (np.loadtxt's shape for a header without rows)
    return np.column_stack([table.column(n).to_numpy() for n in names])


def _integers(path: Path, name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values) & (values == np.round(values))):
        raise ConfigError(f"{path}: column {name} must hold integers")
    return values.astype(np.int64)


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of an npz archive (loaded now, so a damaged member fails here)."""
    try:
        if path.stat().st_size == 0:
            raise EOFError("empty file")
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an npz archive")
        with z:
            return {k: z[k] for k in z.files}
    except _DAMAGED as exc:
        what = str(exc) or type(exc).__name__
        raise ConfigError(
            f"{path}: not a readable npz archive, truncated or damaged ({what})"
        ) from None


def read_json(path: Path) -> dict[str, Any]:
    """A JSON object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:
        raise ConfigError(f"{path}: malformed JSON, truncated or damaged ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    return data


def _check(path: Path, problems: list[str]) -> None:
    if problems:
        raise ConfigError(f"{path}: {'; '.join(problems)}")


def _summary_fields(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for key, types in schema.SUMMARY_FIELDS.items():
        if key not in data:
            raise ConfigError(f"{path}: missing key {key!r}")
        value = data[key]
        bad_bool = isinstance(value, bool) and bool not in types
        if bad_bool or not isinstance(value, types):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            raise ConfigError(f"{path}: {key} must be {names}, got {value!r}")
        out[key] = value
    return out


def _world(config: Config) -> World:
    return World.from_config(config.world)


def _check_world(d: Path, world: World, posterior: dict, trajectory: dict) -> None:
    """The stored grid and obstacles are those of ``config.toml``'s world."""
    for name, want in (("x", world.xs), ("y", world.ys), ("free", world.free)):
        if not np.array_equal(posterior[name], want):
            raise ConfigError(
                f"{d / schema.POSTERIOR}: {name} does not match the world of {schema.CONFIG}"
            )
    if not np.array_equal(trajectory["obstacles"], world.obstacles) or not np.array_equal(
        trajectory["domain"], np.array(world.domain)
    ):
        raise ConfigError(
            f"{d / schema.TRAJECTORY}: obstacles or domain do not match {schema.CONFIG}"
        )


def load_run(directory: str | os.PathLike[str]) -> Result:
    """Read a run directory (``swarmcov run --out``, :meth:`Result.save`) into its
    :class:`Result`. A directory without ``history.npz`` or ``provenance.json`` (written by an
    older swarmcov) gives empty ``history`` / ``provenance``.

    Raises :class:`ConfigError` naming the file for a missing, damaged or inconsistent file.
    """
    d = Path(directory)
    if not d.is_dir():
        raise ConfigError(f"RUN_DIR: {d} is not a directory")
    missing = [name for name in schema.REQUIRED_FILES if not (d / name).is_file()]
    if missing:
        raise ConfigError(
            f"RUN_DIR: {d} is not a run directory (missing {', '.join(missing)}); "
            "make one with swarmcov run --out"
        )
    config, config_seed = read_scenario(d / schema.CONFIG)
    world = _world(config)
    summary = _summary_fields(d / schema.SUMMARY, read_json(d / schema.SUMMARY))
    if config_seed is not None and config_seed != summary["seed"]:
        raise ConfigError(
            f"{d / schema.CONFIG}: seed {config_seed} is not the seed of "
            f"{schema.SUMMARY} ({summary['seed']}); the files are of different runs"
        )

    metrics_path = d / schema.METRICS
    table = read_table(metrics_path)
    if tuple(table) != schema.metric_columns(table):  # the same error as read_table's
        columns = schema.metric_columns(table)
        raise ConfigError(
            f"{metrics_path}: columns must be {','.join(columns)}, got {','.join(table)}"
        )
    if len(table["iteration"]) == 0:
        raise ConfigError(f"{metrics_path}: no iterations (a header without rows)")
    metrics = {
        c: _integers(metrics_path, c, v) if c in schema.INT_METRIC_COLUMNS else v
        for c, v in table.items()
    }
    meas_path = d / schema.MEASUREMENTS
    meas = read_table(meas_path, schema.MEASUREMENT_COLUMNS)
    for c in schema.INT_MEASUREMENT_COLUMNS:
        _integers(meas_path, c, meas[c])
    measurements = np.column_stack([meas[c] for c in schema.MEASUREMENT_COLUMNS])

    dims = {"K": len(metrics["iteration"]), "ny": world.shape[0], "nx": world.shape[1]}
    posterior = read_npz(d / schema.POSTERIOR)
    _check(d / schema.POSTERIOR, schema.check_members(posterior, schema.POSTERIOR_MEMBERS, dims))
    trajectory = read_npz(d / schema.TRAJECTORY)
    problems = schema.check_members(trajectory, schema.TRAJECTORY_MEMBERS, dims)
    problems += schema.check_members(
        trajectory,
        schema.TRAJECTORY_EXTRA_MEMBERS + schema.TRAJECTORY_HEADING_MEMBERS,
        dims,
        required=False,
    )
    _check(d / schema.TRAJECTORY, problems)
    _check_world(d, world, posterior, trajectory)

    history: dict[str, np.ndarray] = {}
    if (d / schema.HISTORY).is_file():
        history = read_npz(d / schema.HISTORY)
        unknown = sorted(set(history) - {m.name for m in schema.HISTORY_MEMBERS})
        problems = [f"unknown array {u!r}" for u in unknown]
        problems += schema.check_members(history, schema.HISTORY_MEMBERS, dims)
        _check(d / schema.HISTORY, problems)
    provenance = read_json(d / schema.PROVENANCE) if (d / schema.PROVENANCE).is_file() else {}
    cost_curve = np.zeros((0, 4))
    if (d / schema.COST).is_file():
        cost = read_table(d / schema.COST, schema.COST_COLUMNS)
        _integers(d / schema.COST, "step", cost["step"])
        cost_curve = np.column_stack([cost[c] for c in schema.COST_COLUMNS])

    communication: dict[str, np.ndarray] = {}
    if (d / schema.COMMUNICATION).is_file():
        communication = read_npz(d / schema.COMMUNICATION)
        dims["S"], dims["n"] = trajectory["positions"].shape[:2]
        unknown = sorted(set(communication) - {m.name for m in schema.COMMUNICATION_MEMBERS})
        problems = [f"unknown array {u!r}" for u in unknown]
        problems += schema.check_members(communication, schema.COMMUNICATION_MEMBERS, dims)
        _check(d / schema.COMMUNICATION, problems)

    core = {m.name for m in schema.TRAJECTORY_MEMBERS}

    def clearance(value: float | None) -> float:
        return math.inf if value is None else float(value)

    result = Result(
        config=config,
        seed=int(summary["seed"]),
        world=world,
        metrics=metrics,
        measurements=measurements,
        posterior_mean=posterior["mean"],
        posterior_variance=posterior["variance"],
        positions=trajectory["positions"],
        time=trajectory["time"],
        iteration=trajectory["iteration"],
        goals=trajectory["goals"],
        explore=trajectory["explore"],
        min_robot_clearance=clearance(summary["min_robot_clearance"]),
        min_obstacle_clearance=clearance(summary["min_obstacle_clearance"]),
        collisions=int(summary["collisions"]),
        reached_variance_threshold=summary["reached_variance_threshold"],
        wall_time_s=float(summary["wall_time_s"]),
        true_field=posterior["truth"],
        extras={k: v for k, v in trajectory.items() if k not in core},
        history=history,
        provenance=provenance,
        cost_curve=cost_curve,
        communication=communication,
    )
    check_run(d, result, read_json(d / schema.SUMMARY), trajectory)  # values, files agreeing
    return result
