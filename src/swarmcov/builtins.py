"""The built-in stages, registered in :mod:`swarmcov.registry` the first time it is used.

Every factory takes the mission's resolved configuration and world (and, for some kinds, the
stages built before it) and returns a ready stage; see :data:`swarmcov.registry.KINDS`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .registry import register

__all__: list[str] = []


def _bumps(config: Any, world: Any) -> Any:
    from .field import SensoryField

    return SensoryField(np.asarray(config.field.bumps).reshape(-1, 3), config.field.scale)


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


def _estimator(method: str):
    def factory(config: Any, world: Any) -> Any:
        from .estimation import ESTIMATORS

        e = config.estimation
        return ESTIMATORS[method](
            kernel=e.kernel, scale=e.scale, noise_variance=config.model_noise_variance
        )

    return factory


def _grid_estimator(config: Any, world: Any) -> Any:
    """The grid estimator with ``estimation.tol`` and ``variance_tol`` when the configuration names
    them, else its
    default."""
    from .estimation.information import GridGaussianProcess, GridParams

    e = config.estimation
    params = dict(e.params) if e.method == "grid" else {}
    return GridGaussianProcess(
        kernel=e.kernel,
        scale=e.scale,
        noise_variance=config.model_noise_variance,
        tol=params.get("tol", GridParams.tol),
        variance_tol=params.get("variance_tol"),
    )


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


def _strategy(cls_name: str):
    def factory(config: Any) -> Any:
        from .mission import strategies

        return getattr(strategies, cls_name)()

    return factory


def _register_baselines() -> None:
    """The baseline controllers of ``swarmcov benchmark`` and the ``replan`` strategy."""
    from . import controllers as c

    baselines = (
        (
            "clairvoyant",
            _baseline("Clairvoyant", "clairvoyant"),
            c.ClairvoyantParams,
            "Lloyd on the true field",
        ),
        ("lloyd", _baseline("Lloyd", "lloyd"), c.LloydParams, "Lloyd on the posterior mean"),
        (
            "todescato2017",
            _todescato2017,
            c.Todescato2017Params,
            "explore with probability MV_i^2",
        ),
        ("ucb", _baseline("UCB", "ucb"), c.UCBParams, "Lloyd on mean + beta * std"),
        (
            "explore_then_exploit",
            _baseline("ExploreThenExploit", "explore_then_exploit"),
            c.ExploreThenExploitParams,
            "max-variance exploration, then Lloyd",
        ),
        (
            "centralized_cvt",
            _baseline("CentralizedCVT", "centralized_cvt"),
            c.CentralizedCVTParams,
            "Lloyd on the map sensed so far",
        ),
    )
    for name, factory, params, description in baselines:
        register("controller", name, factory, params=params, description=description)
    from .mission.replan import ReplanParams

    register(
        "strategy",
        "replan",
        _replan,
        params=ReplanParams,
        description="end each navigation phase after mission.replan_every_steps steps (20)",
    )


def _communication(name: str):
    def factory(config: Any, world: Any) -> Any:
        from . import communication

        if name == "perfect":
            return communication.Perfect()
        return communication.Disk(world, **dict(config.communication.params))

    return factory


def _register_communication() -> None:
    from .communication import DiskParams, PerfectParams

    register(
        "communication",
        "perfect",
        _communication("perfect"),
        params=PerfectParams,
        description="every robot knows everything at once (one estimator)",
    )
    register(
        "communication",
        "disk",
        _communication("disk"),
        params=DiskParams,
        description="links within range_m; loss, latency, bandwidth, walls",
    )


def _register_all() -> None:
    from .controllers.prabowo2019 import Prabowo2019Params

    register("field", "bumps", _bumps, description="sum of the paper's Gaussian bumps")
    register("sensor", "point", _point_sensor, description="one noisy sample per point")
    register("sensor", "footprint", _footprint_sensor, description="every cell in a window")
    register("estimator", "exact", _estimator("exact"), description="exact incremental GP")
    register("estimator", "cells", _estimator("cells"), description="GP on grid-snapped data")
    register("estimator", "auto", _estimator("auto"), description="exact, then cells")
    register("partition", "voronoi", _voronoi, description="grid Voronoi, relocated centroids")
    register(
        "controller",
        "prabowo2019",
        _prabowo2019,
        params=Prabowo2019Params,
        description="the paper's explore/exploit rule",
    )
    register("planner", "astar", _astar, description="line of sight, else A* on the grid")
    register("navigator", "hrvo", _hrvo, description="HRVO with an exact safety stage")
    register("strategy", "all_arrived", _strategy("AllArrived"), description="strategy 1")
    register("strategy", "majority_arrived", _strategy("MajorityArrived"), description="strategy 2")

    from .field import factories as fields

    register(
        "field",
        "gaussian_mixture",
        fields.gaussian_mixture_field,
        description="weighted bivariate normal densities (components)",
    )
    register(
        "field",
        "raster",
        fields.raster_field,
        description="a .npy, .csv or .png grid, bilinear (file, extent)",
    )
    register(
        "field",
        "coverage_control",
        fields.coverage_control_field,
        description="a CoverageControl environment file's world map (file)",
    )
    _register_baselines()
    from .estimation.information import GridParams

    register(
        "estimator",
        "grid",
        _grid_estimator,
        params=GridParams,
        description="GP from per-cell counts and sums, solved when read (tol, variance_tol)",
    )
    _register_communication()


_register_all()
