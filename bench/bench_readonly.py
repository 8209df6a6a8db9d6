"""What the read-only copies of the mission's arrays cost: ``Mission.state`` and a controller's
observation hand out copies that cannot be made writable again (``swarmcov.mission.state
.readonly``) instead of read-only views, which ``flags.writeable = True`` re-enabled.

For each world, a mission is stepped ``--iterations`` times, then, in the same run, the arrays
of one ``Mission.state`` and of one observation (positions, grids, labels, the measurements so
far, ...) are handed out both ways, alternating, ``--repeats`` times each: the view (the
baseline, the former ``readonly``) and the copy (the current one). Prints the median time of
each, their ratio, and the copy's time against the median wall time of one ``Mission.step`` of
the same mission (the share of a decision step the copies add: the mission hands out one
observation and the environments read one state per step).

    python bench/bench_readonly.py [--iterations 20] [--repeats 200]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _results import Results

import swarmcov
from swarmcov.mission import Mission
from swarmcov.mission.state import readonly

WORLDS = {
    "scenario1": [],
    "office": [],
    "office, 32 robots, footprint sensor": [
        "robots.count=32",
        "sensing.kind=footprint",
        "sensing.size=1.0",
        "sensing.every_steps=5",
    ],
}


def _view(a: np.ndarray) -> np.ndarray:
    """The former readonly: a read-only view, which numpy lets be made writable again."""
    v = np.asarray(a).view()
    v.flags.writeable = False
    return v


def _handed_out(m: Mission) -> list[np.ndarray]:
    """The arrays of one Mission.state and of one observation."""
    s = m._state
    state = [s.positions, s.velocities, s.mean, s.variance, s.labels, s.generators]
    state += [s.centroids, s.raw_centroids, s.moved, s.goals, s.explore, s.arrived, *s.routes]
    observation = [s.positions, s.mean, s.variance, s.mean, s.labels, s.centroids]
    observation += [s.raw_centroids, m.space.reachable, m.space.components, s.arrived]
    observation += [s.explore, m.truth, m.recorder.measurements]
    return state + observation


def _time(fn, arrays: list[np.ndarray]) -> float:
    t0 = time.perf_counter()
    for a in arrays:
        fn(a)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    rec = Results("bench_readonly")
    rows = []
    print(f"{'world':38} {'MB':>7} {'view us':>8} {'copy us':>8} {'ratio':>6} "
          f"{'step ms':>8} {'copy/step':>9}")  # fmt: skip
    for name, sets in WORLDS.items():
        preset = "office" if name.startswith("office") else name
        config = swarmcov.apply_overrides(swarmcov.load_scenario(preset), sets)
        m = Mission(config, seed=0)
        steps = []
        for _ in range(args.iterations):
            if m.done:
                break
            t0 = time.perf_counter()
            m.step()
            steps.append(time.perf_counter() - t0)
        arrays = _handed_out(m)
        views, copies = [], []
        for k in range(args.repeats):  # alternate, each going first in turn
            pair = [(views, _view), (copies, readonly)]
            for out, fn in pair if k % 2 == 0 else pair[::-1]:
                out.append(_time(fn, arrays))
        view, copy = statistics.median(views), statistics.median(copies)
        step = statistics.median(steps)
        row = {
            "world": name,
            "iterations": len(steps),
            "megabytes": sum(a.nbytes for a in arrays) / 1e6,
            "view_us": view * 1e6,
            "copy_us": copy * 1e6,
            "ratio": copy / view,
            "step_ms": step * 1e3,
            "copy_share_of_step": copy / step,
        }
        rows.append(row)
        share = row["copy_share_of_step"]
        print(f"{name:38} {row['megabytes']:7.3f} {row['view_us']:8.1f} {row['copy_us']:8.1f} "
              f"{row['ratio']:6.2f} {row['step_ms']:8.1f} {share:9.2%}")  # fmt: skip
    rec.table("handout", rows)
    rec.save()


if __name__ == "__main__":
    main()
