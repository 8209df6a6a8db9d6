"""Time per navigation step on the ``circle`` benchmark: swarmcov's HRVO against pyrvo (ORCA).

Both run the same scenario in the same process: robots on a circle of radius 200 (enlarged for
large N) going to the antipodal points, radius 1.5, preferred speed 1 (distance / dt in the last
step), maximum speed 2, dt 0.25, neighbour distance 15, at most 10 neighbours, arrival within
1.5, step cap 4x the straight-line time. pyrvo (the C++ RVO2 library) uses time horizon 10.

Timed: ``HRVONavigator.step`` (neighbour search, HRVO, safety projection) against
``RVOSimulator.do_step`` (neighbour search, ORCA, integration); setting preferred velocities and
reading positions is not timed for either. Reported: median step time (first step excluded),
whether all arrived, the minimum clearance ``|p_i - p_j| - 2 r`` over the run (negative =
overlap) and the number of steps.

Usage::

    python bench/bench_navigation.py                 # N = 8, 16, 32, 64, 128, 250
    python bench/bench_navigation.py --sizes 1000 4000   # adds these sizes
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

from swarmcov.navigation import circle_spec, preferred_velocities, simulate

DEFAULT_SIZES = (8, 16, 32, 64, 128, 250)
TIME_HORIZON = 10.0


def run_pyrvo(spec):
    import pyrvo

    sim = pyrvo.RVOSimulator(
        spec.dt,
        spec.neighbor_distance,
        spec.max_neighbors,
        TIME_HORIZON,
        TIME_HORIZON,
        spec.radius,
        spec.v_max,
    )
    ids = [sim.add_agent(tuple(map(float, p))) for p in spec.starts]
    pos = np.array(spec.starts, dtype=float)
    step_s = []
    min_clear = np.inf
    goal_r2 = spec.goal_radius**2
    steps = 0
    arrived = False
    while steps < spec.max_steps:
        pref = preferred_velocities(spec, pos)
        for i, v in zip(ids, pref, strict=True):
            sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
        t0 = time.perf_counter()
        sim.do_step()
        step_s.append(time.perf_counter() - t0)
        steps += 1
        pos = np.array([sim.get_agent_position(i).to_tuple() for i in ids])
        d, _ = cKDTree(pos).query(pos, k=2)
        min_clear = min(min_clear, float(d[:, 1].min()) - 2 * spec.radius)
        if np.all(np.sum((pos - spec.goals) ** 2, axis=1) <= goal_r2):
            arrived = True
            break
    return {
        "median_step_ms": float(np.median(step_s[1:]) * 1e3),
        "all_arrived": arrived,
        "min_clearance": min_clear,
        "steps": steps,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[], help="extra robot counts")
    parser.add_argument("--no-pyrvo", action="store_true", help="time swarmcov only")
    args = parser.parse_args(argv)
    sizes = list(DEFAULT_SIZES) + [s for s in args.sizes if s not in DEFAULT_SIZES]
    simulate(circle_spec(robots=4, circle_radius=10.0))  # compile the kernels first
    head = (
        f"{'N':>5} | {'ours ms':>8} {'arrived':>7} {'min clr':>9} {'steps':>6} | "
        f"{'pyrvo ms':>8} {'arrived':>7} {'min clr':>9} {'steps':>6} | {'ratio':>5} note"
    )
    print(head)
    print("-" * len(head))
    for n in sizes:
        spec = circle_spec(robots=n)
        ours = simulate(spec)
        row = (
            f"{n:>5} | {ours.median_step_ms:>8.3f} {ours.all_arrived!s:>7} "
            f"{ours.min_robot_clearance:>9.2g} {ours.steps:>6} | "
        )
        if args.no_pyrvo:
            print(row)
            continue
        ref = run_pyrvo(spec)
        notes = []
        if ref["min_clearance"] < 0:
            notes.append("pyrvo overlaps")
        if not ref["all_arrived"]:
            notes.append("pyrvo deadlock/cap")
        if not ours.all_arrived:
            notes.append("ours deadlock/cap")
        row += (
            f"{ref['median_step_ms']:>8.3f} {ref['all_arrived']!s:>7} "
            f"{ref['min_clearance']:>9.2g} {ref['steps']:>6} | "
            f"{ours.median_step_ms / ref['median_step_ms']:>5.2f} {', '.join(notes)}"
        )
        print(row, flush=True)


if __name__ == "__main__":
    main()
