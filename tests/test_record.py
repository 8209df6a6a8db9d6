"""The run directory: what the writer saves, the reader loads back equal, byte for byte."""

import json
import os
import pickle
import platform
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmcov
from swarmcov import partition
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.io import atomic_output_file, write_bytes_atomic
from swarmcov.record import (
    Result,
    load_run,
    npz_bytes,
    result_differences,
    results_equal,
    schema,
    writer,
)
from swarmcov.record.provenance import collect
from swarmcov.record.reader import read_npz, read_table
from swarmcov.scenarios import load_scenario
from swarmcov.viz import snapshot_png

# the fixture runs of every BLAS configuration (tests/test_engine_fixtures.py)
FIXTURES = sorted(
    p for p in (Path(__file__).parent / "fixtures" / "runs").glob("*/*") if p.is_dir()
)


def _start_indices(result):
    """Trajectory index at which each iteration starts ``(iterations,)``."""
    return np.array(
        [np.flatnonzero(result.iteration < k)[-1] for k in range(1, result.iterations + 1)]
    )


def _with_history(result):
    """``result`` with a history of the schema's shapes and dtypes. The mission's own when it
    records one; until then arrays built from the run: generators at each iteration's start,
    their Voronoi labels, and the final posterior repeated (values arbitrary for a round trip)."""
    if result.history:
        return result
    k = result.iterations
    generators = result.positions[_start_indices(result)]
    labels = np.stack([partition.voronoi(result.world, g) for g in generators]).astype(np.int32)
    history = {
        "generators": generators,
        "labels": labels,
        "mean": np.repeat(result.posterior_mean[None], k, axis=0).astype(np.float32),
        "variance": np.repeat(result.posterior_variance[None], k, axis=0).astype(np.float32),
    }
    return Result(**{**result.__dict__, "history": history, "provenance": collect()})


@pytest.fixture(scope="module")
def result():
    config = apply_overrides(load_scenario("scenario1"), ["iterations=3", "navigation.timeout=1.0"])
    return _with_history(swarmcov.run(config, seed=1))


@pytest.fixture(scope="module")
def run_dir(result, tmp_path_factory):
    return result.save(tmp_path_factory.mktemp("record") / "run")


def test_load_run_gives_back_every_field(result, run_dir):
    loaded = swarmcov.load_run(run_dir)
    assert result_differences(result, loaded) == []
    assert results_equal(result, loaded)
    # the same, field by field, independently of the helper
    for name in ("measurements", "posterior_mean", "posterior_variance", "positions", "time"):
        a, b = getattr(result, name), getattr(loaded, name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for name in ("iteration", "goals", "explore", "true_field"):
        a, b = getattr(result, name), getattr(loaded, name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for part in ("metrics", "extras", "history"):
        a, b = getattr(result, part), getattr(loaded, part)
        assert sorted(a) == sorted(b)
        for key in a:
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), (part, key)
    assert loaded.provenance == result.provenance
    assert loaded.wall_time_s == result.wall_time_s
    assert loaded.min_robot_clearance == result.min_robot_clearance
    assert loaded.min_obstacle_clearance == result.min_obstacle_clearance
    assert (loaded.seed, loaded.collisions) == (result.seed, result.collisions)
    assert loaded.reached_variance_threshold is result.reached_variance_threshold
    assert loaded.config.to_toml() == result.config.to_toml()
    assert loaded.world.domain == result.world.domain
    assert np.array_equal(loaded.world.obstacles, result.world.obstacles)


def test_saving_the_loaded_result_gives_the_same_bytes(result, run_dir, tmp_path):
    again = load_run(run_dir).save(tmp_path / "again")
    names = sorted(p.name for p in run_dir.iterdir())
    assert names == sorted(p.name for p in again.iterdir())
    assert {schema.HISTORY, schema.PROVENANCE, schema.SNAPSHOT} <= set(names)
    for name in names:
        assert (again / name).read_bytes() == (run_dir / name).read_bytes(), name


def test_the_writer_writes_the_snapshot_it_is_given_and_draws_nothing(result, tmp_path):
    files = writer.run_files(result, snapshot=b"picture")
    assert files[schema.SNAPSHOT] == b"picture"
    assert schema.SNAPSHOT not in writer.run_files(result)
    assert result.files()[schema.SNAPSHOT] == snapshot_png(result)  # drawn when asked for
    # the writer module never loads the figures: a run written with a snapshot's bytes, in a
    # process of its own, imports neither swarmcov.viz nor matplotlib
    code = (
        "import sys, pickle; from swarmcov.record import writer; "
        f"r = pickle.load(open({str(tmp_path / 'r.pkl')!r}, 'rb')); "
        "writer.save(r, sys.argv[1], snapshot=b'png'); "
        "print(sorted(m for m in sys.modules if m.startswith(('matplotlib', 'swarmcov.viz'))))"
    )
    (tmp_path / "r.pkl").write_bytes(pickle.dumps(result))
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "run")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "[]"
    assert (tmp_path / "run" / schema.SNAPSHOT).read_bytes() == b"png"


def test_differences_are_named(result):
    other = Result(**{**result.__dict__, "wall_time_s": result.wall_time_s + 1.0})
    other.history = {**result.history, "labels": result.history["labels"].astype(np.int64)}
    diffs = result_differences(result, other)
    assert any(d.startswith("wall_time_s") for d in diffs)
    assert any("history['labels']: dtype" in d for d in diffs)
    assert not results_equal(result, other)


def test_a_run_without_history_stays_readable(result, tmp_path):
    plain = Result(**{**result.__dict__, "history": {}, "provenance": {}})
    d = plain.save(tmp_path / "plain", snapshot=False)
    assert sorted(p.name for p in d.iterdir()) == sorted(schema.REQUIRED_FILES)
    loaded = load_run(d)
    assert loaded.history == {} and loaded.provenance == {}
    assert results_equal(plain, loaded)


def test_history_npz_holds_the_schema(run_dir, result):
    arrays = read_npz(run_dir / schema.HISTORY)
    assert sorted(arrays) == sorted(m.name for m in schema.HISTORY_MEMBERS)
    k, n = result.iterations, result.positions.shape[1]
    ny, nx = result.world.shape
    assert arrays["generators"].shape == (k, n, 2) and arrays["generators"].dtype == np.float64
    assert arrays["labels"].shape == (k, ny, nx) and arrays["labels"].dtype == np.int32
    for name in ("mean", "variance"):
        assert arrays[name].shape == (k, ny, nx) and arrays[name].dtype == np.float32
    # the bytes are those of the deterministic npz writer
    assert (run_dir / schema.HISTORY).read_bytes() == npz_bytes(**result.history)


def test_writer_refuses_a_history_off_the_schema(result):
    bad = Result(**{**result.__dict__})
    bad.history = {**result.history, "labels": result.history["labels"].astype(np.int64)}
    with pytest.raises(ValueError, match="labels: must have dtype int32"):
        bad.files(snapshot=False)
    bad.history = {**result.history, "generators": result.history["generators"][:-1]}
    with pytest.raises(ValueError, match="generators: must have shape"):
        bad.files(snapshot=False)


@pytest.mark.parametrize("fixture", FIXTURES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_the_schema_describes_the_fixture_runs(fixture):
    """The npz members of runs written before the schema existed are the schema's."""
    dims: dict[str, int] = {}
    post = read_npz(fixture / schema.POSTERIOR)
    traj = read_npz(fixture / schema.TRAJECTORY)
    assert sorted(post) == sorted(m.name for m in schema.POSTERIOR_MEMBERS)
    assert schema.check_members(post, schema.POSTERIOR_MEMBERS, dims) == []
    assert schema.check_members(traj, schema.TRAJECTORY_MEMBERS, dims) == []
    assert schema.check_members(traj, schema.TRAJECTORY_EXTRA_MEMBERS, dims) == []
    known = {m.name for m in schema.TRAJECTORY_MEMBERS + schema.TRAJECTORY_EXTRA_MEMBERS}
    assert set(traj) == known
    header = (fixture / schema.MEASUREMENTS).read_text().splitlines()[0]
    assert tuple(header.split(",")) == schema.MEASUREMENT_COLUMNS


def test_provenance_is_deterministic_json_without_host_or_time():
    a, b = collect(), collect()
    assert a == b
    text = json.dumps(a, sort_keys=True)
    assert json.loads(text) == a
    assert a["versions"]["swarmcov"] == swarmcov.__version__
    assert a["versions"]["numpy"] == np.__version__
    assert a["versions"]["python"] == platform.python_version()
    assert a["blas"] and all(set(e) >= {"internal_api", "version", "library"} for e in a["blas"])
    assert all("/" not in e["library"] for e in a["blas"])
    assert platform.node() not in text
    assert a["cpu"]


# ------------------------------------------------------------------ damaged directories
def _copy(run_dir, tmp_path):
    dest = tmp_path / "copy"
    dest.mkdir()
    for p in run_dir.iterdir():
        (dest / p.name).write_bytes(p.read_bytes())
    return dest


def _truncate(path, keep=0.5):
    """Cut ``path`` at ``keep`` of its length, moved on to just after the next ``= `` so that
    the cut falls inside a value (a cut at a line's end can leave a shorter valid file)."""
    data = path.read_bytes()
    cut = int(len(data) * keep)
    after = data.find(b"= ", cut)
    path.write_bytes(data[: after + 2 if after >= 0 else cut])


def _replace_member(path, **arrays):
    path.write_bytes(npz_bytes(**{**read_npz(path), **arrays}))


@pytest.mark.parametrize(
    "damage, file, message",
    [
        (lambda d: _truncate(d / "trajectory.npz"), "trajectory.npz", "truncated or damaged"),
        (lambda d: (d / "posterior.npz").write_bytes(b""), "posterior.npz", "empty file"),
        (lambda d: _truncate(d / "history.npz", 0.9), "history.npz", "truncated or damaged"),
        (
            lambda d: _replace_member(d / "trajectory.npz", positions=np.array(1.0)),
            "trajectory.npz",
            r"positions: must have shape \(S, n, 2\) float64, got shape \(\)",
        ),
        (
            lambda d: _replace_member(d / "trajectory.npz", goals=np.zeros((1, 8, 2))),
            "trajectory.npz",
            "goals: must have shape",
        ),
        (
            lambda d: _replace_member(d / "history.npz", mean=np.zeros((3, 50, 50))),
            "history.npz",
            "mean: must have dtype float32",
        ),
        (lambda d: _truncate(d / "summary.json"), "summary.json", "malformed JSON"),
        (lambda d: _truncate(d / "provenance.json"), "provenance.json", "malformed JSON"),
        (lambda d: _truncate(d / "metrics.csv", 0.7), "metrics.csv", "malformed CSV"),
        (lambda d: (d / "metrics.csv").write_text(""), "metrics.csv", "empty file"),
        (lambda d: (d / "measurements.csv").unlink(), "measurements.csv", "not a run directory"),
        (lambda d: _truncate(d / "config.toml"), "config.toml", "malformed TOML"),
    ],
    ids=[
        "truncated-npz",
        "empty-npz",
        "truncated-history",
        "0d-positions",
        "wrong-shape",
        "wrong-dtype",
        "truncated-summary",
        "truncated-provenance",
        "truncated-metrics",
        "empty-metrics",
        "missing-file",
        "truncated-config",
    ],
)
def test_a_damaged_run_directory_is_one_config_error_naming_the_file(
    run_dir, tmp_path, damage, file, message
):
    d = _copy(run_dir, tmp_path)
    damage(d)
    with pytest.raises(ConfigError, match=message) as info:
        load_run(d)
    text = str(info.value)
    assert file in text and "\n" not in text


def test_a_summary_missing_a_field_is_named(run_dir, tmp_path):
    d = _copy(run_dir, tmp_path)
    data = json.loads((d / "summary.json").read_text())
    del data["wall_time_s"]
    (d / "summary.json").write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="summary.json: missing key 'wall_time_s'"):
        load_run(d)


def test_not_a_directory(tmp_path):
    with pytest.raises(ConfigError, match="not a directory"):
        load_run(tmp_path / "nothing")
    with pytest.raises(ConfigError, match="not a run directory"):
        load_run(tmp_path)


# ------------------------------------------------------- values, and files agreeing
def _set_member(name, member, index, value):
    """Damage one value of an npz member."""

    def damage(d):
        arrays = read_npz(d / name)
        a = arrays[member].copy()
        a[index] = value
        _replace_member(d / name, **{member: a})

    return damage


def _set_cell(name, row, column, value):
    """Damage one cell of a CSV table (``row`` 0 is the first row after the header)."""

    def damage(d):
        lines = (d / name).read_text().splitlines()
        header = lines[0].split(",")
        cells = lines[row + 1].split(",")
        cells[header.index(column)] = value
        lines[row + 1] = ",".join(cells)
        (d / name).write_text("\n".join(lines) + "\n")

    return damage


def _set_summary(**changes):
    def damage(d):
        data = json.loads((d / "summary.json").read_text())
        (d / "summary.json").write_text(json.dumps({**data, **changes}))

    return damage


@pytest.mark.parametrize(
    "damage, message",
    [
        (_set_member("trajectory.npz", "iteration", -1, 10**12),
         r"trajectory\.npz: iteration\[\d+\] is 1000000000000, not an iteration of metrics\.csv "
         r"\(0 \.\. 3\)$"),
        (_set_member("trajectory.npz", "iteration", 5, 0),
         r"trajectory\.npz: iteration must be 0 at the start, then 1 \.\. 3 without going back"),
        (_set_member("trajectory.npz", "iteration", 0, 1), r"iteration must be 0 at the start"),
        (_set_member("trajectory.npz", "positions", (3, 2, 0), 1e300),
         r"trajectory\.npz: positions\[3, 2\] is \[1e\+300, .*\], outside the domain "
         r"\[0\.0, 1\.0, 0\.0, 1\.0\]$"),
        (_set_member("trajectory.npz", "positions", (3, 2, 1), np.nan),
         r"trajectory\.npz: positions\[3, 2, 1\] is nan, not a finite number$"),
        (_set_member("trajectory.npz", "time", 4, -1.0),
         r"trajectory\.npz: time\[4\] is -1\.0, before time\[3\]$"),
        (_set_member("trajectory.npz", "goals", (1, 0, 1), -3.0),
         r"trajectory\.npz: goals\[1, 0\] is .*, outside the domain"),
        (_set_member("trajectory.npz", "radius", (), 0.5),
         r"trajectory\.npz: radius is 0\.5, config\.toml gives 0\.02$"),
        (_set_member("trajectory.npz", "routes", (0, 1), 99.0),
         r"trajectory\.npz: routes\[:, 1\] \(robot\)\[0\] is 99\.0, not a robot \(0 \.\. 7\)$"),
        (_set_member("trajectory.npz", "centroids", (0, 0, 0), np.inf),
         r"trajectory\.npz: centroids\[0, 0, 0\] is inf, not a finite number$"),
        (_set_member("history.npz", "labels", (1, 3, 4), 1000),
         r"history\.npz: labels\[1, 3, 4\] is 1000, not a robot index or -1 \(-1 \.\. 7\)$"),
        (_set_member("history.npz", "generators", (0, 0, 0), 1e300),
         r"history\.npz: generators\[0, 0\] is \[1e\+300, .*outside the domain"),
        (_set_member("history.npz", "variance", (0, 1, 1), np.nan),
         r"history\.npz: variance\[0, 1, 1\] is nan, not a finite number$"),
        (_set_member("posterior.npz", "mean", (2, 2), np.inf),
         r"posterior\.npz: mean\[2, 2\] is inf, not a finite number$"),
        (_set_cell("metrics.csv", 2, "iteration", "7"),
         r"metrics\.csv: column iteration must number the rows 1 \.\. 3, got \[1, 2, 7\]$"),
        (_set_cell("metrics.csv", 1, "explorers", "99"),
         r"metrics\.csv: column explorers row \[1\] is 99, not a count of robots \(0 \.\. 8\)$"),
        (_set_cell("measurements.csv", 0, "robot", "99"),
         r"measurements\.csv: column robot row \[0\] is 99\.0, not a robot \(0 \.\. 7\)$"),
        (_set_cell("measurements.csv", 3, "iteration", "1000"),
         r"measurements\.csv: column iteration row \[3\] is 1000\.0, not an iteration"),
        (_set_cell("measurements.csv", 20, "iteration", "1"),
         r"measurements\.csv: row 21 goes back to iteration 1$"),
        (_set_cell("measurements.csv", 5, "x", "0.123"),
         r"measurements\.csv: row 6 has robot 5 measure at \[0\.123, .*\] in iteration 1, where "
         r"trajectory\.npz never has it \(the file is of another run\)$"),
        (_set_summary(steps=5),
         r"trajectory\.npz: \d+ steps, but summary\.json counts 5 steps; the files are of "
         r"different runs$"),
        (_set_summary(measurements=3),
         r"measurements\.csv: 24 rows, but summary\.json counts 3 measurements"),
        (_set_summary(final_mse=0.5),
         r"summary\.json: final_mse is 0\.5, the run's files give \d\.\d+"),
        (_set_summary(scenario="office"),
         r"summary\.json: scenario is 'office', the run's files give 'scenario1'$"),
        (_set_summary(robots=9),
         r"trajectory\.npz: 8 robots, but summary\.json counts 9 robots"),
    ],
    ids=lambda v: None if callable(v) else "-".join(re.findall(r"[a-z_]+", v)[:4]),
)  # fmt: skip
def test_damaged_values_are_one_config_error_naming_the_file_and_the_value(
    run_dir, tmp_path, damage, message
):
    d = _copy(run_dir, tmp_path)
    damage(d)
    with pytest.raises(ConfigError, match=message) as info:
        load_run(d)
    assert "\n" not in str(info.value) and str(d) in str(info.value)


@pytest.fixture(scope="module")
def other_run_dir(tmp_path_factory):
    """A run of the same configuration as ``run_dir``'s with another seed."""
    config = apply_overrides(load_scenario("scenario1"), ["iterations=3", "navigation.timeout=1.0"])
    return _with_history(swarmcov.run(config, seed=2)).save(tmp_path_factory.mktemp("o") / "run")


@pytest.mark.parametrize(
    "name, message",
    [
        ("measurements.csv", r"measurements\.csv: (row \d+ has robot \d+ measure at .* "
                             r"\(the file is of another run\)|\d+ rows, but summary\.json)"),
        ("summary.json", r"(summary\.json: \w+ is .*, the run's files give|"
                         r"seed \d+ is not the seed of summary\.json)"),
        ("metrics.csv", r"summary\.json: \w+ is .*, the run's files give"),
        ("trajectory.npz", r"(measurements\.csv: row \d+ has robot|"
                           r"summary\.json: \w+ is .*, the run's files give)"),
    ],
)  # fmt: skip
def test_a_file_of_another_run_is_refused(run_dir, other_run_dir, tmp_path, name, message):
    d = _copy(run_dir, tmp_path)
    assert (d / name).read_bytes() != (other_run_dir / name).read_bytes()
    (d / name).write_bytes((other_run_dir / name).read_bytes())
    with pytest.raises(ConfigError, match=message):
        load_run(d)


def test_the_summary_is_compared_as_the_writer_computes_it(result, run_dir):
    from swarmcov.record.checks import summary_differences

    data = json.loads((run_dir / "summary.json").read_text())
    assert summary_differences(data, load_run(run_dir)) == []
    edited = {**data, "final_max_variance": data["final_max_variance"] * (1 + 1e-6)}
    assert [k for k, _, _ in summary_differences(edited, result)] == ["final_max_variance"]
    within = {**data, "final_max_variance": data["final_max_variance"] * (1 + 1e-12)}
    assert summary_differences(within, result) == []  # a last-bit difference between machines
    older = {k: v for k, v in data.items() if k != "final_mse"}  # an older swarmcov's
    assert summary_differences(older, result) == []


# ------------------------------------------------------------------ atomic single files
def test_atomic_file_leaves_nothing_on_failure_and_keeps_plain_permissions(tmp_path):
    dest = tmp_path / "out.bin"
    dest.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_output_file(dest) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("boom")
    assert dest.read_bytes() == b"old" and sorted(tmp_path.iterdir()) == [dest]
    write_bytes_atomic(dest, b"new")
    assert dest.read_bytes() == b"new" and sorted(tmp_path.iterdir()) == [dest]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(dest.stat().st_mode) == 0o666 & ~umask


# ------------------------------------------------------------------ table reading
@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=3, max_size=3),
        min_size=1,
        max_size=40,
    )
)
def test_read_table_fast_path_gives_loadtxts_bits(tmp_path_factory, rows):
    """Tables as the writer writes them (repr of each float, nan and inf included) read to the
    same bits through pyarrow as through np.loadtxt, the parser they had before."""
    path = tmp_path_factory.mktemp("table") / "t.csv"
    path.write_text("a,b,c\n" + "".join(",".join(repr(v) for v in r) + "\n" for r in rows))
    got = read_table(path, ("a", "b", "c"))
    want = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    got = np.column_stack([got[c] for c in "abc"])
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_array_equal(got[ok].view(np.int64), want[ok].view(np.int64))


@pytest.mark.parametrize(
    "text",
    ["a,b\n#note\n1,2\n", "a,b\n1,2\n\n3,4\n", "a,b\n", "a,b\n 1.5, -2e-3\n"],
    ids=["comment", "blank line", "no rows", "spaces"],
)
@pytest.mark.filterwarnings("ignore:loadtxt. input contained no data")
def test_read_table_reads_what_loadtxt_reads(tmp_path, text):
    path = tmp_path / "t.csv"
    path.write_text(text)
    got = read_table(path)
    want = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).reshape(-1, 2)
    np.testing.assert_array_equal(np.column_stack([got["a"], got["b"]]), want)


@pytest.mark.parametrize("text", ['a,b\n"1",2\n', "a,b\n1,2\n3\n", "a,b\nx,1\n", "a,b\n1,2\n3,"])
def test_read_table_rejects_what_loadtxt_rejects(tmp_path, text):
    path = tmp_path / "t.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match="t.csv: "):
        read_table(path)
