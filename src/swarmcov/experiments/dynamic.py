"""Metrics in time, for fields that move: what a :class:`~swarmcov.record.Result` says about
the coverage of a moving truth.

A mission on a time-varying field scores every metrics row against the truth of the row's
time (``cost_true``, ``cost_normalized``, ``mse``), and with ``metrics.cost_every_steps = k``
records the cost against the truth of each ``k``-th step (``Result.cost_curve``). From these:

- :func:`cost_curve`: the normalised cost over mission time, ``(t, cost_normalized)``, at
  every recorded step when recorded, else at every metrics row. On a moving field
  ``cost_normalized`` is ``H(p(t), phi_t) / H(p(0), phi_t)``: the cost over that of the start
  positions on the same truth (below 1: better than staying put), which is the static
  definition when the field does not move;
- :func:`time_averaged_cost`: the mean of that curve over its time span (trapezoidal);
- :func:`estimate_rmse`: the estimate's RMSE against the current truth at each row,
  ``sqrt(mse)`` (over the free cells);
- :func:`dynamic_regret`: ``integral (H(t) - H*(t)) dt`` against an oracle's run ``H*``
  (``controller.name = "clairvoyant"``, which decides on the truth of its observation's time,
  so it follows the field as it moves), both curves linear between their samples, over the
  time both cover, in cost times seconds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["cost_curve", "dynamic_regret", "estimate_rmse", "time_averaged_cost"]


def _curve(result: Any, column: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, value)``: column 2 (true cost) or 3 (normalised) of the cost curve, or of the
    metrics rows when none was recorded."""
    curve = np.asarray(result.cost_curve, dtype=float).reshape(-1, 4)
    if len(curve):
        return curve[:, 1], curve[:, column]
    m = result.metrics
    key = "cost_true" if column == 2 else "cost_normalized"
    return np.asarray(m["mission_time_s"], dtype=float), np.asarray(m[key], dtype=float)


def _trapezoid(v: np.ndarray, t: np.ndarray) -> float:
    """The trapezoidal integral of ``v`` over ``t`` (numpy's ``trapezoid`` is numpy >= 2)."""
    return float(np.sum((v[1:] + v[:-1]) * np.diff(t)) / 2.0)


def cost_curve(result: Any) -> tuple[np.ndarray, np.ndarray]:
    """The normalised true cost over mission time, ``(t (k,), cost_normalized (k,))``, at the
    recorded steps (else the metrics rows)."""
    return _curve(result, 3)


def time_averaged_cost(result: Any) -> float:
    """The mean of :func:`cost_curve` over its time span, trapezoidal (its one value for a
    single sample; nan for none)."""
    t, v = cost_curve(result)
    if len(t) == 0:
        return math.nan
    if len(t) < 2 or t[-1] <= t[0]:
        return float(v[-1])
    return _trapezoid(v, t) / float(t[-1] - t[0])


def estimate_rmse(result: Any) -> np.ndarray:
    """The estimate's RMSE against the truth of each metrics row's time, ``(iterations,)``."""
    return np.sqrt(np.asarray(result.metrics["mse"], dtype=float))


def dynamic_regret(result: Any, oracle: Any) -> float:
    """``integral (H(t) - H*(t)) dt`` (true costs) of ``result`` against ``oracle``'s run of
    the same field, both linear between their samples, over the time both curves cover.
    Positive when ``result`` covers worse than the oracle."""
    ta, va = _curve(result, 2)
    tb, vb = _curve(oracle, 2)
    if not (len(ta) and len(tb)):
        return 0.0
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if hi <= lo:
        return 0.0
    t = np.union1d(ta[(ta >= lo) & (ta <= hi)], tb[(tb >= lo) & (tb <= hi)])
    t = np.union1d(t, [lo, hi])
    gap = np.interp(t, ta, va) - np.interp(t, tb, vb)
    return _trapezoid(gap, t)
