"""Sweep throughput with 1 and 2 Dask workers, and the sweep machinery's per-run overhead.

    /work/venv/bin/python bench/bench_sweep.py [--runs 16] [--iterations 4] [--robots 6]

Three timings of the same runs (scenario3, the given iterations and robots, seeds 0..runs-1):

* ``plain``: in this process, one after another, ``run()`` + ``Result.files()`` + writing the
  run directory: what ``swarmcov run --out`` does for each run, without process start-up;
* ``sweep, 1 worker`` and ``sweep, 2 workers``: ``run_sweep`` into a new directory on a
  ``LocalCluster`` of that many processes, started and warmed up (Numba compiled, one mission
  run on every worker) before the clock starts; cluster start-up is reported separately.

Overhead per run = (sweep with 1 worker - plain) / runs: submission, transfer of the files to
the client, the results table and the bookkeeping. Speed-up = time with 1 worker / with 2.
Each timing is the best of ``--repeat`` (default 2), in a new directory each time.
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

from _results import Results

# Dask's nanny starts workers with one BLAS/OpenMP thread; the plain baseline runs the same way.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _sweep_text(runs: int, iterations: int, robots: int) -> str:
    return (
        f'scenario = "scenario3"\nseeds = {runs}\n[set]\niterations = {iterations}\n'
        f"robots = {robots}\n"
    )


def _warm(iterations: int, robots: int) -> float:
    from swarmcov.config import apply_overrides
    from swarmcov.mission import run
    from swarmcov.scenarios import load_scenario

    config = apply_overrides(
        load_scenario("scenario3"), [f"iterations={iterations}", f"robots={robots}"]
    )
    t0 = time.perf_counter()
    run(config, seed=10_000).files()
    return time.perf_counter() - t0


def _plain(sweep, workdir: Path) -> float:
    from swarmcov.mission import run
    from swarmcov.record import write_files

    t0 = time.perf_counter()
    for spec in sweep.runs():
        result = run(spec.config, seed=spec.seed)
        write_files(workdir / spec.run_id, result.files())
    return time.perf_counter() - t0


def _on_cluster(sweep, workers: int, workdir: Path, iterations: int, robots: int, repeat: int):
    from distributed import Client, LocalCluster

    from swarmcov.experiments.sweep import run_sweep

    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    try:
        client.run(_warm, iterations, robots)
        startup = time.perf_counter() - t0
        elapsed = float("inf")
        for k in range(repeat):
            t1 = time.perf_counter()
            outcome = run_sweep(sweep, workdir / str(k), scheduler=cluster.scheduler_address)
            elapsed = min(elapsed, time.perf_counter() - t1)
            if outcome.ok != sweep.size or outcome.skipped:
                raise RuntimeError(f"{outcome.failed} runs failed: {outcome.errors}")
    finally:
        client.close()
        cluster.close()
    return startup, elapsed


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=16)
    p.add_argument("--iterations", type=int, default=4)
    p.add_argument("--robots", type=int, default=6)
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()
    rec = Results("bench_sweep", packages=("dask", "distributed"))

    from swarmcov.experiments.sweep import parse_sweep

    sweep = parse_sweep(_sweep_text(args.runs, args.iterations, args.robots))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        _warm(args.iterations, args.robots)
        t_plain = min(_plain(sweep, root / f"plain{k}") for k in range(args.repeat))
        s1, t1 = _on_cluster(sweep, 1, root / "w1", args.iterations, args.robots, args.repeat)
        s2, t2 = _on_cluster(sweep, 2, root / "w2", args.iterations, args.robots, args.repeat)

    n = sweep.size
    print(
        f"{n} runs of scenario3, {args.robots} robots, {args.iterations} iterations "
        f"({os.cpu_count()} cores)"
    )
    print(f"{'':18s} {'total s':>9s} {'s/run':>8s} {'runs/s':>8s} {'vs plain':>9s} {'start s':>8s}")
    timings = (
        ("plain run()", t_plain, None),
        ("sweep, 1 worker", t1, s1),
        ("sweep, 2 workers", t2, s2),
    )
    for name, total, start in timings:
        start_txt = f"{start:8.2f}" if start is not None else f"{'-':>8s}"
        print(
            f"{name:18s} {total:9.2f} {total / n:8.3f} {n / total:8.2f} "
            f"{t_plain / total:9.2f} {start_txt}"
        )
    print(f"speed-up 2 workers / 1 worker: {t1 / t2:.2f}x")
    print(f"sweep overhead per run (1 worker - plain): {(t1 - t_plain) / n * 1000:.0f} ms")
    rec.table(
        "throughput",
        [
            {"case": name, "total_s": total, "s_per_run": total / n, "runs_per_s": n / total,
             "vs_plain": t_plain / total, "startup_s": start}
            for name, total, start in timings
        ],
    )  # fmt: skip
    rec.value("runs", n)
    rec.value("robots", args.robots)
    rec.value("iterations", args.iterations)
    rec.value("speedup_2_vs_1", t1 / t2)
    rec.value("overhead_per_run_s", (t1 - t_plain) / n)
    rec.save()


if __name__ == "__main__":
    main()
