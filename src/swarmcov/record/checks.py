"""The values of a run directory, and its files against each other.

:func:`swarmcov.load_run` checks every file's shape against :mod:`.schema`; :func:`check_run`
then checks what the shapes cannot say, so that a damaged or mixed-up directory is one
:class:`~swarmcov.errors.ConfigError` naming the file and the value instead of an IndexError or
an OverflowError in a figure, or a page drawn from a file of another run:

- **values**: positions, goals, centroids, route waypoints, generators and measured points are
  finite and inside the domain (widened by a robot's radius and clearance); times finite and
  non-decreasing; the steps' iterations run from 0 through ``1 .. K`` without going back; the
  routes' and measurements' iterations lie in ``1 .. K`` and their robots in ``0 .. n - 1``;
  the Voronoi labels are robot indices or -1; estimates, variances and the true field finite;
  ``metrics.csv`` numbers its iterations ``1 .. K`` and counts at most ``n`` robots;
  ``robots.radius`` and ``robots.clearance`` of ``trajectory.npz`` are those of
  ``config.toml``;
- **agreement**: ``summary.json``'s counts (robots, iterations, steps, measurements) are those
  of the other files, and each of its values is the one the other files give (as the writer
  computes it); each measured point is where its robot was during its iteration, as the
  sensor measures (at the robot for ``"point"``, within the window of a ``"footprint"``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError
from . import schema

if TYPE_CHECKING:
    from .result import Result

__all__ = ["check_run", "summary_differences"]

#: Relative tolerance of a summary value against the value the run's files give (a mean over
#: the grid may differ in its last bits between machines).
SUMMARY_RTOL = 1e-9
# Fields of summary.json that no other file gives.
_OWN_FIELDS = ("swarmcov_version", "wall_time_s")


def _first_bad(bad: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(bad)[0])


def _show(value: Any) -> str:
    """A value or an array of them as in a message: ``1000``, ``1e+300``, ``[0.5, nan]``."""
    a = np.asarray(value)
    if a.ndim:
        return "[" + ", ".join(_show(x) for x in a.ravel()) + "]"
    if a.dtype.kind in "iub":
        return str(int(a))
    return repr(float(a))


def _finite(path: Path, name: str, values: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        at = _first_bad(bad)
        raise ConfigError(f"{path}: {name}{list(at)} is {_show(values[at])}, not a finite number")


def _integral(path: Path, name: str, values: np.ndarray, low: int, high: int, what: str) -> None:
    """Every value an integer in ``low .. high``."""
    v = np.asarray(values)
    bad = ~np.isfinite(v) | (v != np.round(v)) | (v < low) | (v > high)
    if bad.any():
        at = _first_bad(bad)
        raise ConfigError(
            f"{path}: {name}{list(at)} is {_show(v[at])}, not {what} ({low} .. {high})"
        )


def _inside(path: Path, name: str, points: np.ndarray, box: tuple[float, ...], slack: float):
    """Every ``(..., 2)`` point finite and inside ``box`` widened by ``slack``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    xmin, xmax, ymin, ymax = box
    x, y = pts[:, 0], pts[:, 1]
    ok = (x >= xmin - slack) & (x <= xmax + slack) & (y >= ymin - slack) & (y <= ymax + slack)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        index = list(np.unravel_index(k, np.shape(points)[:-1])) if np.ndim(points) > 1 else []
        raise ConfigError(
            f"{path}: {name}{[int(i) for i in index]} is {_show(pts[k])}, outside the domain "
            f"{list(box)}"
        )


def _same(found: Any, want: Any) -> bool:
    if isinstance(found, bool) or isinstance(want, bool) or found is None or want is None:
        return found is want
    numbers = (int, float)
    if isinstance(found, float) or isinstance(want, float):
        if not (isinstance(found, numbers) and isinstance(want, numbers)):
            return False
        return found == want or math.isclose(found, want, rel_tol=SUMMARY_RTOL, abs_tol=0.0)
    return type(found) is type(want) and bool(found == want)


def summary_differences(data: dict[str, Any], result: Result) -> list[tuple[str, Any, Any]]:
    """``(key, found, want)`` for each key of ``summary.json``'s ``data`` whose value is not the
    one ``result`` (the run's other files) gives; keys the file lacks are not compared (an older
    swarmcov wrote fewer), nor the ones only the summary holds (version, wall time)."""
    from .writer import summary

    out = []
    for key, want in summary(result).items():
        if key in _OWN_FIELDS or key not in data:
            continue
        if not _same(data[key], want):
            out.append((key, data[key], want))
    return out


def _check_trajectory(d: Path, r: Result, stored: dict[str, np.ndarray]) -> None:
    path = d / schema.TRAJECTORY
    c = r.config.robots
    box = tuple(float(v) for v in r.world.domain)
    slack = float(c.radius) + float(c.clearance) + 1e-9 * max(1.0, *(abs(v) for v in box))
    K, n = r.iterations, r.positions.shape[1]
    _finite(path, "positions", r.positions)
    _inside(path, "positions", r.positions, box, slack)
    _finite(path, "time", r.time)
    if len(r.time) > 1 and np.any(np.diff(r.time) < 0):
        k = int(np.flatnonzero(np.diff(r.time) < 0)[0]) + 1
        raise ConfigError(f"{path}: time[{k}] is {_show(r.time[k])}, before time[{k - 1}]")
    it = r.iteration
    _integral(path, "iteration", it, 0, K, f"an iteration of {schema.METRICS}")
    if it[0] != 0 or np.any(it[1:] < 1) or np.any(np.diff(it) < 0):
        raise ConfigError(
            f"{path}: iteration must be 0 at the start, then 1 .. {K} without going back; got "
            f"{_show(it[:12])}{' ...' if len(it) > 12 else ''}"
        )
    _finite(path, "goals", r.goals)
    _inside(path, "goals", r.goals, box, slack)
    for name in ("radius", "clearance"):
        value, want = stored[name], float(getattr(c, name))
        if not float(value) == want:
            raise ConfigError(f"{path}: {name} is {float(value)!r}, {schema.CONFIG} gives {want!r}")
    for name in ("centroids", "raw_centroids"):
        if name in r.extras:
            _finite(path, name, r.extras[name])
            _inside(path, name, r.extras[name], box, slack)
    routes = r.extras.get("routes")
    if routes is not None and len(routes):
        _integral(path, "routes[:, 0] (iteration)", routes[:, 0], 1, K, "an iteration")
        _integral(path, "routes[:, 1] (robot)", routes[:, 1], 0, n - 1, "a robot")
        big = np.iinfo(np.int32).max
        _integral(path, "routes[:, 2] (waypoint)", routes[:, 2], 0, big, "a waypoint index")
        _inside(path, "routes[:, 3:5]", routes[:, 3:5], box, slack)


def _check_grids(d: Path, r: Result) -> None:
    post = d / schema.POSTERIOR
    for name, values in (
        ("mean", r.posterior_mean),
        ("variance", r.posterior_variance),
        ("truth", r.true_field),
    ):
        _finite(post, name, values)
    if not r.history:
        return
    hist = d / schema.HISTORY
    n = r.positions.shape[1]
    box = tuple(float(v) for v in r.world.domain)
    c = r.config.robots
    slack = float(c.radius) + float(c.clearance) + 1e-9 * max(1.0, *(abs(v) for v in box))
    if "labels" in r.history:
        _integral(hist, "labels", r.history["labels"], -1, n - 1, "a robot index or -1")
    if "generators" in r.history:
        _finite(hist, "generators", r.history["generators"])
        _inside(hist, "generators", r.history["generators"], box, slack)
    for name in ("mean", "variance"):
        if name in r.history:
            _finite(hist, name, r.history[name])


def _check_tables(d: Path, r: Result) -> None:
    path = d / schema.METRICS
    K, n = r.iterations, r.positions.shape[1]
    m = r.metrics
    if not np.array_equal(m["iteration"], np.arange(1, K + 1)):
        raise ConfigError(
            f"{path}: column iteration must number the rows 1 .. {K}, got "
            f"{_show(m['iteration'][:12])}{' ...' if K > 12 else ''}"
        )
    for name in ("explorers", "arrived"):
        _integral(path, f"column {name} row ", m[name], 0, n, "a count of robots")
    _integral(path, "column stalled_steps row ", m["stalled_steps"], 0, 2**62, "a count")
    _finite(path, "column mission_time_s row ", m["mission_time_s"])
    meas = d / schema.MEASUREMENTS
    rows = r.measurements
    if len(rows):
        _integral(meas, "column iteration row ", rows[:, 0], 1, K, "an iteration")
        _integral(meas, "column robot row ", rows[:, 1], 0, n - 1, "a robot")
        _finite(meas, "columns x, y, value row ", rows[:, 2:5])
        if np.any(np.diff(rows[:, 0]) < 0):
            k = int(np.flatnonzero(np.diff(rows[:, 0]) < 0)[0]) + 1
            raise ConfigError(f"{meas}: row {k + 1} goes back to iteration {int(rows[k, 0])}")
    if len(r.cost_curve):
        cost = d / schema.COST
        _integral(cost, "column step row ", r.cost_curve[:, 0], 0, r.steps, "a step")
        _finite(cost, "column mission_time_s row ", r.cost_curve[:, 1])


def _reach(r: Result) -> float | None:
    """How far from its robot a sensor measures, per axis (``None``: a sensor of the user's,
    whose reach is unknown)."""
    s = r.config.sensing
    if s.kind == "point":
        return 0.0
    if s.kind != "footprint":
        return None
    size = s.size if s.shape == "square" else s.radius
    if size is None:
        return None
    return float(size) / 2.0 if s.shape == "square" else float(size)


def _check_measured_points(d: Path, r: Result) -> None:
    """Each measured point is where its robot was during its iteration (at its start, or along
    its steps when the sensor measures along them)."""
    reach = _reach(r)
    rows = r.measurements
    if reach is None or not len(rows):
        return
    scale = max(1.0, *(abs(float(v)) for v in r.world.domain))
    reach += 1e-9 * scale
    it = r.iteration
    for k in np.unique(rows[:, 0]).astype(int):
        first = int(np.searchsorted(it, k, side="left")) - 1  # the step the iteration starts at
        last = max(first, int(np.searchsorted(it, k, side="right")) - 1)
        seg = r.positions[first : last + 1]
        lo, hi = seg.min(axis=0) - reach, seg.max(axis=0) + reach  # (n, 2) boxes
        mine = np.flatnonzero(rows[:, 0] == k)
        robot = rows[mine, 1].astype(np.intp)
        pts = rows[mine, 2:4]
        ok = np.all((pts >= lo[robot]) & (pts <= hi[robot]), axis=1)
        if not ok.all():
            j = int(mine[np.flatnonzero(~ok)[0]])
            raise ConfigError(
                f"{d / schema.MEASUREMENTS}: row {j + 1} has robot {int(rows[j, 1])} measure at "
                f"{_show(rows[j, 2:4])} in iteration {k}, where {schema.TRAJECTORY} never has it "
                "(the file is of another run)"
            )


def _check_counts(d: Path, r: Result, data: dict[str, Any]) -> None:
    counts = (
        ("robots", r.positions.shape[1], schema.TRAJECTORY, "robots"),
        ("iterations", r.iterations, schema.METRICS, "rows"),
        ("steps", r.steps, schema.TRAJECTORY, "steps"),
        ("measurements", len(r.measurements), schema.MEASUREMENTS, "rows"),
    )
    for key, have, name, what in counts:
        if key in data and data[key] != have:
            raise ConfigError(
                f"{d / name}: {have} {what}, but {schema.SUMMARY} counts {data[key]!r} {key}; "
                "the files are of different runs"
            )


def check_run(
    directory: str | Path,
    result: Result,
    summary: dict[str, Any],
    trajectory: dict[str, np.ndarray],
) -> None:
    """Raise :class:`ConfigError` naming the file and the value for the first problem of a run
    directory read into ``result`` (``summary`` and ``trajectory``: its ``summary.json`` and
    ``trajectory.npz`` as read); see the module."""
    d = Path(directory)
    _check_trajectory(d, result, trajectory)
    _check_grids(d, result)
    _check_tables(d, result)
    _check_counts(d, result, summary)
    _check_measured_points(d, result)
    for key, found, want in summary_differences(summary, result)[:1]:
        raise ConfigError(
            f"{d / schema.SUMMARY}: {key} is {found!r}, the run's files give {want!r}"
        )
