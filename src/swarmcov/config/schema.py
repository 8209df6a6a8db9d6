"""The mission configuration schema: one frozen pydantic model per table of a scenario file.

Every key has a default (the paper's value); an unknown table or key is an error that names it
and lists the allowed ones. Stage names (``field.kind``, ``estimation.method``, ...) are checked
against :mod:`swarmcov.registry` when a configuration is validated, so a name registered by the
user is accepted. Errors are :class:`~swarmcov.errors.ConfigError` with one line
``section.key: <rule>, got <value>``.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import (
    BeforeValidator,
    Field,
    model_validator,
)

from .. import registry
from ..errors import ConfigError
from .rules import (
    Count,
    Natural,
    NonNegativeFloat,
    Point2,
    PositiveFloat,
    Rows2,
    Rows3Bumps,
    Rows3Obstacles,
    Rule,
    Text,
    _integral,
    fail,
    show,
)
from .stages import Params, Section, StageSection
from .world_schema import (  # noqa: F401  (Polygons: the type of world.polygons, shared)
    FIELD_KIND_KEYS,
    MAX_FIELD_WEIGHT,
    PATH_KEYS,
    FieldConfig,
    Polygons,
    WorldConfig,
)

__all__ = [
    "NOISE_FLOOR",
    "MAX_FIELD_WEIGHT",
    "DEFAULT_CONTROLLER",
    "Params",
    "Section",
    "WorldConfig",
    "FieldConfig",
    "FIELD_KIND_KEYS",
    "PATH_KEYS",
    "SensingConfig",
    "RobotsConfig",
    "EstimationConfig",
    "PartitionConfig",
    "DecisionConfig",
    "PlanningConfig",
    "ControllerConfig",
    "NavigationConfig",
    "MissionConfig",
    "MetricsConfig",
    "CommunicationConfig",
    "SHARING",
    "SECTIONS",
    "STRATEGY_NUMBERS",
]

NOISE_FLOOR = 1e-10
"""Smallest model noise variance, relative to the GP's prior variance 1. Robots measure the same
cells again and again (an exploiter stays at its centroid), so the kernel matrix of the
measurements is singular and only the noise keeps its Cholesky factor positive definite. With
a noise-free field, Scenario 1's factor fails at 1e-14 once it holds a few thousand
measurements (round-off then reaches the noise); 1e-10 leaves a margin of 10^4."""

DEFAULT_CONTROLLER = "prabowo2019"

#: ``estimation.sharing``: ``"central"``, one estimator fed by every robot at once (only with
#: ``communication.model = "perfect"``); ``"flooding"``, each robot its own estimator, the
#: measurements relayed over the radio's links (:mod:`swarmcov.communication`).
Sharing = Literal["central", "flooding"]
SHARING: tuple[str, ...] = get_args(Sharing)

#: The paper's strategy numbers (Algorithm 4) and the registered strategies they stand for:
#: ``mission.strategy`` takes either, and is stored as the number where there is one.
STRATEGY_NUMBERS: dict[int, str] = {1: "all_arrived", 2: "majority_arrived"}


# --------------------------------------------------------------------------- value types
def _strategy(value: Any) -> int | str:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, np.integer):
        value = int(value)
    if isinstance(value, int) and not isinstance(value, bool) and value in STRATEGY_NUMBERS:
        return value
    numbers = {name: number for number, name in STRATEGY_NUMBERS.items()}
    names = registry.available("strategy")
    if isinstance(value, str):
        if value in numbers:
            return numbers[value]
        if value in names:
            return value
    listed = ", ".join(str(n) for n in STRATEGY_NUMBERS)
    raise fail(f"must be {listed} or one of {', '.join(repr(n) for n in names)}, got {show(value)}")


Obstacles = Rows3Obstacles
Bumps = Rows3Bumps
Points2 = Rows2
NoiseVariance = Annotated[
    float,
    BeforeValidator(lambda v: v.item() if isinstance(v, np.generic) else v),
    Field(ge=NOISE_FLOOR, allow_inf_nan=False, strict=False),
    Rule(f"a finite number >= {NOISE_FLOOR:g} (the noise floor)"),
]
Strategy = Annotated[int | str, BeforeValidator(_strategy), Rule("a strategy")]
#: ``estimation.fit_points``: an integer >= 2 (a fit needs two points).
FitPoints = Annotated[
    int, BeforeValidator(_integral), Field(strict=True, ge=2), Rule("an integer >= 2")
]
GrowthFactor = Annotated[
    float,
    BeforeValidator(lambda v: v.item() if isinstance(v, np.generic) else v),
    Field(gt=1, allow_inf_nan=False, strict=False),
    Rule("a finite number > 1"),
]


# ------------------------------------------------------------------------------- sections
class SensingConfig(StageSection):
    """The sensor model: ``kind`` names the registered sensor (``"point"``: one sample at each
    robot; ``"footprint"``: every grid cell whose centre lies in a square of side ``size`` or,
    with ``shape = "disc"``, a disc of ``radius`` around each robot). Every sensor measures at
    the start of each iteration and, with ``every_steps = k > 0``, every ``k`` navigation
    steps (``mission.measure_every_steps`` is this key's former name)."""

    section: ClassVar[str] = "sensing"
    stage_kind: ClassVar[str] = "sensor"
    stage_key: ClassVar[str] = "kind"
    kind: str = "point"
    every_steps: Natural = 0
    shape: Literal["square", "disc"] = "square"
    size: PositiveFloat | None = None
    radius: PositiveFloat | None = None

    @model_validator(mode="after")
    def _window(self) -> SensingConfig:
        if self.kind == "footprint":
            need = "size" if self.shape == "square" else "radius"
            if getattr(self, need) is None:
                raise fail(f"required for a {self.shape} footprint (a length > 0)", need)
        return self


class RobotsConfig(StageSection):
    """Swarm size, body radius, clearance margin, start positions and dynamics.

    ``start = "pack"`` places ``count`` robots on a hexagonal lattice of pitch
    ``2 * (radius + clearance)`` nearest to ``center`` (default: the domain centre);
    ``start = "positions"`` takes ``positions`` as given; ``start = "file"`` reads them from
    ``positions_file`` (CoverageControl's ``.pos``, one ``x y`` a line, or CSV ``x,y`` with or
    without a header; a relative path in a scenario file is read against its folder) when the
    mission starts, and ``count`` must equal the number of positions in the file.

    ``dynamics`` names the registered robot dynamics (:mod:`swarmcov.robots`):
    ``"single_integrator"`` (the ideal point, the default), ``"double_integrator"`` (``a_max``)
    or ``"unicycle"`` (``omega_max``, ``lookahead``, ``heading``); its parameters are further
    keys of ``[robots]``.
    """

    section: ClassVar[str] = "robots"
    stage_kind: ClassVar[str] = "dynamics"
    stage_key: ClassVar[str] = "dynamics"
    count: Count = 8
    radius: PositiveFloat = 0.02
    clearance: NonNegativeFloat = 0.01
    start: Literal["pack", "positions", "file"] = "pack"
    center: Point2 | None = None
    positions: Points2 = ()
    positions_file: Text | None = None
    dynamics: str = "single_integrator"

    def table(self) -> dict[str, Any]:
        out = super().table()
        if out.get("dynamics") == "single_integrator":  # the default, written only when chosen
            del out["dynamics"]  # otherwise: the files of an ideal team stay as they were
        return out

    @model_validator(mode="after")
    def _start(self) -> RobotsConfig:
        pos = self.positions
        if self.start == "positions":
            if not pos:
                raise fail("required (a list of [x, y]) when start = 'positions'", "positions")
            if len(pos) != self.count:
                raise fail(
                    f"must equal the number of robots.positions ({len(pos)}), got {self.count}",
                    "count",
                )
        elif pos:
            raise fail(
                f"given with start = {self.start!r}; set robots.start = 'positions' to use "
                f"them, got {show(list(map(list, pos)))}",
                "positions",
            )
        if self.start == "file" and self.positions_file is None:
            raise fail("required (a path) when start = 'file'", "positions_file")
        if self.start != "file" and self.positions_file is not None:
            raise fail(
                f"given with start = {self.start!r}; set robots.start = 'file' to use it, "
                f"got {show(self.positions_file)}",
                "positions_file",
            )
        return self


class EstimationConfig(StageSection):
    """Gaussian Process: kernel ``gaussian`` exp(-d^2/scale) or ``exponential`` exp(-d/scale).

    ``noise_variance`` is the model's; when absent it equals ``field.noise_variance``.
    ``hyperparameters``: ``"fixed"`` (the default: ``scale`` and ``noise_variance`` as given)
    or ``"marginal_likelihood"`` (learned from the measurements, starting from them; refitted
    every ``refit_every`` iterations and whenever the measurements have grown ``refit_growth``
    times, on at most ``fit_points`` raw measurements or visited cells; docs/estimation.md).
    ``sharing`` (see :data:`SHARING`): how the robots share their measurements; unset, the
    default of the communication model (``"central"`` with ``perfect``, ``"flooding"`` with
    any other).

    ``temporal``: the prior in time of a field that moves (``cells`` and ``grid`` only;
    :mod:`swarmcov.estimation.temporal`): ``"none"`` (unset: a static field), ``"forgetting"``
    (a random walk of ``process_noise`` prior variance per second) or ``"ou"`` (correlation
    ``exp(-|t - t'| / time_scale)``); ``time_step`` (seconds, optional) rounds measurement
    times down to its multiples, one update per step instead of per distinct time.
    """

    section: ClassVar[str] = "estimation"
    stage_kind: ClassVar[str] = "estimator"
    stage_key: ClassVar[str] = "method"
    method: str = "exact"
    kernel: Literal["gaussian", "exponential"] = "gaussian"
    scale: PositiveFloat = 0.04
    noise_variance: NoiseVariance | None = None
    hyperparameters: Literal["fixed", "marginal_likelihood"] = "fixed"
    refit_every: Count = 10
    refit_growth: GrowthFactor = 2.0
    fit_points: FitPoints = 300
    temporal: Literal["none", "forgetting", "ou"] | None = None
    process_noise: PositiveFloat | None = None
    time_scale: PositiveFloat | None = None
    time_step: PositiveFloat | None = None
    sharing: Sharing | None = None

    @model_validator(mode="after")
    def _temporal(self) -> EstimationConfig:
        kind = self.temporal or "none"
        for key, wanted in (("process_noise", "forgetting"), ("time_scale", "ou")):
            value = getattr(self, key)
            if kind == wanted and value is None:
                raise fail(f"required (a number > 0) when temporal = {wanted!r}", key)
            if kind != wanted and value is not None:
                raise fail(
                    f"given with temporal = {kind!r}; it is read when temporal = {wanted!r}, "
                    f"got {show(value)}",
                    key,
                )
        if kind == "none" and self.time_step is not None:
            raise fail(
                f"given with temporal = 'none'; it is read with a time model, got "
                f"{show(self.time_step)}",
                "time_step",
            )
        if kind != "none" and self.hyperparameters != "fixed":
            raise fail(
                f"{kind!r} works with hyperparameters = 'fixed', got {self.hyperparameters!r}",
                "temporal",
            )
        if kind != "none" and self.method not in ("cells", "grid"):
            raise fail(
                f"{kind!r} works with estimation.method 'cells' or 'grid', got method "
                f"{self.method!r}",
                "temporal",
            )
        return self


class PartitionConfig(StageSection):
    """Voronoi generators (``centroids``: the previous centroids, as Algorithm 1; ``positions``),
    the cells (``cells``: ``euclidean``, the default and the paper's reading, each free cell to
    the nearest generator; ``geodesic``, to the generator nearest by path, so that cells do not
    reach across walls) and the distance for relocating unreachable centroids (``geodesic`` or
    ``euclidean``); ``method`` names the registered partition (``"voronoi"``)."""

    section: ClassVar[str] = "partition"
    stage_kind: ClassVar[str] = "partition"
    stage_key: ClassVar[str] = "method"
    generators: Literal["centroids", "positions"] = "centroids"
    distance: Literal["geodesic", "euclidean"] = "geodesic"
    method: str = "voronoi"
    cells: Literal["euclidean", "geodesic"] | None = None


class DecisionConfig(Section):
    """Explore with probability MV_i (``linear``, the paper) or MV_i^2 (``squared``).

    Read-only view of ``controller.probability`` (``Config.decision``); a ``[decision]`` table
    in a file is read into ``[controller]`` and never written back."""

    section: ClassVar[str] = "decision"
    probability: Literal["linear", "squared"] = "linear"


class PlanningConfig(StageSection):
    """The path planner: ``method`` names the registered planner (``"astar"``)."""

    section: ClassVar[str] = "planning"
    stage_kind: ClassVar[str] = "planner"
    stage_key: ClassVar[str] = "method"
    method: str = "astar"


class NavigationConfig(StageSection):
    """The navigation of every iteration (Section 4 of the paper): ``navigator`` names the
    registered navigator; the mission steers each robot along its route with the preferred
    velocity ``-k_prop (p - waypoint)`` clipped to ``v_max``, steps by ``dt`` until the strategy
    ends the iteration or ``timeout`` seconds have passed, and counts a robot within ``delta`` of
    its goal as arrived. ``unstick``: a robot short of its goal that has barely moved and lost
    sight of its waypoint gets a new route from where it stands, and a deadlock (every robot
    still) is broken by a few steps without the clearance margin between robots, never to
    obstacles (``Mission._reroute``); ``false``: the navigation of the paper, where such robots
    wait for the iteration's timeout.

    The navigator's own keys are the table's further keys: those of ``hrvo``, the default, are
    :class:`~swarmcov.navigation.hrvo.HRVOParams` (``w``, ``neighbor_distance``,
    ``max_neighbors``, ``obstacle_horizon_s``, ``robot_horizon_s``)."""

    section: ClassVar[str] = "navigation"
    stage_kind: ClassVar[str] = "navigator"
    stage_key: ClassVar[str] = "navigator"
    key_order: ClassVar[tuple[str, ...]] = (
        "navigator",
        "v_max",
        "k_prop",
        "w",
        "dt",
        "timeout",
        "delta",
        "neighbor_distance",
        "max_neighbors",
        "obstacle_horizon_s",
        "robot_horizon_s",
        "unstick",
    )
    navigator: str = "hrvo"
    v_max: PositiveFloat = 0.2
    k_prop: PositiveFloat = 3.0
    dt: PositiveFloat = 0.05
    timeout: PositiveFloat = 10.0
    delta: PositiveFloat = 0.01
    unstick: bool = True

    @model_validator(mode="after")
    def _timeout(self) -> NavigationConfig:
        if self.timeout < self.dt:
            raise fail(f"must be >= navigation.dt ({self.dt}), got {self.timeout}", "timeout")
        return self

    @property
    def steps_per_iteration(self) -> int:
        return max(1, int(round(self.timeout / self.dt)))


class MissionConfig(StageSection):
    """Algorithm 1: ``iterations`` (N_total), ``strategy`` 1 or 2 (Algorithm 4) or a registered
    strategy name, and the optional stop rules ``var_threshold`` (stop once the max posterior
    variance over reachable space is below) and ``time_limit_s`` (a time budget in simulated
    seconds: the mission ends as soon as its time reaches it, mid-iteration if need be, so
    that controllers can be compared at equal time).

    ``measure_every_steps`` is the former name of ``sensing.every_steps``: a file that sets it
    is read into ``[sensing]`` and it is never written back."""

    section: ClassVar[str] = "mission"
    stage_kind: ClassVar[str] = "strategy"
    stage_key: ClassVar[str] = "strategy"
    iterations: Count = 100
    strategy: Strategy = 1
    var_threshold: PositiveFloat | None = None
    time_limit_s: PositiveFloat | None = None

    @classmethod
    def entry_name(cls, value: Any) -> str | None:
        if isinstance(value, int) and not isinstance(value, bool):
            return STRATEGY_NUMBERS.get(value)
        return value if isinstance(value, str) else None

    @classmethod
    def check_stage_name(cls, value: Any) -> None:
        """(:data:`Strategy` checks the names and the numbers.)"""

    @property
    def strategy_name(self) -> str:
        """The registered name of the strategy in force (``1`` is ``"all_arrived"``)."""
        name = self.entry_name(self.strategy)
        return str(self.strategy) if name is None else name


# ----------------------------------------------------------------------------- controller
class ControllerConfig(StageSection):
    """The controller: ``name`` (registered, default ``"prabowo2019"``) and its parameters,
    written as further keys of the ``[controller]`` table and validated against the registry
    entry's ``params`` class; ``params`` holds them all, defaults filled in (read-only)."""

    section: ClassVar[str] = "controller"
    stage_kind: ClassVar[str] = "controller"
    stage_key: ClassVar[str] = "name"
    name: str = DEFAULT_CONTROLLER


class MetricsConfig(Section):
    """What is recorded beyond the per-iteration metrics: ``cost_every_steps = k > 0`` also
    records the true coverage cost (and its normalised value) every ``k`` navigation steps, in
    ``cost.csv``."""

    section: ClassVar[str] = "metrics"
    cost_every_steps: Natural = 0


class CommunicationConfig(StageSection):
    """The radio between the robots: ``model`` names the registered communication model
    (``"perfect"``, the default: every robot knows everything at once; ``"disk"``: links
    within ``range_m``, with ``loss_probability``, ``latency_steps``, ``bandwidth`` and
    ``blocked_by_obstacles``, see :class:`swarmcov.communication.DiskParams`). The table is
    written to a run's ``config.toml`` only when the model is not ``"perfect"``."""

    section: ClassVar[str] = "communication"
    stage_kind: ClassVar[str] = "communication"
    stage_key: ClassVar[str] = "model"
    model: str = "perfect"

    @property
    def is_default(self) -> bool:
        """Whether this is the default table (the perfect model, no parameters)."""
        return self.model == "perfect" and not self.params


SECTIONS: dict[str, type[Section]] = {
    "world": WorldConfig,
    "field": FieldConfig,
    "robots": RobotsConfig,
    "estimation": EstimationConfig,
    "partition": PartitionConfig,
    "navigation": NavigationConfig,
    "mission": MissionConfig,
    "sensing": SensingConfig,
    "planning": PlanningConfig,
    "controller": ControllerConfig,
    "metrics": MetricsConfig,
    "communication": CommunicationConfig,
}
"""The tables of a configuration, in the order they are written."""


def check_section_key(section: str, key: str, where: str) -> None:
    """Raise ConfigError unless ``key`` may be set in ``section``; in a table that chooses a
    stage, any other key may be a parameter of the stage, checked at validation instead."""
    cls = SECTIONS.get(section)
    if cls is None or issubclass(cls, StageSection):
        return
    if key not in cls.allowed_keys():
        allowed = ", ".join(sorted(cls.allowed_keys()))
        raise ConfigError(f"{where}: unknown key; allowed keys of [{section}]: {allowed}")
