"""Estimates that forget: the ``cells`` and ``grid`` estimators of a field that moves
(``estimation.temporal``).

The prior becomes a space-time Gaussian Process with a product kernel
``k((x, t), (x', t')) = k_s(x, x') k_t(t, t')`` (``k_s`` the spatial kernel of
:mod:`.base`, ``t >= 0`` mission time):

- ``"forgetting"``: ``k_t = 1 + q min(t, t')``, a random walk: between two reads the field
  changes by an increment ``GP(0, q dt k_s)``, so the posterior's covariance grows by
  ``q dt K_s`` (``q``: ``estimation.process_noise``, prior variance per second);
- ``"ou"``: ``k_t = exp(-|t - t'| / tau)``, an Ornstein-Uhlenbeck process in time
  (``tau``: ``estimation.time_scale``, seconds): ``f_t = a f_s + sqrt(1 - a^2) e`` with
  ``a = exp(-(t - s) / tau)`` and ``e ~ GP(0, k_s)``, independent of the past.

Both are Markov in time, so the posterior given every measurement up to ``t`` is a Gaussian
filtered forward in time (Sarkka and Hartikainen's state-space view of spatio-temporal GPs):
between two distinct measurement times ``s < t`` the state is predicted exactly, ``mu <- a mu``
and ``Sigma <- a^2 Sigma + b K_s`` (``a = 1, b = q (t - s)`` for ``forgetting``;
``b = 1 - a^2`` for ``ou``), then the measurements at ``t`` update it as in the static
estimators. The result equals the dense GP over ``(x, y, t)`` with the same kernel on the
snapped measurements, to the basis truncation of the static estimators (the tests compare to
1e-8), and costs:

- :class:`TemporalCellGaussianProcess`: per distinct measurement time, the static
  estimator's update (``O(k r^2)`` in the Gaussian kernel's weight space, ``O(k q^2)`` on the
  grid's covariance) plus the prediction (``O(r^2)``; ``O(q^2)``, and the prior ``K_s`` kept:
  twice the static memory, ``2 q^2`` floats);
- :class:`TemporalGridGaussianProcess`: per distinct measurement time folded at a read, one
  information update in weight space: two Cholesky factorisations and inverses of ``r x r``
  (about ``2 r^3`` flops, where the static one pays ``r^3`` once per read), and the grid's
  quadratic forms once per read; memory ``2 r^2`` floats, as the static one. A mission with
  ``sensing.every_steps = k`` measures at ``steps / k`` distinct times per iteration.

``time_step`` (``estimation.time_step``, seconds, optional) trades that exactness for speed:
measurement times are rounded down to its multiples (never before the posterior's time), so
measurements within one step count as taken at its start and cost one prediction and update
together; the result is then exact for the rounded times. A mission that measures every
navigation step and decides every ``k`` steps needs ``time_step = k * dt`` to pay one update
per decision.

A read at time ``t`` (``grid_mean_variance(t)``) predicts the posterior to ``t``; measurement
times must not precede the posterior's time. ``predict(points)`` at arbitrary points gives the
posterior at the nearest grid point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs

from ..errors import ConfigError
from .base import PRIOR_VARIANCE, as_points, as_values, one_blas_thread
from .cells import CellGaussianProcess
from .information import GridGaussianProcess
from .weights import PRIOR_TOL

__all__ = [
    "TEMPORAL",
    "TemporalCellGaussianProcess",
    "TemporalGridGaussianProcess",
    "TimeModel",
    "temporal_estimator",
]

TEMPORAL = ("none", "forgetting", "ou")
"""The values of ``estimation.temporal``."""


@dataclass(frozen=True)
class TimeModel:
    """The time factor of the kernel: ``kind`` ``"forgetting"`` (``process_noise`` ``q`` > 0,
    per second) or ``"ou"`` (``time_scale`` ``tau`` > 0, seconds); ``time_step``: the
    resolution measurement times are rounded down to (None: exact times)."""

    kind: str
    process_noise: float | None = None
    time_scale: float | None = None
    time_step: float | None = None

    def __post_init__(self) -> None:
        step = self.time_step
        if step is not None and not (math.isfinite(step) and step > 0):
            raise ConfigError(
                f"estimation.time_step: must be a finite number > 0 (seconds), got {step!r}"
            )
        if self.kind == "forgetting":
            q = self.process_noise
            if q is None or not (math.isfinite(q) and q > 0):
                raise ConfigError(
                    "estimation.process_noise: must be a finite number > 0 (prior variance "
                    f"per second) when temporal = 'forgetting', got {q!r}"
                )
        elif self.kind == "ou":
            tau = self.time_scale
            if tau is None or not (math.isfinite(tau) and tau > 0):
                raise ConfigError(
                    "estimation.time_scale: must be a finite number > 0 (seconds) when "
                    f"temporal = 'ou', got {tau!r}"
                )
        else:
            raise ConfigError(
                f"estimation.temporal: must be 'forgetting' or 'ou' for a time model, "
                f"got {self.kind!r}"
            )

    def transition(self, dt: float) -> tuple[float, float]:
        """``(a, b)`` of the prediction over ``dt >= 0`` seconds: ``f <- a f + sqrt(b) e``."""
        if self.kind == "forgetting":
            assert self.process_noise is not None
            return 1.0, self.process_noise * dt
        assert self.time_scale is not None
        a = math.exp(-dt / self.time_scale)
        return a, -math.expm1(-2.0 * dt / self.time_scale)  # 1 - a^2 without cancellation

    def prior_factor(self, t: float) -> float:
        """``k_t(t, t)``: the prior variance at time ``t`` over the spatial kernel's."""
        if self.kind == "forgetting":
            assert self.process_noise is not None
            return 1.0 + self.process_noise * t
        return 1.0

    def kernel(self, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
        """``k_t(t1_i, t2_j)`` ``(m, n)``."""
        a = np.asarray(t1, dtype=float)[:, None]
        b = np.asarray(t2, dtype=float)[None, :]
        if self.kind == "forgetting":
            assert self.process_noise is not None
            return 1.0 + self.process_noise * np.minimum(a, b)
        assert self.time_scale is not None
        return np.exp(-np.abs(a - b) / self.time_scale)


def _times(times: Any, m: int, since: float, step: float | None = None) -> np.ndarray:
    """The measurements' times ``(m,)`` checked, then rounded down to multiples of ``step``
    (not below ``since``)."""
    if times is None:
        return np.full(m, since)
    ts = np.asarray(times, dtype=float)
    if ts.ndim == 0:
        ts = np.full(m, float(ts))
    if ts.shape != (m,):
        raise ValueError(f"times: must have shape ({m},) to match points, got {ts.shape}")
    if not np.all(np.isfinite(ts)):
        raise ValueError("times: must be finite")
    if m and ts.min() < since:
        raise ValueError(
            f"times: must not precede the posterior's time {since!r} (the filter runs forward), "
            f"got {ts.min()!r}"
        )
    if step is not None:
        ts = np.maximum(np.floor(ts / step) * step, since)
    return ts


def _read_time(t: Any, since: float) -> float | None:
    if t is None:
        return None
    t = float(t)
    if not math.isfinite(t) or t < since:
        raise ValueError(
            f"t: must be finite and not before the posterior's time {since!r}, got {t}"
        )
    return t


class TemporalCellGaussianProcess(CellGaussianProcess):
    """The ``cells`` estimator with a :class:`TimeModel`: ``add(points, values, times)``,
    ``grid_mean_variance(t)`` (see the module docstring). Without times, measurements count
    at the posterior's time and a read does not move it."""

    temporal = True

    def __init__(
        self,
        kernel: str = "gaussian",
        scale: float = 0.04,
        noise_variance: float = 0.01,
        *,
        model: TimeModel,
    ) -> None:
        super().__init__(kernel, scale, noise_variance)
        self.model = model
        self.time = 0.0
        """The posterior's time (seconds)."""
        self._prior: np.ndarray | None = None

    def __repr__(self) -> str:
        return super().__repr__().replace("CellGaussianProcess(", "TemporalCellGaussianProcess(")

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        super().attach_grid(grid)
        self.time = 0.0
        self._prior = None if self._basis is not None else np.array(self._sigma, order="F")

    def _advance(self, t: float) -> None:
        dt = t - self.time
        if dt <= 0:
            return
        a, b = self.model.transition(dt)
        if self._basis is not None:
            if a != 1.0:
                self._sigma *= a * a
                self._mu_w *= a
                self._mu *= a
                self._var *= a * a
            self._sigma[np.diag_indices_from(self._sigma)] += b
            self._var += b * PRIOR_VARIANCE
        else:
            assert self._prior is not None
            if a != 1.0:
                self._sigma *= a * a
                self._mu *= a
            self._sigma += b * self._prior
        self.time = t

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray, times: Any = None) -> None:
        """Add measurements ``values (m,)`` taken at ``points (m, 2)`` at ``times (m,)``
        (seconds, not before :attr:`time`; a number: all at that time). One prediction and one
        update per distinct time, in time order."""
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        ts = _times(times, pts.shape[0], self.time, self.model.time_step)
        if pts.shape[0] == 0:
            return
        idx = self.snap(pts)
        for t in np.unique(ts):
            sel = ts == t
            self._advance(float(t))
            self._add_snapped(idx[sel], vals[sel])
        self._n += pts.shape[0]
        self._predictor = None

    @one_blas_thread
    def grid_mean_variance(self, t: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the grid at time ``t`` (default: the
        posterior's time; a later one predicts the posterior forward to it)."""
        when = _read_time(t, self.time)
        if self._grid is None:
            raise RuntimeError("estimation: no grid attached; call attach_grid(grid) first")
        if when is not None:
            self._advance(when)
        return super().grid_mean_variance()

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance at the grid point nearest to each of ``points``, at the
        posterior's time."""
        idx = self.snap(points)
        mean, var = self.grid_mean_variance()
        return mean[idx], var[idx]


class TemporalGridGaussianProcess(GridGaussianProcess):
    """The ``grid`` estimator with a :class:`TimeModel` (see the module docstring): ``add``
    keeps the measurements by time; a read folds them in, one information update per distinct
    time. The weight-space posterior ``N(m_w, Sigma_w)`` is kept in covariance form (``Sigma_w``
    in the static estimator's ``P^{-1}`` array). Split bases (``variance_tol > tol``) are not
    supported."""

    temporal = True

    def __init__(
        self,
        kernel: str = "gaussian",
        scale: float = 0.04,
        noise_variance: float = 0.01,
        tol: float = PRIOR_TOL,
        variance_tol: float | None = None,
        *,
        model: TimeModel,
    ) -> None:
        super().__init__(kernel, scale, noise_variance, tol, variance_tol)
        if self.variance_tol > self.tol:
            raise ConfigError(
                "estimation.variance_tol: split bases do not work with estimation.temporal; "
                f"leave it 0, got {self.variance_tol!r}"
            )
        self.model = model
        self.time = 0.0
        """The posterior's time (seconds)."""
        self._groups: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._latest = 0.0

    def __repr__(self) -> str:
        return super().__repr__().replace("GridGaussianProcess(", "TemporalGridGaussianProcess(")

    @one_blas_thread
    def attach_grid(self, grid: np.ndarray) -> None:
        super().attach_grid(grid)
        self.time = self._latest = 0.0
        self._groups = []

    @one_blas_thread
    def add(self, points: np.ndarray, values: np.ndarray, times: Any = None) -> None:
        """Add measurements ``values (m,)`` at ``points (m, 2)`` taken at ``times (m,)``
        (seconds, not before the latest measurement or read; a number: all at that time);
        ``O(m)``, folded in at the next read."""
        pts = as_points(points)
        vals = as_values(values, pts.shape[0])
        ts = _times(times, pts.shape[0], max(self.time, self._latest), self.model.time_step)
        if pts.shape[0] == 0:
            return
        idx = self.snap(pts)
        for t in np.unique(ts):
            sel = ts == t
            if self._groups and self._groups[-1][0] == t:  # more of the last time: one update
                _, i0, v0 = self._groups[-1]
                self._groups[-1] = (float(t), np.concatenate([i0, idx[sel]]),
                                    np.concatenate([v0, vals[sel]]))  # fmt: skip
            else:
                self._groups.append((float(t), idx[sel], vals[sel]))
        np.add.at(self._counts, idx, 1)
        np.add.at(self._sums, idx, vals)
        self._n += pts.shape[0]
        self._latest = float(ts.max())
        self._stale = True

    def _predict_state(self, t: float) -> None:
        """``m_w``, ``Sigma_w`` and the grid's mean and variance predicted to ``t``."""
        dt = t - self.time
        if dt <= 0:
            return
        a, b = self.model.transition(dt)
        cov = self._covariance
        if a != 1.0:
            cov *= a * a
            self._mean_w *= a
            self._mean *= a
            self._var *= a * a
        cov[np.diag_indices_from(cov)] += b
        self._var += b * PRIOR_VARIANCE
        self.time = t

    def _fold(self, t: float, idx: np.ndarray, vals: np.ndarray) -> None:
        """The measurements of time ``t`` into ``N(m_w, Sigma_w)``: ``P = Sigma_w^{-1} +
        Phi^T N Phi``, ``m_w = P^{-1} (Sigma_w^{-1} m_w + Phi^T S / s^2)``, ``Sigma_w =
        P^{-1}``."""
        basis = self._require_grid()
        self._predict_state(t)
        s2 = self.noise_variance
        cells, inverse, count = np.unique(idx, return_inverse=True, return_counts=True)
        total = np.bincount(inverse, weights=vals, minlength=cells.shape[0])
        chol, info = dpotrf(self._covariance, lower=1, clean=1)
        if info != 0:  # pragma: no cover - a covariance with b > 0 added is positive definite
            raise np.linalg.LinAlgError(f"estimation: factorising Sigma_w failed (info {info})")
        info_mean = dpotrs(chol, self._mean_w, lower=1)[0]  # Sigma_w^{-1} m_w
        precision, info = dpotri(chol, lower=1, overwrite_c=1)
        if info != 0:  # pragma: no cover
            raise np.linalg.LinAlgError(f"estimation: inverting Sigma_w failed (info {info})")
        precision = np.asfortranarray(precision)
        basis.gram(cells, count / s2, precision)
        sums = np.zeros(self._q)
        sums[cells] = total / s2
        rhs = info_mean + basis.project(sums)
        chol, info = dpotrf(precision, lower=1, clean=1, overwrite_a=1)
        if info != 0:  # pragma: no cover - P = Sigma^{-1} + PSD is positive definite
            raise np.linalg.LinAlgError(f"estimation: factorising P failed (info {info})")
        self._mean_w = dpotrs(chol, rhs, lower=1)[0]
        cov, info = dpotri(chol, lower=1, overwrite_c=1)
        if info != 0:  # pragma: no cover
            raise np.linalg.LinAlgError(f"estimation: inverting P failed (info {info})")
        low = np.tril(cov)
        self._covariance = np.asfortranarray(low + np.tril(low, -1).T)

    def _solve(self) -> None:
        basis = self._require_grid()
        if not self._stale:
            return
        for t, idx, vals in self._groups:
            self._fold(t, idx, vals)
        self._groups = []
        self._fresh[:] = 0
        self._stale = False
        self._mean = basis.expand(self._mean_w)
        var = basis.left_out * self.model.prior_factor(self.time) + basis.quadratic(
            self._covariance
        )
        self._var = np.maximum(var, 0.0, out=var)
        self.solves += 1

    @one_blas_thread
    def grid_mean_variance(self, t: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(q,)`` on the grid at time ``t`` (default: that of the
        latest measurement folded in; a later one predicts the posterior forward to it)."""
        self._require_grid()
        when = _read_time(t, max(self.time, self._latest))
        self._solve()
        if when is not None:
            self._predict_state(when)
        return self._mean.copy(), self._var.copy()

    @one_blas_thread
    def predict(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance at the grid point nearest to each of ``points``."""
        idx = self.snap(points)
        mean, var = self.grid_mean_variance()
        return mean[idx], var[idx]


def temporal_estimator(config: Any, method: str) -> Any:
    """The temporal estimator of ``method`` (``"cells"`` or ``"grid"``) that ``config``'s
    ``estimation.temporal`` asks for, or None for ``"none"`` (or unset)."""
    e = config.estimation
    kind = getattr(e, "temporal", None)
    if kind in (None, "none"):
        return None
    model = TimeModel(
        kind,
        getattr(e, "process_noise", None),
        getattr(e, "time_scale", None),
        getattr(e, "time_step", None),
    )
    common = {
        "kernel": e.kernel,
        "scale": e.scale,
        "noise_variance": config.model_noise_variance,
        "model": model,
    }
    if method == "cells":
        return TemporalCellGaussianProcess(**common)
    if method == "grid":
        params = dict(e.params) if e.method == "grid" else {}
        return TemporalGridGaussianProcess(
            tol=params.get("tol", PRIOR_TOL), variance_tol=params.get("variance_tol"), **common
        )
    raise ConfigError(
        f"estimation.temporal: {kind!r} works with estimation.method 'cells' or 'grid', "
        f"got method {method!r}"
    )
