"""Saved output of the ``bench/`` scripts: each writes the rows of the tables it prints, with a
description of the machine that measured them, to ``bench/results/<name>.json``.

    from _results import Results
    rec = Results("bench_gp")                # at the start: load average, clock, command line
    rec.table("update", rows)                # a list of dicts, one per printed row
    rec.value("pin_entry_us", 9.8)           # a single figure the script prints
    rec.target("target 1 (...): met", True)  # a target line and whether it holds
    rec.save()                               # at the end: load average again, atomic write

The file records the command line (``command``), the UTC start and end, the wall and CPU time
of the script (its children included), the load average at the start and at the end (on a
shared machine the ratios, measured against a baseline in the same run, are the figures to
trust), the machine (CPU model, logical cores and the cores this process may use, memory), the
BLAS libraries with their kernels and threads (threadpoolctl), the versions of Python, numpy,
scipy, numba, swarmcov and the other packages a script names, the environment variables that
change threads or kernels, and the git commit (with the files under ``src/`` and ``bench/``
that differ from it). ``bench/readme_tables.py`` builds the README's timing tables from these
files.

``SWARMCOV_BENCH_RESULTS=DIR`` writes into ``DIR`` instead (``bench/targets.py`` uses it so
that its shortened runs do not replace the published ones); ``SWARMCOV_BENCH_RESULTS=`` (empty)
writes nothing.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import resource
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
ENV = "SWARMCOV_BENCH_RESULTS"
SCHEMA = 1

#: Environment variables that change threads, kernels or compilation, recorded when set.
ENV_VARS = (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_CORETYPE",
    "NUMBA_CPU_NAME",
    "NUMBA_CPU_FEATURES",
    "NUMBA_NUM_THREADS",
    "NUMBA_CACHE_DIR",
    "NPY_DISABLE_CPU_FEATURES",
    "SWARMCOV_FUZZ_SECONDS",
)


def plain(value: Any) -> Any:
    """``value`` as JSON data: numpy scalars and arrays as Python numbers and lists, tuples as
    lists, non-finite floats as the strings ``"inf"``, ``"-inf"`` and ``"nan"``."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return plain(value.tolist())  # numpy scalars and arrays
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON data: {value!r} ({type(value).__name__})")


def _cpu_time() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _git() -> dict[str, Any]:
    def git(*args: str) -> str:
        out = subprocess.run(
            ["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=False
        )
        return out.stdout if out.returncode == 0 else ""

    status = git("status", "--porcelain", "--", "src", "bench").splitlines()
    changed = [line[3:] for line in status if line.strip()]
    return {
        "commit": git("rev-parse", "HEAD").strip() or None,
        "changed": sorted(p for p in changed if not p.startswith("bench/results/")),
    }


def _memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 2)
    except OSError:
        pass
    return None


def _blas() -> list[dict[str, Any]]:
    """Every thread pool loaded in this process (BLAS and OpenMP), with kernels and threads."""
    from threadpoolctl import threadpool_info

    keys = ("user_api", "internal_api", "version", "architecture", "num_threads", "filepath")
    rows = []
    for info in threadpool_info():
        row = {k: info.get(k) for k in keys}
        row["filepath"] = os.path.basename(str(row["filepath"] or ""))
        rows.append(row)
    return sorted(rows, key=lambda r: (str(r["user_api"]), str(r["filepath"])))


def _versions(extra: tuple[str, ...]) -> dict[str, str | None]:
    import importlib.metadata

    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("swarmcov", "numpy", "scipy", "numba", "threadpoolctl", *extra):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def machine(extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """The machine and software of this process (CPU, cores, memory, BLAS, versions)."""
    import numpy  # noqa: F401  (load the BLAS libraries that are reported)
    import scipy.linalg  # noqa: F401

    from swarmcov.record.provenance import _cpu_model

    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = None
    return {
        "cpu": _cpu_model(),
        "logical_cores": os.cpu_count(),
        "usable_cores": usable,
        "memory_gib": _memory_gib(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "threadpools": _blas(),
        "versions": _versions(extra),
        "environment": {k: os.environ[k] for k in ENV_VARS if k in os.environ},
    }


class Results:
    """The saved output of one run of a bench script (see the module docstring).

    ``name`` is the file's stem: the script's name, with a suffix for a variant whose table
    differs (``bench_navigation-blocks``). ``packages`` are versions to record besides the
    usual ones (``scikit-learn``, ``pyrvo``)."""

    def __init__(self, name: str, packages: tuple[str, ...] = ()) -> None:
        self.name = name
        self.packages = packages
        self.command = shlex.join(
            ["python", os.path.relpath(os.path.abspath(sys.argv[0]), ROOT), *sys.argv[1:]]
        )
        self.started = _now()
        self.load_start = list(os.getloadavg())
        self._t0, self._c0 = time.perf_counter(), _cpu_time()
        self.tables: dict[str, list[dict[str, Any]]] = {}
        self.values: dict[str, Any] = {}
        self.targets: list[dict[str, Any]] = []

    def table(self, name: str, rows: list[dict[str, Any]]) -> None:
        """Record a table: one dict per row, keys the columns (values as measured, unrounded)."""
        self.tables[name] = [plain(dict(r)) for r in rows]

    def value(self, name: str, value: Any) -> None:
        """Record a single figure (or any JSON data) the script prints."""
        self.values[name] = plain(value)

    def target(self, line: str, met: bool) -> None:
        """Record a target line as printed and whether it holds."""
        self.targets.append({"line": line, "met": bool(met)})

    def data(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA,
            "script": self.name,
            "command": self.command,
            "started": self.started,
            "finished": _now(),
            "wall_s": round(time.perf_counter() - self._t0, 3),
            "cpu_s": round(_cpu_time() - self._c0, 3),
            "load_average": {"start": self.load_start, "end": list(os.getloadavg())},
            "machine": machine(self.packages),
            "git": _git(),
            "tables": self.tables,
            "values": self.values,
            "targets": self.targets,
        }

    def save(self) -> Path | None:
        """Write ``<results>/<name>.json`` atomically (a temporary file and a rename); print
        where to stderr. Returns the path, or None when ``SWARMCOV_BENCH_RESULTS`` is empty."""
        from swarmcov.io import write_json

        where = os.environ.get(ENV)
        if where is not None and not where.strip():
            return None
        directory = Path(where) if where else RESULTS
        directory.mkdir(parents=True, exist_ok=True)
        path = write_json(directory / f"{self.name}.json", self.data())
        print(f"results: {os.path.relpath(path)}", file=sys.stderr)
        return path
