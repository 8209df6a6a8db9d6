"""Regenerate the published timing and ranking figures of the README and docs from their data.

    python bench/readme_tables.py            # rewrite the marked regions of README.md and docs/
    python bench/readme_tables.py --check    # exit 1, naming each region that differs
    python bench/readme_tables.py --list     # every region: file, name, the data it is built from

A region is text between ``<!-- table: NAME -->`` and ``<!-- end table -->`` (a table on lines
of its own, or a few words inside a sentence); only those regions are rewritten. Each NAME is
built from committed files only:

- the timing figures from ``bench/results/<script>.json``, written by the ``bench/`` scripts
  (``bench/_results.py``: the table rows with the machine, its load and the command line);
- the rankings from the benchmark data ``docs/benchmark/results.parquet`` (``swarmcov
  benchmark paper``) and ``docs/benchmark/cc32/results.parquet`` (``swarmcov benchmark cc32``),
  ranked by the same code as the benchmark's report (``swarmcov.experiments.benchmark``); where
  a ``results.parquet`` is not committed, from the tables of the ``report.md`` beside it (the
  same benchmark's output, rounded as printed);
- the cross-check with CoverageControl from ``docs/benchmark/cc32/crosscheck.csv``
  (``bench/bench_cc_crosscheck.py --csv``).

A region whose data is missing is an error naming the file and the command that writes it.

After re-running a benchmark, run this script and commit its output with the new data;
``tests/test_readme_numbers.py`` fails while a published figure and its data disagree.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path("bench/results")
PAPER = Path("docs/benchmark/results.parquet")
CC32 = Path("docs/benchmark/cc32/results.parquet")
#: The files whose regions are generated (relative to the repository's root).
FILES = ("README.md", "docs/benchmark.md", "docs/learning.md", "docs/replay.md", "docs/worlds.md")

REGION = re.compile(
    r"(?P<open><!-- table: (?P<name>[A-Za-z0-9_.-]+) -->)(?P<body>.*?)"
    r"(?P<close><!-- end table -->)",
    re.DOTALL,
)


class DataError(Exception):
    """A region's data is missing or not what it needs (names the file and how to make it)."""


# ------------------------------------------------------------------------------ the data
class Sources:
    """The committed data, read on first use from ``root`` (the repository)."""

    def __init__(self, root: Path = ROOT) -> None:
        self.root = Path(root)
        self._json: dict[str, dict[str, Any]] = {}
        self._frames: dict[Path, Any] = {}
        self.used: set[str] = set()

    def bench(self, name: str, how: str = "") -> dict[str, Any]:
        """``bench/results/<name>.json``; ``how`` is the command that writes it."""
        if name not in self._json:
            path = self.root / RESULTS / f"{name}.json"
            if not path.is_file():
                how = how or f"python bench/{name.split('-')[0]}.py"
                raise DataError(f"{RESULTS / (name + '.json')} is missing: run {how}")
            self._json[name] = json.loads(path.read_text(encoding="utf-8"))
        self.used.add(str(RESULTS / f"{name}.json"))
        return self._json[name]

    def results(self, path: Path) -> Any:
        """A benchmark's ``results.parquet`` as a DataFrame."""
        if path not in self._frames:
            full = self.root / path
            if not full.is_file():
                raise DataError(f"{path} is missing: the benchmark's results.parquet")
            import pandas as pd

            self._frames[path] = pd.read_parquet(full)
        self.used.add(str(path))
        return self._frames[path]


def _table(data: dict[str, Any], name: str) -> list[dict[str, Any]]:
    try:
        return data["tables"][name]
    except KeyError:
        raise DataError(f"{data.get('script')}: no table {name!r} in its results") from None


def _num(value: Any) -> float:
    """A saved number (non-finite ones are saved as strings)."""
    return float(value)


# ---------------------------------------------------------------------------- formatting
def fixed(x: float, digits: int) -> str:
    return f"{_num(x):,.{digits}f}"


def sig(x: float, digits: int = 2) -> str:
    """``digits`` significant figures, plain or with an exponent as ``g`` gives (``1.4e-11``)."""
    x = _num(x)
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    if abs(x) >= 10**digits:
        return fixed(x, 0)
    text = f"{x:.{digits - 1}e}" if abs(x) < 1e-2 else f"{x:#.{digits}g}".rstrip(".")
    if "e" in text:
        mantissa, exp = text.split("e")
        return f"{mantissa}e{int(exp)}"
    return text


def ms(x: float) -> str:
    """A time in milliseconds as the README prints it: 0.006, 1.84, 35.1, 325.8, 7,542."""
    x = _num(x)
    if x >= 1000:
        return fixed(x, 0)
    if x >= 10:
        return fixed(x, 1)
    if x >= 1:
        return fixed(x, 2)
    return fixed(x, 3)


def seconds(x: float) -> str:
    x = _num(x)
    return fixed(x, 0) if x >= 100 else fixed(x, 1)


def count(x: float) -> str:
    return f"{int(round(_num(x))):,}"


def load(data: dict[str, Any]) -> str:
    """The 1-minute load average at the start and at the end of the script."""
    a, b = data["load_average"]["start"][0], data["load_average"]["end"][0]
    return f"load {a:.1f} to {b:.1f}"


def machine(data: dict[str, Any]) -> str:
    m = data["machine"]
    return f"{m['cpu']}, {m['logical_cores']} logical cores, {load(data)}"


def markdown(header: list[str], rows: list[list[str]], align: str | None = None) -> str:
    align = align or "|".join("---" for _ in header)
    lines = ["| " + " | ".join(header) + " |", "|" + align + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


# ------------------------------------------------------------------------- timing regions
def compile_time(src: Sources) -> str:
    d = src.bench("bench_compile")
    row = next(r for r in _table(d, "whole") if r["case"].startswith("swarmcov run"))
    return (
        f"{seconds(row['cold_cpu_s'])} s of CPU time, {seconds(row['cold_s'])} s of wall at "
        f"{load(d)} on 2 cores, in `python bench/bench_compile.py`"
    )


def _cc_cases(src: Sources, big: bool) -> str:
    rows = []
    for name, how in (
        ("bench_coverage_control", "python bench/bench_coverage_control.py"),
        ("bench_coverage_control-big", "python bench/bench_coverage_control.py --big"),
    )[: 2 if big else 1]:
        d = src.bench(name, how)
        r = _table(d, "case")[0]
        t = d["values"]["targets"]
        flag = " (`--big`)" if name.endswith("-big") else ""
        cells = int(round(math.sqrt(r["cells"])))
        rows.append(
            [
                f"{r['robots']} robots, {r['size_m']} m, {cells} x {cells} cells{flag}",
                f"{seconds(r['wall_s'])} s",
                f"{seconds(r['cpu_s'])} s",
                f"{r['peak_rss_gib']:.2f} GiB",
                str(r["collisions"]),
                load(d),
                f"<= {t['wall_s']:.0f} s, {t['peak_rss_gib']:.0f} GiB: "
                + _met(d["targets"][0]["met"]),
            ]
        )
    header = ["case", "wall", "CPU", "peak RSS", "collisions", "load average", "target"]
    return markdown(header, rows, "---|---:|---:|---:|---:|---|---")


def cc_mission(src: Sources) -> str:
    """The 32-robot case of ``bench_coverage_control.py``."""
    return _cc_cases(src, big=False)


def cc_missions(src: Sources) -> str:
    """Both cases, the 128-robot one (``--big``) too."""
    return _cc_cases(src, big=True)


def cc_check(src: Sources) -> str:
    d = src.bench("bench_coverage_control-big", "python bench/bench_coverage_control.py --big")
    r = _table(d, "case")[0]
    if "mean_diff" not in r:
        raise DataError("bench_coverage_control-big.json: run it with --check 1e-30")
    return (
        f"With `--check {d['values']['check_tol']:g}` (the same run) the big case's final mean "
        f"is within {sig(r['mean_diff'])} of the untruncated basis's (rank {count(r['ref_rank'])}; "
        f"values spanning {r['mean_range']:.2f}) and its variance within {sig(r['var_diff'])} "
        f"({sig(r['var_rel'])} relative)."
    )


def targets(src: Sources) -> str:
    cases = [
        ("1 GP update", "bench_gp", "python bench/bench_gp.py"),
        ("2 GP at scale", "bench_gp_scale", "python bench/bench_gp_scale.py"),
        ("3 navigator", "bench_navigation", "python bench/bench_navigation.py --sizes 1000"),
        ("4 mission", "bench_mission", "python bench/bench_mission.py"),
        ("5 swarm", "bench_swarm", "python bench/bench_swarm.py"),
        (
            "6 Blocks",
            "bench_navigation-blocks",
            "python bench/bench_navigation.py --scenario blocks",
        ),
    ]
    rows = []
    for label, name, how in cases:
        d = src.bench(name, how)
        if not d["targets"]:
            raise DataError(f"{name}.json has no target line")
        met = all(t["met"] for t in d["targets"])
        lines = "; ".join(t["line"].replace("|", "/") for t in d["targets"])
        rows.append([label, _met(met), f"`{d['command']}`, {load(d)}", lines])
    return markdown(["target", "result", "run, load average", "the script's target lines"], rows)


def gp_table(src: Sources) -> str:
    d = src.bench("bench_gp")
    rows = [
        [count(r["M"]), ms(r["ours_ms"]), ms(r["sklearn_ms"]), f"{r['speedup']:.1f}x"]
        for r in _table(d, "update")
    ]
    return markdown(
        ["M", "swarmcov ms", "scikit-learn ms", "speed-up"], rows, "---:|---:|---:|---:"
    )


def gp_agree(src: Sources) -> str:
    d = src.bench("bench_gp")
    rows = _table(d, "update")
    worst = max(max(_num(r["max_abs_diff_mean"]), _num(r["max_abs_diff_var"])) for r in rows)
    return f"results agree to {sig(worst, 1)} ({machine(d)})"


def gp_scale(src: Sources) -> str:
    d = src.bench("bench_gp_scale")
    rows = _table(d, "per_iteration")
    v = d["values"]
    marks = ", ".join(f"{count(r['measurements'])}" for r in rows[:-1])
    times = ", ".join(f"{_num(r['median_ms']):.1f}" for r in rows[:-1])
    last = rows[-1]
    return (
        f"{times} and {_num(last['median_ms']):.1f} ms per iteration at {marks} and "
        f"{count(last['measurements'])} measurements, peak RSS {v['peak_rss_mib']:.0f} MiB, "
        f"error against the exact GP on the same (snapped) data {sig(v['error_snapped']['mean'])} "
        f"in the mean and {sig(v['error_snapped']['variance'])} in the variance ({load(d)})"
    )


def _clearance(x: Any) -> str:
    x = _num(x)
    text = sig(x)
    return f"+{text}" if x >= 0 else f"{text} (overlap)"


def _arrived(fraction: Any, deadlock: bool) -> str:
    f = _num(fraction)
    if f >= 1:
        return "all"
    if f <= 0:
        return "none (deadlock)" if deadlock else "none"
    return f"{100 * f:.0f}%"


def navigator(src: Sources) -> str:
    d = src.bench("bench_navigation", "python bench/bench_navigation.py --sizes 1000")
    rows = []
    for r in _table(d, "circle"):
        rows.append(
            [
                count(r["n"]),
                ms(r["ours_ms"]),
                ms(r["pyrvo_ms"]),
                f"{_num(r['ratio']):.2f}",
                f"{_arrived(r['ours_arrived'], False)}, {_clearance(r['ours_clr'])}",
                f"{_arrived(r['pyrvo_arrived'], True)}, {_clearance(r['pyrvo_clr'])}",
            ]
        )
    header = ["N", "swarmcov ms", "pyrvo ms", "ratio", "swarmcov: arrived, min clearance",
              "pyrvo: arrived, min clearance"]  # fmt: skip
    return markdown(header, rows, "---:|---:|---:|---:|---|---")


def navigator_nlogn(src: Sources) -> str:
    d = src.bench("bench_navigation", "python bench/bench_navigation.py --sizes 1000")
    big = [r for r in _table(d, "circle") if r["n"] >= 250]
    values = ", ".join(f"{_num(r['per_nlogn_us']):.2f}" for r in big[:-1])
    sizes = ", ".join(count(r["n"]) for r in big[:-1])
    return (
        f"Time per step / (N ln N) is {values} and {_num(big[-1]['per_nlogn_us']):.2f} us at "
        f"{sizes} and {count(big[-1]['n'])} robots ({machine(d)})"
    )


def blocks(src: Sources) -> str:
    d = src.bench("bench_navigation-blocks", "python bench/bench_navigation.py --scenario blocks")
    ours, theirs = _table(d, "blocks")
    n = d["values"]["robots"]
    runs = _table(d, "runs")
    ratios = sorted(r["swarmcov HRVO"] / r["pyrvo ORCA"] for r in runs)
    least = min(_num(ours["robot_clearance"]), _num(ours["obstacle_clearance"]))
    return (
        f"swarmcov: {ours['arrived']} of {n} arrive in {count(ours['steps'])} steps, clearance at "
        f"least {_clearance(least)} to robots and blocks, {ours['stalled']} stalled robot-steps. "
        f"pyrvo: {theirs['arrived']} arrive in {count(theirs['steps'])} steps, clearance "
        f"{_clearance(theirs['robot_clearance'])} between robots and "
        f"{_clearance(theirs['obstacle_clearance'])} to the blocks. On {machine(d)}: swarmcov "
        f"{_num(ours['ms_per_step']):.2f} ms per step, pyrvo {_num(theirs['ms_per_step']):.2f} "
        f"ms, **ratio {d['values']['ratio']:.2f} (target at most 1.5: "
        f"{'met' if d['targets'][0]['met'] else 'not met'})**; its {len(runs)} lockstep runs "
        f"gave {ratios[0]:.2f} to {ratios[-1]:.2f}"
    )


_MISSION_LABELS = {
    "default": "scenario1 (the default run)",
    "n=16": None,  # the scenario's name
    "n=16 eucl": "scenario2, Euclidean relocation",
    "n=16 inf": "scenario2, the paper's infinite obstacle horizon",
}


def _missions(src: Sources) -> dict[str, dict[str, Any]]:
    d = src.bench("bench_mission")
    return {(_MISSION_LABELS.get(r["label"]) or r["scenario"]): r for r in _table(d, "missions")}


def mission(src: Sources) -> str:
    rows = []
    for label, r in _missions(src).items():
        rows.append(
            [
                label,
                str(r["robots"]),
                f"{_num(r['mission_s']):.1f}",
                f"{_num(r['wall_s']):.2f}",
                sig(r["rtf"]),
                str(r["collisions"]),
                count(r["stalled"]),
            ]
        )
    header = ["scenario", "robots", "mission s", "wall s", "real-time factor", "collisions",
              "stalled steps"]  # fmt: skip
    return markdown(header, rows, "---|---:|---:|---:|---:|---:|---:")


def mission_machine(src: Sources) -> str:
    return machine(src.bench("bench_mission"))


def mission_horizon(src: Sources) -> str:
    m = _missions(src)
    now, paper = m["scenario2"], m["scenario2, the paper's infinite obstacle horizon"]
    it = now["iterations"]
    shares = ", ".join(
        f"{name} {100 * _num(now[key]):.0f}%"
        for name, key in (
            ("estimation", "t_estimation_s"),
            ("partition", "t_partition_s"),
            ("planning", "t_planning_s"),
            ("navigation", "t_navigation_s"),
        )
    )
    return (
        f"shorten Scenario 2's {it} iterations from {_num(paper['mission_s']):.0f} s to "
        f"{_num(now['mission_s']):.0f} s of mission time, and its wall time from "
        f"{_num(paper['wall_s']):.1f} s to {_num(now['wall_s']):.1f} s. But the fixed cost of an "
        f"iteration ({shares} of the wall time) is now spread over "
        f"{_num(now['mission_s']) / it:.1f} s of mission time instead of "
        f"{_num(paper['mission_s']) / it:.1f} s, so the real-time factor is "
        f"{sig(now['rtf'])} instead of {sig(paper['rtf'])}"
    )


def engine(src: Sources) -> str:
    d = src.bench("bench_engine")
    v = d["values"]
    same = "the same mission" if v["same_mission_time"] else "**different missions**"
    return (
        f"real-time factor ratio {v['ratio']:.2f}, median of {len(_table(d, 'repeats')) // 2} "
        f"repeats each, {same}, {load(d)}"
    )


def _office_ratios(src: Sources) -> tuple[float, float, float]:
    d = src.bench("bench_geometry")
    office = [r for r in _table(d, "queries") if r["world"] == "office"]
    sight = [1 / _num(r["ratio"]) for r in office if r["query"].startswith("line of sight")]
    clear = [1 / _num(r["ratio"]) for r in office if r["query"].startswith("least clearance")]
    return min(sight), max(sight), clear[0]


def geometry(src: Sources) -> str:
    lo, hi, clear = _office_ratios(src)
    d = src.bench("bench_geometry")
    return (
        f"the office's line of sight {lo:.0f}x to {hi:.0f}x faster for 1 to 1,000 segments, its "
        f"clearances {clear:.0f}x; {load(d)}"
    )


def swarm256(src: Sources) -> str:
    d = src.bench("bench_swarm")
    r = _table(d, "cases")[0]
    return (
        f"{seconds(r['wall_s'])} s wall, peak RSS {r['peak_rss_gib']:.2f} GiB, "
        f"{r['collisions']} collisions"
    )


def swarm1024(src: Sources) -> str:
    d = src.bench("bench_swarm-big", "python bench/bench_swarm.py --big")
    cases = _table(d, "cases")
    if len(cases) < 2:
        raise DataError("bench_swarm-big.json has no 1,024-robot case")
    r = cases[1]
    st = r["stages"]
    return (
        f"{seconds(r['wall_s'])} s wall (estimation {seconds(st['t_estimation_s'])} s, navigation "
        f"{seconds(st['t_navigation_s'])} s, partition {seconds(st['t_partition_s'])} s), peak "
        f"RSS {r['peak_rss_gib']:.1f} GiB, {r['collisions']} collisions ({load(d)})"
    )


def sweeps(src: Sources) -> str:
    d = src.bench("bench_sweep")
    v = d["values"]
    return (
        f"{v['runs']} short runs; 2 workers run {v['speedup_2_vs_1']:.1f}x the throughput of 1 "
        f"worker; the sweep machinery adds about {v['overhead_per_run_s']:.2f} s per run over a "
        f"plain `run()` ({load(d)})"
    )


def replay_size(src: Sources) -> str:
    d = src.bench("bench_replay")
    return f"{d['values']['size_bytes'] / 1e6:.1f} MB"


def replay(src: Sources) -> str:
    d = src.bench("bench_replay")
    v = d["values"]
    render = sorted(v["render_s"])[len(v["render_s"]) // 2]
    return (
        f"{v['size_bytes'] / 1e6:.1f} MB ({count(v['frames'])} frames, float32 fields) and "
        f"{render:.2f} s from the start of navigation to the first frame drawn (median of "
        f"{len(v['render_s'])}, as the page reports it in its status element; {load(d)})"
    )


def envs(src: Sources) -> str:
    d = src.bench("bench_envs")
    names = {
        "mission": "`Mission.step`, the paper's controller",
        "env+expert": '`env.step` following `info["expert_action"]`',
        "env replay": "`env.step`, expert off, the same actions",
        "mission replay": "`Mission.observe` + `act`, the same goals",
    }
    rows = [
        [
            names[r["step"]],
            f"{r['wall_ms']:.1f}",
            f"{r['cpu_ms']:.1f}",
            f"{r['ratio_wall']:.3f}",
            f"{r['ratio_cpu']:.3f}",
        ]
        for r in _table(d, "steps")
    ]
    return markdown(
        ["", "wall ms", "CPU ms", "ratio to mission, wall", "CPU"], rows, "---|---:|---:|---:|---:"
    )


def envs_machine(src: Sources) -> str:
    d = src.bench("bench_envs")
    v = d["values"]
    return f"{machine(d)}; final positions within {sig(v['max_final_gap'], 1)}"


def benchmark_timing(src: Sources) -> str:
    d = src.bench("bench_benchmark-paper", "python bench/bench_benchmark.py")
    v = d["values"]
    return (
        f"about {v['mean_wall_s']:.1f} s per mission ({v['mean_cpu_s']:.1f} s of CPU) and "
        f"{v['mean_analysis_s']:.1f} s of analysis per run, {v['estimate_min']:.1f} minutes "
        f"estimated for the preset on {v['workers']} workers when the cores are free ({load(d)})"
    )


# ------------------------------------------------------------------------ ranking regions
class Ranked:
    """A benchmark's tables as its report has them: ``overall`` (controller, mean_rank, text of
    the final cost's mean and interval, runs, worlds ranked), ``per_world`` (world, controller,
    rank, mean) and ``measures`` (world, controller, ``cost at <mark> s``, final RMSE, distance),
    means over seeds, in the report's order.

    From ``results.parquet`` beside the report when it is there (ranked by the benchmark's own
    code), else from the tables of its ``report.md`` (the benchmark's output too, rounded as
    printed)."""

    def __init__(self, src: Sources, path: Path) -> None:
        report = path.parent / "report.md"
        if (src.root / path).is_file():
            self._from_results(src.results(path))
            self.source = str(path)
        elif (src.root / report).is_file():
            self._from_report((src.root / report).read_text(encoding="utf-8"))
            src.used.add(str(report))
            self.source = str(report)
        else:
            raise DataError(f"{path} is missing (and {report}): run the benchmark")

    def _from_results(self, results: Any) -> None:
        from swarmcov.experiments.benchmark.analysis import ranking
        from swarmcov.experiments.benchmark.render import _interval as interval

        order = list(dict.fromkeys(results["controller"]))
        per_world, overall = ranking(results, order)
        self.worlds = list(dict.fromkeys(results["world"]))
        self.seeds = int(results["seed"].nunique())
        self.overall = [
            {"controller": r.controller, "mean_rank": float(r.mean_rank),
             "cost": interval(r["mean"], r.ci95_low, r.ci95_high), "runs": int(r.n),
             "worlds": int(r.worlds)}
            for _, r in overall.iterrows()
        ]  # fmt: skip
        self.per_world = [
            {"world": r.world, "controller": r.controller, "rank": int(r["rank"]),
             "mean": float(r["mean"])}
            for _, r in per_world.iterrows()
        ]  # fmt: skip
        ok = results[results["status"] == "ok"]
        marks = [c for c in results.columns if c.startswith("cost_t")]
        means = ok.groupby(["world", "controller"], sort=False)[
            [*marks, "final_rmse", "distance"]
        ].mean()
        self.measures = []
        for (world, controller), r in means.iterrows():
            row = {"world": world, "controller": controller}
            row |= {f"cost at {c[len('cost_t') :].replace('_', '.')} s": r[c] for c in marks}
            row |= {"final RMSE": r["final_rmse"], "distance (m)": r["distance"]}
            part = ok[(ok["world"] == world) & (ok["controller"] == controller)]
            row |= {"collisions": float(part["collisions"].sum()),
                    "stalled steps": float(part["stalled_steps"].sum(min_count=1))}  # fmt: skip
            self.measures.append(row)

    def _from_report(self, text: str) -> None:
        def table(title: str) -> list[dict[str, str]]:
            part = text.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
            lines = [x for x in part.splitlines() if x.startswith("|")]
            cells = [[c.strip() for c in x.strip("|").split("|")] for x in lines]
            return [dict(zip(cells[0], row, strict=True)) for row in cells[2:]]

        ranking = table("Ranking over all worlds")
        per_world = table("Ranking per world")
        measures = table("Normalised cost at the time marks")
        self.worlds = list(dict.fromkeys(r["world"] for r in measures))
        seeds = re.search(r"x (\d+) seeds", text)
        self.seeds = int(seeds.group(1)) if seeds else 0
        counts = {}
        for r in per_world:
            counts[r["controller"]] = counts.get(r["controller"], 0) + 1
        self.overall = [
            {"controller": r["controller"], "mean_rank": float(r["mean rank over worlds"]),
             "cost": r["final cost, mean [95% CI]"], "runs": int(r["runs"]),
             "worlds": counts[r["controller"]]}
            for r in ranking
        ]  # fmt: skip
        self.per_world = [
            {"world": r["world"], "controller": r["controller"], "rank": int(r["rank"]),
             "mean": float(r["final cost, mean [95% CI]"].split()[0])}
            for r in per_world
        ]  # fmt: skip
        keep = ("world", "controller", "final RMSE", "distance (m)", "collisions", "stalled steps")
        self.measures = [
            {k: (v if k in keep[:2] else float(v.replace("n/a", "nan"))) for k, v in r.items()
             if k in keep or k.startswith("cost at")}
            for r in measures
        ]  # fmt: skip

    def mean_over_worlds(self, controller: str, column: str) -> float:
        values = [r[column] for r in self.measures if r["controller"] == controller]
        return sum(values) / len(values)


def _ranked(src: Sources, path: Path) -> Ranked:
    return Ranked(src, path)


#: README ranking rows: (label, cc32 controller, paper controller, paper text when it has none
#: of its own). A controller of either benchmark not named here gets a row of its own.
_README_ROWS = (
    ("clairvoyant: the oracle, 10 restarts on `cc32`", "clairvoyant", "clairvoyant", None),
    ("clairvoyant-online (CoverageControl's ClairvoyantCVT)", "clairvoyant-online", None,
     "as clairvoyant"),
    ("clairvoyant-online-20 (the same, deciding every 20 steps)", "clairvoyant-online-20", None,
     "as clairvoyant"),
    ("explore_then_exploit", "explore_then_exploit", "explore_then_exploit", None),
    ("todescato2017", "todescato2017", "todescato2017", None),
    ("prabowo2019 (replan)", "prabowo2019", "prabowo2019", None),
    ("ucb", "ucb", "ucb", None),
    ("lloyd", "lloyd", "lloyd", None),
    ("prabowo2019, the paper's strategy 1", "prabowo2019-s1", "prabowo2019-s1", None),
    ("centralized_cvt, unknown cells 0.5 / 10", "centralized_cvt-u0.5", "centralized_cvt-u10",
     None),
    ("centralized_cvt (CoverageControl's)", "centralized_cvt", "centralized_cvt", None),
)  # fmt: skip


def ranking_readme(src: Sources) -> str:
    cc, paper = _ranked(src, CC32), _ranked(src, PAPER)
    cc_rows = {r["controller"]: r for r in cc.overall}
    paper_rows = {r["controller"]: r for r in paper.overall}
    cc_order = list(cc_rows)
    named_cc = {c for _, c, _, _ in _README_ROWS}
    named_paper = {p for _, _, p, _ in _README_ROWS if p}
    entries = list(_README_ROWS)
    entries += [(c, c, None, None) for c in cc_rows if c not in named_cc]
    entries += [(p, None, p, None) for p in paper_rows if p not in named_paper]
    rows: list[tuple[float, list[str]]] = []
    key = -1.0
    for label, c, p, instead in entries:
        if c not in cc_rows and p not in paper_rows:
            continue
        # in the order of cc32's ranking; a row cc32 has not, after the one before it here
        key = float(cc_order.index(c)) if c in cc_rows else key + 1e-3
        cc_text = cc_rows[c]["cost"] if c in cc_rows else "not run"
        if p in paper_rows:
            paper_text = paper_rows[p]["cost"]
            if c == p == "clairvoyant":
                paper_text += " (no restarts)"
        else:
            paper_text = instead or "not run"
        rows.append((key, [label, cc_text, paper_text]))
    rows.sort(key=lambda r: r[0])
    header = [
        "controller",
        f"`cc32`: {len(cc.worlds)} random worlds, 32 robots, 600 s",
        f"`paper`: {len(paper.worlds)} worlds x {paper.seeds} seeds, 90 s",
    ]
    return markdown(header, [r for _, r in rows])


def paper_worlds(src: Sources) -> str:
    paper = _ranked(src, PAPER)
    early = next(k for k in paper.measures[0] if k.startswith("cost at"))
    rank = {(r["world"], r["controller"]): r for r in paper.per_world}
    rows = []
    for controller in (r["controller"] for r in paper.overall):
        cells = [controller]
        for w in paper.worlds:
            r = rank.get((w, controller))
            cells.append("" if r is None else f"{r['mean']:.3f} ({r['rank']})")
        cells.append(f"{paper.mean_over_worlds(controller, early):.3f}")
        rows.append(cells)
    return markdown(["controller", *paper.worlds, f"{early}, mean over worlds"], rows)


def paper_ranking(src: Sources) -> str:
    paper = _ranked(src, PAPER)
    rows = [
        [str(k + 1), r["controller"], f"{r['mean_rank']:.2f}", r["cost"], str(r["runs"])]
        for k, r in enumerate(paper.overall)
    ]
    header = ["rank", "controller", "mean rank over worlds", "final cost, mean [95% CI]", "runs"]
    return markdown(header, rows)


#: Controllers of ``cc32`` that never read the GP (their missions keep a coarser one).
_NO_GP = ("clairvoyant", "centralized_cvt")
_CC32_MARKS = ("cost at 60 s", "cost at 120 s", "cost at 300 s")


def cc32_ranking(src: Sources) -> str:
    cc = _ranked(src, CC32)
    rows = []
    for r in cc.overall:
        c = r["controller"]
        won = sum(1 for x in cc.per_world if x["controller"] == c and x["rank"] == 1)
        star = "*" if c.startswith(_NO_GP) else ""
        rows.append(
            [c, f"{r['mean_rank']:.2f}", r["cost"], str(won)]
            + [f"{cc.mean_over_worlds(c, m):.3f}" for m in _CC32_MARKS]
            + [
                f"{cc.mean_over_worlds(c, 'final RMSE'):.3f}{star}",
                f"{cc.mean_over_worlds(c, 'distance (m)'):.0f}",
            ]
        )
    header = ["controller", "mean rank", "final cost, mean [95% CI]", "won"]
    header += [m[len("cost at ") :] for m in _CC32_MARKS] + ["RMSE", "distance (m)"]
    return markdown(header, rows)


CROSSCHECK = Path("docs/benchmark/cc32/crosscheck.csv")
#: The cross-check's columns as docs/benchmark.md heads them (``*``: swarmcov's own measure).
_CROSSCHECK_TITLES = {
    "world": "world", "start_cc": "start (CC)", "swarmcov": "swarmcov", "online": "online",
    "online_20": "on-20", "cc": "CC ClairvoyantCVT", "ratio": "ratio", "online_ratio": "on/CC",
    "swarmcov_own": "swarmcov*", "cc_own": "CC*", "cc_h20": "CC-h20", "lloyd30_own": "L30*",
    "lloyd_fixed_own": "Lfix*", "near_optimal": "NO", "restarts": "R",
}  # fmt: skip


def _crosscheck_rows(src: Sources) -> list[dict[str, str]]:
    import csv

    path = src.root / CROSSCHECK
    if not path.is_file():
        raise DataError(
            f"{CROSSCHECK} is missing: run python bench/bench_cc_crosscheck.py --benchmark DIR "
            f"--csv {CROSSCHECK}"
        )
    src.used.add(str(CROSSCHECK))
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def crosscheck(src: Sources) -> str:
    """The cross-check table (the timing column ``cc_s`` left out)."""
    rows = _crosscheck_rows(src)
    columns = [c for c in rows[0] if c != "cc_s"]

    def cell(column: str, value: str) -> str:
        if column == "world":
            return value
        if value == "":
            return "-"
        x = float(value)
        if column == "start_cc":
            return f"{x:.4e}"
        return f"{x:.3f}" if column.endswith("ratio") else f"{x:.4f}"

    body = [[cell(c, r[c]) for c in columns] for r in rows]
    return markdown([_CROSSCHECK_TITLES.get(c, c) for c in columns], body)


def crosscheck_ratio(src: Sources) -> str:
    """The largest excess of the oracle over ClairvoyantCVT, in percent."""
    ratios = [float(r["ratio"]) for r in _crosscheck_rows(src)]
    return f"{100 * (max(ratios) - 1):.1f}%"


#: The controllers that estimate the field with the GP (``cc32``).
_GP_CONTROLLERS = ("explore_then_exploit", "todescato2017", "prabowo2019", "ucb", "lloyd")


def _worlds_text(k: int, n: int) -> str:
    return f"all {n}" if k == n else f"{k} of {n}"


def cc32_oracle_won(src: Sources) -> str:
    cc = _ranked(src, CC32)
    won = sum(1 for r in cc.per_world if r["controller"] == "clairvoyant" and r["rank"] == 1)
    return f"{_worlds_text(won, len(cc.worlds))} worlds"


def cc32_gp_beat_cvt(src: Sources) -> str:
    cc = _ranked(src, CC32)
    mean = {(r["world"], r["controller"]): r["mean"] for r in cc.per_world}
    beaten = sum(
        1
        for w in cc.worlds
        if all(mean[(w, c)] < mean[(w, "centralized_cvt")] for c in _GP_CONTROLLERS)
    )
    return _worlds_text(beaten, len(cc.worlds))


def no_collision(src: Sources) -> str:
    bad = []
    for name, path in (("cc32", CC32), ("paper", PAPER)):
        ranked = _ranked(src, path)
        coll = sum(r["collisions"] for r in ranked.measures)
        stalls = sum(
            r["stalled steps"] for r in ranked.measures if r["stalled steps"] == r["stalled steps"]
        )
        if coll or stalls:
            bad.append(
                f"{name}: {coll:.0f} steps with a collision, {stalls:.0f} stalled robot-steps"
            )
    return "; ".join(bad) + "." if bad else "No run of either collided or stalled."


#: Every region: name -> (builder, what it is built from).
REGIONS: dict[str, tuple[Callable[[Sources], str], str]] = {
    "compile-time": (compile_time, "bench_compile"),
    "cc-mission": (cc_mission, "bench_coverage_control"),
    "cc-missions": (cc_missions, "bench_coverage_control, bench_coverage_control-big"),
    "cc-check": (cc_check, "bench_coverage_control-big"),
    "targets": (targets, "the six target benchmarks' files"),
    "gp": (gp_table, "bench_gp"),
    "gp-agree": (gp_agree, "bench_gp"),
    "gp-scale": (gp_scale, "bench_gp_scale"),
    "navigator": (navigator, "bench_navigation"),
    "navigator-nlogn": (navigator_nlogn, "bench_navigation"),
    "blocks": (blocks, "bench_navigation-blocks"),
    "mission": (mission, "bench_mission"),
    "mission-machine": (mission_machine, "bench_mission"),
    "mission-horizon": (mission_horizon, "bench_mission"),
    "engine": (engine, "bench_engine"),
    "geometry": (geometry, "bench_geometry"),
    "swarm256": (swarm256, "bench_swarm"),
    "swarm1024": (swarm1024, "bench_swarm-big"),
    "sweeps": (sweeps, "bench_sweep"),
    "replay-size": (replay_size, "bench_replay"),
    "replay": (replay, "bench_replay"),
    "envs": (envs, "bench_envs"),
    "envs-machine": (envs_machine, "bench_envs"),
    "benchmark-timing": (benchmark_timing, "bench_benchmark-paper"),
    "cc32-oracle-won": (cc32_oracle_won, f"{CC32} (else its report.md)"),
    "cc32-gp-beat-cvt": (cc32_gp_beat_cvt, f"{CC32} (else its report.md)"),
    "no-collision": (no_collision, f"{CC32}, {PAPER} (else their report.md)"),
    "crosscheck": (crosscheck, str(CROSSCHECK)),
    "crosscheck-ratio": (crosscheck_ratio, str(CROSSCHECK)),
    "ranking": (ranking_readme, f"{CC32}, {PAPER} (else their report.md)"),
    "paper-worlds": (paper_worlds, f"{PAPER} (else its report.md)"),
    "paper-ranking": (paper_ranking, f"{PAPER} (else its report.md)"),
    "cc32-ranking": (cc32_ranking, f"{CC32} (else its report.md)"),
}


# ------------------------------------------------------------------------------ regions
def regions(text: str) -> list[str]:
    """The names of the regions of ``text``, in order."""
    return [m.group("name") for m in REGION.finditer(text)]


def render(text: str, src: Sources, where: str = "text") -> str:
    """``text`` with every region rebuilt from ``src`` (raises :class:`DataError` naming the
    region when its data is missing, or its name is unknown)."""

    def one(m: re.Match[str]) -> str:
        name = m.group("name")
        if name not in REGIONS:
            raise DataError(f"{where}: unknown region {name!r}; known: {', '.join(REGIONS)}")
        try:
            body = REGIONS[name][0](src)
        except DataError as exc:
            raise DataError(f"{where}, region {name!r}: {exc}") from None
        if m.group("body").startswith("\n"):  # a block: the table on lines of its own
            body = f"\n{body}\n"
        return m.group("open") + body + m.group("close")

    return REGION.sub(one, text)


def differences(text: str, rendered: str) -> list[str]:
    """The names of the regions whose bodies differ between ``text`` and ``rendered``."""
    old = [(m.group("name"), m.group("body")) for m in REGION.finditer(text)]
    new = [(m.group("name"), m.group("body")) for m in REGION.finditer(rendered)]
    return [a for (a, x), (_, y) in zip(old, new, strict=True) if x != y]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare only; exit 1 on a difference")
    p.add_argument("--list", action="store_true", help="list the regions and their data")
    p.add_argument("--root", type=Path, default=ROOT, help="the repository (default: this one)")
    args = p.parse_args(argv)
    src = Sources(args.root)
    bad = 0
    for name in FILES:
        path = args.root / name
        text = path.read_text(encoding="utf-8")
        if args.list:
            for region in regions(text):
                print(f"{name}: {region} <- {REGIONS.get(region, (None, 'unknown'))[1]}")
            continue
        try:
            new = render(text, src, name)
        except DataError as exc:
            print(f"readme_tables: error: {exc}", file=sys.stderr)
            return 2
        if new == text:
            continue
        if args.check:
            bad += 1
            for region in differences(text, new):
                print(f"{name}: region {region!r} differs from its data")
            sys.stdout.writelines(
                difflib.unified_diff(
                    text.splitlines(keepends=True), new.splitlines(keepends=True), name, name
                )
            )
        else:
            from swarmcov.io import write_text_atomic

            write_text_atomic(path, new)
            print(f"{name}: {', '.join(differences(text, new))} rewritten")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
