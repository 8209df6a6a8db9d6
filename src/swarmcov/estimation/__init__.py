"""Estimation stage: Gaussian Process regression of the sensory function.

The prior is a zero-mean Gaussian Process with unit prior variance ``k(x, x) = 1`` and one of
two kernels (method notes, section 1):

- ``"gaussian"`` (default): ``k(a, b) = exp(-|a - b|^2 / scale)``;
- ``"exponential"`` (the paper's literal formula): ``k(a, b) = exp(-|a - b| / scale)``.

Measurements carry independent Gaussian noise of variance ``noise_variance`` (section 2).

Estimators follow the :class:`Estimator` protocol and are chosen by name
(``estimation.method``) from :mod:`swarmcov.registry`, where the built-ins are:

- ``"exact"`` (:class:`GaussianProcess`): exact GP regression on every measurement. The Cholesky
  factor of ``K + s^2 I`` is extended by a block update when measurements arrive, never refitted.
  With the grid attached (``attach_grid``) its posterior there is kept up to date: with
  ``V = L^{-1} K(X, grid)`` stored, ``m_new`` new measurements cost ``O(m_new * m * q)`` rather
  than ``O(m^2 q)``; memory and cost grow with the number of measurements ``m``. For the Gaussian
  kernel on a tensor grid, ``V`` is stored in a separable basis of the kernel's rows on the grid,
  truncated where it leaves out at most 1e-14 of any row (``grid_rank`` columns instead of
  ``q``: 961 of 2,500 at the defaults), and the new rows' ``L21`` come from a compiled forward
  substitution (``swarmcov.estimation._linalg``); the results stay those of the exact GP to
  about 1e-12.
- ``"cells"`` (:class:`CellGaussianProcess`): measurements are snapped to the nearest point of the
  attached grid, and the posterior on the ``q`` grid points is kept as a Gaussian (mean and
  covariance) updated by exact Kalman steps: ``O(k q^2)`` per add of measurements at ``k``
  distinct points, ``q^2`` floats of memory, whatever the number of measurements. Its
  posterior is exactly that of the exact GP on the snapped measurements.
- ``"auto"`` (:class:`AutoGaussianProcess`): ``"exact"`` while the measurements are no more
  than :func:`exact_limit` of the grid (its cell count, or more while the exact GP's state fits
  in :data:`EXACT_STATE_BYTES`), ``"cells"`` from then on. :func:`resolve_method` makes a
  mission of ``"exact"`` that plans more measurements than that run ``"auto"``.
- ``"grid"`` (:class:`GridGaussianProcess`): measurements snapped to the attached grid, kept
  as per-point counts and sums (``O(k)`` per add of ``k`` measurements); the posterior is
  solved in the information form of the prior's weight space (``r`` dimensions) only when it
  is read after new data: one Cholesky factorisation of the ``r x r`` precision per solve,
  ``2 r^2`` floats of memory, whatever the number of measurements. Built for footprint
  sensors, which measure every cell of a window at every step.

Every estimator's ``add``, ``attach_grid``, ``predict`` and ``grid_mean_variance`` run with BLAS
limited to one thread (``threadpoolctl``), whatever the process's setting, and restore the
setting on return: the results do not depend on the thread setting, and a second BLAS thread
on updates of this size mostly adds contention (on a loaded 2-core machine, adding 16
measurements to 1,600 and reading the grid posterior took 134 ms with two BLAS threads, 5.7 ms
with one). Entering the limit costs about 10 microseconds (:func:`base.one_blas_thread`).

Modules: :mod:`.base` (kernels, input checks, the :class:`Estimator` protocol, the BLAS pin),
:mod:`.separable` (the Gaussian kernel's separable basis on tensor grids), :mod:`.factor` (the
exact GP's incremental factor), :mod:`._linalg` (its compiled forward substitution),
:mod:`.weights` (the prior's weight-space bases of the grid estimator), :mod:`.exact`,
:mod:`.cells`, :mod:`.auto` and :mod:`.information` (the four estimators).

Shapes: points ``(m, 2)``, values ``(m,)``, predictions ``(q,)``.
"""

from __future__ import annotations

from .auto import EXACT_STATE_BYTES, AutoGaussianProcess, exact_limit, resolve_method
from .base import KERNELS, Estimator, kernel_matrix
from .cells import CellGaussianProcess
from .exact import GaussianProcess
from .information import GridGaussianProcess

__all__ = [
    "EXACT_STATE_BYTES",
    "AutoGaussianProcess",
    "KERNELS",
    "CellGaussianProcess",
    "Estimator",
    "GaussianProcess",
    "GridGaussianProcess",
    "exact_limit",
    "kernel_matrix",
    "resolve_method",
]
