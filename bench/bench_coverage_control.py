"""CoverageControl-sized missions with a footprint sensor and the grid estimator.

The default case: 32 robots on a 1024 m world with 8 m cells (128 x 128), 32 Gaussian
features (``swarmcov world random``: standard deviations 40-60 m, masses 6-10, CoverageControl's
world map), a 64 m square footprint measuring every cell in it at every step (64 to 81 cells
a robot a step), 600 s of mission time at dt = 1 s, v_max = 5 m/s, the ``replan`` strategy (decide
every 20 steps) and ``estimation.method = "grid"``. ``--big``: 128 robots on a 2048 m world
(256 x 256 cells), the same otherwise.

The rest of the configuration is the random world's: robot radius 8 m (one cell), clearance and
arrival distance 4 m, noise variance 1e-4 and the Gaussian kernel's scale 5000 m^2 = 2 * (50 m)^2,
twice the squared mean feature width, so that a feature exp(-d^2 / (2 sigma^2)) is one kernel
row. The ``replan`` strategy ends every navigation phase after exactly 20 steps, and the
navigation timeout is those 20 s, so the 600 s are 30 iterations; ``mission.iterations`` is 31
and the time limit ends the mission (the memory check counts the iterations and steps so
configured, every footprint cell a measurement). HRVO avoids the 10 nearest robots within
120 m (15 robot radii, swarm256's ratios): with every other robot a neighbour, as by default,
a navigation step of 128 robots took 155 ms here against 4 ms.

Each case runs in a fresh subprocess so that its peak memory (max RSS) is its own, with BLAS
on one thread as missions run. Prints wall time, CPU time (on a loaded machine the wall time
is the CPU time plus waiting), mission time, iterations, peak RSS,
collisions, the per-stage seconds (the metrics' ``t_*_s`` columns) and the estimator's rank,
solves and seconds per solve, against the targets: <= 60 s, <= 2 GiB and 0 collisions
(``--big``: <= 5 minutes, <= 4 GiB). ``--check`` (default for the 128 x 128 case) also solves
the final counts and sums once more with every eigenvalue that the cells estimator keeps (tol
1e-30) and prints the largest difference of mean and variance (absolute, and relative to the
reference's variance).

``--big`` runs with ``estimation.variance_tol = 1e-8`` (``--variance-tol``): the variance from
the basis of prior eigenvalues >= 1e-8 (rank 6,950 instead of 11,270, a solve 4.5 to 5 times
cheaper), the mean from the default tol's basis by conjugate gradients; ``--check 1e-30``
measures what that costs in accuracy (docs/method.md). The 128 x 128 case runs at the
estimator's defaults (one basis).

    python bench/bench_coverage_control.py [--big] [--tol 1e-12] [--variance-tol 1e-8]
        [--replan 20] [--check 1e-30] [--profile]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results

CHILD = r"""
import cProfile, io, json, pstats, resource, sys, time
import numpy as np
from threadpoolctl import threadpool_limits
import swarmcov
from swarmcov.config import apply_overrides
from swarmcov.mission import Mission
scenario, overrides, check, profile = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3], sys.argv[4]
config = apply_overrides(swarmcov.load_scenario(scenario), overrides)
prof = cProfile.Profile() if profile == "1" else None
with threadpool_limits(1):
    t0, c0 = time.perf_counter(), time.process_time()
    if prof: prof.enable()
    mission = Mission(config, seed=0)
    result = mission.run()
    if prof: prof.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    est = mission.estimator
    out = {
        "robots": len(result.positions[0]), "cells": int(mission.world.centres.shape[0]),
        "iterations": int(result.iterations), "mission_s": float(result.time[-1]),
        "wall_s": wall, "cpu_s": cpu, "collisions": int(result.collisions), "peak_rss_gib": rss,
        "stages": {k: float(result.metrics[k].sum()) for k in result.metrics if k.startswith("t_")},
        "measurements": int(est.n_points), "rank": int(getattr(est, "rank", 0)),
        "solves": int(getattr(est, "solves", 0)),
        "prior_error": float(getattr(est, "prior_error", 0.0)),
        "variance_rank": int(getattr(est, "variance_rank", 0)),
        "variance_prior_error": float(getattr(est, "variance_prior_error", 0.0)),
        "cg_iterations": int(getattr(est, "cg_iterations", 0)),
        "estimator_mib": getattr(est, "arrays_nbytes", 0) / 2**20,
    }
    if check != "0":
        from swarmcov.estimation import GridGaussianProcess
        ref = GridGaussianProcess(est.kernel, est.scale, est.noise_variance, tol=float(check))
        grid = mission.world.centres
        ref.attach_grid(grid)
        cells = np.flatnonzero(est.counts_)
        n = est.counts_[cells]
        ref.add(np.repeat(grid[cells], n, axis=0), np.repeat(est.sums_[cells] / n, n))
        m, v = est.grid_mean_variance()
        mr, vr = ref.grid_mean_variance()
        rel = np.abs(v - vr) / np.maximum(vr, 1e-300)
        out.update(ref_rank=ref.rank, mean_diff=float(np.abs(m - mr).max()),
                   var_diff=float(np.abs(v - vr).max()), var_rel=float(rel.max()),
                   mean_range=float(np.ptp(mr)))
if prof:
    s = io.StringIO(); pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(15)
    print(s.getvalue(), file=sys.stderr)
print(json.dumps(out))
"""


BIG_VARIANCE_TOL = 1e-8
"""``--big``'s ``estimation.variance_tol``: the variance from the rank-6,950 basis, the mean
from the default tol's (11,270) by conjugate gradients."""


def build_world(out: Path, size: int, robots: int) -> Path:
    """``swarmcov world random`` into ``out``: CoverageControl's random world on 8 m cells."""
    cmd = [sys.executable, "-m", "swarmcov.cli", "world", "random", "--out", str(out),
           "--size", str(size), "--resolution", "1", "--spacing", "8",
           "--robots", str(robots), "--features", "32", "--seed", "0"]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out / "scenario.toml"


def overrides(tol: float | None, replan: int, variance_tol: float | None = None) -> list[str]:
    keys = [
        "estimation.method=grid",
        "sensing.kind=footprint",
        "sensing.shape=square",
        "sensing.size=64.0",
        "sensing.every_steps=1",
        "navigation.dt=1.0",
        "navigation.v_max=5.0",
        "mission.time_limit_s=600.0",
        f"mission.iterations={-(-600 // replan) + 1}",
        f"navigation.timeout={float(replan)}",
        "navigation.neighbor_distance=120.0",
        "navigation.max_neighbors=10",
        "mission.strategy=replan",
        f"mission.replan_every_steps={replan}",
    ]
    if tol is not None:
        keys.append(f"estimation.tol={tol!r}")
    if variance_tol is not None:
        keys.append(f"estimation.variance_tol={variance_tol!r}")
    return keys


def case(scenario: Path, keys: list[str], check: str, profile: bool, timeout: float) -> dict:
    t0 = time.perf_counter()
    args = [
        sys.executable,
        "-c",
        CHILD,
        str(scenario),
        json.dumps(keys),
        check,
        "1" if profile else "0",
    ]
    try:
        out = subprocess.run(args, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise SystemExit(f"did not finish within {timeout:.0f} s") from None
    if profile:
        print(out.stderr, file=sys.stderr)
    if out.returncode != 0:
        raise SystemExit(
            f"failed after {time.perf_counter() - t0:.0f} s: {out.stderr.strip()[-600:]}"
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--big", action="store_true", help="128 robots on a 2048 m world (256 x 256)")
    p.add_argument(
        "--tol", type=float, default=None, help="estimation.tol (default: the estimator's)"
    )
    p.add_argument(
        "--variance-tol",
        type=float,
        default=None,
        help="estimation.variance_tol (default: the estimator's, tol; --big: 1e-8)",
    )
    p.add_argument("--replan", type=int, default=20, help="mission.replan_every_steps (20)")
    p.add_argument(
        "--check",
        type=float,
        default=None,
        help="tol of a reference solve of the final data (default 1e-30; 0: none)",
    )
    p.add_argument("--profile", action="store_true", help="cProfile the mission (stderr)")
    p.add_argument("--timeout", type=float, default=3600.0)
    args = p.parse_args()
    rec = Results("bench_coverage_control-big" if args.big else "bench_coverage_control")
    size, robots = (2048, 128) if args.big else (1024, 32)
    wall_target, rss_target = (300.0, 4.0) if args.big else (60.0, 2.0)
    check = args.check if args.check is not None else (0.0 if args.big else 1e-30)
    variance_tol = args.variance_tol
    if variance_tol is None and args.big:
        variance_tol = BIG_VARIANCE_TOL
    with tempfile.TemporaryDirectory() as tmp:
        scenario = build_world(Path(tmp) / "world", size, robots)
        keys = overrides(args.tol, args.replan, variance_tol)
        r = case(scenario, keys, repr(check) if check else "0",
                 args.profile, args.timeout)  # fmt: skip
    st = r["stages"]
    label = f"{robots} robots, {size} m, {int(r['cells'] ** 0.5)}^2 cells"
    print(
        f"{'case':32s} {'iters':>5s} {'wall_s':>7s} {'cpu_s':>7s} {'mission_s':>9s} "
        f"{'RSS_GiB':>7s} {'coll':>4s} {'estim_s':>7s} {'part_s':>6s} {'plan_s':>6s} "
        f"{'nav_s':>6s} {'rank':>6s} {'solves':>6s} {'s/solve':>7s}"
    )
    per_solve = st["t_estimation_s"] / max(r["solves"], 1)
    print(
        f"{label:32s} {r['iterations']:5d} {r['wall_s']:7.1f} {r['cpu_s']:7.1f} "
        f"{r['mission_s']:9.1f} {r['peak_rss_gib']:7.2f} {r['collisions']:4d} "
        f"{st['t_estimation_s']:7.1f} {st['t_partition_s']:6.1f} {st['t_planning_s']:6.1f} "
        f"{st['t_navigation_s']:6.1f} {r['rank']:6d} {r['solves']:6d} {per_solve:7.2f}"
    )
    print(
        f"measurements {r['measurements']:,}; prior variance left out <= {r['prior_error']:.1e}; "
        f"estimator arrays {r['estimator_mib']:.0f} MiB"
    )
    if r["variance_rank"] and r["variance_rank"] != r["rank"]:
        print(
            f"variance basis: rank {r['variance_rank']} (variance_tol {variance_tol!r}, prior "
            f"variance left out <= {r['variance_prior_error']:.1e}); mean by conjugate "
            f"gradients, {r['cg_iterations']} iterations in the last solve"
        )
    if "mean_diff" in r:
        print(
            f"against the rank-{r['ref_rank']} basis: mean differs by <= {r['mean_diff']:.1e} "
            f"(range {r['mean_range']:.2f}), variance by <= {r['var_diff']:.1e} "
            f"(relative <= {r['var_rel']:.1e})"
        )
    ok = (
        r["wall_s"] <= wall_target
        and r["peak_rss_gib"] <= rss_target
        and r["collisions"] == 0
        and r["mission_s"] >= 600.0 - 1e-9
    )
    line = (
        f"target ({label}, 600 s: <= {wall_target:.0f} s, <= {rss_target:.0f} GiB, 0 collisions): "
        f"{'met' if ok else 'not met'}"
    )
    print(line)
    rec.table("case", [{"case": label, "size_m": size, **r, "s_per_solve": per_solve}])
    rec.value("overrides", keys)
    rec.value("check_tol", check)
    rec.value("targets", {"wall_s": wall_target, "peak_rss_gib": rss_target})
    rec.target(line, ok)
    rec.save()
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
