"""A field read from a grid of values: ``.npy``, ``.csv`` or a grayscale ``.png``, bilinearly
interpolated.

Orientation and placement (see ``docs/fields.md``):

- ``.npy`` and ``.csv``: row 0 is the bottom (``y = ymin``), as every swarmcov grid ``(ny, nx)``;
  column 0 is the left (``x = xmin``). The values are used as they are.
- ``.png``: image convention, row 0 is the top (``y = ymax``). Pixel values are divided by the
  largest value of the image's bit depth (255, or 65535 for 16-bit), so they lie in ``[0, 1]``;
  an RGB(A) or palette image is converted to its luma ``0.299 R + 0.587 G + 0.114 B`` (ITU-R
  BT.601 weights, computed in floating point, alpha ignored).

A grid of ``rows x cols`` values covers ``extent = [xmin, xmax, ymin, ymax]``; value ``(r, c)``
sits at the centre of its pixel, ``x = xmin + (c + 0.5) (xmax - xmin) / cols``. Between the
pixel centres the field is bilinear; between the outermost centres and the extent's edge it is
the nearest edge value; outside the extent it is 0. Every value is multiplied by
``value_scale``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from ..errors import ConfigError

__all__ = ["RasterField", "read_raster", "RASTER_SUFFIXES"]

RASTER_SUFFIXES = (".npy", ".csv", ".png")

_PNG_MAX = {
    "1": 1.0,
    "L": 255.0,
    "LA": 255.0,
    "P": 255.0,
    "PA": 255.0,
    "RGB": 255.0,
    "RGBA": 255.0,
    "I;16": 65535.0,
    "I;16B": 65535.0,
    "I;16L": 65535.0,
    "I": 65535.0,
}
_LUMA = np.array([0.299, 0.587, 0.114])


def _read_png(path: Path, key: str) -> np.ndarray:
    from PIL import UnidentifiedImageError

    from ..config.resources import open_image

    try:
        with open_image(path, key) as img:  # its size checked against the memory limit first
            img.load()
            mode = img.mode
            data = np.asarray(img.convert("RGBA") if mode in ("P", "PA") else img)
    except (OSError, UnidentifiedImageError) as exc:
        raise ConfigError(f"{key}: cannot read the image {path}: {exc}") from None
    if mode not in _PNG_MAX:
        raise ConfigError(f"{key}: unsupported image mode {mode!r} of {path}")
    values = data.astype(float)
    if values.ndim == 3:
        values = values[..., :3] @ _LUMA if values.shape[2] >= 3 else values[..., 0]
    values = values / _PNG_MAX[mode]
    return values[::-1]  # image row 0 is the top: flip to row 0 = ymin


def _check_npy_size(path: Path, key: str) -> None:
    """The array's size from its header, against the memory limit (its values, their float
    copy and the finite check: 16 bytes an element beyond its own)."""
    from ..config.resources import check_decoded

    fmt = np.lib.format
    try:
        with open(path, "rb") as fh:
            version = fmt.read_magic(fh)
            header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, _, dtype = header(fh)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{key}: cannot read {path} as a .npy array: {exc}") from None
    count = int(np.prod(shape, dtype=object))
    shown = " x ".join(str(n) for n in shape)
    check_decoded(count * (dtype.itemsize + 16), f"{key}: {path}: an array of {shown}")


def read_raster(path: str | Path, key: str = "field.file") -> np.ndarray:
    """The grid of ``path`` as ``(rows, cols)`` floats with row 0 at ``ymin`` (a PNG is flipped,
    see the module docstring); errors are one-line ConfigError naming ``key``."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in RASTER_SUFFIXES:
        raise ConfigError(f"{key}: must end in {', '.join(RASTER_SUFFIXES)}, got {str(p)!r}")
    from ..config import check_regular_file

    check_regular_file(p, "raster file", key)
    if not p.is_file():
        raise ConfigError(f"{key}: file {p} does not exist")
    if suffix == ".png":
        values = _read_png(p, key)
    elif suffix == ".npy":
        _check_npy_size(p, key)
        try:
            values = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{key}: cannot read {p} as a .npy array: {exc}") from None
    else:
        try:
            values = np.loadtxt(p, delimiter=",", ndmin=2, dtype=float)
        except ValueError as exc:
            raise ConfigError(
                f"{key}: {p} must be comma-separated numbers, one grid row a line: {exc}"
            ) from None
    values = np.asarray(values)
    if values.ndim != 2 or min(values.shape) < 1 or values.dtype.kind not in "biuf":
        raise ConfigError(
            f"{key}: {p} must hold a 2-D grid of numbers, got shape {values.shape} "
            f"of {values.dtype}"
        )
    values = values.astype(float)
    if not np.isfinite(values).all():
        raise ConfigError(f"{key}: {p} holds values that are not finite")
    return values


@dataclass(frozen=True, eq=False)
class RasterField:
    """``values (rows, cols)`` with row 0 at ``ymin``, spread over ``extent`` (pixel centres),
    times ``value_scale``; ``field(points (q, 2)) -> (q,)``, bilinear, 0 outside the extent."""

    values: np.ndarray
    extent: tuple[float, float, float, float]
    value_scale: float = 1.0
    _interp: RegularGridInterpolator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = np.array(self.values, dtype=float)
        if v.ndim != 2 or min(v.shape) < 1:
            raise ValueError(f"values: must be a 2-D grid, got shape {v.shape}")
        xmin, xmax, ymin, ymax = (float(e) for e in self.extent)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"extent: need xmin < xmax and ymin < ymax, got {self.extent}")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "extent", (xmin, xmax, ymin, ymax))
        rows, cols = v.shape
        xs = xmin + (np.arange(cols) + 0.5) * (xmax - xmin) / cols
        ys = ymin + (np.arange(rows) + 0.5) * (ymax - ymin) / rows
        # a single row or column is constant along its axis: repeat it for the interpolator
        if cols == 1:
            xs, v = np.array([xmin, xmax]), np.repeat(v, 2, axis=1)
        if rows == 1:
            ys, v = np.array([ymin, ymax]), np.repeat(v, 2, axis=0)
        interp = RegularGridInterpolator((ys, xs), v * float(self.value_scale), method="linear")
        object.__setattr__(self, "_interp", interp)

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """phi at ``points (q, 2)``, returns ``(q,)``; a static field ignores the time ``t``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        xmin, xmax, ymin, ymax = self.extent
        (ys, xs) = self._interp.grid
        inside = (pts[:, 0] >= xmin) & (pts[:, 0] <= xmax)
        inside &= (pts[:, 1] >= ymin) & (pts[:, 1] <= ymax)
        x = np.clip(pts[:, 0], xs[0], xs[-1])
        y = np.clip(pts[:, 1], ys[0], ys[-1])
        out = np.zeros(len(pts))
        if inside.any():
            out[inside] = self._interp(np.column_stack([y[inside], x[inside]]))
        return out
