"""The registry factories of the built-in field kinds, ``factory(config, world) -> Field``.

Each reads its keys from ``config.field`` (see ``docs/fields.md``); a file that cannot be read
raises a one-line ConfigError naming the key. A configuration validated for the kind always
carries its ``components`` or ``file``; given a configuration without them (one written for
another kind, as the registry's conformance checks do), each factory builds the configuration's
bumps in its own form, the conversions of ``swarmcov world export``: a mixture of the bumps'
normal densities, the bumps sampled at the grid's cell centres, the bumps' CircularBNDs on a
map of the grid's spacing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "gaussian_mixture_field",
    "raster_field",
    "coverage_control_field",
    "CC_RESOLUTION",
    "CC_TRUNCATION",
    "CC_NORM",
    "CC_VARIANT",
]

CC_RESOLUTION = 1.0  # CoverageControl's pResolution (m per map cell)
CC_TRUNCATION = 2.0  # pTruncationBND (sigmas)
CC_NORM = 1.0  # pNorm (the map's largest value)
CC_VARIANT = "cpu"


def gaussian_mixture_field(config: Any, world: Any) -> Any:
    """``[field] kind = "gaussian_mixture"``: :class:`~swarmcov.field.GaussianMixtureField`."""
    from .coverage_control import environment_from_bumps
    from .mixture import GaussianMixtureField

    f = config.field
    if f.components is None:
        return GaussianMixtureField(environment_from_bumps(_bumps(config), f.scale).bnds)
    return GaussianMixtureField(np.asarray(f.components, dtype=float).reshape(-1, 6))


def _bumps(config: Any) -> np.ndarray:
    return np.asarray(config.field.bumps, dtype=float).reshape(-1, 3)


def raster_field(config: Any, world: Any) -> Any:
    """``[field] kind = "raster"``: :class:`~swarmcov.field.RasterField` over ``extent``
    (default: the world's domain)."""
    from .raster import RasterField, read_raster

    f = config.field
    extent = f.extent if f.extent is not None else world.domain
    if f.file is None:
        from .bumps import SensoryField

        values = SensoryField(_bumps(config), f.scale)(world.centres).reshape(world.shape)
        extent = world.domain
    else:
        values = read_raster(f.file, "field.file")
    scale = 1.0 if f.value_scale is None else f.value_scale
    return RasterField(values, tuple(extent), scale)


def coverage_control_field(config: Any, world: Any) -> Any:
    """``[field] kind = "coverage_control"``: the world map of a CoverageControl environment
    file; ``map_size`` defaults to ``round(max(xmax, ymax) / resolution)`` (CoverageControl's
    world starts at the origin)."""
    from ..config.resources import check_memory
    from ..errors import ConfigError
    from .coverage_control import (
        MAP_BYTES_PER_CELL,
        CoverageControlField,
        environment_from_bumps,
        read_environment,
    )

    f = config.field
    if f.file is None:
        env = environment_from_bumps(_bumps(config), f.scale)
        res = world.spacing if f.resolution is None else f.resolution
    else:
        env = read_environment(f.file, "field.file")
        res = CC_RESOLUTION if f.resolution is None else f.resolution
    size = f.map_size
    if size is None:
        size = int(round(max(world.domain[1], world.domain[3]) / res))
        if size < 1:
            raise ConfigError(
                "field.map_size: the domain's upper corner must lie above the origin "
                f"(CoverageControl's world is [0, map_size * resolution]^2), got domain "
                f"{list(world.domain)}; set field.map_size"
            )
    key = "field.map_size" if f.map_size is not None else "field.resolution"
    check_memory(size * size * MAP_BYTES_PER_CELL, f"{key}: a world map of {size} x {size} cells")
    return CoverageControlField.from_environment(
        env,
        map_size=size,
        resolution=res,
        truncation=CC_TRUNCATION if f.truncation is None else f.truncation,
        norm=CC_NORM if f.norm is None else f.norm,
        variant=CC_VARIANT if f.variant is None else f.variant,
    )
