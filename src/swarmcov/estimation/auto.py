"""The exact GP while it is affordable, the cells estimator beyond (method ``"auto"``), and
the rule that gives long missions of the default ``"exact"`` this behaviour.

:class:`AutoGaussianProcess` returns the results of
:class:`~swarmcov.estimation.exact.GaussianProcess` while the measurements are no more than
:func:`exact_limit` of the grid (the grid's cell count, or more while the exact GP's state fits
in :data:`EXACT_STATE_BYTES`), those of :class:`~swarmcov.estimation.cells.CellGaussianProcess`
from then on. :func:`resolve_method` is the rule: a mission configured with ``"exact"`` that
plans more measurements than that limit runs ``"auto"``; until the limit both give the same bits.

Shapes: points ``(m, 2)``, values ``(m,)``, predictions ``(q,)``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError
from .base import FromConfig, as_points, as_values, one_blas_thread
from .cells import CellGaussianProcess
from .exact import GaussianProcess

if TYPE_CHECKING:
    from ..config import Config

__all__ = ["EXACT_STATE_BYTES", "AutoGaussianProcess", "exact_limit", "resolve_method"]

EXACT_STATE_BYTES = 256 * 2**20
"""The exact GP's state allowed to grow this large (bytes, counted as
:func:`swarmcov.config.estimate_memory` counts it: ``8 (m^2 / 2 + m q)`` for ``m``
measurements on ``q`` grid cells, the Cholesky factor and the grid solve) before ``"auto"``
switches to the cells estimator: 6,064 measurements on the 2,500 cells of the presets."""


def exact_limit(grid_points: int) -> int:
    """Most measurements :class:`AutoGaussianProcess` keeps the exact GP for on a grid of
    ``grid_points`` cells: the largest ``m`` whose state ``8 (m^2 // 2 + m q)`` fits in
    :data:`EXACT_STATE_BYTES`, and never fewer than ``q`` (a grid that large switches at its
    cell count)."""
    q = int(grid_points)
    if q < 0:
        raise ConfigError(f"estimation: grid_points must be >= 0, got {grid_points!r}")
    floats = EXACT_STATE_BYTES // 8
    m = math.isqrt(q * q + 2 * floats) - q
    while m * m // 2 + m * q > floats:
        m -= 1
    while (m + 1) * (m + 1) // 2 + (m + 1) * q <= floats:
        m += 1
    return max(q, m)


def resolve_method(config: Config) -> str:
    """The estimator a mission of ``config`` uses: ``estimation.method``, except that
    ``"exact"`` becomes ``"auto"`` when the mission plans more measurements
    (:func:`swarmcov.config.resources.measurement_count`: robots x iterations x (1 + the
    along-track measurements of an iteration)) than :func:`exact_limit` of its grid.

    Until that many measurements ``"auto"`` gives the same bits as ``"exact"`` (and a mission
    that plans no more never reaches them), so the rule only changes missions that would have
    grown the exact GP's state past :data:`EXACT_STATE_BYTES`; their memory stays bounded from
    there on (the cells estimator's state does not grow), at the cells estimator's accuracy
    (measurements snapped to cell centres). The presets as shipped stay ``"exact"``.
    """
    from ..config.resources import measurement_count
    from ..world import World

    method = config.estimation.method
    if method != "exact":
        return method
    xmin, xmax, ymin, ymax = config.world.domain
    ny, nx = World(domain=(xmin, xmax, ymin, ymax), spacing=config.world.spacing).shape
    return "auto" if measurement_count(config) > exact_limit(nx * ny) else method


class AutoGaussianProcess(FromConfig):
    """The exact GP while it is affordable, the cells estimator beyond.

    Until the number of measurements exceeds ``switch_at`` (default: :func:`exact_limit` of the
    attached grid's point count), results are those of :class:`GaussianProcess` on the raw
    measurements;
    from the add that crosses it on, they are those of :class:`CellGaussianProcess` (the exact
    GP on the measurements snapped to the grid), and the exact estimator is dropped. The cells
    estimator is fed from the first measurement, so the switch itself costs nothing; until then
    each add costs both estimators'. Beyond the switch point the exact GP's memory (``m q``
    floats for the grid posterior, or ``m`` times the basis rank; ``m^2 / 2`` for the factor)
    keeps growing past the cells estimator's fixed state (``q^2`` floats, or ``r^2`` in weight
    space), and so does its cost per add, while the cells one does not.

    The switch changes the model from raw to snapped positions: the posterior moves by the
    effect of moving each measurement to its cell centre (at most half a cell), which
    ``bench/bench_gp_scale.py`` reports. Without an attached grid the estimator stays exact.

    ``add``, ``attach_grid``, ``predict`` and ``grid_mean_variance`` run with BLAS limited to
    one thread, as those of both estimators do, whatever the process's setting.
    """

    def __init__(
        self,
        kernel: str = "gaussian",
        scale: float = 0.04,
        noise_variance: float = 0.01,
        switch_at: int | None = None,
    ) -> None:
        self._exact: GaussianProcess | None = GaussianProcess(kernel, scale, noise_variance)
        self._cells = CellGaussianProcess(kernel, scale, noise_variance)
        self.kernel, self.scale = self._cells.kernel, self._cells.scale
        self.noise_variance = self._cells.noise_variance
        if switch_at is not None and (
            isinstance(switch_at, bool) or not isinstance(switch_at, (int, np.integer))
        ):
            raise ConfigError(f"estimation: switch_at must be an integer, got {switch_at!r}")
        if switch_at is not None and switch_at < 0:
            raise ConfigError(f"estimation: switch_at must be >= 0, got {switch_at!r}")
        self._switch_at = switch_at
        self._grid_attached = False

    def __repr__(self) -> str:
        return (
            f"AutoGaussianProcess(kernel={self.kernel!r}, scale={self.scale!r}, "
            f"noise_variance={self.noise_variance!r}, n_points={self.n_points}, "
            f"method={self.method!r})"
        )

    @property
    def method(self) -> str:
        """``"exact"`` or ``"cells"``: the estimator whose results are returned."""
        return "exact" if self._exact is not None else "cells"

    @property
    def switch_at(self) -> int | None:
        """Number of measurements beyond which the cells estimator is used."""
        if self._switch_at is not None:
            return int(self._switch_at)
        return exact_limit(len(self._cells.counts_)) if self._grid_attached else None

    @property
    def n_points(self) -> int:
        """Number of measurements added."""
        return self._exact.n_points if self._exact is not None else self._cells.n_points

    @property
    def active(self) -> GaussianProcess | CellGaussianProcess:
        """The estimator whose results are returned."""
        return self._exact if self._exact is not None else self._cells

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        """As :meth:`CellGaussianProcess.attach_grid` (only before the first measurement)."""
        if self.n_points:
            raise RuntimeError("estimation: the auto estimator's grid cannot change after add()")
        self._cells.attach_grid(grid)
        if self._exact is not None:
            self._exact.attach_grid(grid)
        self._grid_attached = True

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        """Add measurements ``values`` ``(m,)`` at ``points`` ``(m, 2)``; may switch to cells."""
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        if self._exact is None:
            self._cells.add(pts, vals)
            return
        limit = self.switch_at
        if not self._grid_attached or limit is None:
            self._exact.add(pts, vals)
            return
        self._cells.add(pts, vals)
        if self._exact.n_points + pts.shape[0] > limit:
            self._exact = None
        else:
            self._exact.add(pts, vals)

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` at ``points`` ``(q, 2)``."""
        return self.active.predict(points)

    @one_blas_thread
    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the attached grid."""
        return self.active.grid_mean_variance()
