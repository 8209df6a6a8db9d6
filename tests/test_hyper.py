"""The learned hyperparameters (swarmcov.estimation.hyper) against scikit-learn's
GaussianProcessRegressor (ConstantKernel * RBF + WhiteKernel, and Matern(nu=0.5) for the
exponential kernel) on random problems, and the per-cell summary against the raw likelihood."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

from swarmcov.estimation.hyper import (
    FitData,
    Hyperparameters,
    fit_hyperparameters,
    log_marginal_likelihood,
    summarise,
)

pytestmark = pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")

BOUNDS = ((1e-2, 1e2), (1e-3, 1.0), (1e-5, 1.0))  # sigma_f^2, s, sigma_n^2


def _problem(seed: int, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, size=(n, 2))
    centre = rng.uniform(0.2, 0.8, size=2)
    width = rng.uniform(0.05, 0.3)
    amp = rng.uniform(0.5, 5.0)
    y = amp * np.exp(-((x - centre) ** 2).sum(axis=1) / width) + rng.normal(0, 0.1, n)
    return x, y


def _sklearn_kernel(kind: str):
    (f_lo, f_hi), (s_lo, s_hi), (n_lo, n_hi) = BOUNDS
    if kind == "gaussian":  # exp(-d^2 / s) = exp(-d^2 / (2 l^2)): l = sqrt(s / 2)
        shape = RBF(0.2, length_scale_bounds=(math.sqrt(s_lo / 2), math.sqrt(s_hi / 2)))
    else:  # exp(-d / s): Matern with nu = 1/2 and l = s
        shape = Matern(0.2, length_scale_bounds=(s_lo, s_hi), nu=0.5)
    return ConstantKernel(1.0, (f_lo, f_hi)) * shape + WhiteKernel(0.01, (n_lo, n_hi))


def _sklearn_theta(kind: str, theta: np.ndarray) -> np.ndarray:
    """Ours ``log(sigma_f^2, s, sigma_n^2)`` as scikit-learn's ``log(c, l, noise)``."""
    t = np.array(theta, dtype=float)
    if kind == "gaussian":
        t[1] = 0.5 * (t[1] - math.log(2.0))
    return t


@pytest.mark.parametrize("kind", ["gaussian", "exponential"])
@pytest.mark.parametrize("seed", range(4))
def test_likelihood_and_gradient_match_sklearn(kind: str, seed: int) -> None:
    x, y = _problem(seed)
    gp = GaussianProcessRegressor(_sklearn_kernel(kind), optimizer=None, alpha=0.0).fit(x, y)
    rng = np.random.default_rng(100 + seed)
    for _ in range(3):
        theta = rng.uniform(np.log([0.1, 0.01, 1e-3]), np.log([10.0, 0.5, 0.5]))
        ours, grad = log_marginal_likelihood(kind, FitData.raw(x, y), theta, eval_gradient=True)
        ref, ref_grad = gp.log_marginal_likelihood(_sklearn_theta(kind, theta), True)
        assert ours == pytest.approx(ref, rel=1e-10, abs=1e-10)
        if kind == "gaussian":  # d/dlog s = (d/dlog l) / 2
            ref_grad = ref_grad * np.array([1.0, 0.5, 1.0])
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("kind", ["gaussian", "exponential"])
@pytest.mark.parametrize("seed", range(5))
def test_fit_reaches_sklearn_likelihood(kind: str, seed: int) -> None:
    x, y = _problem(seed, n=30 + 10 * seed)
    gp = GaussianProcessRegressor(
        _sklearn_kernel(kind), n_restarts_optimizer=4, random_state=seed, alpha=0.0
    ).fit(x, y)
    best = gp.log_marginal_likelihood_value_
    fitted = fit_hyperparameters(
        kind, FitData.raw(x, y), Hyperparameters(1.0, 0.04, 0.01), BOUNDS, restarts=4, seed=seed
    )
    # scikit-learn's own likelihood at our values, so the formula is not ours alone
    ours = gp.log_marginal_likelihood(_sklearn_theta(kind, fitted.theta))
    assert ours == pytest.approx(fitted.log_likelihood, rel=1e-10, abs=1e-10)
    assert ours >= best - 1e-6 * abs(best)
    for v, (lo, hi) in zip(
        (fitted.signal_variance, fitted.scale, fitted.noise_variance), BOUNDS, strict=True
    ):
        assert lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)


def test_cell_summary_is_the_raw_likelihood_of_snapped_measurements() -> None:
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(np.arange(6) / 5, np.arange(6) / 5), axis=-1).reshape(-1, 2)
    cells = rng.integers(0, len(grid), size=120)  # many repeats per cell
    values = np.sin(3 * grid[cells, 0]) + grid[cells, 1] + rng.normal(0, 0.2, len(cells))
    summary = summarise(cells, grid, values)
    assert len(summary.means) < len(cells)
    raw = FitData.raw(grid[cells], values)
    for kind in ("gaussian", "exponential"):
        for theta in np.log([[1.0, 0.1, 0.04], [3.0, 0.02, 0.2], [0.5, 0.5, 0.01]]):
            a, ga = log_marginal_likelihood(kind, summary, theta, eval_gradient=True)
            b, gb = log_marginal_likelihood(kind, raw, theta, eval_gradient=True)
            assert a == pytest.approx(b, rel=1e-9)
            np.testing.assert_allclose(ga, gb, rtol=1e-7, atol=1e-8)


def test_gradient_matches_finite_differences_on_the_summary() -> None:
    rng = np.random.default_rng(3)
    grid = rng.uniform(0, 1, size=(25, 2))
    cells = rng.integers(0, 25, size=80)
    data = summarise(cells, grid, rng.normal(size=80))
    theta = np.log([2.0, 0.05, 0.3])
    _, grad = log_marginal_likelihood("gaussian", data, theta, eval_gradient=True)
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd = (
            log_marginal_likelihood("gaussian", data, theta + e)
            - log_marginal_likelihood("gaussian", data, theta - e)
        ) / (2 * h)
        assert grad[j] == pytest.approx(fd, rel=1e-5, abs=1e-6)
