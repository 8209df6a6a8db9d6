"""What the replay page embeds: :func:`replay_data` turns a run into one JSON-ready dict.

Nothing is recomputed: the per-iteration estimate, variance, Voronoi labels and generators are
the mission's ``history``; routes, goals and decisions are those of ``trajectory.npz``. Only the
robots' speeds are derived, from consecutive recorded positions over the time step, at full
resolution before the frames are subsampled (:func:`frame_steps`).

Keys of the dict (arrays as :func:`~swarmcov.replay.encode.encode_array` objects, shapes with
``F`` frames, ``K`` iterations, ``n`` robots, grid ``(ny, nx)``, ``P`` route points):

- ``domain`` ``[xmin, xmax, ymin, ymax]``, ``grid`` ``{"nx", "ny", "spacing"}``, ``obstacles``
  ``[[x, y, r], ...]``, ``free (ny, nx)`` uint8, ``truth (ny, nx)`` float32;
- ``robots`` ``{"count", "radius", "clearance"}``;
- ``frames``: ``step (F,)`` int32 (navigation step of each frame), ``time (F,)`` float32,
  ``iteration (F,)`` int32 (1-based iteration shown, the start step shows iteration 1),
  ``positions (F, n, 2)`` float32, ``speed (F, n)`` float32, and for robots with a heading
  (``robots.dynamics = "unicycle"``) ``heading (F, n)`` float32 radians; ``stride``,
  ``steps``;
- ``history``: ``mean``/``variance (K, ny, nx)`` (float32, or quantised: ``encoding``),
  ``labels (K, ny, nx)``, ``generators``/``goals (K, n, 2)`` float32, ``explore (K, n)`` uint8,
  ``route_offsets (K * n + 1,)`` int32 and ``route_points (P, 2)`` float32 (robot ``i``'s route
  in iteration ``k`` is ``route_points[offsets[k*n+i]:offsets[k*n+i+1]]``, from its position at
  the start of the iteration);
- ``ranges``: colour ranges ``{"field": [lo, hi], "variance": [lo, hi]}`` over the free cells;
- ``notes``: sentences the page shows (the subsampling, the encoding).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..record import Result
from ..viz.rundata import RunData
from .encode import encode_array, encode_labels, quantize

__all__ = [
    "DEFAULT_MAX_FRAMES",
    "check_max_frames",
    "FIELD_BUDGET_BYTES",
    "FIELD_ENCODINGS",
    "frame_steps",
    "robot_speeds",
    "replay_data",
]

#: Default cap on the number of frames (navigation steps shown).
DEFAULT_MAX_FRAMES = 2000
#: ``"auto"`` stores the per-iteration estimate and variance as float32 while both fit in this
#: many bytes, else in 16 bits, else in 8 bits.
FIELD_BUDGET_BYTES = 6_000_000
FIELD_ENCODINGS = ("auto", "float32", "uint16", "uint8")


def check_max_frames(max_frames: int) -> int:
    """``max_frames`` as an int; :class:`ConfigError` unless it is an integer >= 2."""
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)):
        raise ConfigError(f"--max-frames: must be an integer, got {max_frames!r}")
    if max_frames < 2:
        raise ConfigError(f"--max-frames: must be at least 2, got {max_frames}")
    return int(max_frames)


def frame_steps(steps: int, max_frames: int) -> tuple[np.ndarray, int]:
    """The navigation steps shown, ``(F,)`` int64, and the stride between them: every
    ``stride``-th of ``0..steps`` with ``stride = ceil(steps / (max_frames - 1))``, the last step
    appended when the stride does not reach it; ``F <= max_frames`` (``max_frames >= 2``)."""
    check_max_frames(max_frames)
    if steps <= 0:
        return np.zeros(1, dtype=np.int64), 1
    stride = max(1, math.ceil(steps / (int(max_frames) - 1)))
    idx = np.arange(0, steps + 1, stride, dtype=np.int64)
    if idx[-1] != steps:
        idx = np.append(idx, steps)
    return idx, stride


def robot_speeds(positions: np.ndarray, time: np.ndarray) -> np.ndarray:
    """Speed of every robot at every step ``(S, n)``: the distance from the previous recorded
    position over the time between them (0 at the first step, and where no time passed)."""
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(time, dtype=np.float64)
    out = np.zeros(p.shape[:2])
    if len(t) > 1:
        dist = np.linalg.norm(np.diff(p, axis=0), axis=2)
        dt = np.diff(t)[:, None]
        out[1:] = np.divide(dist, dt, out=np.zeros_like(dist), where=dt > 0)
    return out


def _ordinal(k: int) -> str:
    if k % 100 in (11, 12, 13):
        return f"{k}th"
    return f"{k}{ {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th') }"


def _frames_note(stride: int, frames: int, steps: int) -> str:
    if stride == 1:
        return f"Showing all {steps:,} navigation steps ({frames:,} frames)."
    return (
        f"Showing every {_ordinal(stride)} step of {steps:,} navigation steps "
        f"({frames:,} frames, the last step included); pass --max-frames to change the cap."
    )


def _range(arrays: list[np.ndarray]) -> list[float]:
    vals = [a[np.isfinite(a)] for a in arrays]
    vals = [v for v in vals if v.size]
    if not vals:
        return [0.0, 1.0]
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    return [lo, hi if hi > lo else lo + 1.0]


def _fields(history: dict[str, np.ndarray], encoding: str) -> tuple[dict[str, Any], str | None]:
    mean, var = history["mean"], history["variance"]
    if encoding not in FIELD_ENCODINGS:
        raise ConfigError(
            f"replay: field encoding must be one of {', '.join(FIELD_ENCODINGS)}, got {encoding!r}"
        )
    if encoding == "auto":
        size = mean.size + var.size
        encoding = next(
            (e for e, b in (("float32", 4), ("uint16", 2)) if size * b <= FIELD_BUDGET_BYTES),
            "uint8",
        )
    if encoding == "float32":
        out = {"mean": encode_array(mean, "float32"), "variance": encode_array(var, "float32")}
        return out, None
    bits = 16 if encoding == "uint16" else 8
    # Quantise over the whole array's range (not only the free cells), so decoding is close
    # everywhere.
    m_lo, m_hi = _range([mean])
    v_lo, v_hi = _range([var])
    out = {"mean": quantize(mean, bits, m_lo, m_hi), "variance": quantize(var, bits, v_lo, v_hi)}
    note = (
        f"Estimate and variance stored in {bits} bits (steps of "
        f"{(m_hi - m_lo) / ((1 << bits) - 1):.3g} and {(v_hi - v_lo) / ((1 << bits) - 1):.3g}) "
        "to keep the file small."
    )
    return out, note


def _routes(run: RunData) -> tuple[np.ndarray, np.ndarray]:
    offsets = [0]
    points = []
    for k in range(1, run.iterations + 1):
        for route in run.routes(k):
            points.append(route)
            offsets.append(offsets[-1] + len(route))
    pts = np.vstack(points) if points else np.zeros((0, 2))
    return np.asarray(offsets, dtype=np.int64), pts


def replay_data(
    source: str | os.PathLike[str] | Result | RunData,
    *,
    max_frames: int = DEFAULT_MAX_FRAMES,
    field_encoding: str = "auto",
) -> dict[str, Any]:
    """The replay's data for a run directory, a ``Result`` or a ``RunData`` (see the module
    docstring for the keys). Raises :class:`ConfigError` for a run without history."""
    check_max_frames(max_frames)  # before the run is read
    run = RunData.open(source)
    run.require_history()
    r = run.result
    world = run.world
    free = np.asarray(world.free, dtype=bool)
    hist = r.history
    n = run.robots

    idx, stride = frame_steps(r.steps, max_frames)
    speed = robot_speeds(r.positions, r.time)
    shown_iteration = np.clip(np.asarray(r.iteration)[idx], 1, run.iterations)

    ranges = {
        "field": _range([r.true_field[free], hist["mean"][:, free]]),
        "variance": _range([hist["variance"][:, free]]),
    }
    fields, field_note = _fields(hist, field_encoding)
    offsets, points = _routes(run)
    notes = [_frames_note(stride, len(idx), r.steps)]
    if field_note:
        notes.append(field_note)

    return {
        "format": "swarmcov-replay",
        "version": 1,
        "title": run.label(),
        "domain": [float(v) for v in world.domain],
        "grid": {"nx": int(world.nx), "ny": int(world.ny), "spacing": float(world.spacing)},
        "obstacles": [[float(v) for v in row] for row in world.obstacles],
        "free": encode_array(free, "uint8"),
        "truth": encode_array(r.true_field, "float32"),
        "robots": {"count": n, "radius": run.radius, "clearance": run.clearance},
        "iterations": run.iterations,
        "frames": {
            "steps": int(r.steps),
            "stride": int(stride),
            "step": encode_array(idx, "int32"),
            "time": encode_array(np.asarray(r.time)[idx], "float32"),
            "iteration": encode_array(shown_iteration, "int32"),
            "positions": encode_array(np.asarray(r.positions)[idx], "float32"),
            "speed": encode_array(speed[idx], "float32"),
            **(
                {"heading": encode_array(np.asarray(r.extras["heading"])[idx], "float32")}
                if "heading" in r.extras
                else {}
            ),
        },
        "history": {
            **fields,
            "labels": encode_labels(hist["labels"], n),
            "generators": encode_array(hist["generators"], "float32"),
            "goals": encode_array(r.goals, "float32"),
            "explore": encode_array(np.asarray(r.explore, dtype=bool), "uint8"),
            "route_offsets": encode_array(offsets, "int32"),
            "route_points": encode_array(points, "float32"),
        },
        "ranges": ranges,
        "notes": notes,
    }
