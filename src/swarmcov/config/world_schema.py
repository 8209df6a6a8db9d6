"""The configuration tables of the world and its field: ``[world]`` (domain, grid, obstacles of
every kind) and ``[field]`` (the true sensory function and its kind's keys)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import (
    BeforeValidator,
    model_validator,
)

from ..errors import ConfigError
from .rules import (
    Count,
    Domain,
    NonNegativeFloat,
    PositiveFloat,
    Rows3Bumps,
    Rows3Obstacles,
    Rows4Rectangles,
    Rows5Walls,
    Rule,
    Text,
    fail,
    show,
)
from .stages import Section, StageSection

__all__ = ["FIELD_KIND_KEYS", "MAX_FIELD_WEIGHT", "PATH_KEYS", "FieldConfig", "WorldConfig"]

Obstacles = Rows3Obstacles
Bumps = Rows3Bumps

MAX_FIELD_WEIGHT = 1e12
"""Largest ``|weight|`` of a field bump: the truth grid, the measurements and the posterior mean
(up to ``|weight| / sqrt(NOISE_FLOOR)``) then stay far from floating-point overflow."""


def _polygons(value: Any) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """Polygons as tuples of ``(x, y)`` vertices (at least 3 finite vertices each)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ValueError("not a list")
    out = []
    for poly in value:
        if isinstance(poly, np.ndarray):
            poly = poly.tolist()
        if not isinstance(poly, (list, tuple)) or len(poly) < 3:
            raise ValueError("not a polygon")
        verts = []
        for v in poly:
            if isinstance(v, np.ndarray):
                v = v.tolist()
            ok = isinstance(v, (list, tuple)) and len(v) == 2
            ok = ok and all(
                isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in v
            )
            if not ok:
                raise ValueError("not a vertex")
            if not all(np.isfinite(x) for x in v):
                raise fail(f"vertices must be finite, got {show(v)}")
            verts.append((float(v[0]), float(v[1])))
        out.append(tuple(verts))
    return tuple(out)


Polygons = Annotated[
    tuple[tuple[tuple[float, ...], ...], ...],
    BeforeValidator(_polygons),
    Rule("a list of polygons, each a list of at least 3 [x, y] vertices in order"),
]
Rectangles = Rows4Rectangles
Walls = Rows5Walls


class WorldConfig(Section):
    """Domain ``[xmin, xmax, ymin, ymax]``, grid spacing and obstacles: circles ``[x, y, r]``,
    ``polygons`` (lists of ``[x, y]`` vertices in order), ``rectangles`` ``[xmin, ymin, xmax,
    ymax]``, thick ``walls`` ``[x0, y0, x1, y1, width]`` and an occupancy-grid ``map`` (a ROS
    ``map_server`` YAML file; a relative path in a scenario file is read against its folder).
    With a map and no domain, the domain is the map's extent. See ``docs/worlds.md``."""

    section: ClassVar[str] = "world"
    domain: Domain = (0.0, 1.0, 0.0, 1.0)
    spacing: PositiveFloat = 0.02
    obstacles: Obstacles = ()
    polygons: Polygons | None = None
    rectangles: Rectangles | None = None
    walls: Walls | None = None
    map: Text | None = None

    @model_validator(mode="before")
    @classmethod
    def _map_domain(cls, data: Any) -> Any:
        """A map without a domain: the domain is the map's extent."""
        if isinstance(data, Mapping) and isinstance(data.get("map"), str):
            if data.get("domain") is None:
                from ..world.occupancy import read_map

                try:
                    extent = read_map(data["map"]).extent
                except ConfigError as exc:
                    raise fail(str(exc), full=True) from None
                data = {**data, "domain": list(extent)}
        return data


def _component(k: int, value: Any) -> tuple[float, ...]:
    """One mixture component ``{mean, sigma, rho, weight}`` as ``(mx, my, sx, sy, rho, w)``."""
    at = f"field.components[{k}]"
    if isinstance(value, (list, tuple)) and len(value) == 6:  # a row, as stored
        value = {"mean": value[:2], "sigma": value[2:4], "rho": value[4], "weight": value[5]}
    if not isinstance(value, Mapping):
        raise fail(
            f"{at}: must be a table {{mean, sigma, rho, weight}}, got {show(value)}", full=True
        )
    unknown = sorted(set(value) - {"mean", "sigma", "rho", "weight"})
    if unknown:
        raise fail(
            f"{at}.{unknown[0]}: unknown key; allowed keys: mean, rho, sigma, weight", full=True
        )

    def numbers(key: str, count: tuple[int, ...]) -> list[float]:
        v = value[key]
        v = list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
        ok = len(v) in count and all(
            isinstance(x, (int, float, np.number)) and not isinstance(x, bool) and np.isfinite(x)
            for x in v
        )
        if not ok:
            what = "a finite number or [sx, sy]" if count == (1, 2) else "[x, y]"
            raise fail(f"{at}.{key}: must be {what}, got {show(value[key])}", full=True)
        return [float(x) for x in v]

    if "mean" not in value or "sigma" not in value:
        raise fail(f"{at}.{'mean' if 'mean' not in value else 'sigma'}: required", full=True)
    mx, my = numbers("mean", (2,))
    sigma = numbers("sigma", (1, 2))
    sx, sy = (sigma[0], sigma[0]) if len(sigma) == 1 else sigma
    if sx <= 0 or sy <= 0:
        raise fail(f"{at}.sigma: must be > 0, got {show(value['sigma'])}", full=True)
    rho = numbers("rho", (1,))[0] if "rho" in value else 0.0
    if abs(rho) >= 1:
        raise fail(f"{at}.rho: must satisfy -1 < rho < 1, got {show(value['rho'])}", full=True)
    w = numbers("weight", (1,))[0] if "weight" in value else 1.0
    if abs(w) > MAX_FIELD_WEIGHT:
        raise fail(
            f"{at}.weight: must satisfy |weight| <= {MAX_FIELD_WEIGHT:g} (a finite "
            f"field), got {w!r}",
            full=True,
        )
    return (mx, my, sx, sy, rho, w)


def _components(value: Any) -> tuple[tuple[float, ...], ...]:
    if isinstance(value, Mapping) or not isinstance(value, (list, tuple)):
        raise fail(
            f"field.components: must be a list of tables {{mean, sigma, rho, weight}}, "
            f"got {show(value)}",
            full=True,
        )
    return tuple(_component(k, v) for k, v in enumerate(value))


Components = Annotated[
    tuple[tuple[float, ...], ...],
    BeforeValidator(_components),
    Rule("a list of tables {mean, sigma, rho, weight}"),
]

#: The keys that name files: a relative path in a scenario file is read against the file's
#: folder (:func:`swarmcov.config.read_toml` stores it absolute).
PATH_KEYS: tuple[tuple[str, str], ...] = (
    ("field", "file"),
    ("robots", "positions_file"),
    ("world", "map"),
)

#: The keys each built-in field kind reads (other built-in kinds' keys are refused).
FIELD_KIND_KEYS: dict[str, tuple[str, ...]] = {
    "bumps": ("bumps", "scale"),
    "gaussian_mixture": ("components",),
    "raster": ("file", "extent", "value_scale"),
    "terrain": ("extent", "value_scale"),
    "coverage_control": ("file", "resolution", "map_size", "truncation", "norm", "variant"),
    "drifting": ("extent",),  # and its own keys (swarmcov.field.drifting.DriftingParams)
    "plume": (),  # its own keys only (swarmcov.field.plume.PlumeParams)
}
_FIELD_REQUIRED = {"gaussian_mixture": "components", "raster": "file", "coverage_control": "file"}


class FieldConfig(StageSection):
    """True sensory function; ``kind`` names the registered field: ``"bumps"`` (a sum of
    weighted bumps ``w * exp(-|x - m|^2 / scale)``), ``"gaussian_mixture"`` (``components``),
    ``"raster"`` (a grid ``file`` over ``extent``, times ``value_scale``) or
    ``"coverage_control"`` (a CoverageControl environment ``file`` with its map parameters
    ``resolution``, ``map_size``, ``truncation``, ``norm``, ``variant``). See
    ``docs/fields.md``; relative paths in a scenario file are read against its folder."""

    section: ClassVar[str] = "field"
    stage_kind: ClassVar[str] = "field"
    stage_key: ClassVar[str] = "kind"
    bumps: Bumps = ()
    scale: PositiveFloat = 0.04
    noise_variance: NonNegativeFloat = 0.01
    kind: str = "bumps"
    components: Components | None = None
    file: Text | None = None
    extent: Domain | None = None
    value_scale: PositiveFloat | None = None
    resolution: PositiveFloat | None = None
    map_size: Count | None = None
    truncation: PositiveFloat | None = None
    norm: PositiveFloat | None = None
    variant: Literal["cpu", "cuda"] | None = None

    @model_validator(mode="after")
    def _finite_field(self) -> FieldConfig:
        for k, (_, _, w) in enumerate(self.bumps):
            if abs(w) > MAX_FIELD_WEIGHT:
                raise fail(
                    f"weight must satisfy |weight| <= {MAX_FIELD_WEIGHT:g} (a finite field), "
                    f"got {w!r}",
                    key=f"bumps[{k}]",
                )
        return self

    @model_validator(mode="after")
    def _kind_keys(self) -> FieldConfig:
        if self.kind not in FIELD_KIND_KEYS:
            return self  # a registered field of the user's reads what it needs
        mine = FIELD_KIND_KEYS[self.kind]
        for keys in FIELD_KIND_KEYS.values():
            for key in keys:
                value = getattr(self, key)
                if key not in mine and key != "scale" and value not in (None, ()):
                    reads = ", ".join((*mine, *self.params)) or "no other key"
                    raise fail(
                        f"not read by kind = {self.kind!r} (it reads "
                        f"{reads}), got {show(self.table().get(key))}",
                        key,
                    )
        need = _FIELD_REQUIRED.get(self.kind)
        if need is not None and getattr(self, need) is None:
            raise fail(f"required when kind = {self.kind!r}", need)
        if self.extent is not None:
            xmin, xmax, ymin, ymax = self.extent
            if not (xmax > xmin and ymax > ymin):
                raise fail(f"need xmin < xmax and ymin < ymax, got {list(self.extent)}", "extent")
        return self

    def table(self) -> dict[str, Any]:
        """The keys with a value; ``components`` as tables ``{mean, sigma, rho, weight}``."""
        out = super().table()
        if self.components is not None:
            out["components"] = [
                {"mean": [mx, my], "sigma": sx if sx == sy else [sx, sy], "rho": rho, "weight": w}
                for mx, my, sx, sy, rho, w in self.components
            ]
        return out
