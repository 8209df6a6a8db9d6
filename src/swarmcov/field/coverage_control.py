"""CoverageControl's world files and world map, so that swarmcov and CoverageControl see the
same world.

An environment file (``.env``; CoverageControl's ``WorldIDF::WriteDistributions``, called by
``CoverageSystem::WriteEnvironment``) is a stream of whitespace-separated records:

- ``CircularBND`` ``mx my sigma scale``;
- ``BND`` ``mx my sx sy rho scale``;
- ``Uniform`` ``n importance`` then ``n`` vertices ``x y``.

A positions file (``.pos``) holds one ``x y`` per robot. CoverageControl writes numbers with 19
significant digits; so does :func:`format_environment`, so a double survives the round trip.

The world map (:func:`world_map`) is CoverageControl's ``WorldIDF::GenerateMapCPU``: a
``map_size x map_size`` grid of cells of side ``resolution`` over ``[0, map_size *
resolution]^2``, indexed ``[i, j]`` with ``i`` the x index and ``j`` the y index (the transpose of
a swarmcov ``(ny, nx)`` grid). A cell's value is the mass of every BND over the cell square
(``scale / 4 * (erfc(a1) - erfc(a2)) * (erfc(b1) - erfc(b2))``, the difference of four
quarter-plane integrals), counting only the BNDs whose standardised distance from the cell's
midpoint is at most ``truncation``, plus the largest importance of the polygons that strictly
contain the midpoint; the map is then multiplied by ``norm / max`` (by ``norm`` when the max is
below 1e-10; left as it is when that factor is not above 1e-5). See ``docs/fields.md`` for what
CoverageControl does with ``sy`` and ``rho``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.special import erfc

from ..errors import ConfigError

__all__ = [
    "BND_COLUMNS",
    "MAP_BYTES_PER_CELL",
    "VARIANTS",
    "Polygon",
    "Environment",
    "CoverageControlField",
    "parse_environment",
    "read_environment",
    "format_environment",
    "parse_positions",
    "read_positions",
    "format_positions",
    "environment_from_bumps",
    "environment_from_components",
    "world_map",
]

BND_COLUMNS = ("mx", "my", "sx", "sy", "rho", "scale")
"""The columns of :attr:`Environment.bnds`."""

VARIANTS = ("cpu", "cuda")
"""How CoverageControl's map generation treats a BND: ``cpu`` (``GenerateMapCPU``, the path of
a build or machine without CUDA) standardises both axes by ``sx``; ``cuda`` (the
``generate_world_map`` kernel) by ``sx`` and ``sy``. Both ignore ``rho``."""

_EPS = 1e-10  # CoverageControl's kEps
#: Memory a cell of the world map takes while it is made, at most: the map, the polygons' map
#: and a temporary (float64).
MAP_BYTES_PER_CELL = 24
_MIN_FACTOR = 1e-5  # below it the map is left unnormalised ("parity with CUDA code")
_DIGITS = 19  # CoverageControl's kMaxPrecision: std::numeric_limits<long double>::digits10 + 1


@dataclass(frozen=True, eq=False)
class Polygon:
    """A ``Uniform`` feature: ``vertices (v, 2)`` and its ``importance``."""

    vertices: np.ndarray
    importance: float

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=float).reshape(-1, 2)
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "importance", float(self.importance))


@dataclass(frozen=True, eq=False)
class Environment:
    """A CoverageControl world: ``bnds (k, 6)`` of :data:`BND_COLUMNS` and ``polygons``."""

    bnds: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    polygons: tuple[Polygon, ...] = ()

    def __post_init__(self) -> None:
        b = np.array(self.bnds, dtype=float).reshape(-1, 6)
        b.setflags(write=False)
        object.__setattr__(self, "bnds", b)
        object.__setattr__(self, "polygons", tuple(self.polygons))


# --------------------------------------------------------------------------------- format
def _numbers(tokens: list[str], pos: int, count: int, what: str, source: str) -> list[float]:
    if pos + count > len(tokens):
        raise ConfigError(
            f"{source}: {what} needs {count} numbers, the file ends after {len(tokens) - pos}"
        )
    out = []
    for t in tokens[pos : pos + count]:
        try:
            v = float(t)
        except ValueError:
            raise ConfigError(f"{source}: {what}: {t!r} is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{source}: {what}: {t!r} is not finite")
        out.append(v)
    return out


def parse_environment(text: str, source: str = "<string>") -> Environment:
    """Read environment-file text (records ``CircularBND``, ``BND``, ``Uniform``); a malformed
    record raises a one-line ConfigError naming ``source``."""
    tokens = text.split()
    bnds: list[list[float]] = []
    polygons: list[Polygon] = []
    pos = 0
    while pos < len(tokens):
        kind = tokens[pos]
        what = f"record {len(bnds) + len(polygons) + 1} ({kind})"
        pos += 1
        if kind == "CircularBND":
            mx, my, s, scale = _numbers(tokens, pos, 4, what, source)
            pos += 4
            row = [mx, my, s, s, 0.0, scale]
        elif kind == "BND":
            row = _numbers(tokens, pos, 6, what, source)
            pos += 6
        elif kind == "Uniform":
            n, importance = _numbers(tokens, pos, 2, what, source)
            pos += 2
            if not n.is_integer() or n < 3:
                raise ConfigError(
                    f"{source}: {what}: the vertex count must be an integer >= 3, "
                    f"got {tokens[pos - 2]!r}"
                )
            xy = _numbers(tokens, pos, 2 * int(n), what, source)
            pos += 2 * int(n)
            polygons.append(Polygon(np.reshape(xy, (-1, 2)), importance))
            continue
        else:
            raise ConfigError(
                f"{source}: {what}: unknown feature type {kind!r}; "
                "expected CircularBND, BND or Uniform"
            )
        if row[2] <= 0 or row[3] <= 0:
            raise ConfigError(f"{source}: {what}: sigma must be > 0, got {row[2:4]}")
        if abs(row[4]) >= 1:
            raise ConfigError(f"{source}: {what}: rho must satisfy |rho| < 1, got {row[4]}")
        bnds.append(row)
    return Environment(np.array(bnds).reshape(-1, 6), tuple(polygons))


def read_environment(path: str | Path, key: str = "field.file") -> Environment:
    """Read a CoverageControl environment file; errors name ``key`` and the file."""
    from ..config import check_regular_file, read_text

    p = check_regular_file(path, "CoverageControl environment file", key)
    if not p.is_file():
        raise ConfigError(f"{key}: file {p} does not exist")
    return parse_environment(read_text(p, "CoverageControl environment file"), source=str(p))


def _g(value: float) -> str:
    return f"{value:.{_DIGITS}g}"


def format_environment(env: Environment) -> str:
    """The text CoverageControl's ``WriteDistributions`` writes for ``env``: a BND with
    ``sx == sy`` as ``CircularBND`` (its ``rho`` dropped, as CoverageControl does), others as
    ``BND``, then the polygons."""
    lines: list[str] = []
    for mx, my, sx, sy, rho, scale in env.bnds:
        if sx == sy:
            lines += ["CircularBND", " ".join(_g(v) for v in (mx, my, sx, scale))]
        else:
            lines += ["BND", " ".join(_g(v) for v in (mx, my, sx, sy, rho, scale))]
    for poly in env.polygons:
        lines += ["Uniform", f"{len(poly.vertices)} {_g(poly.importance)}"]
        lines += [f"{_g(x)} {_g(y)}" for x, y in poly.vertices]
    return "".join(line + "\n" for line in lines)


def parse_positions(text: str, source: str = "<string>") -> np.ndarray:
    """Robot positions ``(n, 2)`` from CoverageControl's ``.pos`` text (``x y`` a line) or CSV
    (``x,y`` a line, with or without a header line); blank lines are skipped."""
    rows: list[tuple[float, float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.replace(",", " ").split()
        if not parts:
            continue
        try:
            values = [float(p) for p in parts]
        except ValueError:
            if not rows and "," in line:  # a CSV header
                continue
            raise ConfigError(
                f"{source}: line {number}: expected two numbers x y, got {line.strip()!r}"
            ) from None
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise ConfigError(
                f"{source}: line {number}: expected two finite numbers x y, got {line.strip()!r}"
            )
        rows.append((values[0], values[1]))
    if not rows:
        raise ConfigError(f"{source}: holds no positions")
    return np.array(rows, dtype=float)


def read_positions(path: str | Path, key: str = "robots.positions_file") -> np.ndarray:
    """Read a positions file (``.pos`` or CSV) into ``(n, 2)``; errors name ``key``."""
    from ..config import check_regular_file, read_text

    p = check_regular_file(path, "positions file", key)
    if not p.is_file():
        raise ConfigError(f"{key}: file {p} does not exist")
    return parse_positions(read_text(p, "positions file"), source=str(p))


def format_positions(positions: np.ndarray) -> str:
    """``.pos`` text for ``positions (n, 2)``: ``x y`` a line, 19 significant digits."""
    pts = np.asarray(positions, dtype=float).reshape(-1, 2)
    return "".join(f"{_g(x)} {_g(y)}\n" for x, y in pts)


# ---------------------------------------------------------------------------- conversions
def environment_from_bumps(bumps: np.ndarray, scale: float) -> Environment:
    """The paper's bumps ``(k, 3)`` of ``(x, y, w)``, ``w exp(-|p - m|^2 / scale)``, as
    CircularBNDs: ``sigma^2 = scale / 2`` and mass ``w * 2 pi sigma^2 = w pi scale``."""
    b = np.asarray(bumps, dtype=float).reshape(-1, 3)
    sigma = math.sqrt(scale / 2.0)
    mass = b[:, 2] * 2.0 * math.pi * sigma * sigma
    n = len(b)
    return Environment(
        np.column_stack([b[:, 0], b[:, 1], np.full(n, sigma), np.full(n, sigma), np.zeros(n), mass])
    )


def environment_from_components(components: np.ndarray) -> Environment:
    """Mixture components ``(k, 6)`` of ``(mx, my, sx, sy, rho, weight)`` as BNDs (the weight
    is the BND's scale: both are the component's mass)."""
    return Environment(np.asarray(components, dtype=float).reshape(-1, 6))


# ------------------------------------------------------------------------------ world map
def _box(centre: float, half: float, res: float, size: int) -> tuple[int, int]:
    lo = max(0, int(math.floor((centre - half) / res)) - 1)
    hi = min(size, int(math.ceil((centre + half) / res)) + 1)
    return lo, max(lo, hi)


def _bnd_masses(
    env: Environment, size: int, res: float, trunc: float, variant: str, out: np.ndarray
) -> None:
    edges = np.arange(size + 1) * res
    for mx, my, sx, sy, _rho, scale in env.bnds:
        sy_used = sx if variant == "cpu" else sy
        i0, i1 = _box(mx, trunc * sx, res, size)
        j0, j1 = _box(my, trunc * sy_used, res, size)
        if i1 <= i0 or j1 <= j0:
            continue
        ex = erfc((edges[i0 : i1 + 1] - mx) / (sx * math.sqrt(2.0)))
        ey = erfc((edges[j0 : j1 + 1] - my) / (sy_used * math.sqrt(2.0)))
        mass = (scale / 4.0) * np.outer(ex[:-1] - ex[1:], ey[:-1] - ey[1:])
        u = ((edges[i0:i1] + 0.5 * res) - mx) / sx
        v = ((edges[j0:j1] + 0.5 * res) - my) / sy_used
        keep = u[:, None] ** 2 + v[None, :] ** 2 <= trunc * trunc
        out[i0:i1, j0:j1] += np.where(keep, mass, 0.0)


def _polygon_importance(env: Environment, size: int, res: float) -> np.ndarray:
    from matplotlib.path import Path as MplPath

    best = np.zeros((size, size))
    for poly in env.polygons:
        v = poly.vertices
        i0, i1 = _box(
            0.5 * (v[:, 0].min() + v[:, 0].max()), 0.5 * (v[:, 0].max() - v[:, 0].min()), res, size
        )
        j0, j1 = _box(
            0.5 * (v[:, 1].min() + v[:, 1].max()), 0.5 * (v[:, 1].max() - v[:, 1].min()), res, size
        )
        if i1 <= i0 or j1 <= j0:
            continue
        xc = (np.arange(i0, i1) + 0.5) * res
        yc = (np.arange(j0, j1) + 0.5) * res
        gx, gy = np.meshgrid(xc, yc, indexing="ij")
        inside = MplPath(v).contains_points(np.column_stack([gx.ravel(), gy.ravel()]))
        inside = inside.reshape(gx.shape)
        block = best[i0:i1, j0:j1]
        block[inside] = np.maximum(block[inside], poly.importance)
    return best


def world_map(
    env: Environment,
    map_size: int = 1024,
    resolution: float = 1.0,
    truncation: float = 2.0,
    norm: float = 1.0,
    variant: str = "cpu",
) -> np.ndarray:
    """CoverageControl's normalised world map of ``env``, ``(map_size, map_size)`` indexed
    ``[x index, y index]`` (see the module docstring); CoverageControl's parameters
    ``pWorldMapSize``, ``pResolution``, ``pTruncationBND`` and ``pNorm``, defaults theirs."""
    if variant not in VARIANTS:
        raise ValueError(f"variant: must be one of {VARIANTS}, got {variant!r}")
    size, res = int(map_size), float(resolution)
    out = np.zeros((size, size))
    _bnd_masses(env, size, res, float(truncation), variant, out)
    if env.polygons:
        out += _polygon_importance(env, size, res)
    top = max(float(out.max()), 0.0)
    factor = float(norm) if top < _EPS else float(norm) / top
    if factor > _MIN_FACTOR:
        out *= factor
    return out


@dataclass(frozen=True, eq=False)
class CoverageControlField:
    """A CoverageControl world map as a field: ``field(points (q, 2)) -> (q,)`` is the value of
    the map cell holding each point (cell ``[i, j]`` covers ``[i, i + 1) * resolution`` in x
    and ``[j, j + 1) * resolution`` in y; the map's far edges belong to its last cells), 0
    outside ``[0, map_size * resolution]^2``."""

    map: np.ndarray
    resolution: float = 1.0
    environment: Environment | None = None

    def __post_init__(self) -> None:
        m = np.array(self.map, dtype=float)
        if m.ndim != 2 or m.shape[0] != m.shape[1]:
            raise ValueError(f"map: must be a square grid, got shape {m.shape}")
        m.setflags(write=False)
        object.__setattr__(self, "map", m)

    @classmethod
    def from_environment(
        cls,
        env: Environment,
        map_size: int = 1024,
        resolution: float = 1.0,
        truncation: float = 2.0,
        norm: float = 1.0,
        variant: str = "cpu",
    ) -> CoverageControlField:
        """The field of ``env`` with CoverageControl's map parameters (see :func:`world_map`)."""
        m = world_map(env, map_size, resolution, truncation, norm, variant)
        return cls(m, resolution, env)

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """phi at ``points (q, 2)``, returns ``(q,)``; a static field ignores the time ``t``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        size = self.map.shape[0]
        extent = size * self.resolution
        inside = np.all((pts >= 0.0) & (pts <= extent), axis=1)
        idx = np.clip(np.floor(pts / self.resolution).astype(np.intp), 0, size - 1)
        return np.where(inside, self.map[idx[:, 0], idx[:, 1]], 0.0)
