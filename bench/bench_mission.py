"""Mission benchmark: wall time of the default run and the real-time factor of Scenario 2 and
of the office.

Prints a table: scenario, robots, iterations, simulated mission time, wall time, real-time
factor (simulated / wall), collisions, stalled robot-steps and the share of each stage (rows:
Scenario 1 as run by default; Scenario 2 with 16 robots, also with Euclidean relocation and
with the paper's infinite obstacle horizon, ``navigation.obstacle_horizon_s = inf``; the office
with 16 robots), then the target lines (Scenario 2 with 16 robots, 100 iterations: real-time
factor at least 100 and no collision; the office with 16 robots, 100 iterations: the same and
no stalled robot-step; exit status 1 when one is not met). The first, untimed run compiles the
navigation kernels so that compilation is not counted.

    python bench/bench_mission.py [--iterations 100] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

from _results import Results

import swarmcov
from swarmcov.config import apply_overrides

TARGET_RTF = 100.0
STAGES = ("t_estimation_s", "t_partition_s", "t_planning_s", "t_navigation_s")


def measure(name: str, overrides: list[str], seed: int) -> dict[str, float]:
    config = apply_overrides(swarmcov.load_scenario(name), overrides)
    t0 = time.perf_counter()
    result = swarmcov.run(config, seed=seed)
    wall = time.perf_counter() - t0
    s = result.summary()
    stage = {k: float(result.metrics[k].sum()) for k in STAGES}
    return {
        "scenario": name,
        "robots": s["robots"],
        "iterations": s["iterations"],
        "mission_s": s["mission_time_s"],
        "wall_s": wall,
        "rtf": s["mission_time_s"] / wall,
        "collisions": s["collisions"],
        "stalled": s["stalled_steps"],
        **{k: v / wall for k, v in stage.items()},
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    rec = Results("bench_mission")
    measure("scenario1", ["iterations=1", "navigation.timeout=0.5"], 0)  # compile kernels
    rows = [
        measure("scenario1", [f"iterations={args.iterations}"], args.seed),
        measure("scenario2", [f"iterations={args.iterations}", "robots=16"], args.seed),
        measure(
            "scenario2",
            [f"iterations={args.iterations}", "robots=16", "partition.distance=euclidean"],
            args.seed,
        ),
        measure("office", [f"iterations={args.iterations}", "robots=16"], args.seed),
        measure(
            "scenario2",
            [f"iterations={args.iterations}", "robots=16", "navigation.obstacle_horizon_s=inf"],
            args.seed,
        ),
    ]
    head = (
        f"{'scenario':10s} {'robots':>6s} {'iters':>5s} {'mission_s':>9s} {'wall_s':>7s} "
        f"{'RTF':>6s} {'coll':>4s} {'stall':>5s} {'est%':>5s} {'part%':>5s} {'plan%':>5s} "
        f"{'nav%':>5s}"
    )
    print(head)
    labels = ["default", "n=16", "n=16 eucl", "n=16", "n=16 inf"]
    for r, label in zip(rows, labels, strict=True):
        print(
            f"{r['scenario']:10s} {r['robots']:6d} {r['iterations']:5d} {r['mission_s']:9.1f} "
            f"{r['wall_s']:7.2f} {r['rtf']:6.1f} {r['collisions']:4d} {r['stalled']:5d} "
            + " ".join(f"{100 * r[k]:5.1f}" for k in STAGES)
            + f"  {label}"
        )
    rec.table("missions", [{**r, "label": lab} for r, lab in zip(rows, labels, strict=True)])
    every = True
    for name, target, stalls in (("scenario2", rows[1], False), ("office", rows[3], True)):
        met = (
            target["rtf"] >= TARGET_RTF
            and target["collisions"] == 0
            and (not stalls or target["stalled"] == 0)
            and target["iterations"] == args.iterations == 100
        )
        every &= met
        also = ", 0 stalled robot-steps" if stalls else ""
        line = (
            f"target ({name}, 16 robots, 100 iterations: real-time factor >= {TARGET_RTF:.0f}, "
            f"0 collisions{also}): {'met' if met else 'not met'} (RTF {target['rtf']:.1f})"
        )
        print(line)
        rec.target(line, met)
    rec.save()
    return 0 if every else 1


if __name__ == "__main__":
    raise SystemExit(main())
