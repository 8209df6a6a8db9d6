"""The built-in stages, registered in :mod:`swarmcov.registry` the first time it is used.

Every factory takes the mission's resolved configuration and world (and, for some kinds, the
stages built before it) and returns a ready stage; see :data:`swarmcov.registry.KINDS`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .field import factories as fields
from .registry import register

__all__ = ["BUILTINS"]


def _bumps(config: Any, world: Any) -> Any:
    from .field import SensoryField

    return SensoryField(np.asarray(config.field.bumps).reshape(-1, 3), config.field.scale)


def _terrain(config: Any, world: Any) -> Any:
    from .field.terrain import terrain_field

    return terrain_field(config, world)


def _point_sensor(config: Any, world: Any, field: Any) -> Any:
    from .sensing import PointSensor

    return PointSensor(field, config.field.noise_variance)


def _footprint_sensor(config: Any, world: Any, field: Any) -> Any:
    from .sensing import FootprintSensor

    sc = config.sensing
    return FootprintSensor(
        world,
        field,
        config.field.noise_variance,
        shape=sc.shape,
        size=sc.size,
        radius=sc.radius,
    )


def _fitted(config: Any, make: Any) -> Any:
    """``make(scale, noise_variance)``'s estimator with the configuration's scale and noise, or,
    with ``estimation.hyperparameters = "marginal_likelihood"``, wrapped in the estimator that
    learns them (:class:`~swarmcov.estimation.hyper.FittedGaussianProcess`)."""
    e = config.estimation
    if e.hyperparameters == "fixed":
        return make(e.scale, config.model_noise_variance)
    from .estimation.hyper import FitSettings, FittedGaussianProcess

    settings = FitSettings(
        refit_every=e.refit_every, refit_growth=e.refit_growth, max_points=e.fit_points
    )
    return FittedGaussianProcess(make, e.kernel, e.scale, config.model_noise_variance, settings)


def _estimator(cls_name: str):
    def factory(config: Any, world: Any) -> Any:
        from . import estimation
        from .estimation.temporal import temporal_estimator

        method = {"CellGaussianProcess": "cells"}.get(cls_name, cls_name)
        timed = temporal_estimator(config, method)  # estimation.temporal, when set
        if timed is not None:
            return timed
        kernel = config.estimation.kernel
        cls = getattr(estimation, cls_name)

        def make(scale: float, noise_variance: float) -> Any:
            return cls(kernel=kernel, scale=scale, noise_variance=noise_variance)

        return _fitted(config, make)

    return factory


def _grid_estimator(config: Any, world: Any) -> Any:
    """The grid estimator with ``estimation.tol`` and ``variance_tol`` when the configuration names
    them, else its
    default."""
    from .estimation.information import GridGaussianProcess, GridParams
    from .estimation.temporal import temporal_estimator

    timed = temporal_estimator(config, "grid")  # estimation.temporal, when set
    if timed is not None:
        return timed
    e = config.estimation
    params = dict(e.params) if e.method == "grid" else {}

    def make(scale: float, noise_variance: float) -> Any:
        return GridGaussianProcess(
            kernel=e.kernel,
            scale=scale,
            noise_variance=noise_variance,
            tol=params.get("tol", GridParams.tol),
            variance_tol=params.get("variance_tol"),
        )

    return _fitted(config, make)


def _voronoi(config: Any, world: Any, planner: Any) -> Any:
    from .partition import VoronoiPartition

    p = config.partition
    return VoronoiPartition(
        world,
        planner.labels,
        generators=p.generators,
        distance=p.distance,
        geodesic=planner.geodesic_to_cells,
        cells=p.cells or "euclidean",
        geodesic_cells=getattr(planner, "geodesic_voronoi", None),
    )


def _prabowo2019(config: Any, world: Any, planner: Any) -> Any:
    from .controllers import Prabowo2019

    return Prabowo2019(**dict(config.controller.params))


def _baseline(cls_name: str, name: str):
    """Factory of the baseline controller ``name``: its parameters (when the configuration
    names it; else its defaults), the partition's relocation distance and the planner's geodesic
    distances (used when ``partition.distance`` is ``"geodesic"``)."""

    def factory(config: Any, world: Any, planner: Any) -> Any:
        from . import controllers

        cls = getattr(controllers, cls_name)
        params = dict(config.controller.params) if config.controller.name == name else {}
        return cls(
            **params,
            distance=config.partition.distance,
            geodesic=planner.geodesic_to_cells,
        )

    return factory


def _todescato2017(config: Any, world: Any, planner: Any) -> Any:
    """Todescato et al.'s rule on the cells of the robots' current positions, made by the
    mission's partition rules (``partition.cells``, ``partition.distance``)."""
    from .controllers import Todescato2017

    cells = _voronoi(config, world, planner)
    return Todescato2017(cells, observation_cells=config.partition.generators == "positions")


def _replan(config: Any) -> Any:
    from .mission.replan import replan_factory

    return replan_factory(config)


def _astar(config: Any, world: Any) -> Any:
    from .planning import GridPlanner

    return GridPlanner(world, config.robots.radius, config.robots.clearance)


def _hrvo(config: Any, world: Any) -> Any:
    from .navigation import HRVONavigator, obstacle_segments

    nc, rc = config.navigation, config.robots
    horizon = float(nc.obstacle_horizon_s)
    robots = nc.robot_horizon
    return HRVONavigator(
        radius=rc.radius,
        clearance=rc.clearance,
        v_max=nc.v_max,
        dt=nc.dt,
        obstacles=world.obstacles,
        segments=obstacle_segments(world),
        domain=world.domain,
        neighbor_distance=nc.neighbor_distance,
        max_neighbors=nc.max_neighbors,
        w=nc.w,
        time_horizon_obstacles=horizon if math.isfinite(horizon) else None,
        time_horizon=robots if math.isfinite(robots) else None,
        origin=(world.domain[0], world.domain[2]),  # relative to the domain's corner
    )


def _drifting(config: Any, world: Any) -> Any:
    from .field.drifting import drifting_field

    return drifting_field(config, world)


def _plume(config: Any, world: Any) -> Any:
    from .field.plume import plume_field

    return plume_field(config, world)


def _strategy(cls_name: str):
    def factory(config: Any) -> Any:
        from .mission import strategies

        return getattr(strategies, cls_name)()

    return factory


def _communication(name: str):
    def factory(config: Any, world: Any) -> Any:
        from . import communication

        if name == "perfect":
            return communication.Perfect()
        return communication.Disk(world, **dict(config.communication.params))

    return factory


def _dynamics(name: str):
    def factory(config: Any, world: Any) -> Any:
        from .robots import dynamics

        return getattr(dynamics, name)(config, world)

    return factory


def _params(module: str, name: str) -> Any:
    from importlib import import_module

    return getattr(import_module(module, __package__), name)


#: Every built-in stage, in the order :func:`swarmcov.registry.available` lists them:
#: ``(kind, name, factory, (module, parameter class) or None, description)``.
BUILTINS: tuple[tuple[str, str, Any, tuple[str, str] | None, str], ...] = (
    ("field", "bumps", _bumps, None, "sum of the paper's Gaussian bumps"),
    ("sensor", "point", _point_sensor, None, "one noisy sample per point"),
    ("sensor", "footprint", _footprint_sensor, None, "every cell in a window"),
    ("estimator", "exact", _estimator("GaussianProcess"), None, "exact incremental GP"),
    ("estimator", "cells", _estimator("CellGaussianProcess"), None, "GP on grid-snapped data"),
    ("estimator", "auto", _estimator("AutoGaussianProcess"), None, "exact, then cells"),
    ("partition", "voronoi", _voronoi, None, "grid Voronoi, relocated centroids"),
    (
        "controller",
        "prabowo2019",
        _prabowo2019,
        (".controllers", "Prabowo2019Params"),
        "the paper's explore/exploit rule",
    ),
    ("planner", "astar", _astar, None, "line of sight, else A* on the grid"),
    ("navigator", "hrvo", _hrvo, None, "HRVO with an exact safety stage"),
    ("strategy", "all_arrived", _strategy("AllArrived"), None, "strategy 1"),
    ("strategy", "majority_arrived", _strategy("MajorityArrived"), None, "strategy 2"),
    (
        "field",
        "gaussian_mixture",
        fields.gaussian_mixture_field,
        None,
        "weighted bivariate normal densities (components)",
    ),
    (
        "field",
        "raster",
        fields.raster_field,
        None,
        "a .npy, .csv or .png grid, bilinear (file, extent)",
    ),
    (
        "field",
        "terrain",
        _terrain,
        None,
        "matplotlib's sample elevation model, normalised (extent)",
    ),
    (
        "field",
        "coverage_control",
        fields.coverage_control_field,
        None,
        "a CoverageControl environment file's world map (file)",
    ),
    (
        "field",
        "drifting",
        _drifting,
        (".field.drifting", "DriftingParams"),
        "Gaussian features moving at their own velocities, reflected at the edges",
    ),
    (
        "field",
        "plume",
        _plume,
        (".field.plume", "PlumeParams"),
        "gas from sources carried by the wind and spread by diffusion",
    ),
    (
        "controller",
        "clairvoyant",
        _baseline("Clairvoyant", "clairvoyant"),
        (".controllers", "ClairvoyantParams"),
        "Lloyd on the true field",
    ),
    (
        "controller",
        "lloyd",
        _baseline("Lloyd", "lloyd"),
        (".controllers", "LloydParams"),
        "Lloyd on the posterior mean",
    ),
    (
        "controller",
        "todescato2017",
        _todescato2017,
        (".controllers", "Todescato2017Params"),
        "explore with probability MV_i^2",
    ),
    (
        "controller",
        "ucb",
        _baseline("UCB", "ucb"),
        (".controllers", "UCBParams"),
        "Lloyd on mean + beta * std",
    ),
    (
        "controller",
        "explore_then_exploit",
        _baseline("ExploreThenExploit", "explore_then_exploit"),
        (".controllers", "ExploreThenExploitParams"),
        "max-variance exploration, then Lloyd",
    ),
    (
        "controller",
        "centralized_cvt",
        _baseline("CentralizedCVT", "centralized_cvt"),
        (".controllers", "CentralizedCVTParams"),
        "Lloyd on the map sensed so far",
    ),
    (
        "strategy",
        "replan",
        _replan,
        (".mission.replan", "ReplanParams"),
        "end each navigation phase after mission.replan_every_steps steps (20)",
    ),
    (
        "estimator",
        "grid",
        _grid_estimator,
        (".estimation.information", "GridParams"),
        "GP from per-cell counts and sums, solved when read (tol, variance_tol)",
    ),
    ("dynamics", "single_integrator", _dynamics("single_integrator"), None, "the ideal point"),
    (
        "dynamics",
        "double_integrator",
        _dynamics("double_integrator"),
        (".robots.dynamics", "DoubleIntegratorParams"),
        "velocity changes by at most a_max * dt a step",
    ),
    (
        "dynamics",
        "unicycle",
        _dynamics("unicycle"),
        (".robots.dynamics", "UnicycleParams"),
        "differential drive (v, omega), steered by a point ahead (omega_max, lookahead)",
    ),
    (
        "communication",
        "perfect",
        _communication("perfect"),
        (".communication", "PerfectParams"),
        "every robot knows everything at once (one estimator)",
    ),
    (
        "communication",
        "disk",
        _communication("disk"),
        (".communication", "DiskParams"),
        "links within range_m; loss, latency, bandwidth, walls",
    ),
)


for _kind, _name, _factory, _where, _description in BUILTINS:
    register(
        _kind,
        _name,
        _factory,
        params=None if _where is None else _params(*_where),
        description=_description,
    )
