"""Time per navigation step on the ``circle`` and ``blocks`` benchmarks: swarmcov's HRVO against
pyrvo (ORCA).

Both run the same scenario in the same process: robots on a circle of radius 200 (enlarged for
large N) going to the antipodal points, radius 1.5, preferred speed 1 (distance / dt in the last
step), maximum speed 2, dt 0.25, neighbour distance 15, at most 10 neighbours, arrival within
1.5, step cap 4x the straight-line time. pyrvo (the C++ RVO2 library) uses time horizon 10.

BLAS is pinned to one thread. Timed: ``HRVONavigator.step`` (neighbour search, HRVO, safety
projection) against ``RVOSimulator.do_step`` (neighbour search, ORCA, integration); setting
preferred velocities and reading positions is not timed for either. Reported: median step time
(first step excluded), the fraction of robots arrived at the end, the minimum clearance
``|p_i - p_j| - 2 r`` over the run (negative = overlap), the number of steps and our step time
per ``N ln N`` (constant for ``N log N`` growth).

``--scenario blocks``: RVO2's Blocks example (:func:`swarmcov.navigation.blocks_spec`: 100 robots
in the four corners crossing to the opposite ones around four square obstacles), both sides from
the same starts with the same preferred velocities (no random perturbation; ours turned to the
right for a few steps when a robot is held, as ``swarmcov navigate`` does), pyrvo with the
example's parameters (time horizons 5 and 5, the obstacles' vertices counter-clockwise as in
``Blocks.cc``). Reported for each: median step time, the robots within the goal radius (20) at
the end, the minimum clearance to other robots and to the obstacles (recomputed with shapely;
negative = overlap), the steps, and the stalled robot-steps by the mission's rule
(:mod:`swarmcov.mission.recorder`: not arrived, nobody within 6 radii, net displacement over 20
steps below 2 % of ``v_max dt`` per step). The lockstep run is repeated (``--repeats``, 3 by
default; the trajectories must come out the same each time) and each side's step time is the
median of its runs' medians: on a shared machine one run's ratio varies by about +-10%. Target:
ours at most 1.5 x pyrvo's step time, every robot arrived, no overlap.

Usage::

    python bench/bench_navigation.py                 # N = 8, 16, 32, 64, 128, 250
    python bench/bench_navigation.py --sizes 1000 4000   # adds these sizes
    python bench/bench_navigation.py --scenario blocks   # 3 lockstep runs (--repeats)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np
import shapely
from _results import Results
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from swarmcov.mission.recorder import ISOLATION_RADII, STALL_FRACTION, STALL_WINDOW
from swarmcov.navigation import BLOCKS, blocks_spec, circle_spec, preferred_velocities, simulate
from swarmcov.navigation.simulate import Sidestep

DEFAULT_SIZES = (8, 16, 32, 64, 128, 250)
TIME_HORIZON = 10.0
# Rounding allowed below zero clearance (positions are O(100)).
CLEARANCE_TOL = 1e-9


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
        "arrived_fraction": _arrived_fraction(spec, pos),
        "min_clearance": min_clear,
        "steps": steps,
    }


def stalled_steps(spec, positions):
    """Stalled robot-steps of a trajectory ``(steps + 1, n, 2)`` by the mission's rule."""
    p = np.asarray(positions)
    if len(p) <= STALL_WINDOW:
        return 0
    moved = np.linalg.norm(p[STALL_WINDOW:] - p[:-STALL_WINDOW], axis=2)
    limit = STALL_FRACTION * spec.v_max * spec.dt * STALL_WINDOW
    away = np.linalg.norm(p[STALL_WINDOW:] - spec.goals, axis=2) > spec.goal_radius
    alone = np.array([_nearest(q) for q in p[STALL_WINDOW:]]) > ISOLATION_RADII * spec.radius
    return int(np.count_nonzero((moved < limit) & away & alone))


def _nearest(q):
    if len(q) < 2:
        return np.full(len(q), np.inf)
    d, _ = cKDTree(q).query(q, k=2)
    return d[:, 1]


def obstacle_clearance(spec, positions):
    """Smallest distance of a robot centre to a polygon minus the radius, over the run."""
    if spec.geometry is None:
        return None
    pts = np.asarray(positions).reshape(-1, 2)
    d = shapely.distance(spec.geometry.boundary, shapely.points(pts))
    inside = shapely.contains_xy(spec.geometry, pts[:, 0], pts[:, 1])
    return float(np.min(np.where(inside, -d, d))) - spec.radius


class _Ours:
    """swarmcov's navigator on ``spec``, one timed step at a time."""

    def __init__(self, spec):
        self.spec, self.nav = spec, spec.navigator()
        self.pos = np.array(spec.starts, dtype=float)
        self.vel = np.zeros_like(self.pos)
        # the deadlock breaker of ``swarmcov navigate`` (navigation.unstick), outside the timing
        self.sidestep = Sidestep(spec, self.pos) if spec.unstick else None

    def step(self, pref):
        if self.sidestep is not None:
            pref = self.sidestep.preferred(pref)
        t0 = time.perf_counter()
        self.vel = self.nav.step(self.pos, self.vel, pref)
        elapsed = time.perf_counter() - t0
        self.pos = self.pos + self.spec.dt * self.vel
        if self.sidestep is not None:
            self.sidestep.stepped(self.pos)
        return elapsed


class _Pyrvo:
    """pyrvo (RVO2) on ``spec`` with the Blocks example's time horizons, one timed step at a
    time (``do_step``: neighbours, ORCA, integration)."""

    def __init__(self, spec, time_horizon=5.0, time_horizon_obst=5.0):
        import pyrvo

        self.sim = pyrvo.RVOSimulator(
            spec.dt,
            spec.neighbor_distance,
            spec.max_neighbors,
            time_horizon,
            time_horizon_obst,
            spec.radius,
            spec.v_max,
        )
        self.ids = [self.sim.add_agent(tuple(map(float, p))) for p in spec.starts]
        for block in BLOCKS:
            self.sim.add_obstacle([tuple(map(float, v)) for v in block])
        self.sim.process_obstacles()
        self.pos = np.array(spec.starts, dtype=float)

    def step(self, pref):
        for i, v in zip(self.ids, pref, strict=True):
            self.sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
        t0 = time.perf_counter()
        self.sim.do_step()
        elapsed = time.perf_counter() - t0
        self.pos = np.array([self.sim.get_agent_position(i).to_tuple() for i in self.ids])
        return elapsed


def run_lockstep(spec, with_pyrvo):
    """Both simulators step by step in turn (so that the load of a shared machine falls on
    both alike), each until its robots have all arrived or the step cap. Returns, per
    simulator, its trajectory ``(steps + 1, n, 2)`` and median step time in ms (first step
    excluded)."""
    sims = {"swarmcov HRVO": _Ours(spec)}
    if with_pyrvo:
        sims["pyrvo ORCA"] = _Pyrvo(spec)
    frames = {k: [s.pos] for k, s in sims.items()}
    times = {k: [] for k in sims}
    running = set(sims)
    goal_r2 = spec.goal_radius**2
    for _ in range(spec.max_steps):
        for name in list(running):
            sim = sims[name]
            times[name].append(sim.step(preferred_velocities(spec, sim.pos)))
            frames[name].append(sim.pos)
            if np.all(np.sum((sim.pos - spec.goals) ** 2, axis=1) <= goal_r2):
                running.discard(name)
        if not running:
            break
    return {k: (np.stack(frames[k]), float(np.median(times[k][1:]) * 1e3)) for k in sims}


def _min_pair_clearance(spec, positions):
    return min(float(_nearest(q).min()) for q in positions) - 2 * spec.radius


def blocks_table(with_pyrvo, rec, repeats=3):
    """The Blocks table from ``repeats`` lockstep runs: each side's step time is the median of
    its per-run medians (the runs are identical but for the timings: checked)."""
    spec = blocks_spec()
    per_run = [run_lockstep(spec, with_pyrvo) for _ in range(repeats)]
    runs = per_run[0]
    for k, other in enumerate(per_run):
        for name, (traj, _) in runs.items():
            if k and not np.array_equal(other[name][0], traj):
                raise RuntimeError(f"{name}: run {k + 1} differs from run 1 (not reproducible)")
        if with_pyrvo:
            ours = other["swarmcov HRVO"][1]
            theirs = other["pyrvo ORCA"][1]
            print(f"run {k + 1}: swarmcov {ours:.3f} ms/step, pyrvo {theirs:.3f}, ratio", end=" ")
            print(f"{ours / theirs:.2f}")
    rec.table(
        "runs",
        [{name: run[name][1] for name in runs} | {"run": k + 1} for k, run in enumerate(per_run)],
    )
    ms_of = {name: float(np.median([run[name][1] for run in per_run])) for name in runs}
    rows = [
        (
            name,
            ms_of[name],
            _arrived_count(spec, traj[-1]),
            _min_pair_clearance(spec, traj),
            obstacle_clearance(spec, traj),
            len(traj) - 1,
            stalled_steps(spec, traj),
        )
        for name, (traj, _) in runs.items()
    ]
    head = (
        f"{'blocks (100 robots)':<20} | {'ms/step':>7} | {'arrived':>7} | {'robot clr':>9} "
        f"{'obst clr':>9} | {'steps':>5} | {'stalled':>7}"
    )
    print(head)
    print("-" * len(head))
    for name, ms, arrived, rr, ob, steps, stalled in rows:
        print(
            f"{name:<20} | {ms:>7.3f} | {arrived:>3}/{spec.robots:<3} | {rr:>9.2g} {ob:>9.2g} | "
            f"{steps:>5} | {stalled:>7}"
        )
    print(
        "arrived = within 20 of the goal at the end (RVO2's test); clr = min over the run of "
        "|p_i - p_j| - 2 r and of the distance to the blocks - r (negative: overlap); stalled = "
        f"robot-steps alone and still, short of the goal; ms/step = median over {repeats} runs of "
        "each run's median step time"
    )
    keys = ("simulator", "ms_per_step", "arrived", "robot_clearance", "obstacle_clearance",
            "steps", "stalled")  # fmt: skip
    rec.table("blocks", [dict(zip(keys, row, strict=True)) for row in rows])
    rec.value("robots", spec.robots)
    rec.value("repeats", repeats)
    if with_pyrvo:
        ratio = rows[0][1] / rows[1][1]
        met = (
            ratio <= 1.5
            and rows[0][2] == spec.robots
            and rows[0][3] >= -CLEARANCE_TOL
            and rows[0][4] >= -CLEARANCE_TOL
        )
        line = (
            f"target <= 1.5x pyrvo, all arrived, no overlap: {'met' if met else 'not met'} "
            f"(ratio {ratio:.2f})"
        )
        print(line)
        rec.value("ratio", ratio)
        rec.target(line, met)


def _arrived_count(spec, positions):
    diff = positions - spec.goals
    return int(np.count_nonzero(np.einsum("ij,ij->i", diff, diff) <= spec.goal_radius**2))


def _arrived_fraction(spec, positions):
    diff = positions - spec.goals
    return float(np.mean(np.einsum("ij,ij->i", diff, diff) <= spec.goal_radius**2))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=("circle", "blocks"), default="circle")
    parser.add_argument("--sizes", type=int, nargs="*", default=[], help="extra robot counts")
    parser.add_argument("--no-pyrvo", action="store_true", help="time swarmcov only")
    parser.add_argument(
        "--repeats", type=int, default=3,
        help="lockstep runs of --scenario blocks (step time: median of the runs' medians)",
    )  # fmt: skip
    parser.add_argument("--only", action="store_true", help="only the --sizes, not 8..250")
    parser.add_argument(
        "--max-steps", type=int, default=None,
        help="cap the steps of every run (per-step time at large N; arrival is then partial)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats: must be at least 1, got {args.repeats}")
    if args.scenario == "blocks":
        rec = Results("bench_navigation-blocks", packages=("pyrvo", "shapely"))
        with threadpool_limits(limits=1):
            blocks_table(not args.no_pyrvo, rec, args.repeats)
        rec.save()
        return
    rec = Results("bench_navigation", packages=("pyrvo",))
    base = [] if args.only else list(DEFAULT_SIZES)
    sizes = base + [s for s in args.sizes if s not in base]
    with threadpool_limits(limits=1):  # one BLAS thread for both sides
        rows = [_row(n, not args.no_pyrvo, args.max_steps) for n in sizes]
    head = (
        f"{'N':>5} | {'ours ms':>8} {'pyrvo ms':>8} {'ratio':>5} | {'ours arr':>8} "
        f"{'ours clr':>9} | {'pyrvo arr':>9} {'pyrvo clr':>9} | {'steps':>5} {'pyrvo st':>8} | "
        f"{'us/(N lnN)':>10}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['n']:>5} | {r['ours_ms']:>8.3f} {_fmt(r['pyrvo_ms'], '8.3f')} "
            f"{_fmt(r['ratio'], '5.2f')} | {r['ours_arrived']:>8.3f} {r['ours_clr']:>9.2g} | "
            f"{_fmt(r['pyrvo_arrived'], '9.3f')} {_fmt(r['pyrvo_clr'], '9.2g')} | "
            f"{r['steps']:>5} {_fmt(r['pyrvo_steps'], '8d')} | {r['per_nlogn_us']:>10.4f}"
        )
    print(
        "arr = fraction arrived at the end (1.000: all); clr = min |p_i - p_j| - 2 r over the "
        "run (negative: overlap); us/(N lnN) = ours per step in microseconds / (N ln N)"
    )
    for r in rows:
        notes = []
        if r["pyrvo_clr"] is not None and r["pyrvo_clr"] < 0:
            notes.append("pyrvo overlaps")
        if r["pyrvo_arrived"] is not None and r["pyrvo_arrived"] < 1:
            notes.append("pyrvo deadlocks / hits the step cap")
        if r["ours_arrived"] < 1:
            notes.append("ours hits the step cap")
        if notes:
            print(f"N={r['n']}: {', '.join(notes)}")
    rec.table("circle", rows)
    target = next((r for r in rows if r["n"] == 250), None)
    if target is not None and target["ratio"] is not None:
        met = (
            target["ratio"] <= 2.0
            and target["ours_arrived"] == 1.0
            and target["ours_clr"] >= -CLEARANCE_TOL
        )
        line = (
            f"target N=250 <= 2x pyrvo: {'met' if met else 'not met'} "
            f"(ratio {target['ratio']:.2f}, all arrived {target['ours_arrived'] == 1.0}, "
            f"min clearance {target['ours_clr']:.2g})"
        )
        print(line)
        rec.target(line, met)
    rec.save()


def _fmt(x, spec):
    width = int(spec.split(".")[0].rstrip("df"))
    return f"{'-':>{width}}" if x is None else f"{x:>{spec}}"


def _row(n, with_pyrvo, max_steps=None):
    spec = circle_spec(robots=n)
    if max_steps is not None:
        spec = dataclasses.replace(spec, max_steps=max_steps)
    ours = simulate(spec)
    row = {
        "n": n,
        "ours_ms": ours.median_step_ms,
        "ours_arrived": _arrived_fraction(spec, ours.positions[-1]),
        "ours_clr": ours.min_robot_clearance,
        "steps": ours.steps,
        "per_nlogn_us": ours.median_step_ms * 1e3 / (n * math.log(n)),
        "pyrvo_ms": None,
        "ratio": None,
        "pyrvo_arrived": None,
        "pyrvo_clr": None,
        "pyrvo_steps": None,
    }
    if with_pyrvo:
        ref = run_pyrvo(spec)
        row.update(
            pyrvo_ms=ref["median_step_ms"],
            ratio=ours.median_step_ms / ref["median_step_ms"],
            pyrvo_arrived=ref["arrived_fraction"],
            pyrvo_clr=ref["min_clearance"],
            pyrvo_steps=ref["steps"],
        )
    print(f"N={n} done: {row}", file=sys.stderr, flush=True)
    return row


if __name__ == "__main__":
    simulate(circle_spec(robots=4, circle_radius=10.0))  # compile the kernels first
    main()
