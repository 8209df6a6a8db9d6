"""Shared pieces of the estimators: kernels, input checks, the BLAS pin (and the protocol,
:class:`swarmcov.protocols.Estimator`, re-exported).

The prior is a zero-mean Gaussian Process with unit prior variance ``k(x, x) = 1``
(:data:`PRIOR_VARIANCE`) and one of the kernels in :data:`KERNELS`. :func:`kernel_matrix`
checks its arguments; :func:`evaluate_kernel` is the unchecked form the estimators use.

The estimators' public methods that do heavy BLAS work run under :func:`one_blas_thread`: BLAS
limited to one thread for the call, whatever the process's setting, and the setting restored
after it. Their updates and solves are too small to gain from a second BLAS thread on a shared
machine, where it mostly adds contention (one add of 16 points to 1,600 and the grid posterior
took 134 ms with two threads on a loaded 2-core machine, 5.7 ms with one), and their results
then do not depend on the thread setting. Entering the limit costs about 10 microseconds: the
thread pools' controller is found once and cached, and a call made inside another pinned call
changes nothing.

Shapes: points ``(m, 2)``, values ``(m,)``.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any, ClassVar, Literal, TypeVar, get_args

import numpy as np
from scipy.spatial.distance import cdist
from threadpoolctl import ThreadpoolController

from ..config.rules import PositiveFloat, check_value
from ..config.stages import own_params
from ..errors import ConfigError
from ..protocols import Estimator

__all__ = [
    "CHUNK_ELEMENTS",
    "KERNELS",
    "PRIOR_VARIANCE",
    "Estimator",
    "as_points",
    "as_values",
    "check_kernel",
    "check_noise",
    "evaluate_kernel",
    "kernel_matrix",
    "one_blas_thread",
    "readonly",
]

Kernel = Literal["gaussian", "exponential"]
"""The kernel forms (``estimation.kernel``)."""
KERNELS: tuple[str, ...] = get_args(Kernel)
"""Names of the available kernels."""

PRIOR_VARIANCE = 1.0
"""``k(x, x)`` for every kernel: the prior variance of the field at any point."""

CHUNK_ELEMENTS = 1 << 24
"""Predictions at arbitrary points solve for at most this many entries at a time (128 MiB)."""


# --------------------------------------------------------------------------- validation
def check_kernel(kind: object, scale: object) -> tuple[str, float]:
    """The kernel's name and its scale as a float; :class:`ConfigError` unless valid (the rules
    of ``estimation.kernel`` and ``estimation.scale``)."""
    kernel = check_value(Kernel, kind, "estimation.kernel", ConfigError)
    return kernel, check_value(PositiveFloat, scale, "estimation.scale", ConfigError)


def check_noise(noise_variance: object) -> float:
    """The noise variance as a float; :class:`ConfigError` unless finite and > 0."""
    return check_value(PositiveFloat, noise_variance, "estimation.noise_variance", ConfigError)


class FromConfig:
    """The registry's factory of an estimator, ``from_config(config, world)``: the
    configuration's ``estimation.kernel``, ``scale`` and model noise variance
    (:attr:`~swarmcov.config.Config.model_noise_variance`), and the estimator's own keys of
    ``[estimation]`` (those of its ``Params``, when it has one); with
    ``estimation.hyperparameters = "marginal_likelihood"``, wrapped in the estimator that learns
    the scale and the noise (:class:`~swarmcov.estimation.hyper.FittedGaussianProcess`); with
    ``estimation.temporal``, its temporal form (:mod:`swarmcov.estimation.temporal`)."""

    #: The name of this estimator's temporal form (``estimation.temporal``), if it has one.
    temporal_form: ClassVar[str | None] = None

    @classmethod
    def from_config(cls, config: Any, world: Any) -> Any:
        e = config.estimation
        if e.temporal not in (None, "none"):
            from .temporal import temporal_estimator

            return temporal_estimator(config, cls.temporal_form or cls.__name__)
        own = own_params(cls, e)
        build: Callable[..., Any] = cls

        def make(scale: float, noise_variance: float) -> Any:
            return build(kernel=e.kernel, scale=scale, noise_variance=noise_variance, **own)

        if e.hyperparameters == "fixed":
            return make(e.scale, config.model_noise_variance)
        from .hyper import FitSettings, FittedGaussianProcess

        settings = FitSettings(
            refit_every=e.refit_every, refit_growth=e.refit_growth, max_points=e.fit_points
        )
        return FittedGaussianProcess(make, e.kernel, e.scale, config.model_noise_variance, settings)


def as_points(points: object, name: str = "points") -> np.ndarray:
    """``points`` as a float array ``(m, 2)``; ``ValueError`` (naming ``name``) otherwise."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{name}: must have shape (m, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name}: values must be finite")
    return pts


def as_values(values: object, m: int) -> np.ndarray:
    """``values`` as a float array ``(m,)`` of finite values; ``ValueError`` otherwise."""
    vals = np.asarray(values, dtype=float)
    if vals.ndim != 1 or vals.shape[0] != m:
        raise ValueError(f"values: must have shape ({m},) to match points, got {vals.shape}")
    if not np.all(np.isfinite(vals)):
        raise ValueError("values: must be finite")
    return vals


# ----------------------------------------------------------------------------- kernels
def kernel_matrix(kind: str, scale: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Kernel matrix ``k(a_i, b_j)``, ``(p, q)`` for points ``a`` ``(p, 2)`` and ``b`` ``(q, 2)``.

    ``kind`` is ``"gaussian"`` (``exp(-|a-b|^2 / scale)``) or ``"exponential"``
    (``exp(-|a-b| / scale)``); ``scale`` must be > 0.
    """
    kind, scale = check_kernel(kind, scale)
    a = as_points(a, "a")
    b = as_points(b, "b")
    return evaluate_kernel(kind, scale, a, b)


def evaluate_kernel(kind: str, scale: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`kernel_matrix` ``(p, q)`` without the checks of its arguments."""
    if kind == "gaussian":
        d = cdist(a, b, "sqeuclidean")
    else:
        d = cdist(a, b, "euclidean")
    d *= -1.0 / scale
    return np.exp(d, out=d)


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a``."""
    v = a.view()
    v.setflags(write=False)
    return v


# ----------------------------------------------------------------------------- BLAS pin
_F = TypeVar("_F", bound=Callable[..., Any])

_pin_lock = threading.Lock()
_pin_depth = 0
_pin_limiter: Any = None
_blas: ThreadpoolController | None = None


def _enter_pin() -> None:
    global _pin_depth, _pin_limiter, _blas
    with _pin_lock:
        if _pin_depth == 0:
            if _blas is None:
                _blas = ThreadpoolController().select(user_api="blas")
            _pin_limiter = _blas.limit(limits=1, user_api="blas")
        _pin_depth += 1


def _exit_pin() -> None:
    global _pin_depth, _pin_limiter
    with _pin_lock:
        _pin_depth -= 1
        if _pin_depth == 0:
            _pin_limiter.restore_original_limits()
            _pin_limiter = None


def one_blas_thread(method: _F) -> _F:
    """Decorator: run ``method`` with BLAS limited to one thread, then restore the setting.

    The outermost pinned call in the process sets the limit and the last one to return
    restores it, so nested pinned calls (and calls from several Python threads at once) cost
    a lock and a counter. The BLAS libraries are those loaded when the first pinned call
    runs (numpy's and scipy's). The function without the pin stays at ``__wrapped__``.
    """

    @functools.wraps(method)
    def pinned(*args: Any, **kwargs: Any) -> Any:
        _enter_pin()
        try:
            return method(*args, **kwargs)
        finally:
            _exit_pin()

    return pinned  # type: ignore[return-value]
