"""Names that become paths stay in the output folder, --out may be a symbolic link, and a run
directory's config.toml reads back, as the same run, from any directory.

The property tests draw labels, grid values and names with Hypothesis and check the paths
swarmcov builds from them (and, for a benchmark's random worlds, what it writes);
``tests/test_hostile.py`` (items r3.1 to r3.10) runs the end-to-end cases through the command
line.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmcov
from swarmcov.cli import main
from swarmcov.cli.run import _default_out
from swarmcov.config import Config, apply_overrides, read_scenario, read_toml
from swarmcov.errors import ConfigError
from swarmcov.experiments.benchmark import parse_benchmark
from swarmcov.experiments.benchmark.render import figure_path
from swarmcov.experiments.sweep.spec import parse_sweep
from swarmcov.io import (
    MAX_NAME,
    atomic_output_file,
    check_output_dir,
    output_target,
    safe_name,
    write_text_atomic,
)
from swarmcov.world import write_map

FAST = ["--iterations", "2", "--set", "navigation.timeout=0.5"]
# any text TOML can hold (no lone surrogates), short or past the longest name
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=150)
SAFE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")


def _stays_in(folder: Path, relative: str | Path) -> bool:
    """``folder / relative`` is inside ``folder``, ``..`` and absolute parts taken literally as
    the operating system would."""
    full = Path(os.path.normpath(folder / relative))
    return full.is_relative_to(folder) and full != folder


def _files_under(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() or p.is_symlink())


# ------------------------------------------------------------------------------- names
@settings(max_examples=300, deadline=None)
@given(TEXT)
def test_a_safe_name_is_one_ordinary_name_in_its_folder(text: str) -> None:
    name = safe_name(text)
    assert name not in ("", ".", "..") and not name.startswith(".")
    assert "/" not in name and "\\" not in name and "\x00" not in name
    assert len(name.encode()) <= MAX_NAME and SAFE.fullmatch(name)
    assert _stays_in(Path("/out"), name) and Path(name).name == name
    assert safe_name(name) == name  # a safe name is kept as it is
    if SAFE.fullmatch(text) and len(text) <= MAX_NAME:
        assert name == text


def test_safe_names_of_long_labels_differ_by_their_digest() -> None:
    a, b = "x" * 300 + "a", "x" * 300 + "b"
    assert safe_name(a) != safe_name(b) and len(safe_name(a)) == MAX_NAME
    assert safe_name(a).startswith("x" * (MAX_NAME - 9))


_BENCH = {
    "seeds": 1,
    "marks": [1.0],
    "controllers": [{"name": "lloyd"}],
}


def _random_world(label: str) -> dict:
    return {"label": label, "random": {"features": 2, "robots": 2, "size": 16}, "seeds": [0]}


@settings(max_examples=40, deadline=None)
@given(st.lists(TEXT, min_size=1, max_size=3, unique=True))
def test_benchmark_labels_write_nothing_outside_the_output_folder(labels: list[str]) -> None:
    """Any labels: refused when two give one file name, else every world folder and figure
    is inside DIR/worlds and DIR/figures, and writing the worlds writes only there."""
    text = tomli_w.dumps({**_BENCH, "worlds": [_random_world(x) for x in labels]})
    names = [safe_name(f"{x}-s0").casefold() for x in labels]
    if len(set(names)) < len(names):
        with pytest.raises(ConfigError, match="give the same file name"):
            parse_benchmark(text)
        return
    with tempfile.TemporaryDirectory() as root:
        sandbox = Path(root).resolve()
        out = sandbox / "box" / "out"
        bench = parse_benchmark(text).with_world_root(out / "worlds")
        for w in bench.worlds:
            folder = Path(w.config.field.file).parent
            assert folder.parent == out / "worlds" and folder.name == safe_name(w.label)
            assert _stays_in(out / "figures", Path(figure_path(w.label)).name)
            assert Path(figure_path(w.label)).parent == Path("figures")
        bench.write_worlds()
        written = _files_under(sandbox)
        assert written and all(p.is_relative_to(out / "worlds") for p in written)
        assert len({p.parent for p in written}) == len(labels)


@settings(max_examples=30, deadline=None)
@given(st.lists(TEXT, min_size=1, max_size=3, unique=True))
def test_sweep_grid_names_do_not_name_paths(values: list[str]) -> None:
    """A sweep's runs are folders named by their run id, whatever the grid's values (the
    scenario's name, free text) are."""
    text = tomli_w.dumps({"scenario": "scenario1", "seeds": 1, "grid": {"name": values}})
    runs = parse_sweep(text).runs()
    assert len(runs) == len(values)
    for spec in runs:
        assert re.fullmatch(r"[0-9a-f]{16}", spec.run_id)
        assert _stays_in(Path("/out/runs"), spec.run_id)


@settings(max_examples=200, deadline=None)
@given(TEXT, st.integers(0, 2**63 - 1))
def test_the_default_run_folder_is_one_name_in_swarmcov_runs(name: str, seed: int) -> None:
    out = _default_out(name, seed)
    assert out.parent == Path("swarmcov-runs") and _stays_in(Path("swarmcov-runs"), out.name)
    assert out.name.endswith(f"-seed{seed}") and not out.name.startswith(".")


def test_a_scenario_name_that_climbs_runs_inside_swarmcov_runs(tmp_path, monkeypatch) -> None:
    """End to end: ``swarmcov run`` without --out of a scenario named ``../../x`` writes only
    in ./swarmcov-runs."""
    box = tmp_path / "a" / "b"
    box.mkdir(parents=True)
    monkeypatch.chdir(box)
    (tmp_path / "s.toml").write_text('name = "../../ESCAPED/.."\n')
    assert main(["run", str(tmp_path / "s.toml"), *FAST, "--quiet"]) == 0
    written = {p.relative_to(tmp_path) for p in _files_under(tmp_path)} - {Path("s.toml")}
    assert written and all(p.parts[:3] == ("a", "b", "swarmcov-runs") for p in written)
    (run,) = (box / "swarmcov-runs").iterdir()
    assert run.name == "_.-seed0"  # the name's last part, "..", made a safe name


# ---------------------------------------------------------------------- --out as a link
def test_a_link_to_an_empty_directory_is_followed_and_kept(tmp_path) -> None:
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "out"
    link.symlink_to(target)
    assert output_target(link) == target.resolve()
    check_output_dir(link)
    config = apply_overrides(swarmcov.load_scenario(), ["iterations=1", "navigation.timeout=0.5"])
    swarmcov.run(config, seed=1).save(link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "config.toml").is_file() and swarmcov.load_run(link).seed == 1


def test_a_file_written_through_a_link_replaces_its_target(tmp_path) -> None:
    target = tmp_path / "mine.html"
    target.write_text("old")
    link = tmp_path / "page.html"
    link.symlink_to(target)
    write_text_atomic(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    with pytest.raises(RuntimeError), atomic_output_file(link) as tmp:
        Path(tmp).write_text("half")
        raise RuntimeError
    assert target.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == [
        "mine.html",
        "page.html",
    ]


@pytest.mark.parametrize("where", ["out", "out/run", "out/a/b"])
def test_a_dangling_link_is_refused_before_any_work(tmp_path, where) -> None:
    (tmp_path / "out").symlink_to(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match=r"out is a symbolic link to \S+nowhere, which does"):
        check_output_dir(tmp_path / where)
    with pytest.raises(ConfigError, match="symbolic link"):
        write_text_atomic(tmp_path / "out", "x")
    assert not (tmp_path / "nowhere").exists()


def test_a_link_loop_is_refused(tmp_path) -> None:
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(ConfigError, match="symbolic link"):
        check_output_dir(tmp_path / "a")


def test_reproduce_refuses_a_dangling_out_while_parsing(tmp_path, capsys, monkeypatch) -> None:
    import swarmcov.experiments.reproduce

    def ran(*args, **kwargs):
        raise AssertionError("the reproduction started before --out was checked")

    monkeypatch.setattr(swarmcov.experiments.reproduce, "reproduce", ran)
    (tmp_path / "out").symlink_to(tmp_path / "nowhere")
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "out")]) == 2
    assert "is a symbolic link to" in capsys.readouterr().err


# ---------------------------------------------------------------- relative file paths
def _floor(folder: Path) -> Path:
    occupied = np.zeros((20, 20), dtype=bool)
    occupied[:3, :3] = True
    folder.mkdir(parents=True, exist_ok=True)
    return write_map(folder / "floor.yaml", occupied, resolution=0.05)


def test_a_relative_path_in_a_configuration_is_made_absolute(tmp_path, monkeypatch) -> None:
    _floor(tmp_path)
    monkeypatch.chdir(tmp_path)
    config = Config().replace_keys([("world.map", "floor.yaml"), ("world.domain", [0, 1, 0, 1])])
    assert config.world.map == str(tmp_path / "floor.yaml")
    assert Config.from_dict({"world": {"map": "./floor.yaml"}}).world.map == config.world.map


def test_a_configuration_without_relative_paths_needs_no_current_directory(
    tmp_path, monkeypatch
) -> None:
    """A worker whose directory was removed still builds configurations (the current
    directory is asked for only to resolve a relative path)."""
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    assert swarmcov.load_scenario("office").replace_key("robots", 3).robots.count == 3


def test_a_scenario_file_s_paths_are_read_against_its_folder_from_anywhere(
    tmp_path, monkeypatch
) -> None:
    _floor(tmp_path / "world")
    (tmp_path / "world" / "s.toml").write_text(
        'name = "floor"\n[world]\nmap = "floor.yaml"\ndomain = [0.0, 1.0, 0.0, 1.0]\n'
        "[robots]\ncount = 2\n"
    )
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    assert main(["run", "world/s.toml", *FAST, "--quiet", "--out", str(out)]) == 0
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert read_toml(out / "config.toml").world.map == str(tmp_path / "world" / "floor.yaml")
    assert swarmcov.load_run(out).config.robots.count == 2


def test_sweep_and_benchmark_files_read_relative_paths_against_their_folder(tmp_path) -> None:
    _floor(tmp_path / "study")
    floor = str(tmp_path / "study" / "floor.yaml")
    head = 'scenario = "scenario1"\nseeds = 1\n[set]\nrobots = 2\n'
    sweep = parse_sweep(head + '"world.map" = "floor.yaml"\n', base_dir=tmp_path / "study")
    assert sweep.base.world.map == floor and dict(sweep.fixed)["world.map"] == floor
    grid = parse_sweep(head + '[grid]\n"world.map" = ["floor.yaml"]\n', base_dir=tmp_path / "study")
    assert [spec.config.world.map for spec in grid.runs()] == [floor]
    bench = parse_benchmark(
        tomli_w.dumps(
            {
                **_BENCH,
                "worlds": [
                    {"label": "f", "scenario": "scenario1", "set": {"world.map": "floor.yaml"}}
                ],
            }
        ),
        base_dir=tmp_path / "study",
    )
    assert bench.worlds[0].config.world.map == floor


# ----------------------------------------------------------------- the seed of config.toml
def test_config_toml_states_the_seed_after_the_description() -> None:
    config = swarmcov.load_scenario("scenario1")
    text = config.to_toml(seed=7)
    head = 'name = "scenario1"\ndescription = '
    assert text.startswith(head) and "seed" not in config.to_toml()
    lines = config.to_toml().splitlines(keepends=True)
    assert text == "".join([*lines[:2], "seed = 7\n", *lines[2:]])


def test_read_scenario_gives_the_seed_and_checks_it(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('name = "x"\nseed = 12\n')
    config, seed = read_scenario(path)
    assert seed == 12 and config == read_toml(path) and config.name == "x"
    path.write_text('name = "x"\n')
    assert read_scenario(path)[1] is None
    for bad in ("-1", "true", '"3"', "1.5", str(2**63)):
        path.write_text(f"seed = {bad}\n")
        with pytest.raises(ConfigError, match=r"s\.toml: seed: must be an integer in 0"):
            read_scenario(path)


def test_an_explicit_seed_wins_over_config_toml(tmp_path) -> None:
    first = tmp_path / "first"
    assert main(["run", *FAST, "--seed", "3", "--quiet", "--out", str(first)]) == 0
    again = tmp_path / "again"
    argv = ["run", str(first / "config.toml"), "--seed", "5", "--quiet", "--out", str(again)]
    assert main(argv) == 0
    assert json.loads((again / "summary.json").read_text())["seed"] == 5
    assert read_scenario(again / "config.toml")[1] == 5
    assert read_toml(again / "config.toml") == read_toml(first / "config.toml")
