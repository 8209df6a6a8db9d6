"""GP regression from per-cell sufficient statistics, solved lazily (method ``"grid"``).

:class:`GridGaussianProcess` keeps, for each of the ``q`` grid points, the number of
measurements ``n_c`` and the sum of their values ``S_c``: an add of ``k`` measurements costs
``O(k)`` whatever came before. Gaussian noise makes these sufficient: the posterior given all
measurements at point ``c`` is the posterior given one pseudo-measurement ``S_c / n_c`` with
noise ``s^2 / n_c``. The posterior is solved in the information form of the prior's weight
space (:mod:`.weights`), only when it is read and data arrived since the last solve.

Shapes: points ``(m, 2)``, values ``(m,)``, grid ``(q, 2)``, predictions ``(q,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.blas import dsymm, dtrmm, dtrmv
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs, dtrtri

from ..config.rules import NonNegativeFloat, PositiveFloat, check_value
from ..errors import ConfigError
from .base import (
    CHUNK_ELEMENTS,
    PRIOR_VARIANCE,
    FromConfig,
    as_points,
    as_values,
    check_kernel,
    check_noise,
    one_blas_thread,
)
from .cells import CellStatistics
from .separable import SeparableGrid
from .weights import _FACTOR_ROWS, DENSE_MAX_CELLS, PRIOR_TOL, DenseBasis, StaircaseBasis

__all__ = [
    "MEAN_ATOL",
    "MEAN_MAX_ITERATIONS",
    "GridGaussianProcess",
    "GridParams",
    "grid_estimator_bytes",
]

MEAN_ATOL = 1e-11
"""With split bases, the mean's conjugate gradients stop once the residual's norm (a bound on
the mean's error at every grid point, as ``P >= I``) is below this times the largest measured
cell mean. The recurrence's residual goes below the rounding floor of ``P`` (``eps |P|``,
``|P|`` up to ``n / s^2``): the mean then agrees with the direct solve's to that floor (within
3e-8 of each other and of the dense GP on values of order 1 at noise 1e-4)."""

MEAN_MAX_ITERATIONS = 500
"""Iterations after which the mean's conjugate gradients give up (``LinAlgError``)."""


@dataclass(frozen=True)
class GridParams:
    """``tol``: the smallest eigenvalue of the grid's prior that the weight space keeps
    (default :data:`~swarmcov.estimation.weights.PRIOR_TOL`, ``1e-14``; > 0). A larger one
    shrinks the basis (and the cost of a solve, ``r^3``) and lets more prior variance out,
    reported as :attr:`GridGaussianProcess.prior_error`."""

    tol: PositiveFloat = PRIOR_TOL
    variance_tol: NonNegativeFloat = 0.0
    """The smallest eigenvalue kept by the variance's basis (``>= tol``; ``0``, the default:
    ``tol``): when larger, the variance comes from that smaller basis (``r_v^3`` per solve)
    and the mean from ``tol``'s by conjugate gradients (:class:`GridGaussianProcess`)."""


class GridGaussianProcess(CellStatistics, FromConfig):
    """GP regression on measurements at the points of a fixed grid, from counts and sums.

    Each measurement is moved to the nearest point of the grid given to :meth:`attach_grid`
    (for ``World.centres``: the centre of its cell; the footprint sensor measures exactly
    there, so nothing moves; on a tensor grid a point midway between two centres goes to the
    lower one). :meth:`add` only accumulates, per grid point ``c``, the count
    ``n_c`` and the sum ``S_c`` of the values (``O(k)`` for ``k`` measurements, ``np.add.at``).

    The posterior is that of the prior ``f = Phi w``, ``w ~ N(0, I_r)``, on the grid
    (``K(grid, grid) = Phi Phi^T``, :mod:`.weights`) given the pseudo-measurements ``S_c / n_c``
    with noise ``s^2 / n_c``; in weight space its precision and mean are::

        P   = I + Phi^T N Phi,           N = diag(n / s^2)   (r x r)
        m_w = P^{-1} Phi^T (S / s^2)
        mean(g) = Phi_g m_w,   variance(g) = Phi_g P^{-1} Phi_g^T + (1 - Phi_g Phi_g^T)

    ``P`` is kept and updated, at the next solve, with the grid points measured since the last
    one (``Phi_k^T diag(dn / s^2) Phi_k``, grouped by grid row on a tensor grid); a solve is
    one Cholesky factorisation of ``P`` and its inverse (``r^3`` flops), the mean and the
    grid's ``q`` quadratic forms. It runs in :meth:`grid_mean_variance` and :meth:`predict`,
    only when data arrived since the last (:attr:`solves` counts them). Memory: ``2 r^2``
    floats (``P`` and ``P^{-1}``) and ``O(q)``, whatever the number of measurements.

    The basis: for the Gaussian kernel on a tensor grid (``World.centres``), products of the
    1-D eigenvectors of the grid's axes with eigenvalue ``>= tol`` (:class:`StaircaseBasis`);
    otherwise (the exponential kernel, any other grid) the eigenvectors of the ``(q, q)``
    kernel matrix, for grids of at most :data:`~swarmcov.estimation.weights.DENSE_MAX_CELLS`
    points (:class:`DenseBasis`); :meth:`attach_grid` raises ``ValueError`` beyond. The prior
    variance left out, at most :attr:`prior_error` (about 1e-14 at ``tol = 1e-14``), is all
    that separates the results from the exact GP's on the snapped measurements (the tests
    check agreement to 1e-9). :meth:`predict` at points off the grid uses the prior's
    Nystrom extension ``f(x) = c(x) w + e(x)``, ``c(x) = k(x, grid) K^+ Phi``, with ``e(x)``
    independent of the weights and of variance ``1 - |c(x)|^2``.

    Split bases (``variance_tol > tol``): the variance is solved as above in the smaller
    basis of eigenvalues ``>= variance_tol`` (``r_v`` dimensions, memory ``2 r_v^2`` floats),
    from ``W = L^{-1}`` instead of ``P^{-1}`` (``variance(g) = |W Phi_g^T|^2``; the factor and
    its inverse, ``2 r_v^3 / 3`` flops a solve), the prior variance it leaves out added back
    unchanged. The
    variance is that basis's: its error is the prior variance left out
    (:attr:`variance_prior_error`) amplified by the data's precision, an underestimate of
    3.6e-3 relative at ``variance_tol = 1e-8`` on CoverageControl's missions (noise 1e-4,
    hundreds of measurements a cell; docs/method.md). The
    mean is solved in ``tol``'s basis by preconditioned conjugate gradients, ``P`` applied
    through the basis (``project(N expand(x))``, never formed), preconditioned by the small
    basis's ``P_v^{-1}`` on its dimensions and by ``1 / diag(P)`` on the others, warm-started
    at the previous solve's weights. ``P >= I``, so the weights' error is at most the
    residual's norm and so is the mean's at any grid point: the iterations stop when the
    residual is below :data:`MEAN_ATOL` times the largest measured cell mean (or 1), where
    rounding rather than the iterations limits the mean as it limits the direct solve's.

    Parameters are those of :class:`GaussianProcess`, ``tol`` (the smallest eigenvalue of
    the grid's prior kept) and ``variance_tol`` (that of the variance's basis; ``None`` or
    ``0``: ``tol``). :meth:`attach_grid` must be called before :meth:`add`. ``add``,
    ``attach_grid``, ``predict`` and ``grid_mean_variance`` run with BLAS limited to one thread
    (:func:`swarmcov.estimation.base.one_blas_thread`), whatever the process's setting.
    """

    Params = GridParams
    temporal_form = "grid"

    def __init__(
        self,
        kernel: str = "gaussian",
        scale: float = 0.04,
        noise_variance: float = 0.01,
        tol: float = PRIOR_TOL,
        variance_tol: float | None = None,
    ) -> None:
        self.kernel, self.scale = check_kernel(kernel, scale)
        self.noise_variance = check_noise(noise_variance)
        self.tol = check_value(PositiveFloat, tol, "estimation.tol", ConfigError)
        vt = variance_tol
        if vt is not None:
            vt = check_value(NonNegativeFloat, vt, "estimation.variance_tol", ConfigError)
        if vt is None or vt == 0:
            vt = self.tol
        if vt < self.tol:
            raise ConfigError(
                f"estimation.variance_tol: must be 0 (tol's basis) or at least estimation.tol "
                f"({self.tol!r}), got {vt!r}"
            )
        self.variance_tol = float(vt)
        self._basis: StaircaseBasis | DenseBasis | None = None
        # the variance's basis and its dimensions' index in _basis (None: _basis itself)
        self._vbasis: StaircaseBasis | DenseBasis | None = None
        self._vindex = np.zeros(0, dtype=np.intp)
        self.cg_iterations = 0
        """Conjugate-gradient iterations of the last solve's mean (0 without split bases)."""
        self.cg_residual = 0.0
        """Their final residual's norm (the recurrence's)."""
        self._q = 0
        self._counts = np.zeros(0, dtype=np.int64)
        self._sums = np.zeros(0)
        self._fresh = np.zeros(0, dtype=np.int64)  # counts added since P was last updated
        self._n = 0
        self._stale = False
        self.solves = 0
        """Number of posterior solves so far (one factorisation of ``P`` each)."""
        self._precision = np.empty((0, 0), order="F")  # P, lower triangle
        # P^{-1}, lower triangle; with split bases L^{-1} (P = L L^T), lower triangle
        self._covariance = np.empty((0, 0), order="F")
        self._mean_w = np.empty(0)
        self._mean = np.empty(0)
        self._var = np.empty(0)

    def __repr__(self) -> str:
        return (
            f"GridGaussianProcess(kernel={self.kernel!r}, scale={self.scale!r}, "
            f"noise_variance={self.noise_variance!r}, n_points={self.n_points}, "
            f"rank={self.rank})"
        )

    # ------------------------------------------------------------------ properties
    @property
    def rank(self) -> int:
        """Dimension ``r`` of the weight space (0 before :meth:`attach_grid`)."""
        return 0 if self._basis is None else self._basis.rank

    @property
    def prior_error(self) -> float:
        """Largest prior variance at a grid point that the basis leaves out."""
        return 0.0 if self._basis is None else self._basis.prior_error

    @property
    def variance_rank(self) -> int:
        """Dimension ``r_v`` of the variance's basis (:attr:`rank` unless split)."""
        return self.rank if self._vbasis is None else self._vbasis.rank

    @property
    def variance_prior_error(self) -> float:
        """Largest prior variance at a grid point that the variance's basis leaves out."""
        return self.prior_error if self._vbasis is None else self._vbasis.prior_error

    @property
    def arrays_nbytes(self) -> int:
        """Bytes of the arrays the estimator holds (bases, statistics, posterior)."""
        held = [self._counts, self._sums, self._fresh, self._precision, self._covariance,
                self._mean_w, self._mean, self._var]  # fmt: skip
        for basis in (self._basis, self._vbasis):
            if basis is not None:
                held += [v for v in vars(basis).values() if isinstance(v, np.ndarray)]
        seen: dict[int, int] = {}
        for a in held:
            root = a if a.base is None else a.base
            if isinstance(root, np.ndarray):
                seen[id(root)] = max(seen.get(id(root), 0), root.nbytes)
            else:  # pragma: no cover - a view of a foreign buffer
                seen[id(a)] = a.nbytes
        return sum(seen.values())

    @property
    def pending(self) -> bool:
        """Whether data arrived since the last solve (the next read solves)."""
        return self._stale

    # ------------------------------------------------------------------ grid and data
    def _require_grid(self) -> StaircaseBasis | DenseBasis:
        if self._basis is None:
            raise RuntimeError("estimation: no grid attached; call attach_grid(grid) first")
        return self._basis

    def snap(self, points: np.ndarray) -> np.ndarray:
        """Index into the grid of the grid point nearest to each of ``points`` ``(m, 2)``."""
        return self._require_grid().snap(as_points(points))

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        """Fix the grid ``(q, 2)`` that measurements snap to and whose posterior is kept.

        Only allowed before the first measurement. Builds the basis (:mod:`.weights`) and
        ``P = I``; ``ValueError`` for a grid that needs the dense basis and has more than
        :data:`~swarmcov.estimation.weights.DENSE_MAX_CELLS` points.
        """
        g = as_points(grid, "grid")
        if self._n:
            raise RuntimeError("estimation: the grid estimator's grid cannot change after add()")
        q = g.shape[0]
        if q == 0:
            raise ValueError("grid: must hold at least one point")
        basis = StaircaseBasis.build(g, self.scale, self.tol) if self.kernel == "gaussian" else None
        self._basis = (
            basis if basis is not None else DenseBasis(self.kernel, self.scale, g, self.tol)
        )
        self._vbasis, self._vindex = None, np.zeros(0, dtype=np.intp)
        if self.variance_tol > self.tol:
            sub, index = self._basis.restrict(self.variance_tol)
            if sub.rank < self._basis.rank:
                self._vbasis, self._vindex = sub, index
        r = self.variance_rank
        self._q = q
        self._counts = np.zeros(q, dtype=np.int64)
        self._sums = np.zeros(q)
        self._fresh = np.zeros(q, dtype=np.int64)
        self._precision = np.eye(r, order="F")
        self._covariance = np.eye(r, order="F")
        self._mean_w = np.zeros(self._basis.rank)
        self._mean = np.zeros(q)
        self._var = np.full(q, PRIOR_VARIANCE)
        self._stale = False
        self.solves = 0
        self.cg_iterations = 0

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        """Add measurements ``values`` ``(m,)`` taken at ``points`` ``(m, 2)``.

        ``O(m)`` (plus the snap, ``O(m log)`` per axis): the measurements only update the
        counts and sums; the posterior is solved when next read.
        """
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        if pts.shape[0] == 0:
            return
        idx = self.snap(pts)
        np.add.at(self._counts, idx, 1)
        np.add.at(self._fresh, idx, 1)
        np.add.at(self._sums, idx, vals)
        self._n += pts.shape[0]
        self._stale = True

    # ------------------------------------------------------------------ the solve
    def _solve(self) -> None:
        """Fold the fresh counts into ``P``, factor it, and the grid's mean and variance."""
        basis = self._require_grid()
        if not self._stale:
            return
        s2 = self.noise_variance
        vbasis = basis if self._vbasis is None else self._vbasis
        cells = np.flatnonzero(self._fresh)
        vbasis.gram(cells, self._fresh[cells] / s2, self._precision)
        self._fresh[cells] = 0
        self._stale = False  # P now holds every measurement
        # the factor, then the inverse (lower triangles) overwrite one copy of P
        work = self._covariance
        np.copyto(work, self._precision)
        chol, info = dpotrf(work, lower=1, clean=0, overwrite_a=1)
        if info != 0:  # pragma: no cover - P = I + PSD is positive definite
            raise np.linalg.LinAlgError(f"estimation: factorising P failed (info {info})")
        if self._vbasis is None:
            self._mean_w = dpotrs(chol, basis.project(self._sums / s2), lower=1)[0]
            inv, info = dpotri(chol, lower=1, overwrite_c=1)
        else:  # L^{-1} only (r_v^3 / 3 flops, not potri's 2 r_v^3 / 3)
            inv, info = dtrtri(chol, lower=1, overwrite_c=1)
        if info != 0:  # pragma: no cover
            raise np.linalg.LinAlgError(f"estimation: inverting P failed (info {info})")
        assert np.shares_memory(chol, work) and np.shares_memory(inv, work)
        if self._vbasis is None:
            var = vbasis.left_out + vbasis.quadratic(work)
        else:
            self._mean_w = self._conjugate_gradients(basis, work)
            var = vbasis.left_out + vbasis.quadratic_factor(work)
        self._mean = basis.expand(self._mean_w)
        self._var = np.clip(var, 0.0, PRIOR_VARIANCE, out=var)
        self.solves += 1

    def _conjugate_gradients(
        self, basis: StaircaseBasis | DenseBasis, inverse: np.ndarray
    ) -> np.ndarray:
        """The mean's weights ``(r,)`` in ``basis``: ``P m_w = Phi^T S / s^2`` by conjugate
        gradients preconditioned with the variance basis's ``P_v^{-1} = W^T W`` (``inverse``:
        ``W = L^{-1}``, lower triangle) on its dimensions and the diagonal of ``P`` on the
        others."""
        s2 = self.noise_variance
        weights = self._counts / s2
        rhs = basis.project(self._sums / s2)
        diag = 1.0 + basis.gram_diagonal(weights)
        idx = self._vindex

        def apply(x: np.ndarray) -> np.ndarray:
            return x + basis.project(weights * basis.expand(x))

        def precondition(res: np.ndarray) -> np.ndarray:
            z = res / diag
            z[idx] = dtrmv(inverse, dtrmv(inverse, res[idx], lower=1), lower=1, trans=1)
            return z

        measured = self._counts > 0
        scale = max(1.0, float(np.abs(self._sums[measured] / self._counts[measured]).max()))
        atol = MEAN_ATOL * scale
        x = self._mean_w.copy()  # the previous solve's weights
        res = rhs - apply(x)
        z = precondition(res)
        p = z.copy()
        rz = float(res @ z)
        for it in range(MEAN_MAX_ITERATIONS + 1):
            if float(np.linalg.norm(res)) <= atol:
                self.cg_iterations, self.cg_residual = it, float(np.linalg.norm(res))
                return x
            if it == MEAN_MAX_ITERATIONS:
                break
            ap = apply(p)
            alpha = rz / float(p @ ap)
            x += alpha * p
            res -= alpha * ap
            z = precondition(res)
            rz, rz_old = float(res @ z), rz
            p = z + (rz / rz_old) * p
        raise np.linalg.LinAlgError(
            f"estimation: the mean's conjugate gradients did not converge in "
            f"{MEAN_MAX_ITERATIONS} iterations (residual {np.linalg.norm(res):.1e}); lower "
            "estimation.variance_tol"
        )

    @one_blas_thread
    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the attached grid (solved if data arrived)."""
        self._require_grid()
        self._solve()
        return self._mean.copy(), self._var.copy()

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(m,)`` at ``points`` ``(m, 2)``.

        ``O(m r^2)`` after the solve (done first if data arrived): the Nystrom coefficients
        of each point, their quadratic form with ``P^{-1}`` and the residual variance.
        """
        pts = as_points(points)
        basis = self._require_grid()
        mean = np.zeros(pts.shape[0])
        var = np.full(pts.shape[0], PRIOR_VARIANCE)
        if self._n == 0:
            return mean, var
        self._solve()
        vbasis = basis if self._vbasis is None else self._vbasis
        chunk = max(1, CHUNK_ELEMENTS // max(basis.rank, 1))
        for lo in range(0, pts.shape[0], chunk):
            c = basis.coefficients(pts[lo : lo + chunk])  # (n, r)
            mean[lo : lo + chunk] = c @ self._mean_w
            if self._vbasis is None:
                weights = np.einsum("ij,ji->i", c, dsymm(1.0, self._covariance, c.T, lower=1))
            else:
                c = vbasis.coefficients(pts[lo : lo + chunk])  # (n, r_v)
                v = dtrmm(1.0, self._covariance, c.T, lower=1)  # L^{-1} c^T
                weights = np.einsum("ij,ij->j", v, v)
            residual = np.maximum(PRIOR_VARIANCE - np.einsum("ij,ij->i", c, c), 0.0)
            var[lo : lo + chunk] = residual + weights
        return mean, np.clip(var, 0.0, PRIOR_VARIANCE, out=var)


def grid_estimator_bytes(
    nx: int,
    ny: int,
    spacing: float,
    kernel: str = "gaussian",
    scale: float = 0.04,
    tol: float = PRIOR_TOL,
    variance_tol: float | None = None,
) -> int:
    """Bytes the grid estimator holds on an ``nx x ny`` tensor grid of ``spacing`` after a
    solve, and the largest temporaries of a solve (without building it).

    The Gaussian kernel's staircase bases (ranks from the 1-D eigenvalues, as
    :class:`StaircaseBasis` keeps them): ``P`` and ``P^{-1}`` (``2 r_v^2`` floats), each
    basis's per-row factors ``fb`` over its dimensions (``ny r``), products of ``fa`` columns
    (``nx ra (ra + 1) / 2``), indices and left-out variances (``4 q``), the statistics and the
    grid posterior (``5 q``), and a solve's quadratic forms and grouped rows (``2 ny r_v`` and
    ``ny ra_v (ra_v + 1) / 2``, ``ny ra_v^2``; split bases: ``(8 ra_v + nx) r_v`` more). Any
    other kernel: the dense basis of at most :data:`DENSE_MAX_CELLS` points counted at its full
    rank ``q``: ``Phi``, ``P``, ``P^{-1}`` and a solve's ``(q, q)`` product, ``4 q^2`` floats.
    """
    q = nx * ny
    vt = tol if not variance_tol else max(variance_tol, tol)
    f = 8
    stats = 5 * q * f
    if kernel != "gaussian":
        r = min(q, DENSE_MAX_CELLS)  # Phi (q x r), P, P^{-1} and a solve's (r x q)
        return stats + 4 * r * r * f + 4 * q * f
    prior = SeparableGrid._prior_1d
    lam_a = (prior((np.arange(nx) + 0.5) * spacing, scale) ** 2).sum(axis=0)
    lam_b = (prior((np.arange(ny) + 0.5) * spacing, scale) ** 2).sum(axis=0)
    shared = (nx * lam_a.size + ny * lam_b.size + 2 * q) * f  # 1-D factors, cell indices

    def basis(t: float) -> tuple[int, int, int]:
        keep = np.outer(lam_a, lam_b) >= t
        heights = keep.sum(axis=1)
        ra = int(np.count_nonzero(heights))
        r = int(heights.sum())
        held = (ny * r + nx * ra * (ra + 1) // 2 + 2 * q + 2 * r) * f + keep.size
        return r, ra, held

    r, _ra, held = basis(tol)
    rv, rav = r, _ra
    temporaries = 0
    if vt > tol:
        rv, rav, more = basis(vt)
        if rv < r:  # the small basis, the conjugate gradients' vectors, quadratic_factor's rows
            held += more + 4 * r * f
            temporaries += (_FACTOR_ROWS * rav + nx) * rv * f
    temporaries += (2 * ny * rv + ny * rav * (rav + 1) // 2 + ny * rav * rav) * f
    return stats + 2 * rv * rv * f + r * f + shared + held + temporaries
