"""Schema of a navigation run (``swarmcov navigate``): the ``[robots]``, ``[navigation]`` and
``[world]`` tables of a navigation file, on the configuration's schema library.

:func:`validate_navigation` checks a nested table (from a file or from
:class:`~swarmcov.navigation.simulate.NavigationSpec`'s arguments) and returns it with values
normalised; errors are one-line :class:`~swarmcov.errors.ConfigError` naming the key path.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..config.rules import (
    Count,
    Domain,
    Natural,
    NonNegativeFloat,
    PositiveFloat,
    Rows2,
    Rows3Obstacles,
    fail,
    to_config_error,
)
from ..config.schema import Polygons, Section
from ..errors import ConfigError
from ..world.shapes import parse_polygons

__all__ = ["PREFERRED_RULES", "NavigationFile", "validate_navigation"]

#: A robot's preferred velocity: ``constant`` (speed ``v_pref`` toward its goal) or
#: ``proportional`` (``-k_prop (p - goal)``, clipped).
PreferredRule = Literal["constant", "proportional"]
PREFERRED_RULES: tuple[str, ...] = get_args(PreferredRule)


class RobotsTable(Section):
    section: ClassVar[str] = "robots"
    starts: Rows2
    goals: Rows2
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
    max_neighbors: Natural | None = None
    goal_radius: PositiveFloat = 1.5
    max_steps: Count = 1000
    preferred: PreferredRule = "constant"
    k_prop: PositiveFloat = 3.0
    w: NonNegativeFloat = 1.0
    time_horizon: PositiveFloat | None = None
    time_horizon_obstacles: PositiveFloat | None = None
    unstick: bool = True


class WorldTable(Section):
    section: ClassVar[str] = "world"
    domain: Domain | None = None
    obstacles: Rows3Obstacles = ()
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
