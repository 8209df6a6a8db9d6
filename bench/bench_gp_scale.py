"""Benchmark: the cells estimator over a stream of at least 100,000 measurements.

Robots random-walk on the unit square (World's default 50 x 50 grid, 2,500 cells) and each
measures the field at its position every iteration; after each add the posterior mean and
variance on the grid are read, as the mission does. The script prints

- the estimation time per iteration (add + grid posterior; median over a window of iterations)
  at 1k, 10k, 50k and 100k measurements: it must not grow with the number of measurements;
- the peak resident memory of the process (``resource.getrusage``) after the stream;
- the error of the cells posterior against the exact GP on the same measurements snapped to
  the cell centres, at the largest size where the exact GP still fits (``--check``, default
  5,000 measurements); and, for information, against the exact GP on the raw positions
  (the snapping effect: the model difference, not an error of the method);
- the same error at the end of the stream against a dense solve on the per-cell sufficient
  statistics (``n`` observations at one point with noise ``s^2`` are one observation of their
  mean with noise ``s^2 / n``: the exact GP on the snapped points at any ``m``), which shows
  whether rounding accumulates over the Kalman updates.

Both estimators run on one BLAS thread (they pin it inside their methods); ``--threads`` sets
the process's BLAS threads (``threadpoolctl``, default 1), which the reference solves use.
Run ``python bench/bench_gp_scale.py`` (``--robots 16 --total 100000``); a table with the
targets and "met"/"not met" ends the output. Exit status 1 when a target is not met.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
from _results import Results
from scipy.linalg import cho_factor, cho_solve
from threadpoolctl import threadpool_info, threadpool_limits

from swarmcov.estimation import CellGaussianProcess, GaussianProcess, kernel_matrix
from swarmcov.world import World

SCALE = 0.04
NOISE = 0.01
MARKS = (1_000, 10_000, 50_000, 100_000)
WINDOW = 25  # iterations timed up to each mark (fewer when the mark comes sooner)
GROWTH_LIMIT = 1.5  # "does not grow": time per iteration at the last mark <= 1.5x the first
MEMORY_LIMIT = 2 * 1024**3
VARIANCE_TOL = 1e-6


def field(x: np.ndarray) -> np.ndarray:
    """Scenario 2's sensory function of the paper (method notes, section 8)."""

    def bump(cx: float, cy: float) -> np.ndarray:
        return np.exp(-((x[:, 0] - cx) ** 2 + (x[:, 1] - cy) ** 2) / 0.04)

    return 20 * (bump(0.5, 0.8) + bump(0.2, 0.2) + bump(0.85, 0.3)) + 12 * bump(0.5, 0.6)


def random_walk(rng: np.random.Generator, robots: int, step: float):
    """Positions of ``robots`` walkers on the unit square, reflected at its sides."""
    pos = rng.random((robots, 2))
    while True:
        yield pos
        pos = pos + rng.normal(0.0, step, pos.shape)
        pos = np.abs(pos)
        pos = 1.0 - np.abs(1.0 - pos)


def peak_rss() -> int:
    """Peak resident set size of this process in bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def stream(total: int, robots: int, step: float, check: int, seed: int):
    rng = np.random.default_rng(seed)
    world = World()
    est = CellGaussianProcess("gaussian", SCALE, NOISE)
    est.attach_grid(world.centres)
    marks = [m for m in MARKS if m <= total]
    pending = list(marks)
    rows: list[tuple[int, float, float, int]] = []
    window: list[float] = []
    kept_x: list[np.ndarray] = []
    kept_y: list[np.ndarray] = []
    snapshot = None
    slowest = 0.0
    start = time.perf_counter()
    for pos in random_walk(rng, robots, step):
        if est.n_points >= total:
            break
        y = field(pos) + rng.normal(0.0, np.sqrt(NOISE), robots)
        t0 = time.perf_counter()
        est.add(pos, y)
        est.grid_mean_variance()
        dt = time.perf_counter() - t0
        slowest = max(slowest, dt)
        if est.n_points <= check:
            kept_x.append(pos)
            kept_y.append(y)
            if est.n_points + robots > check:
                snapshot = (est.n_points, *est.grid_mean_variance())
        # time the (up to) WINDOW iterations that end at the mark
        span = max(1, min(WINDOW, pending[0] // robots)) if pending else 0
        if pending and est.n_points > pending[0] - span * robots:
            window.append(dt)
            if len(window) == span:
                ms = 1e3 * np.asarray(window)
                rows.append((pending.pop(0), float(np.median(ms)), float(ms.max()), est.n_cells))
                window = []
    wall = time.perf_counter() - start
    return est, rows, wall, slowest, snapshot, np.concatenate(kept_x), np.concatenate(kept_y), world


def sufficient_statistics_posterior(est: CellGaussianProcess, grid: np.ndarray):
    """Exact GP posterior on ``grid`` from the per-cell counts and sums, by one dense solve."""
    cells = np.flatnonzero(est.counts_)
    n = est.counts_[cells]
    xc = grid[cells]
    k = kernel_matrix("gaussian", SCALE, xc, xc) + np.diag(NOISE / n)
    c = cho_factor(k, lower=True)
    kg = kernel_matrix("gaussian", SCALE, xc, grid)
    mean = kg.T @ cho_solve(c, est.sums_[cells] / n)
    var = 1.0 - np.sum(kg * cho_solve(c, kg), axis=0)
    return mean, var


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--total", type=int, default=100_000, help="measurements to stream")
    parser.add_argument("--robots", type=int, default=16, help="measurements per iteration")
    parser.add_argument("--step", type=float, default=0.01, help="random-walk step std")
    parser.add_argument("--check", type=int, default=5_000, help="size of the exact check")
    parser.add_argument(
        "--threads", type=int, default=1, help="process BLAS threads (the reference solves')"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    with threadpool_limits(limits=args.threads, user_api="blas"):
        return run(args)


def run(args: argparse.Namespace) -> int:
    rec = Results("bench_gp_scale")
    threads = ", ".join(f"{i['internal_api']}={i['num_threads']}" for i in threadpool_info())
    print(f"# cells estimator: {args.robots} robots random-walking (step std {args.step}),")
    print(f"# one measurement each per iteration, 2500-cell grid; process BLAS threads: {threads}")
    est, rows, wall, slowest, snapshot, x, y, world = stream(
        args.total, args.robots, args.step, args.check, args.seed
    )
    rss = peak_rss()
    print(f"# {est.n_points} measurements on {est.n_cells} cells in {wall:.1f} s; slowest "
          f"iteration {1e3 * slowest:.1f} ms")  # fmt: skip
    print(f"# per-iteration estimation time (add + grid posterior), <= {WINDOW} iterations "
          "up to each mark")  # fmt: skip
    print(f"{'measurements':>13} {'median_ms':>10} {'max_ms':>10} {'cells':>7}")
    for m, med, mx, cells in rows:
        print(f"{m:>13d} {med:>10.2f} {mx:>10.2f} {cells:>7d}")
    print(f"# peak RSS after the stream: {rss / 2**20:.0f} MiB")

    assert snapshot is not None
    m_check, cm, cv = snapshot
    t0 = time.perf_counter()
    snapped = GaussianProcess("gaussian", SCALE, NOISE)
    snapped.add(world.centres[est.snap(x[:m_check])], y[:m_check])
    em, ev = snapped.predict(world.centres)
    raw = GaussianProcess("gaussian", SCALE, NOISE)
    raw.add(x[:m_check], y[:m_check])
    rm, rv = raw.predict(world.centres)
    print(f"# exact references at m = {m_check} in {time.perf_counter() - t0:.1f} s")
    err_mean, err_var = float(np.abs(cm - em).max()), float(np.abs(cv - ev).max())
    raw_mean, raw_var = float(np.abs(cm - rm).max()), float(np.abs(cv - rv).max())
    raw_rms = float(np.sqrt(np.mean((cm - rm) ** 2)))
    print(f"# cells vs exact GP on snapped points: max |mean| {err_mean:.2e}, |var| {err_var:.2e}")
    print(f"# cells vs exact GP on raw points (snapping effect, field peak ~20): "
          f"max |mean| {raw_mean:.2e} (rms {raw_rms:.2e}), |var| {raw_var:.2e}")  # fmt: skip

    fm, fv = est.grid_mean_variance()
    sm, sv = sufficient_statistics_posterior(est, world.centres)
    end_mean, end_var = float(np.abs(fm - sm).max()), float(np.abs(fv - sv).max())
    print(f"# cells vs dense solve on the cell statistics at m = {est.n_points}: "
          f"max |mean| {end_mean:.2e}, |var| {end_var:.2e}")  # fmt: skip

    first, last = rows[0][1], rows[-1][1]
    checks = [
        ("measurements streamed", ">= 100000", f"{est.n_points}", est.n_points >= 100_000),
        (
            f"time/iter at {rows[-1][0]} vs {rows[0][0]}",
            f"<= {GROWTH_LIMIT}x",
            f"{last:.2f} / {first:.2f} ms = {last / first:.2f}x",
            last <= GROWTH_LIMIT * first,
        ),
        ("peak RSS", "< 2048 MiB", f"{rss / 2**20:.0f} MiB", rss < MEMORY_LIMIT),
        (
            f"variance error vs exact (m={m_check})",
            f"<= {VARIANCE_TOL:g}",
            f"{err_var:.2e}",
            err_var <= VARIANCE_TOL,
        ),
        (
            f"variance error vs exact (m={est.n_points})",
            f"<= {VARIANCE_TOL:g}",
            f"{end_var:.2e}",
            end_var <= VARIANCE_TOL,
        ),
    ]
    print(f"{'check (target 2)':<36} {'target':>12} {'measured':>28}  result")
    for name, target, got, ok in checks:
        print(f"{name:<36} {target:>12} {got:>28}  {'met' if ok else 'not met'}")
    all_met = all(ok for *_, ok in checks)
    print(f"# target 2: {'target met' if all_met else 'not met'}")
    rec.table(
        "per_iteration",
        [{"measurements": m, "median_ms": med, "max_ms": mx, "cells": c} for m, med, mx, c in rows],
    )
    rec.table(
        "checks",
        [{"check": n, "target": t, "measured": g, "met": ok} for n, t, g, ok in checks],
    )
    rec.value("robots", args.robots)
    rec.value("measurements", est.n_points)
    rec.value("cells", est.n_cells)
    rec.value("stream_wall_s", wall)
    rec.value("slowest_iteration_ms", 1e3 * slowest)
    rec.value("peak_rss_mib", rss / 2**20)
    rec.value("check_m", m_check)
    rec.value("error_snapped", {"mean": err_mean, "variance": err_var})
    rec.value("error_raw", {"mean": raw_mean, "mean_rms": raw_rms, "variance": raw_var})
    rec.value("error_statistics", {"m": est.n_points, "mean": end_mean, "variance": end_var})
    rec.target(f"target 2: {'target met' if all_met else 'not met'}", all_met)
    rec.save()
    return 0 if all_met else 1


if __name__ == "__main__":
    raise SystemExit(main())
