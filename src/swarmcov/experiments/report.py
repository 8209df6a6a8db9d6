"""Reports over a sweep's results: statistics over seeds for each group of swept values.

For every group (one combination of the ``by`` keys) the report gives the number of finished
runs ``n``, the number of ``failed`` runs, the mean, the sample standard deviation (ddof = 1)
and the two-sided 95% Student-t confidence interval of the mean,
``mean +- t(0.975, n - 1) * std / sqrt(n)`` (:func:`swarmcov.experiments.stats.t_halfwidth`;
undefined, NaN, for ``n < 2``).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from pathlib import Path

from ..errors import ConfigError
from ..extras import require
from ..io import write_bytes_atomic, write_text_atomic
from .stats import t_halfwidth

__all__ = ["group_stats", "load_results", "make_report", "plot_report", "format_table"]

STAT_COLUMNS = ("n", "failed", "mean", "std", "ci95_low", "ci95_high")


def _damaged(path: Path, what: str) -> ConfigError:
    """A damaged table or manifest of a sweep (or benchmark) directory: running the command
    that made it again with the same ``--out`` rewrites both from the run directories."""
    command = "benchmark" if (path.parent / "benchmark.json").is_file() else "sweep"
    return ConfigError(
        f"report: {path}: {what}; run the same swarmcov {command} command with --out "
        f"{path.parent} again to resume, which rewrites it"
    )


def _read_frame(table: Path):  # -> pd.DataFrame
    import pandas as pd
    import pyarrow as pa

    try:
        frame = pd.read_parquet(table)
    except (ValueError, pa.ArrowException) as exc:  # an unreadable file's OSError propagates
        reason = " ".join(str(exc).split()) or type(exc).__name__
        what = f"not a readable Parquet table, truncated or damaged ({reason})"
        raise _damaged(table, what) from None
    missing = [c for c in ("run_id", "status") if c not in frame.columns]
    if missing:
        raise _damaged(table, f"not a results table (no column {', '.join(missing)})")
    return frame


def _swept_keys(manifest: Path) -> list[str]:
    try:
        data = json.loads(manifest.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise _damaged(manifest, "not UTF-8 text, truncated or damaged") from None
    except ValueError as exc:
        raise _damaged(manifest, f"malformed JSON, truncated or damaged ({exc})") from None
    keys = data.get("swept_keys", []) if isinstance(data, dict) else None
    if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
        raise _damaged(manifest, "not a sweep manifest (swept_keys must be a list of names)")
    return keys


def load_results(directory: str | os.PathLike[str]):  # -> (pd.DataFrame, list[str])
    """The results table of a sweep directory and its swept keys (from ``sweep.json``).

    A ``results.parquet`` or ``sweep.json`` that cannot be read (truncated, overwritten,
    not UTF-8) is a :class:`ConfigError` naming the file; resuming the sweep (or benchmark)
    into the same directory rewrites both. Needs the ``sweep`` extra (pandas, pyarrow)."""
    require("sweep", "swarmcov report")
    d = Path(directory)
    table = d / "results.parquet"
    if not table.is_file():
        raise ConfigError(f"report: {table} does not exist; run swarmcov sweep into {d} first")
    manifest = d / "sweep.json"
    swept = _swept_keys(manifest) if manifest.is_file() else []
    return _read_frame(table), swept


def _resolve_column(frame, key: str) -> str:
    from .sweep.spec import canonical_key

    if key in frame.columns:
        return key
    dotted = canonical_key(key)
    if dotted in frame.columns:
        return dotted
    raise ConfigError(f"--by {key}: no such column; columns: {', '.join(map(str, frame.columns))}")


def _metric_values(frame, metric: str):
    import pandas as pd

    if metric not in frame.columns:
        numeric = [c for c in frame.columns if pd.api.types.is_numeric_dtype(frame[c])]
        raise ConfigError(
            f"--metric {metric}: no such column; numeric columns: {', '.join(numeric)}"
        )
    try:
        return pd.to_numeric(frame[metric], errors="raise").astype(float)
    except (TypeError, ValueError):
        raise ConfigError(f"--metric {metric}: not a numeric column") from None


def group_stats(frame, metric: str, by: Sequence[str] = ()):  # -> pd.DataFrame
    """One row per group of ``by`` values: the ``by`` columns, then :data:`STAT_COLUMNS`.

    Only runs with ``status == "ok"`` and a finite metric count towards ``n`` and the statistics;
    ``failed`` counts the group's failed runs.
    """
    import numpy as np
    import pandas as pd

    by = [_resolve_column(frame, k) for k in by]
    values = _metric_values(frame, metric)
    ok = (frame["status"] == "ok") & np.isfinite(values)
    work = frame[list(by)].copy() if by else pd.DataFrame(index=frame.index)
    work["_value"] = values.where(ok)
    work["_failed"] = (frame["status"] == "failed").astype(int)
    if by:
        grouped = work.groupby(list(by), sort=True, dropna=False)
        agg = grouped.agg(
            n=("_value", "count"),
            failed=("_failed", "sum"),
            mean=("_value", "mean"),
            std=("_value", "std"),
        ).reset_index()
    else:
        agg = pd.DataFrame(
            {
                "n": [int(work["_value"].count())],
                "failed": [int(work["_failed"].sum())],
                "mean": [work["_value"].mean()],
                "std": [work["_value"].std()],
            }
        )
    half = t_halfwidth(agg["std"].to_numpy(), agg["n"].to_numpy(dtype=float))
    agg["ci95_low"] = agg["mean"] - half
    agg["ci95_high"] = agg["mean"] + half
    agg.insert(0, "metric", metric)
    return agg


def format_table(table) -> str:
    """The report as aligned text."""
    return table.to_string(index=False, float_format=lambda v: f"{v:.6g}")


def plot_report(table, metric: str, by: Sequence[str], path: str | os.PathLike[str]) -> None:
    """The metric's mean against the first ``by`` key, one line per combination of the other
    keys, with 95% confidence intervals as error bars; written atomically to ``path``."""
    import numpy as np
    import pandas as pd
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    half = (table["ci95_high"] - table["mean"]).to_numpy()
    if not by:
        ax.errorbar([0], table["mean"], yerr=half, fmt="o", capsize=4)
        ax.set_xticks([0], ["all runs"])
    else:
        x_key, rest = by[0], list(by[1:])
        numeric_x = pd.api.types.is_numeric_dtype(table[x_key])
        categories = sorted(table[x_key].astype(str).unique()) if not numeric_x else []
        groups = table.groupby(rest, sort=True, dropna=False) if rest else [((), table)]
        for label, part in groups:
            label = label if isinstance(label, tuple) else (label,)
            if numeric_x:
                xs = part[x_key].to_numpy(dtype=float)
            else:
                xs = np.array([categories.index(str(v)) for v in part[x_key]], dtype=float)
            name = ", ".join(f"{k}={v}" for k, v in zip(rest, label, strict=True)) or None
            yerr = (part["ci95_high"] - part["mean"]).to_numpy()
            ax.errorbar(xs, part["mean"], yerr=yerr, marker="o", capsize=4, label=name)
        if not numeric_x:
            ax.set_xticks(range(len(categories)), categories)
        elif pd.api.types.is_integer_dtype(table[x_key]):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(x_key)
        if rest:
            ax.legend()
    ax.set_ylabel(f"{metric} (mean, 95% CI)")
    ax.set_title(f"{metric} over seeds (n = {int(table['n'].min())}..{int(table['n'].max())})")
    ax.grid(alpha=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    write_bytes_atomic(path, buf.getvalue())


def make_report(
    directory: str | os.PathLike[str],
    *,
    metric: str = "mission_time_s",
    by: Sequence[str] | None = None,
    plot: bool = True,
):  # -> pd.DataFrame
    """Statistics of ``metric`` per group of ``by`` (default: the swept keys), written to
    ``DIR/report.csv`` and drawn in ``DIR/report.png``; returns the table."""
    d = Path(directory)
    frame, swept = load_results(d)
    keys = [_resolve_column(frame, k) for k in (swept if by is None else by)]
    if not (frame["status"] == "ok").any():
        raise ConfigError(f"report: no finished runs in {d}")
    table = group_stats(frame, metric, keys)
    write_text_atomic(d / "report.csv", table.to_csv(index=False))
    if plot:
        plot_report(table, metric, keys, d / "report.png")
    return table
