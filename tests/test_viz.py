"""Figures and animations from a short real run (headless Agg)."""

import numpy as np
import pytest
from PIL import Image

import swarmcov
from swarmcov import partition
from swarmcov.cli import main
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.scenarios import load_scenario
from swarmcov.viz import FIGURE3, animate_run, load_run, plot_run, snapshot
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


def test_derived_quantities_match_the_mission(result, run_dir):
    """Generators, start positions, routes and refitted estimates equal what the mission used."""
    run = load_run(run_dir)
    assert run.iterations == result.iterations
    np.testing.assert_array_equal(run.generators(1), result.positions[0])
    for k in range(2, run.iterations + 1):
        np.testing.assert_array_equal(run.generators(k), result.extras["centroids"][k - 2])
    # the start of iteration k is the last step of iteration k - 1
    for k in range(1, run.iterations + 1):
        idx = np.flatnonzero(result.iteration <= k - 1)[-1]
        np.testing.assert_array_equal(run.start_positions(k), result.positions[idx])
        routes = run.routes(k)
        np.testing.assert_allclose([r[-1] for r in routes], result.goals[k - 1])
    # the refitted final estimate equals the recorded posterior (independent of the cache)
    run.fit_estimates()
    mean_k, var_k = run._estimates[run.iterations]
    np.testing.assert_array_equal(mean_k, result.posterior_mean)
    fresh = load_run(run_dir)
    fresh._estimates.clear()
    mean1, var1 = fresh.estimate(1)
    assert var1[run.free].max() <= 1.0 + 1e-9
    assert np.all(var1 >= -1e-9)
    # the Voronoi labels recomputed from the generators partition the free cells
    labels = run.labels(2)
    assert np.array_equal(labels >= 0, run.free)
    np.testing.assert_array_equal(labels, partition.voronoi(run.world, run.generators(2)))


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
