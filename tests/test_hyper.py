"""The learned hyperparameters (swarmcov.estimation.hyper) against scikit-learn's
GaussianProcessRegressor (ConstantKernel * RBF + WhiteKernel, and Matern(nu=0.5) for the
exponential kernel) on random problems, and the per-cell summary against the raw likelihood."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

from swarmcov.estimation import (
    AutoGaussianProcess,
    CellGaussianProcess,
    GaussianProcess,
    GridGaussianProcess,
)
from swarmcov.estimation.hyper import (
    FitData,
    FitSettings,
    FittedGaussianProcess,
    Hyperparameters,
    fit_hyperparameters,
    log_marginal_likelihood,
    summarise,
)

pytestmark = pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")

ESTIMATORS = {
    "exact": GaussianProcess,
    "cells": CellGaussianProcess,
    "grid": GridGaussianProcess,
    "auto": AutoGaussianProcess,
}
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


# ------------------------------------------------------------------- the fitted estimator
def _grid(n: int = 12) -> np.ndarray:
    c = (np.arange(n) + 0.5) / n
    return np.stack(np.meshgrid(c, c), axis=-1).reshape(-1, 2)


def _fitted(method: str, settings: FitSettings | None = None) -> FittedGaussianProcess:
    def make(scale: float, noise: float):
        return ESTIMATORS[method](kernel="gaussian", scale=scale, noise_variance=noise)

    return FittedGaussianProcess(make, "gaussian", 0.4, 0.01, settings)


def _gp_sample(seed: int, grid: np.ndarray, sf2: float, scale: float, sn2: float, m: int):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(grid), size=m)
    cov = sf2 * np.exp(-((grid[:, None] - grid[None]) ** 2).sum(-1) / scale)
    f = np.linalg.cholesky(cov + 1e-9 * np.eye(len(grid))) @ rng.normal(size=len(grid))
    return grid[idx], f[idx] + rng.normal(0, math.sqrt(sn2), m), f


@pytest.mark.parametrize("method", ["exact", "cells", "grid", "auto"])
def test_fitted_posterior_is_the_gp_of_the_fitted_values(method: str) -> None:
    """After a fit, the posterior on the grid is scikit-learn's GP with the fitted kernel
    (on the measurements snapped to the grid, which the grid points here are), mean as it is and
    variance relative to the fitted signal variance."""
    grid = _grid()
    x, y, _ = _gp_sample(1, grid, 4.0, 0.05, 0.05, 60)
    est = _fitted(method)
    est.attach_grid(grid)
    est.add(x[:30], y[:30])
    est.add(x[30:], y[30:])
    mean, var = est.grid_mean_variance()
    assert est.fits == 1
    h = est.hyperparameters
    assert h.scale != 0.4
    kernel = ConstantKernel(h.signal_variance, "fixed") * RBF(
        math.sqrt(h.scale / 2), "fixed"
    ) + WhiteKernel(h.noise_variance, "fixed")
    gp = GaussianProcessRegressor(kernel, optimizer=None, alpha=0.0).fit(x, y)
    ref_mean, ref_std = gp.predict(grid, return_std=True)
    ref_var = (ref_std**2 - h.noise_variance) / h.signal_variance
    np.testing.assert_allclose(mean, ref_mean, atol=1e-6 * np.abs(y).max())
    np.testing.assert_allclose(var, ref_var, atol=1e-6)


def test_fit_recovers_the_hyperparameters_of_a_gp_sample() -> None:
    grid = _grid(16)
    x, y, _ = _gp_sample(2, grid, 9.0, 0.02, 0.04, 400)
    fitted = fit_hyperparameters(
        "gaussian", FitData.raw(x, y), Hyperparameters(1.0, 0.4, 0.01), BOUNDS, restarts=2
    )
    assert fitted.scale == pytest.approx(0.02, rel=0.3)
    assert fitted.noise_variance == pytest.approx(0.04, rel=0.3)
    assert fitted.signal_variance == pytest.approx(9.0, rel=0.6)


def test_refits_follow_refit_every_and_growth() -> None:
    grid = _grid()
    x, y, _ = _gp_sample(3, grid, 1.0, 0.05, 0.01, 400)
    est = _fitted("grid", FitSettings(refit_every=3, refit_growth=100.0, min_points=8))
    est.attach_grid(grid)
    fits = []
    for k in range(10):
        est.add(x[8 * k : 8 * k + 8], y[8 * k : 8 * k + 8])
        est.grid_mean_variance()
        fits.append(est.fits)
    assert fits == [1, 1, 1, 2, 2, 2, 3, 3, 3, 4]
    grow = _fitted("grid", FitSettings(refit_every=100, refit_growth=2.0, min_points=8))
    grow.attach_grid(grid)
    fits = []
    for k in range(10):
        grow.add(x[8 * k : 8 * k + 8], y[8 * k : 8 * k + 8])
        grow.grid_mean_variance()
        fits.append(grow.fits)
    assert fits == [1, 2, 2, 3, 3, 3, 3, 4, 4, 4]  # at 8, 16, 32 and 64 measurements


def test_beyond_max_points_the_fit_runs_on_the_cell_summary() -> None:
    grid = _grid(8)
    x, y, _ = _gp_sample(4, grid, 1.0, 0.05, 0.01, 500)
    est = _fitted("cells", FitSettings(max_points=100))
    est.attach_grid(grid)
    est.add(x, y)
    data = est.fit_data()
    assert len(data.means) == len(np.unique(x, axis=0)) <= 64
    assert data.n_measurements == 500
    cells = np.argmin(((x[:, None] - grid[None]) ** 2).sum(-1), axis=1)
    ref = summarise(cells, grid, y)  # from the raw values, in one pass
    np.testing.assert_array_equal(data.points, ref.points)
    np.testing.assert_allclose(data.means, ref.means, rtol=1e-12)
    assert data.within == pytest.approx(ref.within, rel=1e-9)
    small = _fitted("cells", FitSettings(max_points=20))
    small.attach_grid(grid)
    small.add(x, y)
    sub = small.fit_data()
    assert len(sub.means) == 20
    again = small.fit_data()  # seeded: the same subsample
    np.testing.assert_array_equal(sub.points, again.points)


# ------------------------------------------------------------------------------ missions
@pytest.mark.parametrize("method", ["exact", "grid"])
def test_mission_records_the_fitted_values_and_repeats_them(method: str, tmp_path) -> None:
    import swarmcov
    from swarmcov.record import HYPERPARAMETER_COLUMNS, METRIC_COLUMNS

    config = swarmcov.load_scenario("scenario1").replace_keys(
        {
            "estimation.method": method,
            "estimation.hyperparameters": "marginal_likelihood",
            "estimation.scale": 0.4,
            "estimation.refit_every": 2,
            "mission.iterations": 5,
        }
    )
    result = swarmcov.run(config, seed=1)
    m = result.metrics
    assert tuple(m) == METRIC_COLUMNS + HYPERPARAMETER_COLUMNS
    # 8 robots: the first iteration's 8 measurements are enough for the first fit
    assert np.all(np.isfinite(m["fit_log_likelihood"]))
    assert m["fit_scale"][-1] != 0.4  # learned away from the start
    header = (result.save(tmp_path / "a") / "metrics.csv").read_text().splitlines()[0]
    assert header.endswith(",".join(HYPERPARAMETER_COLUMNS))
    loaded = swarmcov.load_run(tmp_path / "a")
    for k in HYPERPARAMETER_COLUMNS:
        np.testing.assert_array_equal(loaded.metrics[k], m[k])
    again = swarmcov.run(config, seed=1)
    for k in HYPERPARAMETER_COLUMNS + ("mse",):
        np.testing.assert_array_equal(again.metrics[k], m[k])
    np.testing.assert_array_equal(again.posterior_mean, result.posterior_mean)


def test_fixed_mode_writes_no_fit_columns() -> None:
    import swarmcov
    from swarmcov.record import METRIC_COLUMNS

    config = swarmcov.load_scenario("scenario1").replace_key("mission.iterations", 1)
    assert config.estimation.hyperparameters == "fixed"
    assert tuple(swarmcov.run(config, seed=0).metrics) == METRIC_COLUMNS


SIDE_BY_SIDE = """
description = "lloyd with fixed and learned hyperparameters"
seeds = 1
marks = [2.0]
curve_step = 1.0
[set]
"mission.time_limit_s" = 3.0
iterations = 20
strategy = "replan"

[[worlds]]
label = "s1-n4"
scenario = "scenario1"
set = { robots = 4, "estimation.scale" = 0.4 }

[[controllers]]
name = "lloyd"

[[controllers]]
name = "lloyd"
label = "lloyd-learned"
set = { "estimation.hyperparameters" = "marginal_likelihood" }
"""


@pytest.mark.slow  # a Dask cluster and two missions
def test_benchmark_runs_a_controller_in_both_modes_side_by_side(tmp_path) -> None:
    import pandas as pd

    from swarmcov.cli import main
    from swarmcov.experiments.benchmark import parse_benchmark

    spec = tmp_path / "side.toml"
    spec.write_text(SIDE_BY_SIDE, encoding="utf-8")
    runs = parse_benchmark(SIDE_BY_SIDE).runs()
    modes = {r.param_dict()["controller"]: r.config.estimation.hyperparameters for r in runs}
    assert modes == {"lloyd": "fixed", "lloyd-learned": "marginal_likelihood"}
    out = tmp_path / "out"
    assert main(["benchmark", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    assert sorted(table["controller"]) == ["lloyd", "lloyd-learned"]
    assert table["final_rmse"].notna().all()
