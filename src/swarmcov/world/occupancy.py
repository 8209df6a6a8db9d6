"""Occupancy-grid maps in the ROS ``map_server`` format: a YAML file naming an image (PGM or
PNG) with its resolution, origin and thresholds.

The YAML keys (ROS semantics):

- ``image``: the image file, relative to the YAML file's folder;
- ``resolution``: metres per pixel;
- ``origin``: ``[x, y, yaw]``, the pose of the lower-left corner of the lower-left pixel
  (``yaw`` must be 0);
- ``negate`` (default 0): whether white means occupied rather than free;
- ``occupied_thresh`` (default 0.65), ``free_thresh`` (default 0.196);
- ``mode`` (optional): ``trinary`` or ``scale`` (the same cells are blocked in both).

A pixel of value ``x`` (colour channels averaged, alpha ignored, 8-bit scale) has occupancy
probability ``p = (255 - x) / 255``, or ``x / 255`` with ``negate``; it is occupied when ``p >
occupied_thresh``, free when ``p < free_thresh`` and unknown otherwise. Unknown cells count
as obstacles. Image row 0 is the top of the map.

Arrays: ``occupied`` and ``unknown`` ``(rows, cols)`` bool in image order (row 0 at the top).

Values are read as ROS reads them: ``map_server`` (yaml-cpp) converts each scalar when it asks
for a number, so any text that C++'s stream extraction reads whole as a number is one: ``0.05``,
``5e-2``, ``5E-2``, ``.05``, ``+5.``, ``1`` (YAML 1.1's resolver, which PyYAML follows, would
take ``5e-2`` for a string, since its floats need a dot), quoted or not; ``negate`` is an
integer. Anything else (``0x10``, ``1_000``, ``.inf``, ``true`` for a number) is refused.

Magnitudes (:data:`CELL_RANGE`, :data:`MIN_CELL_SPACINGS`): the map's values alone must keep
the geometry exact enough for the clearance guarantee. float64 numbers near a coordinate of
magnitude ``A`` are ``u = np.spacing(A)`` apart (``2.2e-16 A``): each pixel corner, each
obstacle edge and each position near it is rounded by up to ``u / 2``, and the clearance tests
subtract such coordinates. The map's cell side must therefore span many spacings ``u`` of the
map's largest coordinate (its corners, origin included): at least ``MIN_CELL_SPACINGS = 2**16``,
the rule that swarmcov applies to every length of a world against its domain, so that the
rounding is at most ``2**-16`` of a cell. A 5 cm map can then lie up to about 4e9 m (2**32)
from the origin. And the cell side itself lies in ``CELL_RANGE`` (1e-6 m to 1e6 m): with the
first rule every coordinate is then below 1e17 m, so the squares and products of lengths that
the geometry and the field compute stay far from float64's overflow (1.8e308) and underflow
(2.2e-308); a map of ``resolution: 1.0e+306`` (whose squared distances are infinite) is refused.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from ..config.toml import check_regular_file
from ..errors import ConfigError

__all__ = ["CELL_RANGE", "MIN_CELL_SPACINGS", "OccupancyMap", "read_map", "write_map"]

#: The side of a map cell (``resolution``), in metres: a micrometre to 1000 km.
CELL_RANGE = (1e-6, 1e6)
#: float64 spacings of the map's largest coordinate that a cell side must span.
MIN_CELL_SPACINGS = 2.0**16

# A number as C++'s stream extraction reads one whole (ROS's map_server, through yaml-cpp).
_ROS_DOUBLE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_ROS_INT = re.compile(r"[+-]?\d+")

#: Pixel values written by :func:`write_map` (those of ROS's map_saver).
FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205

_MAX_VALUE = {
    "1": 255.0,
    "L": 255.0,
    "LA": 255.0,
    "RGB": 255.0,
    "RGBA": 255.0,
    "I;16": 65535.0,
    "I;16B": 65535.0,
    "I;16L": 65535.0,
    "I": 65535.0,
}


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A map: ``occupied`` and ``unknown`` ``(rows, cols)`` bool (image order, row 0 at the
    top), ``resolution`` (metres per pixel) and ``origin`` ``(x, y)`` of the lower-left
    corner. ``blocked`` = occupied or unknown; :attr:`geometry` is its union of cells."""

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    unknown: np.ndarray | None = None
    source: str = ""

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise ConfigError(f"world.map: the map must be a 2-D image, got shape {occ.shape}")
        unk = np.zeros_like(occ) if self.unknown is None else np.asarray(self.unknown, bool)
        if unk.shape != occ.shape:
            raise ConfigError(
                f"world.map: unknown cells {unk.shape} do not match the map {occ.shape}"
            )
        res = float(self.resolution)
        if not (np.isfinite(res) and res > 0):
            raise ConfigError(f"world.map: resolution must be > 0, got {self.resolution}")
        org = tuple(float(v) for v in self.origin)
        if len(org) != 2 or not np.all(np.isfinite(org)):
            raise ConfigError(f"world.map: origin must be finite [x, y], got {self.origin}")
        _check_magnitudes(res, org, occ.shape, self.source)
        occ, unk = occ.copy(), unk.copy()
        occ.setflags(write=False)
        unk.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "unknown", unk)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", org)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def blocked(self) -> np.ndarray:
        """Occupied or unknown, ``(rows, cols)`` bool (image order)."""
        return self.occupied | self.unknown  # type: ignore[operator]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` covered by the pixels."""
        rows, cols = self.shape
        x0, y0 = self.origin
        return (x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution)

    @cached_property
    def geometry(self) -> BaseGeometry | None:
        """The union of the blocked pixels as a polygonal geometry (``None`` when all free).

        Each row's runs of blocked pixels are rectangles, runs repeated on the rows below
        are merged into one, and the union of the rectangles is taken.
        """
        blocked = self.blocked
        rows, _ = blocked.shape
        x0, y0 = self.origin
        res = self.resolution
        boxes: list[BaseGeometry] = []
        open_runs: dict[tuple[int, int], int] = {}

        def close(run: tuple[int, int], first: int, last: int) -> None:
            boxes.append(
                shapely.box(
                    x0 + run[0] * res,
                    y0 + (rows - 1 - last) * res,
                    x0 + run[1] * res,
                    y0 + (rows - first) * res,
                )
            )

        for r in range(rows + 1):
            runs: set[tuple[int, int]] = set()
            if r < rows:
                edge = np.diff(np.concatenate([[0], blocked[r].astype(np.int8), [0]]))
                runs = set(zip(np.flatnonzero(edge == 1), np.flatnonzero(edge == -1), strict=True))
            for run in sorted(set(open_runs) - runs):
                close(run, open_runs.pop(run), r - 1)
            for run in sorted(runs - set(open_runs)):
                open_runs[run] = r
        if not boxes:
            return None
        return shapely.union_all(boxes)


def _check_magnitudes(
    resolution: float, origin: tuple[float, ...], shape: tuple[int, ...], source: str
) -> None:
    """The map's cell side in :data:`CELL_RANGE` and at least :data:`MIN_CELL_SPACINGS`
    float64 spacings of its largest coordinate (see the module docstring)."""
    where = f"world.map: {source}" if source else "world.map"
    low, high = CELL_RANGE
    if not low <= resolution <= high:
        raise ConfigError(
            f"{where}: resolution must be a cell side of {low:g} to {high:g} m, got {resolution!r}"
        )
    rows, cols = shape
    x0, y0 = origin
    largest = max(abs(x0), abs(y0), abs(x0 + cols * resolution), abs(y0 + rows * resolution))
    u = float(np.spacing(largest))
    if resolution < MIN_CELL_SPACINGS * u:
        raise ConfigError(
            f"{where}: coordinates up to {largest:.6g} are {u:.3g} apart in float64, too coarse "
            f"for cells of {resolution!r} m: a cell must span at least {MIN_CELL_SPACINGS:.0f} "
            f"such spacings ({MIN_CELL_SPACINGS * u:.3g} m) for the clearance guarantee; move "
            "the origin nearer to 0 or use larger cells"
        )


# ------------------------------------------------------------------------------ reading
def _ros_number(value: Any) -> float | None:
    """A YAML scalar as ROS reads it as a double (the text of a number, or one PyYAML typed),
    ``None`` when it is not one."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and _ROS_DOUBLE.fullmatch(value.strip()):
        return float(value)
    return None


def _number(meta: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in meta:
        if default is None:
            raise ConfigError(f"{where}: missing key {key!r}")
        return default
    v = _ros_number(meta[key])
    if v is None or not np.isfinite(v):
        raise ConfigError(f"{where}: {key} must be a finite number, got {meta[key]!r}")
    return v


def _load_yaml(text: str) -> Any:
    """The YAML document with every scalar a string, as yaml-cpp hands them to ROS."""
    import yaml

    return yaml.load(text, Loader=yaml.BaseLoader)  # noqa: S506 - builds only str, list, dict


def _pixels(path: Path, where: str) -> np.ndarray:
    """The image as ``(rows, cols)`` floats on the 8-bit scale (channels averaged)."""
    from PIL import UnidentifiedImageError

    from ..config.resources import open_image

    check_regular_file(path, "map image", where)  # a FIFO would block Pillow's read forever
    try:
        with open_image(path, where) as img:  # its size checked against the memory limit first
            img.load()
            mode = img.mode
            if mode in ("P", "PA"):
                data, mode = np.asarray(img.convert("RGBA")), "RGBA"
            else:
                data = np.asarray(img)
    except FileNotFoundError:
        raise ConfigError(f"{where}: image {path} does not exist") from None
    except (OSError, UnidentifiedImageError) as exc:
        raise ConfigError(f"{where}: cannot read the image {path}: {exc}") from None
    if mode not in _MAX_VALUE:
        raise ConfigError(f"{where}: unsupported image mode {mode!r} of {path}")
    values = data.astype(float)
    if mode == "1":
        values = values * 255.0
    if values.ndim == 3:
        channels = 1 if mode == "LA" else min(3, values.shape[2])
        values = values[..., :channels].mean(axis=2)
    return values * (255.0 / _MAX_VALUE[mode])


@lru_cache(maxsize=16)
def _read_cached(path: str, stamp: tuple[int, int, int, int]) -> OccupancyMap:
    import yaml

    where = f"world.map: {path}"
    p = Path(path)
    try:
        meta = _load_yaml(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: cannot read the map file: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{where}: malformed YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(meta, dict):
        raise ConfigError(f"{where}: must be a YAML mapping with image, resolution and origin")
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise ConfigError(f"{where}: image must name the map's image file")
    resolution = _number(meta, "resolution", where)
    if resolution <= 0:
        raise ConfigError(f"{where}: resolution must be > 0, got {resolution}")
    given = meta.get("origin")
    parsed = [_ros_number(v) for v in given] if isinstance(given, (list, tuple)) else []
    origin = [v for v in parsed if v is not None and np.isfinite(v)]
    if len(origin) not in (2, 3) or len(origin) != len(parsed):
        raise ConfigError(f"{where}: origin must be [x, y, yaw] of numbers, got {given!r}")
    if len(origin) == 3 and origin[2] != 0:
        raise ConfigError(f"{where}: a rotated map (origin yaw {origin[2]:g}) is not supported")
    text = meta.get("negate", "0")
    negate = int(text) if isinstance(text, str) and _ROS_INT.fullmatch(text.strip()) else None
    if negate not in (0, 1):
        raise ConfigError(f"{where}: negate must be 0 or 1, got {text!r}")
    occ_t = _number(meta, "occupied_thresh", where, 0.65)
    free_t = _number(meta, "free_thresh", where, 0.196)
    if not (0.0 <= free_t <= occ_t <= 1.0):
        raise ConfigError(
            f"{where}: need 0 <= free_thresh <= occupied_thresh <= 1, got free_thresh = "
            f"{free_t}, occupied_thresh = {occ_t}"
        )
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise ConfigError(f"{where}: mode must be 'trinary' or 'scale', got {mode!r}")
    img = Path(image).expanduser()
    if not img.is_absolute():
        img = p.parent / img
    x = _pixels(img, where)
    prob = x / 255.0 if negate else (255.0 - x) / 255.0
    occupied = prob > occ_t
    free = prob < free_t
    return OccupancyMap(
        occupied=occupied,
        unknown=~occupied & ~free,
        resolution=resolution,
        origin=(origin[0], origin[1]),
        source=path,
    )


def _stamp(path: Path) -> tuple[int, int]:
    try:
        st = path.stat()
    except OSError:
        return (-1, -1)
    return (st.st_mtime_ns, st.st_size)


def read_map(path: str | os.PathLike[str]) -> OccupancyMap:
    """The map of a ROS ``map_server`` YAML file (see the module's docstring). Raises a
    one-line :class:`ConfigError` naming ``world.map`` and the file for a missing or bad file.
    Maps are cached by path and the files' modification times and sizes."""
    p = Path(os.path.abspath(Path(path).expanduser()))
    check_regular_file(p, "map file", "world.map")
    if not p.is_file():
        raise ConfigError(f"world.map: {p}: the map file does not exist")
    image_stamp = (-1, -1)
    try:  # the image's stamp too, so that a rewritten image is read again
        meta = _load_yaml(p.read_text(encoding="utf-8"))
        if isinstance(meta, dict) and isinstance(meta.get("image"), str):
            img = Path(meta["image"]).expanduser()
            image_stamp = _stamp(img if img.is_absolute() else p.parent / img)
    except Exception:  # reported by the uncached read
        pass
    return _read_cached(str(p), (*_stamp(p), *image_stamp))


# ------------------------------------------------------------------------------ writing
def _pgm(pixels: np.ndarray) -> bytes:
    rows, cols = pixels.shape
    return f"P5\n{cols} {rows}\n255\n".encode("ascii") + pixels.astype(np.uint8).tobytes()


def write_map(
    path: str | os.PathLike[str],
    occupied: np.ndarray,
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
    *,
    unknown: np.ndarray | None = None,
    image: str | None = None,
) -> Path:
    """Write a ``map_server`` map: the YAML file ``path`` and its PGM image (``image``,
    default: the YAML file's name with ``.pgm``, in the same folder).

    ``occupied`` and ``unknown`` are ``(rows, cols)`` bool in image order (row 0 at the top);
    pixels are 0 (occupied), 205 (unknown) and 254 (free), thresholds 0.65 and 0.196, as ROS's
    map_saver writes them. Both files are written atomically; returns the YAML path.
    """
    from ..io import write_bytes_atomic, write_text_atomic

    m = OccupancyMap(occupied=occupied, resolution=resolution, origin=origin, unknown=unknown)
    dest = Path(path)
    name = image or dest.with_suffix(".pgm").name
    pixels = np.full(m.shape, FREE_PIXEL, dtype=np.uint8)
    pixels[m.unknown] = UNKNOWN_PIXEL  # type: ignore[index]
    pixels[m.occupied] = OCCUPIED_PIXEL
    write_bytes_atomic(dest.parent / name, _pgm(pixels))
    x0, y0 = m.origin
    text = (
        f"image: {name}\n"
        f"resolution: {m.resolution!r}\n"
        f"origin: [{x0!r}, {y0!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    return write_text_atomic(dest, text)
