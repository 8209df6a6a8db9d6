"""The command line, called in-process."""

import json

import pytest

from swarmcov.cli import main
from swarmcov.scenarios import list_scenarios

FAST = ["--iterations", "2", "--set", "navigation.timeout=1.0", "--quiet"]


def _write(tmp_path, text, name="world.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_run_default_scenario_writes_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", *FAST, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "scenario1" and summary["iterations"] == 2
    assert summary["collisions"] == 0
    # the resolved config re-runs
    assert main(["run", str(out / "config.toml"), "--quiet", "--out", str(tmp_path / "b")]) == 0
    again = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert again["final_max_variance"] == summary["final_max_variance"]


def test_run_options_reach_the_config(tmp_path):
    out = tmp_path / "run"
    args = ["run", "scenario3", "--robots", "4", "--strategy", "2", "--seed", "5"]
    args += ["--var-threshold", "0.9", *FAST, "--out", str(out)]
    assert main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    assert (s["robots"], s["strategy"], s["seed"], s["var_threshold"]) == (4, 2, 5, 0.9)


def test_scenarios_lists_presets(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == list_scenarios()


BAD_FILES = {
    "overlap": (
        "[robots]\ncount = 2\nstart = 'positions'\npositions = [[0.5, 0.5], [0.51, 0.5]]\n",
        "overlap",
    ),
    "in_obstacle": (
        "[world]\nobstacles = [[0.5, 0.5, 0.1]]\n"
        "[robots]\ncount = 1\nstart = 'positions'\npositions = [[0.52, 0.5]]\n",
        "obstacle",
    ),
    "outside": (
        "[robots]\ncount = 1\nstart = 'positions'\npositions = [[1.5, 0.5]]\n",
        "domain",
    ),
    "obstacle_outside": ("[world]\nobstacles = [[1.5, 0.5, 0.1]]\n", "world.obstacles[0]"),
    "radius": ("[robots]\nradius = 0\n", "robots.radius"),
    "spacing": ("[world]\nspacing = -0.02\n", "world.spacing"),
    "speed": ("[navigation]\nv_max = 0\n", "navigation.v_max"),
    "too_many": ("[robots]\ncount = 5000\n", "robots.count"),
    "unknown_key": ("[robots]\ncolor = 'red'\n", "robots.color"),
    "malformed": ("[robots\ncount = 3\n", "malformed TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_exit_2_nothing_written(case, tmp_path, capsys):
    text, needle = BAD_FILES[case]
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["run", path, *FAST, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["world.toml"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "nosuch"], "unknown scenario 'nosuch'"),
        (["run", "--set", "robots.radius=-1"], "robots.radius"),
        (["run", "--set", "mission.colour=1"], "mission.colour"),
        (["run", "--robots", "0"], "robots.count"),
        (["run", "--iterations", "0"], "mission.iterations"),
        (["run", "--var-threshold", "-1"], "mission.var_threshold"),
        (["navigate", "nosuch"], "nosuch"),
    ],
)
def test_bad_arguments_exit_2(args, needle, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*args, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_unwritable_or_taken_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("mine")
    assert main(["run", *FAST, "--out", str(blocker / "sub")]) == 2
    assert "not a writable directory" in capsys.readouterr().err
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "notes.txt").write_text("user data")
    assert main(["run", *FAST, "--out", str(taken)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (taken / "notes.txt").read_text() == "user data"
    assert blocker.read_text() == "mine"


def test_argparse_errors_are_status_2(capsys):
    assert main(["run", "--strategy", "3"]) == 2
    assert main(["frobnicate"]) == 2


def test_navigate_circle(tmp_path, capsys):
    out = tmp_path / "nav"
    assert main(["navigate", "circle", "--robots", "8", "--quiet", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["robots"] == 8 and s["all_arrived"] is True
    assert s["min_robot_clearance"] >= 0
    assert (out / "trajectory.npz").exists()
