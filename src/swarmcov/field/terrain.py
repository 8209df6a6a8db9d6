"""Real terrain: the digital elevation model that matplotlib ships as sample data
(``[field] kind = "terrain"``).

The data: ``jacksboro_fault_dem.npz`` of matplotlib's sample data
(``matplotlib.cbook.get_sample_data``), the elevation in metres (int16, 236 m to 1,076 m) of
344 x 403 cells of 3 arc-seconds (``dx = dy = 1/1200`` degree) with its georeference in the
same file: longitudes -84.41375 to -84.07792, latitudes 36.44625 to 36.73292, about
30 km x 32 km (the file's name and these coordinates place it on the Jacksboro fault,
Tennessee, USA; matplotlib uses it in its hillshading examples and states no further
provenance). The file's first row is the northern edge (its ``ymin`` key holds the larger
latitude), so the rows are flipped to swarmcov's order (row 0 at the smallest ``y``).

The field: the elevation normalised to ``[0, 1]`` (``(e - min) / (max - min)``), times
``value_scale``, spread over ``extent`` (default: the world's domain) as a
:class:`~swarmcov.field.raster.RasterField` (bilinear between the cell centres).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from .raster import RasterField

__all__ = ["DEM_FILE", "terrain_elevation", "terrain_field"]

DEM_FILE = "jacksboro_fault_dem.npz"
"""matplotlib's sample data file of the terrain."""


def terrain_elevation() -> tuple[np.ndarray, dict[str, float]]:
    """The DEM's elevation in metres, ``(344, 403)`` floats with row 0 at the southern edge, and
    its georeference: ``lon_min``, ``lon_max``, ``lat_min``, ``lat_max`` (degrees) and ``dx``,
    ``dy`` (degrees a cell)."""
    try:
        from matplotlib import cbook

        data: Any = cbook.get_sample_data(DEM_FILE)  # an NpzFile
        elevation = np.asarray(data["elevation"], dtype=float)
        ref = {k: float(data[k]) for k in ("xmin", "xmax", "ymin", "ymax", "dx", "dy")}
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(
            f"field.kind: the terrain needs matplotlib's sample data {DEM_FILE}: {exc}"
        ) from None
    georeference = {
        "lon_min": ref["xmin"],
        "lon_max": ref["xmax"],
        "lat_min": min(ref["ymin"], ref["ymax"]),
        "lat_max": max(ref["ymin"], ref["ymax"]),
        "dx": ref["dx"],
        "dy": ref["dy"],
    }
    if ref["ymin"] > ref["ymax"]:  # first row at the north: flip to row 0 = south
        elevation = elevation[::-1]
    return np.ascontiguousarray(elevation), georeference


def terrain_field(config: Any, world: Any) -> RasterField:
    """``[field] kind = "terrain"``: the normalised elevation over ``extent`` (default: the
    world's domain), times ``value_scale`` (default 1)."""
    elevation, _ = terrain_elevation()
    lo, hi = float(elevation.min()), float(elevation.max())
    values = (elevation - lo) / (hi - lo)
    f = config.field
    extent = f.extent if f.extent is not None else world.domain
    scale = 1.0 if f.value_scale is None else f.value_scale
    return RasterField(values, tuple(extent), scale)
