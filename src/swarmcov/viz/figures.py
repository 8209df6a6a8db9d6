"""The paper's Figure 3 (a-h) drawn from a run directory or a mission's result.

Every figure is a :class:`matplotlib.figure.Figure` (no pyplot state, headless) of a fixed size
:data:`FIGSIZE` at :data:`DPI`, so a PNG is always ``FIGSIZE * DPI`` pixels.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, PathPatch
from matplotlib.path import Path as MplPath

from ..errors import ConfigError
from ..io import atomic_output_file, output_target, write_bytes_atomic, write_files
from ..record import Result
from ..world.shapes import polygons_of
from . import FORMATS
from .rundata import RunData

__all__ = [
    "FIGSIZE",
    "DPI",
    "FORMATS",
    "FIGURE3",
    "fig3a",
    "fig3b",
    "fig3c",
    "fig3d",
    "fig3e",
    "fig3f",
    "fig3g",
    "fig3h",
    "plot_run",
    "save_figure",
    "voronoi_edges",
    "draw_obstacles",
    "draw_robots",
]

FIGSIZE = (6.4, 5.4)  # inches
DPI = 100
FIELD_CMAP = "viridis"
EXPLORE_COLOUR = "tab:orange"
EXPLOIT_COLOUR = "tab:blue"
ROBOT_COLOUR = "tab:red"
_STAGES = (
    ("t_estimation_s", "estimation (GP)"),
    ("t_partition_s", "partition + decision"),
    ("t_planning_s", "planning (A*)"),
    ("t_navigation_s", "navigation (HRVO)"),
)


# ------------------------------------------------------------------ building blocks
def new_figure(figsize: tuple[float, float] = FIGSIZE) -> tuple[Figure, object]:
    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    return fig, fig.add_subplot()


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """``fig`` encoded as a ``fmt`` file."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=DPI, metadata={"Software": None} if fmt == "png" else None)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike[str], fmt: str = "png") -> Path:
    """Write ``fig`` atomically (:func:`swarmcov.io.write_bytes_atomic`)."""
    return write_bytes_atomic(path, figure_bytes(fig, fmt))


def _write_set(dest: Path, files: dict[str, bytes]) -> list[Path]:
    """Write ``name -> bytes`` into ``dest`` all or none: a new (or empty) folder appears whole
    (:func:`swarmcov.io.write_files`, as a run directory does); into a folder holding other
    files every file is written to a temporary beside it first, and only once all are written
    do they replace their names (:func:`swarmcov.io.atomic_output_file`), so a full disk
    leaves the folder as it was."""
    if not dest.exists() or (dest.is_dir() and not any(dest.iterdir())):
        write_files(dest, files)
    else:
        with contextlib.ExitStack() as stack:
            temporaries = {
                name: stack.enter_context(atomic_output_file(dest / name)) for name in files
            }
            for name, tmp in temporaries.items():
                try:
                    with open(tmp, "wb") as fh:
                        fh.write(files[name])
                except OSError as exc:
                    exc.filename = str(dest / name)  # the file it was for, not its temporary
                    raise
    return [dest / name for name in files]


def voronoi_edges(labels: np.ndarray) -> np.ndarray:
    """Boolean ``(ny, nx)`` mask of labelled cells whose left or lower neighbour is labelled
    differently (a one-cell-wide boundary)."""
    edge = np.zeros(labels.shape, dtype=bool)
    both_x = (labels[:, 1:] >= 0) & (labels[:, :-1] >= 0)
    diff_x = (labels[:, 1:] != labels[:, :-1]) & both_x
    both_y = (labels[1:, :] >= 0) & (labels[:-1, :] >= 0)
    diff_y = (labels[1:, :] != labels[:-1, :]) & both_y
    edge[:, 1:] |= diff_x
    edge[1:, :] |= diff_y
    return edge


def draw_voronoi(ax, run: RunData, labels: np.ndarray, zorder: float = 2) -> None:
    """Cell boundaries as a thin overlay of the boundary cells."""
    edges = np.ma.masked_where(~voronoi_edges(labels), np.ones(labels.shape))
    ax.imshow(
        edges,
        origin="lower",
        extent=run.extent,
        cmap="gray_r",
        vmin=0,
        vmax=1.6,
        alpha=0.75,
        interpolation="nearest",
        zorder=zorder,
    )


def _polygon_path(polygon) -> MplPath:
    """A shapely polygon as one matplotlib path: its exterior, then its holes (even-odd)."""
    rings = [np.asarray(polygon.exterior.coords)]
    rings += [np.asarray(ring.coords) for ring in polygon.interiors]
    codes = []
    for ring in rings:
        c = np.full(len(ring), MplPath.LINETO, dtype=MplPath.code_type)
        c[0], c[-1] = MplPath.MOVETO, MplPath.CLOSEPOLY
        codes.append(c)
    return MplPath(np.concatenate(rings), np.concatenate(codes))


def draw_obstacles(ax, run: RunData) -> None:
    """The world's obstacles, exact: circles, and every polygon, rectangle, wall and occupied
    map region (``world.geometry``, holes left open)."""
    for x, y, r in run.obstacles:
        ax.add_patch(Circle((x, y), r, color="0.15", zorder=4))
    for polygon in polygons_of(run.world.geometry):
        ax.add_patch(PathPatch(_polygon_path(polygon), color="0.15", lw=0, zorder=4))
    xmin, xmax, ymin, ymax = run.extent
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x (domain units)")
    ax.set_ylabel("y (domain units)")


def robot_discs(ax, run: RunData, positions: np.ndarray, zorder: float = 6):
    """Robots (filled, radius r) and clearance discs (outline, radius r + c) as two collections
    whose ``offsets`` can be updated (animation)."""
    n = len(positions)
    r, c = run.radius, run.clearance
    common = {"units": "xy", "offset_transform": ax.transData, "zorder": zorder}
    outer = EllipseCollection(
        np.full(n, 2 * (r + c)),
        np.full(n, 2 * (r + c)),
        np.zeros(n),
        offsets=positions,
        facecolors="none",
        edgecolors=ROBOT_COLOUR,
        linewidths=0.8,
        **common,
    )
    inner = EllipseCollection(
        np.full(n, 2 * r),
        np.full(n, 2 * r),
        np.zeros(n),
        offsets=positions,
        facecolors=ROBOT_COLOUR,
        edgecolors="none",
        **common,
    )
    ax.add_collection(outer)
    ax.add_collection(inner)
    return inner, outer


def draw_robots(ax, run: RunData, positions: np.ndarray) -> None:
    robot_discs(ax, run, positions)


def _field_norm(*fields: np.ndarray) -> Normalize:
    finite = np.concatenate([f[np.isfinite(f)].ravel() for f in fields])
    return Normalize(vmin=float(finite.min()), vmax=float(finite.max()))


def _masked(run: RunData, grid: np.ndarray) -> np.ndarray:
    return np.where(run.free, grid, np.nan)


def draw_field(ax, run: RunData, grid: np.ndarray, norm: Normalize, label: str, fig: Figure):
    im = ax.imshow(
        _masked(run, grid),
        origin="lower",
        extent=run.extent,
        cmap=FIELD_CMAP,
        norm=norm,
        interpolation="nearest",
        zorder=1,
    )
    fig.colorbar(im, ax=ax, label=label, shrink=0.9)
    return im


def _iteration_axis(ax, run: RunData) -> np.ndarray:
    ax.set_xlabel("iteration")
    ax.grid(alpha=0.3)
    return run.metrics["iteration"]


# ------------------------------------------------------------------ Figure 3
def fig3a(run: RunData, iteration: int = 1) -> Figure:
    """Partition of iteration K over the estimate it was computed from (contours): raw and
    moved centroids, goals (explore / exploit), A* routes with their subgoals, robots with
    clearance discs."""
    k = run.check_iteration(iteration)
    fig, ax = new_figure()
    mean, _ = run.estimate(k)
    xs, ys = run.world.xs, run.world.ys
    masked = np.ma.masked_invalid(_masked(run, mean))
    cs = ax.contourf(xs, ys, masked, levels=12, cmap=FIELD_CMAP, alpha=0.55, zorder=0)
    ax.contour(xs, ys, masked, levels=cs.levels, colors="k", linewidths=0.3, alpha=0.4, zorder=1)
    fig.colorbar(cs, ax=ax, label=f"estimated density after iteration {k}", shrink=0.9)
    draw_voronoi(ax, run, run.labels(k))
    draw_obstacles(ax, run)
    raw = run.raw_centroids(k)
    cen = run.centroids(k)
    moved = run.moved(k)
    goals = run.goals(k)
    explore = run.explore(k)
    ax.scatter(raw[:, 0], raw[:, 1], marker="x", c="k", s=28, zorder=7, lw=1.2)
    if moved.any():
        ax.scatter(cen[moved, 0], cen[moved, 1], marker="D", c="m", s=22, zorder=7)
        segs = np.stack([raw[moved], cen[moved]], axis=1)
        ax.add_collection(LineCollection(segs, colors="m", linestyles=":", lw=1.0, zorder=7))
    for route in run.routes(k):
        ax.plot(route[:, 0], route[:, 1], "-", c="0.3", lw=0.9, zorder=5)
        if len(route) > 2:
            sub = route[1:-1]
            ax.scatter(sub[:, 0], sub[:, 1], marker=".", c="0.2", s=18, zorder=7)
    colours = np.where(explore, EXPLORE_COLOUR, EXPLOIT_COLOUR)
    ax.scatter(goals[:, 0], goals[:, 1], marker="*", c=colours, s=90, ec="k", lw=0.4, zorder=8)
    draw_robots(ax, run, run.start_positions(k))
    handles = [
        Line2D([], [], marker="x", ls="", c="k", label="centroid"),
        Line2D([], [], marker="D", ls="", c="m", label="moved centroid"),
        Line2D([], [], marker="*", ls="", c=EXPLORE_COLOUR, ms=10, label="goal (explore)"),
        Line2D([], [], marker="*", ls="", c=EXPLOIT_COLOUR, ms=10, label="goal (exploit)"),
        Line2D([], [], c="0.3", marker=".", label="route, subgoals"),
        Line2D([], [], marker="o", ls="", c=ROBOT_COLOUR, mfc="none", label="robot, clearance"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=7, frameon=False)
    ax.set_title(f"Partition and plan, iteration {k}\n{run.label()}", fontsize=9)
    return fig


def fig3b(run: RunData) -> Figure:
    """Trajectories of every robot, start (circle) to end (square)."""
    fig, ax = new_figure()
    pos = run.positions
    segs = np.transpose(pos, (1, 0, 2))  # (n, steps+1, 2)
    colours = [f"C{i % 10}" for i in range(run.robots)]
    ax.add_collection(LineCollection(segs, colors=colours, lw=1.0, zorder=3))
    ax.scatter(pos[0, :, 0], pos[0, :, 1], marker="o", c=colours, s=18, zorder=5, ec="k", lw=0.4)
    ax.scatter(pos[-1, :, 0], pos[-1, :, 1], marker="s", c=colours, s=18, zorder=5, ec="k", lw=0.4)
    draw_obstacles(ax, run)
    t_end = float(run.time[-1])
    ax.set_title(
        f"Trajectories, {run.iterations} iterations, mission time {t_end:.1f} s\n{run.label()}",
        fontsize=9,
    )
    return fig


def _final_norm(run: RunData) -> Normalize:
    free = run.free
    return _field_norm(run.final_mean[free], run.truth[free])


def fig3c(run: RunData) -> Figure:
    """Final estimate with the robots' final positions (colour scale shared with 3d)."""
    fig, ax = new_figure()
    draw_field(ax, run, run.final_mean, _final_norm(run), "estimated density", fig)
    draw_obstacles(ax, run)
    draw_robots(ax, run, run.positions[-1])
    mse = float(run.metrics["mse"][-1])
    ax.set_title(f"Final estimate (MSE {mse:.3g})\n{run.label()}", fontsize=9)
    return fig


def fig3d(run: RunData) -> Figure:
    """True density (colour scale shared with 3c)."""
    fig, ax = new_figure()
    draw_field(ax, run, run.truth, _final_norm(run), "true density", fig)
    draw_obstacles(ax, run)
    ax.set_title(f"True density\n{run.config.name}", fontsize=9)
    return fig


def fig3e(run: RunData) -> Figure:
    """Coverage cost with the estimate and with the true density, per iteration."""
    fig, ax = new_figure()
    it = _iteration_axis(ax, run)
    ax.plot(it, run.metrics["cost_estimated"], "-", label="with the estimate")
    ax.plot(it, run.metrics["cost_true"], "--", label="with the true density")
    ax.set_ylabel("coverage cost H (density x area units$^2$)")
    ax.legend()
    ax.set_title(f"Coverage cost\n{run.label()}", fontsize=9)
    return fig


def fig3f(run: RunData) -> Figure:
    """Maximum (reachable free space) and mean (free space) posterior variance per iteration."""
    fig, ax = new_figure()
    it = _iteration_axis(ax, run)
    ax.plot(it, run.metrics["max_variance"], "-", label="max (reachable free space)")
    ax.plot(it, run.metrics["mean_variance"], "--", label="mean (free space)")
    thr = run.var_threshold
    if thr is not None:
        ax.axhline(float(thr), c="0.4", lw=0.8, ls=":", label=f"threshold {thr:g}")
    ax.set_ylabel("posterior variance (density units$^2$)")
    ax.set_ylim(bottom=0)
    ax.legend()
    ax.set_title(f"Posterior variance\n{run.label()}", fontsize=9)
    return fig


def fig3g(run: RunData) -> Figure:
    """Wall time per stage per iteration (log scale)."""
    fig, ax = new_figure()
    it = _iteration_axis(ax, run)
    for col, label in _STAGES:
        t = np.maximum(run.metrics[col], 1e-6)
        ax.plot(it, t, "-", marker="." if len(it) <= 30 else None, label=label)
    ax.set_yscale("log")
    ax.set_ylabel("wall time (s)")
    ax.legend(fontsize=8)
    ax.set_title(f"Computation time per iteration\n{run.label()}", fontsize=9)
    return fig


def fig3h(run: RunData) -> Figure:
    """Mean squared error of the estimate over the free cells, per iteration."""
    fig, ax = new_figure()
    it = _iteration_axis(ax, run)
    ax.plot(it, run.metrics["mse"], "-")
    ax.set_yscale("log")
    ax.set_ylabel("MSE of the estimate (density units$^2$)")
    ax.set_title(f"Estimation error\n{run.label()}", fontsize=9)
    return fig


FIGURE3: dict[str, Callable[..., Figure]] = {
    "fig3a": fig3a,
    "fig3b": fig3b,
    "fig3c": fig3c,
    "fig3d": fig3d,
    "fig3e": fig3e,
    "fig3f": fig3f,
    "fig3g": fig3g,
    "fig3h": fig3h,
}


def plot_run(
    run_dir: str | os.PathLike[str] | Result | RunData,
    out: str | os.PathLike[str] | None = None,
    *,
    iteration: int = 1,
    fmt: str = "png",
    names: Sequence[str] | None = None,
) -> list[Path]:
    """Draw Figure 3 a-h of a run directory (or a ``Result``) into ``out`` (default
    ``RUN_DIR/figures``) as ``fig3a.<fmt>`` ...; returns the paths. ``iteration`` is the
    iteration of 3a. A run without a recorded history (written by an older swarmcov) is a
    :class:`ConfigError`."""
    if fmt not in FORMATS:
        raise ConfigError(f"--format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    run = RunData.open(run_dir)
    run.check_iteration(iteration)
    wanted = list(FIGURE3) if names is None else list(names)
    unknown = [n for n in wanted if n not in FIGURE3]
    if unknown:
        raise ConfigError(f"figures: unknown {', '.join(unknown)}; known: {', '.join(FIGURE3)}")
    if "fig3a" in wanted:
        run.require_history()
    if out is not None:
        dest = Path(out)
    elif run.directory is not None:
        dest = run.directory / "figures"
    else:
        raise ConfigError("--out: required to plot a result that was not read from a directory")
    output_target(dest)  # a link to a directory is followed, a dangling one refused
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"--out: {dest} exists and is not a directory")
    files = {}  # every figure drawn before any is written: the set appears whole or not at all
    for name in wanted:
        fig = FIGURE3[name](run, iteration) if name == "fig3a" else FIGURE3[name](run)
        files[f"{name}.{fmt}"] = figure_bytes(fig, fmt)
    return _write_set(dest, files)
