"""Swarm benchmark: the swarm256 preset (and optionally 1,024 robots on a 4 x 4 domain).

Each case runs in a fresh subprocess so that its peak memory (max RSS) is its own. Prints wall
time, simulated mission time, collisions, minimum clearances, peak RSS and the per-stage split,
against the targets (swarm256: under 15 minutes and 4 GiB, zero collisions). ``--big`` adds
1,024 robots on Scenario 1 scaled onto a 4 x 4 domain at the same spacing (200 x 200 cells),
with swarm256's cells estimator (weight space: 7,921 dimensions); about 14 minutes here.

    python bench/bench_swarm.py [--iterations 100] [--big]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from _results import Results

CHILD = r"""
import json, resource, sys, time
from threadpoolctl import threadpool_limits
import swarmcov
from swarmcov.config import apply_overrides
name, overrides = sys.argv[1], json.loads(sys.argv[2])
with threadpool_limits(1):
    config = apply_overrides(swarmcov.load_scenario(name), overrides)
    t0 = time.perf_counter()
    result = swarmcov.run(config, seed=0)
    wall = time.perf_counter() - t0
s = result.summary()
stages = {k: float(result.metrics[k].sum()) for k in result.metrics if k.startswith("t_")}
print(json.dumps({
    "robots": s["robots"], "iterations": s["iterations"], "mission_s": s["mission_time_s"],
    "wall_s": wall, "collisions": s["collisions"],
    "min_robot_clearance": s["min_robot_clearance"],
    "min_obstacle_clearance": s["min_obstacle_clearance"],
    "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    "stages": stages,
}))
"""

# Scenario 1 scaled by 4 onto a 4 x 4 domain (centres and radii x4, bump scale x16).
BIG = [
    "world.domain=[0.0, 4.0, 0.0, 4.0]",
    "world.obstacles=[[0.8, 0.8, 0.48], [3.2, 3.2, 0.48], [3.2, 0.8, 0.2], [0.8, 3.2, 0.2]]",
    "field.bumps=[[0.8, 0.8, 20.0], [3.2, 3.2, 20.0], [3.2, 0.8, 7.0], [0.8, 3.2, 7.0]]",
    "field.scale=0.64",
    "robots.count=1024",
    "robots.center=[2.0, 2.0]",
]


def case(label: str, name: str, overrides: list[str], timeout: float) -> dict | None:
    t0 = time.perf_counter()
    try:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, name, json.dumps(overrides)],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )
    except subprocess.TimeoutExpired:
        print(f"{label}: did not finish within {timeout:.0f} s")
        return None
    if out.returncode != 0:
        print(
            f"{label}: failed after {time.perf_counter() - t0:.0f} s: {out.stderr.strip()[-300:]}"
        )
        return None
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["label"] = label
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--big", action="store_true", help="also 1,024 robots on a 4 x 4 domain")
    p.add_argument("--timeout", type=float, default=3600.0)
    args = p.parse_args()
    rec = Results("bench_swarm-big" if args.big else "bench_swarm")
    it = f"iterations={args.iterations}"
    labels = ["swarm256 (2x2, 100x100 cells)"]
    rows = [case(labels[0], "swarm256", [it], args.timeout)]
    if args.big:
        labels.append("1024 robots (4x4, 200x200 cells)")
        rows.append(case(labels[1], "swarm256", [it, *BIG], args.timeout))
    print(
        f"{'case':48s} {'iters':>5s} {'wall_s':>8s} {'mission_s':>9s} {'RSS_GiB':>7s} "
        f"{'coll':>4s} {'min_rr':>9s} {'min_ro':>9s}  stages (s)"
    )
    for r in rows:
        if r is None:
            continue
        st = " ".join(f"{k[2:-2]}={v:.1f}" for k, v in r["stages"].items())
        print(
            f"{r['label']:48s} {r['iterations']:5d} {r['wall_s']:8.1f} {r['mission_s']:9.1f} "
            f"{r['peak_rss_gib']:7.2f} {r['collisions']:4d} {r['min_robot_clearance']:9.2e} "
            f"{r['min_obstacle_clearance']:9.2e}  {st}"
        )
    first = rows[0]
    ok = (
        first is not None
        and first["iterations"] == 100
        and first["wall_s"] < 900
        and first["peak_rss_gib"] < 4
        and first["collisions"] == 0
    )
    line = (
        "target 5 (swarm256, 100 iterations: < 15 min, < 4 GiB, 0 collisions): "
        f"{'met' if ok else 'not met'}"
    )
    print(line)
    rec.table("cases", [r for r in rows if r is not None])
    rec.value("failed", [label for label, r in zip(labels, rows, strict=True) if r is None])
    rec.target(line, ok)
    rec.save()
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
