"""All or nothing: what :class:`~swarmcov.Mission` saves before a call that changes it
(:meth:`~swarmcov.Mission.step`, :meth:`~swarmcov.Mission.observe`,
:meth:`~swarmcov.Mission.act`) and restores when that call raises.

Nothing large is copied: the state's arrays are replaced, never changed in place, so a shallow
copy of the record keeps them; the recorder cuts its lists back to their saved lengths; the
stages' attributes are restored from a shallow copy of their ``__dict__``. The estimator, once
the call has reached it, is rebuilt by replaying its calls (as long as the estimation so far
took), which gives its state bit for bit.
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .blas import one_blas_thread

if TYPE_CHECKING:  # pragma: no cover
    from .engine import Mission

__all__ = ["checkpoint", "roll_back"]


def checkpoint(mission: Mission) -> dict[str, Any]:
    """What :func:`roll_back` restores."""
    m = mission
    return {
        "state": replace(m._state),
        "rng": m.rng.bit_generator.state,
        "recorder": m.recorder.checkpoint(),
        "estimator_calls": len(m._estimator_calls),
        "flags": (m._below_threshold, m._posterior_stale, m._along, m._pending),
        "truth": (m.truth, m._truth_t, m.recorder.initial_cost),
        "stages": [
            dict(vars(stage)) if hasattr(stage, "__dict__") else None for stage in m._stages()
        ],
        "radio": _radio_checkpoint(m),
    }


def _radio_checkpoint(m: Mission) -> tuple[Any, ...] | None:
    """The network's state (copied), the robots' estimator calls, the disagreement rows and
    the robots' own observations; None without a radio."""
    if m.network is None or m.robot_estimators is None:
        return None
    return (m.network.checkpoint(), m.robot_estimators.checkpoint(), len(m._disagreement), m._views)


def roll_back(mission: Mission, saved: dict[str, Any]) -> None:
    """Back to ``saved`` (a :func:`checkpoint` of ``mission``)."""
    m = mission
    for f in fields(m._state):
        setattr(m._state, f.name, getattr(saved["state"], f.name))
    m.rng.bit_generator.state = saved["rng"]
    m.recorder.restore(saved["recorder"])
    m._below_threshold, m._posterior_stale, m._along, m._pending = saved["flags"]
    m.truth, m._truth_t, m.recorder.initial_cost = saved["truth"]
    for stage, attributes in zip(m._stages(), saved["stages"], strict=True):
        if attributes is not None:
            vars(stage).clear()
            vars(stage).update(attributes)
    if saved["radio"] is not None:
        assert m.network is not None and m.robot_estimators is not None
        network, estimators, rows, m._views = saved["radio"]
        m.network.restore(network)
        m.robot_estimators.restore(estimators)  # after the network: it replays its holdings
        del m._disagreement[rows:]
    n = saved["estimator_calls"]
    if len(m._estimator_calls) > n:  # the call reached the estimator: replay its calls
        del m._estimator_calls[n:]
        measurements = m.recorder.measurements
        with one_blas_thread():
            estimator = m._new_estimator()
            for call in m._estimator_calls:
                if call is None:
                    estimator.grid_mean_variance()
                elif isinstance(call, float):  # a temporal estimator's read at that time
                    estimator.grid_mean_variance(call)
                else:
                    rows = measurements[call[0] : call[1]]
                    points = np.ascontiguousarray(rows[:, 2:4])
                    values = np.ascontiguousarray(rows[:, 4])
                    if len(call) == 3:  # with the measurements' times
                        estimator.add(points, values, call[2])
                    else:
                        estimator.add(points, values)
        m.estimator = estimator
