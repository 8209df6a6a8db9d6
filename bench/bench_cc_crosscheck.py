"""The cc32 worlds against CoverageControl: swarmcov's clairvoyant scored by CoverageControl's
objective, and CoverageControl's own ClairvoyantCVT on the same worlds and starts.

    /work/venv/bin/python bench/bench_cc_crosscheck.py [--benchmark DIR] [--worlds 10] [--csv F]

With ``--benchmark DIR`` (``swarmcov benchmark cc32 --out DIR``, finished or not) the
finished runs of the preset's ``clairvoyant`` (the oracle, its ``restarts``) are read from it,
and those of ``clairvoyant-online`` (``restarts = 0`` deciding every step, CoverageControl's
``ClairvoyantCVT`` like for like) and ``clairvoyant-online-20`` (the same deciding every 20
steps) for the ``online`` columns; otherwise the three clairvoyants of the ``cc32`` preset
are run on the first ``--worlds`` worlds into ``--out`` (default: a temporary directory) on
``--workers`` workers. ``--csv F`` also writes the table to ``F`` (one row per world, the
columns below under the names of ``bench/results/bench_cc_crosscheck.json``).
For each world, with CoverageControl's core (``coverage_control._core``, its 1 m world map):

- ``start``: ``CoverageSystem::GetObjectiveValue()`` at the start positions;
- ``swarmcov``: the objective at swarmcov's clairvoyant positions at 600 s, over ``start``;
- ``CC``: the objective after 600 steps (dt 1 s) of CoverageControl's ``ClairvoyantCVT`` from
  the same start, over ``start``;
- ``online``: the objective at the final positions of swarmcov's ``clairvoyant-online`` run of
  the world (plain online Lloyd on the truth, deciding every step as ``ClairvoyantCVT``), over
  ``start`` (``-`` when there is none); ``on-20``: the same for ``clairvoyant-online-20``
  (deciding every ``--hold`` steps);
- ``ratio``: swarmcov / CC (target <= 1.10), ``on/CC``: online / CC (the like-for-like
  comparison), and both end positions' cost by swarmcov's own measure (8 m cells,
  ``swarmcov.partition.coverage_cost``) over its start value;
- ``CC-h20``: ClairvoyantCVT's goals held 20 steps (``--hold``), as swarmcov's ``replan``
  strategy decides every 20 steps: a diagnostic of how much of a gap is the decision rate;
- ``L30`` and ``Lfix``: Lloyd's algorithm on swarmcov's grid of the truth, without navigation,
  from the start positions, after 30 iterations (the clairvoyant's decisions in 600 s) and at
  its fixed point (``--lloyd`` iterations at most), by swarmcov's measure: where the
  clairvoyant's descent leads;
- ``NO``: the objective at CoverageControl's ``NearOptimalCVT`` goals (Lloyd offline from 10
  random starts, its defaults), over ``start``, and ``R``: the objective at the goals swarmcov's
  clairvoyant computes with ``restarts = --restarts`` (10) at its first decision, over
  ``start`` (both oracles' target configurations, no navigation; ``NO``'s starts are not
  seeded, so it varies from call to call).

Exit status 0 when every ratio is within the target.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from _results import Results

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

TARGET = 1.10


def clairvoyant_runs(
    directory: Path, restarts: int, every: int | None = None
) -> list[tuple[str, Path, Path]]:
    """``(world, run directory, world folder)`` of the finished clairvoyant runs with
    ``restarts`` of random worlds in a benchmark directory (read from the runs' ``config.toml``,
    so a benchmark still running will do), sorted by world; with ``every``, only those
    deciding every ``every`` steps (``mission.replan_every_steps`` under strategy replan)."""
    from swarmcov.config import read_toml
    from swarmcov.mission.replan import DEFAULT_STEPS as DEFAULT

    out = []
    for run_dir in sorted((directory / "sweep" / "runs").iterdir()):
        if not (run_dir / "summary.json").is_file():
            continue
        config = read_toml(run_dir / "config.toml")
        if (
            config.controller.name == "clairvoyant"
            and config.controller.params.get("restarts", 0) == restarts
            and config.field.kind == "coverage_control"
            and (every is None or config.mission.params.get("replan_every_steps", DEFAULT) == every)
        ):
            folder = Path(str(config.field.file)).parent
            out.append((folder.name, run_dir, folder))
    return sorted(out, key=lambda r: (len(r[0]), r[0]))


def _f(value: float | None, width: int, digits: int) -> str:
    return f"{'-':>{width}s}" if value is None else f"{value:{width}.{digits}f}"


def write_csv(path: Path, rows: list[dict]) -> None:
    """The table's rows as CSV (columns in the rows' order, floats as Python prints them,
    an empty field for a missing value), written atomically."""
    import csv
    import io

    from swarmcov.io import write_text_atomic

    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, out.getvalue())


def restart_goals(run, start, restarts: int):
    """The goals ``(n, 2)`` of ``clairvoyant`` with ``restarts`` at the first decision of the
    run's world from ``start (n, 2)``, its starts drawn from a generator seeded with the run's
    seed (not the mission's generator at that point, so not necessarily the mission's goals)."""
    import numpy as np

    from swarmcov.controllers import Clairvoyant
    from swarmcov.controllers.base import Observation
    from swarmcov.partition import voronoi
    from swarmcov.planning import GridPlanner

    c, world = run.config, run.world
    planner = GridPlanner(world, c.robots.radius, c.robots.clearance)
    truth = np.asarray(run.true_field, dtype=float)
    n = len(start)
    o = Observation(
        world=world,
        radius=c.robots.radius,
        clearance=c.robots.clearance,
        iteration=1,
        positions=np.asarray(start, dtype=float),
        mean=truth,
        variance=np.zeros_like(truth),
        density=np.clip(truth, 0.0, None),
        labels=voronoi(world, start),
        centroids=np.asarray(start, dtype=float),
        raw_centroids=np.asarray(start, dtype=float),
        reachable=planner.reachable,
        components=planner.labels,
        robot_components=planner.components_of(start),
        arrived=np.ones(n, dtype=bool),
        explore=np.zeros(n, dtype=bool),
        keep_decisions=False,
        truth=truth,
    )
    controller = Clairvoyant(
        restarts, distance=c.partition.distance, geodesic=planner.geodesic_to_cells
    )
    return controller.decide(o, np.random.default_rng(run.seed)).goals


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--benchmark", type=Path, help="a finished cc32 benchmark directory")
    p.add_argument("--worlds", type=int, default=10, help="worlds of cc32 to run (10)")
    p.add_argument("--out", type=Path, help="where to run the clairvoyant (default: temporary)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--steps", type=int, default=600, help="CoverageControl steps of 1 s (600)")
    p.add_argument("--hold", type=int, default=20, help="steps the CC-h column holds goals (20)")
    p.add_argument("--lloyd", type=int, default=300, help="Lloyd iterations at most (300)")
    p.add_argument("--restarts", type=int, default=10, help="restarts of the R column (10)")
    p.add_argument("--csv", type=Path, help="also write the table to this CSV file")
    args = p.parse_args()
    rec = Results("bench_cc_crosscheck", packages=("coverage-control",))

    from swarmcov.experiments.benchmark import load_benchmark, run_benchmark
    from swarmcov.experiments.benchmark.crosscheck import (
        cc_clairvoyant,
        cc_near_optimal,
        cc_objective,
        load_core,
    )
    from swarmcov.field.coverage_control import read_positions
    from swarmcov.partition import coverage_cost, mass_centroid, voronoi
    from swarmcov.record import load_run

    core = load_core()
    if core is None:
        raise SystemExit("coverage-control's core is not importable here (pip install it)")
    with tempfile.TemporaryDirectory() as tmp:
        directory = args.benchmark
        preset = load_benchmark("cc32")
        if directory is None:
            bench = preset
            labels = ("clairvoyant", "clairvoyant-online", "clairvoyant-online-20")
            clair = tuple(c for c in bench.controllers if c.label in labels)
            bench = replace(bench, worlds=bench.worlds[: args.worlds], controllers=clair)
            directory = args.out if args.out is not None else Path(tmp) / "cc32-clairvoyant"
            t0 = time.perf_counter()
            run_benchmark(bench, directory, workers=args.workers)
            print(f"swarmcov clairvoyant: {time.perf_counter() - t0:.0f} s -> {directory}")
        oracle = dict(next(c for c in preset.controllers if c.label == "clairvoyant").params)
        runs = clairvoyant_runs(directory, int(oracle.get("restarts", 0)))[: args.worlds]
        online = {w: r for w, r, _ in clairvoyant_runs(directory, 0, every=1)}
        online20 = {w: r for w, r, _ in clairvoyant_runs(directory, 0, every=args.hold)}
        if not runs:
            raise SystemExit(f"{directory}: no finished clairvoyant run of a random world")
        print(
            f"{'world':8s} {'start (CC)':>12s} {'swarmcov':>9s} {'online':>7s} "
            f"{f'on-{args.hold}':>7s} {'CC':>9s} {'ratio':>7s} {'on/CC':>7s} "
            f"{'swarmcov*':>9s} {'CC*':>9s} {f'CC-h{args.hold}':>8s} {'L30*':>7s} {'Lfix*':>7s} "
            f"{'CC s':>6s} {'NO':>7s} {'R':>7s}"
        )
        ratios = []
        table = []
        for label, run_dir, folder in runs:
            run = load_run(run_dir)
            start, final = run.positions[0], run.positions[-1]
            if not (read_positions(folder / "world.pos") == start).all():
                raise SystemExit(f"{label}: the run's start is not the folder's world.pos")
            c0 = cc_objective(core, folder, start)
            ours = cc_objective(core, folder, final) / c0
            plain, plain20 = None, None
            if label in online:
                end = load_run(online[label]).positions[-1]
                plain = cc_objective(core, folder, end) / c0
            if label in online20:
                end = load_run(online20[label]).positions[-1]
                plain20 = cc_objective(core, folder, end) / c0
            t0 = time.perf_counter()
            cc_final = cc_clairvoyant(core, folder, args.steps)
            cc_time = time.perf_counter() - t0
            theirs = cc_objective(core, folder, cc_final) / c0
            held = cc_objective(core, folder, cc_clairvoyant(core, folder, args.steps, args.hold))
            s0 = coverage_cost(run.world, start, run.true_field)
            ours_sw = coverage_cost(run.world, final, run.true_field) / s0
            theirs_sw = coverage_cost(run.world, cc_final, run.true_field) / s0
            ratios.append(ours / theirs)
            lloyd, p = [], start
            for _ in range(args.lloyd):  # Lloyd on the truth from the start, no navigation
                _, q = mass_centroid(run.world, voronoi(run.world, p), run.true_field, len(p), p)
                done, p = bool(abs(q - p).max() < 1e-6), q
                lloyd.append(coverage_cost(run.world, p, run.true_field) / s0)
                if done:
                    break
            near = cc_objective(core, folder, cc_near_optimal(core, folder)) / c0
            restarts = cc_objective(core, folder, restart_goals(run, start, args.restarts)) / c0
            table.append(
                {"world": label, "start_cc": c0, "swarmcov": ours, "online": plain,
                 f"online_{args.hold}": plain20, "cc": theirs, "ratio": ours / theirs,
                 "online_ratio": None if plain is None else plain / theirs,
                 "swarmcov_own": ours_sw, "cc_own": theirs_sw,
                 f"cc_h{args.hold}": held / c0, "lloyd30_own": lloyd[min(29, len(lloyd) - 1)],
                 "lloyd_fixed_own": lloyd[-1], "cc_s": cc_time, "near_optimal": near,
                 "restarts": restarts}
            )  # fmt: skip
            print(
                f"{label:8s} {c0:12.4e} {ours:9.4f} {_f(plain, 7, 4)} {_f(plain20, 7, 4)} "
                f"{theirs:9.4f} {ours / theirs:7.3f} "
                f"{_f(None if plain is None else plain / theirs, 7, 3)} "
                f"{ours_sw:9.4f} {theirs_sw:9.4f} {held / c0:8.4f} "
                f"{lloyd[min(29, len(lloyd) - 1)]:7.4f} {lloyd[-1]:7.4f} {cc_time:6.1f} "
                f"{near:7.4f} {restarts:7.4f}"
            )
    worst = max(ratios)
    verdict = "met" if worst <= TARGET else "not met"
    line = (
        f"* swarmcov's own cost (8 m cells); ratio mean {sum(ratios) / len(ratios):.3f}, "
        f"max {worst:.3f}, target <= {TARGET:.2f}: {verdict}"
    )
    print(line)
    rec.table("worlds", table)
    rec.value("steps", args.steps)
    rec.value("hold", args.hold)
    rec.value("restarts", args.restarts)
    rec.target(line.lstrip("* "), worst <= TARGET)
    rec.save()
    if args.csv is not None:
        write_csv(args.csv, table)
        print(f"table -> {args.csv}")
    return 0 if worst <= TARGET else 1


if __name__ == "__main__":
    raise SystemExit(main())
