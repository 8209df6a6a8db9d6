"""Liveness: stalled robot-steps (``stalled_steps`` of ``summary.json``) in Scenario 3 and in
every preset.

A robot-step is stalled when the robot is not at its goal, has nobody within
``ISOLATION_RADII`` radii and moved less than ``STALL_FRACTION * v_max * dt`` per step over the
last ``STALL_WINDOW`` steps of the iteration (:mod:`swarmcov.mission.recorder`): nothing but
obstacles and the boundary can be holding it back.

The table: Scenario 3 (the mission runs until the max posterior variance is below 0.5) with
strategies 1 and 2 and ``n`` robots, seeds ``0 .. seeds - 1``; per row the stalled robot-steps
summed over the seeds, their share of all robot-steps, the runs with any stall and the mean
mission time. Then every preset (``--presets``) with its own settings and seed 0 (``--iterations``
caps the long ones). ``--set`` applies overrides to every run (``navigation.obstacle_horizon_s=inf``
compares the paper's unlimited horizon).

    python bench/bench_liveness.py                       # n = 3 .. 16, 10 seeds, all presets
    python bench/bench_liveness.py --set navigation.obstacle_horizon_s=inf
    python bench/bench_liveness.py --sizes 9 --seeds 8 --no-presets
    python bench/bench_liveness.py --sizes --no-presets --floors 20   # office, warehouse
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _results import Results
from threadpoolctl import threadpool_limits

import swarmcov
from swarmcov.record.writer import summary

DEFAULT_SIZES = tuple(range(3, 17))
# presets with long missions run this many iterations at most (their stalls show early)
PRESET_ITERATIONS = 30


def run_one(scenario: str, sets: list[str], seed: int) -> dict:
    config = swarmcov.apply_overrides(swarmcov.load_scenario(scenario), sets)
    result = swarmcov.run(config, seed=seed)
    s = summary(result)
    return {
        "stalled": int(s["stalled_steps"]),
        "robot_steps": int(result.steps) * int(config.robots.count),
        "time_s": float(s["mission_time_s"]),
        "collisions": int(s["collisions"]),
    }


def scenario3_table(sizes, seeds, sets) -> list[dict]:
    rows = []
    for strategy in (1, 2):
        for n in sizes:
            sets_n = [f"robots.count={n}", f"mission.strategy={strategy}", *sets]
            runs = [run_one("scenario3", sets_n, s) for s in range(seeds)]
            stalled = sum(r["stalled"] for r in runs)
            total = sum(r["robot_steps"] for r in runs)
            rows.append(
                {
                    "strategy": strategy,
                    "n": n,
                    "stalled": stalled,
                    "share": stalled / total if total else 0.0,
                    "runs_stalled": sum(r["stalled"] > 0 for r in runs),
                    "runs": len(runs),
                    "time_s": float(np.mean([r["time_s"] for r in runs])),
                    "collisions": sum(r["collisions"] for r in runs),
                }
            )
            print(f"scenario3 st{strategy} n={n}: {rows[-1]}", file=sys.stderr, flush=True)
    return rows


def preset_table(names, sets, iterations) -> list[dict]:
    rows = []
    for name in names:
        config = swarmcov.load_scenario(name)
        cap = [] if config.mission.iterations <= iterations else [f"iterations={iterations}"]
        t0 = time.perf_counter()
        r = run_one(name, [*cap, *sets], 0)
        rows.append({"preset": name, **r, "wall_s": time.perf_counter() - t0})
        print(f"{name}: {rows[-1]}", file=sys.stderr, flush=True)
    return rows


#: The floors of ``--floors``: presets and swarm sizes, 100 iterations each.
FLOORS = ("office", "warehouse")
FLOOR_SIZES = (8, 16, 32)
FLOOR_ITERATIONS = 100


def floor_table(seeds: int, sets: list[str]) -> list[dict]:
    """The office and the warehouse with 8, 16 and 32 robots, seeds ``0 .. seeds - 1``: the
    stalled robot-steps (a robot pushed back behind a wall past its door waypoint stalled the
    office with 16 robots, seeds 0 and 19; two robots at a door froze each other with 8)."""
    rows = []
    for name in FLOORS:
        for n in FLOOR_SIZES:
            sets_n = [f"robots.count={n}", f"iterations={FLOOR_ITERATIONS}", *sets]
            runs = [run_one(name, sets_n, s) for s in range(seeds)]
            rows.append(
                {
                    "preset": name,
                    "n": n,
                    "stalled": sum(r["stalled"] for r in runs),
                    "runs_stalled": sum(r["stalled"] > 0 for r in runs),
                    "runs": len(runs),
                    "collisions": sum(r["collisions"] for r in runs),
                }
            )
            print(f"{name} n={n}: {rows[-1]}", file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(DEFAULT_SIZES))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--presets", nargs="*", default=None, help="default: every preset")
    parser.add_argument("--no-presets", action="store_true")
    parser.add_argument("--iterations", type=int, default=PRESET_ITERATIONS)
    parser.add_argument(
        "--floors",
        type=int,
        default=0,
        metavar="SEEDS",
        help="also the office and the warehouse at 8, 16, 32 robots, seeds 0 .. SEEDS-1",
    )
    args = parser.parse_args(argv)
    rec = Results("bench_liveness")
    with threadpool_limits(limits=1):
        rows = scenario3_table(args.sizes, args.seeds, args.sets) if args.sizes else []
        names = [] if args.no_presets else (args.presets or swarmcov.list_scenarios())
        presets = preset_table(names, args.sets, args.iterations)
        floors = floor_table(args.floors, args.sets) if args.floors else []
    extra = f" with {' '.join(args.sets)}" if args.sets else ""
    if rows:
        print(f"Scenario 3, seeds 0..{args.seeds - 1}{extra}")
        head = (
            f"{'strategy':>8} {'n':>3} | {'stalled':>8} {'share':>7} {'runs':>6} | "
            f"{'time s':>7} {'coll':>4}"
        )
        print(head)
        print("-" * len(head))
        for r in rows:
            print(
                f"{r['strategy']:>8} {r['n']:>3} | {r['stalled']:>8} {r['share']:>7.2%} "
                f"{r['runs_stalled']:>2}/{r['runs']:<3} | {r['time_s']:>7.2f} {r['collisions']:>4}"
            )
        total = sum(r["stalled"] for r in rows)
        print(f"stalled robot-steps in all: {total} (target 0)")
    if presets:
        print(f"\nPresets, seed 0, at most {args.iterations} iterations{extra}")
        head = f"{'preset':>12} | {'stalled':>8} {'of steps':>11} | {'time s':>7} {'coll':>4}"
        print(head)
        print("-" * len(head))
        for r in presets:
            print(
                f"{r['preset']:>12} | {r['stalled']:>8} {r['robot_steps']:>11} | "
                f"{r['time_s']:>7.2f} {r['collisions']:>4}"
            )
    if floors:
        print(f"\nFloors, seeds 0..{args.floors - 1}, {FLOOR_ITERATIONS} iterations{extra}")
        head = f"{'preset':>10} {'n':>3} | {'stalled':>8} {'runs':>6} | {'coll':>4}"
        print(head)
        print("-" * len(head))
        for r in floors:
            print(
                f"{r['preset']:>10} {r['n']:>3} | {r['stalled']:>8} "
                f"{r['runs_stalled']:>2}/{r['runs']:<3} | {r['collisions']:>4}"
            )
        rec.table("floors", floors)
    rec.table("scenario3", rows)
    rec.table("presets", presets)
    rec.value("seeds", args.seeds)
    rec.value("sets", args.sets)
    rec.value("preset_iterations", args.iterations)
    rec.save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
