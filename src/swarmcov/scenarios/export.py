"""A swarmcov world and its start positions in CoverageControl's ``.env`` / ``.pos`` files.

CoverageControl's world is ``[0, map_size * resolution]^2``: the export moves the domain's
lower-left corner to the origin and multiplies every length by ``scale`` (means, standard
deviations, polygon vertices and positions; a BND's scale, its mass, is unchanged). The field
converts as:

- ``bumps`` ``w exp(-|x - m|^2 / s)``: a CircularBND with ``sigma^2 = s / 2`` and scale
  ``w * 2 pi sigma^2`` (the bump is that mass times the normal density);
- ``gaussian_mixture``: one BND per component (``weight`` is the scale);
- ``coverage_control``: the features of its file, unchanged but for the move and ``scale``.

Other kinds (``raster``, a user's) and worlds with obstacles (CoverageControl has none) are
refused unless ``ignore_obstacles``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..field.coverage_control import (
    Environment,
    Polygon,
    environment_from_bumps,
    environment_from_components,
    format_environment,
    format_positions,
    read_environment,
)

__all__ = ["SCALED_RANGE", "export_environment", "export_files", "export_world"]

#: The least standard deviation and the largest coordinate magnitude (m) of a scaled world.
SCALED_RANGE = (1e-12, 1e12)


def export_environment(config: Any, scale: float = 1.0) -> Environment:
    """The CoverageControl environment of ``config``'s field, moved and scaled (see the
    module docstring)."""
    f, kind = config.field, config.field.kind
    if kind == "bumps":
        env = environment_from_bumps(np.asarray(f.bumps).reshape(-1, 3), f.scale)
    elif kind == "gaussian_mixture":
        env = environment_from_components(np.asarray(f.components).reshape(-1, 6))
    elif kind == "coverage_control":
        env = read_environment(f.file, "field.file")
    else:
        raise ConfigError(
            f"field.kind: a {kind!r} field has no CoverageControl form; export needs bumps, "
            "gaussian_mixture or coverage_control"
        )
    if not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"--scale: must be a finite number > 0, got {scale}")
    xmin, _, ymin, _ = config.world.domain
    origin = np.array([xmin, ymin])
    if kind == "coverage_control":
        origin = np.zeros(2)  # already in CoverageControl's frame
    b = env.bnds.copy()
    b[:, :2] = (b[:, :2] - origin) * scale
    b[:, 2:4] *= scale
    polygons = tuple(Polygon((p.vertices - origin) * scale, p.importance) for p in env.polygons)
    _check_scaled(scale, [b[:, :4], *(p.vertices for p in polygons)], b[:, 2:4])
    return Environment(b, polygons)


def _check_scaled(scale: float, lengths: list[np.ndarray], sigmas: np.ndarray) -> None:
    """The scaled world is one that can be read back and run: every coordinate and standard
    deviation within :data:`SCALED_RANGE` in magnitude (a standard deviation at least its
    lower end), so that the squares and products of lengths that the field and the geometry
    compute stay far from float64's overflow and underflow."""
    low, high = SCALED_RANGE
    if all(np.all(np.abs(a) <= high) for a in lengths) and np.all(sigmas >= low):
        return
    raise ConfigError(
        f"--scale: {scale:g} takes the world's lengths out of range: coordinates must stay "
        f"within +-{high:g} m and standard deviations at least {low:g} m"
    )


def export_files(
    config: Any, scale: float = 1.0, ignore_obstacles: bool = False
) -> dict[str, bytes]:
    """``world.env`` and ``world.pos`` of ``config`` (start positions as the mission places
    them), as bytes."""
    from ..mission import build_world, start_positions

    if len(config.world.obstacles) and not ignore_obstacles:
        raise ConfigError(
            "world.obstacles: CoverageControl worlds have no obstacles; remove them or pass "
            "--ignore-obstacles to export the world without them"
        )
    env = export_environment(config, scale)
    world = build_world(config)
    origin = np.array([config.world.domain[0], config.world.domain[2]])
    if config.field.kind == "coverage_control":
        origin = np.zeros(2)
    positions = (start_positions(config, world) - origin) * scale
    _check_scaled(scale, [positions], np.ones(1))
    return {
        "world.env": format_environment(env).encode(),
        "world.pos": format_positions(positions).encode(),
    }


def export_world(
    config: Any, out: str | Path, scale: float = 1.0, ignore_obstacles: bool = False
) -> Path:
    """Write ``out/world.env`` and ``out/world.pos`` atomically (``out`` new or empty)."""
    from ..io import write_files

    return write_files(out, export_files(config, scale, ignore_obstacles))
