"""The engine writes the same files as the mission before it (fixtures in tests/fixtures/runs,
written by ``tests/fixtures/make_run_fixtures.py`` with the code before the engine).

The last bits of a run depend on the machine: the BLAS kernels OpenBLAS picks for the CPU,
numpy's run-time SIMD dispatch (``exp`` and friends), the CPU numba compiles its kernels for,
and the library versions (tests/fixtures/machine.py lists what was measured to matter). So the
fixtures come in sets, one folder per machine, each written by the code before the engine on
such a machine and holding its ``machine.json`` (:func:`fixtures.machine.machine_key`). Two
older sets carry less: ``unrecorded`` (written before machines were recorded) and one with a
``blas.json`` only (its BLAS configuration).

- :func:`test_run_matches_fixture`: on a machine with a set of its own (an equal key), every
  result file is compared byte for byte and a difference fails. With none, it is skipped and
  says in one line how to record one: ``python tests/fixtures/record_fixtures.py``.
- :func:`test_run_agrees_with_every_fixture_set`: on any machine, the run agrees with every
  set in what carries across machines (see there: the first iteration, within a relative
  tolerance of ``1e-9``, and the labels exactly).

Two results have changed on purpose since: the obstacle velocity obstacles now have a time
horizon (``navigation.obstacle_horizon_s``, default 1 s), which removes the stall of isolated
robots in front of obstacles; and robots that lost sight of their waypoint are re-routed and
deadlocks broken (``navigation.unstick``, default on; with the infinite horizon, Scenario 2's
16 robots meet such a deadlock in iteration 1). With the literal infinite horizon of the paper
and of the code before and neither (``navigation.obstacle_horizon_s = inf``,
``navigation.unstick = false``) every file is still the same.

Every result file is compared, wall-clock fields aside (``wall_time_s`` in ``summary.json`` and
the ``t_*_s`` columns of ``metrics.csv``). ``config.toml`` has gained the keys of the stages
chosen by name, and the run's seed (``seed = 3``, so that ``swarmcov run DIR/config.toml`` is
the same run); it is compared as data: the fixture's file, read by today's code, is the same
configuration as the one run, and so is today's ``config.toml`` read back, which states seed 3.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fixtures.machine import machine_key, set_name

import swarmcov
from swarmcov.config import parse_toml, read_toml

FIXTURES = Path(__file__).parent / "fixtures" / "runs"
MACHINE_FILE = "machine.json"
RECORD = "python tests/fixtures/record_fixtures.py"
#: The setting under which today's code reproduces the code before the engine.
FORMER_BEHAVIOUR = ["navigation.obstacle_horizon_s=inf", "navigation.unstick=false"]
#: Relative and absolute tolerance of the comparison across machines
#: (:func:`test_run_agrees_with_every_fixture_set` says why).
RTOL, ATOL = 1e-9, 1e-12


def _cases() -> dict[str, tuple[str, list[str]]]:
    text = (Path(__file__).parent / "fixtures" / "make_run_fixtures.py").read_text()
    namespace: dict = {}
    start = text.index("CASES = {")
    end = text.index("}\n", start) + 2
    exec(text[start:end], namespace)
    return namespace["CASES"]


CASES = _cases()


def _all_sets() -> list[Path]:
    return sorted(d for d in FIXTURES.iterdir() if d.is_dir() and not d.name.startswith("."))


@functools.cache
def _key() -> str:
    return json.dumps(machine_key(), sort_keys=True)


def _machine_sets() -> list[Path]:
    """The sets recorded on a machine of this machine's key."""

    def mine(d: Path) -> bool:
        f = d / MACHINE_FILE
        return (
            f.is_file() and json.dumps(json.loads(f.read_text("utf-8")), sort_keys=True) == _key()
        )

    return [d for d in _all_sets() if mine(d)]


#: Columns and summary fields added since the fixtures were written (an intended change of the
#: files: the normalised coverage cost and the stall count, whose values are tested elsewhere).
ADDED_COLUMNS = ("cost_normalized", "stalled_steps")
ADDED_SUMMARY = ("final_cost_normalized", "stalled_steps")


def _strip(name: str, data: bytes) -> bytes:
    if name == "summary.json":
        s = json.loads(data)
        s.pop("wall_time_s")
        for key in ADDED_SUMMARY:
            s.pop(key, None)
        return (json.dumps(s, indent=2, sort_keys=True) + "\n").encode()
    if name == "metrics.csv":
        lines = data.decode().splitlines()
        header = lines[0].split(",")
        keep = [
            i for i, h in enumerate(header) if not h.startswith("t_") and h not in ADDED_COLUMNS
        ]
        rows = (",".join(row.split(",")[i] for i in keep) for row in lines)
        return ("\n".join(rows) + "\n").encode()
    return data


def _files(result: swarmcov.Result) -> dict[str, bytes]:
    return {k: _strip(k, v) for k, v in result.files(snapshot=False).items()}


@functools.cache
def _former_run(case: str) -> tuple[swarmcov.Config, dict[str, bytes]]:
    """The configuration and files of ``case`` with today's code in the former behaviour (one
    run per case and process: both comparisons read it)."""
    scenario, sets = CASES[case]
    config = swarmcov.apply_overrides(swarmcov.load_scenario(scenario), sets + FORMER_BEHAVIOUR)
    return config, _files(swarmcov.run(config, seed=3))


def _check_config(
    fixture_set: Path, case: str, config: swarmcov.Config, files: dict[str, bytes]
) -> None:
    former = swarmcov.apply_overrides(
        read_toml(fixture_set / case / "config.toml"), FORMER_BEHAVIOUR
    )
    assert former.to_dict() == config.to_dict(), fixture_set.name
    written = files["config.toml"].decode()
    assert parse_toml(written).to_dict() == former.to_dict(), fixture_set.name
    assert tomllib.loads(written)["seed"] == 3


@pytest.mark.parametrize("case", sorted(CASES))
def test_run_matches_fixture(case: str) -> None:
    """Byte for byte against the set recorded on a machine of this key (any difference fails);
    skipped, with the command that records one, when there is none."""
    sets = _machine_sets()
    if not sets:
        pytest.skip(
            f"no fixture set for this machine ({set_name(machine_key())}): compared across "
            f"machines only; record one with `{RECORD}`"
        )
    config, files = _former_run(case)
    differing = {}
    for fixture_set in sets:
        _check_config(fixture_set, case, config, files)
        names = sorted(p.name for p in (fixture_set / case).iterdir() if p.name != "config.toml")
        assert set(names) <= set(files), (fixture_set.name, names)
        differ = [n for n in names if files[n] != (fixture_set / case / n).read_bytes()]
        if differ:
            differing[fixture_set.name] = differ
    assert not differing, f"{case}: files differ from this machine's fixture set: {differing}"


# ------------------------------------------------------------------ across machines
def _csv(data: bytes) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(io.StringIO(data.decode())))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)


def _close(what: str, got: np.ndarray, want: np.ndarray) -> None:
    assert got.shape == want.shape, (what, got.shape, want.shape)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, err_msg=what)


def _npz(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data)) as z:
        return {k: z[k] for k in z.files}


def _first_iteration(files: dict[str, bytes]) -> dict[str, np.ndarray]:
    """What a run's files hold of its first iteration (and its fixed data), as arrays."""
    out: dict[str, np.ndarray] = {}
    header, rows = _csv(files["measurements.csv"])
    assert header == ["iteration", "robot", "x", "y", "value"], header
    out["measurements"] = rows[rows[:, 0] == 1]
    header, rows = _csv(files["metrics.csv"])
    assert header[0] == "iteration" and rows[0, 0] == 1, header
    out["metrics"] = rows[:1]
    out["metrics_header"] = np.array(header)
    traj = _npz(files["trajectory.npz"])
    first = traj["iteration"] <= 1  # the start and the steps of the first iteration's moves
    out["steps"] = np.array(np.count_nonzero(first))
    for name in ("positions", "time"):
        out[name] = traj[name][first]
    for name in ("centroids", "raw_centroids", "goals", "explore", "moved"):
        out[name] = traj[name][:1]
    out["routes"] = traj["routes"][traj["routes"][:, 0] == 1]
    for name in ("domain", "obstacles", "radius", "clearance"):
        out[name] = traj[name]
    post = _npz(files["posterior.npz"])
    for name in ("truth", "x", "y", "free", "kernel", "scale", "noise_variance"):
        out[f"posterior.{name}"] = post[name]
    summary = json.loads(files["summary.json"])
    for name in ("scenario", "seed", "robots", "strategy", "var_threshold"):
        out[f"summary.{name}"] = np.array(str(summary[name]))
    return out


#: Compared exactly across machines: labels, counts, decisions and the fixed data of a run.
EXACT = ("metrics_header", "steps", "explore", "moved", "domain", "obstacles", "radius",
         "clearance", "posterior.x", "posterior.y", "posterior.free", "posterior.kernel",
         "posterior.scale", "posterior.noise_variance")  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_run_agrees_with_every_fixture_set(case: str) -> None:
    """Against every set, whatever machine it was recorded on: the labels of the run, its fixed
    data (the domain, the obstacles, the true field's grid) and its decisions of the first
    iteration exactly; the first iteration's numbers (the measurements, the first posterior's
    metrics row: maximum and mean variance, estimated and true cost, error; the Voronoi centroids,
    the goals, the routes and every position until the first iteration's moves end; the true
    field) within a relative tolerance of ``RTOL = 1e-9`` (absolute ``1e-12``).

    Why the first iteration and why ``1e-9``: across the recorded sets and an AMD EPYC (Zen 5)
    under forced configurations (OpenBLAS's Prescott, Sandybridge or SkylakeX kernels, numpy
    without its AVX-512 or AVX2 paths, numba compiling for a generic CPU) the first iteration
    agrees to ``4e-13`` relative at most, ``2e-14`` mostly (rounding in a different order,
    amplified by the GP's solves). Later iterations agree as
    closely in most cases, but not in all: in ``scenario2_16`` a robot's arrival moves by one
    step during the second iteration and from there the runs part by up to ``1e-1`` (a robot
    goes round the other side of a neighbour). ``1e-9`` leaves three orders of magnitude above
    the rounding and still fails on any change of the method: a changed kernel, seed, decision
    rule or planner moves these numbers by far more than ``1e-9``."""
    config, files = _former_run(case)
    for fixture_set in _all_sets():
        _check_config(fixture_set, case, config, files)
        _assert_agrees(files, fixture_set / case)


def _assert_agrees(files: dict[str, bytes], fixture: Path) -> None:
    """The first iteration of a run's ``files`` agrees with the ``fixture`` folder's."""
    got = _first_iteration(files)
    want = _first_iteration({p.name: p.read_bytes() for p in fixture.iterdir()})
    assert got.keys() == want.keys()
    for name in got:
        what = f"{fixture.parent.name}/{fixture.name}: {name}"
        if name in EXACT or name.startswith("summary.") or got[name].dtype.kind in "bUS":
            assert got[name].shape == want[name].shape, what
            assert np.array_equal(got[name], want[name]), what
        else:
            _close(what, got[name], want[name])


def _perturbed(files: dict[str, bytes], rel: float) -> dict[str, bytes]:
    """``files`` with the first measured value of iteration 1 scaled by ``1 + rel``."""
    lines = files["measurements.csv"].decode().splitlines()
    row = lines[1].split(",")
    row[-1] = repr(float(row[-1]) * (1.0 + rel))
    return {**files, "measurements.csv": "\n".join([lines[0], ",".join(row), *lines[2:]]).encode()}


def test_agreement_across_machines_fails_on_a_change() -> None:
    """The comparison across machines can fail: a measured value moved by 1e-8 relative (ten
    times the tolerance), another seed and another strategy are each told apart from every set,
    and a value moved by 1e-11 (a hundredth of the tolerance) is not."""
    case = "scenario3_st2"
    _, files = _former_run(case)

    def run(extra: list[str], seed: int) -> dict[str, bytes]:
        scenario, sets = CASES[case]
        overrides = sets + extra + FORMER_BEHAVIOUR
        return _files(
            swarmcov.run(
                swarmcov.apply_overrides(swarmcov.load_scenario(scenario), overrides), seed=seed
            )
        )

    changed = {
        "a value moved by 1e-8": _perturbed(files, 1e-8),
        "seed 4": run([], 4),
        "strategy 1": run(["strategy=1"], 3),
    }
    for fixture_set in _all_sets():
        _assert_agrees(_perturbed(files, 1e-11), fixture_set / case)
        for what, other in changed.items():
            with pytest.raises(AssertionError):
                _assert_agrees(other, fixture_set / case)
                pytest.fail(f"{what} agrees with {fixture_set.name}")  # not reached


@pytest.mark.parametrize("case", ["scenario1", "scenario3_st2_threshold", "scenario1_variants"])
def test_stepping_matches_run(case: str) -> None:
    """Stepping the engine by hand gives the files of ``run()``."""
    scenario, sets = CASES[case]
    config = swarmcov.apply_overrides(swarmcov.load_scenario(scenario), sets)
    mission = swarmcov.Mission(config, seed=3)
    rows = []
    while not mission.done:
        rows.append(mission.step())
    assert [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))
    stepped = _files(mission.result())
    assert stepped == _files(swarmcov.run(config, seed=3))
