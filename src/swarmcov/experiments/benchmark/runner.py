"""Running a benchmark: its runs through the sweep engine, then the tables and the report.

Layout of a benchmark directory::

    DIR/benchmark.json     what was benchmarked (worlds, controllers, seeds, marks)
    DIR/worlds/<label>/    each random world's folder (swarmcov world random's files)
    DIR/sweep/             the sweep directory of the runs (runs/<run_id>/, sweep.json, ...)
    DIR/results.parquet    one row per run (analysis.RESULT_COLUMNS and the cost_t<mark> columns)
    DIR/curves.parquet     normalised cost against mission time, long format
    DIR/report.md          figures, ranking, paired comparisons, wall times
    DIR/report.html        the same, figures embedded
    DIR/figures/<world>.png

The runs are those of :func:`swarmcov.experiments.sweep.run_sweep`, so a benchmark is resumable
(running it again computes only the runs not done, and rebuilds the tables and the report) and
fault tolerant (a failed run is a row with its error; a lost worker's run is resubmitted).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...extras import require
from ...io import atomic_output_file, output_target, write_json
from ..sweep import SweepOutcome, run_sweep
from ..sweep.runner import check_same_sweep, check_scheduler_address
from .analysis import collect
from .render import render_report
from .spec import Benchmark
from .worlds import WORLDS_DIR

__all__ = ["BenchmarkOutcome", "run_benchmark", "write_parquet"]

MANIFEST = "benchmark.json"
SWEEP_DIR = "sweep"


@dataclass(frozen=True)
class BenchmarkOutcome:
    """The sweep's counts, the benchmark directory and the tables written."""

    sweep: SweepOutcome
    directory: Path
    results: Any  # pandas.DataFrame
    curves: Any  # pandas.DataFrame


def _prepare(out: Path) -> None:
    output_target(out)  # a link to a directory is followed, a dangling one refused
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST).is_file():
        raise ConfigError(
            f"--out: {out} is not empty and is not a benchmark directory; choose a new directory"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {out}: {exc.strerror}") from None


def write_parquet(frame, path: Path) -> Path:
    """Write ``frame`` to ``path`` as Parquet, atomically."""
    with atomic_output_file(path) as tmp:
        frame.to_parquet(tmp, index=False)
    return path


def run_benchmark(
    bench: Benchmark,
    out: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 3,
    progress: Callable[[int, int, int], None] | None = None,
) -> BenchmarkOutcome:
    """Run every run of ``bench`` not yet done in ``out`` and write its tables and report.

    ``workers``, ``scheduler``, ``retries`` and ``progress`` are those of
    :func:`~swarmcov.experiments.sweep.run_sweep` (no per-run snapshot is drawn). Ctrl-C stops
    the runs (finished ones are kept) and propagates before the report is written. Needs the
    ``sweep`` extra.
    """
    require("sweep", "swarmcov benchmark")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    directory = Path(out)
    created = not directory.exists()
    _prepare(directory)
    if bench.random_worlds:
        bench = bench.with_world_root(directory / WORLDS_DIR)
    try:
        check_same_sweep(directory / SWEEP_DIR, bench.sweep())  # before benchmark.json is
        write_json(directory / MANIFEST, bench.manifest())  # replaced by another's
        bench.write_worlds()
        outcome = run_sweep(
            bench.sweep(),
            directory / SWEEP_DIR,
            workers=workers,
            scheduler=scheduler,
            retries=retries,
            snapshot=False,
            progress=progress,
        )
    except ConfigError:
        if created:
            import shutil

            shutil.rmtree(directory, ignore_errors=True)
        raise
    # the runs' tables on this machine's cores (the workers may be a remote cluster's)
    local = workers if workers is not None and scheduler is None else (os.cpu_count() or 1)
    results, curves = collect(
        bench, directory / SWEEP_DIR / "runs", outcome.records, processes=max(1, local)
    )
    write_parquet(results, directory / "results.parquet")
    write_parquet(curves, directory / "curves.parquet")
    render_report(bench, results, curves, directory)
    return BenchmarkOutcome(sweep=outcome, directory=directory, results=results, curves=curves)
