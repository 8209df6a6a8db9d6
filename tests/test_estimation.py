"""Tests of the estimation stage against independent references and of its GP properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import cho_factor, cho_solve
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, Matern
from threadpoolctl import ThreadpoolController, threadpool_limits

from swarmcov import registry
from swarmcov.errors import ConfigError
from swarmcov.estimation import (
    KERNELS,
    AutoGaussianProcess,
    CellGaussianProcess,
    Estimator,
    GaussianProcess,
    GridGaussianProcess,
    exact_limit,
    kernel_matrix,
)
from swarmcov.world import World

SCALE = 0.04
NOISE = 0.01

#: The built-in estimators' classes, by the names they are registered under.
ESTIMATORS = {
    "exact": GaussianProcess,
    "cells": CellGaussianProcess,
    "auto": AutoGaussianProcess,
    "grid": GridGaussianProcess,
}


def make_estimator(name, **kwargs):
    """The built-in estimator registered as ``name``, built from its class with ``kwargs``."""
    return ESTIMATORS[name](**kwargs)


def test_the_registry_lists_the_built_in_estimators():
    assert registry.available("estimator")[: len(ESTIMATORS)] == tuple(ESTIMATORS)


def field(x: np.ndarray) -> np.ndarray:
    """A smooth field of the magnitude of the paper's sensory functions (peaks near 20)."""
    return 20.0 * np.exp(-np.sum((x - 0.3) ** 2, axis=1) / 0.04) + 7.0 * np.sin(4.0 * x[:, 1])


def batches(rng: np.random.Generator, count: int, low: int = 8, high: int = 16):
    for _ in range(count):
        n = int(rng.integers(low, high + 1))
        x = rng.random((n, 2))
        yield x, field(x) + rng.normal(0.0, np.sqrt(NOISE), n)


def batch_posterior(kind, scale, noise, x, y, q):
    """Reference: one dense Cholesky solve of the full system."""
    k = kernel_matrix(kind, scale, x, x) + noise * np.eye(len(x))
    c = cho_factor(k, lower=True)
    ks = kernel_matrix(kind, scale, x, q)
    mean = ks.T @ cho_solve(c, y)
    var = 1.0 - np.sum(ks * cho_solve(c, ks), axis=0)
    return mean, np.maximum(var, 0.0), np.linalg.cholesky(k)


def grown(kind: str, seed: int = 0, count: int = 40, grid: np.ndarray | None = None):
    rng = np.random.default_rng(seed)
    gp = GaussianProcess(kernel=kind, scale=SCALE, noise_variance=NOISE)
    if grid is not None:
        gp.attach_grid(grid)
    for x, y in batches(rng, count):
        gp.add(x, y)
    return gp


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    """The solves here are small: threaded BLAS only adds contention on a shared machine."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


QUERY = np.random.default_rng(99).random((300, 2))
UNIT_GRID = World().centres


# ----------------------------------------------------------------------------- kernels
@pytest.mark.parametrize("kind", KERNELS)
def test_kernel_matrix_matches_formula(kind):
    rng = np.random.default_rng(1)
    a, b = rng.random((7, 2)), rng.random((5, 2))
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    expected = np.exp(-(d**2) / SCALE) if kind == "gaussian" else np.exp(-d / SCALE)
    k = kernel_matrix(kind, SCALE, a, b)
    assert k.shape == (7, 5)
    np.testing.assert_allclose(k, expected, rtol=1e-13, atol=0)
    np.testing.assert_allclose(np.diag(kernel_matrix(kind, SCALE, a, a)), 1.0)


@pytest.mark.parametrize(
    ("kind", "scale", "needle"),
    [("laplace", 0.04, "estimation.kernel"), ("gaussian", 0.0, "estimation.scale"),
     ("gaussian", -1.0, "estimation.scale"), ("exponential", np.nan, "estimation.scale")],
)  # fmt: skip
def test_kernel_matrix_rejects_bad_config(kind, scale, needle):
    with pytest.raises(ConfigError, match=needle) as err:
        kernel_matrix(kind, scale, np.zeros((1, 2)), np.zeros((1, 2)))
    if needle == "estimation.kernel":
        assert "'gaussian'" in str(err.value) and "'exponential'" in str(err.value)


# --------------------------------------------------------------- exact vs references
@pytest.mark.parametrize("kind", KERNELS)
def test_incremental_equals_batch_solve(kind):
    gp = grown(kind)
    assert gp.n_points > 40 * 8
    mean_ref, var_ref, l_ref = batch_posterior(kind, SCALE, NOISE, gp.points_, gp.values_, QUERY)
    mean, var = gp.predict(QUERY)
    np.testing.assert_allclose(mean, mean_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, var_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.L_, l_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gp.L_ @ gp.w_, gp.values_, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", KERNELS)
def test_equals_scikit_learn(kind):
    gp = grown(kind, seed=3, count=20)
    if kind == "gaussian":
        kernel = RBF(length_scale=np.sqrt(SCALE / 2.0))
    else:
        kernel = Matern(nu=0.5, length_scale=SCALE)
    ref = GaussianProcessRegressor(
        kernel=kernel, alpha=NOISE, optimizer=None, normalize_y=False
    ).fit(gp.points_, gp.values_)
    mean_ref, std_ref = ref.predict(QUERY, return_std=True)
    mean, var = gp.predict(QUERY)
    np.testing.assert_allclose(mean, mean_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(var, std_ref**2, rtol=0, atol=1e-8)


def test_single_point_adds_equal_batch():
    """Many one-point adds exercise the merging of factor row blocks."""
    rng = np.random.default_rng(5)
    x = rng.random((300, 2))
    y = field(x)
    gp = GaussianProcess()
    for i in range(len(x)):
        gp.add(x[i : i + 1], y[i : i + 1])
    assert len(gp._f.blocks) <= 10
    mean_ref, var_ref, _ = batch_posterior("gaussian", SCALE, NOISE, x, y, QUERY)
    mean, var = gp.predict(QUERY)
    np.testing.assert_allclose(mean, mean_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, var_ref, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------- properties
def test_empty_gp_returns_prior():
    mean, var = GaussianProcess().predict(QUERY)
    np.testing.assert_array_equal(mean, 0.0)
    np.testing.assert_array_equal(var, 1.0)


def test_empty_add_is_a_no_op():
    gp = GaussianProcess()
    gp.add(np.zeros((0, 2)), np.zeros(0))
    assert gp.n_points == 0


points_st = st.integers(min_value=0, max_value=2**32 - 1)


@settings(max_examples=25, deadline=None)
@given(
    seed=points_st,
    kind=st.sampled_from(KERNELS),
    scale=st.floats(0.005, 0.2),
    noise=st.floats(1e-3, 1.0),
    sizes=st.lists(st.integers(1, 12), min_size=1, max_size=6),
)
def test_variance_in_unit_interval_and_never_increases(seed, kind, scale, noise, sizes):
    rng = np.random.default_rng(seed)
    gp = GaussianProcess(kind, scale, noise)
    q = rng.random((50, 2))
    _, before = gp.predict(q)
    for n in sizes:
        x = rng.random((n, 2))
        gp.add(x, rng.normal(size=n))
        _, after = gp.predict(q)
        assert np.all((after >= 0.0) & (after <= 1.0))
        assert np.all(after <= before + 1e-12)
        before = after


@settings(max_examples=20, deadline=None)
@given(seed=points_st, kind=st.sampled_from(KERNELS), n=st.integers(1, 25))
def test_near_noiseless_data_is_interpolated(seed, kind, n):
    rng = np.random.default_rng(seed)
    lattice = np.stack(np.meshgrid(np.arange(10), np.arange(10)), axis=-1).reshape(-1, 2)
    x = (lattice[rng.choice(len(lattice), size=n, replace=False)] + 0.5) / 10.0
    y = rng.normal(0.0, 5.0, n)
    gp = GaussianProcess(kind, SCALE, 1e-10)
    gp.add(x[: n // 2], y[: n // 2])
    gp.add(x[n // 2 :], y[n // 2 :])
    mean, var = gp.predict(x)
    np.testing.assert_allclose(mean, y, rtol=0, atol=1e-6)
    assert np.all(var <= 1e-6)


# ------------------------------------------------------------------------ grid posterior
@pytest.mark.parametrize("kind", KERNELS)
def test_grid_posterior_equals_predict(kind):
    gp = grown(kind, seed=7, count=30, grid=UNIT_GRID)
    gm, gv = gp.grid_mean_variance()
    mean, var = gp.predict(UNIT_GRID)
    assert gm.shape == gv.shape == (len(UNIT_GRID),)
    np.testing.assert_allclose(gm, mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(gv, var, rtol=0, atol=1e-10)


def test_grid_attached_after_data_then_extended():
    rng = np.random.default_rng(11)
    gp = GaussianProcess()
    stream = list(batches(rng, 12))
    for x, y in stream[:5]:
        gp.add(x, y)
    gp.attach_grid(QUERY)
    for x, y in stream[5:]:
        gp.add(x, y)
    gm, gv = gp.grid_mean_variance()
    mean, var = gp.predict(QUERY)
    np.testing.assert_allclose(gm, mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(gv, var, rtol=0, atol=1e-10)


@pytest.mark.parametrize(
    ("grid", "attach_after"),
    [
        (UNIT_GRID, 0),
        (UNIT_GRID, 9),
        (World(domain=(0.0, 2.0, 0.0, 1.0), spacing=0.025).centres, 0),
        (World(domain=(-1.0, 0.5, 0.5, 1.5), spacing=0.02).centres[::-1].copy(), 4),
    ],
)
def test_separable_grid_basis_equals_dense_grid_posterior(grid, attach_after):
    """The Gaussian kernel's separable basis on tensor grids agrees with the stored V.

    Data cover the grid's bounding box and beyond it (rows of points outside the grid are
    kernel rows the basis must still hold); the grid in the last case is in reverse order.
    """
    rng = np.random.default_rng(21)
    lo, hi = grid.min(axis=0) - 0.2, grid.max(axis=0) + 0.2
    fast, dense = GaussianProcess(), GaussianProcess()
    for i in range(40):
        if i == attach_after:
            fast.attach_grid(grid)
            dense._f.attach_grid(grid, separable=False)
        x = lo + (hi - lo) * rng.random((16, 2))
        y = field(x) + rng.normal(0.0, np.sqrt(NOISE), 16)
        fast.add(x, y)
        dense.add(x, y)
    assert fast._f._basis is not None and fast.grid_rank == fast._f._basis.rank < len(grid)
    assert dense._f._basis is None and dense.grid_rank == len(grid)
    fm, fv = fast.grid_mean_variance()
    dm, dv = dense.grid_mean_variance()
    ref_mean, ref_var, _ = batch_posterior(
        "gaussian", SCALE, NOISE, fast.points_, fast.values_, grid
    )
    np.testing.assert_allclose(dm, ref_mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fm, ref_mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fv, ref_var, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fv, dv, rtol=0, atol=1e-12)


def test_separable_basis_holds_every_kernel_row():
    """Left-out part of k(x, grid) for points anywhere (far outside too) is below the tolerance."""
    from swarmcov.estimation.separable import BASIS_TOL, SeparableGrid

    basis = SeparableGrid.for_rows(UNIT_GRID, SCALE)
    assert basis is not None
    x = np.random.default_rng(3).uniform(-3.0, 4.0, (4000, 2))
    rows = kernel_matrix("gaussian", SCALE, x, UNIT_GRID)
    left = np.linalg.norm(rows - basis.expand(basis.coefficients(x)), axis=1)
    # kron(a, b) - kron(Pa, Pb) = (a - Pa) (x) b + Pa (x) (b - Pb): at most tol (|a| + |b|)
    u, w = np.unique(UNIT_GRID[:, 0]), np.unique(UNIT_GRID[:, 1])
    na = np.linalg.norm(np.exp(-((x[:, :1] - u) ** 2) / SCALE), axis=1)
    nb = np.linalg.norm(np.exp(-((x[:, 1:] - w) ** 2) / SCALE), axis=1)
    assert np.all(left <= BASIS_TOL * (na + nb) + 1e-15)
    # the basis is orthonormal, so coefficients carry the rows' norms
    np.testing.assert_allclose(
        np.linalg.norm(basis.coefficients(x), axis=1), np.linalg.norm(rows, axis=1), atol=1e-13
    )


@pytest.mark.parametrize(
    ("kind", "grid"),
    [("exponential", UNIT_GRID), ("gaussian", QUERY), ("gaussian", UNIT_GRID[1:].copy())],
)
def test_grid_basis_only_for_gaussian_kernel_on_tensor_grids(kind, grid):
    gp = GaussianProcess(kernel=kind)
    gp.attach_grid(grid)
    assert gp._f._basis is None


def test_basis_left_out_when_it_saves_nothing():
    """At a scale far below the spacing every 1-D kernel row is needed: the stored V is used."""
    from swarmcov.estimation.separable import SeparableGrid

    assert SeparableGrid.for_rows(UNIT_GRID, 1e-5) is None


@pytest.mark.parametrize("n", [1, 3, 4, 5, 16, 31, 33, 64])
def test_compiled_forward_solve_equals_blas(n):
    """The row-block forward substitution (few right-hand sides) against scipy's solve."""
    from scipy.linalg import solve_triangular

    from swarmcov.estimation._linalg import forward_rows

    rng = np.random.default_rng(n)
    gp = GaussianProcess()
    for size in (700, 5, 300, 3, 100, 7):
        gp.add(rng.random((size, 2)), rng.random(size))
    assert len(gp._f.blocks) == 4
    rhs = rng.normal(size=(gp.n_points, n))
    ref = solve_triangular(gp.L_, rhs, lower=True)
    z = forward_rows(gp._f.blocks, rhs.T)
    np.testing.assert_allclose(z.T, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_extension_by_many_points_equals_few():
    """Adds above and below the compiled solve's size limit give the same posterior."""
    from swarmcov.estimation.factor import FEW_RHS

    rng = np.random.default_rng(5)
    x = rng.random((300, 2))
    y = field(x)
    few, many = GaussianProcess(), GaussianProcess()
    few.add(x[:100], y[:100])
    many.add(x[:100], y[:100])
    for lo in range(100, 300, 8):
        few.add(x[lo : lo + 8], y[lo : lo + 8])
    many.add(x[100:], y[100:])
    assert 8 <= FEW_RHS < 200
    for a, b in zip(few.predict(QUERY), many.predict(QUERY), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_grid_posterior_without_grid_raises():
    with pytest.raises(RuntimeError, match="attach_grid"):
        GaussianProcess().grid_mean_variance()


def test_grid_before_data_is_prior():
    gp = GaussianProcess()
    gp.attach_grid(QUERY)
    gm, gv = gp.grid_mean_variance()
    np.testing.assert_array_equal(gm, 0.0)
    np.testing.assert_array_equal(gv, 1.0)


# ------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"noise_variance": 0.0}, "noise_variance"),
        ({"noise_variance": -1.0}, "noise_variance"),
        ({"noise_variance": "a lot"}, "noise_variance"),
        ({"scale": 0.0}, "scale"),
        ({"kernel": "rbf"}, "kernel"),
    ],
)
@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_bad_config_raises(name, kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        make_estimator(name, **kwargs)


@pytest.mark.parametrize(
    ("points", "values", "needle"),
    [
        (np.zeros((3, 3)), np.zeros(3), r"points: must have shape \(m, 2\)"),
        (np.zeros(3), np.zeros(3), r"points: must have shape \(m, 2\)"),
        (np.zeros((3, 2)), np.zeros(2), r"values: must have shape \(3,\)"),
        (np.zeros((3, 2)), np.zeros((3, 1)), r"values: must have shape \(3,\)"),
        (np.array([[0.1, np.nan]]), np.zeros(1), "points: values must be finite"),
        (np.array([[0.1, 0.2]]), np.array([np.inf]), "values: must be finite"),
    ],
)
def test_bad_data_raises_and_keeps_state(points, values, needle):
    gp = GaussianProcess()
    gp.add(np.array([[0.5, 0.5]]), np.array([1.0]))
    with pytest.raises(ValueError, match=needle):
        gp.add(points, values)
    assert gp.n_points == 1
    with pytest.raises(ValueError, match="must have shape"):
        gp.predict(np.zeros((2, 3)))


def test_unknown_estimator_lists_allowed_names():
    with pytest.raises(ConfigError, match="estimation.method") as err:
        registry.get("estimator", "sparse", key="estimation.method")
    for name in ESTIMATORS:
        assert repr(name) in str(err.value)


# -------------------------------------------------------- conformance of every estimator
@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_registered_estimator_conforms(name):
    est = make_estimator(name, kernel="gaussian", scale=SCALE, noise_variance=NOISE)
    assert isinstance(est, Estimator)
    est.attach_grid(UNIT_GRID)
    gm, gv = est.grid_mean_variance()
    np.testing.assert_array_equal(gm, 0.0)
    np.testing.assert_array_equal(gv, 1.0)
    rng = np.random.default_rng(13)
    for x, y in batches(rng, 6):
        est.add(x, y)
    assert est.n_points == sum(len(x) for x, _ in batches(np.random.default_rng(13), 6))
    mean, var = est.predict(QUERY)
    assert mean.shape == var.shape == (len(QUERY),)
    assert np.all((var >= 0.0) & (var <= 1.0))
    gm, gv = est.grid_mean_variance()
    pm, pv = est.predict(UNIT_GRID)
    np.testing.assert_allclose(gm, pm, rtol=0, atol=1e-10)
    np.testing.assert_allclose(gv, pv, rtol=0, atol=1e-10)


# --------------------------------------------------------------------- cells estimator
@pytest.mark.parametrize("kind", KERNELS)
def test_cells_equals_exact_gp_on_snapped_points(kind):
    world = World()
    rng = np.random.default_rng(17)
    cells = CellGaussianProcess(kind, SCALE, NOISE)
    cells.attach_grid(world.centres)
    exact = GaussianProcess(kind, SCALE, NOISE)
    # a small region, so that cells are revisited many times
    for _ in range(40):
        x = 0.3 + 0.2 * rng.random((16, 2))
        y = field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))
        cells.add(x, y)
        exact.add(world.centres[world.flat_index(x)], y)
    assert cells.n_points == exact.n_points == 640
    assert cells.n_cells < exact.n_points
    np.testing.assert_array_equal(cells.snap(exact.points_), world.flat_index(exact.points_))
    mean_ref, var_ref = exact.predict(QUERY)
    mean, var = cells.predict(QUERY)
    np.testing.assert_allclose(mean, mean_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(var, var_ref, rtol=0, atol=1e-8)
    gm, gv = cells.grid_mean_variance()
    em, ev = exact.predict(world.centres)
    np.testing.assert_allclose(gm, em, rtol=0, atol=1e-8)
    np.testing.assert_allclose(gv, ev, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    "world",
    [World(), World(domain=(0.0, 2.0, 0.0, 1.0), spacing=0.025)],
    ids=["unit", "2x1"],
)
def test_cells_weight_space_equals_grid_covariance_form(world, monkeypatch):
    """On tensor grids the cells estimator runs in weight space; the grid form is the reference."""
    from swarmcov.estimation.separable import SeparableGrid

    rng = np.random.default_rng(31)
    grid = world.centres
    fast = CellGaussianProcess()
    fast.attach_grid(grid)
    with monkeypatch.context() as m:
        m.setattr(SeparableGrid, "for_prior", classmethod(lambda cls, g, scale: None))
        dense = CellGaussianProcess()
        dense.attach_grid(grid)
    assert fast.state_size < len(grid) == dense.state_size
    hi = np.array([world.domain[1], world.domain[3]])
    for i in range(30):
        # a corner revisited every third add, the whole domain otherwise
        x = (0.2 if i % 3 else 1.0) * hi * rng.random((24, 2))
        y = field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))
        fast.add(x, y)
        dense.add(x, y)
    fm, fv = fast.grid_mean_variance()
    dm, dv = dense.grid_mean_variance()
    np.testing.assert_allclose(fm, dm, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fv, dv, rtol=0, atol=1e-12)
    assert fv.min() < 0.05  # the data did inform the posterior
    if len(grid) <= 2500:
        np.testing.assert_allclose(fast.covariance_, dense.covariance_, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.diag(fast.covariance_), fv, rtol=0, atol=1e-12)
    for a, b in zip(fast.predict(QUERY), dense.predict(QUERY), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_cells_prior_factor_reproduces_grid_kernel():
    from swarmcov.estimation.separable import SeparableGrid

    grid = World(domain=(0.0, 1.0, 0.0, 0.6), spacing=0.02).centres
    basis = SeparableGrid.for_prior(grid, SCALE)
    assert basis is not None and basis.rank < len(grid)
    phi = basis.grid_rows(np.arange(len(grid)))
    k = kernel_matrix("gaussian", SCALE, grid, grid)
    np.testing.assert_allclose(phi @ phi.T, k, rtol=0, atol=1e-13)
    c = np.random.default_rng(2).normal(size=(5, basis.rank))
    np.testing.assert_allclose(basis.expand(c), c @ phi.T, rtol=0, atol=1e-12)


def test_cells_dense_form_for_other_kernels_and_grids():
    for kind, grid in (("exponential", UNIT_GRID), ("gaussian", QUERY)):
        est = CellGaussianProcess(kernel=kind)
        est.attach_grid(grid)
        assert est.state_size == len(grid)


def test_cells_memory_is_fixed_by_the_grid():
    """However many measurements, the state is the grid's mean and covariance."""
    world = World(spacing=0.1)
    q = len(world.centres)
    rng = np.random.default_rng(19)
    cells = CellGaussianProcess()
    cells.attach_grid(world.centres)
    sizes = []
    for _ in range(100):
        x = rng.random((100, 2))
        cells.add(x, field(x))
        sizes.append(sum(a.nbytes for a in vars(cells).values() if isinstance(a, np.ndarray)))
    assert cells.n_points == 10_000
    assert cells.n_cells == q
    assert len(set(sizes)) == 1
    np.testing.assert_array_equal(cells.counts_.sum(), 10_000)
    cov = cells.covariance_
    np.testing.assert_array_equal(cov, cov.T)
    np.testing.assert_allclose(np.diag(cov), cells.grid_mean_variance()[1], rtol=0, atol=0)


def test_cells_batch_equals_one_at_a_time():
    """Kalman updates commute: one batch, or its measurements one by one, give one posterior."""
    world = World(spacing=0.1)
    rng = np.random.default_rng(29)
    x = rng.random((60, 2))
    y = field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))
    whole = CellGaussianProcess()
    whole.attach_grid(world.centres)
    whole.add(x, y)
    single = CellGaussianProcess()
    single.attach_grid(world.centres)
    for i in range(len(x)):
        single.add(x[i : i + 1], y[i : i + 1])
    for a, b in zip(whole.grid_mean_variance(), single.grid_mean_variance(), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_cells_needs_grid_first_and_keeps_it():
    cells = CellGaussianProcess()
    with pytest.raises(RuntimeError, match="attach_grid"):
        cells.add(np.array([[0.5, 0.5]]), np.array([1.0]))
    cells.attach_grid(UNIT_GRID)
    cells.add(np.array([[0.5, 0.5]]), np.array([1.0]))
    with pytest.raises(RuntimeError, match="cannot change"):
        cells.attach_grid(UNIT_GRID)


def test_predict_in_chunks_equals_one_solve(monkeypatch):
    gp = grown("gaussian", seed=23, count=5)
    whole = gp.predict(QUERY)
    monkeypatch.setattr("swarmcov.estimation.base.CHUNK_ELEMENTS", 7 * gp.n_points)
    chunked = gp.predict(QUERY)
    np.testing.assert_allclose(chunked[0], whole[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(chunked[1], whole[1], rtol=0, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(
    seed=points_st,
    kind=st.sampled_from(KERNELS),
    spacing=st.sampled_from([0.1, 0.125, 0.25]),
    sizes=st.lists(st.integers(1, 30), min_size=1, max_size=12),
)
def test_cells_equals_exact_on_snapped_points_any_batches(seed, kind, spacing, sizes):
    world = World(spacing=spacing)
    rng = np.random.default_rng(seed)
    cells = CellGaussianProcess(kind, SCALE, NOISE)
    cells.attach_grid(world.centres)
    exact = GaussianProcess(kind, SCALE, NOISE)
    for n in sizes:
        x = rng.random((n, 2))
        y = rng.normal(0.0, 5.0, n)
        cells.add(x, y)
        exact.add(world.centres[world.flat_index(x)], y)
    gm, gv = cells.grid_mean_variance()
    em, ev = exact.predict(world.centres)
    np.testing.assert_allclose(gm, em, rtol=0, atol=1e-8)
    np.testing.assert_allclose(gv, ev, rtol=0, atol=1e-8)


def test_repeated_positions_are_fine_with_noise():
    """Robots that stay put measure the same point again: the system stays positive definite."""
    gp = GaussianProcess()
    x = np.array([[0.4, 0.6], [0.7, 0.2]])
    for _ in range(20):
        gp.add(x, np.array([3.0, -1.0]))
    mean, var = gp.predict(x)
    # 20 observations of noise s^2 at one point act as one of noise s^2 / 20
    ref = GaussianProcess(noise_variance=NOISE / 20)
    ref.add(x, np.array([3.0, -1.0]))
    np.testing.assert_allclose(mean, ref.predict(x)[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, ref.predict(x)[1], rtol=0, atol=1e-9)


def test_singular_update_raises_and_keeps_state():
    gp = GaussianProcess(noise_variance=1e-300)
    gp.add(np.array([[0.5, 0.5]]), np.array([1.0]))
    before = gp.predict(QUERY)
    with pytest.raises(np.linalg.LinAlgError, match="increase noise_variance"):
        gp.add(np.array([[0.5, 0.5]]), np.array([1.0]))
    assert gp.n_points == 1
    after = gp.predict(QUERY)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])


# ------------------------------------------------------------ agreement across estimators
@pytest.mark.parametrize("kind", KERNELS)
def test_all_estimators_agree_on_grid_point_data(kind):
    """On measurements at grid points snapping is the identity: every estimator is the exact GP."""
    world = World(spacing=0.05)
    rng = np.random.default_rng(31)
    ests = {name: make_estimator(name, kernel=kind, scale=SCALE, noise_variance=NOISE)
            for name in sorted(ESTIMATORS)}  # fmt: skip
    for est in ests.values():
        est.attach_grid(world.centres)
    for _ in range(12):
        x = world.centres[rng.integers(0, len(world.centres), 16)]
        y = field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))
        for est in ests.values():
            est.add(x, y)
    ref_grid = ests["exact"].grid_mean_variance()
    ref_query = ests["exact"].predict(QUERY)
    for name, est in ests.items():
        assert est.n_points == 12 * 16, name
        for got, ref in zip(est.grid_mean_variance() + est.predict(QUERY),
                            ref_grid + ref_query, strict=True):  # fmt: skip
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8, err_msg=name)


def test_auto_is_exact_then_cells():
    world = World(spacing=0.1)
    q = len(world.centres)
    rng = np.random.default_rng(37)
    auto = make_estimator("auto", kernel="gaussian", scale=SCALE, noise_variance=NOISE)
    assert auto.switch_at is None and auto.method == "exact"
    auto.attach_grid(world.centres)
    assert auto.switch_at == exact_limit(q) > q
    auto = AutoGaussianProcess("gaussian", SCALE, NOISE, switch_at=q)
    auto.attach_grid(world.centres)
    assert auto.switch_at == q
    exact, cells = GaussianProcess(), CellGaussianProcess()
    exact.attach_grid(world.centres)
    cells.attach_grid(world.centres)
    methods = []
    while auto.n_points <= q:
        x = rng.random((16, 2))
        y = field(x)
        auto.add(x, y)
        exact.add(x, y)
        cells.add(x, y)
        methods.append(auto.method)
        ref = exact if auto.method == "exact" else cells
        for got, want in zip(auto.predict(QUERY), ref.predict(QUERY), strict=True):
            np.testing.assert_array_equal(got, want)
        for got, want in zip(auto.grid_mean_variance(), ref.grid_mean_variance(), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-10)
    assert methods == ["exact"] * (q // 16) + ["cells"]
    assert auto.n_points == cells.n_points > q
    with pytest.raises(RuntimeError, match="cannot change"):
        auto.attach_grid(world.centres)


def test_auto_without_grid_stays_exact():
    auto = AutoGaussianProcess(switch_at=4)
    auto.add(QUERY[:10], field(QUERY[:10]))
    assert auto.method == "exact" and auto.n_points == 10


@pytest.mark.parametrize("switch_at", [-1, 2.5, True, "ten"])
def test_auto_rejects_bad_switch_point(switch_at):
    with pytest.raises(ConfigError, match="switch_at"):
        AutoGaussianProcess(switch_at=switch_at)


def test_exact_limit_is_the_largest_count_under_the_budget():
    from swarmcov.estimation import EXACT_STATE_BYTES

    def state(m: int, q: int) -> int:
        return 8 * (m * m // 2 + m * q)

    for q in (1, 100, 400, 2500, 6000, 10_000, 40_000):
        m = exact_limit(q)
        assert m >= q  # never before the cell count (where "auto" switched before)
        assert state(m + 1, q) > EXACT_STATE_BYTES
        assert m == q or state(m, q) <= EXACT_STATE_BYTES


def _planned(config) -> int:
    from swarmcov.config.resources import measurement_count

    return measurement_count(config)


def test_resolve_method_keeps_the_presets_and_bounds_long_missions():
    from swarmcov import apply_overrides, load_scenario
    from swarmcov.estimation import resolve_method

    for name in ("scenario1", "scenario2", "scenario3", "swarm256"):
        config = load_scenario(name)
        assert resolve_method(config) == config.estimation.method, name
    base = load_scenario("scenario1")  # 8 robots, 2,500 cells
    limit = exact_limit(2500)
    at = apply_overrides(base, [f"iterations={limit // 8}"])
    over = apply_overrides(base, [f"iterations={limit // 8 + 1}"])
    assert _planned(at) <= limit < _planned(over)
    assert resolve_method(at) == "exact" and resolve_method(over) == "auto"
    along = apply_overrides(base, ["iterations=100", "mission.measure_every_steps=1"])
    assert _planned(along) > limit and resolve_method(along) == "auto"
    for method in ("cells", "auto"):
        chosen = apply_overrides(over, [f"estimation.method={method}"])
        assert resolve_method(chosen) == method


def test_auto_mission_is_the_exact_mission_below_its_switch():
    """A mission of "auto" that stays under its switch writes what "exact" writes."""
    from swarmcov import apply_overrides, load_scenario, run

    files = {}
    for method in ("exact", "auto"):
        config = apply_overrides(
            load_scenario("scenario1"), ["iterations=4", f"estimation.method={method}"]
        )
        files[method] = run(config, seed=5).files(snapshot=False)
    for name in ("measurements.csv", "posterior.npz", "trajectory.npz", "history.npz"):
        assert files["exact"][name] == files["auto"][name], name


# ------------------------------------------------------------------------- BLAS threads
def _stream_into(est, seed: int = 41):
    """Batches of 1, 16 and 40 measurements, then the grid posterior and predictions."""
    rng = np.random.default_rng(seed)
    for i in range(24):
        n = (1, 16, 40)[i % 3]
        x = rng.random((n, 2))
        est.add(x, field(x) + rng.normal(0.0, np.sqrt(NOISE), n))
    return est.grid_mean_variance() + est.predict(QUERY)


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_results_do_not_depend_on_the_process_blas_threads(name):
    """The estimators pin BLAS to one thread: 1 or 2 threads process-wide give the same bits."""
    grid = World(spacing=0.05).centres if name == "auto" else UNIT_GRID
    options = {"switch_at": len(grid)} if name == "auto" else {}
    results = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            est = make_estimator(
                name, kernel="gaussian", scale=SCALE, noise_variance=NOISE, **options
            )
            est.attach_grid(grid)
            results.append(_stream_into(est))
    if name == "auto":
        assert est.method == "cells"  # both estimators behind it were used
    for one, two in zip(*results, strict=True):
        np.testing.assert_array_equal(one, two)


def test_blas_runs_on_one_thread_inside_the_estimators(monkeypatch):
    """Every BLAS or LAPACK call the estimators make sees one thread under a 2-thread process."""
    from swarmcov.estimation import cells as cells_module
    from swarmcov.estimation import factor as factor_module

    blas = ThreadpoolController().select(user_api="blas")
    seen: list[set[int]] = []

    def spy(fn):
        def call(*args, **kwargs):
            seen.append({lib["num_threads"] for lib in blas.info()})
            return fn(*args, **kwargs)

        return call

    hooks = {
        factor_module: ("cholesky", "solve_triangular", "dtrsm"),
        cells_module: ("cholesky", "solve_triangular", "dsymm", "dsyrk"),
    }
    for module, names in hooks.items():
        for fname in names:
            monkeypatch.setattr(module, fname, spy(getattr(module, fname)))
    with threadpool_limits(limits=2, user_api="blas"):
        assert {lib["num_threads"] for lib in blas.info()} == {2}
        # the control: the same calls with the pin bypassed see the process's two threads
        gp = GaussianProcess()
        GaussianProcess.attach_grid.__wrapped__(gp, UNIT_GRID)
        for x, y in batches(np.random.default_rng(3), 2):
            GaussianProcess.add.__wrapped__(gp, x, y)
        GaussianProcess.predict.__wrapped__(gp, QUERY)
        assert seen and all(s == {2} for s in seen)
        seen.clear()
        ests = {name: make_estimator(name, kernel="gaussian", scale=SCALE, noise_variance=NOISE,
                                     **({"switch_at": 400} if name == "auto" else {}))
                for name in sorted(ESTIMATORS)}  # fmt: skip
        for est in ests.values():
            est.attach_grid(World(spacing=0.05).centres)
            _stream_into(est)
            with pytest.raises(ValueError, match="must be finite"):
                est.add(np.array([[0.5, np.nan]]), np.zeros(1))
            # the setting is restored after each call, also after one that raised
            assert {lib["num_threads"] for lib in blas.info()} == {2}
        assert ests["auto"].method == "cells"
        assert len(seen) > 100 and all(s == {1} for s in seen)
