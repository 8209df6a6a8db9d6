"""Wall time per run of a benchmark preset (``paper`` or ``cc32``), and the analysis time per run.

    /work/venv/bin/python bench/bench_benchmark.py [--preset paper] [--seeds 1] [--workers 2]
        [--worlds K]

Every world x controller of ``swarmcov benchmark PRESET`` (its first ``--worlds`` worlds) runs
in this process, one after another, for ``--seeds`` seeds (Numba compiled and the process
warmed up first): the mission's own wall time and CPU time (on a loaded machine the wall time
is the CPU time plus waiting), its mission time and the real-time factor (mission time / wall
time), then the time of turning one run directory into its benchmark row and curve (load, costs
along the trajectory). The last line estimates the preset's wall time with its own seeds and
worlds on ``--workers`` Dask workers from the CPU times: the runs shared among the workers, the
analysis done by the client after them (cluster start-up not counted). A preset's random
worlds are drawn into a temporary folder.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from _results import Results

# Dask's workers run with one BLAS/OpenMP thread; this process does the same.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=1, help="seeds per world x controller")
    p.add_argument("--workers", type=int, default=2, help="workers assumed for the estimate")
    p.add_argument("--preset", default="paper", help="benchmark preset (paper)")
    p.add_argument("--worlds", type=int, help="run only the first K worlds")
    args = p.parse_args()
    rec = Results(f"bench_benchmark-{args.preset}")

    from dataclasses import replace

    from swarmcov.experiments.benchmark import load_benchmark
    from swarmcov.experiments.benchmark.analysis import run_measures
    from swarmcov.mission import run
    from swarmcov.record import write_files

    full = load_benchmark(args.preset)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if full.random_worlds:
            full = full.with_world_root(Path(tmp) / "worlds")
            full.write_worlds()
        bench = full.with_seeds(args.seeds)
        if args.worlds is not None:
            bench = replace(bench, worlds=bench.worlds[: args.worlds])
        specs = bench.runs()
        run(specs[0].config.replace_key("mission.time_limit_s", 1.0), seed=99)  # compile, warm up
        for spec in specs:
            t0, c0 = time.perf_counter(), time.process_time()
            result = run(spec.config, seed=spec.seed)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            directory = write_files(Path(tmp) / spec.run_id, result.files(snapshot=False))
            t1 = time.perf_counter()
            run_measures(directory, bench)
            analysis = time.perf_counter() - t1
            params = spec.param_dict()
            mission_s = float(result.time[-1])
            rows.append((params["world"], params["controller"], wall, cpu, mission_s, analysis))

    print(f"{args.preset} preset, {len(rows)} runs ({args.seeds} seed(s)), {os.cpu_count()} cores")
    print(
        f"{'world':8s} {'controller':22s} {'wall s':>8s} {'CPU s':>8s} {'mission s':>10s} "
        f"{'RTF':>7s}"
    )
    keys = ("world", "controller", "wall_s", "cpu_s", "mission_s", "analysis_s")
    rec.table("runs", [dict(zip(keys, r, strict=True)) for r in rows])
    by_pair: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    for world, controller, wall, cpu, mission_s, _ in rows:
        by_pair.setdefault((world, controller), []).append((wall, cpu, mission_s))
    for (world, controller), values in by_pair.items():
        wall = statistics.mean(v[0] for v in values)
        cpu = statistics.mean(v[1] for v in values)
        mission_s = statistics.mean(v[2] for v in values)
        print(
            f"{world:8s} {controller:22s} {wall:8.2f} {cpu:8.2f} {mission_s:10.1f} "
            f"{mission_s / wall:7.1f}"
        )
    mean_run = statistics.mean(r[2] for r in rows)
    mean_cpu = statistics.mean(r[3] for r in rows)
    mean_analysis = statistics.mean(r[5] for r in rows)
    print(
        f"mean per run: mission {mean_run:.2f} s (CPU {mean_cpu:.2f} s), "
        f"analysis {mean_analysis:.2f} s"
    )
    runs = len(full.runs())
    total = runs * mean_cpu / args.workers + runs * mean_analysis  # the client analyses
    print(
        f"estimate for the preset ({len(full.seeds)} seed(s), {len(full.worlds)} worlds) on "
        f"{args.workers} free workers: {total / 60:.1f} min"
    )
    rec.value("preset", args.preset)
    rec.value("seeds", args.seeds)
    rec.value("workers", args.workers)
    rec.value("mean_wall_s", mean_run)
    rec.value("mean_cpu_s", mean_cpu)
    rec.value("mean_analysis_s", mean_analysis)
    rec.value("preset_runs", runs)
    rec.value("estimate_min", total / 60)
    rec.save()


if __name__ == "__main__":
    main()
