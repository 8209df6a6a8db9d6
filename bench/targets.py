"""Run the six speed and scale benchmarks and print one table of their target lines.

Each benchmark runs as its own process (as a user would run it) and prints its own table with
the baseline measured in the same run; this script keeps its target lines (a benchmark is met
when every one of its lines is):

1. ``bench_gp.py --sizes 1600``: GP update at least 50x scikit-learn, equal to 1e-8;
2. ``bench_gp_scale.py``: 100,000 measurements, flat cost per iteration, under 2 GiB;
3. ``bench_navigation.py --only --sizes 250``: at most 2x pyrvo per step, all arrive, no overlap;
4. ``bench_mission.py``: Scenario 2 and the office with 16 robots at a real-time factor of at
   least 100;
5. ``bench_swarm.py``: swarm256 in under 15 minutes and 4 GiB with zero collisions;
6. ``bench_navigation.py --scenario blocks``: RVO2's Blocks example at most 1.5x pyrvo per
   step, every robot arrived, no overlap.

    python bench/targets.py            # about 3 minutes here
    python bench/targets.py --show     # also print every benchmark's full output

Exit status 0 when every target line says "met". The table, with each benchmark's own saved
output (``bench/_results.py``), goes to ``bench/results/targets.json``; the benchmarks' runs
here (some shortened) do not replace their own files in ``bench/results/``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import ENV, Results

HERE = Path(__file__).resolve().parent

BENCHES = (
    ("1 GP update", ["bench_gp.py", "--sizes", "1600"]),
    ("2 GP at scale", ["bench_gp_scale.py"]),
    ("3 navigator", ["bench_navigation.py", "--only", "--sizes", "250"]),
    ("4 mission", ["bench_mission.py"]),
    ("5 swarm", ["bench_swarm.py"]),
    ("6 blocks", ["bench_navigation.py", "--scenario", "blocks"]),
)

_TARGET = re.compile(r"^#?\s*target\b.*$", re.IGNORECASE | re.MULTILINE)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--show", action="store_true", help="print each benchmark's output")
    args = parser.parse_args(argv)
    rec = Results("targets")
    saved = tempfile.TemporaryDirectory()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    rows = []
    for name, cmd in BENCHES:
        t0 = time.perf_counter()
        before = set(Path(saved.name).iterdir())
        out = subprocess.run(
            [sys.executable, str(HERE / cmd[0]), *cmd[1:]],
            capture_output=True,
            text=True,
            env=dict(env, **{ENV: saved.name}),
            check=False,
        )
        wall = time.perf_counter() - t0
        outputs = sorted(set(Path(saved.name).iterdir()) - before)
        if args.show:
            print(out.stdout, end="", flush=True)
        lines = [m.group(0).lstrip("# ") for m in _TARGET.finditer(out.stdout)]
        # every target line of the benchmark counts (bench_mission.py prints two)
        line = "; ".join(lines) if lines else f"no target line (exit {out.returncode})"
        if out.returncode not in (0, 1) and out.stderr:
            line += f"; {out.stderr.strip().splitlines()[-1]}"
        met = bool(lines) and all(
            "not met" not in x and re.search(r"\bmet\b", x) is not None for x in lines
        )
        rows.append((name, met, wall, line))
        print(f"{name:<14} {'met' if met else 'NOT MET':<8} {wall:6.0f} s  {line}", flush=True)
        rec.value(name, [json.loads(p.read_text(encoding="utf-8")) for p in outputs])
    print(f"# {sum(m for _, m, _, _ in rows)} of {len(rows)} targets met")
    keys = ("benchmark", "met", "wall_s", "line")
    rec.table("targets", [dict(zip(keys, r, strict=True)) for r in rows])
    saved.cleanup()
    rec.save()
    return 0 if all(m for _, m, _, _ in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
