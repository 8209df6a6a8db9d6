"""A benchmark's tables: one row per run, cost curves, and the statistics over seeds.

Every quantity is computed from the run directories the sweep engine wrote. The coverage cost
is the true one, ``H(p) = sum_i sum_{c in V_i(p)} |c - p_i|^2 phi(c) dA``
(:func:`swarmcov.partition.coverage_cost`), at the robots' positions of the trajectory, divided
by its value at the start positions (time 0, before anybody moves), so every controller of a
world is divided by the same number. A mission that ended before a time (its time limit, its
variance threshold) keeps its last positions: the robots have stopped.

Statistics over seeds: means with the two-sided 95% Student-t interval of
:func:`swarmcov.experiments.stats.t_halfwidth` (NaN for fewer than 2 runs); paired comparisons
over the seeds both controllers finished, with the paired t-test and the Wilcoxon signed-rank
test of :mod:`scipy.stats`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ...partition import coverage_cost
from ...record import load_run, schema
from ..stats import t_halfwidth
from .spec import Benchmark

__all__ = [
    "CURVE_COLUMNS",
    "RESULT_COLUMNS",
    "collect",
    "mark_column",
    "paired_vs_best",
    "ranking",
    "summary_stats",
    "wall_times",
]

#: Columns of ``curves.parquet`` (long format, one row per run and time).
CURVE_COLUMNS = ("run_id", "world", "controller", "seed", "time_s", "cost")


def mark_column(mark: float) -> str:
    """Name of the column of the normalised cost at time ``mark``: ``cost_t15`` for 15 s."""
    return f"cost_t{mark:g}".replace(".", "_")


#: Leading columns of ``results.parquet``; the ``cost_t<mark>`` columns follow ``final_cost``.
RESULT_COLUMNS = (
    "run_id",
    "world",
    "controller",
    "seed",
    "status",
    "error",
    "final_cost",
    "final_rmse",
    "distance",
    "collisions",
    "stalled_steps",
    "wall_time_s",
    "mission_time_s",
    "iterations",
    "initial_cost_true",
    "final_cost_true",
)


def _positions_at(time: np.ndarray, positions: np.ndarray, t: float) -> np.ndarray:
    """Positions ``(n, 2)`` at the last recorded time ``<= t`` (the last ones after the end)."""
    k = int(np.searchsorted(time, t + 1e-9, side="right")) - 1
    return positions[min(max(k, 0), len(positions) - 1)]


def run_measures(directory: Path, bench: Benchmark) -> tuple[dict[str, Any], np.ndarray]:
    """The measured columns of one finished run and its normalised cost curve ``(times,)`` on
    ``0, curve_step, ..., horizon``."""
    result = load_run(directory)
    summary = json.loads((directory / schema.SUMMARY).read_text(encoding="utf-8"))
    world, truth = result.world, result.true_field
    positions, time = result.positions, result.time
    c0 = float(coverage_cost(world, positions[0], truth))
    scale = 1.0 / c0 if c0 > 0 else math.nan

    def cost(t: float) -> float:
        return float(coverage_cost(world, _positions_at(time, positions, t), truth)) * scale

    grid = curve_times(bench)
    curve = np.array([cost(t) for t in grid])
    final_true = float(result.metrics["cost_true"][-1])
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=2)  # (steps, n)
    stalled = summary.get("stalled_steps")
    row: dict[str, Any] = {
        "final_cost": final_true * scale,
        **{mark_column(m): cost(m) for m in bench.marks},
        "final_rmse": math.sqrt(max(float(result.metrics["mse"][-1]), 0.0)),
        "distance": float(steps.sum(axis=0).mean()) if len(steps) else 0.0,
        "collisions": int(result.collisions),
        "stalled_steps": math.nan if stalled is None else float(stalled),
        "wall_time_s": float(result.wall_time_s),
        "mission_time_s": float(time[-1]),
        "iterations": int(result.iterations),
        "initial_cost_true": float(c0),
        "final_cost_true": final_true,
    }
    return row, curve


def curve_times(bench: Benchmark) -> np.ndarray:
    """The times ``(k,)`` of the cost curves: ``0, curve_step, ...`` up to the last mark."""
    k = int(math.floor(bench.horizon / bench.curve_step + 1e-9))
    times = np.arange(k + 1) * bench.curve_step
    return times if times[-1] >= bench.horizon - 1e-9 else np.append(times, bench.horizon)


def _measures_one_thread(directory: Path, bench: Benchmark) -> tuple[dict[str, Any], np.ndarray]:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return run_measures(directory, bench)


def _measure_all(bench: Benchmark, dirs: list[Path], processes: int) -> list[Any]:
    """:func:`run_measures` of every run directory, in order, on ``processes`` local
    processes (one: in this process), each with one BLAS thread: the sums of a threaded BLAS
    depend on its thread count in the last bits, and the tables must not."""
    if processes <= 1 or len(dirs) < 2:
        return [_measures_one_thread(d, bench) for d in dirs]
    from concurrent.futures import ProcessPoolExecutor
    from functools import partial

    chunk = max(1, len(dirs) // (4 * processes))
    with ProcessPoolExecutor(max_workers=min(processes, len(dirs))) as pool:
        job = partial(_measures_one_thread, bench=bench)
        return list(pool.map(job, dirs, chunksize=chunk))


def collect(
    bench: Benchmark, runs_dir: Path, records: list[Any], *, processes: int = 1
):  # -> (DataFrame, DataFrame)
    """``results`` (one row per run of ``bench``: :data:`RESULT_COLUMNS` and the mark columns)
    and ``curves`` (:data:`CURVE_COLUMNS`) from the sweep's run directories; ``records`` are the
    sweep's :class:`~swarmcov.experiments.sweep.RunRecord` (status and error of each run).
    ``processes > 1`` reads the runs on that many local processes (the same tables)."""
    import pandas as pd

    marks = [mark_column(m) for m in bench.marks]
    columns = [*RESULT_COLUMNS[:7], *marks, *RESULT_COLUMNS[7:]]
    status = {r.spec.run_id: (r.status, r.error) for r in records}
    times = curve_times(bench)
    specs = bench.runs()
    done = [s.run_id for s in specs if status.get(s.run_id, ("pending",))[0] == "ok"]
    measured_runs = _measure_all(bench, [runs_dir / r for r in done], processes)
    measures = dict(zip(done, measured_runs, strict=True))
    rows, curves = [], []
    for spec in specs:
        params = spec.param_dict()
        st, err = status.get(spec.run_id, ("pending", ""))
        row: dict[str, Any] = {
            "run_id": spec.run_id,
            "world": params["world"],
            "controller": params["controller"],
            "seed": spec.seed,
            "status": st,
            "error": err,
        }
        if st == "ok":
            measured, curve = measures[spec.run_id]
            row.update(measured)
            curves.append(
                pd.DataFrame(
                    {
                        "run_id": spec.run_id,
                        "world": row["world"],
                        "controller": row["controller"],
                        "seed": spec.seed,
                        "time_s": times,
                        "cost": curve,
                    }
                )
            )
        rows.append(row)
    results = pd.DataFrame(rows).reindex(columns=columns)
    for col in ("collisions", "iterations"):
        results[col] = results[col].astype("Int64")
    for col in [
        c for c in columns if c not in ("run_id", "world", "controller", "status", "error")
    ]:
        if col not in ("collisions", "iterations", "seed"):
            results[col] = results[col].astype(float)
    curves_frame = (
        pd.concat(curves, ignore_index=True)
        if curves
        else pd.DataFrame({c: [] for c in CURVE_COLUMNS})
    )
    return results, curves_frame.reindex(columns=list(CURVE_COLUMNS))


# -------------------------------------------------------------------------- statistics
def _ok(results, metric: str):
    values = results[metric].astype(float)
    return results[(results["status"] == "ok") & np.isfinite(values)]


def summary_stats(results, metric: str = "final_cost", by=("world", "controller")):
    """Per group: ``n``, ``mean``, ``std`` (ddof 1), ``ci95`` (half-width), ``ci95_low``,
    ``ci95_high`` of ``metric`` over the finished runs."""
    ok = _ok(results, metric)
    g = ok.groupby(list(by), sort=False)[metric]
    out = g.agg(n="count", mean="mean", std="std").reset_index()
    out["ci95"] = t_halfwidth(out["std"].to_numpy(), out["n"].to_numpy())
    out["ci95_low"] = out["mean"] - out["ci95"]
    out["ci95_high"] = out["mean"] + out["ci95"]
    return out


def ranking(results, order: list[str], metric: str = "final_cost"):
    """Per world, controllers ranked by mean ``metric`` (1 = lowest; means equal to 12 decimals
    share a rank), and an overall table.

    Returns ``(per_world, overall)``: ``per_world`` has the columns of :func:`summary_stats`
    and ``rank``; ``overall`` one row per controller with ``mean_rank`` over the worlds,
    ``worlds`` ranked, and the mean and interval of ``metric`` over all its runs, sorted by
    ``mean_rank`` then mean.
    """
    import pandas as pd

    per_world = summary_stats(results, metric)
    rounded = per_world["mean"].round(12)  # means equal but for rounding tie
    per_world["rank"] = rounded.groupby(per_world["world"]).rank(method="min").astype(int)
    per_world = per_world.sort_values(["world", "rank"], kind="stable").reset_index(drop=True)
    pooled = summary_stats(results, metric, by=("controller",)).set_index("controller")
    ranks = per_world.groupby("controller")["rank"].agg(mean_rank="mean", worlds="count")
    overall = pd.concat([ranks, pooled], axis=1).reindex([c for c in order if c in pooled.index])
    overall = overall.reset_index(names="controller")
    overall = overall.sort_values(["mean_rank", "mean"], kind="stable").reset_index(drop=True)
    return per_world, overall


#: Differences of normalised costs below this are rounding, not a difference (ties).
_TIE = 1e-12


def _pvalues(diff: np.ndarray) -> tuple[float, float]:
    import warnings

    from scipy import stats

    if len(diff) < 2 or not np.any(diff != 0):
        return math.nan, math.nan
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        t_p = float(stats.ttest_1samp(diff, 0.0).pvalue)
        try:
            w_p = float(stats.wilcoxon(diff).pvalue)
        except ValueError:
            w_p = math.nan
    return t_p, w_p


def paired_vs_best(results, metric: str = "final_cost"):
    """Per world, every controller against the one of lowest mean ``metric``, paired over the
    seeds both finished: ``n`` pairs, ``mean_diff`` (controller - best), ``ci95_low``,
    ``ci95_high``, ``t_pvalue`` (paired t-test) and ``wilcoxon_pvalue``."""
    import pandas as pd

    ok = _ok(results, metric)
    means = summary_stats(results, metric)
    rows = []
    for world, group in means.groupby("world", sort=False):
        best = group.loc[group["mean"].round(12).idxmin(), "controller"]
        runs = ok[ok["world"] == world]
        ref = runs[runs["controller"] == best].set_index("seed")[metric]
        for controller in group["controller"]:
            if controller == best:
                continue
            other = runs[runs["controller"] == controller].set_index("seed")[metric]
            seeds = ref.index.intersection(other.index)
            diff = (other.loc[seeds] - ref.loc[seeds]).to_numpy(dtype=float, copy=True)
            diff[np.abs(diff) < _TIE] = 0.0
            n = len(diff)
            mean = float(diff.mean()) if n else math.nan
            half = float(t_halfwidth(diff.std(ddof=1), n)) if n >= 2 else math.nan
            t_p, w_p = _pvalues(diff)
            rows.append(
                {
                    "world": world,
                    "controller": controller,
                    "best": best,
                    "n": n,
                    "mean_diff": mean,
                    "ci95_low": mean - half,
                    "ci95_high": mean + half,
                    "t_pvalue": t_p,
                    "wilcoxon_pvalue": w_p,
                }
            )
    columns = ["world", "controller", "best", "n", "mean_diff", "ci95_low", "ci95_high"]
    return pd.DataFrame(rows, columns=[*columns, "t_pvalue", "wilcoxon_pvalue"])


def wall_times(results):
    """Mean wall time (s) per run, per controller and world, with its 95% interval."""
    return summary_stats(results, "wall_time_s")
