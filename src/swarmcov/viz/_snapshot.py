"""Figures drawn from a mission's result (headless, Agg)."""

from __future__ import annotations

import io
import os
from typing import IO, TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from .. import partition
from ..io import write_bytes_atomic
from .figures import voronoi_edges

if TYPE_CHECKING:
    from ..record import Result

__all__ = ["snapshot", "snapshot_png"]


def _draw_world(ax, world, obstacles) -> None:
    for x, y, r in obstacles:
        ax.add_patch(Circle((x, y), r, color="black", zorder=3))
    xmin, xmax, ymin, ymax = world.domain
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def _draw_robots(ax, positions, radius, clearance) -> None:
    for k, (x, y) in enumerate(positions):
        ax.add_patch(
            Circle((x, y), radius + clearance, fill=False, ec="tab:green", lw=0.8, zorder=5)
        )
        ax.add_patch(Circle((x, y), radius, color="tab:green", zorder=5))
        if len(positions) <= 32:
            ax.annotate(
                str(k), (x, y), fontsize=6, ha="center", va="center", color="white", zorder=6
            )


def snapshot_png(result: Result) -> bytes:
    """The PNG of :func:`snapshot`: the final estimate as a heat map, obstacles, the Voronoi
    cells of the final positions and the robots with their clearance discs."""
    world = result.world
    final = result.positions[-1]
    labels = partition.voronoi(world, final)
    fig = Figure(figsize=(6.4, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xmin, xmax, ymin, ymax = world.domain
    mean = np.where(world.free, result.posterior_mean, np.nan)
    im = ax.imshow(mean, origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="viridis", zorder=1)
    fig.colorbar(im, ax=ax, label="estimated density phi_hat")
    edges = np.ma.masked_where(~voronoi_edges(labels), np.ones(labels.shape))
    ax.imshow(
        edges,
        origin="lower",
        extent=(xmin, xmax, ymin, ymax),
        cmap="gray_r",
        vmin=0,
        vmax=1.5,
        alpha=0.8,
        zorder=2,
    )
    _draw_world(ax, world, world.obstacles)
    _draw_robots(ax, final, result.config.robots.radius, result.config.robots.clearance)
    if "heading" in result.extras:  # unicycle robots: a tick from the centre along the heading
        r = result.config.robots.radius
        for (x, y), th in zip(final, result.extras["heading"][-1], strict=True):
            ax.plot([x, x + r * np.cos(th)], [y, y + r * np.sin(th)], color="k", lw=1, zorder=6)
    s = result.summary()
    ax.set_title(
        f"{s['scenario']}  seed {s['seed']}  {s['robots']} robots  iteration {s['iterations']}\n"
        f"max variance {s['final_max_variance']:.3f}  collisions {s['collisions']}",
        fontsize=9,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def snapshot(result: Result, path: str | os.PathLike[str] | IO[bytes]) -> None:
    """Write :func:`snapshot_png` to ``path`` (atomically) or into a binary file object."""
    data = snapshot_png(result)
    if hasattr(path, "write"):
        path.write(data)
    else:
        write_bytes_atomic(path, data)
