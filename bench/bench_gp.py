"""Benchmark: one mission iteration of the estimation stage at growing data size.

For M existing measurements, time adding 16 more and getting the posterior mean and variance on
the 2500 cell centres of the unit-square grid (spacing 0.02):

- ours: ``GaussianProcess`` with the grid attached (incremental factor and grid posterior);
- scikit-learn: ``GaussianProcessRegressor`` refitted on all data, ``predict(return_std=True)``.

Run ``python bench/bench_gp.py`` (``--sizes 400 1600`` to choose M, ``--repeats`` for the number
of timed repeats; the median is reported; ``--cells N`` also streams N measurements through
the cells estimator). Prints a table to stdout. Both sides use the same
BLAS; set ``OPENBLAS_NUM_THREADS`` to compare thread counts.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF
from threadpoolctl import threadpool_info

from swarmcov.estimation import CellGaussianProcess, GaussianProcess
from swarmcov.world import World

SCALE = 0.04
NOISE = 0.01
NEW = 16


def field(x: np.ndarray) -> np.ndarray:
    """Scenario 2's sensory function of the paper (method notes, section 8)."""

    def bump(cx: float, cy: float) -> np.ndarray:
        return np.exp(-((x[:, 0] - cx) ** 2 + (x[:, 1] - cy) ** 2) / 0.04)

    return 20 * (bump(0.5, 0.8) + bump(0.2, 0.2) + bump(0.85, 0.3)) + 12 * bump(0.5, 0.6)


def measure(m: int, repeats: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    grid = World().centres
    x_old = rng.random((m, 2))
    y_old = field(x_old) + rng.normal(0.0, np.sqrt(NOISE), m)
    x_new = rng.random((NEW, 2))
    y_new = field(x_new) + rng.normal(0.0, np.sqrt(NOISE), NEW)
    x_all, y_all = np.concatenate([x_old, x_new]), np.concatenate([y_old, y_new])

    base = GaussianProcess("gaussian", SCALE, NOISE)
    base.add(x_old, y_old)
    base.attach_grid(grid)

    ours_t = []
    for _ in range(repeats):
        gp = copy.deepcopy(base)
        t0 = time.perf_counter()
        gp.add(x_new, y_new)
        mean, var = gp.grid_mean_variance()
        ours_t.append(time.perf_counter() - t0)

    ref_t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ref = GaussianProcessRegressor(
            kernel=RBF(length_scale=np.sqrt(SCALE / 2.0)),
            alpha=NOISE,
            optimizer=None,
            normalize_y=False,
        ).fit(x_all, y_all)
        ref_mean, ref_std = ref.predict(grid, return_std=True)
        ref_t.append(time.perf_counter() - t0)

    ours_ms = 1e3 * float(np.median(ours_t))
    ref_ms = 1e3 * float(np.median(ref_t))
    return {
        "M": m,
        "ours_ms": ours_ms,
        "sklearn_ms": ref_ms,
        "speedup": ref_ms / ours_ms,
        "max_abs_diff_mean": float(np.max(np.abs(mean - ref_mean))),
        "max_abs_diff_var": float(np.max(np.abs(var - ref_std**2))),
    }


def stream_cells(total: int, seed: int) -> None:
    """Print per-iteration cost of the cells estimator over a stream of ``total`` measurements.

    Measurements arrive 16 at a time, uniformly over the unit square (every cell is soon
    visited, the worst case for its system size); each add is followed by the grid posterior.
    """
    rng = np.random.default_rng(seed)
    grid = World().centres
    est = CellGaussianProcess("gaussian", SCALE, NOISE)
    est.attach_grid(grid)
    report = max(NEW, total // 5 // NEW * NEW)
    print(f"# cells estimator, {NEW} measurements per add, grid posterior after each add")
    cols = ["measurements", "cells", "rows", "median_ms", "max_ms", "total_s"]
    print(" ".join(f"{c:>13}" for c in cols))
    times: list[float] = []
    start = time.perf_counter()
    while est.n_points < total:
        x = rng.random((NEW, 2))
        y = field(x) + rng.normal(0.0, np.sqrt(NOISE), NEW)
        t0 = time.perf_counter()
        est.add(x, y)
        est.grid_mean_variance()
        times.append(time.perf_counter() - t0)
        if est.n_points % report == 0 or est.n_points >= total:
            ms = 1e3 * np.asarray(times)
            print(
                f"{est.n_points:>13d} {est.n_cells:>13d} {est.n_rows:>13d} "
                f"{np.median(ms):>13.1f} {ms.max():>13.1f} {time.perf_counter() - start:>13.1f}",
                flush=True,
            )
            times = []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[400, 1600, 6400])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--cells",
        type=int,
        default=0,
        metavar="N",
        help="also stream N measurements through the cells estimator",
    )
    args = parser.parse_args(argv)
    threads = ", ".join(f"{i['internal_api']}={i['num_threads']}" for i in threadpool_info())
    print(f"# add {NEW} to M, mean+variance on {len(World().centres)} cells; threads {threads}")
    print(f"# median of {args.repeats} repeats; variance diff against sklearn's std**2")
    cols = ["M", "ours_ms", "sklearn_ms", "speedup", "max_abs_diff_mean", "max_abs_diff_var"]
    print(" ".join(f"{c:>17}" for c in cols))
    for m in args.sizes:
        row = measure(m, args.repeats, args.seed)
        print(
            f"{row['M']:>17d} {row['ours_ms']:>17.1f} {row['sklearn_ms']:>17.1f} "
            f"{row['speedup']:>17.1f} {row['max_abs_diff_mean']:>17.2e} "
            f"{row['max_abs_diff_var']:>17.2e}",
            flush=True,
        )
    if args.cells:
        stream_cells(args.cells, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
