"""What the reproduction runs: its sweep files (the paper's three scenarios, Scenario 3 with the
paper's infinite obstacle horizon, and the paper's unstated choices varied), one Dask cluster for
all of them (warmed up), and :func:`reproduce`, which runs the sweeps and writes Table 2, the
figures and the report (:mod:`.analysis`, :mod:`.render`)."""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...extras import require
from ...io import write_text_atomic

__all__ = [
    "ROBOTS",
    "SCENARIOS",
    "HORIZON_SWEEP",
    "VARIANTS",
    "VARIANT_ROBOTS",
    "VARIANT_SEEDS",
    "SWEEPS",
    "QUICK_SET",
    "sweep_texts",
    "reproduce",
    "ReproduceOutcome",
]

#: Swarm sizes of Scenarios 2 and 3.
ROBOTS = (3, 6, 9, 12, 16)
#: The paper's three scenarios.
SCENARIOS = ("scenario1", "scenario2", "scenario3")
#: Scenario 3 again with the paper's literal obstacle velocity obstacles (no time horizon).
HORIZON_SWEEP = "scenario3_horizon_inf"
#: The paper's unstated choices varied on Scenario 3 (``VARIANT_ROBOTS`` robots, strategies 1
#: and 2, the first ``VARIANT_SEEDS`` seeds): sweep name -> (``[set]``, ``[grid]``) beyond the
#: preset. ``variant_free_cells`` never meets its threshold, so it runs to the iteration cap and
#: the analysis finds when the max variance over all free cells (and over the reachable ones)
#: first fell below the preset's threshold (the mission is the same up to that point).
VARIANTS: dict[str, tuple[dict[str, Any], dict[str, list[Any]]]] = {
    "variant_exponential": ({"estimation.kernel": "exponential"}, {}),
    "variant_noise": ({}, {"field.noise_variance": [0.001, 0.1]}),
    "variant_free_cells": ({"var_threshold": 1e-9}, {}),
}
VARIANT_ROBOTS = 9
VARIANT_SEEDS = 5
#: Every sweep of the reproduction, in the order they run.
SWEEPS = (*SCENARIOS, HORIZON_SWEEP, *VARIANTS)
#: ``--quick``: few iterations and a short per-iteration timeout, for CI.
QUICK_SET = {"iterations": 3, "navigation.timeout": 2.0}
QUICK_SCENARIO3_CAP = 6


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v) if isinstance(v, float) else str(v)


def _toml_key(key: str) -> str:
    return f'"{key}"' if "." in key else key


def _plan(seeds: int) -> dict[str, tuple[str, int, dict[str, Any], dict[str, list[Any]]]]:
    """Every sweep: name -> (scenario, seeds, ``[set]``, ``[grid]``)."""
    both = {"robots": list(ROBOTS), "strategy": [1, 2]}
    plan = {
        "scenario1": ("scenario1", seeds, {}, {}),
        "scenario2": ("scenario2", seeds, {}, {"robots": list(ROBOTS)}),
        "scenario3": ("scenario3", seeds, {}, both),
        HORIZON_SWEEP: ("scenario3", seeds, {"navigation.obstacle_horizon_s": math.inf}, both),
    }
    for name, (fixed, grid) in VARIANTS.items():
        fixed = {"robots": VARIANT_ROBOTS, **fixed}
        plan[name] = ("scenario3", min(seeds, VARIANT_SEEDS), fixed, {**grid, "strategy": [1, 2]})
    return plan


def sweep_texts(seeds: int, quick: bool) -> dict[str, str]:
    """The sweep files (TOML text) of the reproduction, by name (:data:`SWEEPS`)."""
    out = {}
    for name, (scenario, k, fixed, grid) in _plan(seeds).items():
        fixed = dict(fixed)
        if quick:
            fixed.update(QUICK_SET)
            if scenario == "scenario3":
                fixed["iterations"] = QUICK_SCENARIO3_CAP
        lines = [f'scenario = "{scenario}"', f"seeds = {k}"]
        lines.append(f'description = "reproduction of the paper, {name}"')
        if fixed:
            lines.append("[set]")
            lines += [f'"{key}" = {_toml_value(v)}' for key, v in fixed.items()]
        if grid:
            lines.append("[grid]")
            lines += [f"{_toml_key(key)} = {_toml_value(v)}" for key, v in grid.items()]
        out[name] = "\n".join(lines) + "\n"
    return out


@contextlib.contextmanager
def _scheduler(workers: int | None, scheduler: str | None) -> Iterator[str]:
    """An address for every sweep: the given scheduler, or one local cluster for all of them
    (worker processes, and their compiled kernels, are reused across the sweeps)."""
    if scheduler is not None:
        yield scheduler
        return
    from ..sweep.runner import local_cluster

    with local_cluster(workers) as cluster:
        yield cluster.scheduler_address


def _warm_up() -> float:
    """Worker side: one tiny mission, so that compiling the navigation kernels is not counted in
    the first real run's wall time. Returns its own wall time."""
    from ...config import apply_overrides
    from ...mission import run
    from ...scenarios import load_scenario

    t0 = time.perf_counter()
    config = apply_overrides(
        load_scenario("scenario1"), ["robots=2", "iterations=1", "navigation.timeout=0.5"]
    )
    run(config, seed=0)
    return time.perf_counter() - t0


def _warm_workers(address: str) -> None:
    from ..sweep.runner import connect_scheduler

    client = connect_scheduler(address)
    try:
        client.run(_warm_up)
    finally:
        client.close()


def _prepare(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()}
        if entries and "sweeps" not in entries:
            raise ConfigError(
                f"--out: {out} is not empty and is not a reproduction directory; "
                "choose a new directory"
            )
    try:
        (out / "figures").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {out}: {exc.strerror}") from None


@dataclass(frozen=True)
class ReproduceOutcome:
    """What :func:`reproduce` did: the directory, the number of runs and of failed (or
    unfinished) runs, the wall time of the sweeps and Table 2 (a ``pandas.DataFrame`` with the
    columns :data:`~.analysis.TABLE2_COLUMNS`, one row per swarm size)."""

    directory: Path
    runs: int
    failed: int
    wall_time_s: float
    table2: Any  # pandas.DataFrame

    @property
    def report(self) -> Path:
        return self.directory / "report.md"


def _run_sweeps(
    dest: Path,
    sweeps: dict[str, Any],
    workers: int | None,
    scheduler: str | None,
    progress: Callable[[int, int], None] | None,
) -> int:
    """Run the sweeps one after the other on one cluster; returns the failed or pending runs."""
    from ..sweep import run_sweep

    total = sum(s.size for s in sweeps.values())
    offset = 0
    failed = 0
    with _scheduler(workers, scheduler) as address:
        _warm_workers(address)
        for name, sweep in sweeps.items():

            def report(done: int, _total: int, _failed: int, base: int = offset) -> None:
                if progress is not None:
                    progress(base + done, total)

            outcome = run_sweep(
                sweep, dest / "sweeps" / name, scheduler=address, snapshot=False, progress=report
            )
            offset += sweep.size
            failed += outcome.failed + outcome.pending
    return failed


def reproduce(
    out: str | os.PathLike[str],
    *,
    seeds: int = 10,
    workers: int | None = None,
    scheduler: str | None = None,
    quick: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ReproduceOutcome:
    """Run the sweeps (:data:`SWEEPS`) into ``out/sweeps`` and write the figures, Table 2 (and
    its infinite-horizon twin, the variants' table) and the report. ``progress(done, total)``
    counts runs over all sweeps. Needs the ``sweep`` extra."""
    require("sweep", "swarmcov reproduce")
    from ..sweep import parse_sweep
    from .analysis import collect_facts, load_runs, table2
    from .diagnostics import variant_frame
    from .render import html_page, markdown, write_figures

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ConfigError(f"--seeds: must be an integer >= 1, got {seeds!r}")
    if workers is not None and scheduler is not None:
        raise ConfigError("--workers: applies to a local cluster only, not with --scheduler")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {workers}")
    if scheduler is not None:
        from ..sweep.runner import check_scheduler_address

        check_scheduler_address(scheduler)
    if quick:
        seeds = 1
    dest = Path(out)
    sweeps = {
        name: parse_sweep(text, source=f"reproduce:{name}")
        for name, text in sweep_texts(seeds, quick).items()
    }
    _prepare(dest)
    total = sum(s.size for s in sweeps.values())
    t0 = time.perf_counter()
    failed = _run_sweeps(dest, sweeps, workers, scheduler, progress)
    wall = time.perf_counter() - t0
    results = {name: load_runs(dest / "sweeps" / name) for name in SWEEPS}
    for name in SCENARIOS:
        runs = results[name]
        if runs.ok().empty:
            raise ConfigError(f"reproduce: no {name} run finished; see {runs.directory}")
    figures = dest / "figures"
    write_figures(results, figures)
    table = table2(results["scenario3"])
    write_text_atomic(dest / "table2.csv", table.to_csv(index=False))
    facts = collect_facts(results, table)
    if facts["inf_ran"]:
        write_text_atomic(dest / "table2_horizon_inf.csv", facts["inf_table"].to_csv(index=False))
    if facts["variants"]["rows"]:
        frame = variant_frame(facts["variants"])
        write_text_atomic(dest / "variants.csv", frame.to_csv(index=False))
    meta = {"seeds": seeds, "quick": quick, "runs": total, "failed": failed, "wall_time_s": wall}
    md = markdown(meta, facts, table)
    write_text_atomic(dest / "report.md", md)
    write_text_atomic(dest / "report.html", html_page(md, figures))
    return ReproduceOutcome(dest, total, failed, wall, table)
