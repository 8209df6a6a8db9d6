"""The writer: a :class:`~swarmcov.record.Result` as the bytes of its run directory.

Every file but the wall-clock fields (``wall_time_s`` in ``summary.json`` and the ``t_*_s``
columns of ``metrics.csv``) is byte-identical for the same configuration and seed; names,
columns and arrays are those of :mod:`swarmcov.record.schema`. The writer draws nothing: a
run's ``snapshot.png`` comes in as bytes from whoever asks for it (:meth:`Result.files`, with
:func:`swarmcov.viz.snapshot_png`).
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..io import write_files
from . import schema

if TYPE_CHECKING:
    from .result import Result

__all__ = [
    "npz_bytes",
    "json_bytes",
    "summary",
    "metrics_csv",
    "measurements_csv",
    "posterior_arrays",
    "trajectory_arrays",
    "run_files",
    "save",
    "write_files",
]


def npz_bytes(**arrays: Any) -> bytes:
    """Like ``numpy.savez_compressed`` but with fixed zip timestamps, so equal data gives equal
    bytes."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())
    return out.getvalue()


def json_bytes(data: dict[str, Any]) -> bytes:
    """Indented, key-sorted JSON with a final newline (no NaN or infinity)."""
    return (json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def _fmt(value: float) -> str:
    return repr(float(value))


def _json_number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def summary(result: Result) -> dict[str, Any]:
    """The fields of ``summary.json``."""
    m = result.metrics
    free = result.world.free
    return {
        "swarmcov_version": __version__,
        "scenario": result.config.name,
        "seed": result.seed,
        "robots": int(result.positions.shape[1]),
        "strategy": result.config.mission.strategy,
        "iterations": result.iterations,
        "steps": result.steps,
        "measurements": int(len(result.measurements)),
        "mission_time_s": float(result.steps * result.config.navigation.dt),
        "wall_time_s": float(result.wall_time_s),
        "final_max_variance": float(m["max_variance"][-1]),
        "final_mean_variance": float(result.posterior_variance[free].mean()),
        "final_cost_true": float(m["cost_true"][-1]),
        "final_cost_estimated": float(m["cost_estimated"][-1]),
        "final_cost_normalized": _json_number(float(m["cost_normalized"][-1])),
        "final_mse": float(m["mse"][-1]),
        "var_threshold": result.config.mission.var_threshold,
        "reached_variance_threshold": result.reached_variance_threshold,
        "min_robot_clearance": _json_number(result.min_robot_clearance),
        "min_obstacle_clearance": _json_number(result.min_obstacle_clearance),
        "collisions": int(result.collisions),
        "stalled_steps": int(np.sum(m["stalled_steps"])),
        **_radio_summary(result),
    }


def _radio_summary(result: Result) -> dict[str, Any]:
    """With a radio (``result.communication``): messages and bytes sent in all and per robot
    per second of mission time, and the robots' disagreement at the last decision."""
    c = result.communication
    if not c:
        return {}
    n, seconds = int(result.positions.shape[1]), result.steps * result.config.navigation.dt
    messages, sent = int(c["sent_messages"].sum()), int(c["sent_bytes"].sum())
    per = n * seconds if seconds > 0 else math.inf
    disagreement = c["disagreement"]
    return {
        "radio_messages_sent": messages,
        "radio_bytes_sent": sent,
        "radio_messages_per_robot_s": messages / per,
        "radio_bytes_per_robot_s": sent / per,
        "radio_final_disagreement": float(disagreement[-1]) if len(disagreement) else 0.0,
    }


def metrics_csv(result: Result) -> str:
    """``metrics.csv``: the columns of :data:`~.schema.METRIC_COLUMNS` (and those of
    :data:`~.schema.HYPERPARAMETER_COLUMNS` when the result has them), one row per iteration."""
    columns = schema.metric_columns(result.metrics)
    lines = [",".join(columns)]
    for k in range(result.iterations):
        cells = []
        for col in columns:
            v = result.metrics[col][k]
            cells.append(str(int(v)) if col in schema.INT_METRIC_COLUMNS else _fmt(v))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def measurements_csv(result: Result) -> str:
    """``measurements.csv``: the columns of :data:`~.schema.MEASUREMENT_COLUMNS`."""
    ints = [c in schema.INT_MEASUREMENT_COLUMNS for c in schema.MEASUREMENT_COLUMNS]
    lines = [",".join(schema.MEASUREMENT_COLUMNS)]
    for row in result.measurements:
        lines.append(
            ",".join(str(int(v)) if i else _fmt(v) for v, i in zip(row, ints, strict=True))
        )
    return "\n".join(lines) + "\n"


def cost_csv(result: Result) -> str:
    """``cost.csv``: the rows of ``result.cost_curve`` (:data:`~.schema.COST_COLUMNS`)."""
    lines = [",".join(schema.COST_COLUMNS)]
    for step, t, cost, normalized in result.cost_curve:
        lines.append(f"{int(step)},{_fmt(t)},{_fmt(cost)},{_fmt(normalized)}")
    return "\n".join(lines) + "\n"


def posterior_arrays(result: Result) -> dict[str, Any]:
    """The members of ``posterior.npz`` (:data:`~.schema.POSTERIOR_MEMBERS`)."""
    est = result.config.estimation
    return {
        "x": result.world.xs,
        "y": result.world.ys,
        "mean": result.posterior_mean,
        "variance": result.posterior_variance,
        "free": result.world.free,
        "truth": result.true_field,
        "kernel": np.array(est.kernel),
        "scale": np.array(est.scale),
        "noise_variance": np.array(result.config.model_noise_variance),
    }


def trajectory_arrays(result: Result) -> dict[str, Any]:
    """The members of ``trajectory.npz`` (:data:`~.schema.TRAJECTORY_MEMBERS`, then
    ``Result.extras``)."""
    core = {
        "positions": result.positions,
        "time": result.time,
        "iteration": result.iteration,
        "goals": result.goals,
        "explore": result.explore,
        "radius": np.array(result.config.robots.radius),
        "clearance": np.array(result.config.robots.clearance),
        "obstacles": result.world.obstacles,
        "domain": np.array(result.world.domain),
    }
    clash = sorted(set(core) & set(result.extras))
    if clash:
        raise ValueError(f"Result.extras: names {', '.join(clash)} are trajectory.npz's own")
    return {**core, **result.extras}


def _check_history(result: Result) -> None:
    names = {m.name for m in schema.HISTORY_MEMBERS}
    unknown = sorted(set(result.history) - names)
    dims = {
        "K": result.iterations,
        "n": int(result.positions.shape[1]),
        "ny": result.world.shape[0],
        "nx": result.world.shape[1],
    }
    problems = [f"unknown array {u!r}" for u in unknown]
    problems += schema.check_members(result.history, schema.HISTORY_MEMBERS, dims)
    if problems:
        raise ValueError(f"Result.history: {'; '.join(problems)}")


def run_files(result: Result, *, snapshot: bytes | None = None) -> dict[str, bytes]:
    """The run's files as ``name -> bytes`` (what :func:`save` writes).

    ``history.npz`` and ``provenance.json`` are written when ``result.history`` and
    ``result.provenance`` are not empty, ``cost.csv`` when the cost was recorded along the way,
    and ``snapshot.png`` when ``snapshot`` (its bytes) is given; every other file is always
    there.
    """
    out = {
        schema.CONFIG: result.config.to_toml(seed=result.seed).encode(),
        schema.SUMMARY: json_bytes(summary(result)),
        schema.METRICS: metrics_csv(result).encode(),
        schema.MEASUREMENTS: measurements_csv(result).encode(),
        schema.POSTERIOR: npz_bytes(**posterior_arrays(result)),
        schema.TRAJECTORY: npz_bytes(**trajectory_arrays(result)),
    }
    if result.history:
        _check_history(result)
        out[schema.HISTORY] = npz_bytes(**result.history)
    if result.provenance:
        out[schema.PROVENANCE] = json_bytes(result.provenance)
    if len(result.cost_curve):
        out[schema.COST] = cost_csv(result).encode()
    if result.communication:
        out[schema.COMMUNICATION] = npz_bytes(**result.communication)
    if snapshot is not None:
        out[schema.SNAPSHOT] = bytes(snapshot)
    return out


def save(
    result: Result, directory: str | os.PathLike[str], *, snapshot: bytes | None = None
) -> Path:
    """Write the run's files (:func:`run_files`) into ``directory`` (which must not exist or
    be empty), atomically: on failure nothing is left behind."""
    return write_files(directory, run_files(result, snapshot=snapshot))
