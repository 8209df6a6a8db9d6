"""Gaussian features that drift and reflect at the edges (``[field] kind = "drifting"``).

Each feature is a CoverageControl-style circular bivariate normal density (its ``CircularBND``:
mean, ``sigma``, and a ``weight`` that is its mass over the plane) whose mean moves with its own
constant velocity and reflects elastically at the edges of a box (``field.extent``, by default
the world's domain)::

    phi(x, t) = sum_k w_k N(x; m_k(t), sigma_k^2 I)
    m_k(t)    = fold(m_k(0) + v_k t)

``fold`` is the triangle wave of period ``2 L`` on each axis of the box ``[lo, lo + L]``
(:func:`reflect`): a point that crosses an edge comes back with its velocity's normal component
reversed, as a billiard ball. The density itself is not reflected: a feature near an edge spills
over it, as a CoverageControl feature does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..config.rules import rows
from .mixture import GaussianMixtureField

__all__ = ["FEATURE_COLUMNS", "DriftingField", "DriftingParams", "drifting_field", "reflect"]

FEATURE_COLUMNS = ("mx", "my", "sigma", "weight", "vx", "vy")
"""The columns of :attr:`DriftingField.features` and of a row of ``field.features``."""

Features = rows(6, "[x, y, sigma, weight, vx, vy]")


class DriftingParams(BaseModel):
    """``features``: rows ``[x, y, sigma, weight, vx, vy]`` (metres, metres, metres, mass,
    metres per second); the means start inside ``field.extent`` (default: the domain), in
    which they move and reflect."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    features: Features = ()  # type: ignore[valid-type]


def reflect(start: np.ndarray, velocity: np.ndarray, t: float, lo: Any, hi: Any) -> np.ndarray:
    """Where points starting at ``start`` and moving at ``velocity`` are at time ``t``, reflected
    elastically at ``lo`` and ``hi`` (per axis, broadcast): the triangle wave
    ``lo + L - |((start - lo + v t) mod 2L) - L|`` with ``L = hi - lo``."""
    lo = np.asarray(lo, dtype=float)
    length = np.asarray(hi, dtype=float) - lo
    s = np.mod(np.asarray(start, dtype=float) - lo + np.asarray(velocity, dtype=float) * t,
               2.0 * length)  # fmt: skip
    return lo + length - np.abs(s - length)


@dataclass(frozen=True, eq=False)
class DriftingField:
    """``features (k, 6)`` of :data:`FEATURE_COLUMNS` moving in ``extent`` ``(xmin, xmax, ymin,
    ymax)``; ``field(points (q, 2), t) -> (q,)``."""

    features: np.ndarray
    extent: tuple[float, float, float, float]

    time_varying: ClassVar[bool] = True
    Params: ClassVar[type] = DriftingParams

    @classmethod
    def from_config(cls, config: Any, world: Any) -> DriftingField:
        """The registry's factory (``field.kind = "drifting"``): :func:`drifting_field`."""
        return drifting_field(config, world)

    def __post_init__(self) -> None:
        f = np.array(self.features, dtype=float).reshape(-1, 6)
        if not np.isfinite(f).all() or np.any(f[:, 2] <= 0):
            raise ValueError("features: need finite values and sigma > 0")
        xmin, xmax, ymin, ymax = (float(v) for v in self.extent)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"extent: need xmin < xmax and ymin < ymax, got {self.extent}")
        f.setflags(write=False)
        object.__setattr__(self, "features", f)
        object.__setattr__(self, "extent", (xmin, xmax, ymin, ymax))

    def means(self, t: float) -> np.ndarray:
        """The features' means at time ``t``, ``(k, 2)``."""
        xmin, xmax, ymin, ymax = self.extent
        f = self.features
        return reflect(f[:, 0:2], f[:, 4:6], float(t), (xmin, ymin), (xmax, ymax))

    def mixture(self, t: float) -> GaussianMixtureField:
        """The field at time ``t`` as a :class:`GaussianMixtureField`."""
        f = self.features
        m = self.means(t)
        k = len(f)
        return GaussianMixtureField(
            np.column_stack([m, f[:, 2], f[:, 2], np.zeros(k), f[:, 3]]).reshape(-1, 6)
        )

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """phi at ``points (q, 2)`` and time ``t`` (seconds), ``(q,)``."""
        if not np.isfinite(t):
            raise ValueError(f"t: must be finite, got {t!r}")
        return self.mixture(t)(points)


def drifting_field(config: Any, world: Any) -> DriftingField:
    """``[field] kind = "drifting"``: :class:`DriftingField` in ``field.extent`` (default: the
    world's domain). A configuration without ``features`` (one written for another kind) gives
    its bumps as still features, the CircularBNDs of ``swarmcov world export``."""
    from ..config.world_schema import MAX_FIELD_WEIGHT
    from ..errors import ConfigError

    f = config.field
    extent = tuple(f.extent) if f.extent is not None else tuple(world.domain)
    features = f.params.get("features")
    if features is None:
        from .coverage_control import environment_from_bumps

        bnds = environment_from_bumps(np.asarray(f.bumps, dtype=float).reshape(-1, 3), f.scale)
        b = bnds.bnds
        rows_ = np.column_stack([b[:, 0], b[:, 1], b[:, 2], b[:, 5], np.zeros((len(b), 2))])
        return DriftingField(rows_.reshape(-1, 6), extent)  # type: ignore[arg-type]
    arr = np.asarray(features, dtype=float).reshape(-1, 6)
    xmin, xmax, ymin, ymax = extent
    for k, row in enumerate(arr.tolist()):
        x, y, sigma, w = row[:4]
        if not sigma > 0:
            raise ConfigError(f"field.features[{k}]: sigma must be > 0, got {sigma!r}")
        if abs(w) > MAX_FIELD_WEIGHT:
            raise ConfigError(
                f"field.features[{k}]: weight must satisfy |weight| <= {MAX_FIELD_WEIGHT:g} "
                f"(a finite field), got {w!r}"
            )
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            where = "field.extent" if f.extent is not None else "the domain"
            raise ConfigError(
                f"field.features[{k}]: the mean must start inside {where} "
                f"{list(extent)}, got [{x!r}, {y!r}]"
            )
    return DriftingField(arr, extent)  # type: ignore[arg-type]
