"""What explains the reproduction's numbers, read from the run files: the iterations of each run
(navigation steps, one-step iterations, timeouts) and its stalled robot-steps; when a run's max
posterior variance first fell below a threshold over the reachable or over all free cells; the
squared error of the final estimate over the free cells and over the whole domain; the stage
times of Scenario 1; and the tables of Scenario 3 by strategy (both obstacle horizons) and of
the paper's unstated choices varied (:data:`~.plan.VARIANTS`)."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from .plan import HORIZON_SWEEP, ROBOTS, VARIANT_ROBOTS, VARIANTS

__all__ = [
    "STAGES",
    "PLATEAU_DROP",
    "run_config",
    "iteration_steps",
    "iteration_summary",
    "strategy_table",
    "threshold_times",
    "variant_table",
    "variant_frame",
    "final_errors",
    "stage_facts",
    "plateau_facts",
]

STAGES = ("t_estimation_s", "t_partition_s", "t_planning_s", "t_navigation_s")
#: A max-variance curve "stays constant" (the paper's Fig. 4f for 12 and 16 robots) when it
#: falls by less than this fraction over the second half of the iterations.
PLATEAU_DROP = 0.1


@cache
def _config(config_path: Path) -> Any:
    from ...config import read_toml

    return read_toml(config_path)


def run_config(runs: Any, run_id: str) -> Any:
    """A run's configuration (its ``config.toml``), read once."""
    return _config(runs.run_dir(run_id) / "config.toml")


def _navigation(config_path: Path) -> tuple[float, int]:
    """``navigation.dt`` and the steps of the per-iteration timeout of a run's configuration."""
    nav = _config(config_path).navigation
    return float(nav.dt), int(nav.steps_per_iteration)


def iteration_steps(runs: Any, run_id: str) -> tuple[np.ndarray, int]:
    """Navigation steps of each iteration of a run ``(iterations,)`` (0 for the iteration whose
    measurement met the variance threshold: nobody moves in it) and the timeout in steps."""
    dt, cap = _navigation(runs.run_dir(run_id) / "config.toml")
    t = runs.metrics(run_id)["mission_time_s"]
    return np.rint(np.diff(t, prepend=0.0) / dt).astype(np.int64), cap


def iteration_summary(runs: Any, frame: Any) -> dict[str, Any]:
    """The runs of ``frame`` pooled: mean mission time and iterations (those in which robots
    moved), mean iteration length in seconds, iterations of one step and at the timeout, and the
    stalled robot-steps (an isolated robot short of its goal that does not move, ``stalled_steps``)
    with their share of all robot-steps."""
    moving = one = timeouts = steps = 0
    for rid in frame["run_id"]:
        k, cap = iteration_steps(runs, rid)
        k = k[k > 0]
        moving += len(k)
        one += int((k == 1).sum())
        timeouts += int((k >= cap).sum())
        steps += int(k.sum())
    robot_steps = float((frame["steps"] * frame["robots"]).sum())
    stalled = int(frame["stalled_steps"].sum())
    dt = _dt(runs, frame)
    return {
        "runs": len(frame),
        "mission_time": float(frame["mission_time_s"].mean()) if len(frame) else math.nan,
        "iterations": moving / len(frame) if len(frame) else math.nan,
        "iteration_s": steps * dt / moving if moving else math.nan,
        "moving_iterations": moving,
        "one_step": one,
        "timeouts": timeouts,
        "stalled": stalled,
        "stalled_share": stalled / robot_steps if robot_steps else math.nan,
    }


def _dt(runs: Any, frame: Any) -> float:
    if not len(frame):
        return math.nan
    return _navigation(runs.run_dir(frame.iloc[0]["run_id"]) / "config.toml")[0]


def strategy_table(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Scenario 3 per swarm size and strategy: :func:`iteration_summary` of the default
    obstacle horizon (``"default"``) and, when it ran, of the infinite one (``"inf"``)."""
    rows = []
    for n in ROBOTS:
        for s in (1, 2):
            row: dict[str, Any] = {"robots": n, "strategy": s}
            for key, name in (("default", "scenario3"), ("inf", HORIZON_SWEEP)):
                runs = results.get(name)
                if runs is None or runs.ok().empty:
                    continue
                part = runs.select(**{"robots.count": n, "mission.strategy": s})
                if len(part):
                    row[key] = iteration_summary(runs, part)
            rows.append(row)
    return rows


def threshold_times(runs: Any, run_id: str, threshold: float) -> tuple[float, float, float]:
    """When the run's max posterior variance first fell below ``threshold`` at a measurement,
    in mission time, over the reachable free cells (``max_variance``) and over all free cells
    (the recorded posterior variance, float32); NaN when it never did. The third value is the
    max variance over all free cells at the last measurement. A mission with that threshold is
    this mission until then, and stops there (the time at a measurement is the end of the
    previous iteration)."""
    m = runs.metrics(run_id)
    at = np.concatenate([[0.0], m["mission_time_s"][:-1]])
    free = np.load(runs.run_dir(run_id) / "posterior.npz")["free"]
    with np.load(runs.run_dir(run_id) / "history.npz") as h:
        var_free = h["variance"][:, free].max(axis=1).astype(float)

    def first(values: np.ndarray) -> float:
        below = np.flatnonzero(values < threshold)
        return float(at[below[0]]) if len(below) else math.nan

    return first(m["max_variance"]), first(var_free), float(var_free[-1])


def _times(frame: Any) -> dict[str, Any]:
    t = frame["mission_time_s"].to_numpy(dtype=float)
    reached = frame["reached_variance_threshold"].fillna(False).astype(bool)
    m = float(frame["measurements"].mean()) if len(t) else math.nan
    return {"times": t, "reached": int(reached.sum()), "runs": len(t), "measurements": m}


def variant_table(results: dict[str, Any], threshold: float) -> dict[str, Any]:
    """The paper's unstated choices varied on Scenario 3 with ``VARIANT_ROBOTS`` robots: label
    -> strategy -> ``times`` ``(runs,)``, ``reached``, ``runs`` (times of runs that did not
    reach the threshold are at the iteration cap); the default row is the main Scenario 3
    sweep on the variants' seeds. Also ``free_check``: the free-cells runs whose time to the
    threshold over the reachable cells, recomputed, equals the default run's (of how many),
    and ``free_final_max``: their max variance over all free cells at the cap."""
    present = {n: results[n] for n in VARIANTS if n in results and not results[n].ok().empty}
    out: dict[str, Any] = {"rows": {}, "free_check": (0, 0), "free_final_max": []}
    if not present:
        return out
    seeds = sorted({int(s) for r in present.values() for s in r.ok()["seed"]})
    s3 = results["scenario3"]

    def default(s: int):
        f = s3.select(**{"robots.count": VARIANT_ROBOTS, "mission.strategy": s})
        return f[f["seed"].isin(seeds)]

    rows = out["rows"]
    rows["default"] = {s: _times(default(s)) for s in (1, 2)}
    if "variant_exponential" in present:
        r = present["variant_exponential"]
        rows["exponential"] = {s: _times(r.select(**{"mission.strategy": s})) for s in (1, 2)}
    if "variant_noise" in present:
        r = present["variant_noise"]
        for v in sorted(r.ok()["field.noise_variance"].unique()):
            rows[f"noise {v:g}"] = {
                s: _times(r.select(**{"field.noise_variance": v, "mission.strategy": s}))
                for s in (1, 2)
            }
    if "variant_free_cells" in present:
        r = present["variant_free_cells"]
        agree = total = 0
        free_rows = {}
        for s in (1, 2):
            part = r.select(**{"mission.strategy": s})
            ref = default(s).set_index("seed")["mission_time_s"]
            times, reached = [], 0
            for rid, seed, cap_time in zip(
                part["run_id"], part["seed"], part["mission_time_s"], strict=True
            ):
                t_reach, t_free, last = threshold_times(r, rid, threshold)
                out["free_final_max"].append(last)
                if seed in ref.index:
                    total += 1
                    agree += bool(abs(t_reach - ref[seed]) < 1e-9)
                reached += bool(np.isfinite(t_free))
                times.append(t_free if np.isfinite(t_free) else float(cap_time))
            free_rows[s] = {**_times(part), "times": np.array(times), "reached": reached}
        rows["free cells"] = free_rows
        out["free_check"] = (agree, total)
    return out


def variant_frame(variants: dict[str, Any]):  # -> pd.DataFrame
    """:func:`variant_table`'s rows as a table: ``variant, strategy, runs, reached,
    mission_time_mean, mission_time_ci95, measurements_mean`` (``variants.csv``)."""
    import pandas as pd

    from ..stats import t_halfwidth

    rows = []
    for name, by_strategy in variants["rows"].items():
        for s, v in by_strategy.items():
            t = v["times"]
            half = float(t_halfwidth(t.std(ddof=1), len(t))) if len(t) > 1 else math.nan
            rows.append(
                {
                    "variant": name,
                    "strategy": s,
                    "runs": v["runs"],
                    "reached": v["reached"],
                    "mission_time_mean": float(t.mean()) if len(t) else math.nan,
                    "mission_time_ci95": half,
                    "measurements_mean": v["measurements"],
                }
            )
    return pd.DataFrame(rows)


def final_errors(runs: Any, frame: Any) -> dict[str, np.ndarray]:
    """Squared error of each run's final estimate ``(runs,)``: mean over the free cells
    (``free``, the ``mse`` metric), over the whole domain (``all``), and the share of the whole
    domain's squared error inside obstacles (``obstacle_share``)."""
    out: dict[str, list[float]] = {"free": [], "all": [], "obstacle_share": []}
    for rid in frame["run_id"]:
        with np.load(runs.run_dir(rid) / "posterior.npz") as d:
            err = (d["mean"] - d["truth"]) ** 2
            free = d["free"]
        out["free"].append(float(err[free].mean()))
        out["all"].append(float(err.mean()))
        out["obstacle_share"].append(float(err[~free].sum() / max(err.sum(), 1e-300)))
    return {k: np.array(v) for k, v in out.items()}


def stage_facts(runs: Any, frame: Any) -> dict[str, Any]:
    """Scenario 1's wall time by stage over every run and iteration: the shares, the share of
    iterations in which estimation and partition (the paper's "coverage and estimation")
    took longer than navigation (its HRVO), the estimation time per iteration early
    (iterations 11-20) and late (the last 10; medians over runs, seconds), and the centroids
    relocated out of obstacles per iteration (mean)."""
    totals = dict.fromkeys(STAGES, 0.0)
    over = count = 0
    early, late, moved = [], [], []
    for rid in frame["run_id"]:
        m = runs.metrics(rid)
        for c in STAGES:
            totals[c] += float(m[c].sum())
        coverage = m["t_estimation_s"] + m["t_partition_s"]
        over += int((coverage > m["t_navigation_s"]).sum())
        count += len(coverage)
        if len(m["t_estimation_s"]) > 10:  # a run of 10 iterations or fewer has no early ones
            early.append(float(m["t_estimation_s"][10:20].mean()))
        late.append(float(m["t_estimation_s"][-10:].mean()))
        with np.load(runs.run_dir(rid) / "trajectory.npz") as t:
            moved.append(float(t["moved"].sum(axis=1).mean()))
    total = max(sum(totals.values()), 1e-300)
    return {
        "share": {c: v / total for c, v in totals.items()},
        "coverage_over_navigation": over / max(count, 1),
        "estimation_early_s": float(np.median(early)) if early else math.nan,
        "estimation_late_s": float(np.median(late)),
        "relocated_per_iteration": float(np.mean(moved)),
    }


def plateau_facts(runs: Any, curves_of: Any) -> dict[int, dict[str, float]]:
    """Scenario 2 per swarm size: the fall of the mean max-variance curve over the second half
    of the iterations (a fraction of its value at the half), the share of iterations that ended
    at the timeout (some robot short of its goal after ``navigation.timeout``) and of stalled
    robot-steps. ``curves_of(frame, column)`` gives ``(runs, iterations)``."""
    out = {}
    for n in ROBOTS:
        part = runs.select(**{"robots.count": n})
        if part.empty:
            continue
        mean = curves_of(part, "max_variance").mean(axis=0)
        half = mean[max(len(mean) // 2 - 1, 0)]
        s = iteration_summary(runs, part)
        out[n] = {
            "drop": float(1.0 - mean[-1] / half) if half > 0 else math.nan,
            "timeout_share": s["timeouts"] / max(s["moving_iterations"], 1),
            "stalled_share": s["stalled_share"],
        }
    return out
