"""Running a sweep on Dask: workers compute, the client writes.

Layout of a sweep directory::

    DIR/sweep.json            what was swept (keys, values, seeds)
    DIR/runs/<run_id>/        the files of ``swarmcov run --out`` for one run, complete or absent
    DIR/results.parquet       one row per run of the sweep (also results.csv), rewritten
    DIR/results.csv           atomically as runs finish

A run is done when ``DIR/runs/<run_id>/`` is a complete, valid run of it: :func:`swarmcov.load_run`
reads it, its configuration and seed give its id, and its ``summary.json`` agrees with its other
files. Anything else found there (a truncated, edited or missing file) is moved aside to
``<run_id>.damaged-<k>`` (an empty directory is removed), reported in
:attr:`SweepOutcome.damaged`, and the run is computed again. Run directories appear by an atomic
rename, so a crash, Ctrl-C or a killed client leaves finished runs complete and nothing half
written; the temporary directories of a killed client are removed by the next one. Running the
same sweep again computes only the runs that are not done (failed runs are attempted again).

Dask, distributed and pandas are imported inside functions, so ``swarmcov run`` does not load
them.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import json
import os
import re
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...config import Config
from ...config.rules import show
from ...errors import ConfigError
from ...extras import require
from ...io import (
    output_target,
    remove_stale_temporaries,
    write_bytes_atomic,
    write_json,
    write_text_atomic,
)
from ...record import load_run, schema, write_files
from ...record.reader import read_json
from ...record.writer import summary as run_summary
from .spec import RunSpec, Sweep, run_id

__all__ = [
    "CONNECT_TIMEOUT",
    "RunRecord",
    "SweepOutcome",
    "check_same_sweep",
    "check_scheduler_address",
    "connect_scheduler",
    "execute_run",
    "run_sweep",
    "results_frame",
    "write_results",
    "RESULT_COLUMNS",
]

#: Leading columns of ``results.parquet``; then the swept keys, ``seed`` and the summary fields.
RESULT_COLUMNS = ("run_id", "status", "error")
_TABLE_INTERVAL_S = 0.5  # rewrite the results table at most this often while runs finish
_LOCK_NAME = ".sweep.lock"
#: Seconds to wait for a ``--scheduler`` to answer as a Dask scheduler before giving up.
CONNECT_TIMEOUT = 10.0
_ADDRESS = re.compile(
    r"(?:(?:tcp|tls|ws|wss)://)?(?:[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\])"
    r":(\d{1,5})"
)


def check_scheduler_address(address: Any) -> str:
    """``address`` if it has the form of a Dask scheduler's address, ``[PROTOCOL://]HOST:PORT``
    (protocol tcp, tls, ws or wss; port 1 to 65535), else a ConfigError naming it."""
    m = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise ConfigError(
            f"--scheduler: {address!r} is not a scheduler address; give tcp://HOST:PORT "
            "(or tls://, ws://, wss://, or HOST:PORT)"
        )
    return address


async def _probe(address: str, seconds: float) -> None:
    """Connect a client to ``address`` and close it, all within ``seconds``: an address that
    accepts the connection but does not answer as a Dask scheduler (a web server, a dashboard
    port) would otherwise keep Dask's client waiting forever."""
    import asyncio

    from distributed import Client

    client = Client(address, asynchronous=True, timeout=seconds)
    try:
        await asyncio.wait_for(client, seconds)
    finally:
        await asyncio.wait_for(client.close(), seconds)


def connect_scheduler(address: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``, or a ConfigError within
    :data:`CONNECT_TIMEOUT` seconds (nothing answers, or not as a Dask scheduler)."""
    import asyncio

    from distributed import Client

    seconds = float(CONNECT_TIMEOUT)
    try:
        asyncio.run(_probe(address, seconds))
    except (OSError, TimeoutError):
        raise ConfigError(
            f"--scheduler: no Dask scheduler answered at {address} within {seconds:g} s"
        ) from None
    except Exception as exc:  # noqa: BLE001 - what answered does not speak Dask's protocol
        raise ConfigError(
            f"--scheduler: {address} did not answer as a Dask scheduler ({type(exc).__name__})"
        ) from None
    try:
        return Client(address, timeout=seconds)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--scheduler: cannot connect to {address}: {exc}") from None


@dataclass
class RunRecord:
    """The state of one run: ``pending``, ``ok`` (summary set) or ``failed`` (error set)."""

    spec: RunSpec
    status: str = "pending"
    error: str = ""
    summary: dict[str, Any] | None = None
    attempts: int = 0


@dataclass(frozen=True)
class SweepOutcome:
    """Counts of a finished (or interrupted) sweep; ``skipped`` were done before it started."""

    total: int
    skipped: int
    ok: int
    failed: int
    pending: int
    directory: Path
    records: list[RunRecord] = field(repr=False, default_factory=list)
    #: run id -> what was wrong with the run directory found for it and where it was moved
    damaged: dict[str, str] = field(default_factory=dict)

    @property
    def errors(self) -> dict[str, str]:
        return {r.spec.run_id: r.error for r in self.records if r.status == "failed"}


def execute_run(config: Config, seed: int, snapshot: bool = True) -> dict[str, Any]:
    """Worker side: run one mission and return its summary and files (name -> bytes).

    A mission that raises is returned as ``{"status": "failed", "error": "Type: message"}``;
    nothing is written on the worker.
    """
    from ...mission import run

    try:
        result = run(config, seed=seed)
        return {
            "status": "ok",
            "summary": result.summary(),
            "files": result.files(snapshot=snapshot),
        }
    except Exception as exc:  # recorded in the results table; the sweep goes on
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}


def _worker_version() -> str:
    from ... import __version__

    return __version__


# ------------------------------------------------------------------------------- directory
def _prepare_directory(out: Path) -> None:
    output_target(out)  # a link to a directory is followed, a dangling one refused
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory")
    if out.is_dir():
        entries = {p.name for p in out.iterdir()}
        if entries and not ({"runs", "sweep.json"} & entries):
            raise ConfigError(
                f"--out: {out} is not empty and is not a sweep directory; choose a new directory"
            )
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {out}: {exc.strerror}") from None


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """One client per sweep directory; the lock goes away with the process."""
    fh = open(out / _LOCK_NAME, "w")  # noqa: SIM115 - held for the block
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(f"--out: another sweep is writing into {out}") from None
        yield
    finally:
        fh.close()


# What names a sweep's runs in its manifest (a benchmark's too): values that must stay the same,
# and lists that may only grow (seeds, grid values, worlds, controllers: an extended sweep).
_SAME = ("scenario", "set", "benchmark.set")
_GROWS = ("seeds", "benchmark.seeds", "benchmark.worlds", "benchmark.controllers")


def _identity(manifest: dict[str, Any]) -> dict[str, Any]:
    out = {k: manifest.get(k) for k in ("scenario", "set", "grid", "seeds")}
    inner = manifest.get("benchmark")
    if isinstance(inner, dict):
        for k in ("set", "worlds", "controllers", "seeds"):
            out[f"benchmark.{k}"] = inner.get(k)
    return out


def _dropped(have: Any, want: Any) -> bool:
    """Whether the list ``want`` lacks an item of ``have``."""
    if not (isinstance(have, list) and isinstance(want, list)):
        return have != want
    return any(item not in want for item in have)


def _first_difference(have: dict[str, Any], want: dict[str, Any]) -> tuple[str, Any, Any] | None:
    """``(key, found, wanted)`` of the first value that makes ``want`` another sweep than
    ``have`` (not the same, nor an extension of it)."""
    for key in _SAME:
        if have.get(key) != want.get(key):
            return key, have.get(key), want.get(key)
    for key in _GROWS:
        if _dropped(have.get(key), want.get(key)):
            return key, have.get(key), want.get(key)
    grid_have, grid_want = have.get("grid"), want.get("grid")
    if not (isinstance(grid_have, dict) and isinstance(grid_want, dict)) or set(grid_have) != set(
        grid_want
    ):
        return ("grid", grid_have, grid_want) if grid_have != grid_want else None
    for name, values in grid_have.items():
        if _dropped(values, grid_want[name]):
            return f"grid.{name}", values, grid_want[name]
    return None


def check_same_sweep(directory: str | os.PathLike[str], sweep: Sweep) -> None:
    """Refuse to run ``sweep`` into a directory that holds another sweep, whose table and
    manifest this one's would replace: a :class:`ConfigError` names the first difference. The
    same sweep (from a renamed file, with another description) resumes, and so does one that
    only adds runs (seeds, grid values, a benchmark's worlds or controllers); a sweep of another
    scenario or ``[set]``, other grid keys, or fewer seeds or values is another sweep. A
    manifest that cannot be read is rewritten (resuming repairs it)."""
    d = Path(directory)
    try:
        found = json.loads((d / "sweep.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(found, dict):
        return
    have, want = _identity(found), _identity(json.loads(json.dumps(sweep.manifest())))
    difference = _first_difference(have, want)
    if difference is None:
        return
    key, found_value, want_value = difference
    raise ConfigError(
        f"--out: {d} holds another sweep: its sweep.json has {key} = {show(found_value)}, "
        f"{sweep.source} has {show(want_value)}; resume it with the file it was made with "
        "(adding seeds or grid values to it is fine), or choose a new --out for this one"
    )


def _remove_partial(directory: Path) -> None:
    """What a client killed while writing left (called holding the lock): temporary run
    directories whose owner is gone or that have no owner marker, temporary tables."""
    remove_stale_temporaries(directory / "runs", unmarked=True)
    for entry in directory.iterdir():
        name = entry.name
        ours = name.startswith((".results.tmp-", ".sweep.tmp-")) or name == ".results.parquet.tmp"
        if ours and entry.is_file() and not entry.is_symlink():
            entry.unlink()


def _same(found: Any, want: Any) -> bool:
    if isinstance(found, bool) or isinstance(want, bool):
        return found is want
    return bool(found == want)


def _check_done(target: Path, spec: RunSpec) -> dict[str, Any]:
    """The ``summary.json`` of the complete, valid run of ``spec`` in ``target``; a
    :class:`ConfigError` saying what is wrong when it is not one."""
    result = load_run(target)
    if run_id(result.config, result.seed) != spec.run_id:
        raise ConfigError(f"{target}: holds the run of another configuration or seed")
    path = target / schema.SUMMARY
    data = read_json(path)
    for key, want in run_summary(result).items():
        if key not in data:
            raise ConfigError(f"{path}: missing key {key!r}")
        if key != "swarmcov_version" and not _same(data[key], want):
            raise ConfigError(f"{path}: {key} is {data[key]!r}, the run's files give {want!r}")
    return data


def _set_aside(target: Path) -> Path | None:
    """Move ``target`` to ``<name>.damaged-<k>`` beside it (an empty directory is removed
    instead: it holds nothing); returns where it went."""
    if target.is_dir() and not target.is_symlink():
        with contextlib.suppress(OSError):
            target.rmdir()
            return None
    for k in itertools.count(1):
        aside = target.with_name(f"{target.name}.damaged-{k}")
        if not os.path.lexists(aside):
            os.rename(target, aside)
            return aside
    raise AssertionError("unreachable")


def _load_done(runs_dir: Path, record: RunRecord) -> str | None:
    """Mark ``record`` done when its run directory is a valid run of it. A directory that is
    there but is not one is set aside; returns what was wrong and where it went."""
    target = runs_dir / record.spec.run_id
    if not os.path.lexists(target):
        return None
    try:
        record.summary = _check_done(target, record.spec)
    except ConfigError as exc:
        aside = _set_aside(target)
        where = "it was empty and is removed" if aside is None else f"moved to {aside}"
        return f"{' '.join(str(exc).split())}; {where}"
    record.status = "ok"
    return None


# ----------------------------------------------------------------------------------- table
def _cell(value: Any) -> Any:
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return value


def results_frame(records: list[RunRecord], swept_keys: tuple[str, ...]):  # -> pd.DataFrame
    """One row per run: run_id, status, error, the swept keys, seed, then every summary field
    (sorted by name, as in ``summary.json``)."""
    require("sweep", "a sweep's results table")
    import pandas as pd

    # summary fields in the key order of summary.json, whether read back or just computed
    summary_fields = sorted({k for r in records if r.summary for k in r.summary} - {"seed"})
    rows = []
    for r in records:
        row: dict[str, Any] = {"run_id": r.spec.run_id, "status": r.status, "error": r.error}
        params = r.spec.param_dict()
        for key in swept_keys:
            row[key] = _cell(params[key])
        row["seed"] = r.spec.seed
        summary = r.summary or {}
        for key in summary_fields:
            row[key] = summary.get(key)
        rows.append(row)
    columns = [*RESULT_COLUMNS, *swept_keys, "seed", *summary_fields]
    frame = pd.DataFrame(rows, columns=columns)
    for key in swept_keys:  # mixed kinds (e.g. numbers and words) are stored as text
        kinds = {type(v).__name__ for v in frame[key]}
        if len(kinds - {"int", "float"}) > 0 and len(kinds) > 1:
            frame[key] = frame[key].map(str)
    for key in summary_fields:  # e.g. strategy 1 in some runs and "replan" in others
        kinds = {type(v).__name__ for v in frame[key] if v is not None}
        if len(kinds - {"int", "float"}) > 0 and len(kinds) > 1:
            frame[key] = frame[key].map(lambda v: None if v is None else str(v))
    return frame


def write_results(frame, directory: Path) -> None:
    """Write ``results.parquet`` and ``results.csv`` atomically (temporary file + rename)."""
    write_bytes_atomic(directory / "results.parquet", frame.to_parquet(None, index=False))
    write_text_atomic(directory / "results.csv", frame.to_csv(index=False))


# ---------------------------------------------------------------------------------- client
@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None) -> Iterator[Any]:
    from distributed import Client

    # A lost worker is handled by resubmitting from the client (see run_sweep), the same way for
    # a local and a remote cluster, so the local scheduler gives up on a task at the first loss.
    if scheduler is not None:
        client = connect_scheduler(scheduler)
        try:
            versions = set(client.run(_worker_version).values())
            from ... import __version__

            if versions - {__version__}:
                raise ConfigError(
                    f"--scheduler: workers run swarmcov {', '.join(sorted(versions))}, "
                    f"this client {__version__}; install the same version on every worker"
                )
            yield client
        finally:
            client.close()
        return
    with local_cluster(workers) as cluster:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()


@contextlib.contextmanager
def local_cluster(workers: int | None) -> Iterator[Any]:
    """A Dask ``LocalCluster`` of ``workers`` single-threaded processes on loopback (default:
    one per core), closed on exit."""
    import logging

    import dask
    from distributed import LocalCluster

    n = (os.cpu_count() or 1) if workers is None else workers
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",  # any free port: never clashes with another sweep
            scheduler_kwargs={"dashboard": False},
            silence_logs=logging.ERROR,
        )
    try:
        yield cluster
    finally:
        cluster.close()


def run_sweep(
    sweep: Sweep,
    out: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 3,
    snapshot: bool = True,
    progress: Callable[[int, int, int], None] | None = None,
) -> SweepOutcome:
    """Run every run of ``sweep`` not yet done in ``out``; return the counts.

    Without ``scheduler`` a Dask ``LocalCluster`` of ``workers`` processes (default: the number
    of cores) is started and closed; with ``scheduler`` (``tcp://host:port``) the runs go to
    that cluster. A run whose worker is lost is resubmitted up to ``retries`` times.
    ``progress(done, total, failed)`` is called at the start and whenever a run finishes.
    Ctrl-C (KeyboardInterrupt) stops the sweep after writing the table; it propagates.
    Needs the ``sweep`` extra (:func:`swarmcov.extras.require`).
    """
    require("sweep", "swarmcov sweep")
    if workers is not None and scheduler is not None:
        raise ConfigError("--workers: applies to a local cluster only, not with --scheduler")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: must be >= 1, got {workers}")
    if retries < 0:
        raise ConfigError(f"--retries: must be >= 0, got {retries}")
    directory = Path(out)
    runs = sweep.runs()
    created = not directory.exists()
    _prepare_directory(directory)
    try:
        return _run_in(directory, sweep, runs, workers, scheduler, retries, snapshot, progress)
    except ConfigError:
        if created:  # e.g. an unreachable scheduler: leave nothing behind
            shutil.rmtree(directory, ignore_errors=True)
        raise


def _run_in(
    directory: Path,
    sweep: Sweep,
    runs: list[RunSpec],
    workers: int | None,
    scheduler: str | None,
    retries: int,
    snapshot: bool,
    progress: Callable[[int, int, int], None] | None,
) -> SweepOutcome:
    with _locked(directory):
        check_same_sweep(directory, sweep)  # before anything in it is touched
        runs_dir = directory / "runs"
        _remove_partial(directory)
        records = [RunRecord(spec) for spec in runs]
        damaged = {}
        for record in records:
            problem = _load_done(runs_dir, record)
            if problem is not None:
                damaged[record.spec.run_id] = problem
        skipped = sum(r.status == "ok" for r in records)
        write_json(directory / "sweep.json", sweep.manifest())
        keys = sweep.swept_keys
        write_results(results_frame(records, keys), directory)
        state = {"done": skipped, "failed": 0}
        if progress is not None:
            progress(skipped, len(records), 0)
        todo = [r for r in records if r.status != "ok"]
        try:
            if todo:
                _compute(
                    todo,
                    runs_dir,
                    workers,
                    scheduler,
                    retries,
                    snapshot,
                    records,
                    keys,
                    directory,
                    progress,
                    state,
                )
        except BaseException:  # the table of what is done, unless that fails too (full disk)
            with contextlib.suppress(OSError):
                write_results(results_frame(records, keys), directory)
            raise
        write_results(results_frame(records, keys), directory)
        counts = {s: sum(r.status == s for r in records) for s in ("ok", "failed", "pending")}
        return SweepOutcome(
            total=len(records),
            skipped=skipped,
            ok=counts["ok"],
            failed=counts["failed"],
            pending=counts["pending"],
            directory=directory,
            records=records,
            damaged=damaged,
        )


def _compute(
    todo: list[RunRecord],
    runs_dir: Path,
    workers: int | None,
    scheduler: str | None,
    retries: int,
    snapshot: bool,
    records: list[RunRecord],
    keys: tuple[str, ...],
    directory: Path,
    progress: Callable[[int, int, int], None] | None,
    state: dict[str, int],
) -> None:
    from distributed import as_completed

    with _client(workers, scheduler) as client:

        def submit(record: RunRecord):
            record.attempts += 1
            key = f"swarmcov-run-{record.spec.run_id}-{record.attempts}"
            spec = record.spec
            return client.submit(execute_run, spec.config, spec.seed, snapshot, key=key)

        by_key = {}
        futures = []
        for record in todo:
            fut = submit(record)
            by_key[fut.key] = record
            futures.append(fut)
        pending = as_completed(futures)
        del futures
        last_write = time.monotonic()
        for fut in pending:
            record = by_key.pop(fut.key)
            try:
                outcome = fut.result()
            except Exception as exc:  # the worker died, or the cluster lost the task
                if record.attempts <= retries:
                    new = submit(record)
                    by_key[new.key] = record
                    pending.add(new)
                    continue
                outcome = {
                    "status": "failed",
                    "error": f"{type(exc).__name__}: {exc} (after {record.attempts} attempts)",
                }
            finally:
                fut.release()
            if outcome["status"] == "ok":
                target = runs_dir / record.spec.run_id
                try:
                    _check_done(target, record.spec)
                except ConfigError:
                    if os.path.lexists(target):  # put there meanwhile: kept, not overwritten
                        _set_aside(target)
                    write_files(target, outcome["files"])
                record.status, record.summary, record.error = "ok", outcome["summary"], ""
            else:
                record.status, record.error = "failed", outcome["error"]
                state["failed"] += 1
            state["done"] += 1
            if progress is not None:
                progress(state["done"], len(records), state["failed"])
            now = time.monotonic()
            if now - last_write >= _TABLE_INTERVAL_S:
                write_results(results_frame(records, keys), directory)
                last_write = now
