"""The engine writes the same files as the mission before it (fixtures in tests/fixtures/runs,
written by ``tests/fixtures/make_run_fixtures.py`` with the code before the engine).

The bytes of a run depend on the BLAS kernels the machine's CPU selects (OpenBLAS picks its
kernels at run time: the same code and seed give different last bits on Haswell and on
Sandybridge kernels), so the fixtures come in sets, one folder per BLAS configuration, each
written by the code before the engine on such a machine and holding its ``blas.json`` (the
libraries, versions and kernel architectures ``threadpoolctl`` reports; the first set,
``unrecorded``, was written before they were recorded). A run is compared with the set of this
machine's configuration, or with any set when none is recorded for it; with no set to compare
to, the test is skipped and says how to write one.

One result has changed on purpose since: the obstacle velocity obstacles now have a time
horizon (``navigation.obstacle_horizon_s``, default 1 s), which removes the stall of isolated
robots in front of obstacles. With the literal infinite horizon of the paper and of the code
before (``navigation.obstacle_horizon_s = inf``) every file is still the same.

Every result file is compared byte for byte, wall-clock fields aside (``wall_time_s`` in
``summary.json`` and the ``t_*_s`` columns of ``metrics.csv``). ``config.toml`` has gained the
keys of the stages chosen by name; it is compared as data: the fixture's file, read by today's
code, is the same configuration.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fixtures.blas import blas_configuration

import swarmcov
from swarmcov.config import read_toml

FIXTURES = Path(__file__).parent / "fixtures" / "runs"
BLAS_FILE = "blas.json"
#: The setting under which today's code reproduces the code before the engine.
FORMER_BEHAVIOUR = ["navigation.obstacle_horizon_s=inf"]


def _cases() -> dict[str, tuple[str, list[str]]]:
    text = (Path(__file__).parent / "fixtures" / "make_run_fixtures.py").read_text()
    namespace: dict = {}
    start = text.index("CASES = {")
    end = text.index("}\n", start) + 2
    exec(text[start:end], namespace)
    return namespace["CASES"]


CASES = _cases()


def _fixture_sets() -> tuple[list[Path], bool]:
    """The fixture sets to compare with: the set recorded for this machine's BLAS
    configuration (and ``True``), or every set when none is (and ``False``)."""
    sets = sorted(d for d in FIXTURES.iterdir() if d.is_dir())
    here = blas_configuration()

    def recorded(d: Path) -> bool:
        f = d / BLAS_FILE
        return f.is_file() and json.loads(f.read_text(encoding="utf-8")) == here

    mine = [d for d in sets if recorded(d)]
    return (mine, True) if mine else (sets, False)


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


@pytest.mark.parametrize("case", sorted(CASES))
def test_run_matches_fixture(case: str) -> None:
    scenario, sets = CASES[case]
    config = swarmcov.apply_overrides(swarmcov.load_scenario(scenario), sets + FORMER_BEHAVIOUR)
    files = _files(swarmcov.run(config, seed=3))
    sets, recorded = _fixture_sets()
    differing = {}
    for fixture_set in sets:
        differ = []
        for path in sorted((fixture_set / case).iterdir()):
            if path.name == "config.toml":
                former = swarmcov.apply_overrides(read_toml(path), FORMER_BEHAVIOUR)
                assert former.to_dict() == config.to_dict()
                continue
            assert path.name in files, path.name
            if files[path.name] != path.read_bytes():
                differ.append(path.name)
        if not differ:
            return
        differing[fixture_set.name] = differ
    if recorded:
        pytest.fail(f"{case}: files differ from the fixture of this BLAS: {differing}")
    pytest.skip(
        f"no fixture set for this machine's BLAS ({blas_configuration()}); the sets there "
        f"differ ({differing}). Write one with the code before the engine: git worktree add "
        "--detach BASE 0000152, then PYTHONPATH=BASE/src python "
        "tests/fixtures/make_run_fixtures.py tests/fixtures/runs/NAME"
    )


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
