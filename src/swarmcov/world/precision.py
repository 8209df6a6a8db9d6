"""The magnitudes a world can have: its coordinates against its smallest lengths.

Positions, obstacles and every file of a run are float64 in world coordinates. Near a
coordinate of magnitude ``A`` float64 numbers are ``u = np.spacing(A)`` apart (``1.5e-8`` at
``1e8``, ``2.2e-16`` at 1). The mission works relative to the domain's corner (the navigator's
``origin``), where positions keep their precision, and rounds them to world coordinates once
per step; that rounding moves a position by at most ``u / 2`` per coordinate, a distance by at
most ``1.5 u``, so the navigator keeps :data:`~swarmcov.navigation.safety.COORD_ULPS` (64)
spacings ``u`` as its least margin and the recorded clearances cannot fall below zero.

For that margin to be negligible, and for a step, an arrival threshold and a grid cell to be
resolved in world coordinates, every length of the world must span many spacings ``u``:
:func:`check_precision` requires each of ``robots.radius``, ``robots.clearance`` (when not 0),
``world.spacing``, ``navigation.delta`` and one step ``navigation.v_max * navigation.dt`` to be
at least :data:`MIN_SPACINGS` (``2**16``) spacings ``u`` of the domain's largest coordinate. The
margin is then at most ``2**-10`` of the smallest of them (0.1 %), and a step is resolved to
``2**-16`` of its length, far finer than the stall detector's threshold (0.4 of a step over
:data:`~swarmcov.mission.recorder.STALL_WINDOW` steps). Scenario 1 (smallest length 0.01)
passes up to coordinates of about ``1e10``; scaled by ``1e-6`` (smallest length ``1e-8``)
and translated to ``1e8``, where ``u`` is about the robot's radius, it is refused.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["MIN_SPACINGS", "check_precision"]

#: Float64 spacings of the domain's largest coordinate that each length of the world must span.
MIN_SPACINGS = 2.0**16


def _lengths(config: Any) -> list[tuple[str, float]]:
    rc, nc = config.robots, config.navigation
    lengths = [("robots.radius", float(rc.radius))]
    if rc.clearance > 0:
        lengths.append(("robots.clearance", float(rc.clearance)))
    lengths += [
        ("world.spacing", float(config.world.spacing)),
        ("navigation.delta", float(nc.delta)),
        ("navigation.v_max * navigation.dt (one step)", float(nc.v_max) * float(nc.dt)),
    ]
    return lengths


def check_precision(config: Any, domain: tuple[float, float, float, float]) -> None:
    """Raise :class:`~swarmcov.errors.ConfigError` when a length of ``config`` spans fewer than
    :data:`MIN_SPACINGS` float64 spacings of the largest coordinate of ``domain``
    ``(xmin, xmax, ymin, ymax)`` (the world's, in world coordinates): there, rounding to world
    coordinates is no longer negligible against the clearances (see the module)."""
    scale = max(abs(float(x)) for x in domain)
    u = float(np.spacing(scale))
    name, length = min(_lengths(config), key=lambda item: item[1])
    if length >= MIN_SPACINGS * u:
        return
    where = "world.map (its extent)" if config.world.map is not None else "world.domain"
    raise ConfigError(
        f"{where}: coordinates up to {scale:.6g} are {u:.3g} apart in float64, too coarse for "
        f"{name} = {length:.6g}: each length of the world must be at least "
        f"{MIN_SPACINGS:.0f} such spacings ({MIN_SPACINGS * u:.3g}) for the clearance "
        "guarantee; move the domain nearer to 0 or use a larger unit"
    )
