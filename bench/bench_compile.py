"""Compile time of the numba kernels: cold (empty cache), warm (loaded from the cache).

Each measurement runs in its own process with ``NUMBA_CACHE_DIR`` set to a fresh temporary
directory (cold) or to the one the cold process filled (warm):

- per kernel: every kernel compiled on its own, callees first (so each row is that kernel's own
  compile time, its callees' excluded), then loaded back the same way in a second process;
  ``mission`` marks the kernels a mission calls (the others compile only when used: the
  reference step, the neighbour-query helpers of the tests);
- what a first run pays: :func:`swarmcov.navigation.compile_kernels` (the navigator's step and
  the exact GP's forward substitution) cold and warm, in one process and split over two (as
  ``swarmcov run`` calls it when the kernels are not cached; CPU counts both processes);
- end to end: ``swarmcov run --quiet --iterations 1`` cold and warm, wall time of the process
  (it calls ``compile_kernels`` before the mission when the kernels are not cached).

The target line compares the cold end-to-end run with 10 s, in CPU seconds of the process (user
and system; compilation runs on one thread, so on an idle machine that is its wall time); wall
seconds are given too, but on a shared machine they also count other processes.

    python bench/bench_compile.py
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results

TARGET_S = 10.0

_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import swarmcov.navigation as nav
from swarmcov.navigation import _kernels as K
from swarmcov.estimation import _linalg
K._det.targetctx.codegen()  # LLVM's start-up, not a kernel's
rows = []
if sys.argv[1] == "each":
    order, seen = [], set()
    def visit(k):
        if k in seen:
            return
        seen.add(k)
        for c in K._callees(k):
            visit(c)
        order.append(k)
    for k in K._SIGNATURES:
        visit(k)
    mission = set()
    def mark(k):
        mission.add(k)
        for c in K._callees(k):
            mark(c)
    mark(K.navigate_step)
    for k in order:
        w, c = time.perf_counter(), time.process_time()
        K.compile_kernel(k)
        rows.append([k.py_func.__name__, k in mission, time.perf_counter() - w,
                     time.process_time() - c])
    w, c = time.perf_counter(), time.process_time()
    nav.compile_kernels(processes=1)  # the forward substitution (the rest is done)
    rows.append(["estimation._linalg._solve_block", True, time.perf_counter() - w,
                 time.process_time() - c])
else:
    import resource
    processes = int(sys.argv[2])
    cached = nav.kernels_cached()
    w, c = time.perf_counter(), time.process_time()
    nav.compile_kernels(processes=processes)
    helper = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = time.process_time() - c + helper.ru_utime + helper.ru_stime
    rows.append(["compile_kernels()", cached, time.perf_counter() - w, cpu])
print(json.dumps(rows))
"""


def _child(mode: str, cache: str, processes: int = 1) -> list[list]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    cmd = [sys.executable, "-c", _CHILD, mode, str(processes)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run(cache: str, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of ``swarmcov run --quiet --iterations 1``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "swarmcov.cli", "run", "--quiet", "--iterations", "1"]
    subprocess.run([*cmd, "--out", str(out)], env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    rec = Results("bench_compile")
    whole = []
    with tempfile.TemporaryDirectory() as tmp:
        each, runs = Path(tmp, "each"), Path(tmp, "runs")
        for d in (each, runs):
            d.mkdir()
        cold = _child("each", str(each))
        warm = {name: (w, c) for name, _, w, c in _child("each", str(each))}
        print(f"{'kernel':34s} {'mission':>7s} {'cold s':>7s} {'cold CPU':>8s} {'warm s':>7s}")
        for name, used, w, c in cold:
            print(f"{name:34s} {'yes' if used else '':>7s} {w:7.2f} {c:8.2f} {warm[name][0]:7.3f}")
        mission = [r for r in cold if r[1]]
        print(
            f"{'sum, mission kernels':34s} {'':7s} {sum(r[2] for r in mission):7.2f} "
            f"{sum(r[3] for r in mission):8.2f} {sum(warm[r[0]][0] for r in mission):7.3f}"
        )
        print(
            f"{'sum, all kernels':34s} {'':7s} {sum(r[2] for r in cold):7.2f} "
            f"{sum(r[3] for r in cold):8.2f} {sum(w for w, _ in warm.values()):7.3f}"
        )
        for processes in (1, 2):
            cache = Path(tmp, f"whole{processes}")
            cache.mkdir()
            _, cached_before, w0, c0 = _child("mission", str(cache), processes)[0]
            _, cached_after, w1, _ = _child("mission", str(cache), processes)[0]
            if cached_before or not cached_after:
                raise SystemExit("kernels_cached() disagrees with the cache")
            label = f"compile_kernels(processes={processes})"
            print(f"{label:34s} {'':7s} {w0:7.2f} {c0:8.2f} {w1:7.3f}")
            whole.append({"case": label, "cold_s": w0, "cold_cpu_s": c0, "warm_s": w1})
        run_dir = Path(tmp, "run-cache")
        run_dir.mkdir()
        cold_run = _run(str(run_dir), runs / "cold")
        warm_run = _run(str(run_dir), runs / "warm")
        print(
            f"{'swarmcov run --iterations 1':34s} {'':7s} {cold_run[0]:7.2f} {cold_run[1]:8.2f} "
            f"{warm_run[0]:7.3f}"
        )
    met = "met" if cold_run[1] <= TARGET_S else "not met"
    line = (
        f"target: first run (empty cache) <= {TARGET_S:.0f} s CPU: {cold_run[1]:.1f} s CPU "
        f"({cold_run[0]:.1f} s wall), warm {warm_run[0]:.1f} s wall: {met}"
    )
    print(line)
    rec.table(
        "kernels",
        [{"kernel": name, "mission": used, "cold_s": w, "cold_cpu_s": c, "warm_s": warm[name][0]}
         for name, used, w, c in cold],
    )  # fmt: skip
    whole.append({"case": "swarmcov run --iterations 1", "cold_s": cold_run[0],
                  "cold_cpu_s": cold_run[1], "warm_s": warm_run[0]})  # fmt: skip
    rec.table("whole", whole)
    rec.target(line, met == "met")
    rec.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
