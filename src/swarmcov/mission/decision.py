"""The check of a decision given to :meth:`~swarmcov.Mission.act` from outside the mission."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers import Decision

__all__ = ["check_decision"]


def check_decision(decision: Any, n: int, needed: bool, iteration: int) -> Decision | None:
    """``decision`` (a :class:`Decision`, the goals ``(n, 2)`` alone, or None where no
    decision is ``needed``) as a :class:`Decision` of float64 goals and bool decisions
    (copies); ``TypeError`` or ``ValueError`` naming what is wrong."""
    if decision is None:
        if needed:
            raise TypeError(
                f"mission.act: iteration {iteration} needs a decision: a Decision or goals "
                f"({n}, 2), got None"
            )
        return None
    if isinstance(decision, Decision):
        name, goals, explore = "decision.goals", decision.goals, decision.explore
    else:
        name, goals, explore = "goals", decision, np.zeros(n, dtype=bool)
    try:
        goals, explore = np.asarray(goals), np.asarray(explore)
    except (TypeError, ValueError) as exc:  # a ragged list, say
        raise TypeError(f"mission.act: {name} must be an array of shape ({n}, 2): {exc}") from None
    if goals.dtype.kind not in "iuf":
        raise TypeError(f"mission.act: {name} must be real numbers, got dtype {goals.dtype}")
    if goals.shape != (n, 2):
        raise ValueError(f"mission.act: {name} must have shape ({n}, 2), got {goals.shape}")
    goals = goals.astype(float)
    bad = np.flatnonzero(~np.isfinite(goals).all(axis=1))
    if len(bad):
        raise ValueError(
            f"mission.act: {name} must be finite, got {goals[bad[0]].tolist()} for robot {bad[0]}"
        )
    if explore.dtype != np.bool_:
        raise TypeError(f"mission.act: decision.explore must be bool, got dtype {explore.dtype}")
    if explore.shape != (n,):
        raise ValueError(
            f"mission.act: decision.explore must have shape ({n},), got {explore.shape}"
        )
    return Decision(goals=goals, explore=explore.copy())
