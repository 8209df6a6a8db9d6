"""GP regression on measurements snapped to a grid, in Kalman form (method ``"cells"``).

Measurements are snapped to the nearest point of the attached grid, and the posterior on the
``q`` grid points is kept as a Gaussian (mean and covariance) updated by exact Kalman steps:
``O(k q^2)`` per add of measurements at ``k`` distinct points, ``q^2`` floats of memory,
whatever the number of measurements (for the Gaussian kernel on a tensor grid, in the weight
space of the prior's separable factor: ``O(k r^2)`` and ``r^2`` floats). Its posterior is
exactly that of the exact GP on the snapped measurements.

Shapes: points ``(m, 2)``, values ``(m,)``, grid ``(q, 2)``, predictions ``(q,)``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cholesky, solve_triangular
from scipy.linalg.blas import dsymm, dsyrk
from scipy.spatial import cKDTree

from . import base
from .base import (
    PRIOR_VARIANCE,
    FromConfig,
    as_points,
    as_values,
    check_kernel,
    check_noise,
    evaluate_kernel,
    one_blas_thread,
    readonly,
)
from .separable import SeparableGrid

__all__ = ["CellGaussianProcess"]


class CellStatistics:
    """What the per-cell estimators share: ``_n`` measurements in all, and per grid point their
    count ``_counts`` and the sum of their values ``_sums``, ``(q,)``."""

    _n: int
    _counts: np.ndarray
    _sums: np.ndarray

    @property
    def n_points(self) -> int:
        """Number of measurements added."""
        return self._n

    @property
    def n_cells(self) -> int:
        """Number of distinct grid points that hold measurements."""
        return int(np.count_nonzero(self._counts))

    @property
    def counts_(self) -> np.ndarray:
        """Measurements per grid point, ``(q,)``."""
        return readonly(self._counts)

    @property
    def sums_(self) -> np.ndarray:
        """Sum of the measured values per grid point, ``(q,)``."""
        return readonly(self._sums)


class CellGaussianProcess(CellStatistics, FromConfig):
    """GP regression on measurements snapped to the points of a fixed grid, in Kalman form.

    Each measurement is moved to the nearest point of the grid given to :meth:`attach_grid`
    (for ``World.centres``: the centre of its cell). With every measurement on a grid point, the
    posterior of the field on the ``q`` grid points is a Gaussian ``N(mu, Sigma)``, which the
    estimator keeps directly: it starts at the prior ``N(0, K(grid, grid))`` and each batch is
    one exact Kalman update. A batch's measurements at one grid point are equivalent to one
    observation of their mean with noise ``s^2 / count``; for the ``k`` distinct grid points
    ``c`` of a batch, with ``G = Sigma[:, c]``, ``S = Sigma[c, c] + diag(s^2 / count)`` and
    ``H = G L_S^{-T}`` (``L_S`` the Cholesky factor of ``S``)::

        mu    += H L_S^{-1} (mean - mu[c])
        Sigma -= H H^T                       (one rank-k symmetric update, lower triangle)

    so an add costs ``O(k q^2)`` flops and memory is ``q^2`` floats (50 MB for 2,500 cells),
    whatever the number of measurements: no system grows and nothing is ever rebuilt. The
    posterior is that of the exact GP on the snapped measurements (the test suite checks
    agreement to 1e-8). :meth:`predict` at arbitrary points solves the system of the visited
    grid points once per change of data (``O(c^3)`` for ``c`` visited points).

    For the Gaussian kernel on a tensor grid (``World.centres``) the posterior is kept in weight
    space instead: the prior on the grid is ``Phi w`` with ``w ~ N(0, I)`` and ``Phi`` the
    separable factor of :meth:`SeparableGrid.for_prior` (``K(grid, grid) = Phi Phi^T`` to
    rounding), and the same Kalman update runs on ``N(mu_w, Sigma_w)`` with ``H = Phi[c]``.
    The grid's mean and variance are updated alongside (``Phi`` times the update, applied axis
    by axis). An add then costs ``O(k r^2)`` and memory is ``r^2`` floats for the ``r`` basis
    dimensions: ``r`` = 784 for 2,500 cells, 2,304 for 10,000 and 7,921 for 40,000 at scale
    0.04 and spacing 0.02.

    Parameters are those of :class:`GaussianProcess`. :meth:`attach_grid` must be called before
    :meth:`add`.

    ``add``, ``attach_grid``, ``predict``, ``grid_mean_variance`` and ``covariance_`` run with
    BLAS limited to one thread (:func:`swarmcov.estimation.base.one_blas_thread`), whatever the
    process's setting: their results do not depend on it, and a second BLAS thread on updates
    this size mostly adds contention.
    """

    temporal_form = "cells"

    def __init__(
        self, kernel: str = "gaussian", scale: float = 0.04, noise_variance: float = 0.01
    ) -> None:
        self.kernel, self.scale = check_kernel(kernel, scale)
        self.noise_variance = check_noise(noise_variance)
        self._grid: np.ndarray | None = None
        self._tree: cKDTree | None = None
        self._sigma = np.empty((0, 0), order="F")  # lower triangle holds the posterior covariance
        self._mu = np.empty(0)
        self._rows = np.empty((0, 1), dtype=np.intp)
        self._counts = np.zeros(0, dtype=np.int64)
        self._sums = np.zeros(0)
        self._n = 0
        self._predictor: tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        # weight-space form (tensor grid, Gaussian kernel): Sigma_w in _sigma, mean of w, and
        # the grid's variance (the grid's mean stays in _mu)
        self._basis: SeparableGrid | None = None
        self._mu_w = np.empty(0)
        self._var = np.empty(0)

    def __repr__(self) -> str:
        return (
            f"CellGaussianProcess(kernel={self.kernel!r}, scale={self.scale!r}, "
            f"noise_variance={self.noise_variance!r}, n_points={self.n_points}, "
            f"n_cells={self.n_cells})"
        )

    @property
    @one_blas_thread
    def covariance_(self) -> np.ndarray:
        """Posterior covariance on the grid, ``(q, q)``, assembled as a new symmetric array."""
        low = np.tril(self._sigma)
        full = low + np.tril(low, -1).T
        if self._basis is None:
            return full
        phi = self._basis.grid_rows(np.arange(len(self._mu)))
        return phi @ full @ phi.T

    @property
    def state_size(self) -> int:
        """Dimension of the Gaussian kept: the number of grid points, or of the basis."""
        return self._sigma.shape[0]

    def snap(self, points: np.ndarray) -> np.ndarray:
        """Index into the grid of the grid point nearest to each of ``points`` ``(m, 2)``."""
        if self._tree is None:
            raise RuntimeError("estimation: no grid attached; call attach_grid(grid) first")
        _, idx = self._tree.query(as_points(points))
        return np.asarray(idx, dtype=np.intp)

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        """Fix the grid ``(q, 2)`` that measurements snap to and whose posterior is kept.

        Only allowed before the first measurement (the statistics are per grid point). Costs
        one ``(q, q)`` kernel matrix: the prior covariance.
        """
        g = as_points(grid, "grid")
        if self._n:
            raise RuntimeError("estimation: the cells estimator's grid cannot change after add()")
        q = g.shape[0]
        if q == 0:
            raise ValueError("grid: must hold at least one point")
        self._grid = g.copy()
        self._grid.setflags(write=False)
        self._tree = cKDTree(self._grid)
        basis = SeparableGrid.for_prior(g, self.scale) if self.kernel == "gaussian" else None
        self._basis = basis
        if basis is None:
            # the prior covariance is symmetric: its transpose is the Fortran-ordered array
            # that the in-place symmetric update needs, without a copy of q^2 floats
            self._sigma = evaluate_kernel(self.kernel, self.scale, g, g).T
        else:
            self._sigma = np.eye(basis.rank, order="F")
            self._mu_w = np.zeros(basis.rank)
            # the prior variance itself (diag(Phi Phi^T) differs from it by rounding)
            self._var = np.full(q, PRIOR_VARIANCE)
        self._mu = np.zeros(q)
        self._rows = np.arange(q, dtype=np.intp)[:, None]
        self._counts = np.zeros(q, dtype=np.int64)
        self._sums = np.zeros(q)
        self._predictor = None

    def _columns(self, cells: np.ndarray) -> np.ndarray:
        """``Sigma[:, cells]`` ``(q, k)`` read from the lower triangle."""
        c = cells[None, :]
        return self._sigma[np.maximum(self._rows, c), np.minimum(self._rows, c)]

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        """Add measurements ``values`` ``(m,)`` taken at ``points`` ``(m, 2)``.

        Costs ``O(k q^2)`` for ``k`` distinct grid points among the measurements, independent of
        the number of measurements before.
        """
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        if pts.shape[0] == 0:
            return
        self._add_snapped(self.snap(pts), vals)
        self._n += pts.shape[0]
        self._predictor = None

    def _add_snapped(self, idx: np.ndarray, vals: np.ndarray) -> None:
        """Fold measurements ``vals`` snapped to the flat cells ``idx`` into the posterior and
        the per-cell counts and sums (one update per distinct cell)."""
        cells, inverse, count = np.unique(idx, return_inverse=True, return_counts=True)
        total = np.bincount(inverse, weights=vals, minlength=cells.shape[0])
        if self._basis is not None:
            self._add_weights(cells, count, total)
        else:
            self._add_cells(cells, count, total)
        np.add.at(self._counts, cells, count)
        np.add.at(self._sums, cells, total)

    def _cholesky(self, s: np.ndarray) -> np.ndarray:
        try:
            return cholesky(s, lower=True, check_finite=False)
        except np.linalg.LinAlgError as exc:
            raise np.linalg.LinAlgError(
                "estimation: the posterior covariance of the measured cells is numerically "
                "singular; increase noise_variance"
            ) from exc

    def _add_weights(self, cells: np.ndarray, count: np.ndarray, total: np.ndarray) -> None:
        """The Kalman update in weight space: ``H = Phi[cells]``, ``G = Sigma_w H^T``."""
        assert self._basis is not None
        h = self._basis.grid_rows(cells)  # (k, r)
        g = dsymm(1.0, self._sigma, h.T, side=0, lower=1)  # (r, k)
        s = h @ g
        s[np.diag_indices_from(s)] += self.noise_variance / count
        ls = self._cholesky(s)
        ht = solve_triangular(ls, g.T, lower=True, check_finite=False)  # (k, r): Sigma_w -= ht^T ht
        r = solve_triangular(ls, total / count - h @ self._mu_w, lower=True, check_finite=False)
        on_grid = self._basis.expand(ht)  # (k, q): ht Phi^T
        # commit: nothing above modified state, so a failure leaves the posterior intact
        self._mu_w += ht.T @ r
        self._mu += on_grid.T @ r
        self._var -= np.einsum("ij,ij->j", on_grid, on_grid)
        out = dsyrk(-1.0, ht.T, beta=1.0, c=self._sigma, lower=1, overwrite_c=1)
        assert out is self._sigma or np.shares_memory(out, self._sigma)

    def _add_cells(self, cells: np.ndarray, count: np.ndarray, total: np.ndarray) -> None:
        """The Kalman update on the grid's covariance."""
        g = self._columns(cells)  # (q, k)
        s = g[cells]
        s[np.diag_indices_from(s)] += self.noise_variance / count
        ls = self._cholesky(s)
        ht = solve_triangular(ls, g.T, lower=True, check_finite=False)  # (k, q) = H^T
        r = solve_triangular(ls, total / count - self._mu[cells], lower=True, check_finite=False)
        # commit: nothing above modified state, so a failure leaves the posterior intact
        self._mu += ht.T @ r
        out = dsyrk(-1.0, ht.T, beta=1.0, c=self._sigma, lower=1, overwrite_c=1)
        assert out is self._sigma or np.shares_memory(out, self._sigma)

    def _factor(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._predictor is None:
            assert self._grid is not None
            cells = np.flatnonzero(self._counts)
            count = self._counts[cells]
            x = self._grid[cells]
            k = evaluate_kernel(self.kernel, self.scale, x, x)
            k[np.diag_indices_from(k)] += self.noise_variance / count
            lc = cholesky(k, lower=True, check_finite=False)
            w = solve_triangular(lc, self._sums[cells] / count, lower=True, check_finite=False)
            self._predictor = (self._n, cells, x, lc, w)
        return self._predictor

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` at ``points`` ``(q, 2)``.

        Solves the system of the visited grid points (cached until the next :meth:`add`).
        """
        pts = as_points(points)
        if self._grid is None:
            raise RuntimeError("estimation: no grid attached; call attach_grid(grid) first")
        mean = np.zeros(pts.shape[0])
        var = np.full(pts.shape[0], PRIOR_VARIANCE)
        if self._n == 0:
            return mean, var
        _, _, x, lc, w = self._factor()
        chunk = max(1, base.CHUNK_ELEMENTS // x.shape[0])
        for lo in range(0, pts.shape[0], chunk):
            kx = evaluate_kernel(self.kernel, self.scale, x, pts[lo : lo + chunk])
            v = solve_triangular(lc, kx, lower=True, check_finite=False)
            mean[lo : lo + chunk] = v.T @ w
            var[lo : lo + chunk] -= np.einsum("ij,ij->j", v, v)
        return mean, np.maximum(var, 0.0, out=var)

    @one_blas_thread
    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the attached grid."""
        if self._grid is None:
            raise RuntimeError("estimation: no grid attached; call attach_grid(grid) first")
        var = np.diagonal(self._sigma).copy() if self._basis is None else self._var.copy()
        return self._mu.copy(), np.maximum(var, 0.0, out=var)
