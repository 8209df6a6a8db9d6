"""Hostile inputs and conditions, as one table: a command line, how its input is set up, and
what must come out -- the exit status, the one line on stderr (a regex), and nothing partial
left on disk (no ``.NAME.tmp-*`` anywhere, no output directory unless the row says so).

Rows run in-process through ``swarmcov.cli.main`` unless they need a real process (a signal):
``how="console"`` runs the installed entry point in a subprocess, ``how="sigint-run"`` sends
Ctrl-C to ``python -m swarmcov.cli`` once its mission is running. ``{tmp}`` in a command line is
the test's directory, ``{scheduler}`` the address of a Dask cluster of one worker process.
To add a case, add a :class:`Row` to ``ROWS``.
"""

from __future__ import annotations

import builtins
import contextlib
import errno
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from fixtures.worlds import scenario1_moved

import swarmcov
import swarmcov.io
from swarmcov.cli import main

FAST = ("--iterations", "2", "--set", "navigation.timeout=0.5")
SWEEP = """scenario = "scenario1"
seeds = 2
[set]
iterations = 2
"navigation.timeout" = 0.5
"""
SWEEP_ARGV = ("sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--scheduler", "{scheduler}")
SWEEP_ARGV += ("--no-snapshot", "--quiet")
RUN_ID = r"[0-9a-f]{16}"


@dataclass
class Ctx:
    """What a row's setup and check get: the test directory, pytest's monkeypatch, the cluster
    address (rows needing ``cluster``), cleanups to run at the end and notes between the two."""

    tmp: Path
    monkeypatch: pytest.MonkeyPatch
    scheduler: str = ""
    cleanups: list[Callable[[], None]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Row:
    id: str
    item: str  # the reliability item the row covers
    argv: tuple[str, ...]
    status: int
    stderr: str | None  # regex the one stderr line must match; None: no stderr line at all
    setup: Callable[[Ctx], None] | None = None
    check: Callable[[Ctx], None] | None = None  # further checks of what is left
    out_left: bool = False  # whether {tmp}/out exists afterwards
    how: str = "inproc"  # "inproc", "console" (import hook), "sigint-run"
    needs: tuple[str, ...] = ()  # "cluster", "tmpfs"
    max_seconds: float | None = None
    xfail: str = ""


# ------------------------------------------------------------------------------ setups
def _write(name: str, data: str | bytes) -> Callable[[Ctx], None]:
    def setup(ctx: Ctx) -> None:
        path = ctx.tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data if isinstance(data, bytes) else data.encode())

    return setup


def _all(*setups: Callable[[Ctx], None]) -> Callable[[Ctx], None]:
    def setup(ctx: Ctx) -> None:
        for s in setups:
            s(ctx)

    return setup


def _no_mission(ctx: Ctx) -> None:
    """The output must be refused before any work: a mission or simulation that starts fails."""
    import swarmcov.mission
    import swarmcov.navigation

    def ran(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the work started before the output directory was checked")

    ctx.monkeypatch.setattr(swarmcov.mission, "run", ran)
    ctx.monkeypatch.setattr(swarmcov.mission, "Mission", ran)
    ctx.monkeypatch.setattr(swarmcov.navigation, "simulate", ran)


class _FullFile:
    """A file on a full disk: half of the first write lands, then ENOSPC."""

    def __init__(self, fh: Any) -> None:
        self.fh = fh

    def write(self, data: bytes) -> int:
        self.fh.write(data[: len(data) // 2])
        self.fh.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __enter__(self) -> _FullFile:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.fh.close()


def _disk_full_for(suffix: str) -> Callable[[Ctx], None]:
    """Writes through swarmcov.io of files named ``*suffix`` fail with ENOSPC part-way."""

    def setup(ctx: Ctx) -> None:
        real = builtins.open

        def fake(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
            fh = real(file, mode, *args, **kwargs)
            if ("w" in mode or "x" in mode) and str(file).endswith(suffix):
                return _FullFile(fh)
            return fh

        ctx.monkeypatch.setattr(swarmcov.io, "open", fake, raising=False)

    return setup


def _tmpfs(ctx: Ctx) -> None:
    """A 64 KiB tmpfs at {tmp}/disk (root only; the row is skipped where mounting fails)."""
    disk = ctx.tmp / "disk"
    disk.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    ctx.cleanups.append(lambda: subprocess.run(["umount", str(disk)], check=True))


def _disk_left_empty(ctx: Ctx) -> None:
    assert sorted(p.name for p in (ctx.tmp / "disk").iterdir()) == []


def _umask(mask: int) -> Callable[[Ctx], None]:
    def setup(ctx: Ctx) -> None:
        old = os.umask(mask)
        ctx.cleanups.append(lambda: os.umask(old))
        ctx.info["umask"] = mask

    return setup


def _modes_follow_umask(ctx: Ctx, directory: Path | None = None) -> None:
    mask = ctx.info["umask"]
    directory = directory or ctx.tmp / "out"
    assert oct(directory.stat().st_mode & 0o777) == oct(0o777 & ~mask)
    files = [p for p in directory.iterdir() if p.is_file()]
    assert files
    for p in files:
        assert oct(p.stat().st_mode & 0o777) == oct(0o666 & ~mask), p


def _sweep_run_modes(ctx: Ctx) -> None:
    runs = [p for p in (ctx.tmp / "out" / "runs").iterdir()]
    assert len(runs) == 2
    for run in runs:
        _modes_follow_umask(ctx, run)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _marker(directory: Path, **owner: Any) -> None:
    directory.mkdir()
    (directory / "posterior.npz").write_bytes(b"half of it")
    (directory / swarmcov.io.OWNER_FILE).write_text(json.dumps(owner))


def _stale_temporaries(where: str) -> Callable[[Ctx], None]:
    """Temporary directories of a killed run (dead owner, or its pid now another process's)
    and ones that must stay (a live owner, another host, no marker)."""

    def setup(ctx: Ctx) -> None:
        base = ctx.tmp / where
        base.mkdir(parents=True, exist_ok=True)
        host, me = socket.gethostname(), os.getpid()
        _marker(base / ".out.tmp-dead", host=host, pid=_dead_pid(), start="0:0")
        _marker(base / ".out.tmp-reused", host=host, pid=me, start="another-boot:1")
        _marker(base / ".other.tmp-dead", host=host, pid=_dead_pid(), start=None)
        live = swarmcov.io._start_token(me)
        _marker(base / ".out.tmp-keep-live", host=host, pid=me, start=live)
        _marker(base / ".out.tmp-keep-host", host="elsewhere", pid=_dead_pid(), start="0:0")
        (base / ".out.tmp-keep-unmarked").mkdir()
        (base / ".out.tmp-keep-unmarked" / "data").write_text("an older swarmcov's")
        ctx.info["base"] = base

    return setup


def _only_live_temporaries_left(ctx: Ctx) -> None:
    left = sorted(p.name for p in ctx.info["base"].iterdir() if ".tmp-" in p.name)
    assert left == [".out.tmp-keep-host", ".out.tmp-keep-live", ".out.tmp-keep-unmarked"]


def _sigint_on(
    module: Any, name: str, when: Callable[..., bool], *, after: bool = False
) -> Callable[[Ctx], None]:
    """Ctrl-C (a real SIGINT to this thread, the main one) when ``module.name`` is called with
    arguments for which ``when`` holds: just before the real function runs, or just after it
    returned (``after``: what it made exists, its caller has not seen it yet). The signal goes
    to this thread (``raise_signal``), not to the process, which the kernel may hand to any of
    its threads: Python would then run the handler only once the main thread next checks, at a
    later point of the code than the row means."""

    def setup(ctx: Ctx) -> None:
        real = getattr(module, name)
        # Python's own handler for the row: a shell starts a background job (`pytest ... &`, or
        # a script's `&` without job control) with SIGINT ignored, and Python keeps it ignored
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        ctx.cleanups.append(lambda: signal.signal(signal.SIGINT, previous))
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, [])
        assert signal.SIGINT not in blocked, "SIGINT is blocked in the main thread"

        def fake(*args: Any, **kwargs: Any) -> Any:
            hit = when(*args, **kwargs)
            if hit and not after:
                ctx.info["signalled"] = True
                signal.raise_signal(signal.SIGINT)
            value = real(*args, **kwargs)
            if hit and after:
                ctx.info["signalled"] = True
                signal.raise_signal(signal.SIGINT)
            return value

        ctx.monkeypatch.setattr(module, name, fake)

    return setup


def _nth_output_dir(n: int) -> Callable[..., bool]:
    calls = {"n": 0}

    def when(*args: Any, prefix: str = "", **kwargs: Any) -> bool:
        if not str(prefix).startswith(".out.tmp-"):
            return False
        calls["n"] += 1
        return calls["n"] == n

    return when


def _holds_output(path: Any, *args: Any, **kwargs: Any) -> bool:
    """A temporary output directory with something written in it (not an empty probe)."""
    p = Path(path)
    if ".tmp-" not in p.name or not p.is_dir():
        return False
    return any(e.name != getattr(swarmcov.io, "OWNER_FILE", "") for e in p.iterdir())


def _compiled(ctx: Ctx) -> None:
    from swarmcov.navigation import compile_kernels

    compile_kernels()  # so that no first-run notice joins the stderr of the row


# ---------------------------------------------------------------------------- sweeps
def _swept(ctx: Ctx) -> list[Path]:
    """A finished sweep of two runs in {tmp}/out; returns its run directories."""
    from swarmcov.experiments.sweep import load_sweep, run_sweep

    path = ctx.tmp / "sweep.toml"
    path.write_text(SWEEP)
    outcome = run_sweep(load_sweep(path), ctx.tmp / "out", scheduler=ctx.scheduler, snapshot=False)
    assert (outcome.ok, outcome.failed) == (2, 0)
    runs = sorted((ctx.tmp / "out" / "runs").iterdir())
    ctx.info["runs"] = runs
    return runs


def _damage(how: Callable[[list[Path]], None]) -> Callable[[Ctx], None]:
    def setup(ctx: Ctx) -> None:
        runs = _swept(ctx)
        how(runs)
        victim = runs[0]
        ctx.info["victim_files"] = (
            {p.name: p.read_bytes() for p in victim.iterdir()} if victim.is_dir() else {}
        )

    return setup


def _truncate(name: str, keep: int) -> Callable[[list[Path]], None]:
    def how(runs: list[Path]) -> None:
        p = runs[0] / name
        p.write_bytes(p.read_bytes()[:keep])

    return how


def _set_summary(**changes: Any) -> Callable[[list[Path]], None]:
    def how(runs: list[Path]) -> None:
        p = runs[0] / "summary.json"
        data = json.loads(p.read_text())
        data.update(changes)
        p.write_text(json.dumps(data))

    return how


def _replace_summary(text: str) -> Callable[[list[Path]], None]:
    return lambda runs: (runs[0] / "summary.json").write_text(text)


def _other_runs_summary(runs: list[Path]) -> None:
    shutil.copy(runs[1] / "summary.json", runs[0] / "summary.json")


def _delete(name: str) -> Callable[[list[Path]], None]:
    return lambda runs: (runs[0] / name).unlink()


def _empty_dir(runs: list[Path]) -> None:
    for p in runs[0].iterdir():
        p.unlink()


def _recomputed(ctx: Ctx) -> None:
    """Every run is done again in place and valid; the damaged one is kept aside as it was."""
    import pandas as pd

    from swarmcov.experiments.sweep.runner import _check_done
    from swarmcov.experiments.sweep.spec import load_sweep

    table = pd.read_parquet(ctx.tmp / "out" / "results.parquet")
    assert list(table["status"]) == ["ok", "ok"]
    for _, row in table.iterrows():  # the table holds each run's summary, nothing missing
        summary = json.loads(
            (ctx.tmp / "out" / "runs" / row["run_id"] / "summary.json").read_text()
        )
        for key, value in summary.items():
            cell = row[key]
            assert (cell is None or pd.isna(cell)) if value is None else cell == value, key
    for spec in load_sweep(ctx.tmp / "sweep.toml").runs():
        _check_done(ctx.tmp / "out" / "runs" / spec.run_id, spec)
    victim = ctx.info["runs"][0]
    asides = sorted(victim.parent.glob(f"{victim.name}.damaged-*"))
    if ctx.info["victim_files"]:
        assert [p.name for p in asides] == [f"{victim.name}.damaged-1"]
        kept = {p.name: p.read_bytes() for p in asides[0].iterdir()}
        assert kept == ctx.info["victim_files"]
    else:
        assert asides == []  # an empty directory holds nothing to keep


def _runs_left(n: int) -> Callable[[Ctx], None]:
    def check(ctx: Ctx) -> None:
        runs = sorted(p.name for p in (ctx.tmp / "out" / "runs").iterdir())
        assert len(runs) == n, runs

    return check


def _stale_in_sweep(ctx: Ctx) -> None:
    _swept(ctx)
    _stale_temporaries("out/runs")(ctx)
    (ctx.tmp / "out" / "runs" / ".x.tmp-legacy").mkdir()  # an older client's: no marker


def _sweep_left_only_live(ctx: Ctx) -> None:
    left = sorted(p.name for p in ctx.info["base"].iterdir() if ".tmp-" in p.name)
    assert left == [".out.tmp-keep-host", ".out.tmp-keep-live"]


# ------------------------------------------------------------------------------- rows
def _damaged(what: str) -> str:
    head = rf"^swarmcov: run {RUN_ID} was damaged, computed again: "
    return rf"{head}.*{what}.*; moved to .*\.damaged-1$"


ROWS = [
    # 1. resuming a sweep whose run directory is damaged
    Row("sweep-truncated-summary", "1", SWEEP_ARGV, 0,
        _damaged(r"summary\.json: malformed JSON"),
        _damage(_truncate("summary.json", 40)), _recomputed, True, needs=("cluster",)),
    Row("sweep-summary-wrong-content", "1", SWEEP_ARGV, 0,
        _damaged(r"summary\.json: missing key"),
        _damage(_replace_summary('{"a": 1}\n')), _recomputed, True, needs=("cluster",)),
    Row("sweep-summary-edited-value", "1", SWEEP_ARGV, 0,
        _damaged(r"final_max_variance is 'oops', the run's files give"),
        _damage(_set_summary(final_max_variance="oops")), _recomputed, True,
        needs=("cluster",)),
    Row("sweep-summary-of-another-run", "1", SWEEP_ARGV, 0,
        # the reader tells the files apart first (their seeds, or the values they give)
        _damaged(r"(holds the run of another configuration or seed|summary\.json: \w+ is .*, "
                 r"the run's files give|seed \d+ is not the seed of summary\.json)"),
        _damage(_other_runs_summary), _recomputed, True, needs=("cluster",)),
    Row("sweep-summary-deleted", "1", SWEEP_ARGV, 0, _damaged(r"missing summary\.json"),
        _damage(_delete("summary.json")), _recomputed, True, needs=("cluster",)),
    Row("sweep-npz-truncated", "1", SWEEP_ARGV, 0,
        _damaged(r"posterior\.npz: not a readable npz archive"),
        _damage(_truncate("posterior.npz", 100)), _recomputed, True, needs=("cluster",)),
    Row("sweep-run-dir-emptied", "1", SWEEP_ARGV, 0,
        rf"^swarmcov: run {RUN_ID} was damaged, computed again: .*it was empty and is removed$",
        _damage(_empty_dir), _recomputed, True, needs=("cluster",)),
    # 4. --out where even root cannot make a directory
    Row("run-out-under-proc", "4", ("run", *FAST, "--out", "/proc/swarmcov-hostile/out"), 2,
        r"^swarmcov: error: --out: cannot create a directory in /proc: ", _no_mission),
    Row("run-out-under-sys", "4", ("run", *FAST, "--out", "/sys/swarmcov-hostile"), 2,
        r"^swarmcov: error: --out: cannot create a directory in /sys: ", _no_mission),
    Row("navigate-out-under-proc", "4", ("navigate", "circle", "--out", "/proc/x/y"), 2,
        r"^swarmcov: error: --out: cannot create a directory in /proc: ", _no_mission),
    Row("sweep-out-under-proc", "4", ("sweep", "{tmp}/sweep.toml", "--out", "/proc/x/out"), 2,
        r"^swarmcov: error: --out: cannot create /proc/x/out: ", _write("sweep.toml", SWEEP)),
    # 8. a full disk
    Row("run-disk-full", "8", ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 1,
        r"^swarmcov: error: no space left on device \(disk full\) writing \S+/out/posterior\.npz$",
        _disk_full_for(".npz")),
    Row("sweep-disk-full", "8", SWEEP_ARGV, 1,
        rf"^swarmcov: error: no space left on device \(disk full\) writing \S+/runs/{RUN_ID}/"
        r"posterior\.npz; finished runs are kept in \S+/out, run the same command to resume$",
        _all(_write("sweep.toml", SWEEP), _disk_full_for(".npz")), _runs_left(0), True,
        needs=("cluster",)),
    Row("run-tmpfs-full", "8", ("run", *FAST, "--quiet", "--out", "{tmp}/disk/out"), 1,
        r"^swarmcov: error: no space left on device \(disk full\) writing \S+/disk/out/\S+$",
        _tmpfs, _disk_left_empty, needs=("tmpfs",)),
    Row("sweep-tmpfs-full", "8",
        ("sweep", "{tmp}/sweep.toml", "--out", "{tmp}/disk/out", "--scheduler", "{scheduler}",
         "--quiet"), 1,
        r"^swarmcov: error: no space left on device \(disk full\) writing \S+; finished runs",
        _all(_write("sweep.toml", SWEEP), _tmpfs),
        lambda ctx: _runs_left(0)(Ctx(ctx.tmp / "disk", ctx.monkeypatch)),
        needs=("cluster", "tmpfs")),
    # 9. temporary directories of killed runs; Ctrl-C while one is made or removed
    Row("run-removes-stale-temporaries", "9", ("run", *FAST, "--quiet", "--out", "{tmp}/out"),
        0, None, _stale_temporaries("."), _only_live_temporaries_left, True),
    Row("sweep-removes-stale-temporaries", "9", SWEEP_ARGV, 0, None, _stale_in_sweep,
        _sweep_left_only_live, True, needs=("cluster",)),
    Row("sigint-mid-run", "9", ("run", "scenario1", "--iterations", "60", "--out", "{tmp}/out"),
        130, r"^swarmcov: interrupted; nothing was written$", how="sigint-run"),
    Row("sigint-while-checking-out", "9", ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 130,
        r"^swarmcov: interrupted; nothing was written$",
        _sigint_on(tempfile, "mkdtemp", _nth_output_dir(1), after=True)),
    Row("sigint-while-making-output-dir", "9", ("run", *FAST, "--quiet", "--out", "{tmp}/out"),
        130, r"^swarmcov: interrupted; nothing was written$",
        _sigint_on(tempfile, "mkdtemp", _nth_output_dir(2), after=True)),
    Row("sigint-while-removing-partial-output", "9",
        ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 130,
        r"^swarmcov: interrupted; nothing was written$",
        _all(_disk_full_for(".npz"), _sigint_on(shutil, "rmtree", _holds_output))),
    # 10. a sweep too big to expand
    Row("sweep-1e8-seeds", "10", SWEEP_ARGV, 2,
        r"^swarmcov: error: \S+: seeds: 100000000 runs exceed the limit of 100000 runs per sweep",
        _write("sweep.toml", 'scenario = "scenario1"\nseeds = 100000000\n'), max_seconds=20),
    Row("sweep-grid-too-big", "10", SWEEP_ARGV, 2,
        r"^swarmcov: error: \S+: 1000 seeds x grid up to \S+: 200000 runs exceed the limit of "
        r"100000 runs per sweep",
        _write("sweep.toml", 'scenario = "scenario1"\nseeds = 1000\n[grid]\n'
               "robots = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11]\n"
               '"navigation.timeout" = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0,\n'
               "  11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0]\n"),
        max_seconds=20),
    # 11. permissions follow the umask
    Row("run-umask-022", "11", ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 0, None,
        _umask(0o022), _modes_follow_umask, True),
    Row("run-umask-077", "11", ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 0, None,
        _umask(0o077), _modes_follow_umask, True),
    Row("sweep-umask-022", "11", SWEEP_ARGV, 0, None,
        _all(_write("sweep.toml", SWEEP), _umask(0o022)), _sweep_run_modes, True,
        needs=("cluster",)),
    # 13. smaller defects
    Row("sigint-during-startup", "13", ("scenarios",), 130,
        r"^swarmcov: interrupted; nothing was written$", how="console"),
    Row("robots-not-an-int", "13", ("run", "--robots", "2.5"), 2,
        r"^swarmcov: error: argument --robots: invalid int value: '2\.5'$"),
    Row("strategy-not-a-choice", "13", ("run", "--strategy", "3"), 2,
        r"^swarmcov: error: argument --strategy: invalid choice: '?3'? \(choose from 1, 2\)$"),
    Row("unknown-command", "13", ("frobnicate",), 2,
        r"^swarmcov: error: argument command: invalid choice: 'frobnicate' \(choose from "),
    Row("run-out-empty", "13", ("run", *FAST, "--quiet", "--out", ""), 2,
        r"^swarmcov: error: argument --out: must not be empty$", _no_mission,
        lambda ctx: (not (ctx.tmp / "swarmcov-runs").exists()) or pytest.fail("wrote")),
    Row("sweep-out-empty", "13", ("sweep", "{tmp}/sweep.toml", "--out", ""), 2,
        r"^swarmcov: error: argument --out: must not be empty$", _write("sweep.toml", SWEEP),
        lambda ctx: sorted(p.name for p in ctx.tmp.iterdir()) == ["sweep.toml"]
        or pytest.fail("wrote")),
    Row("error-after-progress-bar", "13",
        ("run", "scenario3", "--robots", "400", "--iterations", "2", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: robots\.count: 400 robots .* do not fit", _compiled),
    # inputs made safe elsewhere, kept here so that the table covers them
    Row("scenario-not-utf8", "config", ("run", "{tmp}/bad.toml", "--quiet", "--out", "{tmp}/out"),
        2, r"^swarmcov: error: \S+bad\.toml: scenario file is not UTF-8 text",
        _write("bad.toml", b'name = "\xff\xfe"\n')),
    Row("scenario-is-a-directory", "config", ("run", "{tmp}/dir", "--quiet", "--out", "{tmp}/out"),
        2, r"^swarmcov: error: scenario: \S+dir is a directory, not a scenario file",
        lambda ctx: (ctx.tmp / "dir").mkdir()),
    Row("navigate-wrong-types", "config", ("navigate", "{tmp}/nav.toml", "--quiet"), 2,
        r"^swarmcov: error: robots\.starts: must be a list of \[x, y\], got 'abc'$",
        _write("nav.toml", '[robots]\nstarts = "abc"\ngoals = [[0.5, 0.5]]\n')),
    Row("navigate-wrong-type-radius", "config", ("navigate", "{tmp}/nav.toml", "--quiet"), 2,
        r"^swarmcov: error: robots\.radius: must be a finite number > 0, got 'big'$",
        _write("nav.toml", '[robots]\nstarts = [[0.1, 0.1]]\ngoals = [[0.5, 0.5]]\n'
               'radius = "big"\n')),
    Row("set-robots-positions-not-points", "config",
        ("run", "--set", "robots.positions=foo", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: robots\.positions: must be a list of \[x, y\]"),
    Row("set-robots-positions-wrong-count", "config",
        ("run", "--set", "robots.positions=[[0.5, 0.5]]", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: robots\.count: must equal the number of robots\.positions"),
    # a stage's keys are checked by its parameter model's rules before the mission starts
    Row("set-replan-every-zero-steps", "config",
        ("run", "--set", "mission.strategy=replan", "--set", "mission.replan_every_steps=0",
         "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: mission\.replan_every_steps: must be an integer >= 1, got 0$"),
    Row("set-controller-restarts-boolean", "config",
        ("run", "--set", "controller.name=clairvoyant", "--set", "controller.restarts=true",
         "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: controller\.restarts: must be an integer >= 0, got True$"),
    Row("sweep-grid-unknown-stage", "config", SWEEP_ARGV, 2,
        r"^swarmcov: error: \S+: grid\.partition\.method: value 'nosuch': partition\.method: "
        r"must be one of",
        _write("sweep.toml", 'scenario = "scenario1"\nseeds = 1\n[grid]\n'
               '"partition.method" = ["voronoi", "nosuch"]\n')),
]  # fmt: skip


# ------------------------------------------- issue 22: items 11, 13, 14, 15, 16 and 18
def _report_dir(ctx: Ctx, *, benchmark: bool = False) -> None:
    """A sweep directory {tmp}/out with a results table of two finished runs (not run)."""
    from swarmcov.experiments.sweep import load_sweep
    from swarmcov.experiments.sweep.runner import RunRecord, results_frame, write_results

    (ctx.tmp / "sweep.toml").write_text(SWEEP)
    sweep = load_sweep(ctx.tmp / "sweep.toml")
    records = [RunRecord(spec) for spec in sweep.runs()]
    for k, r in enumerate(records):
        r.status, r.summary = "ok", {"seed": r.spec.seed, "mission_time_s": float(k)}
    out = ctx.tmp / "out"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps(sweep.manifest()))
    write_results(results_frame(records, sweep.swept_keys), out)
    if benchmark:
        (out / "benchmark.json").write_text("{}")


def _report_damaged(name: str, data: bytes | None = None, keep: int = 0, **kw: Any):
    def setup(ctx: Ctx) -> None:
        _report_dir(ctx, **kw)
        path = ctx.tmp / "out" / name
        path.write_bytes(path.read_bytes()[:keep] if data is None else data)

    return setup


def _sweep_damaged_tables(ctx: Ctx) -> None:
    runs = _swept(ctx)
    out = runs[0].parent.parent
    (out / "results.parquet").write_bytes((out / "results.parquet").read_bytes()[:200])
    (out / "sweep.json").write_bytes(b"\xff\xfe{")


def _resuming_repairs(ctx: Ctx) -> None:
    """What the message says: the same sweep command again, then the report reads."""
    status = main([a.format(tmp=ctx.tmp, scheduler=ctx.scheduler) for a in SWEEP_ARGV])
    assert status == 0
    assert main(["report", str(ctx.tmp / "out"), "--no-plot"]) == 0


def _repairs(what: str, command: str = "sweep") -> str:
    return (
        rf"^swarmcov: error: report: \S+/out/{what}.*; run the same swarmcov {command} command "
        r"with --out \S+/out again to resume, which rewrites it$"
    )


def _no_sweep(ctx: Ctx) -> None:
    """The input must be refused before any run: a sweep (or a benchmark's) that starts fails."""
    import swarmcov.experiments.benchmark.runner
    import swarmcov.experiments.sweep.runner

    def ran(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the runs started before the input was checked")

    ctx.monkeypatch.setattr(swarmcov.experiments.sweep.runner, "_run_in", ran)
    ctx.monkeypatch.setattr(swarmcov.experiments.benchmark.runner, "run_sweep", ran)


_SEED_RANGE = r"must be an integer in 0 \.\. 2\*\*63 - 1 \(9223372036854775807\)"
_BENCH_SEEDS = """marks = [1.0]
seeds = [0, {seed}]
[[worlds]]
label = "s1"
scenario = "scenario1"
[[controllers]]
name = "lloyd"
"""
_BENCH_WORLD_SEEDS = """marks = [1.0]
seeds = 1
[[worlds]]
label = "drawn"
random = {{ features = 2, robots = 2, size = 16 }}
seeds = [{seed}]
[[controllers]]
name = "lloyd"
"""


ROWS += [
    # 11. swarmcov report on a damaged table or manifest
    Row("report-parquet-truncated", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"results\.parquet: not a readable Parquet table, truncated or damaged \(.+\)"),
        _report_damaged("results.parquet", keep=300), out_left=True),
    Row("report-parquet-garbage", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"results\.parquet: not a readable Parquet table"),
        _report_damaged("results.parquet", b"PAR1" + bytes(range(256)) * 4 + b"PAR1"),
        out_left=True),
    Row("report-parquet-empty", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"results\.parquet: not a readable Parquet table"),
        _report_damaged("results.parquet", b""), out_left=True),
    Row("report-parquet-of-benchmark", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"results\.parquet: not a readable Parquet table", "benchmark"),
        _report_damaged("results.parquet", keep=100, benchmark=True), out_left=True),
    Row("report-sweep-json-truncated", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"sweep\.json: malformed JSON, truncated or damaged \(.+\)"),
        _report_damaged("sweep.json", keep=30), out_left=True),
    Row("report-sweep-json-not-utf8", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"sweep\.json: not UTF-8 text, truncated or damaged"),
        _report_damaged("sweep.json", b'{"swept_keys": ["\xff\xfe"]}'), out_left=True),
    Row("report-sweep-json-not-a-manifest", "r3.11", ("report", "{tmp}/out"), 2,
        _repairs(r"sweep\.json: not a sweep manifest \(swept_keys must be a list of names\)"),
        _report_damaged("sweep.json", b"[1, 2]"), out_left=True),
    Row("report-then-resume-repairs", "r3.11", ("report", "{tmp}/out", "--no-plot"), 2,
        _repairs(r"sweep\.json: not UTF-8 text"), _sweep_damaged_tables, _resuming_repairs,
        out_left=True, needs=("cluster",)),
]  # fmt: skip


def _world_random(*args: str) -> tuple[str, ...]:
    return ("world", "random", *args, "--out", "{tmp}/out")


def _world_export(*args: str) -> tuple[str, ...]:
    return ("world", "export", "scenario2", "--set", "world.obstacles=[]", *args,
            "--out", "{tmp}/out")  # fmt: skip


_RES = r"--resolution: must be a number of metres in \[1e-06, 1e\+06\]"
_SIGMA = r"--sigma: must be MIN MAX with 0\.001 <= MIN <= MAX <= 1\.024e\+06 m \(a map cell"
_PEAK = r"--peak: must be MIN MAX with 0 < MIN <= MAX <= 1e\+12"
_SCALE = (r"--scale: \S+ takes the world's lengths out of range: coordinates must stay within "
          r"\+-1e\+12 m and standard deviations at least 1e-12 m$")  # fmt: skip

ROWS += [
    # 13. world random and world export: every option within its range, named
    Row("world-random-resolution-nan", "r3.13", _world_random("--resolution", "nan"), 2,
        rf"^swarmcov: error: {_RES}, got nan$"),
    Row("world-random-resolution-inf", "r3.13", _world_random("--resolution", "inf"), 2,
        rf"^swarmcov: error: {_RES}, got inf$"),
    Row("world-random-resolution-0", "r3.13", _world_random("--resolution", "0"), 2,
        rf"^swarmcov: error: {_RES}, got 0\.0$"),
    Row("world-random-resolution-1e300", "r3.13", _world_random("--resolution", "1e300"), 2,
        rf"^swarmcov: error: {_RES}, got 1e\+300$"),
    Row("world-random-sigma-1e300", "r3.13", _world_random("--sigma", "1e300", "1e300"), 2,
        rf"^swarmcov: error: {_SIGMA}.*got \[1e\+300, 1e\+300\]$"),
    Row("world-random-sigma-nan", "r3.13", _world_random("--sigma", "nan", "40"), 2,
        rf"^swarmcov: error: {_SIGMA}.*got \[nan, 40\.0\]$"),
    Row("world-random-sigma-1e-300", "r3.13", _world_random("--sigma", "1e-300", "1"), 2,
        rf"^swarmcov: error: {_SIGMA}.*got \[1e-300, 1\.0\]$"),
    Row("world-random-peak-negative", "r3.13", _world_random("--peak", "-5", "-1"), 2,
        rf"^swarmcov: error: {_PEAK}, got \[-5\.0, -1\.0\]$"),
    Row("world-random-peak-zero", "r3.13", _world_random("--peak", "0", "1"), 2,
        rf"^swarmcov: error: {_PEAK}, got \[0\.0, 1\.0\]$"),
    Row("world-random-peak-inf", "r3.13", _world_random("--peak", "1", "inf"), 2,
        rf"^swarmcov: error: {_PEAK}, got \[1\.0, inf\]$"),
    Row("world-random-size-1", "r3.13", _world_random("--size", "1"), 2,
        r"^swarmcov: error: --size: must be an integer >= 2, got 1$"),
    Row("world-random-spacing-too-big", "r3.13", _world_random("--spacing", "1e9"), 2,
        r"^swarmcov: error: --spacing: must be a number of metres in \(0, 256\] \(at least 4 "
        r"grid cells along the side of 1024 m\), got 1000000000\.0$"),
    Row("world-random-spacing-nan", "r3.13", _world_random("--spacing", "nan"), 2,
        r"^swarmcov: error: --spacing: must be a number of metres in \(0, 256\].*got nan$"),
    Row("world-export-scale-nan", "r3.13", _world_export("--scale", "nan"), 2,
        r"^swarmcov: error: argument --scale: must be a finite number > 0, got nan$"),
    Row("world-export-scale-1e300", "r3.13", _world_export("--scale", "1e300"), 2,
        rf"^swarmcov: error: {_SCALE}"),
    Row("world-export-scale-1e-320", "r3.13", _world_export("--scale", "1e-320"), 2,
        rf"^swarmcov: error: {_SCALE}"),
]  # fmt: skip


def _floor(resolution: str, origin: str = "[0.0, 0.0, 0.0]") -> Callable[[Ctx], None]:
    """{tmp}/floor.yaml: a free map of 20 x 20 pixels with these values as written."""
    return _all(_write("floor.pgm", b"P5\n20 20\n255\n" + bytes([254]) * 400),
                _write("floor.yaml", f"image: floor.pgm\nresolution: {resolution}\n"
                                     f"origin: {origin}\n"))  # fmt: skip


_MAP_RUN = ("run", *FAST, "--set", "world.map={tmp}/floor.yaml", "--quiet", "--out", "{tmp}/out")

ROWS += [
    # 14. occupancy-map YAML: what ROS's map_server reads, at magnitudes the geometry resolves
    Row("map-resolution-5e-2", "r3.14", _MAP_RUN, 0, None, _floor("5e-2"), out_left=True),
    Row("map-resolution-5E-2-origin-1e-1", "r3.14", _MAP_RUN, 0, None,
        _floor("5E-2", "[-1e-1, +1e-1, 0]"), out_left=True),
    Row("map-resolution-1e306", "r3.14", _MAP_RUN, 2,
        r"^swarmcov: error: world\.map: \S+/floor\.yaml: resolution must be a cell side of 1e-06 "
        r"to 1e\+06 m, got 1e\+306$", _all(_floor("1.0e+306"), _no_mission)),
    Row("map-resolution-1e-300", "r3.14", _MAP_RUN, 2,
        r"^swarmcov: error: world\.map: \S+/floor\.yaml: resolution must be a cell side of 1e-06 "
        r"to 1e\+06 m, got 1e-300$", _all(_floor("1.0e-300"), _no_mission)),
    Row("map-origin-1e12", "r3.14", _MAP_RUN, 2,
        r"^swarmcov: error: world\.map: \S+/floor\.yaml: coordinates up to 1e\+12 are 0\.000122 "
        r"apart in float64, too coarse for cells of 0\.05 m: a cell must span at least 65536 such "
        r"spacings \(8 m\) for the clearance guarantee; move the origin nearer to 0 or use larger "
        r"cells$", _all(_floor("0.05", "[1.0e+12, 0.0, 0.0]"), _no_mission)),
]  # fmt: skip


_PRISTINE: dict[int, Path] = {}


def _pristine(seed: int) -> Path:
    """A finished run of Scenario 1 (2 iterations) with this seed, made once per process."""
    if seed not in _PRISTINE:
        import atexit

        from swarmcov.config import apply_overrides
        from swarmcov.scenarios import load_scenario

        base = Path(tempfile.mkdtemp(prefix="swarmcov-hostile-runs-"))
        atexit.register(shutil.rmtree, base, True)
        config = apply_overrides(load_scenario("scenario1"), ["iterations=2", FAST[3]])
        _PRISTINE[seed] = swarmcov.run(config, seed=seed).save(base / "run", snapshot=False)
    return _PRISTINE[seed]


def _run_damaged(name: str, member: str = "", index: Any = (), value: Any = None,
                 other: bool = False) -> Callable[[Ctx], None]:  # fmt: skip
    """{tmp}/run: a copy of a finished run with one value of ``name`` set (an npz member), or
    ``name`` replaced by the file of a run of another seed (``other``)."""

    def setup(ctx: Ctx) -> None:
        import numpy as np

        from swarmcov.record import npz_bytes
        from swarmcov.record.reader import read_npz

        shutil.copytree(_pristine(0), ctx.tmp / "run")
        path = ctx.tmp / "run" / name
        if other:
            path.write_bytes((_pristine(1) / name).read_bytes())
            return
        arrays = read_npz(path)
        a = np.array(arrays[member])
        a[index] = value
        path.write_bytes(npz_bytes(**{**arrays, member: a}))

    return setup


def _nothing_drawn(ctx: Ctx) -> None:
    drawn = [p.name for p in ctx.tmp.iterdir() if p.name not in ("run", "out")]
    assert drawn == [] and not (ctx.tmp / "run" / "figures").exists(), drawn


_VIEW = ("view", "{tmp}/run", "--out", "{tmp}/page.html", "--quiet")
_PLOT = ("plot", "{tmp}/run", "--out", "{tmp}/out", "--quiet")
_ANIMATE = ("animate", "{tmp}/run", "--out", "{tmp}/run.gif", "--quiet")
_ITERATION = (r"^swarmcov: error: \S+/run/trajectory\.npz: iteration\[\d+\] is 1000000000000, "
              r"not an iteration of metrics\.csv \(0 \.\. 2\)$")  # fmt: skip
_POSITION = (r"^swarmcov: error: \S+/run/trajectory\.npz: positions\[2, 1\] is \[1e\+300, \S+\], "
             r"outside the domain \[0\.0, 1\.0, 0\.0, 1\.0\]$")  # fmt: skip
_LABEL = (r"^swarmcov: error: \S+/run/history\.npz: labels\[1, 2, 3\] is 1000, not a robot index "
          r"or -1 \(-1 \.\. 7\)$")  # fmt: skip

ROWS += [
    # 16. damaged values in a run directory, files of another run: every reader refuses them
    Row("view-iteration-1e12", "r3.16", _VIEW, 2, _ITERATION,
        _run_damaged("trajectory.npz", "iteration", -1, 10**12), _nothing_drawn),
    Row("plot-iteration-1e12", "r3.16", _PLOT, 2, _ITERATION,
        _run_damaged("trajectory.npz", "iteration", -1, 10**12), _nothing_drawn),
    Row("plot-positions-1e300", "r3.16", _PLOT, 2, _POSITION,
        _run_damaged("trajectory.npz", "positions", (2, 1, 0), 1e300), _nothing_drawn),
    Row("animate-positions-1e300", "r3.16", _ANIMATE, 2, _POSITION,
        _run_damaged("trajectory.npz", "positions", (2, 1, 0), 1e300), _nothing_drawn),
    Row("view-labels-1000", "r3.16", _VIEW, 2, _LABEL,
        _run_damaged("history.npz", "labels", (1, 2, 3), 1000), _nothing_drawn),
    Row("plot-labels-1000", "r3.16", _PLOT, 2, _LABEL,
        _run_damaged("history.npz", "labels", (1, 2, 3), 1000), _nothing_drawn),
    Row("animate-labels-1000", "r3.16", _ANIMATE, 2, _LABEL,
        _run_damaged("history.npz", "labels", (1, 2, 3), 1000), _nothing_drawn),
    Row("view-measurements-of-another-run", "r3.16", _VIEW, 2,
        r"^swarmcov: error: \S+/run/measurements\.csv: row \d+ has robot \d+ measure at \S+, \S+ "
        r"in iteration 2, where trajectory\.npz never has it \(the file is of another run\)$",
        _run_damaged("measurements.csv", other=True), _nothing_drawn),
    Row("plot-summary-of-another-run", "r3.16", _PLOT, 2,
        r"^swarmcov: error: \S+/run/(summary\.json: \w+ is .+, the run's files give .+|"
        r"config\.toml: seed 0 is not the seed of summary\.json \(1\).*)$",
        _run_damaged("summary.json", other=True), _nothing_drawn),
]  # fmt: skip


def _no_compute(ctx: Ctx) -> None:
    """No run may start: the sweep engine's computing fails."""
    import swarmcov.experiments.sweep.runner

    def ran(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the runs started in a directory of another sweep")

    ctx.monkeypatch.setattr(swarmcov.experiments.sweep.runner, "_compute", ran)


def _keep_bytes(ctx: Ctx) -> None:
    ctx.info["kept"] = _out_bytes(ctx)


def _out_bytes(ctx: Ctx) -> dict[Path, bytes]:
    files = (p for p in (ctx.tmp / "out").rglob("*") if p.is_file() and p.name != ".sweep.lock")
    return {p: p.read_bytes() for p in files}


def _bytes_kept(ctx: Ctx) -> None:
    now = _out_bytes(ctx)
    assert now == ctx.info["kept"], sorted(str(p) for p in set(now) ^ set(ctx.info["kept"]))


_BENCH_A = """marks = [1.0]
seeds = 1
[[worlds]]
label = "s1"
scenario = "scenario1"
[[controllers]]
name = "{controller}"
"""


def _benchmark_dir(ctx: Ctx) -> None:
    """{tmp}/out: the manifests of a benchmark of lloyd (not run), {tmp}/b.toml one of ucb."""
    from swarmcov.experiments.benchmark import load_benchmark

    (ctx.tmp / "a.toml").write_text(_BENCH_A.format(controller="lloyd"))
    (ctx.tmp / "b.toml").write_text(_BENCH_A.format(controller="ucb"))
    bench = load_benchmark(ctx.tmp / "a.toml")
    (ctx.tmp / "out" / "sweep" / "runs").mkdir(parents=True)
    (ctx.tmp / "out" / "benchmark.json").write_text(json.dumps(bench.manifest()))
    (ctx.tmp / "out" / "sweep" / "sweep.json").write_text(json.dumps(bench.sweep().manifest()))


_OTHER_SWEEP = (r"^swarmcov: error: --out: \S+/out(/sweep)? holds another sweep: its sweep\.json "
                r"has {key} = {have}, \S+ has {want}; resume it with the file it was made with "
                r"\(adding seeds or grid values to it is fine\), or choose a new --out for this "
                r"one$")  # fmt: skip

ROWS += [
    # 18. a sweep or a benchmark of another file into an existing directory
    Row("sweep-other-file-into-sweep-dir", "r3.18",
        ("sweep", "{tmp}/other.toml", "--out", "{tmp}/out", "--quiet"), 2,
        _OTHER_SWEEP.format(key="seeds", have=r"\[0, 1\]", want=r"\[5, 6\]"),
        _all(_report_dir, _write("other.toml", SWEEP.replace("seeds = 2", "seeds = [5, 6]")),
             _keep_bytes, _no_compute), _bytes_kept, out_left=True),
    Row("sweep-other-grid-into-sweep-dir", "r3.18",
        ("sweep", "{tmp}/other.toml", "--out", "{tmp}/out", "--quiet"), 2,
        _OTHER_SWEEP.format(key="grid", have=r"\{\}", want=r"\{'robots\.count': \[3, 4\]\}"),
        _all(_report_dir, _write("other.toml", SWEEP + "[grid]\nrobots = [3, 4]\n"),
             _keep_bytes, _no_compute), _bytes_kept, out_left=True),
    Row("benchmark-other-file-into-benchmark-dir", "r3.18",
        ("benchmark", "{tmp}/b.toml", "--out", "{tmp}/out", "--quiet"), 2,
        _OTHER_SWEEP.format(key=r"benchmark\.controllers", have=r"\[\{'label': 'lloyd'.*\}\]",
                            want=r"\[\{'label': 'ucb'.*\}\]"),
        _all(_benchmark_dir, _keep_bytes, _no_compute), _bytes_kept, out_left=True),
]  # fmt: skip


ROWS += [
    # 15. seeds: one range, 0 .. 2**63 - 1, everywhere
    Row("run-seed-2-70", "r3.15", ("run", *FAST, "--seed", str(2**70), "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --seed: {_SEED_RANGE}, got {2**70}$", _no_mission),
    Row("run-seed-2-63", "r3.15", ("run", *FAST, "--seed", str(2**63), "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --seed: {_SEED_RANGE}, got {2**63}$", _no_mission),
    Row("run-seed-negative", "r3.15", ("run", *FAST, "--seed", "-1", "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --seed: {_SEED_RANGE}, got -1$", _no_mission),
    Row("sweep-seed-list-2-70", "r3.15",
        ("sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--quiet"), 2,
        rf"^swarmcov: error: \S+sweep\.toml: seeds: each seed {_SEED_RANGE}, got {2**70}$",
        _all(_no_sweep, _write("sweep.toml", f'scenario = "scenario1"\nseeds = [1, {2**70}]\n'))),
    Row("benchmark-seed-list-2-64", "r3.15",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        rf"^swarmcov: error: \S+bench\.toml: seeds: each seed {_SEED_RANGE}, got {2**64}$",
        _all(_no_sweep, _write("bench.toml", _BENCH_SEEDS.format(seed=2**64)))),
    Row("benchmark-world-seed-2-70", "r3.15",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        rf"^swarmcov: error: \S+bench\.toml: worlds\[0\]\.seeds: each seed {_SEED_RANGE}, "
        rf"got {2**70}$",
        _all(_no_sweep, _write("bench.toml", _BENCH_WORLD_SEEDS.format(seed=2**70)))),
    Row("world-random-seed-2-70", "r3.15",
        ("world", "random", "--seed", str(2**70), "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --seed: {_SEED_RANGE}, got {2**70}$"),
]  # fmt: skip


# ------------------------------------------------- issue 22: items 5, 6, 7, 8, 9 and 12
# (5, Mission.step all or nothing: tests/test_mission.py, test_an_interrupted_step_is_rolled_back
# and the two after it; 8's Gym obs_size and PettingZoo window: tests/test_envs.py,
# test_observation_and_window_sizes_go_through_the_memory_check)
def _fast_connect(ctx: Ctx) -> None:
    import swarmcov.experiments.sweep.runner

    ctx.monkeypatch.setattr(swarmcov.experiments.sweep.runner, "CONNECT_TIMEOUT", 1.0)


def _not_a_scheduler(kind: str) -> Callable[[Ctx], None]:
    """{scheduler}: a free loopback port where no Dask scheduler is: ``http`` (Python's HTTP
    server, as a dashboard port), ``garbage`` (a server that sends an HTTP reply at once and
    keeps the connection open) or ``closed`` (nothing listens). The connection timeout is 1 s."""
    import http.server
    import socketserver
    import threading

    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:
            pass

    class Garbage(socketserver.BaseRequestHandler):
        def handle(self) -> None:
            self.request.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            self.request.settimeout(30)
            with contextlib.suppress(OSError):
                while self.request.recv(4096):
                    pass

    def setup(ctx: Ctx) -> None:
        _fast_connect(ctx)
        if kind == "closed":
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                port = s.getsockname()[1]
        else:
            if kind == "http":
                server: Any = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
            else:
                server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Garbage)
            server.daemon_threads = True
            threading.Thread(target=server.serve_forever, daemon=True).start()
            ctx.cleanups.append(server.server_close)
            ctx.cleanups.append(server.shutdown)
            port = server.server_address[1]
        ctx.scheduler = f"tcp://127.0.0.1:{port}"

    return setup


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose header (IHDR, CRCs right) claims ``width x height`` 8-bit gray pixels and
    whose data holds almost none of them."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    data = chunk(b"IDAT", zlib.compress(bytes(100)))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + data + chunk(b"IEND", b"")


def _npy_header(shape: tuple[int, ...]) -> bytes:
    import io

    import numpy as np

    fh = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(fh, header)
    return fh.getvalue() + bytes(64)


def _map(image: bytes, suffix: str = ".pgm") -> Callable[[Ctx], None]:
    yaml = f"image: map{suffix}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"
    return _all(_write(f"map{suffix}", image), _write("floor.yaml", yaml))


def _raster(name: str, data: bytes) -> Callable[[Ctx], None]:
    scenario = f'name = "r"\n[field]\nkind = "raster"\nfile = "{name}"\n'
    return _all(_write(name, data), _write("r.toml", scenario))


def _memory_limit(nbytes: str) -> Callable[[Ctx], None]:
    return lambda ctx: ctx.monkeypatch.setenv("SWARMCOV_MEMORY_LIMIT", nbytes)


def _fifo(name: str) -> Callable[[Ctx], None]:
    """A named pipe at {tmp}/NAME: reading it would block until a writer comes, forever."""
    return lambda ctx: os.mkfifo(ctx.tmp / name)


_SWEEP_AT = ("sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out", "--no-snapshot", "--quiet")
_NO_ANSWER = r"^swarmcov: error: --scheduler: no Dask scheduler answered at tcp://127\.0\.0\.1:\d+ "
_NOT_ADDRESS = r" is not a scheduler address; give tcp://HOST:PORT \(or tls://, ws://, wss://, or "
_BENCH = """marks = [1.0]
seeds = 1
[[worlds]]
label = "s1"
scenario = "scenario1"
[[controllers]]
name = "lloyd"
"""

ROWS += [
    # 6. --scheduler: bounded connection time, the address's form checked first
    Row("sweep-scheduler-answers-http", "r3.6", (*_SWEEP_AT, "--scheduler", "{scheduler}"), 2,
        _NO_ANSWER + r"within 1 s$", _all(_write("sweep.toml", SWEEP), _not_a_scheduler("http")),
        max_seconds=15),
    Row("sweep-scheduler-replies-http-at-once", "r3.6",
        (*_SWEEP_AT, "--scheduler", "{scheduler}"), 2,
        r"^swarmcov: error: --scheduler: (no Dask scheduler answered at \S+ within 1 s|"
        r"tcp://\S+ did not answer as a Dask scheduler \(\w+\))$",
        _all(_write("sweep.toml", SWEEP), _not_a_scheduler("garbage")), max_seconds=15),
    Row("sweep-scheduler-closed-port", "r3.6", (*_SWEEP_AT, "--scheduler", "{scheduler}"), 2,
        _NO_ANSWER + r"within 1 s$", _all(_write("sweep.toml", SWEEP), _not_a_scheduler("closed")),
        max_seconds=15),
    Row("sweep-scheduler-empty", "r3.6", (*_SWEEP_AT, "--scheduler", ""), 2,
        r"^swarmcov: error: --scheduler: ''" + _NOT_ADDRESS + r"HOST:PORT\)$",
        _all(_write("sweep.toml", SWEEP), _no_sweep)),
    Row("sweep-scheduler-notaurl", "r3.6", (*_SWEEP_AT, "--scheduler", "notaurl"), 2,
        r"^swarmcov: error: --scheduler: 'notaurl'" + _NOT_ADDRESS,
        _all(_write("sweep.toml", SWEEP), _no_sweep)),
    Row("sweep-scheduler-port-out-of-range", "r3.6",
        (*_SWEEP_AT, "--scheduler", "tcp://127.0.0.1:70000"), 2,
        r"^swarmcov: error: --scheduler: 'tcp://127\.0\.0\.1:70000'" + _NOT_ADDRESS,
        _all(_write("sweep.toml", SWEEP), _no_sweep)),
    Row("benchmark-scheduler-notaurl", "r3.6",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet", "--scheduler", "x"),
        2, r"^swarmcov: error: --scheduler: 'x'" + _NOT_ADDRESS,
        _all(_write("bench.toml", _BENCH), _no_sweep)),
    Row("reproduce-scheduler-notaurl", "r3.6",
        ("reproduce", "--quick", "--out", "{tmp}/out", "--quiet", "--scheduler", "a b:1"), 2,
        r"^swarmcov: error: --scheduler: 'a b:1'" + _NOT_ADDRESS, _no_sweep),
    # 7. decompression bombs: the header's size against the memory limit before decoding
    Row("run-map-pgm-bomb", "r3.7",
        ("run", "--set", "world.map={tmp}/floor.yaml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: world\.map: \S+floor\.yaml: image \S+map\.pgm: its header claims "
        r"more than 178956970 pixels, more than swarmcov decodes \(a damaged file, or a "
        r"decompression bomb\)$", _all(_no_mission, _map(b"P5\n20000 20000\n255\n" + bytes(99)))),
    Row("run-map-png-bomb", "r3.7",
        ("run", "--set", "world.map={tmp}/floor.yaml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: world\.map: \S+floor\.yaml: image \S+map\.png: its header claims "
        r"more than", _all(_no_mission, _map(_png_header(20000, 20000), ".png"))),
    Row("run-map-pgm-over-memory-limit", "r3.7",
        ("run", "--set", "world.map={tmp}/floor.yaml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: world\.map: \S+floor\.yaml: image \S+map\.pgm of 3000 x 3000 "
        r"pixels: reading it needs about 412\.0 MiB of memory, more than the limit of 95\.4 MiB "
        r"\(SWARMCOV_MEMORY_LIMIT\)$",
        _all(_no_mission, _memory_limit("1e8"), _map(b"P5\n3000 3000\n255\n" + bytes(99)))),
    Row("run-raster-png-bomb", "r3.7", ("run", "{tmp}/r.toml", "--quiet", "--out", "{tmp}/out"),
        2, r"^swarmcov: error: field\.file: image \S+big\.png: its header claims more than "
        r"178956970 pixels", _raster("big.png", _png_header(20000, 20000))),
    Row("run-raster-png-over-memory-limit", "r3.7",
        ("run", "{tmp}/r.toml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: field\.file: image \S+big\.png of 3000 x 3000 pixels: reading it "
        r"needs about 412\.0 MiB of memory, more than the limit of 95\.4 MiB",
        _all(_memory_limit("1e8"), _raster("big.png", _png_header(3000, 3000)))),
    Row("run-raster-npy-header-huge", "r3.7",
        ("run", "{tmp}/r.toml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: field\.file: \S+big\.npy: an array of 200000 x 200000: reading it "
        r"needs about 894\.1 GiB of memory, more than the limit of",
        _raster("big.npy", _npy_header((200000, 200000)))),
    # 8. every size through the memory and run-count checks, the option or key named
    Row("world-random-1e8-features", "r3.8",
        ("world", "random", "--features", "100000000", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: --features: a world of 100000000 features, 32 robots and a 1024 x "
        r"1024 map needs about [\d.]+ GiB of memory, more than the limit of .*; the largest part "
        r"is the features \([\d.]+ GiB\), which shrinks with --features$", max_seconds=20),
    Row("world-random-1e8-robots", "r3.8",
        ("world", "random", "--robots", "100000000", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: --robots: a world of .* needs about [\d.]+ PiB of memory, .*the "
        r"largest part is the navigator .*, which shrinks with --robots$", max_seconds=20),
    Row("world-random-1e7-size", "r3.8",
        ("world", "random", "--size", "10000000", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: --size: a world of .* and a 10000000 x 10000000 map needs about "
        r".*the largest part is the map .*, which shrinks with --size$", max_seconds=20),
    Row("run-coverage-control-map-1e7", "r3.8",
        ("run", "{tmp}/cc.toml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: field\.map_size: a world map of 10000000 x 10000000 cells needs "
        r"about [\d.]+ PiB of memory, more than the limit of",
        _all(_write("world.env", "BND\n0.5 0.5 0.1 0.1 0 1\n"),
             _write("cc.toml", 'name = "cc"\n[field]\nkind = "coverage_control"\n'
                    'file = "world.env"\nmap_size = 10000000\n')), max_seconds=20),
    Row("navigate-circle-1e8-robots", "r3.8",
        ("navigate", "circle", "--robots", "100000000", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: robots: a navigation of 100000000 robots for up to \d+ steps needs "
        r"about [\d.]+ PiB of memory, more than the limit of .*; the largest part is the frames "
        r"\(.*\), which shrinks with robots or max_steps$", _no_mission, max_seconds=20),
    Row("navigate-blocks-4e6-robots", "r3.8",
        ("navigate", "blocks", "--robots", "4000000", "--quiet"), 2,
        r"^swarmcov: error: robots: a navigation of 4000000 robots for up to \d+ steps needs "
        r"about [\d.]+ TiB", _no_mission, max_seconds=20),
    Row("navigate-file-1e15-steps", "r3.8", ("navigate", "{tmp}/nav.toml", "--quiet"), 2,
        r"^swarmcov: error: robots: a navigation of 2 robots for up to 1000000000000000 steps "
        r"needs about [\d.]+ PiB of memory",
        _all(_no_mission, _write("nav.toml", "[robots]\nstarts = [[10, 10], [90, 90]]\n"
             "goals = [[90, 90], [10, 10]]\n[navigation]\nmax_steps = 1000000000000000\n")),
        max_seconds=20),
    Row("benchmark-1e6-seeds", "r3.8",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: seeds: 1 worlds x 1 controllers x 1000000 seeds: "
        r"1000000 runs exceed the limit of 100000 runs per sweep",
        _all(_no_sweep, _write("bench.toml", _BENCH.replace("seeds = 1", "seeds = 1000000"))),
        max_seconds=20),
    Row("benchmark-drawn-worlds-x-seeds", "r3.8",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: seeds: 1001 worlds x 1 controllers x 1000 seeds: "
        r"1001000 runs exceed the limit of 100000 runs per sweep",
        _all(_no_sweep, _write("bench.toml", _BENCH.replace("seeds = 1", "seeds = 1000") +
             '[[worlds]]\nlabel = "d"\nrandom = { features = 2, robots = 2, size = 16 }\n'
             "seeds = 1000\n")), max_seconds=20),
    Row("benchmark-seeds-option-2e5", "r3.8",
        ("benchmark", "{tmp}/bench.toml", "--seeds", "200000", "--out", "{tmp}/out", "--quiet"),
        2, r"^swarmcov: error: --seeds: 1 worlds x 1 controllers x 200000 seeds: 200000 runs "
        r"exceed the limit of 100000 runs per sweep",
        _all(_no_sweep, _write("bench.toml", _BENCH)), max_seconds=20),
    Row("benchmark-1e5-robots-memory", "r3.8",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: world 's1', controller 'lloyd': robots\.count: the "
        r"run needs about [\d.]+ GiB of memory, more than the limit of",
        _all(_no_sweep, _write("bench.toml", _BENCH + "[set]\nrobots = 100000\n")),
        max_seconds=20),
    # 9. a benchmark's cost curves bounded when the file is read
    Row("benchmark-curve-step-inf", "r3.9",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: curve_step: must be a finite time > 0 \(s\), got inf$",
        _all(_no_sweep, _write("bench.toml", "curve_step = inf\n" + _BENCH))),
    Row("benchmark-curve-step-1e-7", "r3.9",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: curve_step: 1e-07 s up to the last mark \(1 s\) "
        r"gives cost curves of 10000001 points, more than 10000; set curve_step >= 0\.00010001 s "
        r"or lower the marks$",
        _all(_no_sweep, _write("bench.toml", "curve_step = 1e-7\n" + _BENCH))),
    Row("benchmark-mark-1e15", "r3.9",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: curve_step: 1 s up to the last mark \(1e\+15 s\) "
        r"gives cost curves of 1000000000000001 points, more than 10000",
        _all(_no_sweep, _write("bench.toml", _BENCH.replace("[1.0]", "[1e15]")))),
    Row("benchmark-2000-marks", "r3.9",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: marks: 2000 marks, more than 1000$",
        _all(_no_sweep, _write("bench.toml", _BENCH.replace(
            "[1.0]", str([float(k) for k in range(1, 2001)]))))),
    Row("benchmark-curves-over-memory-limit", "r3.9",
        ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+bench\.toml: curve_step: cost curves of 1001 points \(curve_step "
        r"0\.1 s up to 100 s\) for 100 runs needs about 6\.1 MiB of memory, more than the limit "
        r"of 976\.6 KiB \(SWARMCOV_MEMORY_LIMIT\)$",
        _all(_no_sweep, _memory_limit("1e6"), _write("bench.toml", "curve_step = 0.1\n" +
             _BENCH.replace("[1.0]", "[100.0]").replace("seeds = 1", "seeds = 100")))),
    # 12. special files refused, as run, navigate and benchmark refuse them, by every reader
    Row("sweep-dev-zero", "r3.12", ("sweep", "/dev/zero", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: /dev/zero: is a character device, not a sweep file; give a regular "
        r"file$", max_seconds=20),
    Row("sweep-fifo", "r3.12", ("sweep", "{tmp}/fifo", "--out", "{tmp}/out", "--quiet"), 2,
        r"^swarmcov: error: \S+/fifo: is a named pipe \(FIFO\), not a sweep file; give a "
        r"regular file$", _fifo("fifo"), max_seconds=20),
    Row("sweep-scenario-fifo", "r3.12", ("sweep", "{tmp}/sweep.toml", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: \S+sweep\.toml: scenario: \S+/s\.toml: is a named pipe \(FIFO\), not "
        r"a scenario file; give a regular file$",
        _all(_fifo("s.toml"), _write("sweep.toml", 'scenario = "s.toml"\nseeds = 1\n')),
        max_seconds=20),
    Row("world-export-fifo", "r3.12", ("world", "export", "{tmp}/w.toml", "--out", "{tmp}/out"),
        2, r"^swarmcov: error: scenario: \S+/w\.toml: is a named pipe \(FIFO\), not a "
        r"scenario file; give a regular file$", _fifo("w.toml"), max_seconds=20),
    Row("run-map-image-fifo", "r3.12",
        ("run", "--set", "world.map={tmp}/floor.yaml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: world\.map: \S+floor\.yaml: \S+/map\.pgm: is a named pipe "
        r"\(FIFO\), not a map image; give a regular file$",
        _all(_no_mission, _fifo("map.pgm"),
             _write("floor.yaml", "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")),
        max_seconds=20),
    Row("run-map-dev-zero", "r3.12",
        ("run", "--set", "world.map=/dev/zero", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: world\.map: /dev/zero: is a character device, not a map file; give "
        r"a regular file$", _no_mission, max_seconds=20),
    Row("run-raster-fifo", "r3.12", ("run", "{tmp}/r.toml", "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: field\.file: \S+/big\.png: is a named pipe \(FIFO\), not a raster "
        r"file; give a regular file$",
        _all(_fifo("big.png"), _write("r.toml", 'name = "r"\n[field]\nkind = "raster"\n'
                                      'file = "big.png"\n')), max_seconds=20),
    Row("run-positions-file-fifo", "r3.12",
        ("run", "--set", "robots.start=file", "--set", "robots.positions_file={tmp}/p.pos",
         "--quiet", "--out", "{tmp}/out"), 2,
        r"^swarmcov: error: robots\.positions_file: \S+/p\.pos: is a named pipe \(FIFO\), not "
        r"a positions file; give a regular file$", _fifo("p.pos"), max_seconds=20),
]  # fmt: skip


# ----------------------------------------------- issue 22: items 1, 2, 3, 4 and 10 (paths)
_BENCH_ARGV = ("benchmark", "{tmp}/bench.toml", "--out", "{tmp}/out", "--scheduler",
               "{scheduler}", "--quiet")  # fmt: skip
_BENCH_TINY = """seeds = 1
marks = [1.0]
[set]
"mission.time_limit_s" = 1.0
iterations = 2
strategy = "replan"
"mission.replan_every_steps" = 3
{worlds}
[[controllers]]
name = "lloyd"
"""
_RANDOM_WORLD = """[[worlds]]
label = {label}
random = {{ features = 2, robots = 2, size = 16 }}
seeds = [0]
"""
_SCENARIO_WORLD = """[[worlds]]
label = {label}
scenario = "scenario1"
set = {{ robots = {robots} }}
"""
_LINK_DANGLING = r"is a symbolic link to \S+/nowhere\S*, which does not exist; create it, or "
_LINK_DANGLING += "remove the link$"


def _bench_labels(world: str, *labels: str) -> Callable[[Ctx], None]:
    """{tmp}/bench.toml: a tiny benchmark of one world table per label (``{tmp}`` in a label
    is the test's directory), of 2, 3, ... robots (so that no two are the same run)."""

    def setup(ctx: Ctx) -> None:
        tables = "".join(
            world.format(label=json.dumps(label.format(tmp=ctx.tmp)), robots=2 + k)
            for k, label in enumerate(labels)
        )
        (ctx.tmp / "bench.toml").write_text(_BENCH_TINY.format(worlds=tables))

    return setup


def _only_in_out(*labels: str) -> Callable[[Ctx], None]:
    """Nothing but bench.toml and out in {tmp}; the random worlds' folders in out/worlds, the
    figures in out/figures, the labels in the results as written."""

    def check(ctx: Ctx) -> None:
        import pandas as pd

        assert sorted(p.name for p in ctx.tmp.iterdir()) == ["bench.toml", "out"]
        worlds = {label.format(tmp=ctx.tmp) + "-s0" for label in labels}
        table = pd.read_parquet(ctx.tmp / "out" / "results.parquet")
        assert set(table["world"]) == worlds and (table["status"] == "ok").all()
        folders = list((ctx.tmp / "out" / "worlds").iterdir())
        assert len(folders) == len(worlds)
        for folder in folders:
            assert (folder / "world.env").is_file() and not folder.name.startswith(".")
        assert len(list((ctx.tmp / "out" / "figures").glob("*.png"))) == len(worlds)

    return check


def _link(name: str, to: str, *, make: str = "") -> Callable[[Ctx], None]:
    """{tmp}/name: a symbolic link to {tmp}/to; ``make`` "dir" or "file" creates its target."""

    def setup(ctx: Ctx) -> None:
        target = ctx.tmp / to
        if make == "dir":
            target.mkdir()
        elif make == "file":
            target.write_text("a file of the user's\n")
        (ctx.tmp / name).symlink_to(target)
        ctx.info["link"], ctx.info["target"] = ctx.tmp / name, target

    return setup


def _link_kept(ctx: Ctx) -> None:
    """The link is still the user's link to the same place; a missing target was not made."""
    link, target = ctx.info["link"], ctx.info["target"]
    assert link.is_symlink() and Path(os.readlink(link)) == target
    if "nowhere" in target.name:
        assert not os.path.lexists(target)


def _written_through_link(*names: str) -> Callable[[Ctx], None]:
    def check(ctx: Ctx) -> None:
        _link_kept(ctx)
        assert set(names) <= {p.name for p in ctx.info["target"].iterdir()}

    return check


def _run_dir(where: str, *args: str) -> Callable[[Ctx], None]:
    """A finished run in {tmp}/where (the same FAST run, seed 3, unless ``args`` say more)."""

    def setup(ctx: Ctx) -> None:
        argv = ["run", *FAST, "--seed", "3", *args, "--quiet", "--out", str(ctx.tmp / where)]
        assert main(argv) == 0

    return setup


def _page_through_link(ctx: Ctx) -> None:
    _link_kept(ctx)
    assert "<html" in ctx.info["target"].read_text(encoding="utf-8")[:2000].lower()


def _floor_map(where: str = ".") -> Callable[[Ctx], None]:
    """{tmp}/where/floor.yaml (and .pgm): a 1 m square map with a block in a corner."""

    def setup(ctx: Ctx) -> None:
        import numpy as np

        from swarmcov.world import write_map

        occupied = np.zeros((20, 20), dtype=bool)
        occupied[:3, :3] = True  # the top left corner, away from the robots' start
        (ctx.tmp / where).mkdir(exist_ok=True)
        write_map(ctx.tmp / where / "floor.yaml", occupied, resolution=0.05)

    return setup


def _terrain(ctx: Ctx) -> None:
    """{tmp}/terrain.csv: a 10 x 10 raster."""
    import numpy as np

    values = np.random.default_rng(0).random((10, 10))
    np.savetxt(ctx.tmp / "terrain.csv", values, delimiter=",")


def _readable_from_elsewhere(key: str, file: str) -> Callable[[Ctx], None]:
    """From another directory: config.toml names ``file`` absolute; load_run, view, plot and a
    re-run of config.toml (same files byte for byte) work."""

    def check(ctx: Ctx) -> None:
        from swarmcov.config import read_toml

        out, elsewhere = ctx.tmp / "out", ctx.tmp / "elsewhere"
        elsewhere.mkdir()
        ctx.monkeypatch.chdir(elsewhere)
        section, name = key.split(".")
        named = getattr(getattr(read_toml(out / "config.toml"), section), name)
        assert named == str(ctx.tmp / file)
        run = swarmcov.load_run(out)
        assert getattr(getattr(run.config, section), name) == str(ctx.tmp / file)
        assert main(["view", str(out), "--out", str(elsewhere / "run.html"), "--quiet"]) == 0
        assert main(["plot", str(out), "--out", str(elsewhere / "figures"), "--quiet"]) == 0
        again = elsewhere / "again"
        assert main(["run", str(out / "config.toml"), "--quiet", "--out", str(again)]) == 0
        _same_run_files(out, again)

    return check


def _metric_cells(data: bytes) -> list[list[str]]:
    """The cells of a metrics.csv but its wall-clock columns (``t_*``)."""
    rows = [line.split(",") for line in data.decode().splitlines()]
    keep = [i for i, h in enumerate(rows[0]) if not h.startswith("t_")]
    return [[row[i] for i in keep] for row in rows]


def _same_run_files(first: Path, second: Path) -> None:
    """The files of two runs are the same bytes, wall-clock fields aside."""
    names = sorted(p.name for p in first.iterdir())
    assert names == sorted(p.name for p in second.iterdir())
    for name in names:
        a, b = (first / name).read_bytes(), (second / name).read_bytes()
        if name == "summary.json":
            a_data, b_data = json.loads(a), json.loads(b)
            a_data.pop("wall_time_s"), b_data.pop("wall_time_s")
            assert a_data == b_data, name
        elif name == "metrics.csv":
            assert _metric_cells(a) == _metric_cells(b), name
        else:
            assert a == b, name


def _sweep_map_in_folder(ctx: Ctx) -> None:
    """{tmp}/study/sweep.toml sets world.map = "floor.yaml", the map beside it (not in the
    current directory, {tmp})."""
    _floor_map("study")(ctx)
    (ctx.tmp / "study" / "sweep.toml").write_text(
        'scenario = "scenario1"\nseeds = 1\n[set]\niterations = 2\n"navigation.timeout" = 0.5\n'
        'robots = 2\n"world.map" = "floor.yaml"\n'
    )


def _sweep_read_map_of_folder(ctx: Ctx) -> None:
    from swarmcov.config import read_toml

    (run,) = list((ctx.tmp / "out" / "runs").iterdir())
    assert read_toml(run / "config.toml").world.map == str(ctx.tmp / "study" / "floor.yaml")
    ctx.monkeypatch.chdir(ctx.tmp / "out")
    assert swarmcov.load_run(run).config.world.map == str(ctx.tmp / "study" / "floor.yaml")


def _same_as_first(ctx: Ctx) -> None:
    _same_run_files(ctx.tmp / "first", ctx.tmp / "out")


def _default_out_of_seed(ctx: Ctx) -> None:
    (run,) = list((ctx.tmp / "swarmcov-runs").iterdir())
    assert run.name == "scenario1-seed3"
    _same_run_files(ctx.tmp / "first", run)


def _config_seed(seed: int) -> Callable[[Ctx], None]:
    """The first run's config.toml edited to state another seed than its summary.json."""

    def setup(ctx: Ctx) -> None:
        path = ctx.tmp / "first" / "config.toml"
        path.write_text(path.read_text().replace("seed = 3\n", f"seed = {seed}\n"))

    return setup


ROWS += [
    # 1. names that become paths stay in the output folder (labels made safe names)
    Row("benchmark-label-escapes", "r3.1", _BENCH_ARGV, 0, None,
        _bench_labels(_RANDOM_WORLD, "../../ESCAPED"), _only_in_out("../../ESCAPED"), True,
        needs=("cluster",)),
    Row("benchmark-label-absolute", "r3.1", _BENCH_ARGV, 0, None,
        _bench_labels(_RANDOM_WORLD, "{tmp}/ABSOLUTE", ".hidden"),
        _only_in_out("{tmp}/ABSOLUTE", ".hidden"), True, needs=("cluster",)),
    # 2. --out a symbolic link: followed when it points to a directory or file, refused up
    # front when it points nowhere, by every command
    Row("run-out-link-to-empty-dir", "r3.2", ("run", *FAST, "--quiet", "--out", "{tmp}/out"),
        0, None, _link("out", "target", make="dir"),
        _written_through_link("config.toml", "summary.json", "trajectory.npz"), True),
    Row("run-out-dangling-link", "r3.2", ("run", *FAST, "--quiet", "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_link("out", "nowhere"), _no_mission), _link_kept),
    Row("run-out-under-dangling-link", "r3.2",
        ("run", *FAST, "--quiet", "--out", "{tmp}/out/run1"), 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_link("out", "nowhere"), _no_mission), _link_kept),
    Row("navigate-out-link-to-empty-dir", "r3.2",
        ("navigate", "circle", "--robots", "4", "--quiet", "--out", "{tmp}/out"), 0, None,
        _link("out", "target", make="dir"), _written_through_link("summary.json"), True),
    Row("navigate-out-dangling-link", "r3.2",
        ("navigate", "circle", "--robots", "4", "--quiet", "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_link("out", "nowhere"), _no_mission), _link_kept),
    Row("sweep-out-dangling-link", "r3.2", SWEEP_ARGV, 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_write("sweep.toml", SWEEP), _link("out", "nowhere"), _no_sweep), _link_kept),
    Row("benchmark-out-dangling-link", "r3.2", _BENCH_ARGV, 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_bench_labels(_SCENARIO_WORLD, "s1"), _link("out", "nowhere"), _no_sweep),
        _link_kept),
    Row("world-random-out-link-to-empty-dir", "r3.2",
        ("world", "random", "--size", "16", "--features", "2", "--robots", "2", "--out",
         "{tmp}/out"), 0, None, _link("out", "target", make="dir"),
        _written_through_link("world.env", "world.pos", "scenario.toml"), True),
    Row("world-random-out-dangling-link", "r3.2",
        ("world", "random", "--size", "16", "--features", "2", "--robots", "2", "--out",
         "{tmp}/out"), 2, rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _link("out", "nowhere"), _link_kept),
    Row("world-export-out-dangling-link", "r3.2",
        ("world", "export", "scenario1", "--ignore-obstacles", "--out", "{tmp}/out"), 2,
        rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _link("out", "nowhere"), _link_kept),
    Row("plot-out-dangling-link", "r3.2", ("plot", "{tmp}/run", "--quiet", "--out", "{tmp}/out"),
        2, rf"^swarmcov: error: argument --out: \S+/out {_LINK_DANGLING}",
        _all(_run_dir("run"), _link("out", "nowhere")), _link_kept),
    Row("view-out-link-to-file", "r3.2",
        ("view", "{tmp}/run", "--quiet", "--overwrite", "--out", "{tmp}/page.html"), 0, None,
        _all(_run_dir("run"), _link("page.html", "mine.html", make="file")), _page_through_link),
    Row("view-out-dangling-link", "r3.2",
        ("view", "{tmp}/run", "--quiet", "--out", "{tmp}/page.html"), 2,
        rf"^swarmcov: error: argument --out: \S+/page\.html {_LINK_DANGLING}",
        _all(_run_dir("run"), _link("page.html", "nowhere.html")), _link_kept),
    # 3. relative paths of --set and of a sweep file's [set]: config.toml names them absolute
    Row("run-set-map-relative", "r3.3",
        ("run", *FAST, "--set", "world.map=floor.yaml", "--set", "world.domain=[0,1,0,1]",
         "--quiet", "--out", "{tmp}/out"), 0, None, _floor_map(),
        _readable_from_elsewhere("world.map", "floor.yaml"), True),
    Row("run-set-field-file-relative", "r3.3",
        ("run", *FAST, "--set", "field.kind=raster", "--set", "field.bumps=[]",
         "--set", "field.file=terrain.csv", "--set", "field.extent=[0,1,0,1]", "--quiet",
         "--out", "{tmp}/out"), 0, None, _terrain,
        _readable_from_elsewhere("field.file", "terrain.csv"), True),
    Row("sweep-set-map-relative-to-its-file", "r3.3",
        ("sweep", "{tmp}/study/sweep.toml", "--out", "{tmp}/out", "--scheduler", "{scheduler}",
         "--no-snapshot", "--quiet"), 0, None, _sweep_map_in_folder,
        _sweep_read_map_of_folder, True, needs=("cluster",)),
    # 4. config.toml states the seed: re-running it is the same run
    Row("run-config-toml-again", "r3.4",
        ("run", "{tmp}/first/config.toml", "--quiet", "--out", "{tmp}/out"), 0, None,
        _run_dir("first"), _same_as_first, True),
    Row("run-config-toml-default-out", "r3.4", ("run", "{tmp}/first/config.toml", "--quiet"),
        0, None, _run_dir("first"), _default_out_of_seed),
    Row("view-config-seed-not-summary-seed", "r3.4",
        ("view", "{tmp}/first", "--quiet", "--out", "{tmp}/page.html"), 2,
        r"^swarmcov: error: \S+/first/config\.toml: seed 4 is not the seed of summary\.json "
        r"\(3\); the files are of different runs$",
        _all(_run_dir("first"), _config_seed(4))),
    # 10. two labels that would name one file are refused, naming both
    Row("benchmark-figure-names-collide", "r3.10", _BENCH_ARGV, 2,
        r"^swarmcov: error: \S+bench\.toml: worlds: labels 's1 n3' and 's1_n3' give the same "
        r"file name 's1_n3' \(",
        _all(_bench_labels(_SCENARIO_WORLD, "s1 n3", "s1_n3"), _no_sweep)),
    Row("benchmark-figure-names-differ-in-case", "r3.10", _BENCH_ARGV, 2,
        r"^swarmcov: error: \S+bench\.toml: worlds: labels 'S1' and 's1' give the same file "
        r"name 's1' \(.*letter case aside\)",
        _all(_bench_labels(_SCENARIO_WORLD, "S1", "s1"), _no_sweep)),
    Row("benchmark-random-folders-collide", "r3.10", _BENCH_ARGV, 2,
        r"^swarmcov: error: \S+bench\.toml: worlds: labels 'a/b-s0' and 'a_b-s0' give the same "
        r"file name 'a_b-s0' \(",
        _all(_bench_labels(_RANDOM_WORLD, "a/b", "a_b"), _no_sweep)),
]  # fmt: skip


# ---------------------------------------------- issue 22: items 17, 19 and 20 (magnitudes, stalls)
def _scenario1_at(s: float, t: float) -> str:
    """Scenario 1 with every length times ``s`` and every position plus ``t``, as TOML."""
    return scenario1_moved(s, t).to_toml()


def _far_run_moved(ctx: Ctx) -> None:
    """The far world ran as near the origin would: no collision, clearances >= 0, and the
    robots went toward their goals (frozen, they moved 0.03 in 50 s)."""
    import numpy as np

    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    assert summary["collisions"] == 0
    assert summary["min_robot_clearance"] >= 0 and summary["min_obstacle_clearance"] >= 0
    with np.load(ctx.tmp / "out" / "trajectory.npz") as t:
        p = t["positions"]
    assert np.linalg.norm(p[-1] - p[0], axis=1).max() > 0.25
    assert summary["final_cost_normalized"] < 0.5


def _frozen_navigator(ctx: Ctx) -> None:
    """A navigator ``frozen`` whose robots never move (a freeze as the far world's was)."""
    import numpy as np

    class Frozen:
        def step(self, positions: Any, velocities: Any, preferred: Any) -> Any:
            return np.zeros_like(np.asarray(positions, dtype=float))

    swarmcov.register("navigator", "frozen", lambda config, world: Frozen())
    ctx.cleanups.append(lambda: swarmcov.registry.unregister("navigator", "frozen"))


def _freeze_counted(ctx: Ctx) -> None:
    """Every robot short of its goal (two or more: a deadlock) counts from the 20th of the 40
    steps on, although none is alone."""
    import numpy as np

    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    with np.load(ctx.tmp / "out" / "trajectory.npz") as t:
        short = np.linalg.norm(t["positions"][-1] - t["goals"][0], axis=1) >= 0.01
    assert short.sum() >= 2
    assert summary["stalled_steps"] == int(short.sum()) * (40 - 20 + 1), summary["stalled_steps"]


class _DoorPlanner:
    """A* routes, but each iteration's first plan is the bare goal: a robot that passed its
    door waypoint (its goal was in sight) and was pushed back behind the wall."""

    def __init__(self, planner: Any) -> None:
        self._planner, self._first = planner, True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._planner, name)

    def plan_many(self, starts: Any, goals: Any) -> Any:
        import numpy as np

        if self._first:
            self._first = False
            return [np.asarray(g, dtype=float).reshape(1, 2) for g in goals]
        return self._planner.plan_many(starts, goals)


class _GoalAbove:
    def decide(self, observation: Any, rng: Any) -> Any:
        import numpy as np

        from swarmcov.controllers import Decision

        n = observation.n
        return Decision(goals=np.tile([1.0, 3.0], (n, 1)), explore=np.zeros(n, dtype=bool))


_DOOR_WORLD = """name = "door"
[world]
domain = [0.0, 4.0, 0.0, 4.0]
spacing = 0.1
rectangles = [[0.0, 1.9, 3.0, 2.1]]
[field]
bumps = [[1.0, 3.0, 10.0]]
scale = 0.5
[robots]
count = 1
radius = 0.1
clearance = 0.05
start = "positions"
positions = [[1.0, 1.0]]
[navigation]
v_max = 0.5
timeout = 30.0
[planning]
method = "passed-door"
[controller]
name = "goal-above"
[mission]
iterations = 1
"""


def _door_world(ctx: Ctx) -> None:
    """A wall with a door at x = 3 .. 4; the robot below it, its goal above, its route the
    bare goal (the door waypoint passed)."""
    from swarmcov.planning import GridPlanner

    planner = GridPlanner.from_config
    swarmcov.register("planner", "passed-door", lambda c, w: _DoorPlanner(planner(c, w)))
    swarmcov.register("controller", "goal-above", lambda c, w, p: _GoalAbove())
    ctx.cleanups.append(lambda: swarmcov.registry.unregister("planner", "passed-door"))
    ctx.cleanups.append(lambda: swarmcov.registry.unregister("controller", "goal-above"))
    _write("door.toml", _DOOR_WORLD)(ctx)


def _arrived_without_stall(ctx: Ctx) -> None:
    import numpy as np

    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    assert summary["stalled_steps"] == 0 and summary["collisions"] == 0
    with np.load(ctx.tmp / "out" / "trajectory.npz") as t:
        end = t["positions"][-1, 0]
    assert np.linalg.norm(end - [1.0, 3.0]) < 0.01


def _empty_markers(ctx: Ctx) -> None:
    """Temporary directories whose marker is empty (killed while writing it): one older than
    the machine's boot, one older than an hour, one just made (a writer at work: kept)."""
    with open("/proc/stat", encoding="ascii") as fh:
        boot = next(float(line.split()[1]) for line in fh if line.startswith("btime "))
    for name, when in (
        (".out.tmp-before-boot", boot - 60),
        (".out.tmp-hour-old", time.time() - 3700),
        (".out.tmp-keep-fresh", None),
    ):
        d = ctx.tmp / name
        d.mkdir()
        (d / "posterior.npz").write_bytes(b"half of it")
        (d / swarmcov.io.OWNER_FILE).write_bytes(b"")
        if when is not None:
            os.utime(d / swarmcov.io.OWNER_FILE, (when, when))


def _only_fresh_marker_left(ctx: Ctx) -> None:
    left = sorted(p.name for p in ctx.tmp.iterdir() if ".tmp-" in p.name)
    assert left == [".out.tmp-keep-fresh"]


def _a_run(ctx: Ctx) -> None:
    """A finished two-iteration run in {tmp}/run."""
    config = swarmcov.load_scenario("scenario1").replace_keys(
        {"mission.iterations": 2, "navigation.timeout": 0.5}
    )
    swarmcov.run(config, seed=0).save(ctx.tmp / "run")


def _figure_disk_full(ctx: Ctx) -> None:
    """Writes of fig3b fail with ENOSPC part-way (in swarmcov.io, and in the figures module
    writing into an existing folder); ``ctx.info["full"]`` switches it."""
    import swarmcov.viz.figures

    real = builtins.open
    ctx.info["full"] = True

    def fake(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        fh = real(file, mode, *args, **kwargs)
        if ctx.info["full"] and ("w" in mode or "x" in mode) and "fig3b" in str(file):
            return _FullFile(fh)
        return fh

    ctx.monkeypatch.setattr(swarmcov.io, "open", fake, raising=False)
    ctx.monkeypatch.setattr(swarmcov.viz.figures, "open", fake, raising=False)


def _no_figures_then_all(ctx: Ctx) -> None:
    """Nothing of the failed set is left, and the same command then draws all of it."""
    assert not (ctx.tmp / "run" / "figures").exists()
    ctx.info["full"] = False
    assert main(["plot", str(ctx.tmp / "run"), "--quiet"]) == 0
    assert len(list((ctx.tmp / "run" / "figures").glob("fig3*.png"))) == 8


def _plotted_before(ctx: Ctx) -> None:
    _a_run(ctx)
    assert main(["plot", str(ctx.tmp / "run"), "--quiet"]) == 0
    figures = ctx.tmp / "run" / "figures"
    ctx.info["before"] = {p.name: p.read_bytes() for p in figures.iterdir()}
    (figures / "fig3a.png").write_bytes(b"an older figure")  # to see it is not replaced
    ctx.info["before"]["fig3a.png"] = b"an older figure"
    _figure_disk_full(ctx)


def _figures_as_before(ctx: Ctx) -> None:
    figures = ctx.tmp / "run" / "figures"
    assert {p.name: p.read_bytes() for p in figures.iterdir()} == ctx.info["before"]


def _no_bar(ctx: Ctx) -> None:
    """The run's checks come before its progress bar: a bar that starts fails the row."""
    import swarmcov.cli.run

    def bar(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the progress bar started before the checks")

    ctx.monkeypatch.setattr(swarmcov.cli.run, "progress_bar", bar)


def _cost_normalized_zero(ctx: Ctx) -> None:
    import pandas as pd

    metrics = pd.read_csv(ctx.tmp / "out" / "metrics.csv")
    assert list(metrics["cost_true"]) == [0.0, 0.0]
    assert list(metrics["cost_normalized"]) == [0.0, 0.0]
    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    assert summary["final_cost_normalized"] == 0.0


_OUT = ("--quiet", "--out", "{tmp}/out")
ROWS += [
    # 17. far from the origin: it works, or too fine for float64 there is refused; a freeze is seen
    Row("far-world-runs", "r3.17", ("run", "{tmp}/far.toml", "--iterations", "2", "--set",
        "navigation.timeout=3", *_OUT), 0, None, _write("far.toml", _scenario1_at(1.0, 1e8)),
        _far_run_moved, True),
    Row("far-world-too-fine", "r3.17", ("run", "{tmp}/far.toml", "--iterations", "2", *_OUT), 2,
        r"^swarmcov: error: world\.domain: coordinates up to 1e\+08 are 1\.49e-08 apart in "
        r"float64, too coarse for robots\.clearance = 1e-08: each length of the world must be "
        r"at least 65536 such spacings \(0\.000977\)",
        _write("far.toml", _scenario1_at(1e-6, 1e8))),
    Row("frozen-swarm-stalls", "r3.17", ("run", "--iterations", "1", "--set",
        "navigation.timeout=2", "--set", "navigation.navigator=frozen", *_OUT), 0, None,
        _frozen_navigator, _freeze_counted, True),
    # 19. a robot pushed back behind the wall past its door waypoint finds the door again
    Row("route-lost-behind-wall", "r3.19", ("run", "{tmp}/door.toml", *_OUT), 0, None,
        _door_world, _arrived_without_stall, True),
    # 20. the probe's re-run
    Row("center-outside-domain", "r3.20", ("run", "--set", "robots.center=[5.0,5.0]", *_OUT), 2,
        r"^swarmcov: error: robots\.center: \(5, 5\) lies outside the domain "
        r"\[0\.0, 1\.0, 0\.0, 1\.0\]$"),
    Row("empty-owner-marker-is-stale", "r3.20", ("run", *FAST, *_OUT), 0, None,
        _empty_markers, _only_fresh_marker_left, True),
    Row("plot-disk-full-second-figure", "r3.20", ("plot", "{tmp}/run", "--quiet"), 1,
        r"^swarmcov: error: no space left on device \(disk full\) writing "
        r"\S+/run/figures/fig3b\.png$", _all(_a_run, _figure_disk_full), _no_figures_then_all),
    Row("plot-overwrite-disk-full", "r3.20", ("plot", "{tmp}/run", "--quiet", "--overwrite"), 1,
        r"^swarmcov: error: no space left on device \(disk full\) writing "
        r"\S+/run/figures/fig3b\.png$", _plotted_before, _figures_as_before),
    Row("no-bar-before-memory-error", "r3.20", ("run", "--set", "robots.count=1000000", "--out",
        "{tmp}/out"), 2, r"^swarmcov: error: robots\.count: the run needs about ", _no_bar),
    Row("no-bar-before-packing-error", "r3.20", ("run", "scenario3", "--robots", "400", "--out",
        "{tmp}/out"), 2, r"^swarmcov: error: robots\.count: 400 robots .* do not fit",
        _all(_compiled, _no_bar)),
    Row("no-bar-before-center-error", "r3.20", ("run", "--set", "robots.center=[5.0,5.0]",
        "--out", "{tmp}/out"), 2, r"^swarmcov: error: robots\.center: ", _no_bar),
    Row("memory-blames-count", "r3.20", ("run", "--set", "robots.count=1000000", *_OUT), 2,
        r"^swarmcov: error: robots\.count: the run needs about [\d.]+ TiB of memory, .* the "
        r"largest part is the navigator"),
    Row("memory-blames-iterations", "r3.20",
        ("run", "--set", "mission.iterations=1000000000000000000", *_OUT), 2,
        r"^swarmcov: error: mission\.iterations: the run needs about .* the largest part is "
        r"the record"),
    Row("navigate-duplicate-starts", "r3.20", ("navigate", "{tmp}/nav.toml", "--quiet"), 2,
        r"^swarmcov: error: robots\.starts\[1\]: overlaps robot 0 \(centres 0 apart",
        _write("nav.toml", "[robots]\nstarts = [[0.5, 0.5], [0.5, 0.5]]\n"
               "goals = [[0.2, 0.2], [0.8, 0.8]]\n")),
    Row("cost-normalized-without-field", "r3.20",
        ("run", *FAST, "--set", "field.bumps=[]", *_OUT), 0, None, None,
        _cost_normalized_zero, True),
]  # fmt: skip

_RADIO = ("run", *FAST, "--set", "communication.model=disk")
_RADIO_ERR = r"^swarmcov: error: communication\."
ROWS += [
    # the radio: a bad [communication] value, or a sharing that does not fit the model, is
    # refused in one line before any work
    Row("radio-unknown-model", "config", ("run", *FAST, "--set", "communication.model=wifi",
        *_OUT), 2, _RADIO_ERR + r"model: must be one of 'perfect', 'disk'.*, got 'wifi'$",
        _no_mission),
    Row("radio-negative-range", "config", (*_RADIO, "--set", "communication.range_m=-1", *_OUT),
        2, _RADIO_ERR + r"range_m: must be greater than or equal to 0, got -1$", _no_mission),
    Row("radio-nan-range", "config", (*_RADIO, "--set", "communication.range_m=nan", *_OUT), 2,
        _RADIO_ERR + r"range_m: .*got nan$", _no_mission),
    Row("radio-text-range", "config", (*_RADIO, "--set", "communication.range_m='far'", *_OUT),
        2, _RADIO_ERR + r"range_m: must be a valid number, got 'far'$", _no_mission),
    Row("radio-loss-above-one", "config", (*_RADIO, "--set", "communication.loss_probability=1.5",
        *_OUT), 2, _RADIO_ERR + r"loss_probability: must be less than or equal to 1, got 1\.5$",
        _no_mission),
    Row("radio-fractional-latency", "config", (*_RADIO, "--set",
        "communication.latency_steps=0.5", *_OUT), 2,
        _RADIO_ERR + r"latency_steps: must be a valid integer, got 0\.5$", _no_mission),
    Row("radio-zero-bandwidth", "config", (*_RADIO, "--set", "communication.bandwidth=0", *_OUT),
        2, _RADIO_ERR + r"bandwidth: must be greater than or equal to 1, got 0$", _no_mission),
    Row("radio-blocked-not-bool", "config", (*_RADIO, "--set",
        "communication.blocked_by_obstacles=1", *_OUT), 2,
        _RADIO_ERR + r"blocked_by_obstacles: must be a valid boolean, got 1$", _no_mission),
    Row("radio-unknown-key", "config", (*_RADIO, "--set", "communication.power=3", *_OUT), 2,
        _RADIO_ERR + r"power: unknown key; allowed keys of \[communication\]: bandwidth, ",
        _no_mission),
    Row("radio-range-of-perfect", "config", ("run", *FAST, "--set", "communication.range_m=1",
        *_OUT), 2, _RADIO_ERR + r"range_m: unknown key; allowed keys of \[communication\]: "
        r"model$", _no_mission),
    Row("radio-central-sharing", "config", (*_RADIO, "--set", "estimation.sharing=central",
        *_OUT), 2, r"^swarmcov: error: estimation\.sharing: 'central' needs communication\."
        r"model = 'perfect'", _no_mission),
    Row("radio-flooding-without-radio", "config", ("run", *FAST, "--set",
        "estimation.sharing=flooding", *_OUT), 2,
        r"^swarmcov: error: estimation\.sharing: 'flooding' needs a communication model",
        _no_mission),
]  # fmt: skip

ROWS += [
    # fields that move, estimates that forget: bad values refused in one line, before any work
    Row("plume-source-in-a-wall", "dynamic", ("run", "plume", "--set",
        "field.sources=[{{position=[6.7,2.0],rate=1.0}}]", *_OUT), 2,
        r"^swarmcov: error: field\.sources\[0\]\.position: lies in an obstacle cell, got "
        r"\[6\.7, 2\.0\]$"),
    Row("plume-source-outside", "dynamic", ("run", "plume", "--set",
        "field.sources=[{{position=[30.0,2.0],rate=1.0}}]", *_OUT), 2,
        r"^swarmcov: error: field\.sources\[0\]\.position: must lie in the domain "),
    Row("plume-stop-before-start", "dynamic", ("run", "plume", "--set",
        "field.sources=[{{position=[3.3,2.4],rate=1.0,start=5.0,stop=2.0}}]", *_OUT), 2,
        r"^swarmcov: error: field\.sources\[0\]\.stop: must be > start \(5\.0\), got 2\.0$"),
    Row("plume-rate-negative", "dynamic", ("run", "plume", "--set",
        "field.sources=[{{position=[3.3,2.4],rate=-1.0}}]", *_OUT), 2,
        r"^swarmcov: error: field\.sources\[0\]\.rate: must be a finite number > 0, got -1\.0$"),
    Row("plume-diffusivity-zero", "dynamic", ("run", "plume", "--set", "field.diffusivity=0",
        *_OUT), 2, r"^swarmcov: error: field\.diffusivity: must be a finite number > 0, got 0$"),
    Row("plume-flow-unknown", "dynamic", ("run", "plume", "--set", "field.flow=laminar", *_OUT),
        2, r"^swarmcov: error: field\.flow: must be one of 'potential', 'uniform', got "
        r"'laminar'$"),
    Row("drifting-feature-outside", "dynamic", ("run", "--set", "field.kind=drifting", "--set",
        "field.bumps=[]", "--set", "field.features=[[1.5,0.5,0.1,1.0,0.0,0.0]]", *_OUT), 2,
        r"^swarmcov: error: field\.features\[0\]: the mean must start inside the domain "),
    Row("drifting-feature-flat", "dynamic", ("run", "--set", "field.kind=drifting", "--set",
        "field.bumps=[]", "--set", "field.features=[[0.5,0.5,0.0,1.0,0.0,0.0]]", *_OUT), 2,
        r"^swarmcov: error: field\.features\[0\]: sigma must be > 0, got 0\.0$"),
    Row("drifting-feature-short-row", "dynamic", ("run", "--set", "field.kind=drifting", "--set",
        "field.bumps=[]", "--set", "field.features=[[0.5,0.5,0.1]]", *_OUT), 2,
        r"^swarmcov: error: field\.features: must be a list of \[x, y, sigma, weight, vx, vy\]"),
    Row("temporal-without-noise", "dynamic", ("run", "--set", "estimation.method=cells", "--set",
        "estimation.temporal=forgetting", *_OUT), 2,
        r"^swarmcov: error: estimation\.process_noise: required \(a number > 0\) when "
        r"temporal = 'forgetting'$"),
    Row("temporal-exact", "dynamic", ("run", "--set", "estimation.temporal=ou", "--set",
        "estimation.time_scale=10", *_OUT), 2,
        r"^swarmcov: error: estimation\.temporal: 'ou' works with estimation\.method 'cells' "
        r"or 'grid', got method 'exact'$"),
    Row("temporal-unknown", "dynamic", ("run", "--set", "estimation.method=grid", "--set",
        "estimation.temporal=sometimes", *_OUT), 2,
        r"^swarmcov: error: estimation\.temporal: must be one of 'none', 'forgetting', 'ou'"),
    Row("temporal-time-scale-zero", "dynamic", ("run", "--set", "estimation.method=cells",
        "--set", "estimation.temporal=ou", "--set", "estimation.time_scale=0", *_OUT), 2,
        r"^swarmcov: error: estimation\.time_scale: must be a finite number > 0, got 0$"),
]  # fmt: skip


# ----------------------------------------------------------------------------- running
@pytest.fixture(scope="module")
def scheduler():
    """A LocalCluster of one single-threaded worker process on loopback."""
    import logging

    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
        silence_logs=logging.CRITICAL,
    )
    yield cluster.scheduler_address
    cluster.close()


def _default_sigint() -> None:
    # A shell starts background jobs with SIGINT ignored and Python keeps an ignored SIGINT:
    # give the child the default disposition, as an interactive terminal would.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Runs the installed entry point the way its console script does, but sends this process a real
# SIGINT when numpy starts to load (the first of the heavy modules).
_CONSOLE = """
import os, runpy, signal, sys

class Hook:
    def find_spec(self, name, path=None, target=None):
        if name == "numpy":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, Hook())
script = sys.argv.pop(1)
sys.argv[0] = script
runpy.run_path(script, run_name="__main__")
"""


def _run_console(argv: list[str], tmp: Path) -> tuple[int, str]:
    script = Path(sys.executable).with_name("swarmcov")
    assert script.is_file(), "the swarmcov console script is installed beside python"
    proc = subprocess.run(
        [sys.executable, "-c", _CONSOLE, str(script), *argv],
        capture_output=True,
        text=True,
        cwd=tmp,
        timeout=120,
        preexec_fn=_default_sigint,
    )
    return proc.returncode, proc.stderr


def _run_sigint(argv: list[str], tmp: Path) -> tuple[int, str]:
    """Ctrl-C once the mission's progress bar has moved (the mission is running)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmcov.cli", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        cwd=tmp,
        preexec_fn=_default_sigint,
    )
    assert proc.stderr is not None
    seen = b""
    try:
        while not re.search(rb"\| [1-9]\d*/\d+ ", seen):  # an iteration done, more to come
            chunk = os.read(proc.stderr.fileno(), 4096)
            assert chunk, f"the run ended before it could be interrupted: {seen[-300:]!r}"
            seen += chunk
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, (seen + rest).decode()


# ------------------------------------------ learned hyperparameters and the terrain field
def _no_sample_data(ctx: Ctx) -> None:
    """matplotlib's sample data missing (a trimmed install)."""
    from matplotlib import cbook

    def missing(name: str, *args: Any, **kwargs: Any) -> Any:
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", name)

    ctx.monkeypatch.setattr(cbook, "get_sample_data", missing)


ROWS += [
    Row(
        "hyperparameters-unknown",
        "hyper",
        ("run", *FAST, "--set", "estimation.hyperparameters=learn", *_OUT),
        2,
        r"^swarmcov: error: estimation\.hyperparameters: must be one of 'fixed', "
        r"'marginal_likelihood', got 'learn'$",
        _no_mission,
    ),
    Row(
        "refit-every-zero",
        "hyper",
        ("run", *FAST, "--set", "estimation.refit_every=0", *_OUT),
        2,
        r"^swarmcov: error: estimation\.refit_every: must be an integer >= 1, got 0$",
        _no_mission,
    ),
    Row(
        "refit-every-fraction",
        "hyper",
        ("run", *FAST, "--set", "estimation.refit_every=2.5", *_OUT),
        2,
        r"^swarmcov: error: estimation\.refit_every: must be an integer >= 1, got 2\.5$",
        _no_mission,
    ),
    Row(
        "refit-growth-one",
        "hyper",
        ("run", *FAST, "--set", "estimation.refit_growth=1", *_OUT),
        2,
        r"^swarmcov: error: estimation\.refit_growth: must be a finite number > 1, got 1$",
        _no_mission,
    ),
    Row(
        "refit-growth-inf",
        "hyper",
        ("run", *FAST, "--set", "estimation.refit_growth=inf", *_OUT),
        2,
        r"^swarmcov: error: estimation\.refit_growth: must be a finite number > 1, got inf$",
        _no_mission,
    ),
    Row(
        "fit-points-one",
        "hyper",
        ("run", *FAST, "--set", "estimation.fit_points=1", *_OUT),
        2,
        r"^swarmcov: error: estimation\.fit_points: must be an integer >= 2, got 1$",
        _no_mission,
    ),
    Row(
        "terrain-with-a-file",
        "hyper",
        ("run", "terrain", *FAST, "--set", "field.file=x.npy", *_OUT),
        2,
        r"^swarmcov: error: field\.file: not read by kind = 'terrain' \(it reads extent, "
        r"value_scale\), got '\S+x\.npy'$",
        _no_mission,
    ),
    Row(
        "terrain-without-sample-data",
        "hyper",
        ("run", "terrain", *FAST, *_OUT),
        2,
        r"^swarmcov: error: field\.kind: the terrain needs matplotlib's sample data "
        r"jacksboro_fault_dem\.npz: .*No such file or directory",
        _no_sample_data,
    ),
]


def _stderr_lines(err: str) -> list[str]:
    """The lines of stderr other than progress-bar fragments (which hold a carriage return)
    and the first run's notice that the kernels compile; a message appended to a bar is a
    fragment too, so it is not found."""
    from swarmcov.navigation import compile_notice

    notice = compile_notice()
    return [line for line in err.split("\n") if line and "\r" not in line and line != notice]


def _leftovers(tmp: Path) -> list[str]:
    return sorted(
        str(p.relative_to(tmp))
        for p in tmp.rglob("*")
        if ".tmp-" in p.name and "keep" not in p.name and "/proc" not in str(p)
    )


def _params():
    for row in ROWS:
        marks = [pytest.mark.xfail(strict=True, reason=row.xfail)] if row.xfail else []
        yield pytest.param(row, id=f"{row.item}-{row.id}", marks=marks)


@pytest.mark.parametrize("row", list(_params()))
def test_hostile(row: Row, tmp_path, capsys, monkeypatch, request):
    ctx = Ctx(tmp_path, monkeypatch)
    if "cluster" in row.needs:
        ctx.scheduler = request.getfixturevalue("scheduler")
    monkeypatch.chdir(tmp_path)  # default output folders land here, where they are seen
    try:
        if row.setup is not None:
            row.setup(ctx)
        argv = [a.format(tmp=tmp_path, scheduler=ctx.scheduler) for a in row.argv]
        t0 = time.monotonic()
        if row.how == "inproc":
            capsys.readouterr()
            status = main(argv)
            err = capsys.readouterr().err
        elif row.how == "console":
            status, err = _run_console(argv, tmp_path)
        else:
            status, err = _run_sigint(argv, tmp_path)
        seconds = time.monotonic() - t0
        lines = _stderr_lines(err)
        if row.stderr is None:
            assert lines == [], err
        else:
            assert len(lines) == 1, f"expected one line on stderr, got {err!r} ({ctx.info})"
            assert re.search(row.stderr, lines[0]), lines[0]
            assert err.endswith(lines[0] + "\n"), f"the message is not the last line: {err!r}"
        assert status == row.status, err
        if row.max_seconds is not None:
            assert seconds < row.max_seconds
        assert _leftovers(tmp_path) == []
        assert (tmp_path / "out").exists() == row.out_left
        if row.check is not None:
            row.check(ctx)
    finally:
        for cleanup in reversed(ctx.cleanups):
            cleanup()


def test_issue_22_items_11_13_14_15_16_18_have_rows():
    items = {row.item for row in ROWS}
    assert {"r3.11", "r3.13", "r3.14", "r3.15", "r3.16", "r3.18"} <= items


def test_every_item_has_a_row():
    items = {row.item for row in ROWS}
    assert {"1", "4", "8", "9", "10", "11", "13", "config"} <= items
    assert len({row.id for row in ROWS}) == len(ROWS)
