"""The :class:`Result` of a mission and :func:`results_equal` (field-by-field equality)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..world import World
from . import writer

__all__ = ["Result", "results_equal", "result_differences"]


@dataclass(eq=False)
class Result:
    """Everything a mission produced. Arrays are named with their shapes:

    ``positions (steps+1, n, 2)``, ``time (steps+1,)``, ``iteration (steps+1,)``,
    ``goals (iterations, n, 2)``, ``explore (iterations, n)``, ``measurements (M, 5)`` with
    columns iteration, robot, x, y, value; posterior and true field on the grid ``(ny, nx)``.

    ``extras`` are further arrays of ``trajectory.npz`` (the mission's ``routes (R, 5)``,
    ``centroids``/``raw_centroids (iterations, n, 2)``, ``moved (iterations, n)``).
    ``history`` holds what each iteration's partition and decision were computed from:
    ``generators (iterations, n, 2)`` float64, ``labels (iterations, ny, nx)`` int32 (robot
    index per cell, -1 where not free), ``mean``/``variance (iterations, ny, nx)`` float32; it is
    empty for a run written before it was recorded. ``provenance`` is JSON data on the software
    and machine that ran the mission (:func:`swarmcov.record.provenance.collect`).
    ``cost_curve (R, 4)``: step, mission time, true and normalised coverage cost every
    ``metrics.cost_every_steps`` steps (empty when that is 0). ``communication``: the radio's
    message counts (``schema.COMMUNICATION_MEMBERS``; empty with the perfect model).

    Results compare with :func:`results_equal` (``==`` is identity).
    """

    config: Config
    seed: int
    world: World
    metrics: dict[str, np.ndarray]
    measurements: np.ndarray
    posterior_mean: np.ndarray
    posterior_variance: np.ndarray
    positions: np.ndarray
    time: np.ndarray
    iteration: np.ndarray
    goals: np.ndarray
    explore: np.ndarray
    min_robot_clearance: float
    min_obstacle_clearance: float
    collisions: int
    reached_variance_threshold: bool | None
    wall_time_s: float
    true_field: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    history: dict[str, np.ndarray] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    cost_curve: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    communication: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return len(self.metrics["iteration"])

    @property
    def steps(self) -> int:
        return len(self.time) - 1

    def summary(self) -> dict[str, Any]:
        """The fields of ``summary.json``."""
        return writer.summary(self)

    def metrics_csv(self) -> str:
        return writer.metrics_csv(self)

    def measurements_csv(self) -> str:
        return writer.measurements_csv(self)

    def files(self, *, snapshot: bool = True) -> dict[str, bytes]:
        """The run's files as ``name -> bytes`` (what :meth:`save` writes); ``snapshot``: with
        ``snapshot.png``, drawn here (:func:`swarmcov.viz.snapshot_png`)."""
        return writer.run_files(self, snapshot=self._snapshot() if snapshot else None)

    def save(self, directory: str | os.PathLike[str], *, snapshot: bool = True) -> Path:
        """Write the run's files into ``directory`` (which must not exist or be empty),
        atomically: on failure nothing is left behind. ``snapshot``: as :meth:`files`."""
        return writer.save(self, directory, snapshot=self._snapshot() if snapshot else None)

    def _snapshot(self) -> bytes:
        """``snapshot.png``: the figure is drawn by :mod:`swarmcov.viz` (matplotlib, loaded
        here, the first time a picture is asked for), which the writer never imports."""
        from ..viz import snapshot_png

        return snapshot_png(self)


def _array_difference(name: str, a: Any, b: Any) -> str | None:
    a, b = np.asanyarray(a), np.asanyarray(b)
    if a.dtype != b.dtype:
        return f"{name}: dtype {a.dtype} != {b.dtype}"
    if a.shape != b.shape:
        return f"{name}: shape {a.shape} != {b.shape}"
    if not np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"):
        return f"{name}: values differ"
    return None


def _dict_differences(name: str, a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    if set(a) != set(b):
        return [f"{name}: keys {sorted(a)} != {sorted(b)}"]
    out = [_array_difference(f"{name}[{k!r}]", a[k], b[k]) for k in sorted(a)]
    return [d for d in out if d is not None]


def _float_equal(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def result_differences(a: Result, b: Result) -> list[str]:
    """The fields in which ``a`` and ``b`` differ, one message each (empty when equal).

    Arrays must have equal dtype, shape and values (NaN equals NaN); floats must be equal
    exactly. Configurations compare by their resolved form (what ``config.toml`` holds: a
    derived default such as the model's noise variance counts as set), worlds by domain,
    spacing and obstacles.
    """
    out: list[str] = []
    for f in fields(Result):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "config":
            if x.to_dict(resolved=True) != y.to_dict(resolved=True):
                out.append("config: differs")
        elif f.name == "world":
            if x.domain != y.domain or x.spacing != y.spacing:
                out.append("world: domain or spacing differs")
            elif (d := _array_difference("world.obstacles", x.obstacles, y.obstacles)) is not None:
                out.append(d)
        elif f.name in ("metrics", "extras", "history", "communication"):
            out += _dict_differences(f.name, x, y)
        elif f.name == "provenance":
            if x != y:
                out.append("provenance: differs")
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if (d := _array_difference(f.name, x, y)) is not None:
                out.append(d)
        elif isinstance(x, float) or isinstance(y, float):
            if type(x) is not type(y) or not _float_equal(x, y):
                out.append(f"{f.name}: {x!r} != {y!r}")
        elif type(x) is not type(y) or x != y:
            out.append(f"{f.name}: {x!r} != {y!r}")
    return out


def results_equal(a: Result, b: Result) -> bool:
    """Whether every field of ``a`` equals ``b``'s (see :func:`result_differences`)."""
    return not result_differences(a, b)
