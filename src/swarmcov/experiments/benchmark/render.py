"""A benchmark's report: cost curves as PNG figures, and the tables in Markdown and HTML.

Figures are drawn on a matplotlib ``Figure`` with the Agg canvas (no pyplot); every file is
written atomically through :mod:`swarmcov.io`.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ...io import safe_name, write_bytes_atomic, write_text_atomic
from ..stats import t_halfwidth
from .analysis import mark_column, paired_vs_best, ranking, wall_times
from .spec import Benchmark

__all__ = ["curve_figure", "figure_path", "render_report", "report_tables"]

_FIGURES = "figures"


def figure_path(world: str) -> str:
    """The figure of a world, relative to the benchmark directory: ``figures/<name>.png``, the
    label made one safe file name (:func:`swarmcov.io.safe_name`; the benchmark file refuses
    labels that give the same name)."""
    return f"{_FIGURES}/{safe_name(world)}.png"


def curve_figure(curves, world: str, order: list[str]) -> bytes:
    """PNG of the normalised cost against mission time in ``world``: per controller the mean
    over seeds and its 95% Student-t band."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    data = curves[curves["world"] == world]
    colours = [f"C{k % 10}" for k in range(len(order))]
    for controller, colour in zip(order, colours, strict=True):
        part = data[data["controller"] == controller]
        if part.empty:
            continue
        g = part.groupby("time_s")["cost"]
        t = np.asarray(g.mean().index, dtype=float)
        mean = g.mean().to_numpy()
        half = np.nan_to_num(t_halfwidth(g.std().to_numpy(), g.count().to_numpy()))
        style = "--" if controller.startswith("clairvoyant") else "-"
        ax.plot(t, mean, style, color=colour, lw=1.6, label=f"{controller} (n={g.count().max()})")
        ax.fill_between(t, mean - half, mean + half, color=colour, alpha=0.15, lw=0)
    ax.set_yscale("log")  # the controllers differ by a few per cent near 0.1, not near 1
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("coverage cost / cost at t = 0 (log scale)")
    ax.set_title(f"{world}: true coverage cost, mean and 95% band over seeds")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "n/a"
        return f"{x:.{digits}g}" if abs(x) < 1e-3 and x != 0 else f"{x:.{digits}f}"
    return str(value)


def _interval(mean: float, low: float, high: float, digits: int = 3) -> str:
    if math.isnan(low) or math.isnan(high):
        return f"{_fmt(mean, digits)}"
    return f"{_fmt(mean, digits)} [{_fmt(low, digits)}, {_fmt(high, digits)}]"


def report_tables(bench: Benchmark, results) -> dict[str, tuple[list[str], list[list[str]]]]:
    """The report's tables as ``name -> (header, rows)`` of strings."""
    order = [c.label for c in bench.controllers]
    per_world, overall = ranking(results, order)
    tables: dict[str, tuple[list[str], list[list[str]]]] = {}
    tables["ranking"] = (
        ["rank", "controller", "mean rank over worlds", "final cost, mean [95% CI]", "runs"],
        [
            [
                str(k + 1),
                r.controller,
                _fmt(r.mean_rank, 2),
                _interval(r["mean"], r.ci95_low, r.ci95_high),
                str(int(r.n)),
            ]
            for k, (_, r) in enumerate(overall.iterrows())
        ],
    )
    tables["per_world"] = (
        ["world", "rank", "controller", "final cost, mean [95% CI]", "n"],
        [
            [
                r.world,
                str(r["rank"]),
                r.controller,
                _interval(r["mean"], r.ci95_low, r.ci95_high),
                str(int(r.n)),
            ]
            for _, r in per_world.iterrows()
        ],
    )
    marks = [mark_column(m) for m in bench.marks]
    rows = []
    for world in [w.label for w in bench.worlds]:
        for controller in order:
            part = results[(results["world"] == world) & (results["controller"] == controller)]
            part = part[part["status"] == "ok"]
            if part.empty:
                continue
            rows.append(
                [world, controller]
                + [_fmt(float(part[m].mean())) for m in marks]
                + [
                    _fmt(float(part["final_rmse"].mean())),
                    _fmt(float(part["distance"].mean()), 2),
                    str(int(part["collisions"].sum())),
                    _fmt(float(part["stalled_steps"].sum(min_count=1)), 0),
                    _fmt(float(part["mission_time_s"].mean()), 1),
                ]
            )
    tables["marks"] = (
        ["world", "controller"]
        + [f"cost at {m:g} s" for m in bench.marks]
        + ["final RMSE", "distance (m)", "collisions", "stalled steps", "mission end (s)"],
        rows,
    )
    paired = paired_vs_best(results)
    tables["paired"] = (
        ["world", "controller", "best", "pairs", "difference [95% CI]", "t-test p", "Wilcoxon p"],
        [
            [
                r.world,
                r.controller,
                r.best,
                str(int(r.n)),
                _interval(r.mean_diff, r.ci95_low, r.ci95_high),
                _fmt(r.t_pvalue),
                _fmt(r.wilcoxon_pvalue),
            ]
            for _, r in paired.iterrows()
        ],
    )
    wt = wall_times(results)
    tables["wall"] = (
        ["world", "controller", "wall time per run (s), mean [95% CI]", "n"],
        [
            [r.world, r.controller, _interval(r["mean"], r.ci95_low, r.ci95_high, 2), str(int(r.n))]
            for _, r in wt.iterrows()
        ],
    )
    return tables


_TITLES = {
    "ranking": "Ranking over all worlds (final normalised cost)",
    "per_world": "Ranking per world",
    "marks": "Normalised cost at the time marks, and other measures (means over seeds)",
    "paired": "Paired comparison with the best controller of each world (over seeds)",
    "wall": "Wall time",
}

_NOTES = {
    "ranking": (
        "Final cost: the true coverage cost at the end of the mission divided by its value at "
        "the start positions. Mean rank: the controller's rank (1 = lowest mean final cost) "
        "averaged over the worlds. Intervals: two-sided 95% Student-t over all runs."
    ),
    "marks": (
        "Distance: travelled per robot. Collisions: steps with an overlap; stalled steps: the "
        "runs' stalled_steps (n/a when the runs do not report it); both summed over seeds. "
        "Mission end: mission time at which the run ended; a run that ended before a mark "
        "(its robots at rest) keeps its last cost there."
    ),
    "paired": (
        "Difference: final normalised cost of the controller minus that of the world's best, "
        "seed by seed; positive means worse. p-values: paired t-test and Wilcoxon signed-rank "
        "test (scipy.stats), n/a for fewer than 2 pairs."
    ),
}


def _markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _intro(bench: Benchmark, results) -> list[str]:
    ok = int((results["status"] == "ok").sum())
    failed = int((results["status"] == "failed").sum())
    lines = [
        f"Benchmark {bench.source}: {len(bench.worlds)} worlds x {len(bench.controllers)} "
        f"controllers x {len(bench.seeds)} seeds = {len(results)} runs ({ok} finished, "
        f"{failed} failed).",
    ]
    if bench.description:
        lines.append(bench.description)
    return lines


def render_report(bench: Benchmark, results, curves, out: Path) -> list[Path]:
    """Write ``figures/<world>.png``, ``report.md`` and ``report.html`` into ``out``; returns
    the paths written."""
    order = [c.label for c in bench.controllers]
    figdir = out / _FIGURES
    figdir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    figures: list[tuple[str, str, bytes]] = []
    for world in [w.label for w in bench.worlds]:
        if curves[curves["world"] == world].empty:
            continue
        png = curve_figure(curves, world, order)
        name = figure_path(world)
        written.append(write_bytes_atomic(out / name, png))
        figures.append((world, name, png))
    tables = report_tables(bench, results)
    intro = _intro(bench, results)

    md = ["# Benchmark report", "", *intro, ""]
    md += ["## Cost against mission time", ""]
    md += [f"![{w}]({name})" for w, name, _ in figures] + [""]
    for key, (header, rows) in tables.items():
        md += [f"## {_TITLES[key]}", ""]
        if key in _NOTES:
            md += [_NOTES[key], ""]
        md += [_markdown_table(header, rows), ""]
    written.append(write_text_atomic(out / "report.md", "\n".join(md)))

    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><title>Benchmark report</title>',
        "<style>body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;"
        "padding:.25em .6em;text-align:left}th{background:#f3f3f3}img{max-width:100%}</style>",
        "</head><body>",
        "<h1>Benchmark report</h1>",
        *[f"<p>{html.escape(line)}</p>" for line in intro],
        "<h2>Cost against mission time</h2>",
    ]
    for world, _, png in figures:
        data = base64.b64encode(png).decode("ascii")
        parts.append(f'<img alt="{html.escape(world)}" src="data:image/png;base64,{data}">')
    for key, (header, rows) in tables.items():
        parts.append(f"<h2>{html.escape(_TITLES[key])}</h2>")
        if key in _NOTES:
            parts.append(f"<p>{html.escape(_NOTES[key])}</p>")
        parts.append(_html_table(header, rows))
    parts.append("</body></html>")
    written.append(write_text_atomic(out / "report.html", "\n".join(parts) + "\n"))
    return written
