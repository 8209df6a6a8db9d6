"""Obstacle geometry: the compiled pass over the edges against shapely alone, in one run.

Two queries of a mission among polygons, timed both ways on the same inputs:

- line of sight (``ObstacleSet.shapes_clear``: the route advance asks it every navigation
  step, the planner for its shortcuts) for batches of 1, 16 and 1000 random segments of about
  a robot's step to a few metres, margin 0.2;
- the least clearance of each step (``World.least_clearance``: the recorder asks it for every
  iteration's steps) for 100 steps of 16 robots.

"compiled" is the code as it runs (the pass decides what is clear of the threshold by more
than its tolerance, shapely the rest); "shapely" is ``ObstacleSet._shapes_clear_exact`` and
``World.clearance`` followed by the row minima, the code before the pass. The answers must be
equal (checked: a difference raises). Worlds: the ``office`` preset's map (64 edges) and grids
of square pillars with 256 to 16384 edges. Above ``_SIGHT_EDGES`` (line of sight) and
``_CLEARANCE_EDGES`` (clearance) the geometry uses shapely alone; rows marked "forced" time the
pass there anyway, to show where it stops paying. Median of ``--repeats`` timings (default 7)
of each.

Usage::

    python bench/bench_geometry.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _results import Results

import swarmcov
from swarmcov.world import World
from swarmcov.world import shapes as shapes_module

MARGIN = 0.2


def _median_s(fn, repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def _pillars(side: int) -> World:
    """A 20 x 20 m square with side x side square pillars (4 edges each), 0.4 of their spacing
    wide."""
    step = 20.0 / side
    h = 0.2 * step
    centres = [(step * (i + 0.5), step * (j + 0.5)) for i in range(side) for j in range(side)]
    rects = [[x - h, y - h, x + h, y + h] for x, y in centres]
    return World(domain=(0.0, 20.0, 0.0, 20.0), spacing=0.25, rectangles=rects)


def _worlds() -> list[tuple[str, World]]:
    office = World.from_config(swarmcov.load_scenario("office").world)
    return [("office", office)] + [(f"pillars {s}x{s}", _pillars(s)) for s in (8, 16, 32, 64)]


def _segments(world: World, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    xmin, xmax, ymin, ymax = world.domain
    a = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    length = rng.choice([0.05, 0.5, 3.0], n)[:, None]
    angle = rng.uniform(0.0, 2 * np.pi, n)
    return a, a + length * np.column_stack([np.cos(angle), np.sin(angle)])


def _rows(name: str, world: World, rng: np.random.Generator, repeats: int) -> list[tuple]:
    """(query, forced, compiled seconds, shapely seconds) of each query on ``world``."""
    shapes = world.obstacle_set
    edges = len(shapes.edges)
    saved = shapes_module._SIGHT_EDGES, shapes_module._CLEARANCE_EDGES
    forced = (edges > saved[0], edges > saved[1])
    shapes_module._SIGHT_EDGES = shapes_module._CLEARANCE_EDGES = edges
    try:
        rows = []
        thr = MARGIN - shapes_module.GEOM_TOL * MARGIN
        for n in (1, 16, 1000):
            a, b = _segments(world, n, rng)
            got = shapes.shapes_clear(a, b, MARGIN)
            if not np.array_equal(got, shapes._shapes_clear_exact(a, b, thr)):
                raise SystemExit(f"{name}: line of sight differs from shapely's")
            fast = _median_s(lambda a=a, b=b: shapes.shapes_clear(a, b, MARGIN), repeats)
            slow = _median_s(lambda a=a, b=b: shapes._shapes_clear_exact(a, b, thr), repeats)
            rows.append((f"line of sight, {n} segs", forced[0], fast, slow))
        xmin, xmax, ymin, ymax = world.domain
        steps = np.stack(
            [rng.uniform(xmin, xmax, (100, 16)), rng.uniform(ymin, ymax, (100, 16))], axis=2
        )

        def exact() -> np.ndarray:
            return world.clearance(steps.reshape(-1, 2), 0.15).reshape(100, 16).min(axis=1)

        if not np.array_equal(world.least_clearance(steps, 0.15), exact()):
            raise SystemExit(f"{name}: least clearance differs from shapely's")
        fast = _median_s(lambda: world.least_clearance(steps, 0.15), repeats)
        rows.append(("least clearance, 100x16", forced[1], fast, _median_s(exact, repeats)))
    finally:
        shapes_module._SIGHT_EDGES, shapes_module._CLEARANCE_EDGES = saved
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7, choices=range(1, 1001), metavar="K")
    args = p.parse_args()
    rec = Results("bench_geometry", packages=("shapely",))
    rng = np.random.default_rng(0)
    table = []
    head = (
        f"{'world':<14} {'edges':>5} {'query':<24} {'forced':>6} {'compiled_us':>11} "
        f"{'shapely_us':>10} {'ratio':>6}"
    )
    print(head)
    for name, world in _worlds():
        edges = len(world.obstacle_set.edges)
        rows = _rows(name, world, rng, args.repeats)
        for query, was_forced, fast, slow in rows:
            table.append(
                {"world": name, "edges": edges, "query": query, "forced": was_forced,
                 "compiled_us": fast * 1e6, "shapely_us": slow * 1e6, "ratio": fast / slow}
            )  # fmt: skip
            print(
                f"{name:<14} {edges:>5} {query:<24} {'yes' if was_forced else '':>6} "
                f"{fast * 1e6:>11.1f} {slow * 1e6:>10.1f} {fast / slow:>6.2f}"
            )
    print(
        f"(the pass is used up to {shapes_module._SIGHT_EDGES} edges for line of sight and "
        f"{shapes_module._CLEARANCE_EDGES} for clearance; shapely alone above)"
    )
    rec.table("queries", table)
    rec.value("repeats", args.repeats)
    rec.value("sight_edges", shapes_module._SIGHT_EDGES)
    rec.value("clearance_edges", shapes_module._CLEARANCE_EDGES)
    rec.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
