"""What driving robots from outside costs: ``swarmcov.Driver`` stepped by an ideal simulator
(``p + dt v``, written here) against the built-in ``Mission.run`` of the same configuration and
seed, at the same step (the two give the same files bit for bit, checked here too).

For each world, the mission and the driven run alternate, each going first in turn,
``--repeats`` times; prints the median wall time of each, their ratio (the driver's overhead;
the issue's target: at most 1.20) and whether the trajectories were equal.

    python bench/bench_driver.py [--iterations 10] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _results import Results

import swarmcov

WORLDS = {
    "scenario1": "scenario1",
    "scenario2": "scenario2",
    "scenario2, double integrator": "scenario2",
}


def _config(name: str, iterations: int) -> swarmcov.Config:
    sets = [f"iterations={iterations}"]
    if "double integrator" in name:
        sets.append("robots.dynamics=double_integrator")
    return swarmcov.apply_overrides(swarmcov.load_scenario(WORLDS[name]), sets)


def _mission(config: swarmcov.Config) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    result = swarmcov.Mission(config, seed=0).run()
    return time.perf_counter() - t0, result.positions


def _driven(config: swarmcov.Config) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    driver = swarmcov.Driver(config, seed=0)
    p, dt = driver.start_positions, config.navigation.dt
    while not driver.done:
        v = driver.update(p)
        if not driver.done:
            p = p + v * dt
    elapsed = time.perf_counter() - t0
    return elapsed, driver.result().positions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rec = Results("bench_driver")
    rows = []
    print(f"{'world':24} {'steps':>6} {'mission s':>10} {'driver s':>9} {'ratio':>6} {'same':>5}")
    for name in WORLDS:
        config = _config(name, args.iterations)
        _mission(config)  # compile and warm the caches once
        missions, drivers, same = [], [], True
        for k in range(args.repeats):
            pair = [(missions, _mission), (drivers, _driven)]
            runs = {}
            for out, fn in pair if k % 2 == 0 else pair[::-1]:
                elapsed, positions = fn(config)
                out.append(elapsed)
                runs[fn.__name__] = positions
            same &= runs["_mission"].tobytes() == runs["_driven"].tobytes()
        mission, driven = statistics.median(missions), statistics.median(drivers)
        row = {
            "world": name,
            "steps": int(len(runs["_mission"]) - 1),
            "mission_s": mission,
            "driver_s": driven,
            "ratio": driven / mission,
            "same_trajectory": bool(same),
        }
        rows.append(row)
        print(f"{name:24} {row['steps']:6d} {mission:10.3f} {driven:9.3f} "
              f"{row['ratio']:6.2f} {str(same):>5}")  # fmt: skip
    rec.table("driver", rows)
    worst = max(r["ratio"] for r in rows)
    rec.target(f"the driver adds at most 20% wall time (worst ratio {worst:.2f})", worst <= 1.20)
    rec.save()


if __name__ == "__main__":
    main()
