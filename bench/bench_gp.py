"""Benchmark: one mission iteration of the estimation stage at growing data size.

For M existing measurements, time adding 16 more and getting the posterior mean and variance on
the 2500 cell centres of the unit-square grid (spacing 0.02):

- ours: ``GaussianProcess`` with the grid attached (incremental factor and grid posterior, the
  grid's ``V = L^{-1} K(X, grid)`` stored in the Gaussian kernel's separable basis);
- scikit-learn: ``GaussianProcessRegressor`` refitted on all data, ``predict(return_std=True)``.

Run ``python bench/bench_gp.py`` (``--sizes 400 1600`` to choose M, ``--repeats`` for the number
of timed repeats; ``--cells N`` also streams N measurements through the cells estimator).
Repeats alternate ours and scikit-learn, so that both see the same machine load; the table
reports the median time of each side and the ratio of the medians, and the target line (50x at
M = 1600, results equal to 1e-8) uses that ratio. BLAS runs on one thread for both sides:
ours pins it inside its methods, scikit-learn runs under the process's setting
(``threadpoolctl``, ``--threads``, default 1): on a shared 2-core machine a second BLAS thread
on these small solves mostly adds contention.

A second table times the same update with two BLAS threads process-wide: ours (the estimator
pins BLAS to one thread inside each call) against the same computation with the pin bypassed
(the undecorated methods, ``GaussianProcess.add.__wrapped__``), with the ratio of the medians,
and the cost of entering the pin on its own (``--pin-sizes`` chooses M, none to skip it). Each
timed update there starts after a 0.2 s pause, so that BLAS worker threads left spinning by the
call before do not slow the next one.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
from _results import Results
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF
from threadpoolctl import threadpool_info, threadpool_limits

from swarmcov.estimation import CellGaussianProcess, GaussianProcess
from swarmcov.estimation.base import one_blas_thread
from swarmcov.world import World

SCALE = 0.04
NOISE = 0.01
NEW = 16
TARGET_M = 1600
TARGET_SPEEDUP = 50.0
TARGET_TOL = 1e-8
SETTLE_S = 0.2


def field(x: np.ndarray) -> np.ndarray:
    """Scenario 2's sensory function of the paper (method notes, section 8)."""

    def bump(cx: float, cy: float) -> np.ndarray:
        return np.exp(-((x[:, 0] - cx) ** 2 + (x[:, 1] - cy) ** 2) / 0.04)

    return 20 * (bump(0.5, 0.8) + bump(0.2, 0.2) + bump(0.85, 0.3)) + 12 * bump(0.5, 0.6)


def work_ratio(m: int, n: int, q: int, rank: int) -> float:
    """Multiply-adds of a refit + predict over those of our update, leading terms only.

    scikit-learn: Cholesky of the ``(m + n)`` system (``(m + n)^3 / 6``) and the triangular
    solve for the ``q`` query points; ours: the solve ``L^{-1} K(X, new)`` and the product
    ``B V`` with ``V`` stored in the grid basis of ``rank`` dimensions. The speed-up cannot much
    exceed this unless the two run at different flop rates.
    """
    big = m + n
    return (big**3 / 6 + big**2 * q / 2) / (n * m * m / 2 + n * m * rank)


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

    def ours() -> tuple[float, np.ndarray, np.ndarray]:
        gp = copy.deepcopy(base)
        t0 = time.perf_counter()
        gp.add(x_new, y_new)
        mean, var = gp.grid_mean_variance()
        return time.perf_counter() - t0, mean, var

    def sklearn() -> tuple[float, np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        ref = GaussianProcessRegressor(
            kernel=RBF(length_scale=np.sqrt(SCALE / 2.0)),
            alpha=NOISE,
            optimizer=None,
            normalize_y=False,
        ).fit(x_all, y_all)
        ref_mean, ref_std = ref.predict(grid, return_std=True)
        return time.perf_counter() - t0, ref_mean, ref_std**2

    ours()  # warm-up: first-touch allocations
    ours_t, ref_t = [], []
    for _ in range(repeats):
        t, mean, var = ours()
        ours_t.append(t)
        t, ref_mean, ref_var = sklearn()
        ref_t.append(t)

    ours_ms = 1e3 * float(np.median(ours_t))
    ref_ms = 1e3 * float(np.median(ref_t))
    return {
        "M": m,
        "ours_ms": ours_ms,
        "sklearn_ms": ref_ms,
        "speedup": ref_ms / ours_ms,
        "best_speedup": min(ref_t) / min(ours_t),
        "work_ratio": work_ratio(m, NEW, len(grid), base.grid_rank or len(grid)),
        "max_abs_diff_mean": float(np.max(np.abs(mean - ref_mean))),
        "max_abs_diff_var": float(np.max(np.abs(var - ref_var))),
    }


def measure_pin(m: int, repeats: int, seed: int, threads: int = 2) -> dict[str, float]:
    """Time one update (add 16, grid posterior) with ``threads`` BLAS threads process-wide.

    Pinned: the public methods (BLAS limited to one thread inside each call); unpinned: the
    same methods with the pin bypassed. Repeats alternate the two.
    """
    rng = np.random.default_rng(seed)
    grid = World().centres
    x_old = rng.random((m, 2))
    y_old = field(x_old) + rng.normal(0.0, np.sqrt(NOISE), m)
    x_new = rng.random((NEW, 2))
    y_new = field(x_new) + rng.normal(0.0, np.sqrt(NOISE), NEW)
    base = GaussianProcess("gaussian", SCALE, NOISE)
    base.add(x_old, y_old)
    base.attach_grid(grid)
    add, posterior = GaussianProcess.add, GaussianProcess.grid_mean_variance
    paths = {
        "pinned": (add, posterior),
        "unpinned": (add.__wrapped__, posterior.__wrapped__),  # type: ignore[attr-defined]
    }

    def update(path: str) -> tuple[float, np.ndarray]:
        do_add, do_posterior = paths[path]
        gp = copy.deepcopy(base)
        time.sleep(SETTLE_S)  # idle BLAS worker threads stop spinning before each timed update
        t0 = time.perf_counter()
        do_add(gp, x_new, y_new)
        mean, _ = do_posterior(gp)
        return time.perf_counter() - t0, mean

    times: dict[str, list[float]] = {"pinned": [], "unpinned": []}
    means = {}
    with threadpool_limits(limits=threads, user_api="blas"):
        update("pinned")
        update("unpinned")  # warm-up of both
        for _ in range(repeats):
            for path in times:
                t, means[path] = update(path)
                times[path].append(t)
    pinned_ms = 1e3 * float(np.median(times["pinned"]))
    unpinned_ms = 1e3 * float(np.median(times["unpinned"]))
    return {
        "M": m,
        "pinned_ms": pinned_ms,
        "unpinned_ms": unpinned_ms,
        "ratio": unpinned_ms / pinned_ms,
        "max_abs_diff_mean": float(np.max(np.abs(means["pinned"] - means["unpinned"]))),
    }


def pin_entry_us(threads: int = 2, calls: int = 20_000) -> float:
    """Microseconds per call of entering and leaving the one-thread pin around nothing."""

    @one_blas_thread
    def nothing() -> None:
        return None

    with threadpool_limits(limits=threads, user_api="blas"):
        nothing()
        t0 = time.perf_counter()
        for _ in range(calls):
            nothing()
        return 1e6 * (time.perf_counter() - t0) / calls


def pin_table(sizes: list[int], repeats: int, seed: int, rec: Results, threads: int = 2) -> None:
    print(f"# add {NEW} to M and read the grid posterior, {threads} BLAS threads process-wide")
    print("# pinned: the estimator's methods (BLAS on one thread inside each call);")
    print("# unpinned: the same computation with the pin bypassed; ratio = unpinned / pinned")
    cols = ["M", "pinned_ms", "unpinned_ms", "ratio", "max_diff_mean"]
    print(" ".join(f"{c:>13}" for c in cols))
    rows = []
    for m in sizes:
        row = measure_pin(m, repeats, seed, threads)
        rows.append(row)
        print(
            f"{row['M']:>13d} {row['pinned_ms']:>13.2f} {row['unpinned_ms']:>13.2f} "
            f"{row['ratio']:>13.2f} {row['max_abs_diff_mean']:>13.2e}",
            flush=True,
        )
    entry = pin_entry_us(threads)
    print(f"# entering the pin: {entry:.1f} us per call", flush=True)
    rec.table("pin", rows)
    rec.value("pin_threads", threads)
    rec.value("pin_entry_us", entry)


def stream_cells(total: int, seed: int, rec: Results) -> None:
    """Print per-iteration cost of the cells estimator over a stream of ``total`` measurements.

    Measurements arrive 16 at a time, uniformly over the unit square; each add is followed by
    the grid posterior. (``bench/bench_gp_scale.py`` is the full benchmark of this estimator.)
    """
    rng = np.random.default_rng(seed)
    grid = World().centres
    est = CellGaussianProcess("gaussian", SCALE, NOISE)
    est.attach_grid(grid)
    report = max(NEW, total // 5 // NEW * NEW)
    print(f"# cells estimator, {NEW} measurements per add, grid posterior after each add")
    cols = ["measurements", "cells", "median_ms", "max_ms", "total_s"]
    print(" ".join(f"{c:>13}" for c in cols))
    times: list[float] = []
    rows = []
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
            rows.append(
                {"measurements": est.n_points, "cells": est.n_cells,
                 "median_ms": float(np.median(ms)), "max_ms": float(ms.max()),
                 "total_s": time.perf_counter() - start}
            )  # fmt: skip
            print(
                f"{est.n_points:>13d} {est.n_cells:>13d} "
                f"{np.median(ms):>13.1f} {ms.max():>13.1f} {time.perf_counter() - start:>13.1f}",
                flush=True,
            )
            times = []
    rec.table("cells_stream", rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[400, 1600, 6400])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="process BLAS threads (scikit-learn's; ours pins one)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--pin-sizes",
        type=int,
        nargs="*",
        default=[400, 1600],
        metavar="M",
        help="M for the table of the BLAS pin under 2 threads (none: skip it)",
    )
    parser.add_argument(
        "--cells",
        type=int,
        default=0,
        metavar="N",
        help="also stream N measurements through the cells estimator",
    )
    args = parser.parse_args(argv)
    rec = Results("bench_gp", packages=("scikit-learn",))
    with threadpool_limits(limits=args.threads, user_api="blas"):
        met = run_table(args.sizes, args.repeats, args.seed, rec)
        if args.cells:
            stream_cells(args.cells, args.seed, rec)
    if args.pin_sizes:
        pin_table(args.pin_sizes, args.repeats, args.seed, rec)
    rec.value("repeats", args.repeats)
    rec.value("process_blas_threads", args.threads)
    rec.save()
    return 0 if met in (True, None) else 1


def run_table(sizes: list[int], repeats: int, seed: int, rec: Results) -> bool | None:
    threads = ", ".join(f"{i['internal_api']}={i['num_threads']}" for i in threadpool_info())
    print(f"# add {NEW} to M, mean+variance on {len(World().centres)} cells")
    print(f"# BLAS threads of the process (scikit-learn's; ours pins 1): {threads}")
    print(f"# {repeats} repeats alternating the two sides; median times, ratio of the medians")
    print("# (best = ratio of the fastest runs); variance diff against sklearn's std**2")
    print("# work = ratio of the multiply-adds (sklearn / ours), the speed-up at equal flop rates")
    cols = ["M", "ours_ms", "sklearn_ms", "speedup", "best", "work", "max_diff_mean",
            "max_diff_var"]  # fmt: skip
    print(" ".join(f"{c:>13}" for c in cols))
    met: bool | None = None
    rows = []
    for m in sizes:
        row = measure(m, repeats, seed)
        rows.append(row)
        print(
            f"{row['M']:>13d} {row['ours_ms']:>13.2f} {row['sklearn_ms']:>13.1f} "
            f"{row['speedup']:>13.1f} {row['best_speedup']:>13.1f} {row['work_ratio']:>13.1f} "
            f"{row['max_abs_diff_mean']:>13.2e} {row['max_abs_diff_var']:>13.2e}",
            flush=True,
        )
        if m == TARGET_M:
            met = (
                row["speedup"] >= TARGET_SPEEDUP
                and row["max_abs_diff_mean"] <= TARGET_TOL
                and row["max_abs_diff_var"] <= TARGET_TOL
            )
            line = (
                f"# target 1 (M={TARGET_M}: >= {TARGET_SPEEDUP:.0f}x, equal to {TARGET_TOL:g}): "
                f"{row['speedup']:.1f}x -> {'target met' if met else 'not met'}"
            )
            print(line, flush=True)
            rec.target(line.lstrip("# "), met)
    rec.table("update", rows)
    return met


if __name__ == "__main__":
    raise SystemExit(main())
