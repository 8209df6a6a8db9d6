"""The built-in stages: one table, :data:`BUILTINS`, registered in :mod:`swarmcov.registry`
the first time it is used.

Each row names a stage class, which owns its parameters (its ``Params``, the keys of its table
with their rules) and its factory (``from_config(config, world, *stages)``, beside its code;
see :func:`swarmcov.registry.register`), or a factory function of the same signature. A new
built-in is one row here.
"""

from __future__ import annotations

from typing import Any

from .communication import Disk, Perfect
from .controllers import (
    UCB,
    CentralizedCVT,
    Clairvoyant,
    ExploreThenExploit,
    Lloyd,
    Prabowo2019,
    Todescato2017,
)
from .estimation import (
    AutoGaussianProcess,
    CellGaussianProcess,
    GaussianProcess,
    GridGaussianProcess,
)
from .field import SensoryField
from .field import factories as fields
from .field.drifting import DriftingField
from .field.plume import PlumeField
from .field.terrain import terrain_field
from .mission.replan import ReplanEvery
from .mission.strategies import AllArrived, MajorityArrived
from .navigation import HRVONavigator
from .partition import VoronoiPartition
from .planning import GridPlanner
from .registry import register
from .robots.dynamics import DoubleIntegrator, SingleIntegrator, Unicycle
from .sensing import FootprintSensor, PointSensor

__all__ = ["BUILTINS"]

#: Every built-in stage, in the order :func:`swarmcov.registry.available` lists them:
#: ``(kind, name, class or factory, description)``.
BUILTINS: tuple[tuple[str, str, Any, str], ...] = (
    ("field", "bumps", SensoryField, "sum of the paper's Gaussian bumps"),
    ("sensor", "point", PointSensor, "one noisy sample per point"),
    ("sensor", "footprint", FootprintSensor, "every cell in a window"),
    ("estimator", "exact", GaussianProcess, "exact incremental GP"),
    ("estimator", "cells", CellGaussianProcess, "GP on grid-snapped data"),
    ("estimator", "auto", AutoGaussianProcess, "exact, then cells"),
    ("partition", "voronoi", VoronoiPartition, "grid Voronoi, relocated centroids"),
    ("controller", "prabowo2019", Prabowo2019, "the paper's explore/exploit rule"),
    ("planner", "astar", GridPlanner, "line of sight, else A* on the grid"),
    ("navigator", "hrvo", HRVONavigator, "HRVO with an exact safety stage"),
    ("strategy", "all_arrived", AllArrived, "strategy 1"),
    ("strategy", "majority_arrived", MajorityArrived, "strategy 2"),
    (
        "field",
        "gaussian_mixture",
        fields.gaussian_mixture_field,
        "weighted bivariate normal densities (components)",
    ),
    ("field", "raster", fields.raster_field, "a .npy, .csv or .png grid, bilinear (file, extent)"),
    ("field", "terrain", terrain_field, "matplotlib's sample elevation model, normalised (extent)"),
    (
        "field",
        "coverage_control",
        fields.coverage_control_field,
        "a CoverageControl environment file's world map (file)",
    ),
    (
        "field",
        "drifting",
        DriftingField,
        "Gaussian features moving at their own velocities, reflected at the edges",
    ),
    ("field", "plume", PlumeField, "gas from sources carried by the wind and spread by diffusion"),
    ("controller", "clairvoyant", Clairvoyant, "Lloyd on the true field"),
    ("controller", "lloyd", Lloyd, "Lloyd on the posterior mean"),
    ("controller", "todescato2017", Todescato2017, "explore with probability MV_i^2"),
    ("controller", "ucb", UCB, "Lloyd on mean + beta * std"),
    (
        "controller",
        "explore_then_exploit",
        ExploreThenExploit,
        "max-variance exploration, then Lloyd",
    ),
    ("controller", "centralized_cvt", CentralizedCVT, "Lloyd on the map sensed so far"),
    (
        "strategy",
        "replan",
        ReplanEvery,
        "end each navigation phase after mission.replan_every_steps steps (20)",
    ),
    (
        "estimator",
        "grid",
        GridGaussianProcess,
        "GP from per-cell counts and sums, solved when read (tol, variance_tol)",
    ),
    ("dynamics", "single_integrator", SingleIntegrator, "the ideal point"),
    (
        "dynamics",
        "double_integrator",
        DoubleIntegrator,
        "velocity changes by at most a_max * dt a step",
    ),
    (
        "dynamics",
        "unicycle",
        Unicycle,
        "differential drive (v, omega), steered by a point ahead (omega_max, lookahead)",
    ),
    ("communication", "perfect", Perfect, "every robot knows everything at once (one estimator)"),
    ("communication", "disk", Disk, "links within range_m; loss, latency, bandwidth, walls"),
)


for _kind, _name, _stage, _description in BUILTINS:
    register(_kind, _name, _stage, description=_description)
