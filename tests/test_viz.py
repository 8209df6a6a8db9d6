"""Figures and animations from a short real run (headless Agg)."""

import numpy as np
import pytest
from PIL import Image

import swarmcov
from swarmcov import load_run, partition, registry
from swarmcov.cli import main
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.record import Result
from swarmcov.scenarios import load_scenario
from swarmcov.viz import FIGURE3, RunData, animate_run, plot_run, snapshot
from swarmcov.viz.animation import DPI as ANIM_DPI
from swarmcov.viz.animation import FIGSIZE as ANIM_FIGSIZE
from swarmcov.viz.animation import frame_indices
from swarmcov.viz.figures import DPI, FIGSIZE

ITERATIONS = 3


@pytest.fixture(scope="module")
def result():
    config = apply_overrides(
        load_scenario("scenario1"), [f"iterations={ITERATIONS}", "navigation.timeout=2.0"]
    )
    return swarmcov.run(config, seed=2)


@pytest.fixture(scope="module")
def run_dir(result, tmp_path_factory):
    return result.save(tmp_path_factory.mktemp("runs") / "run")


@pytest.fixture(scope="module")
def old_run_dir(result, tmp_path_factory):
    """A run directory as an older swarmcov wrote it: no history.npz."""
    old = Result(**{**result.__dict__, "history": {}, "provenance": {}})
    return old.save(tmp_path_factory.mktemp("runs") / "old", snapshot=False)


def _assert_image(path, size):
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.size == size
        rgb = np.asarray(im.convert("RGB"))
    assert rgb.reshape(-1, 3).var(axis=0).sum() > 0
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 1


def _pixels(figsize, dpi):
    return (round(figsize[0] * dpi), round(figsize[1] * dpi))


def test_snapshot_is_importable_from_viz(result, tmp_path):
    snapshot(result, tmp_path / "s.png")
    with Image.open(tmp_path / "s.png") as im:
        assert im.format == "PNG"


def test_every_figure_is_a_nonblank_image_of_the_expected_size(run_dir, tmp_path):
    paths = plot_run(run_dir, tmp_path / "figs", iteration=2)
    assert [p.name for p in paths] == [f"{name}.png" for name in FIGURE3]
    for p in paths:
        _assert_image(p, _pixels(FIGSIZE, DPI))


def test_cli_plot_default_directory_and_vector_formats(run_dir):
    assert main(["plot", str(run_dir), "--format", "svg", "--quiet"]) == 0
    svg = sorted((run_dir / "figures").glob("*.svg"))
    assert len(svg) == len(FIGURE3)
    assert all(p.read_text().lstrip().startswith("<?xml") for p in svg)


@pytest.mark.parametrize(
    "argv",
    [
        ["--iteration", "0"],
        ["--iteration", str(ITERATIONS + 1)],
    ],
)
def test_cli_plot_bad_iteration_exits_2(run_dir, argv, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", str(run_dir), "--out", str(out), *argv]) == 2
    assert "--iteration" in capsys.readouterr().err
    assert not out.exists()


def test_plot_not_a_run_directory(tmp_path):
    with pytest.raises(ConfigError, match="not a run directory"):
        plot_run(tmp_path)


def _refit(result):
    """The posterior of every iteration ``(iterations, ny, nx)`` float64, refitted from
    measurements.csv: each iteration's start measurements (the first ``n`` rows of the
    iteration), after the previous iterations' measurements (an independent reference)."""
    entry = registry.get("estimator", result.config.estimation.method)
    gp = entry.factory(result.config, result.world)
    gp.attach_grid(result.world.centres)
    n, it, m = result.positions.shape[1], result.measurements[:, 0], result.measurements
    means, variances = [], []
    for k in range(1, result.iterations + 1):
        rows = m[it == k]
        gp.add(rows[:n, 2:4], rows[:n, 4])
        mean, var = gp.grid_mean_variance()
        means.append(mean.reshape(result.world.shape))
        variances.append(var.reshape(result.world.shape))
        if len(rows) > n:
            gp.add(rows[n:, 2:4], rows[n:, 4])
    return np.array(means), np.array(variances)


def test_the_figures_draw_the_history_the_mission_recorded(result, run_dir):
    """Generators, labels and posterior of every iteration are the recorded ones, and they are
    what the mission used: the generators are the start positions, then the previous
    iteration's centroids; the labels their grid Voronoi; the posterior the GP on the
    measurements up to the iteration's start."""
    run = RunData.open(run_dir)
    assert run.directory == run_dir and run.iterations == result.iterations == ITERATIONS
    assert result.config.partition.generators == "centroids"
    means, variances = _refit(result)
    for k in range(1, run.iterations + 1):
        expected = result.positions[0] if k == 1 else result.extras["centroids"][k - 2]
        np.testing.assert_array_equal(run.generators(k), expected)
        labels = run.labels(k)
        assert labels.dtype == np.int32
        np.testing.assert_array_equal(labels, partition.voronoi(run.world, expected))
        assert np.array_equal(labels >= 0, run.free)
        mean, var = run.estimate(k)
        assert mean.dtype == var.dtype == np.float32
        np.testing.assert_allclose(mean, means[k - 1], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(var, variances[k - 1], rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(mean, result.history["mean"][k - 1])
        # the start of iteration k is the last step of iteration k - 1
        idx = np.flatnonzero(result.iteration <= k - 1)[-1]
        np.testing.assert_array_equal(run.start_positions(k), result.positions[idx])
        routes = run.routes(k)
        np.testing.assert_allclose([r[-1] for r in routes], result.goals[k - 1])


def test_a_result_is_drawn_without_a_directory(result, tmp_path):
    paths = plot_run(result, tmp_path / "figs", names=["fig3a", "fig3c"])
    assert [p.name for p in paths] == ["fig3a.png", "fig3c.png"]
    for p in paths:
        _assert_image(p, _pixels(FIGSIZE, DPI))
    with pytest.raises(ConfigError, match="--out"):
        plot_run(result)


def test_a_run_without_history_is_refused_by_plot_and_animate(old_run_dir, tmp_path, capsys):
    assert load_run(old_run_dir).history == {}
    with pytest.raises(ConfigError, match="older swarmcov") as info:
        plot_run(old_run_dir, tmp_path / "figs")
    assert "history.npz" in str(info.value) and "re-run" in str(info.value)
    assert not (tmp_path / "figs").exists()
    with pytest.raises(ConfigError, match="older swarmcov"):
        animate_run(old_run_dir, tmp_path / "m.gif", max_frames=3)
    assert list(tmp_path.iterdir()) == []
    # figures that do not need the history are still drawn
    assert len(plot_run(old_run_dir, tmp_path / "final", names=["fig3c", "fig3d"])) == 2
    for argv in (
        ["plot", str(old_run_dir), "--out", str(tmp_path / "cli")],
        ["animate", str(old_run_dir), "--out", str(tmp_path / "cli.gif")],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "older swarmcov" in err and err.count("\n") == 1


def test_frame_indices():
    assert frame_indices(10, 600).tolist() == list(range(11))
    idx = frame_indices(1000, 7)
    assert len(idx) == 7 and idx[0] == 0 and idx[-1] == 1000
    assert np.all(np.diff(idx) > 0)
    assert frame_indices(0, 5).tolist() == [0]


def test_gif_has_the_expected_frames(run_dir, tmp_path):
    out = tmp_path / "m.gif"
    seen = []
    info = animate_run(run_dir, out, max_frames=12, fps=10, progress=lambda d, t: seen.append(d))
    expected = min(12, len(load_run(run_dir).time))
    assert info.frames == expected and seen[-1] == expected
    with Image.open(out) as im:
        assert im.n_frames == expected
        assert im.size == _pixels(ANIM_FIGSIZE, ANIM_DPI[".gif"])
        im.seek(expected - 1)
        rgb = np.asarray(im.convert("RGB"))
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 1
    assert not list(tmp_path.glob(".*tmp*"))


def test_mp4_has_the_expected_frames(run_dir, tmp_path):
    import imageio_ffmpeg

    out = tmp_path / "m.mp4"
    assert main(["animate", str(run_dir), "--out", str(out), "--max-frames", "15", "--quiet"]) == 0
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = list(reader)
    assert len(frames) == 15
    assert tuple(meta["size"]) == _pixels(ANIM_FIGSIZE, ANIM_DPI[".mp4"])
    last = np.frombuffer(frames[-1], dtype=np.uint8)
    assert last.var() > 0


@pytest.mark.parametrize(
    "extra",
    [
        ["--out", "x.avi"],
        ["--out", "x.gif", "--fps", "0"],
        ["--out", "x.gif", "--max-frames", "0"],
        ["--out", "missing-dir/x.gif"],
    ],
)
def test_cli_animate_bad_input_exits_2(run_dir, extra, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["animate", str(run_dir), *extra]) == 2
    assert capsys.readouterr().err.startswith("swarmcov: error:")
    assert list(tmp_path.iterdir()) == []


def test_cli_never_replaces_existing_files_without_overwrite(run_dir, tmp_path, capsys):
    out = tmp_path / "figs"
    out.mkdir()
    mine = out / "fig3c.png"
    mine.write_text("user data")
    assert main(["plot", str(run_dir), "--out", str(out), "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert mine.read_text() == "user data" and sorted(out.iterdir()) == [mine]
    video = tmp_path / "v.gif"
    video.write_text("user data")
    args = ["animate", str(run_dir), "--out", str(video), "--max-frames", "3", "--quiet"]
    assert main(args) == 2
    assert video.read_text() == "user data"
    assert main([*args, "--overwrite"]) == 0
    assert video.read_bytes()[:3] == b"GIF"
    assert main(["plot", str(run_dir), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert mine.read_bytes()[:4] == b"\x89PNG"


def test_figures_draw_every_obstacle_shape_exactly():
    """Shelves, pillars and the booth of the warehouse: every polygon of the world's geometry is
    drawn as a patch holding its interior (a point inside each) and not the free space around
    it; circles stay circles."""
    from matplotlib.patches import Circle, PathPatch

    from swarmcov.viz.figures import fig3b
    from swarmcov.world.shapes import polygons_of

    config = apply_overrides(load_scenario("warehouse"), ["iterations=1", "robots=2"])
    run = RunData(swarmcov.run(config, seed=0))
    fig = fig3b(run)
    ax = fig.axes[0]
    paths = [p.get_path() for p in ax.patches if isinstance(p, PathPatch)]
    polygons = polygons_of(run.world.geometry)
    assert len(polygons) > 0 and len(paths) == len(polygons)
    for polygon, path in zip(polygons, paths, strict=True):
        inside = polygon.representative_point()
        assert path.contains_point((inside.x, inside.y))
        outside = polygon.buffer(0.05).exterior.interpolate(0.0)
        assert not path.contains_point((outside.x, outside.y))
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == len(run.obstacles)
