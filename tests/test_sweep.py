"""Sweeps: sweep files, run ids, the results table, resuming, fault tolerance, reports.

The Dask tests use real clusters on loopback: a ``LocalCluster`` of 2 worker processes shared by
most tests (reached through its scheduler address, the ``--scheduler`` code path), one sweep that
starts its own local cluster through the CLI, and a scheduler and workers started as separate
processes. Runs are tiny (2 iterations, 0.5 s navigation timeout, few robots).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swarmcov.cli import main
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.experiments.report import group_stats
from swarmcov.experiments.sweep import (
    RunRecord,
    load_sweep,
    parse_sweep,
    results_frame,
    run_id,
    run_sweep,
)
from swarmcov.experiments.sweep.runner import write_results
from swarmcov.scenarios import load_scenario

FAST = """
[set]
iterations = 2
navigation.timeout = 0.5
"""
# robots = 400 passes validation but does not fit in scenario3's free space: the start
# positions are packed inside run(), so these runs raise on the worker.
MIXED = f"""
scenario = "scenario3"
seeds = 2
{FAST}
[grid]
robots = [3, 400]
strategy = [1, 2]
"""
BIG = f"""
scenario = "scenario3"
seeds = 4
{FAST}
[grid]
robots = [2, 3]
strategy = [1, 2]
"""
# Long enough that an interrupt always lands part-way, even with warm caches.
INTERRUPTIBLE = """
scenario = "scenario3"
seeds = 8
[set]
iterations = 10
navigation.timeout = 2.0
[grid]
robots = [2, 3]
strategy = [1, 2]
"""
WALL_FIELDS = {"wall_time_s"}  # the only summary field that differs between equal runs


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _table(directory: Path):
    import pandas as pd

    return pd.read_parquet(directory / "results.parquet")


def _comparable(frame):
    return frame.drop(columns=sorted(WALL_FIELDS)).sort_values("run_id").reset_index(drop=True)


# ------------------------------------------------------------------------ sweep files
def test_grid_is_the_full_cross_product_with_short_and_dotted_keys():
    sweep = parse_sweep(
        """
        scenario = "scenario3"
        seeds = [4, 7]
        [set]
        iterations = 5
        "navigation.timeout" = 1.5
        [grid]
        robots = [3, 6, 9]
        mission.strategy = [1, 2]
        estimation.kernel = ["gaussian", "exponential"]
        """
    )
    assert sweep.swept_keys == ("robots.count", "mission.strategy", "estimation.kernel")
    runs = sweep.runs()
    assert len(runs) == sweep.size == 3 * 2 * 2 * 2
    combos = {(r.param_dict()["robots.count"], r.param_dict()["mission.strategy"],
               r.param_dict()["estimation.kernel"], r.seed) for r in runs}  # fmt: skip
    assert len(combos) == len(runs)
    for r in runs:
        p = r.param_dict()
        assert r.config.robots.count == p["robots.count"]
        assert r.config.mission.strategy == p["mission.strategy"]
        assert r.config.estimation.kernel == p["estimation.kernel"]
        assert r.config.mission.iterations == 5 and r.config.navigation.timeout == 1.5
        assert r.seed in (4, 7)
    assert len({r.run_id for r in runs}) == len(runs)


def test_run_config_equals_run_with_the_same_overrides():
    sweep = parse_sweep(f'scenario = "scenario2"\nseeds = 1\n{FAST}\n[grid]\nrobots = [5]\n')
    (spec,) = sweep.runs()
    direct = apply_overrides(
        load_scenario("scenario2"), ["iterations=2", "navigation.timeout=0.5", "robots=5"]
    )
    assert spec.config == direct
    assert spec.run_id == run_id(direct, 0)


def test_run_id_is_a_hash_of_the_resolved_config_and_seed():
    config = load_scenario("scenario1")
    rid = run_id(config, 3)
    assert len(rid) == 16 and int(rid, 16) >= 0
    assert run_id(config, 3) == rid and run_id(config, 4) != rid
    # the same configuration written differently has the same id
    a = apply_overrides(config, ["robots=5"])
    b = apply_overrides(config, ["robots.count=5"])
    assert run_id(a, 0) == run_id(b, 0) != run_id(config, 0)
    expected = hashlib.sha256(f"{config.to_toml()}\n# seed\n3\n".encode()).hexdigest()
    assert rid == expected[: len(rid)]


def test_scenario_path_is_relative_to_the_sweep_file(tmp_path):
    sub = tmp_path / "studies"
    sub.mkdir()
    (sub / "mine.toml").write_text(
        'name = "mine"\n[robots]\ncount = 2\n[mission]\niterations = 3\n', encoding="utf-8"
    )
    sweep = load_sweep(_write(sub, 'scenario = "mine.toml"\nseeds = 2\n'))
    runs = sweep.runs()
    assert [r.seed for r in runs] == [0, 1]
    assert all(r.config.name == "mine" and r.config.robots.count == 2 for r in runs)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('scenario = "scenario1"\nseeds = 2\nrobots = 3\n', "robots: unknown key"),
        ("seeds = 2\n", "scenario: required"),
        ('scenario = "scenario1"\n', "seeds: required"),
        ('scenario = "scenario1"\nseeds = 0\n', "seeds"),
        ('scenario = "scenario1"\nseeds = [1, 1]\n', "seed 1 is listed twice"),
        ('scenario = "scenario1"\nseeds = [-1]\n', "seeds"),
        ('scenario = "scenario1"\nseeds = 1.5\n', "seeds"),
        ('scenario = "nope"\nseeds = 1\n', "unknown scenario"),
        ('scenario = "missing.toml"\nseeds = 1\n', "does not exist"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nrobots = 3\n', "grid.robots"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nrobots = []\n', "grid.robots"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nrobots = [3, 3]\n', "listed twice"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nrobots = [3, 0]\n', "robots.count"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nrobot = [3]\n', "robot: unknown key"),
        ('scenario = "scenario1"\nseeds = 1\n[grid]\nnavigation.speed = [1]\n', "speed"),
        ('scenario = "scenario1"\nseeds = 1\n[set]\nstrategy = 3\n', "mission.strategy"),
        (
            'scenario = "scenario1"\nseeds = 1\n[set]\nrobots = 3\n[grid]\n"robots.count" = [4]\n',
            "already given",
        ),
        ('scenario = "scenario1"\nseeds = 1\n[grid\n', "malformed TOML"),
    ],
)
def test_invalid_sweep_files_are_rejected_with_the_key_named(tmp_path, capsys, text, needle):
    with pytest.raises(ConfigError, match=needle.replace("[", r"\[")):
        load_sweep(_write(tmp_path, text))
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("swarmcov: error:")
    assert not out.exists()


def test_refuses_a_directory_that_is_not_a_sweep(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(ConfigError, match="not a sweep directory"):
        run_sweep(parse_sweep(f'scenario = "scenario1"\nseeds = 1\n{FAST}'), out)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


# --------------------------------------------------------------------- table and report
def test_results_frame_has_one_row_per_run_in_order():
    sweep = parse_sweep(MIXED)
    records = [RunRecord(spec) for spec in sweep.runs()]
    records[0].status, records[0].summary = "ok", {"seed": 0, "robots": 3, "mission_time_s": 1.0}
    records[1].status, records[1].error = "failed", "ConfigError: boom"
    frame = results_frame(records, sweep.swept_keys)
    assert list(frame.columns) == [
        "run_id", "status", "error", "robots.count", "mission.strategy", "seed", "mission_time_s",
        "robots",
    ]  # fmt: skip
    assert list(frame["run_id"]) == [r.spec.run_id for r in records]
    assert list(frame["status"][:3]) == ["ok", "failed", "pending"]
    assert frame["mission_time_s"].isna().sum() == len(records) - 1
    assert list(frame["robots.count"]) == [r.spec.param_dict()["robots.count"] for r in records]


def test_group_stats_match_direct_formulas():
    import pandas as pd
    from scipy import stats

    rng = np.random.default_rng(7)
    rows = []
    for robots in (3, 6):
        for strategy in (1, 2):
            n = int(rng.integers(2, 9))
            for seed in range(n):
                rows.append(("ok", robots, strategy, seed, float(rng.normal(robots, strategy))))
    rows.append(("failed", 3, 1, 99, math.nan))
    rows.append(("ok", 6, 2, 98, math.nan))  # a finished run without a finite value: not counted
    frame = pd.DataFrame(rows, columns=["status", "robots.count", "mission.strategy", "seed", "m"])
    table = group_stats(frame, "m", ["robots", "strategy"])  # short keys resolve to columns
    assert len(table) == 4
    for row in table.itertuples(index=False):
        sel = frame[(frame["robots.count"] == row[1]) & (frame["mission.strategy"] == row[2])]
        vals = [v for s, v in zip(sel["status"], sel["m"], strict=True) if s == "ok"]
        vals = [v for v in vals if math.isfinite(v)]
        assert row.n == len(vals)
        assert row.failed == int((sel["status"] == "failed").sum())
        assert row.mean == pytest.approx(statistics.mean(vals))
        assert row.std == pytest.approx(statistics.stdev(vals))
        lo, hi = stats.t.interval(0.95, len(vals) - 1, loc=row.mean, scale=stats.sem(vals))
        assert (row.ci95_low, row.ci95_high) == (pytest.approx(lo), pytest.approx(hi))
    single = group_stats(frame[frame["seed"] == 0], "m", ["robots.count"])
    assert (single["n"] == 2).all()
    one = group_stats(frame.iloc[:1], "m", [])
    assert one["n"].iloc[0] == 1 and math.isnan(one["ci95_low"].iloc[0])


def test_report_command_writes_csv_and_plot(tmp_path, capsys):
    sweep = parse_sweep(MIXED)
    records = [RunRecord(spec) for spec in sweep.runs()]
    for k, r in enumerate(records):
        r.status, r.summary = "ok", {"seed": r.spec.seed, "mission_time_s": float(k)}
    tmp_path.joinpath("sweep.json").write_text(json.dumps(sweep.manifest()), encoding="utf-8")
    write_results(results_frame(records, sweep.swept_keys), tmp_path)
    assert main(["report", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "robots.count" in printed and "ci95_low" in printed
    assert (tmp_path / "report.png").stat().st_size > 0
    import pandas as pd

    table = pd.read_csv(tmp_path / "report.csv")
    assert len(table) == 4 and (table["n"] == 2).all()
    assert main(["report", str(tmp_path), "--metric", "nope"]) == 2
    assert main(["report", str(tmp_path), "--by", "nope"]) == 2
    assert main(["report", str(tmp_path / "absent")]) == 2


GRID = "[grid]\nrobots = [2, 3]\n"


def test_a_directory_of_another_sweep_is_refused_the_same_sweep_resumed(tmp_path):
    from swarmcov.experiments.sweep.runner import check_same_sweep

    text = 'scenario = "scenario1"\nseeds = 2\n[set]\niterations = 2\n'
    made = parse_sweep(text)
    (tmp_path / "sweep.json").write_text(json.dumps(made.manifest()))
    # the same runs from a renamed file with another description: the same sweep
    check_same_sweep(tmp_path, parse_sweep('description = "again"\n' + text, source="moved.toml"))
    # more seeds, more grid values: the sweep extended (docs/sweeps.md)
    check_same_sweep(tmp_path, parse_sweep(text.replace("seeds = 2", "seeds = [0, 1, 7]")))
    (tmp_path / "sweep.json").write_text(json.dumps(parse_sweep(text + GRID).manifest()))
    check_same_sweep(tmp_path, parse_sweep(text + GRID.replace("[2, 3]", "[2, 3, 4]")))
    with pytest.raises(ConfigError, match=r"has grid\.robots\.count = \[2, 3\], \S+ has \[3, 4\]"):
        check_same_sweep(tmp_path, parse_sweep(text + GRID.replace("[2, 3]", "[3, 4]")))
    (tmp_path / "sweep.json").write_text(json.dumps(made.manifest()))
    for other, key in [
        (text.replace("seeds = 2", "seeds = [0, 2]"), "seeds"),
        (text.replace("iterations = 2", "iterations = 3"), "set"),
        (text + GRID, "grid"),
        (text.replace("scenario1", "scenario2"), "scenario"),
    ]:
        with pytest.raises(
            ConfigError, match=rf"holds another sweep: its sweep\.json has {key} = "
        ):
            check_same_sweep(tmp_path, parse_sweep(other))
    for damaged in (b"{", b"\xff", b"[1]"):  # unreadable: rewritten by the resumed sweep
        (tmp_path / "sweep.json").write_bytes(damaged)
        check_same_sweep(tmp_path, parse_sweep(text.replace("seeds = 2", "seeds = 5")))


# ---------------------------------------------------------------------------- on Dask
@pytest.fixture(scope="module")
def cluster():
    """2 worker processes on loopback; the scheduler gives up on a task at the first lost
    worker, so lost runs are resubmitted by the sweep client (as with swarmcov's own cluster)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        lc = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            scheduler_kwargs={"dashboard": False},
            silence_logs=logging.CRITICAL,
        )
    client = Client(lc)
    yield lc, client
    client.close()
    lc.close()


def _sweep_dirs(directory: Path) -> list[str]:
    return sorted(p.name for p in (directory / "runs").iterdir())


def _finished_dirs(directory: Path) -> set[str]:
    """Run directories in place: a client killed while writing a run leaves a hidden temporary
    directory beside them (removed on resume), which is not a finished run."""
    return {name for name in _sweep_dirs(directory) if not name.startswith(".")}


@pytest.mark.slow
def test_local_sweep_writes_run_files_and_records_failures(tmp_path, capsys):
    """Without --scheduler: swarmcov's own LocalCluster; robots = 400 runs fail, others finish."""
    path = _write(tmp_path, MIXED)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("failed: ConfigError: robots.count") == 4
    table = _table(out)
    runs = load_sweep(path).runs()
    assert list(table["run_id"]) == [r.run_id for r in runs]
    assert list(table["seed"]) == [r.seed for r in runs]
    assert list(table["robots.count"]) == [r.param_dict()["robots.count"] for r in runs]
    assert list(table["mission.strategy"]) == [r.param_dict()["mission.strategy"] for r in runs]
    failed = table["robots.count"] == 400
    assert (table["status"][failed] == "failed").all() and (table["status"][~failed] == "ok").all()
    assert table["error"][failed].str.contains("do not fit").all()
    assert (table["robots"][~failed] == 3).all()
    assert (table["strategy"][~failed] == table["mission.strategy"][~failed]).all()
    assert _sweep_dirs(out) == sorted(table["run_id"][~failed])
    import pandas as pd

    csv = pd.read_csv(out / "results.csv", keep_default_na=False)
    assert list(csv["run_id"]) == list(table["run_id"])
    # each run directory holds exactly what `swarmcov run --out` writes for that run
    spec = runs[0]
    single = tmp_path / "single"
    assert main(["run", "scenario3", "--robots", "3", "--strategy", "1", "--iterations", "2",
                 "--set", "navigation.timeout=0.5", "--seed", str(spec.seed), "--out",
                 str(single), "--quiet"]) == 0  # fmt: skip
    swept = out / "runs" / spec.run_id
    assert sorted(p.name for p in swept.iterdir()) == sorted(p.name for p in single.iterdir())
    for name in ("config.toml", "measurements.csv", "posterior.npz", "trajectory.npz"):
        assert (swept / name).read_bytes() == (single / name).read_bytes(), name
    written = tomllib.loads((swept / "config.toml").read_text(encoding="utf-8"))
    assert written["robots"]["count"] == 3 and written["mission"]["iterations"] == 2


def test_second_sweep_computes_nothing_and_results_are_reproducible(tmp_path, cluster):
    lc, _ = cluster
    sweep = parse_sweep(BIG)
    first = run_sweep(sweep, tmp_path / "a", scheduler=lc.scheduler_address, snapshot=False)
    assert (first.ok, first.failed, first.skipped) == (sweep.size, 0, 0)
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "a" / "runs").rglob("*")}
    again = run_sweep(sweep, tmp_path / "a", scheduler="tcp://127.0.0.1:1", snapshot=False)
    assert (again.skipped, again.ok, again.failed) == (sweep.size, sweep.size, 0)
    assert stamps == {p: p.stat().st_mtime_ns for p in (tmp_path / "a" / "runs").rglob("*")}
    # the same sweep computed again from scratch gives the same numbers and files
    run_sweep(sweep, tmp_path / "b", scheduler=lc.scheduler_address, snapshot=False)
    ta, tb = _table(tmp_path / "a"), _table(tmp_path / "b")
    assert len(ta) == sweep.size and ta["run_id"].is_unique
    assert _comparable(ta).equals(_comparable(tb))
    for rid in ta["run_id"]:
        for name in ("config.toml", "measurements.csv", "posterior.npz", "trajectory.npz"):
            a = (tmp_path / "a" / "runs" / rid / name).read_bytes()
            assert a == (tmp_path / "b" / "runs" / rid / name).read_bytes()


def test_failed_runs_are_recorded_and_attempted_again_on_resume(tmp_path, cluster):
    lc, _ = cluster
    sweep = parse_sweep(f'scenario = "scenario3"\nseeds = 1\n{FAST}\n[grid]\nrobots = [2, 400]\n')
    for attempt in range(2):
        outcome = run_sweep(sweep, tmp_path, scheduler=lc.scheduler_address, snapshot=False)
        assert (outcome.skipped, outcome.ok, outcome.failed) == (attempt, 1, 1)
        table = _table(tmp_path)
        assert list(table["status"]) == ["ok", "failed"]
        assert table["error"][0] == "" and "do not fit" in table["error"][1]
        assert table["mission_time_s"].notna().tolist() == [True, False]
        assert _sweep_dirs(tmp_path) == [table["run_id"][0]]


def _until(predicate, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["ctrl-c", "killed"])
def test_interrupted_sweep_resumes_to_the_uninterrupted_table(tmp_path, cluster, sig):
    lc, _ = cluster
    path = _write(tmp_path, INTERRUPTIBLE)
    sweep = load_sweep(path)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "swarmcov.cli", "sweep", str(path), "--out", str(out),
           "--scheduler", lc.scheduler_address, "--no-snapshot", "--quiet"]  # fmt: skip
    # A shell starts background jobs with SIGINT ignored, and Python keeps an ignored SIGINT:
    # give the client the default disposition, as an interactive terminal would.
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        _until(lambda: (out / "runs").is_dir() and len(_finished_dirs(out)) >= 2, 60, "2 runs")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "resume" in err
        partial = _table(out)
        done = set(partial["run_id"][partial["status"] == "ok"])
        assert done == set(_sweep_dirs(out)) and len(partial) == sweep.size
    else:
        assert proc.returncode == -signal.SIGKILL
    interrupted = _finished_dirs(out)
    assert 2 <= len(interrupted) < sweep.size, "the sweep must be stopped part-way"
    for rid in interrupted:  # every run directory left behind is complete
        assert (out / "runs" / rid / "summary.json").is_file()
    resumed = run_sweep(sweep, out, scheduler=lc.scheduler_address, snapshot=False)
    assert resumed.skipped == len(interrupted)
    assert (resumed.ok, resumed.failed, resumed.pending) == (sweep.size, 0, 0)
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]
    reference = tmp_path / "reference"
    run_sweep(sweep, reference, scheduler=lc.scheduler_address, snapshot=False)
    assert _comparable(_table(out)).equals(_comparable(_table(reference)))


@pytest.mark.slow
def test_killed_worker_loses_no_run_and_duplicates_none(tmp_path, cluster):
    lc, client = cluster
    sweep = parse_sweep(BIG)
    pids = client.run(os.getpid)
    assert len(pids) == 2
    victim = next(iter(pids.values()))
    started = threading.Event()
    result: dict = {}

    def progress(done, total, failed):
        if done >= 2:
            started.set()

    def target():
        result["outcome"] = run_sweep(
            sweep, tmp_path / "out", scheduler=lc.scheduler_address, snapshot=False,
            progress=progress,
        )  # fmt: skip

    thread = threading.Thread(target=target)
    thread.start()
    assert started.wait(60)
    os.kill(victim, signal.SIGKILL)
    thread.join(120)
    assert not thread.is_alive()
    outcome = result["outcome"]
    assert max(r.attempts for r in outcome.records) >= 2, "a run was in flight on the killed worker"
    assert (outcome.ok, outcome.failed, outcome.pending) == (sweep.size, 0, 0)
    table = _table(tmp_path / "out")
    assert len(table) == sweep.size and table["run_id"].is_unique
    assert (table["status"] == "ok").all()
    assert _sweep_dirs(tmp_path / "out") == sorted(table["run_id"])
    _until(lambda: len(client.scheduler_info()["workers"]) == 2, 60, "the nanny's restart")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_scheduler_option_with_separately_started_processes(tmp_path, capsys):
    dask_cli = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    started: list[subprocess.Popen] = []
    try:
        started.append(subprocess.Popen(
            [str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        ))  # fmt: skip
        started.append(subprocess.Popen(
            [str(dask_cli), "worker", address, "--nworkers", "2", "--nthreads", "1",
             "--no-dashboard", "--host", "127.0.0.1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
        ))  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        path = _write(tmp_path, MIXED.replace("robots = [3, 400]", "robots = [2, 3]"))
        out = tmp_path / "out"
        cmd = ["sweep", str(path), "--out", str(out), "--scheduler", address, "--no-snapshot"]
        assert main(cmd) == 0
        captured = capsys.readouterr()
        assert "8 runs: 8 ok" in captured.out
        table = _table(out)
        assert len(table) == 8 and (table["status"] == "ok").all()
        assert _sweep_dirs(out) == sorted(table["run_id"])
    finally:
        for proc in reversed(started):
            proc.terminate()
        for proc in reversed(started):
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=20)
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_unreachable_scheduler_is_a_clear_error(tmp_path, capsys, monkeypatch):
    from swarmcov.experiments.sweep import runner

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", 1.0)
    path = _write(tmp_path, f'scenario = "scenario1"\nseeds = 1\n{FAST}')
    address = f"tcp://127.0.0.1:{_free_port()}"
    cmd = ["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", address, "--quiet"]
    assert main(cmd) == 2
    assert f"no Dask scheduler answered at {address} within 1 s" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
