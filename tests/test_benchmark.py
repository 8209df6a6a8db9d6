"""``swarmcov benchmark``: the benchmark file, the runs through the sweep engine, the four
outputs with their documented columns, resuming, and the clairvoyant oracle's place."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import swarmcov
from swarmcov.cli import main
from swarmcov.errors import ConfigError
from swarmcov.experiments.benchmark import (
    CURVE_COLUMNS,
    RESULT_COLUMNS,
    load_benchmark,
    mark_column,
    paired_vs_best,
    parse_benchmark,
    ranking,
    run_benchmark,
)
from swarmcov.partition import coverage_cost, mass_centroid, voronoi

# One robot in an open world: the coverage cost is then a convex quadratic of its position,
# minimised at the truth-weighted centroid of the whole free space, which the clairvoyant
# controller goes to at once. No controller can end below it.
TINY = """
description = "tiny"
seeds = 2
marks = [2.0, 5.0]
curve_step = 1.0
[set]
"mission.time_limit_s" = 5.0
iterations = 50
strategy = "replan"

[[worlds]]
label = "one-robot"
scenario = "scenario2"
set = { robots = 1, "world.obstacles" = [] }

[[worlds]]
label = "s1-n4"
scenario = "scenario1"
set = { robots = 4 }

[[controllers]]
name = "clairvoyant"

[[controllers]]
name = "lloyd"

[[controllers]]
name = "ucb"
label = "ucb-2"
beta = 2.0
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    """The tiny benchmark run once through the command line: (spec file, directory)."""
    root = tmp_path_factory.mktemp("bench")
    spec = root / "tiny.toml"
    spec.write_text(TINY, encoding="utf-8")
    out = root / "out"
    assert main(["benchmark", str(spec), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return spec, out


def test_parse_builds_world_by_controller_by_seed_configs() -> None:
    bench = parse_benchmark(TINY)
    runs = bench.runs()
    assert len(runs) == 2 * 3 * 2
    assert [r.param_dict()["controller"] for r in runs[:6]] == [
        "clairvoyant", "clairvoyant", "lloyd", "lloyd", "ucb-2", "ucb-2",
    ]  # fmt: skip
    ucb = next(r for r in runs if r.param_dict() == {"world": "s1-n4", "controller": "ucb-2"})
    c = ucb.config
    assert c.controller.name == "ucb" and c.controller.params["beta"] == 2.0
    assert c.robots.count == 4 and c.mission.strategy == "replan"
    assert c.mission.time_limit_s == 5.0
    one = next(r for r in runs if r.param_dict()["world"] == "one-robot").config
    assert one.robots.count == 1 and len(one.world.obstacles) == 0
    assert len({r.run_id for r in runs}) == len(runs)
    assert bench.with_seeds(3).seeds == (0, 1, 2)


@pytest.mark.parametrize(
    "change, message",
    [
        (("seeds = 2", "seeds = 0"), "seeds"),
        (("marks = [2.0, 5.0]", "marks = [5.0, 2.0]"), "marks"),
        (("marks = [2.0, 5.0]", "marks = []"), "marks"),
        (("beta = 2.0", "beta = -2.0"), "beta"),
        (("beta = 2.0", "gamma = 2.0"), "gamma"),
        (('name = "lloyd"', 'name = "nope"'), "nope"),
        (('label = "ucb-2"', 'label = "lloyd"'), "used twice"),
        (("robots = 4", "robots = 4, bogus = 1"), "bogus"),
        (('description = "tiny"', 'description = "tiny"\nextra = 1'), "extra"),
    ],
)
def test_invalid_benchmark_files_are_one_config_error(change, message) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_benchmark(TINY.replace(*change))


def test_the_same_configuration_twice_is_refused() -> None:
    twice = TINY + '\n[[controllers]]\nname = "ucb"\nlabel = "ucb-again"\nbeta = 2.0\n'
    with pytest.raises(ConfigError, match="same run"):
        parse_benchmark(twice)


def test_paper_preset() -> None:
    bench = load_benchmark("paper")
    assert [w.label for w in bench.worlds] == ["s1-n8", "s1-n16", "s2-n8", "s2-n16"]
    names = {c.name for c in bench.controllers}
    assert names == set(swarmcov.available("controller"))  # every controller
    assert bench.seeds == (0, 1, 2, 3, 4)
    assert len(bench.with_seeds(2).runs()) == 4 * len(bench.controllers) * 2
    for w in bench.worlds:
        assert w.config.sensing.kind == "point"
        assert w.config.robots.count in (8, 16)
    with pytest.raises(ConfigError, match="neither a preset"):
        load_benchmark("no-such-benchmark")


def test_benchmark_writes_the_four_outputs_with_the_documented_columns(tiny) -> None:
    _, out = tiny
    for name in ("results.parquet", "curves.parquet", "report.md", "report.html"):
        assert (out / name).is_file()
    results = pd.read_parquet(out / "results.parquet")
    marks = [mark_column(2.0), mark_column(5.0)]
    assert list(results.columns) == [*RESULT_COLUMNS[:7], *marks, *RESULT_COLUMNS[7:]]
    assert len(results) == 12 and (results["status"] == "ok").all()
    assert set(results["controller"]) == {"clairvoyant", "lloyd", "ucb-2"}
    curves = pd.read_parquet(out / "curves.parquet")
    assert list(curves.columns) == list(CURVE_COLUMNS)
    assert len(curves) == 12 * 6  # times 0, 1, ..., 5
    np.testing.assert_allclose(curves[curves["time_s"] == 0]["cost"], 1.0)  # normalised at t=0
    # the mark columns are the curves at the marks, and the final cost is the last row's
    merged = curves[curves["time_s"] == 5.0].set_index("run_id")["cost"]
    np.testing.assert_allclose(
        results.set_index("run_id")[mark_column(5.0)], merged.loc[results["run_id"]].to_numpy()
    )
    report = (out / "report.md").read_text(encoding="utf-8")
    for title in ("Ranking over all worlds", "Paired comparison", "Wall time"):
        assert title in report
    for world in ("one-robot", "s1-n4"):
        png = out / "figures" / f"{world}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{world}.png" in report
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == 2 and "<table>" in html
    manifest = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    assert manifest["runs"] == 12 and manifest["marks"] == [2.0, 5.0]


def test_measures_agree_with_the_run_directories(tiny) -> None:
    _, out = tiny
    results = pd.read_parquet(out / "results.parquet")
    for _, row in results.iterrows():
        run = swarmcov.load_run(out / "sweep" / "runs" / row.run_id)
        c0 = coverage_cost(run.world, run.positions[0], run.true_field)
        assert row.initial_cost_true == pytest.approx(c0)
        assert row.final_cost == pytest.approx(run.metrics["cost_true"][-1] / c0)
        assert row.final_rmse == pytest.approx(np.sqrt(run.metrics["mse"][-1]))
        travelled = sum(
            np.linalg.norm(b - a, axis=1).sum()
            for a, b in zip(run.positions[:-1], run.positions[1:], strict=True)
        )  # per step, summed over robots
        assert row.distance == pytest.approx(travelled / run.positions.shape[1])
        assert row.collisions == run.collisions
        summary = json.loads((out / "sweep" / "runs" / row.run_id / "summary.json").read_text())
        if "stalled_steps" in summary:
            assert row.stalled_steps == summary["stalled_steps"]
        else:
            assert np.isnan(row.stalled_steps)
        assert row.wall_time_s == pytest.approx(run.wall_time_s)


def test_clairvoyant_is_lowest_where_it_must_be(tiny) -> None:
    _, out = tiny
    results = pd.read_parquet(out / "results.parquet")
    one = results[results["world"] == "one-robot"]
    clair = one[one["controller"] == "clairvoyant"]
    others = one[one["controller"] != "clairvoyant"]
    assert clair["final_cost"].max() <= others["final_cost"].min() + 1e-9
    # and it is the global minimum of the convex cost, computed independently
    run = swarmcov.load_run(out / "sweep" / "runs" / clair["run_id"].iloc[0])
    world, truth = run.world, run.true_field
    _, centroid = mass_centroid(world, voronoi(world, run.positions[0]), truth, 1, run.positions[0])
    best = coverage_cost(world, centroid, truth) / coverage_cost(world, run.positions[0], truth)
    assert clair["final_cost"].to_numpy() == pytest.approx(best, abs=1e-6)
    per_world, overall = ranking(results, ["clairvoyant", "lloyd", "ucb-2"])
    assert per_world[per_world["world"] == "one-robot"].iloc[0]["controller"] == "clairvoyant"
    paired = paired_vs_best(results)
    assert set(paired[paired["world"] == "one-robot"]["best"]) == {"clairvoyant"}
    assert (paired[paired["world"] == "one-robot"]["mean_diff"] >= 0).all()
    assert list(overall.columns[:3]) == ["controller", "mean_rank", "worlds"]


def test_resume_computes_nothing_and_rewrites_the_same_tables(tiny) -> None:
    spec, out = tiny
    runs = out / "sweep" / "runs"
    stamps = {p.name: p.stat().st_mtime_ns for p in runs.iterdir()}
    before = pd.read_parquet(out / "results.parquet")
    outcome = run_benchmark(load_benchmark(spec), out, workers=1)
    assert outcome.sweep.skipped == outcome.sweep.total == 12 and outcome.sweep.failed == 0
    assert {p.name: p.stat().st_mtime_ns for p in runs.iterdir()} == stamps
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), before)


def test_cli_refuses_a_directory_that_is_not_a_benchmark(tmp_path, capsys) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY, encoding="utf-8")
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine", encoding="utf-8")
    assert main(["benchmark", str(spec), "--out", str(busy), "--quiet"]) == 2
    assert "not a benchmark directory" in capsys.readouterr().err
    assert main(["benchmark", str(spec), "--out", str(tmp_path / "x"), "--seeds", "0"]) == 2
    assert not (tmp_path / "x").exists()


def test_sweep_table_stores_a_summary_field_of_mixed_kinds(tmp_path) -> None:
    """Runs of one benchmark may report strategy 1 and strategy "replan" side by side."""
    from swarmcov.experiments.sweep.runner import RunRecord, results_frame, write_results

    specs = parse_benchmark(TINY).runs()[:3]
    records = [
        RunRecord(specs[0], "ok", "", {"strategy": 1, "final_mse": 0.5}),
        RunRecord(specs[1], "ok", "", {"strategy": "replan", "final_mse": 0.25}),
        RunRecord(specs[2], "failed", "boom"),
    ]
    write_results(results_frame(records, ("world", "controller")), tmp_path)
    table = pd.read_parquet(tmp_path / "results.parquet")
    assert table["strategy"].tolist()[:2] == ["1", "replan"] and table["strategy"].isna()[2]
    assert table["final_mse"].tolist()[:2] == [0.5, 0.25]


# ------------------------------------------------------------------ random worlds
RANDOM = """
description = "random"
seeds = 1
marks = [3.0, 6.0]
[set]
"mission.time_limit_s" = 6.0
iterations = 10
strategy = "replan"
"mission.replan_every_steps" = 3

[[worlds]]
label = "cc"
random = { features = 4, robots = 3, size = 64, spacing = 4.0, sigma = [6.0, 10.0] }
seeds = [2, 5]
set = { "sensing.kind" = "footprint", "sensing.size" = 16.0 }

[[controllers]]
name = "clairvoyant"

[[controllers]]
name = "lloyd"
"""


def test_random_worlds_expand_to_one_world_per_seed_as_swarmcov_world_random_draws_them(
    tmp_path,
) -> None:
    from swarmcov.scenarios.random_world import random_world

    bench = parse_benchmark(RANDOM)
    assert [w.label for w in bench.worlds] == ["cc-s2", "cc-s5"]
    with pytest.raises(ConfigError, match="no folder yet"):
        bench.runs()
    placed = bench.with_world_root(tmp_path / "worlds")
    for w, seed in zip(placed.worlds, (2, 5), strict=True):
        drawn = random_world(4, 3, 64, seed, sigma=(6.0, 10.0), spacing=4.0)
        c = w.config
        assert c.field.kind == "coverage_control"
        assert Path(c.field.file) == tmp_path / "worlds" / w.label / "world.env"
        assert c.robots.start == "positions" and c.robots.count == 3
        np.testing.assert_array_equal(np.array(c.robots.positions), drawn.positions)
        assert c.sensing.kind == "footprint" and c.mission.strategy == "replan"
        assert c.world.spacing == 4.0 and c.robots.radius == drawn.scenario["robots"]["radius"]
    # deterministic: the same file and folder give the same runs
    again = parse_benchmark(RANDOM).with_world_root(tmp_path / "worlds")
    assert [r.run_id for r in again.runs()] == [r.run_id for r in placed.runs()]
    assert len({r.run_id for r in placed.runs()}) == 4
    placed.write_worlds()
    for w, seed in zip(placed.worlds, (2, 5), strict=True):
        drawn = random_world(4, 3, 64, seed, sigma=(6.0, 10.0), spacing=4.0)
        for name, data in drawn.files().items():
            assert (tmp_path / "worlds" / w.label / name).read_bytes() == data
    placed.write_worlds()  # the same bytes again: accepted
    (tmp_path / "worlds" / "cc-s5" / "world.env").write_text("CircularBND 1 1 1 1\n")
    with pytest.raises(ConfigError, match="cc-s5.*not the world"):
        placed.write_worlds()


@pytest.mark.parametrize(
    "change, message",
    [
        (("spacing = 4.0", "spacing = 4.0, bogus = 1"), r"random\.bogus: unknown key; allowed: "),
        (("robots = 3", "robots = 0"), r"random\.robots: must be an integer >= 1"),
        (("features = 4", "features = 2.5"), r"random\.features: must be an integer"),
        (("sigma = [6.0, 10.0]", "sigma = [10.0, 6.0]"), r"random\.sigma: must be \[min, max\]"),
        (("spacing = 4.0", "spacing = -1.0"), r"random\.spacing: must be a number > 0"),
        (("seeds = [2, 5]", "seeds = 0"), r"worlds\[0\]\.seeds"),
        (("seeds = [2, 5]\n", ""), r"worlds\[0\]\.seeds: required with random"),
        (('label = "cc"', 'label = "cc"\nscenario = "scenario1"'), "not both"),
        (('"sensing.size" = 16.0', '"sensing.size" = 16.0, bogus = 1'), "bogus"),
        (("robots = 3", "robots = 3000"), r"random \(seed 2\): robots: cannot place"),
    ],
)
def test_invalid_random_worlds_are_one_line_config_errors(change, message) -> None:
    text = RANDOM.replace(*change)
    assert text != RANDOM
    with pytest.raises(ConfigError, match=message) as info:
        parse_benchmark(text)
    assert "\n" not in str(info.value)


def test_seeds_belong_to_random_worlds_only() -> None:
    with pytest.raises(ConfigError, match=r"worlds\[1\]\.seeds: only with random"):
        parse_benchmark(TINY.replace('label = "s1-n4"', 'label = "s1-n4"\nseeds = 3'))


def test_a_random_benchmark_runs_writes_its_worlds_and_resumes(tmp_path) -> None:
    spec = tmp_path / "random.toml"
    spec.write_text(RANDOM, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["benchmark", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    results = pd.read_parquet(out / "results.parquet")
    assert len(results) == 4 and (results["status"] == "ok").all()
    assert set(results["world"]) == {"cc-s2", "cc-s5"}
    manifest = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    assert [w["seed"] for w in manifest["worlds"]] == [2, 5]
    assert manifest["worlds"][0]["random"]["features"] == 4
    for w in manifest["worlds"]:
        assert (Path(w["folder"]) / "world.env").is_file()
        assert Path(w["folder"]).parent == (out / "worlds").absolute()
    for _, row in results.iterrows():
        run = swarmcov.load_run(out / "sweep" / "runs" / row.run_id)
        assert run.positions.shape[1] == 3 and row.mission_time_s == pytest.approx(6.0)
    outcome = run_benchmark(load_benchmark(spec), out, workers=1)
    assert outcome.sweep.skipped == outcome.sweep.total == 4


def test_cc32_preset() -> None:
    bench = load_benchmark("cc32")
    assert [w.label for w in bench.worlds] == [f"cc-s{k}" for k in range(10)]
    assert {c.name for c in bench.controllers} == set(swarmcov.available("controller"))
    assert bench.seeds == (0,) and bench.horizon == 600.0
    placed = bench.with_world_root("/nonexistent/worlds")
    for w in placed.worlds:
        c = w.config
        assert c.robots.count == 32 and c.world.domain == (0.0, 1024.0, 0.0, 1024.0)
        assert (c.sensing.kind, c.sensing.shape, c.sensing.size) == ("footprint", "square", 64.0)
        assert c.sensing.every_steps == 1 and c.estimation.method == "grid"
        assert c.navigation.dt == 1.0 and c.mission.time_limit_s == 600.0
        assert c.mission.strategy == "replan" and c.mission.replan_every_steps == 20
    runs = placed.runs()
    assert len(runs) == 10 * len(bench.controllers)
    cvt = {r.param_dict()["controller"]: r.config for r in runs[: len(bench.controllers)]}
    assert cvt["centralized_cvt"].controller.params["unknown_importance"] == 0.0
    # the oracle (NearOptimalCVT's 10 restarts) and plain online Lloyd (ClairvoyantCVT)
    assert cvt["clairvoyant"].controller.params["restarts"] == 10
    assert cvt["clairvoyant-online"].controller.params["restarts"] == 0
    assert cvt["clairvoyant-online-20"].controller.params["restarts"] == 0
    # ClairvoyantCVT recomputes its centroids every step: clairvoyant-online decides every
    # step for the whole mission (no cap or timeout ends a phase or the mission sooner); every
    # other controller every 20 steps
    online = cvt["clairvoyant-online"]
    assert online.mission.replan_every_steps == 1
    assert online.navigation.timeout == online.navigation.dt == 1.0
    assert online.mission.iterations * online.navigation.dt > online.mission.time_limit_s
    every = {k: c.mission.replan_every_steps for k, c in cvt.items() if k != "clairvoyant-online"}
    assert set(every.values()) == {20}
    # a coarser GP basis only where no decision reads the GP
    coarse = {k for k, c in cvt.items() if c.estimation.params.get("tol") == 1e-4}
    assert coarse == {
        "clairvoyant",
        "clairvoyant-online-20",
        "centralized_cvt",
        "centralized_cvt-u0.5",
    }
    assert online.estimation.params["tol"] == 1e-2  # 600 solves that no decision reads


# ------------------------------------------------- cross-check against CoverageControl
def test_clairvoyant_matches_coverage_control_on_a_random_world(tmp_path) -> None:
    """CoverageControl's objective is the coverage cost of its own 1 m world map (checked
    against numpy), and swarmcov's clairvoyant ends within 10% of CoverageControl's
    ClairvoyantCVT from the same start (within 3% when both decide every 5 steps)."""
    from swarmcov.experiments.benchmark.crosscheck import cc_clairvoyant, cc_objective, load_core
    from swarmcov.experiments.benchmark.worlds import world_config
    from swarmcov.field.coverage_control import world_map
    from swarmcov.mission import run
    from swarmcov.scenarios.random_world import random_world, write_random_world

    core = load_core()
    if core is None:
        pytest.skip("coverage-control's core is not importable (pip install swarmcov[interop])")
    kw = {"features": 6, "robots": 6, "size": 128, "seed": 3, "sigma": (8.0, 16.0)}
    folder = write_random_world(tmp_path / "w", spacing=4.0, **kw)
    world = random_world(spacing=4.0, **kw)
    phi = world_map(world.environment, 128, 1.0).ravel()
    centres = np.arange(128) + 0.5
    cells = np.stack(np.meshgrid(centres, centres, indexing="ij"), axis=-1).reshape(-1, 2)

    def objective(p: np.ndarray) -> float:  # sum over cells of phi |c - nearest robot|^2
        return float((phi * ((cells[:, None] - p[None]) ** 2).sum(-1).min(axis=1)).sum())

    start = world.positions
    c0 = cc_objective(core, folder, start)
    assert c0 == pytest.approx(objective(start), rel=1e-4)  # CoverageControl: float32 map
    moved = start + np.random.default_rng(0).uniform(-5, 5, start.shape)
    assert cc_objective(core, folder, moved) == pytest.approx(objective(moved), rel=1e-4)

    config = world_config(world, folder).replace_keys(
        [
            ("controller.name", "clairvoyant"),
            ("mission.strategy", "replan"),
            ("mission.replan_every_steps", 5),
            ("navigation.timeout", 5.0),
            ("mission.iterations", 13),
            ("mission.time_limit_s", 60.0),
        ]
    )
    ours = cc_objective(core, folder, run(config, seed=0).positions[-1]) / c0
    theirs = cc_objective(core, folder, cc_clairvoyant(core, folder, 60)) / c0
    held = cc_objective(core, folder, cc_clairvoyant(core, folder, 60, hold=5)) / c0
    assert theirs < 0.5  # CoverageControl's Lloyd covers
    assert ours <= 1.10 * theirs
    assert abs(ours - held) <= 0.03 * held


@pytest.mark.parametrize(
    "mark, step", [(1.0, 1.0), (30.0, 1.0), (10.0, 3.0), (0.1, 0.3), (7.0, 0.7), (1.0, 0.1)]
)
def test_the_curve_bound_counts_the_points_the_analysis_makes(mark, step):
    """The bound on a cost curve's points (checked when the file is read) counts exactly the
    times the analysis computes a cost at; the largest count allowed is read, one more is not."""
    from swarmcov.experiments.benchmark.analysis import curve_times
    from swarmcov.experiments.benchmark.spec import MAX_CURVE_POINTS, _curve_points

    text = (
        f'marks = [{mark}]\nseeds = 1\ncurve_step = {step}\n[[worlds]]\nlabel = "s1"\n'
        'scenario = "scenario1"\n[[controllers]]\nname = "lloyd"\n'
    )
    bench = parse_benchmark(text)
    assert _curve_points(bench.horizon, bench.curve_step) == len(curve_times(bench))
    edge = text.replace(f"curve_step = {step}", f"curve_step = {mark / (MAX_CURVE_POINTS - 1)}")
    assert len(curve_times(parse_benchmark(edge))) == MAX_CURVE_POINTS
    over = text.replace(f"curve_step = {step}", f"curve_step = {mark / MAX_CURVE_POINTS}")
    with pytest.raises(ConfigError, match=rf"more than {MAX_CURVE_POINTS}; set curve_step >="):
        parse_benchmark(over)
