"""The grid estimator (information form from per-cell counts and sums): the exact GP on the
raw measurements, scikit-learn, a dense heteroscedastic solve, its bases against their
definitions, the O(k) add and the lazy solve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF
from threadpoolctl import threadpool_limits

import swarmcov
from swarmcov import registry
from swarmcov.errors import ConfigError
from swarmcov.estimation import (
    CellGaussianProcess,
    Estimator,
    GaussianProcess,
    GridGaussianProcess,
    kernel_matrix,
)
from swarmcov.estimation.weights import DENSE_MAX_CELLS, DenseBasis, StaircaseBasis
from swarmcov.world import World

SCALE = 0.04
NOISE = 0.01
WORLD = World(spacing=0.05)  # 20 x 20 cells: the staircase keeps fewer than the 400
GRID = WORLD.centres


@pytest.fixture(autouse=True, scope="module")
def _one_blas_thread():
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def field(x: np.ndarray) -> np.ndarray:
    return 20.0 * np.exp(-np.sum((x - 0.3) ** 2, axis=1) / 0.04) + 7.0 * np.sin(4.0 * x[:, 1])


def on_grid_batches(rng: np.random.Generator, count: int, size: int = 40):
    """Batches of measurements at grid centres, with cells repeated within and across."""
    for _ in range(count):
        idx = rng.integers(0, len(GRID), size)
        idx = np.concatenate([idx, idx[: size // 4]])
        x = GRID[idx]
        yield x, field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))


def grid_estimator(kernel: str = "gaussian", **kw) -> GridGaussianProcess:
    est = GridGaussianProcess(kernel, SCALE, NOISE, **kw)
    est.attach_grid(GRID)
    return est


# ------------------------------------------------------------ equal to the exact GP
@pytest.mark.parametrize("kernel", ["gaussian", "exponential"])
def test_equals_the_exact_gp_on_the_raw_measurements(kernel):
    est = grid_estimator(kernel)
    assert isinstance(est, Estimator)
    assert isinstance(est._basis, StaircaseBasis if kernel == "gaussian" else DenseBasis)
    exact = GaussianProcess(kernel, SCALE, NOISE)
    exact.attach_grid(GRID)
    query = np.random.default_rng(5).random((50, 2))
    for x, y in on_grid_batches(np.random.default_rng(1), 6):
        est.add(x, y)
        exact.add(x, y)
        for got, ref in zip(est.grid_mean_variance(), exact.grid_mean_variance(), strict=True):
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
        for got, ref in zip(est.predict(query), exact.predict(query), strict=True):
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    assert est.n_points == exact.n_points == 6 * 50
    assert est.n_cells == len(np.unique(est.snap(np.concatenate(
        [x for x, _ in on_grid_batches(np.random.default_rng(1), 6)]))))  # fmt: skip


def test_equals_scikit_learn():
    """scikit-learn's GP with the RBF kernel exp(-d^2 / (2 l^2)), l^2 = scale / 2."""
    rng = np.random.default_rng(3)
    x = GRID[rng.integers(0, len(GRID), 120)]
    y = field(x) + rng.normal(0.0, np.sqrt(NOISE), len(x))
    est = grid_estimator()
    est.add(x, y)
    sk = GaussianProcessRegressor(
        RBF(np.sqrt(SCALE / 2.0), length_scale_bounds="fixed"), alpha=NOISE, optimizer=None
    ).fit(x, y)
    mean, std = sk.predict(GRID, return_std=True)
    gm, gv = est.grid_mean_variance()
    np.testing.assert_allclose(gm, mean, rtol=0, atol=1e-9)
    np.testing.assert_allclose(gv, std**2, rtol=0, atol=1e-9)


def test_many_precise_repeats_equal_one_solve_of_the_pseudo_measurements():
    """Low noise and hundreds of measurements per cell: the posterior is the dense GP given
    one measurement S_c / n_c per cell with noise s^2 / n_c (the sufficient statistics)."""
    world = World(domain=(0.0, 320.0, 0.0, 320.0), spacing=8.0)  # 40 x 40 cells of 8 m
    grid, s2, scale = world.centres, 1e-4, 5000.0
    est = GridGaussianProcess("gaussian", scale, s2, tol=1e-16)
    est.attach_grid(grid)
    rng = np.random.default_rng(11)
    truth = np.sin(grid[:, 0] / 60.0) + np.cos(grid[:, 1] / 45.0)
    for _ in range(3):
        window = (np.abs(grid[:, 0] - rng.uniform(0, 320)) <= 80) & (
            np.abs(grid[:, 1] - rng.uniform(0, 320)) <= 200
        )
        idx = np.repeat(np.flatnonzero(window), rng.integers(20, 200))
        est.add(grid[idx], truth[idx] + rng.normal(0.0, np.sqrt(s2), idx.size))
    c = np.flatnonzero(est.counts_)
    n = est.counts_[c]
    assert n.max() >= 100
    kcc = kernel_matrix("gaussian", scale, grid[c], grid[c]) + np.diag(s2 / n)
    kgc = kernel_matrix("gaussian", scale, grid, grid[c])
    f = cho_factor(kcc, lower=True)
    mean = kgc @ cho_solve(f, est.sums_[c] / n)
    var = 1.0 - np.einsum("ij,ji->i", kgc, cho_solve(f, kgc.T))
    gm, gv = est.grid_mean_variance()
    np.testing.assert_allclose(gm, mean, rtol=0, atol=1e-7)  # values of order 1
    np.testing.assert_allclose(gv, var, rtol=0, atol=1e-9)


def test_snaps_like_the_cells_estimator():
    """Measurements off the centres go to their nearest centre: the cells estimator's
    posterior on those snapped measurements, and the same counts."""
    rng = np.random.default_rng(7)
    x = GRID[rng.integers(0, len(GRID), 200)] + rng.uniform(-0.02, 0.02, (200, 2))
    x = np.clip(x, 0.0, 1.0)
    y = field(x)
    est, cells = grid_estimator(), CellGaussianProcess("gaussian", SCALE, NOISE)
    cells.attach_grid(GRID)
    est.add(x, y)
    cells.add(x, y)
    np.testing.assert_array_equal(est.snap(x), cells.snap(x))
    np.testing.assert_array_equal(est.counts_, cells.counts_)
    for got, ref in zip(est.grid_mean_variance(), cells.grid_mean_variance(), strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8)


# ------------------------------------------------------------------- the bases
@pytest.mark.parametrize("make", ["staircase", "dense"])
def test_basis_operations_match_their_definitions(make):
    """gram, project, expand, quadratic, quadratic_factor, gram_diagonal, coefficients and
    restrict against Phi built explicitly."""
    if make == "staircase":
        basis = StaircaseBasis.build(GRID, SCALE)
        assert basis is not None and basis.rank < len(GRID)
    else:
        basis = DenseBasis("gaussian", SCALE, GRID)
    r = basis.rank
    if make == "staircase":  # Phi[g, (a, b)] = fa[i, a] fb[j, b] at the grid point g = (i, j)
        phi = basis.fa[basis.ia][:, basis.a_of] * basis.fb[basis.ib][:, basis.b_of]
    else:
        phi = basis.phi
    np.testing.assert_allclose(phi @ phi.T, kernel_matrix("gaussian", SCALE, GRID, GRID),
                               rtol=0, atol=1e-11)  # fmt: skip
    # the Nystrom coefficients at grid points are Phi's rows (to the rounding of k(x, grid)
    # over the smallest eigenvalues kept)
    np.testing.assert_allclose(basis.coefficients(GRID) @ phi.T, phi @ phi.T, atol=1e-9)
    rng = np.random.default_rng(2)
    cells = rng.choice(len(GRID), 60, replace=False)
    weights = rng.uniform(0.5, 3.0, 60)
    out = np.asfortranarray(np.eye(r))
    basis.gram(cells, weights, out)
    ref = np.eye(r) + phi[cells].T @ (weights[:, None] * phi[cells])
    np.testing.assert_allclose(np.tril(out), np.tril(ref), rtol=0, atol=1e-10)
    v, w = rng.normal(size=len(GRID)), rng.normal(size=r)
    np.testing.assert_allclose(basis.project(v), phi.T @ v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(basis.expand(w), phi @ w, rtol=0, atol=1e-10)
    a = rng.normal(size=(r, r))
    m = a @ a.T / r
    lower_only = np.asfortranarray(np.tril(m) + np.triu(rng.normal(size=(r, r)), 1))
    np.testing.assert_allclose(basis.quadratic(lower_only), np.einsum("ij,jk,ik->i", phi, m, phi),
                               rtol=0, atol=1e-10)  # fmt: skip
    # quadratic_factor: M = W^T W for a lower triangular W, whose upper triangle is not read
    low = np.tril(rng.normal(size=(r, r))) / np.sqrt(r)
    garbage = np.asfortranarray(low + np.triu(rng.normal(size=(r, r)), 1))
    np.testing.assert_allclose(basis.quadratic_factor(garbage),
                               np.sum((low @ phi.T) ** 2, axis=0), rtol=0, atol=1e-10)  # fmt: skip
    np.testing.assert_allclose(basis.gram_diagonal(v * v), np.einsum("gk,g,gk->k", phi, v * v, phi),
                               rtol=0, atol=1e-10)  # fmt: skip
    np.testing.assert_allclose(basis.left_out, 1.0 - np.sum(phi * phi, axis=1), atol=1e-12)
    sub, index = basis.restrict(1e-6)
    assert sub.rank < r and np.all(np.diff(index) > 0)
    if make == "staircase":
        sub_phi = sub.fa[sub.ia][:, sub.a_of] * sub.fb[sub.ib][:, sub.b_of]
    else:
        sub_phi = sub.phi
    np.testing.assert_array_equal(sub_phi, phi[:, index])  # its dimensions are among these


def test_staircase_keeps_the_products_of_eigenvalues_above_tol():
    basis = StaircaseBasis.build(GRID, SCALE, tol=1e-8)
    products = np.outer(basis.lam_a, basis.lam_b)
    assert np.array_equal(basis.keep, products >= 1e-8)
    assert basis.rank == int(basis.keep.sum()) == len(basis.a_of)
    # a staircase: the heights never grow with a
    assert np.all(np.diff(basis.heights) <= 0)
    looser = StaircaseBasis.build(GRID, SCALE, tol=1e-6)
    assert looser.rank < basis.rank and looser.prior_error > basis.prior_error


# ------------------------------------------------------------- O(k) add, lazy solve
def test_add_only_accumulates_counts_and_sums():
    est = grid_estimator()
    p0 = np.array(est._precision)
    rng = np.random.default_rng(4)
    seen_idx, seen_val = [], []
    for x, y in on_grid_batches(rng, 3):
        est.add(x, y)
        seen_idx.append(est.snap(x))
        seen_val.append(y)
        # the state stays (q,) per-cell statistics: nothing grows with the measurements
        assert est.counts_.shape == est.sums_.shape == (len(GRID),)
    idx, val = np.concatenate(seen_idx), np.concatenate(seen_val)
    np.testing.assert_array_equal(est.counts_, np.bincount(idx, minlength=len(GRID)))
    np.testing.assert_allclose(est.sums_, np.bincount(idx, val, minlength=len(GRID)), rtol=1e-12)
    np.testing.assert_array_equal(est._fresh, est.counts_)  # not folded into P yet
    np.testing.assert_array_equal(est._precision, p0)  # add never touches P
    assert est.n_points == len(idx) and est.pending and est.solves == 0
    est.grid_mean_variance()
    assert not est._fresh.any() and est.solves == 1


def test_solves_only_when_data_arrived_since_the_last():
    est = grid_estimator()
    m0, v0 = est.grid_mean_variance()
    assert est.solves == 0 and np.all(m0 == 0.0) and np.all(v0 == 1.0)  # the prior, unsolved
    batches = list(on_grid_batches(np.random.default_rng(6), 3))
    est.add(*batches[0])
    est.add(*batches[1])
    assert est.solves == 0
    first = est.grid_mean_variance()
    est.grid_mean_variance()
    est.predict(GRID[:5])
    assert est.solves == 1
    est.add(np.zeros((0, 2)), np.zeros(0))  # no data: nothing to solve
    est.grid_mean_variance()
    assert est.solves == 1
    est.add(*batches[2])
    est.predict(GRID[:5])
    assert est.solves == 2
    second = est.grid_mean_variance()
    assert est.solves == 2
    assert np.all(second[1] <= first[1] + 1e-12)  # data never raise the variance
    np.testing.assert_allclose(est.predict(GRID)[0], second[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(est.predict(GRID)[1], second[1], rtol=0, atol=1e-9)


def test_order_of_the_batches_does_not_matter():
    batches = list(on_grid_batches(np.random.default_rng(8), 4))
    a, b = grid_estimator(), grid_estimator()
    for x, y in batches:
        a.add(x, y)
        a.grid_mean_variance()  # solved after every batch
    b.add(
        np.concatenate([x for x, _ in batches[::-1]]), np.concatenate([y for _, y in batches[::-1]])
    )
    for got, ref in zip(a.grid_mean_variance(), b.grid_mean_variance(), strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)
    assert a.solves == 4 and b.solves == 1


# ------------------------------------------------------------------ errors and config
def test_needs_a_grid_and_keeps_it():
    est = GridGaussianProcess("gaussian", SCALE, NOISE)
    with pytest.raises(RuntimeError, match="attach_grid"):
        est.add(GRID[:2], np.ones(2))
    with pytest.raises(RuntimeError, match="attach_grid"):
        est.grid_mean_variance()
    est.attach_grid(GRID)
    est.add(GRID[:2], np.ones(2))
    with pytest.raises(RuntimeError, match="cannot change"):
        est.attach_grid(GRID)
    with pytest.raises(ValueError, match="values: must have shape"):
        est.add(GRID[:2], np.ones(3))
    assert est.n_points == 2


def test_dense_basis_serves_any_grid_up_to_its_limit():
    rng = np.random.default_rng(9)
    scattered = rng.random((150, 2))  # no tensor grid
    est = GridGaussianProcess("gaussian", SCALE, NOISE)
    est.attach_grid(scattered)
    assert isinstance(est._basis, DenseBasis)
    exact = GaussianProcess("gaussian", SCALE, NOISE)
    exact.attach_grid(scattered)
    idx = rng.integers(0, 150, 80)
    est.add(scattered[idx], field(scattered[idx]))
    exact.add(scattered[idx], field(scattered[idx]))
    for got, ref in zip(est.grid_mean_variance(), exact.grid_mean_variance(), strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8)
    big = World(spacing=1.0 / 70).centres  # 4,900 cells
    assert len(big) > DENSE_MAX_CELLS
    with pytest.raises(ValueError, match="'cells', 'exact' or 'auto'"):
        GridGaussianProcess("exponential", SCALE, NOISE).attach_grid(big)


def test_bad_tol_is_a_config_error():
    for tol in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ConfigError, match="estimation.tol"):
            GridGaussianProcess(tol=tol)
    config = swarmcov.Config().replace_key("estimation.method", "grid")
    built = registry.get("estimator", "grid").factory(config, World())
    assert built.tol == GridGaussianProcess().tol


def test_a_footprint_mission_with_the_grid_estimator():
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"),
        ["iterations=3", "estimation.method=grid", "estimation.tol=1e-11",
         "sensing.kind=footprint", "sensing.size=0.1", "sensing.every_steps=5"],
    )  # fmt: skip
    mission = swarmcov.mission.Mission(config, seed=0)
    assert mission.estimator.tol == 1e-11
    result = mission.run()
    est = mission.estimator
    assert est.n_points == len(result.measurements)
    assert est.solves <= result.iterations + 1  # one solve per read after new data
    mean, var = est.grid_mean_variance()
    np.testing.assert_array_equal(result.posterior_mean.ravel(), mean)
    np.testing.assert_array_equal(result.posterior_variance.ravel(), var)
    with pytest.raises(ConfigError, match="estimation.tol"):
        swarmcov.apply_overrides(config, ["estimation.tol=0"])


# ------------------------------------------------------------ split bases (variance_tol)
CC_WORLD = World(domain=(0.0, 320.0, 0.0, 320.0), spacing=8.0)  # CoverageControl's regime


def cc_batches(rng: np.random.Generator, count: int):
    """Windows of 8 m cells measured 20 to 200 times each, noise 1e-4, values of order 1."""
    grid = CC_WORLD.centres
    truth = np.sin(grid[:, 0] / 60.0) + np.cos(grid[:, 1] / 45.0)
    for _ in range(count):
        window = (np.abs(grid[:, 0] - rng.uniform(0, 320)) <= 80) & (
            np.abs(grid[:, 1] - rng.uniform(0, 320)) <= 120
        )
        idx = np.repeat(np.flatnonzero(window), rng.integers(20, 200))
        yield grid[idx], truth[idx] + rng.normal(0.0, 1e-2, idx.size)


def cc_estimator(kernel: str = "gaussian", **kw) -> GridGaussianProcess:
    est = GridGaussianProcess(kernel, 5000.0, 1e-4, **kw)
    est.attach_grid(CC_WORLD.centres)
    return est


def test_split_bases_mean_of_the_large_basis_variance_of_the_small():
    """The mean is tol's basis's (the conjugate gradients stop at a residual of MEAN_ATOL
    times the largest cell mean, below the rounding floor); the variance is variance_tol's
    basis's own, to rounding."""
    from swarmcov.estimation.information import MEAN_ATOL

    split = cc_estimator(tol=1e-14, variance_tol=1e-8)
    full, small = cc_estimator(tol=1e-14), cc_estimator(tol=1e-8)
    assert small.rank == split.variance_rank < split.rank == full.rank
    assert split.variance_prior_error == small.prior_error > split.prior_error
    for x, y in cc_batches(np.random.default_rng(2), 3):
        for est in (split, full, small):
            est.add(x, y)
        m, v = split.grid_mean_variance()
        mf, _ = full.grid_mean_variance()
        _, vs = small.grid_mean_variance()
        c = split.counts_ > 0
        bound = MEAN_ATOL * max(1.0, np.abs(split.sums_[c] / split.counts_[c]).max())
        assert split.cg_residual <= bound
        # both at the rounding floor of P (norm ~1e9): 2.5e-8 from the dense GP here
        assert np.abs(m - mf).max() <= 1e-7
        np.testing.assert_allclose(v, vs, rtol=0, atol=1e-13)
        assert 0 < split.cg_iterations < 100
    assert split.solves == 3


def test_split_bases_against_the_untruncated_posterior():
    """The accuracy stated in docs/method.md: against the dense GP on the pseudo-measurements,
    the mean to 1e-7 (as the single basis at 1e-16) and the variance, at variance_tol = 1e-8,
    to 5e-5 absolute and 2e-3 relative (the small basis's error, amplified by the data's
    precision: 2.6e-5 and 9.5e-4 here; at 1e-10, 3e-7 and 2e-5, for 1.3e-7 and 6.4e-6)."""
    grid = CC_WORLD.centres
    ests = {vt: cc_estimator(tol=1e-14, variance_tol=vt) for vt in (1e-8, 1e-10)}
    for x, y in cc_batches(np.random.default_rng(11), 3):
        for est in ests.values():
            est.add(x, y)
    est = ests[1e-8]
    c = np.flatnonzero(est.counts_)
    n = est.counts_[c]
    kcc = kernel_matrix("gaussian", 5000.0, grid[c], grid[c]) + np.diag(1e-4 / n)
    kgc = kernel_matrix("gaussian", 5000.0, grid, grid[c])
    f = cho_factor(kcc, lower=True)
    mean = kgc @ cho_solve(f, est.sums_[c] / n)
    var = 1.0 - np.einsum("ij,ji->i", kgc, cho_solve(f, kgc.T))
    for vt, (atol, rel) in {1e-8: (5e-5, 2e-3), 1e-10: (3e-7, 2e-5)}.items():
        gm, gv = ests[vt].grid_mean_variance()
        np.testing.assert_allclose(gm, mean, rtol=0, atol=1e-7)
        assert np.abs(gv - var).max() <= atol
        assert (np.abs(gv - var) / np.maximum(var, 1e-12)).max() <= rel


def test_split_bases_predict_off_the_grid():
    split, full = cc_estimator(variance_tol=1e-8), cc_estimator()
    for x, y in cc_batches(np.random.default_rng(4), 2):
        split.add(x, y)
        full.add(x, y)
    gm, gv = split.grid_mean_variance()
    pm, pv = split.predict(CC_WORLD.centres)
    np.testing.assert_allclose(pm, gm, rtol=0, atol=1e-9)
    np.testing.assert_allclose(pv, gv, rtol=0, atol=1e-9)
    query = np.random.default_rng(6).uniform(0.0, 320.0, (40, 2))
    # the weights agree to their rounding floor (3e-8 on the grid), the Nystrom extension
    # amplifies it off the grid
    np.testing.assert_allclose(split.predict(query)[0], full.predict(query)[0], atol=1e-6)
    assert np.all((split.predict(query)[1] >= 0.0) & (split.predict(query)[1] <= 1.0))


def test_variance_tol_at_tol_is_the_single_basis_bit_for_bit():
    runs = [cc_estimator(), cc_estimator(variance_tol=1e-14), cc_estimator(variance_tol=0.0)]
    for x, y in cc_batches(np.random.default_rng(8), 2):
        for est in runs:
            est.add(x, y)
    for est in runs[1:]:
        assert est._vbasis is None and est.variance_rank == est.rank
        for a, b in zip(runs[0].grid_mean_variance(), est.grid_mean_variance(), strict=True):
            np.testing.assert_array_equal(a, b)
    assert runs[0].cg_iterations == 0


def test_split_dense_basis():
    """The exponential kernel's dense basis splits the same way."""
    split = grid_estimator("exponential", variance_tol=1.0)  # all eigenvalues are >= 0.48
    full, small = grid_estimator("exponential"), grid_estimator("exponential", tol=1.0)
    assert small.rank == split.variance_rank < split.rank
    for x, y in on_grid_batches(np.random.default_rng(1), 3):
        for est in (split, full, small):
            est.add(x, y)
        np.testing.assert_allclose(split.grid_mean_variance()[0], full.grid_mean_variance()[0],
                                   rtol=0, atol=1e-9)  # fmt: skip
        np.testing.assert_allclose(split.grid_mean_variance()[1], small.grid_mean_variance()[1],
                                   rtol=0, atol=1e-12)  # fmt: skip


def test_bad_variance_tol_is_a_config_error(monkeypatch):
    for vt in (1e-20, float("nan"), True, False, "1e-8", -1.0):
        with pytest.raises(ConfigError, match="estimation.variance_tol"):
            GridGaussianProcess(tol=1e-14, variance_tol=vt)
    from swarmcov.estimation import information

    monkeypatch.setattr(information, "MEAN_MAX_ITERATIONS", 0)
    est = cc_estimator(variance_tol=1e-8)
    est.add(*next(cc_batches(np.random.default_rng(0), 1)))
    with pytest.raises(np.linalg.LinAlgError, match="variance_tol"):
        est.grid_mean_variance()


def test_a_mission_with_split_bases():
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"),
        ["iterations=2", "estimation.method=grid", "estimation.variance_tol=1e-8",
         "sensing.kind=footprint", "sensing.size=0.1", "sensing.every_steps=5"],
    )  # fmt: skip
    assert "variance_tol = 1e-08" in config.to_toml()  # written back with the run
    from swarmcov.config import parse_toml

    assert parse_toml(config.to_toml()).estimation.params["variance_tol"] == 1e-8
    mission = swarmcov.mission.Mission(config, seed=0)
    assert mission.estimator.variance_tol == 1e-8
    result = mission.run()
    assert mission.estimator.variance_rank < mission.estimator.rank
    np.testing.assert_array_equal(result.posterior_mean.ravel(),
                                  mission.estimator.grid_mean_variance()[0])  # fmt: skip
    with pytest.raises(ConfigError, match="estimation.variance_tol"):
        swarmcov.mission.Mission(
            swarmcov.apply_overrides(config, ["estimation.variance_tol=1e-20"])
        )


# ------------------------------------------------------------ memory
@pytest.mark.parametrize(
    ("kernel", "n", "spacing", "scale", "variance_tol"),
    [("gaussian", 20, 0.05, SCALE, None), ("gaussian", 40, 8.0, 5000.0, None),
     ("gaussian", 40, 8.0, 5000.0, 1e-8), ("gaussian", 64, 8.0, 5000.0, 1e-6),
     ("exponential", 20, 0.05, SCALE, None)],
)  # fmt: skip
def test_memory_estimate_covers_the_arrays_held(kernel, n, spacing, scale, variance_tol):
    """grid_estimator_bytes is at least the estimator's arrays after a solve and at most 1.5
    times them (the excess: a solve's temporaries)."""
    from swarmcov.estimation.information import grid_estimator_bytes

    world = World(domain=(0.0, n * spacing, 0.0, n * spacing), spacing=spacing)
    est = GridGaussianProcess(kernel, scale, 1e-4, variance_tol=variance_tol)
    est.attach_grid(world.centres)
    est.add(world.centres[::3], np.ones(len(world.centres[::3])))
    est.grid_mean_variance()
    held = est.arrays_nbytes
    assert held >= 16 * est.variance_rank**2  # P and P^{-1}
    estimate = grid_estimator_bytes(n, n, spacing, kernel, scale, variance_tol=variance_tol)
    assert held <= estimate <= 1.5 * held


def test_estimate_memory_counts_the_grid_estimators_basis():
    from swarmcov.config import estimate_memory
    from swarmcov.estimation.information import grid_estimator_bytes

    config = swarmcov.apply_overrides(
        swarmcov.load_scenario("scenario1"), ["estimation.method=grid"]
    )
    w = config.world
    n = round((w.domain[1] - w.domain[0]) / w.spacing)
    got = estimate_memory(config)["estimator"]
    assert got == grid_estimator_bytes(n, n, w.spacing, "gaussian", config.estimation.scale)
    split = swarmcov.apply_overrides(config, ["estimation.variance_tol=1e-6"])
    assert estimate_memory(split)["estimator"] < got


def test_the_grid_example_of_docs_configuration():
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "configuration.md").read_text()
    section = text[text.index("## The grid estimator") :]
    block = section[section.index("```toml\n") + 8 : section.index("```\n", 8)]
    from swarmcov.config import parse_toml

    config = parse_toml(block)
    est = config.estimation
    assert est.method == "grid" and est.params["variance_tol"] >= est.params["tol"]
