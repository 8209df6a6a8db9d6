"""The mission over time as a video: ``swarmcov animate RUN_DIR --out FILE.mp4|FILE.gif``.

Each frame is one simulation step (subsampled to at most ``max_frames``, first and last step
always included): the estimate (or its variance) the current iteration was computed from as a
heat map, the iteration's Voronoi cells, trails, goals coloured by decision, robots with
clearance discs, and the iteration and mission time (all as the mission recorded them). Frames
are rendered with Agg; MP4 goes through the ffmpeg binary of imageio-ffmpeg, GIF through Pillow.
The file appears by an atomic rename when complete (:func:`swarmcov.io.atomic_output_file`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..errors import ConfigError
from ..extras import require
from ..io import atomic_output_file, output_target
from ..record import Result
from .figures import (
    EXPLOIT_COLOUR,
    EXPLORE_COLOUR,
    FIELD_CMAP,
    draw_obstacles,
    robot_discs,
    voronoi_edges,
)
from .rundata import RunData

__all__ = ["AnimationInfo", "animate_run", "frame_indices", "SUFFIXES"]

SUFFIXES = (".mp4", ".gif")
#: Frame size in pixels is FIGSIZE * DPI; both multiples of 16 (the H.264 macro block).
FIGSIZE = (8.0, 6.4)
DPI = {".mp4": 100, ".gif": 60}


@dataclass(frozen=True)
class AnimationInfo:
    path: Path
    frames: int
    fps: float
    size: tuple[int, int]  # (width, height) in pixels

    @property
    def duration_s(self) -> float:
        return self.frames / self.fps


def frame_indices(steps: int, max_frames: int) -> np.ndarray:
    """Trajectory indices ``0..steps`` evenly subsampled to ``min(max_frames, steps + 1)``
    distinct frames, first and last included."""
    count = min(int(max_frames), steps + 1)
    if count == 1:
        return np.array([steps])
    return np.round(np.linspace(0, steps, count)).astype(np.int64)


class _Renderer:
    """One figure whose artists are updated in place for every frame."""

    def __init__(self, run: RunData, field: str, trail: float, dpi: int) -> None:
        self.run, self.field, self.trail = run, field, trail
        fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
        self.canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        self.fig, self.ax = fig, ax
        if field == "mean":
            free = run.free
            lo = min(run.truth[free].min(), run.final_mean[free].min())
            hi = max(run.truth[free].max(), run.final_mean[free].max())
            norm, label, cmap = Normalize(lo, hi), "estimated density", FIELD_CMAP
        else:
            vmax = float(max(run.metrics["max_variance"].max(), 1e-12))
            norm, label, cmap = Normalize(0.0, vmax), "posterior variance", "magma"
        blank = np.full(run.world.shape, np.nan)
        self.heat = ax.imshow(
            blank,
            origin="lower",
            extent=run.extent,
            cmap=cmap,
            norm=norm,
            interpolation="nearest",
            zorder=1,
        )
        fig.colorbar(self.heat, ax=ax, label=label, shrink=0.9)
        self.cells = ax.imshow(
            np.ma.masked_all(run.world.shape),
            origin="lower",
            extent=run.extent,
            cmap="gray",
            vmin=0,
            vmax=1,
            alpha=0.55,
            interpolation="nearest",
            zorder=2,
        )
        draw_obstacles(ax, run)
        n = run.robots
        colours = [f"C{i % 10}" for i in range(n)]
        self.trails = LineCollection([], colors=colours, lw=1.0, alpha=0.9, zorder=3)
        ax.add_collection(self.trails)
        self.goals = ax.scatter(
            np.zeros(n), np.zeros(n), marker="*", s=110, ec="k", lw=0.4, zorder=7
        )
        self.inner, self.outer = robot_discs(ax, run, run.positions[0])
        self.title = ax.set_title("", fontsize=10)
        self.shown_iteration = -1
        # Blitting: the animated artists are drawn over a background redrawn per iteration.
        self.animated = (self.trails, self.outer, self.inner, self.title)
        for artist in self.animated:
            artist.set_animated(True)
        self.background = None
        fig.legend(
            handles=[
                ax.scatter([], [], marker="*", c=EXPLORE_COLOUR, s=80, label="goal (explore)"),
                ax.scatter([], [], marker="*", c=EXPLOIT_COLOUR, s=80, label="goal (exploit)"),
            ],
            loc="outside lower center",
            ncols=2,
            fontsize=8,
            frameon=False,
        )

    def _set_iteration(self, k: int) -> None:
        run = self.run
        mean, var = run.estimate(k)
        grid = mean if self.field == "mean" else var
        self.heat.set_data(np.where(run.free, grid, np.nan))
        edges = voronoi_edges(run.labels(k))
        self.cells.set_data(np.ma.masked_where(~edges, np.ones(edges.shape)))
        self.goals.set_offsets(run.goals(k))
        explore = run.explore(k)
        self.goals.set_facecolors(np.where(explore, EXPLORE_COLOUR, EXPLOIT_COLOUR))
        self.shown_iteration = k
        if self.background is None:
            self.title.set_text(self._title(k, 0.0))  # room for two title lines in the layout
        self.canvas.draw()
        self.fig.set_layout_engine("none")  # positions stay as the first layout placed them
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _title(self, k: int, t: float) -> str:
        run = self.run
        explorers = int(run.explore(k).sum())
        return (
            f"{run.label()}\niteration {k}/{run.iterations}   mission time {t:6.2f} s   "
            f"explorers {explorers}/{run.robots}"
        )

    def frame(self, s: int) -> np.ndarray:
        """RGB ``(height, width, 3)`` uint8 of trajectory index ``s``."""
        run = self.run
        k = max(int(run.step_iteration[s]), 1)
        if k != self.shown_iteration:
            self._set_iteration(k)
        t = run.time
        lo = int(np.searchsorted(t, t[s] - self.trail, side="left"))
        self.trails.set_segments(np.transpose(run.positions[lo : s + 1], (1, 0, 2)))
        self.inner.set_offsets(run.positions[s])
        self.outer.set_offsets(run.positions[s])
        self.title.set_text(self._title(k, float(t[s])))
        self.canvas.restore_region(self.background)
        for artist in self.animated:
            self.fig.draw_artist(artist)
        return np.ascontiguousarray(np.asarray(self.canvas.buffer_rgba())[:, :, :3])


def _check(out: Path, fps: float, max_frames: int, field: str, trail: float) -> str:
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise ConfigError(f"--out: must end with .mp4 or .gif, got {out.name!r}")
    if suffix == ".mp4":
        require("video", "an MP4 animation")  # a GIF needs nothing more
    out = output_target(out)  # a link is followed, a dangling one refused
    if not out.parent.is_dir():
        raise ConfigError(f"--out: directory {out.parent} does not exist")
    if out.is_dir():
        raise ConfigError(f"--out: {out} is a directory")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"--fps: must be a number > 0, got {fps}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)):
        raise ConfigError(f"--max-frames: must be an integer, got {max_frames!r}")
    if max_frames < 1:
        raise ConfigError(f"--max-frames: must be >= 1, got {max_frames}")
    if field not in ("mean", "variance"):
        raise ConfigError(f"--field: must be 'mean' or 'variance', got {field!r}")
    if not (np.isfinite(trail) and trail >= 0):
        raise ConfigError(f"--trail: must be a number >= 0, got {trail}")
    return suffix


def animate_run(
    run_dir: str | os.PathLike[str] | Result | RunData,
    out: str | os.PathLike[str],
    *,
    fps: float = 20.0,
    max_frames: int = 600,
    field: str = "mean",
    trail: float = 5.0,
    progress: Callable[[int, int], None] | None = None,
) -> AnimationInfo:
    """Render a run directory (or a ``Result``) to ``out`` (``.mp4`` or ``.gif``);
    ``progress(done, total)`` is called after every frame. ``trail`` is the trail length in
    mission seconds. A run without a recorded history (written by an older swarmcov) is a
    :class:`ConfigError`."""
    dest = Path(out)
    suffix = _check(dest, fps, max_frames, field, trail)
    run = RunData.open(run_dir)
    run.require_history()
    indices = frame_indices(len(run.time) - 1, max_frames)
    renderer = _Renderer(run, field, trail, DPI[suffix])
    total = len(indices)
    if progress is not None:
        progress(0, total)

    def frames():
        for done, s in enumerate(indices, start=1):
            yield renderer.frame(int(s))
            if progress is not None:
                progress(done, total)

    with atomic_output_file(dest) as tmp:
        if suffix == ".mp4":
            size = _write_mp4(tmp, frames(), fps)
        else:
            size = _write_gif(tmp, frames(), fps)
    return AnimationInfo(path=dest, frames=total, fps=float(fps), size=size)


def _write_mp4(path: Path, frames, fps: float) -> tuple[int, int]:
    import imageio_ffmpeg

    writer = None
    size = (0, 0)
    try:
        for rgb in frames:
            if writer is None:
                size = (rgb.shape[1], rgb.shape[0])
                writer = imageio_ffmpeg.write_frames(
                    str(path), size, fps=fps, quality=7, macro_block_size=16
                )
                writer.send(None)
            writer.send(rgb.tobytes())
    finally:
        if writer is not None:
            writer.close()
    return size


def _write_gif(path: Path, frames, fps: float) -> tuple[int, int]:
    from PIL import Image

    images = [
        Image.fromarray(rgb).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for rgb in frames
    ]
    duration = max(int(round(1000.0 / fps / 10.0)) * 10, 20)  # GIF delays are in 10 ms
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=duration,
        loop=0,
        optimize=False,
        disposal=1,
    )
    return images[0].size
