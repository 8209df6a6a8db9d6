"""Schema of a navigation run (``swarmcov navigate``): the ``[robots]``, ``[navigation]`` and
``[world]`` tables of a navigation file, on the configuration's schema library.

:func:`validate_navigation` checks a nested table (from a file or from
:class:`~swarmcov.navigation.simulate.NavigationSpec`'s arguments) and returns it with values
normalised; errors are one-line :class:`~swarmcov.errors.ConfigError` naming the key path.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..config.rules import (
    NonNegativeFloat,
    PositiveFloat,
    choice,
    fail,
    integer,
    point,
    rows,
    to_config_error,
)
from ..config.schema import Polygons, Section
from ..errors import ConfigError
from ..world.shapes import parse_polygons

__all__ = ["PREFERRED_RULES", "NavigationFile", "validate_navigation"]

PREFERRED_RULES = ("constant", "proportional")


class RobotsTable(Section):
    section: ClassVar[str] = "robots"
    starts: rows(2, "[x, y]")  # type: ignore[valid-type]
    goals: rows(2, "[x, y]")  # type: ignore[valid-type]
    radius: PositiveFloat = 1.5
    clearance: NonNegativeFloat = 0.0
    v_pref: PositiveFloat = 1.0
    v_max: PositiveFloat = 2.0

    @model_validator(mode="after")
    def _shapes(self) -> RobotsTable:
        if not self.starts:
            raise fail("must be a non-empty list of [x, y]", "starts")
        if len(self.goals) != len(self.starts):
            raise fail(
                f"must have one [x, y] per start ({len(self.starts)}), got {len(self.goals)}",
                "goals",
            )
        if self.v_pref > self.v_max:
            raise fail(f"must not exceed v_max = {self.v_max}, got {self.v_pref}", "v_pref")
        return self


class NavigationTable(Section):
    section: ClassVar[str] = "navigation"
    dt: PositiveFloat = 0.25
    neighbor_distance: PositiveFloat | None = None
    max_neighbors: integer(0) | None = None  # type: ignore[valid-type]
    goal_radius: PositiveFloat = 1.5
    max_steps: integer(1) = 1000  # type: ignore[valid-type]
    preferred: choice(*PREFERRED_RULES) = "constant"  # type: ignore[valid-type]
    k_prop: PositiveFloat = 3.0
    w: NonNegativeFloat = 1.0
    time_horizon: PositiveFloat | None = None
    time_horizon_obstacles: PositiveFloat | None = None
    unstick: bool = True


class WorldTable(Section):
    section: ClassVar[str] = "world"
    domain: point(4, "[xmin, xmax, ymin, ymax]") | None = None  # type: ignore[valid-type]
    obstacles: rows(3, "[x, y, radius]") = ()  # type: ignore[valid-type]
    polygons: Polygons = ()

    @model_validator(mode="after")
    def _geometry(self) -> WorldTable:
        for k, (_, _, r) in enumerate(self.obstacles):
            if r <= 0:
                raise fail(f"radius must be > 0, got {r}", f"obstacles[{k}]")
        try:
            parse_polygons(self.polygons)
        except ConfigError as exc:
            raise fail(str(exc), full=True) from None
        if self.domain is not None:
            xmin, xmax, ymin, ymax = self.domain
            if not (xmax > xmin and ymax > ymin):
                raise fail(f"need xmin < xmax and ymin < ymax, got {list(self.domain)}", "domain")
        return self


class NavigationFile(BaseModel):
    """A navigation file: ``[robots]`` (``starts`` and ``goals`` required), ``[navigation]``,
    ``[world]``."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    robots: RobotsTable
    navigation: NavigationTable = Field(default_factory=NavigationTable)
    world: WorldTable = Field(default_factory=WorldTable)

    @classmethod
    def allowed_keys(cls) -> tuple[str, ...]:
        return tuple(cls.model_fields)

    @model_validator(mode="after")
    def _fits(self) -> NavigationFile:
        dom, r = self.world.domain, self.robots.radius
        if dom is not None and not (dom[1] - dom[0] > 2 * r and dom[3] - dom[2] > 2 * r):
            raise fail(
                f"must be wider and taller than a robot (2 * radius = {2 * r}), got {list(dom)}",
                "world.domain",
            )
        return self


def validate_navigation(data: Any) -> dict[str, dict[str, Any]]:
    """``data`` (nested tables) validated: ``{"robots": {...}, "navigation": {...},
    "world": {...}}`` with every key, defaults filled in, points as tuples of floats."""
    if not isinstance(data, dict):
        raise ConfigError(f"navigation: must be a table of tables, got {type(data).__name__}")
    if "robots" not in data:
        raise ConfigError("robots.starts: required (a list of [x, y]; and robots.goals)")
    try:
        spec = NavigationFile(**data)
    except ValidationError as exc:
        raise to_config_error(exc, NavigationFile) from None
    return {name: dict(getattr(spec, name)) for name in ("robots", "navigation", "world")}
