"""Configuration inputs checked before anything runs: files, sweeps, navigation files, start
positions and the memory a run needs."""

import numpy as np
import pytest

from swarmcov.cli import main
from swarmcov.config import (
    Config,
    apply_overrides,
    check_resources,
    estimate_memory,
    memory_limit,
    read_toml,
)
from swarmcov.errors import ConfigError
from swarmcov.experiments.sweep import load_sweep
from swarmcov.navigation import NavigationSpec, load_navigation
from swarmcov.scenarios import load_scenario
from swarmcov.world import CONTACT_TOLERANCE, World, check_positions

FAST = ["--iterations", "1", "--set", "navigation.timeout=0.5", "--quiet"]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


# ------------------------------------------------------------------ files that are not text
BAD_BYTES = {
    "utf16": "[robots]\ncount = 3\n".encode("utf-16"),
    "binary": bytes(range(256)),
    "latin1": "name = 'caf\xe9'\n".encode("latin-1"),
}


@pytest.mark.parametrize("kind", sorted(BAD_BYTES))
def test_non_utf8_files_are_one_line_errors(kind, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_bytes(BAD_BYTES[kind])
    with pytest.raises(ConfigError, match="not UTF-8|not text"):
        read_toml(path)
    with pytest.raises(ConfigError, match="not UTF-8|not text"):
        load_sweep(path)
    with pytest.raises(ConfigError, match="not UTF-8|not text"):
        load_navigation(path)
    for cmd in (
        ["run", str(path), *FAST],
        ["sweep", str(path), "--quiet"],
        ["navigate", str(path)],
    ):
        out = tmp_path / "out"
        assert main([*cmd, "--out", str(out)]) == 2
        assert str(path) in _one_line_error(capsys)
        assert not out.exists()


def test_a_directory_is_reported_as_one(tmp_path, capsys):
    (tmp_path / "runs").mkdir()
    for cmd in (["run", str(tmp_path / "runs"), *FAST], ["navigate", str(tmp_path / "runs")]):
        assert main([*cmd, "--out", str(tmp_path / "out")]) == 2
        line = _one_line_error(capsys)
        assert "is a directory" in line and "does not exist" not in line
    with pytest.raises(ConfigError, match="is a directory"):
        load_sweep(tmp_path / "runs")
    sweep = tmp_path / "s.toml"
    sweep.write_text('scenario = "runs/"\nseeds = 1\n')
    with pytest.raises(ConfigError, match="is a directory"):
        load_sweep(sweep)


# ------------------------------------------------------------------ sweeps fail up front
@pytest.mark.parametrize(
    "grid, needle",
    [
        ('"estimation.method" = ["exact", "bogus"]', "estimation.method: must be one of"),
        ('"navigation.navigator" = ["hrvo", "orca"]', "navigation.navigator: must be one of"),
        ('"world.spacing" = [0.05, 1e-5]', "world.spacing: the run needs about"),
    ],
)
def test_sweep_validates_every_run_before_submitting(grid, needle, tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    path.write_text(f'scenario = "scenario1"\nseeds = 2\n[set]\niterations = 1\n[grid]\n{grid}\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    assert needle in _one_line_error(capsys)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.toml"]


# ------------------------------------------------------------------ navigation files
@pytest.mark.parametrize(
    "key, value",
    [
        ("robots.starts", '"abc"'),
        ("robots.goals", "[[1, 1], [2, 2]]"),
        ("robots.radius", "[1]"),
        ("world.domain", '"x"'),
        ("world.domain", "[0, 1, 0]"),
        ("world.obstacles", "3"),
        ("navigation.max_steps", '"x"'),
        ("navigation.max_steps", "2.5"),
        ("navigation.neighbor_distance", "true"),
        ("navigation.time_horizon", "-1"),
        ("navigation.preferred", "3"),
    ],
)
def test_navigation_file_wrong_types_are_one_line_errors(key, value, tmp_path, capsys):
    tables = {"robots": {"starts": "[[0.0, 0.0]]", "goals": "[[1.0, 1.0]]"}}
    table, name = key.split(".")
    tables.setdefault(table, {})[name] = value
    path = tmp_path / "nav.toml"
    path.write_text(
        "".join(
            f"[{t}]\n" + "".join(f"{k} = {v}\n" for k, v in body.items())
            for t, body in tables.items()
        )
    )
    with pytest.raises(ConfigError) as err:
        load_navigation(path)
    assert str(err.value).startswith(f"{key}: ")
    assert main(["navigate", str(path), "--quiet"]) == 2
    assert _one_line_error(capsys).startswith(f"swarmcov: error: {key}: ")


def test_navigation_spec_from_python_validates_alike():
    spec = NavigationSpec(
        starts=[[0, 0]], goals=[[1, 1]], max_steps=3.0, domain=[-1, 2, -1, 2], radius=0.1
    )
    assert spec.max_steps == 3 and isinstance(spec.max_steps, int)
    assert spec.domain == (-1.0, 2.0, -1.0, 2.0)
    with pytest.raises(ConfigError, match=r"^robots\.starts: "):
        NavigationSpec(starts="abc", goals=[[1, 1]])
    with pytest.raises(ConfigError, match=r"^world\.domain: must be wider and taller"):
        NavigationSpec(starts=[[0, 0]], goals=[[0, 0]], domain=(-1, 1, -1, 1), radius=1.5)


# ------------------------------------------------------------------ start positions
def test_positions_override_reaches_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "scenario1", *FAST, "--robots", "2", "--out", str(out)]
    assert main([*args, "--set", "robots.positions=[[0.5, 0.3], [0.5, 0.7]]"]) == 0
    assert read_toml(out / "config.toml").robots.positions == ((0.5, 0.3), (0.5, 0.7))
    bad = ["robots.positions=[[0.5, 0.3], [0.5, 0.32]]"]
    assert main([*args[:-1], str(tmp_path / "b"), "--set", *bad]) == 2
    assert "robots.positions[1]: robots 0 and 1 touch or overlap" in _one_line_error(capsys)
    assert main(["run", *FAST, "--out", str(tmp_path / "c"), "--set", bad[0]]) == 2
    line = _one_line_error(capsys)
    assert "robots.count" in line and "robots.positions" in line
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()


def test_touching_starts_are_rejected_with_one_tolerance():
    w, r = World(obstacles=[[0.5, 0.5, 0.1]]), 0.02
    gap = 4 * CONTACT_TOLERANCE * r  # clearly apart, by more than the tolerance
    check_positions(w, [[0.1, 0.1], [0.1 + 2 * r + gap, 0.1]], r)
    check_positions(w, [[0.5 + 0.1 + r + gap, 0.5]], r)
    check_positions(w, [[r + gap, 0.5]], r)
    for pos, needle in (
        ([[0.1, 0.1], [0.1 + 2 * r, 0.1]], "touch or overlap"),  # robots touching
        ([[0.5 + 0.1 + r, 0.5]], "obstacle"),  # touching the obstacle
        ([[r, 0.5]], "boundary"),  # touching the wall
    ):
        with pytest.raises(ConfigError, match=needle):
            check_positions(w, pos, r)


def test_touching_start_positions_are_rejected_by_the_config():
    r = 0.02
    with pytest.raises(ConfigError, match="touch or overlap"):
        apply_overrides(
            Config(), ["robots=2", f"robots.positions=[[0.3, 0.5], [{0.3 + 2 * r!r}, 0.5]]"]
        )


# ------------------------------------------------------------------ memory
def test_memory_estimate_grows_as_each_part_should():
    base = Config()
    e = estimate_memory(base)
    assert set(e) == {"grid", "estimator", "navigator", "record"} and all(v > 0 for v in e.values())
    twice = estimate_memory(base.replace_key("world.spacing", 0.01))  # 4x the cells
    assert twice["grid"] == 4 * e["grid"]
    cells = base.replace_key("estimation.method", "cells")
    q = 50 * 50
    assert estimate_memory(cells)["estimator"] == 8 * q * q
    assert estimate_memory(cells.replace_key("robots", 16))["estimator"] == 8 * q * q
    m = base.robots.count * base.mission.iterations
    assert e["estimator"] == 8 * (m * m // 2 + m * q)  # Cholesky triangle and the grid solve
    long = estimate_memory(base.replace_key("iterations", 1000))["estimator"]
    assert long > 10 * e["estimator"]  # 10x the measurements: more than 10x (the m^2 / 2 term)
    few = estimate_memory(base.replace_key("navigation.max_neighbors", 3))["navigator"]
    assert few < e["navigator"]


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["world.spacing=1e-5"], "world.spacing"),
        # the per-cell GP's q x q covariance on 250,000 cells, which shrinks with the grid (an
        # exact GP of 10^6 robots resolves to "auto", whose exact part stays bounded)
        (["world.spacing=0.002", "estimation.method=cells"], "world.spacing"),
        (
            [
                "robots=1000000",
                "robots.radius=2e-4",
                "robots.clearance=0",
                "estimation.method=cells",
            ],
            # the count is what the user asked for; the message also names the key that would
            # shrink the navigator's part (navigation.max_neighbors)
            "robots.count",
        ),
        (
            [
                "robots=1000000",
                "robots.radius=2e-4",
                "robots.clearance=0",
                "estimation.method=cells",
            ]
            + ["navigation.max_neighbors=10"],
            "robots.count",
        ),
    ],
)
def test_runs_that_do_not_fit_in_memory_are_refused(overrides, key, tmp_path, capsys):
    config = apply_overrides(Config(), overrides)
    with pytest.raises(ConfigError) as err:
        check_resources(config)
    msg = str(err.value)
    assert msg.startswith(f"{key}: the run needs about ") and "limit" in msg, msg
    assert "SWARMCOV_MEMORY_LIMIT" in msg


def test_memory_limit_from_the_environment(monkeypatch):
    default = memory_limit()
    assert default is not None and default > 0
    small = apply_overrides(Config(), ["iterations=2"])
    assert check_resources(small) == estimate_memory(small)
    monkeypatch.setenv("SWARMCOV_MEMORY_LIMIT", "1000")
    assert memory_limit() == 1000
    with pytest.raises(ConfigError, match=r"limit of 1000 B \(SWARMCOV_MEMORY_LIMIT\)"):
        check_resources(small)
    monkeypatch.setenv("SWARMCOV_MEMORY_LIMIT", "lots")
    with pytest.raises(ConfigError, match="SWARMCOV_MEMORY_LIMIT: must be a number of bytes"):
        memory_limit()


def test_presets_fit():
    for name in ("scenario1", "scenario2", "scenario3", "swarm256"):
        parts = check_resources(load_scenario(name))
        assert np.isfinite(sum(parts.values()))


# ------------------------------------------------------------------ programming errors
def test_programming_errors_are_not_reported_as_bad_input():
    from swarmcov import decision, partition
    from swarmcov.planning import GridPlanner

    world = World()
    calls = [
        lambda: partition.voronoi(world, np.zeros((0, 2))),
        lambda: partition.voronoi(world, np.full((2, 2), np.nan)),
        lambda: decision.draw_decisions(np.zeros(3), np.random.default_rng(0), "cubic"),
        lambda: GridPlanner(world, -0.1, 0.0),
    ]
    for call in calls:
        with pytest.raises((ValueError, TypeError)) as err:
            call()
        assert not isinstance(err.value, ConfigError), err.value


def test_sweep_keys_that_depend_on_each_other_may_come_in_any_order(tmp_path):
    from swarmcov.experiments.sweep import parse_sweep

    sweep = parse_sweep(
        'scenario = "scenario1"\nseeds = 1\n[set]\n'
        '"robots.positions" = [[0.5, 0.35], [0.5, 0.65]]\nrobots = 2\n'
        '[grid]\n"robots.radius" = [0.02, 0.03]\n'
    )
    runs = sweep.runs()
    assert [r.config.robots.start for r in runs] == ["positions", "positions"]
    assert [r.config.robots.radius for r in runs] == [0.02, 0.03]
