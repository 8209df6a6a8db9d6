"""Exact GP regression, updated incrementally (:class:`GaussianProcess`, method ``"exact"``).

The Cholesky factor of ``K + s^2 I`` is extended by a block update when measurements arrive,
never refitted (:class:`~swarmcov.estimation.factor.Factor`). With the grid attached
(``attach_grid``) its posterior there is kept up to date: with ``V = L^{-1} K(X, grid)`` stored,
``m_new`` new measurements cost ``O(m_new * m * q)`` rather than ``O(m^2 q)``; memory and cost
grow with the number of measurements ``m``.

Shapes: points ``(m, 2)``, values ``(m,)``, predictions ``(q,)``.
"""

from __future__ import annotations

import numpy as np

from .base import (
    FromConfig,
    as_points,
    as_values,
    check_kernel,
    check_noise,
    one_blas_thread,
    readonly,
)
from .factor import Factor

__all__ = ["GaussianProcess"]


class GaussianProcess(FromConfig):
    """Exact Gaussian Process regression, updated incrementally.

    Parameters
    ----------
    kernel:
        ``"gaussian"`` (default) or ``"exponential"``.
    scale:
        Kernel scale (``0.04``: the paper's, kernel std 0.2 for the Gaussian form).
    noise_variance:
        Measurement noise variance ``s^2 > 0`` (method notes, section 2).

    Attributes (learned, read-only views)
    -------------------------------------
    points_ ``(m, 2)``, values_ ``(m,)``, L_ ``(m, m)`` (assembled on access: the Cholesky factor
    of ``K + s^2 I``), w_ ``(m,)`` (``L^{-1} y``).

    ``add``, ``attach_grid``, ``predict`` and ``grid_mean_variance`` run with BLAS limited to
    one thread (:func:`swarmcov.estimation.base.one_blas_thread`), whatever the process's
    setting: their results do not depend on it, and a second BLAS thread on updates this size
    mostly adds contention.
    """

    def __init__(
        self, kernel: str = "gaussian", scale: float = 0.04, noise_variance: float = 0.01
    ) -> None:
        self.kernel, self.scale = check_kernel(kernel, scale)
        self.noise_variance = check_noise(noise_variance)
        self._f = Factor(self.kernel, self.scale)

    def __repr__(self) -> str:
        return (
            f"GaussianProcess(kernel={self.kernel!r}, scale={self.scale!r}, "
            f"noise_variance={self.noise_variance!r}, n_points={self.n_points})"
        )

    @property
    def n_points(self) -> int:
        """Number of measurements added."""
        return self._f.m

    @property
    def points_(self) -> np.ndarray:
        return readonly(self._f.x)

    @property
    def values_(self) -> np.ndarray:
        return readonly(self._f.y)

    @property
    def w_(self) -> np.ndarray:
        return readonly(self._f.w)

    @property
    def L_(self) -> np.ndarray:  # noqa: N802  (scikit-learn's name for the factor)
        """Lower Cholesky factor of ``K(X, X) + s^2 I``, assembled as a new ``(m, m)`` array."""
        return self._f.dense()

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        """Add measurements ``values`` ``(m,)`` taken at ``points`` ``(m, 2)``.

        Costs ``O(m_new * m^2)`` for the factor plus ``O(m_new * m * q)`` with a grid attached.
        """
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        self._f.extend(pts, vals, np.full(pts.shape[0], self.noise_variance))

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` at ``points`` ``(q, 2)``.

        Without data this is the prior: mean 0, variance 1.
        """
        return self._f.predict(as_points(points))

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        """Keep the posterior on the fixed points ``grid`` ``(q, 2)`` up to date on every add.

        Replaces any grid attached before. Costs one ``O(m^2 q)`` solve now, then each ``add`` of
        ``m_new`` points costs ``O(m_new * m * q)`` for the grid.
        """
        self._f.attach_grid(as_points(grid, "grid"))

    @one_blas_thread
    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the attached grid, equal to ``predict(grid)``."""
        return self._f.grid_mean_variance()

    @property
    def grid_rank(self) -> int | None:
        """Floats stored per measurement for the attached grid (``None`` without a grid).

        The grid size, or the rank of the separable basis for the Gaussian kernel on a tensor
        grid (961 for the unit square at spacing 0.02 and scale 0.04, of 2,500 points).
        """
        return self._f.grid_rank
