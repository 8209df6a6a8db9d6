"""The run directory's schema: file names, table columns and npz members with their shapes and
dtypes. The writer (:mod:`.writer`) and the reader (:mod:`.reader`) both use these and nothing
else, so what is written is what can be read.

Shapes are written with symbolic dimensions, bound once per run directory:

- ``K`` iterations (rows of ``metrics.csv``), ``S`` trajectory samples (``steps + 1``),
  ``n`` robots, ``ny``, ``nx`` grid rows and columns, ``M`` measurements, ``B`` obstacles,
  ``R`` route waypoints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "CONFIG",
    "SUMMARY",
    "METRICS",
    "MEASUREMENTS",
    "POSTERIOR",
    "TRAJECTORY",
    "HISTORY",
    "PROVENANCE",
    "COST",
    "COST_COLUMNS",
    "COMMUNICATION",
    "COMMUNICATION_MEMBERS",
    "SNAPSHOT",
    "REQUIRED_FILES",
    "METRIC_COLUMNS",
    "HYPERPARAMETER_COLUMNS",
    "INT_METRIC_COLUMNS",
    "WALL_CLOCK_COLUMNS",
    "MEASUREMENT_COLUMNS",
    "INT_MEASUREMENT_COLUMNS",
    "SUMMARY_FIELDS",
    "Member",
    "POSTERIOR_MEMBERS",
    "TRAJECTORY_MEMBERS",
    "TRAJECTORY_EXTRA_MEMBERS",
    "TRAJECTORY_HEADING_MEMBERS",
    "HISTORY_MEMBERS",
    "check_members",
]

# ------------------------------------------------------------------------------- files
CONFIG = "config.toml"
SUMMARY = "summary.json"
METRICS = "metrics.csv"
MEASUREMENTS = "measurements.csv"
POSTERIOR = "posterior.npz"
TRAJECTORY = "trajectory.npz"
#: Per-iteration generators, labels and posterior (written when ``Result.history`` is set).
HISTORY = "history.npz"
#: Versions, BLAS and CPU of the machine that ran the mission (when ``Result.provenance`` is set).
PROVENANCE = "provenance.json"
#: The true coverage cost every ``metrics.cost_every_steps`` steps (when that is set).
COST = "cost.csv"
SNAPSHOT = "snapshot.png"
#: The radio's message counts per robot and step (written with a communication model other
#: than ``perfect``).
COMMUNICATION = "communication.npz"

#: Files every run directory has, in the order :meth:`Result.files` gives them.
REQUIRED_FILES = (CONFIG, SUMMARY, METRICS, MEASUREMENTS, POSTERIOR, TRAJECTORY)

# ------------------------------------------------------------------------------ tables
#: Columns of ``metrics.csv``, one row per iteration.
METRIC_COLUMNS = (
    "iteration",
    "mission_time_s",
    "max_variance",
    "mean_variance",
    "cost_true",
    "cost_estimated",
    "cost_normalized",
    "mse",
    "explorers",
    "arrived",
    "stalled_steps",
    "t_estimation_s",
    "t_partition_s",
    "t_planning_s",
    "t_navigation_s",
)
#: Columns written after :data:`METRIC_COLUMNS` when the estimator learns its hyperparameters
#: (``estimation.hyperparameters = "marginal_likelihood"``): the values its posterior of the
#: iteration used, and the log marginal likelihood they reached (nan before the first fit).
HYPERPARAMETER_COLUMNS = (
    "fit_signal_variance",
    "fit_scale",
    "fit_noise_variance",
    "fit_log_likelihood",
)


def metric_columns(metrics: Any) -> tuple[str, ...]:
    """The columns of ``metrics.csv`` for ``metrics`` (a mapping, or a header's names):
    :data:`METRIC_COLUMNS`, then :data:`HYPERPARAMETER_COLUMNS` if ``metrics`` has them."""
    if all(c in metrics for c in HYPERPARAMETER_COLUMNS):
        return METRIC_COLUMNS + HYPERPARAMETER_COLUMNS
    return METRIC_COLUMNS


#: Metric columns written and read as integers (int64); the others are float64.
INT_METRIC_COLUMNS = frozenset({"iteration", "explorers", "arrived", "stalled_steps"})
#: Metric columns measured with the wall clock (they differ between runs of one seed).
WALL_CLOCK_COLUMNS = ("t_estimation_s", "t_partition_s", "t_planning_s", "t_navigation_s")

#: Columns of ``measurements.csv`` (``Result.measurements (M, 5)`` float64, in this order).
MEASUREMENT_COLUMNS = ("iteration", "robot", "x", "y", "value")
#: Measurement columns written as integers.
INT_MEASUREMENT_COLUMNS = frozenset({"iteration", "robot"})
#: Columns of ``cost.csv``: the navigation step, its mission time and the true coverage cost.
COST_COLUMNS = ("step", "mission_time_s", "cost_true", "cost_normalized")

#: Keys of ``summary.json`` the reader takes back into a ``Result``, with their JSON types
#: (``None`` stands for a non-finite clearance, read back as ``inf``).
SUMMARY_FIELDS: Mapping[str, tuple[type, ...]] = {
    "seed": (int,),
    "wall_time_s": (int, float),
    "min_robot_clearance": (int, float, type(None)),
    "min_obstacle_clearance": (int, float, type(None)),
    "collisions": (int,),
    "reached_variance_threshold": (bool, type(None)),
}


# ------------------------------------------------------------------------- npz members
@dataclass(frozen=True)
class Member:
    """One array of an npz file: ``shape`` of symbolic (str) or fixed (int) dimensions and a
    numpy dtype name (``"str"`` for any unicode string)."""

    name: str
    shape: tuple[str | int, ...]
    dtype: str
    doc: str = ""

    def describe(self) -> str:
        dims = ", ".join(str(d) for d in self.shape)
        return f"({dims}{',' if len(self.shape) == 1 else ''}) {self.dtype}"


POSTERIOR_MEMBERS = (
    Member("x", ("nx",), "float64", "cell centres along x"),
    Member("y", ("ny",), "float64", "cell centres along y"),
    Member("mean", ("ny", "nx"), "float64", "final posterior mean"),
    Member("variance", ("ny", "nx"), "float64", "final posterior variance"),
    Member("free", ("ny", "nx"), "bool", "cells outside every obstacle"),
    Member("truth", ("ny", "nx"), "float64", "the true density on the grid"),
    Member("kernel", (), "str", "estimation.kernel"),
    Member("scale", (), "float64", "estimation.scale"),
    Member("noise_variance", (), "float64", "the model's noise variance"),
)

TRAJECTORY_MEMBERS = (
    Member("positions", ("S", "n", 2), "float64", "robot positions at every step"),
    Member("time", ("S",), "float64", "mission time of every step"),
    Member("iteration", ("S",), "int64", "iteration of every step (0 for the start)"),
    Member("goals", ("K", "n", 2), "float64", "each iteration's goals"),
    Member("explore", ("K", "n"), "bool", "each iteration's decisions (True: explore)"),
    Member("radius", (), "float64", "robots.radius"),
    Member("clearance", (), "float64", "robots.clearance"),
    Member("obstacles", ("B", 3), "float64", "obstacles as x, y, radius"),
    Member("domain", (4,), "float64", "xmin, xmax, ymin, ymax"),
)

#: Members of ``trajectory.npz`` the mission adds through ``Result.extras`` (checked when
#: present; any other extra array is kept as it is).
TRAJECTORY_EXTRA_MEMBERS = (
    Member("routes", ("R", 5), "float64", "planned waypoints: iteration, robot, index, x, y"),
    Member("centroids", ("K", "n", 2), "float64", "each iteration's (relocated) centroids"),
    Member("raw_centroids", ("K", "n", 2), "float64", "each iteration's centroids"),
    Member("moved", ("K", "n"), "bool", "centroids relocated to reachable cells"),
)

#: Members of ``trajectory.npz`` of robots with a heading (``robots.dynamics = "unicycle"``):
#: checked when present, absent otherwise.
TRAJECTORY_HEADING_MEMBERS = (
    Member("heading", ("S", "n"), "float64", "heading at every step, rad (unicycle robots)"),
)

#: ``history.npz``: what each iteration's partition and decision were computed from.
HISTORY_MEMBERS = (
    Member("generators", ("K", "n", 2), "float64", "Voronoi generators of each iteration"),
    Member("labels", ("K", "ny", "nx"), "int32", "robot index per cell, -1 where not free"),
    Member("mean", ("K", "ny", "nx"), "float32", "posterior mean the iteration used"),
    Member("variance", ("K", "ny", "nx"), "float32", "posterior variance the iteration used"),
)


#: ``communication.npz``: every message of the radio (:mod:`swarmcov.communication`).
COMMUNICATION_MEMBERS = (
    Member("sent_messages", ("S", "n"), "int64", "messages each robot sent at each step"),
    Member("lost_messages", ("S", "n"), "int64", "of those, lost on the way"),
    Member("received_messages", ("S", "n"), "int64", "messages each robot received"),
    Member("sent_bytes", ("S", "n"), "int64", "bytes each robot sent at each step"),
    Member("lost_bytes", ("S", "n"), "int64", "of those, lost on the way"),
    Member("received_bytes", ("S", "n"), "int64", "bytes each robot received"),
    Member("links", ("S",), "int64", "links of the graph at each step (-1: no round)"),
    Member("components", ("S",), "int64", "its connected components (-1: no round)"),
    Member("disagreement", ("K",), "float64", "mean over pairs of the RMSE between means"),
)


def _dtype_ok(array: np.ndarray, dtype: str) -> bool:
    if dtype == "str":
        return array.dtype.kind == "U"
    return array.dtype == np.dtype(dtype)


def check_members(
    arrays: Mapping[str, np.ndarray],
    members: tuple[Member, ...],
    dims: dict[str, int],
    *,
    required: bool = True,
) -> list[str]:
    """Problems of ``arrays`` against ``members`` as messages (empty when all is well).

    A member that is absent is a problem when ``required``. Symbolic dimensions already in
    ``dims`` must match; unbound ones are bound (``dims`` is updated in place).
    """
    problems = []
    for m in members:
        if m.name not in arrays:
            if required:
                problems.append(f"missing array {m.name!r} {m.describe()}")
            continue
        a = np.asanyarray(arrays[m.name])
        if not _dtype_ok(a, m.dtype):
            problems.append(f"{m.name}: must have dtype {m.dtype}, got {a.dtype}")
            continue
        if a.ndim != len(m.shape):
            problems.append(f"{m.name}: must have shape {m.describe()}, got shape {a.shape}")
            continue
        for axis, (want, got) in enumerate(zip(m.shape, a.shape, strict=True)):
            if isinstance(want, str):
                want = dims.setdefault(want, got)
            if want != got:
                sym = m.shape[axis]
                bound = f", {sym} = {want}" if isinstance(sym, str) else ""
                problems.append(
                    f"{m.name}: must have shape {m.describe()}, got shape {a.shape} "
                    f"(axis {axis} is {got}{bound})"
                )
                break
    return problems
