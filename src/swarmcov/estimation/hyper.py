"""The GP's hyperparameters learned from the data: the log marginal likelihood, its gradient,
its maximisation, and an estimator that refits them during a mission.

The model (``estimation.hyperparameters = "marginal_likelihood"``): measurements
``y_i = f(x_i) + e_i`` with ``f`` a zero-mean GP of covariance ``sigma_f^2 k_s(a, b)`` (``k_s``
one of the kernels of :mod:`.base` with scale ``s``: ``exp(-|a-b|^2 / s)`` or ``exp(-|a-b| / s)``)
and ``e_i ~ N(0, sigma_n^2)`` independent. Its three hyperparameters
``theta = log(sigma_f^2, s, sigma_n^2)`` maximise the log marginal likelihood::

    log p(y | theta) = -1/2 y^T K^{-1} y - 1/2 log det K - n/2 log(2 pi),
    K = sigma_f^2 k_s(X, X) + sigma_n^2 I

whose gradient is ``1/2 tr((alpha alpha^T - K^{-1}) dK/dtheta_j)``, ``alpha = K^{-1} y``
(Rasmussen and Williams, eqs. 5.8 and 5.9). Both kernels are ``exp(-d / s)`` of a distance
``d`` (the squared one for the Gaussian kernel), so ``dK/dlog s = sigma_f^2 k_s d / s``.

**Summary.** Measurements at the same point (snapped to the same grid cell) with counts
``n_c``, means ``m_c`` and within-cell sums of squares ``W_c`` have the likelihood of the means
``m ~ N(0, sigma_f^2 k_s(X_c, X_c) + sigma_n^2 diag(1 / n_c))`` times the within-cell factor
``prod_c (2 pi sigma_n^2)^{-(n_c - 1)/2} n_c^{-1/2} exp(-W_c / (2 sigma_n^2))``: exact for
measurements snapped to their cells, with one row per visited cell instead of one per
measurement. :func:`log_marginal_likelihood` takes either (raw data: every count 1).

**Fit.** :func:`fit_hyperparameters` runs L-BFGS-B (``scipy.optimize``) on ``-log p`` in
``theta`` within bounds, from the initial value and from ``restarts`` points drawn uniformly in
the log bounds by a seeded generator, and keeps the best. Each evaluation factors the ``n x n``
matrix ``K`` and inverts it: ``O(n^3)``.

:class:`FittedGaussianProcess` wraps any of the built-in estimators (``exact``, ``cells``,
``grid``, ``auto``) and refits at the reads of its posterior (see there).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, cholesky
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from ..errors import ConfigError
from .base import (
    Estimator,
    as_points,
    as_values,
    check_kernel,
    check_noise,
    one_blas_thread,
)

__all__ = [
    "HYPERPARAMETER_MODES",
    "FitData",
    "FitSettings",
    "FittedGaussianProcess",
    "Hyperparameters",
    "default_bounds",
    "fit_hyperparameters",
    "cell_summary",
    "log_marginal_likelihood",
    "summarise",
]

HYPERPARAMETER_MODES: tuple[str, ...] = ("fixed", "marginal_likelihood")
"""Values of ``estimation.hyperparameters``."""

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Hyperparameters:
    """Signal variance ``sigma_f^2``, kernel scale ``s`` and noise variance ``sigma_n^2``, and
    the log marginal likelihood they reached (``nan``: not fitted)."""

    signal_variance: float
    scale: float
    noise_variance: float
    log_likelihood: float = math.nan

    @property
    def theta(self) -> np.ndarray:
        """``log(sigma_f^2, s, sigma_n^2)``."""
        return np.log([self.signal_variance, self.scale, self.noise_variance])


@dataclass(frozen=True)
class FitData:
    """The data of a likelihood: points ``(c, 2)``, their counts ``(c,)`` (1 for raw data), the
    mean of the measurements at each ``(c,)`` and the total within-point sum of squares."""

    points: np.ndarray
    counts: np.ndarray
    means: np.ndarray
    within: float = 0.0

    @classmethod
    def raw(cls, points: np.ndarray, values: np.ndarray) -> FitData:
        pts = as_points(points)
        return cls(pts, np.ones(len(pts)), as_values(values, len(pts)), 0.0)

    @property
    def n_measurements(self) -> int:
        return int(round(float(self.counts.sum())))

    @property
    def second_moment(self) -> float:
        """Mean of the squared measurements (the zero-mean prior's natural variance scale)."""
        n = self.counts.sum()
        return float((self.counts * self.means**2).sum() + self.within) / n if n > 0 else 0.0


def summarise(cells: np.ndarray, points: np.ndarray, values: np.ndarray) -> FitData:
    """The per-cell summary of ``values`` taken in cells ``cells`` ``(m,)`` (indices into the
    grid ``points`` ``(q, 2)``): one row per visited cell at its centre."""
    visited, inverse, counts = np.unique(cells, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=values, minlength=len(visited))
    means = sums / counts
    within = float(((values - means[inverse]) ** 2).sum())
    return FitData(points[visited], counts.astype(float), means, within)


def cell_summary(
    grid: np.ndarray, counts: np.ndarray, sums: np.ndarray, squares: np.ndarray
) -> FitData:
    """:func:`summarise` from per-cell counts, sums and sums of squares ``(q,)`` on ``grid``
    ``(q, 2)`` (the cells with a count of 0 left out)."""
    visited = np.flatnonzero(counts)
    n = counts[visited].astype(float)
    means = sums[visited] / n
    within = float(np.maximum(squares[visited] - sums[visited] * means, 0.0).sum())
    return FitData(grid[visited], n, means, within)


def _distances(kernel: str, x: np.ndarray) -> np.ndarray:
    return cdist(x, x, "sqeuclidean" if kernel == "gaussian" else "euclidean")


def log_marginal_likelihood(
    kernel: str,
    data: FitData,
    theta: np.ndarray,
    eval_gradient: bool = False,
    distances: np.ndarray | None = None,
) -> float | tuple[float, np.ndarray]:
    """``log p(y | theta)`` of ``data`` (the module docstring's formula) at
    ``theta = log(sigma_f^2, s, sigma_n^2)``; with ``eval_gradient`` also its gradient ``(3,)``
    in ``theta``. ``-inf`` (gradient 0) where ``K`` is not numerically positive definite.
    ``distances``: the points' ``(c, c)`` distances of the kernel, if computed before."""
    sf2, s, sn2 = np.exp(np.asarray(theta, dtype=float))
    d = _distances(kernel, data.points) if distances is None else distances
    kb = np.exp(-d / s)
    ks = sf2 * kb
    noise = sn2 / data.counts
    k = ks.copy()
    k[np.diag_indices_from(k)] += noise
    c = len(data.means)
    n = data.counts.sum()
    try:
        low = cholesky(k, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return (-math.inf, np.zeros(3)) if eval_gradient else -math.inf
    alpha = cho_solve((low, True), data.means, check_finite=False)
    within = (
        -0.5 * (n - c) * (_LOG_2PI + math.log(sn2))
        - 0.5 * float(np.log(data.counts).sum())
        - 0.5 * data.within / sn2
    )
    lml = (
        -0.5 * float(data.means @ alpha)
        - float(np.log(np.diagonal(low)).sum())
        - 0.5 * c * _LOG_2PI
        + within
    )
    if not eval_gradient:
        return lml
    inner = np.outer(alpha, alpha)
    inner -= cho_solve((low, True), np.eye(c), check_finite=False)
    grad = np.array(
        [
            0.5 * float((inner * ks).sum()),
            0.5 * float((inner * ks * d).sum()) / s,
            0.5 * float((np.diagonal(inner) * noise).sum())
            - 0.5 * (n - c)
            + 0.5 * data.within / sn2,
        ]
    )
    return lml, grad


def default_bounds(
    kernel: str, data: FitData, spacing: float, extent: float
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """Bounds of ``(sigma_f^2, s, sigma_n^2)`` for a fit (``estimation.hyperparameters =
    "marginal_likelihood"``), with ``v`` the measurements' mean square (1 if it is 0):

    - ``sigma_f^2`` in ``[1e-2 v, 1e2 v]``;
    - the kernel's length (``sqrt(s)`` for the Gaussian kernel, ``s`` for the exponential one)
      from half the grid's ``spacing`` to the grid's ``extent`` (its largest side);
    - ``sigma_n^2`` in ``[1e-6 v, v]``.
    """
    v = data.second_moment
    v = v if v > 0 and math.isfinite(v) else 1.0
    lo, hi = 0.5 * spacing, max(extent, spacing)
    scale = (lo * lo, hi * hi) if kernel == "gaussian" else (lo, hi)
    return (1e-2 * v, 1e2 * v), scale, (1e-6 * v, v)


def fit_hyperparameters(
    kernel: str,
    data: FitData,
    initial: Hyperparameters,
    bounds: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
    restarts: int = 3,
    seed: int = 0,
) -> Hyperparameters:
    """The hyperparameters of largest log marginal likelihood of ``data`` within ``bounds``
    (of ``sigma_f^2``, ``s`` and ``sigma_n^2``), found by L-BFGS-B in log space from
    ``initial`` (clipped into the bounds) and from ``restarts`` points drawn uniformly in the
    log bounds by ``numpy.random.default_rng(seed)``."""
    kind, _ = check_kernel(kernel, initial.scale)
    if len(data.means) == 0:
        raise ValueError("fit_hyperparameters: no data to fit")
    log_bounds = np.log(np.asarray(bounds, dtype=float))
    if not (np.all(np.isfinite(log_bounds)) and np.all(log_bounds[:, 0] <= log_bounds[:, 1])):
        raise ValueError(f"fit_hyperparameters: bounds must be 0 < low <= high, got {bounds}")
    d = _distances(kind, data.points)

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        lml, grad = log_marginal_likelihood(kind, data, theta, True, d)  # type: ignore[misc]
        if not math.isfinite(lml):
            return 1e300, np.zeros(3)
        return -lml, -grad

    rng = np.random.default_rng(seed)
    starts = [np.clip(initial.theta, log_bounds[:, 0], log_bounds[:, 1])]
    starts += [rng.uniform(log_bounds[:, 0], log_bounds[:, 1]) for _ in range(int(restarts))]
    best_theta, best = starts[0], -objective(starts[0])[0]
    for x0 in starts:
        res = minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=log_bounds)
        if -res.fun > best:
            best_theta, best = np.clip(res.x, log_bounds[:, 0], log_bounds[:, 1]), -res.fun
    sf2, s, sn2 = (float(v) for v in np.exp(best_theta))
    return Hyperparameters(sf2, s, sn2, float(best))


# ------------------------------------------------------------------------ the estimator
@dataclass(frozen=True)
class FitSettings:
    """When and on what :class:`FittedGaussianProcess` refits.

    ``refit_every``: iterations (posterior reads) between fits; ``refit_growth``: also refit
    once the measurements have grown by this factor since the last fit; ``max_points``: fit on
    the raw measurements while they are at most this many, beyond on the per-cell summary
    (:func:`summarise`), of at most this many visited cells drawn by the seeded generator;
    ``restarts``: random starts besides the previous fit; ``min_points``: no fit before this
    many measurements; ``seed``: of the restarts and the subsample (fit ``k`` uses
    ``seed + k``)."""

    refit_every: int = 10
    refit_growth: float = 2.0
    max_points: int = 300
    restarts: int = 2
    min_points: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        def whole(name: str, low: int) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ConfigError(f"estimation.{name}: must be an integer >= {low}, got {v!r}")

        whole("refit_every", 1)
        whole("max_points", 2)
        whole("restarts", 0)
        whole("min_points", 2)
        whole("seed", 0)
        g = self.refit_growth
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not (g > 1 and g < math.inf):
            raise ConfigError(f"estimation.refit_growth: must be a finite number > 1, got {g!r}")


class FittedGaussianProcess:
    """An estimator whose kernel scale, signal variance and noise variance are refitted by
    maximum marginal likelihood (:func:`fit_hyperparameters`) as the data grow.

    ``make(scale, noise_variance)`` builds the wrapped estimator (``exact``, ``cells``,
    ``grid`` or ``auto``) with unit prior variance. The fitted model ``sigma_f^2 k_s`` with
    noise ``sigma_n^2`` has the posterior mean of the unit-prior model with noise
    ``sigma_n^2 / sigma_f^2`` and ``sigma_f^2`` times its variance, so the wrapped estimator
    runs with scale ``s`` and that noise ratio. Its variance is reported as it is: the
    posterior variance relative to the fitted signal variance, in ``[0, 1]`` as with fixed
    hyperparameters (the decision rule's probabilities and ``mission.var_threshold`` read it
    so); times :attr:`hyperparameters` ``.signal_variance`` it is in the field's units.

    Every measurement is kept (``3`` floats each). At a read of the posterior
    (:meth:`grid_mean_variance`) the hyperparameters are refitted when at least
    ``min_points`` measurements are in and this is the first fit, ``refit_every`` reads have
    passed since the last, or the measurements have grown ``refit_growth`` times; the fit
    starts from the previous values (at first from ``scale``, ``noise_variance`` and
    ``sigma_f^2 = 1``) within :func:`default_bounds` of the grid. When the values change the
    wrapped estimator is rebuilt and every measurement added again in one batch. The fit runs
    on the raw measurements while they are at most ``max_points``, else on their per-cell
    summary on the grid (visited cells beyond ``max_points``: a seeded subsample of them).
    Everything is deterministic given the calls, so a mission's roll-back and replay give the
    same bits.
    """

    def __init__(
        self,
        make: Callable[[float, float], Estimator],
        kernel: str = "gaussian",
        scale: float = 0.04,
        noise_variance: float = 0.01,
        settings: FitSettings | None = None,
    ) -> None:
        self.kernel, scale = check_kernel(kernel, scale)
        noise = check_noise(noise_variance)
        self.settings = settings if settings is not None else FitSettings()
        self._make = make
        self.hyperparameters = Hyperparameters(1.0, scale, noise)
        """The current values (``log_likelihood`` nan until the first fit)."""
        self.fits = 0
        """Number of fits so far."""
        self._inner = make(scale, noise)
        self._grid: np.ndarray | None = None
        self._tree: cKDTree | None = None
        self._spacing = 1.0
        self._extent = 1.0
        self._points: list[np.ndarray] = []
        self._values: list[np.ndarray] = []
        # per grid cell: count, sum and sum of squares of the measurements snapped to it
        self._counts = np.zeros(0, dtype=np.int64)
        self._sums = np.zeros(0)
        self._squares = np.zeros(0)
        self._n = 0
        self._reads_since = 0
        self._n_at_fit = 0

    def __repr__(self) -> str:
        h = self.hyperparameters
        return (
            f"FittedGaussianProcess(kernel={self.kernel!r}, scale={h.scale!r}, "
            f"signal_variance={h.signal_variance!r}, noise_variance={h.noise_variance!r}, "
            f"n_points={self.n_points}, fits={self.fits})"
        )

    @property
    def inner(self) -> Estimator:
        """The wrapped estimator, built with the current hyperparameters."""
        return self._inner

    @property
    def scale(self) -> float:
        return self.hyperparameters.scale

    @property
    def n_points(self) -> int:
        return self._n

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        """As the wrapped estimator's; the grid also gives the fit's bounds and its summary."""
        g = as_points(grid, "grid")
        self._inner.attach_grid(g)
        self._grid = g.copy()
        self._tree = cKDTree(self._grid)
        steps = [np.diff(np.unique(g[:, i])) for i in range(2)]
        positive = np.concatenate([s[s > 0] for s in steps])
        extent = float(np.ptp(g, axis=0).max()) if len(g) else 0.0
        self._spacing = float(positive.min()) if len(positive) else max(extent, 1.0)
        self._extent = extent + self._spacing
        self._counts = np.zeros(len(g), dtype=np.int64)
        self._sums = np.zeros(len(g))
        self._squares = np.zeros(len(g))
        if self._n:  # measurements added before the grid
            self._snap(*self._data())

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        self._inner.add(pts, vals)
        self._points.append(pts.copy())
        self._values.append(vals.copy())
        self._n += pts.shape[0]
        if self._tree is not None and len(vals):
            self._snap(pts, vals)

    def _snap(self, pts: np.ndarray, vals: np.ndarray) -> None:
        assert self._tree is not None
        _, cells = self._tree.query(pts)
        np.add.at(self._counts, cells, 1)
        np.add.at(self._sums, cells, vals)
        np.add.at(self._squares, cells, vals * vals)

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped estimator's ``predict`` (the built-ins have one; the mission never
        calls it)."""
        predict = getattr(self._inner, "predict", None)
        if predict is None:
            raise AttributeError(f"{type(self._inner).__name__} has no predict()")
        mean, var = predict(points)
        return mean, var

    @one_blas_thread
    def grid_mean_variance(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrapped estimator's posterior on the grid, after a refit when one is due."""
        self._reads_since += 1
        if self._due():
            self.refit()
        return self._inner.grid_mean_variance()

    def _due(self) -> bool:
        s = self.settings
        if self._n < s.min_points or self._n == self._n_at_fit:
            return False
        if self.fits == 0:
            return True
        return self._reads_since >= s.refit_every or self._n >= s.refit_growth * self._n_at_fit

    def fit_data(self) -> FitData:
        """What the next fit runs on: the raw measurements, or their per-cell summary."""
        s = self.settings
        rng = np.random.default_rng(s.seed + self.fits)
        if self._n <= s.max_points:
            return FitData.raw(*self._data())
        if self._grid is None:
            pts, vals = self._data()
            keep = np.sort(rng.choice(len(vals), s.max_points, replace=False))
            return FitData.raw(pts[keep], vals[keep])
        counts = self._counts
        visited = np.flatnonzero(counts)
        if len(visited) > s.max_points:
            chosen = np.sort(rng.choice(visited, s.max_points, replace=False))
            counts = np.zeros_like(counts)
            counts[chosen] = self._counts[chosen]
        return cell_summary(self._grid, counts, self._sums, self._squares)

    def _data(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self._points) > 1:
            self._points = [np.concatenate(self._points)]
            self._values = [np.concatenate(self._values)]
        if not self._points:
            return np.zeros((0, 2)), np.zeros(0)
        return self._points[0], self._values[0]

    @one_blas_thread
    def refit(self) -> Hyperparameters:
        """Fit the hyperparameters now (see the class), rebuild the wrapped estimator with them
        if they changed, and return them."""
        data = self.fit_data()
        bounds = default_bounds(self.kernel, data, self._spacing, self._extent)
        fitted = fit_hyperparameters(
            self.kernel,
            data,
            self.hyperparameters,
            bounds,
            restarts=self.settings.restarts,
            seed=self.settings.seed + self.fits,
        )
        self.fits += 1
        self._reads_since = 0
        self._n_at_fit = self._n
        old = self.hyperparameters
        self.hyperparameters = fitted
        if (fitted.scale, fitted.noise_variance, fitted.signal_variance) != (
            old.scale,
            old.noise_variance,
            old.signal_variance,
        ):
            inner = self._make(fitted.scale, fitted.noise_variance / fitted.signal_variance)
            if self._grid is not None:
                inner.attach_grid(self._grid)
            pts, vals = self._data()
            if len(vals):
                inner.add(pts, vals)
            self._inner = inner
        return fitted
