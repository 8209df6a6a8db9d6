"""Random benchmark worlds drawn as CoverageControl draws them, written as a scenario folder.

CoverageControl's generator (``CoverageSystem(params, num_gaussians, num_robots)``) places
``pNumGaussianFeatures`` circular BNDs with means uniform in ``(1e-4, size * resolution -
1e-4)``, standard deviations uniform in ``[pMinSigma, pMaxSigma]`` and scales (masses) uniform
in ``[pMinPeak, pMaxPeak]``, and the robots uniform in ``(1e-4, pRobotInitDist - 1e-4)``.
:func:`random_world` draws the same distributions with numpy's ``Generator`` from a seed (same
seed, same bytes) and adds the swarmcov side: robot bodies, grid, navigation and estimation
settings for that scale. Every choice is listed in ``docs/fields.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from ..errors import ConfigError
from ..field.coverage_control import (
    MAP_BYTES_PER_CELL,
    Environment,
    format_environment,
    format_positions,
)
from ..seeds import check_seed
from ..world.occupancy import CELL_RANGE

__all__ = [
    "RandomWorld",
    "random_world",
    "write_random_world",
    "ENV_FILE",
    "POS_FILE",
    "SCENARIO_FILE",
    "PARAMS_FILE",
    "RESOLUTION_RANGE",
    "check_parameters",
    "check_world_memory",
]

ENV_FILE = "world.env"
POS_FILE = "world.pos"
SCENARIO_FILE = "scenario.toml"
PARAMS_FILE = "coverage_control.toml"

_EDGE = 1e-4  # CoverageControl's kLargeEps, kept off the world's edges
CC_SIGMA = (40.0, 60.0)  # MinSigma, MaxSigma of CoverageControl's params file (m)
CC_PEAK = (6.0, 10.0)  # MinPeak, MaxPeak (a BND's scale: its mass)
CC_SPEED = 5.0  # MaxRobotSpeed (m/s)
CC_TIME_STEP = 1.0  # pTimeStep (s)
GRID_CELLS = 128  # swarmcov cells along a side by default: spacing 8 m for a 1024 m world
#: A map cell's side in m, that of an occupancy map (:data:`swarmcov.world.occupancy.CELL_RANGE`):
#: a micrometre to 1000 km. Lengths of the world are then far from float64's overflow and
#: underflow whatever the computation squares; the world's own precision (lengths against
#: coordinates) is checked when the scenario is run.
RESOLUTION_RANGE = CELL_RANGE
#: How far below a map cell and above the world's side a feature's standard deviation may go:
#: a narrower feature is not resolved by CoverageControl's map, a wider one is a constant.
SIGMA_FACTOR = 1000.0
#: The largest feature scale (mass): the configuration's bound on a field's weight.
MAX_PEAK = 1e12
#: The fewest swarmcov grid cells along the world's side: a robot of radius one spacing (the
#: default) and clearance half of it fits only in a world wider than three spacings.
MIN_GRID_CELLS = 4

_NAMES = {
    "features": "features",
    "robots": "robots",
    "size": "size",
    "resolution": "resolution",
    "sigma": "sigma",
    "peak": "peak",
    "spacing": "spacing",
    "iterations": "iterations",
}


def _finite(value: Any) -> bool:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    return ok and math.isfinite(value)


def check_parameters(
    features: Any = 32,
    robots: Any = 32,
    size: Any = 1024,
    resolution: Any = 1.0,
    sigma: Any = CC_SIGMA,
    peak: Any = CC_PEAK,
    spacing: Any = None,
    iterations: Any = 100,
    *,
    names: dict[str, str] | None = None,
) -> None:
    """Raise a one-line :class:`~swarmcov.errors.ConfigError` naming the first parameter of
    :func:`random_world` out of its range (``names`` maps a parameter to the name the message
    gives it, e.g. ``{"sigma": "--sigma"}``). The ranges:

    - ``features`` an integer >= 0, ``robots`` >= 1, ``size`` >= 2, ``iterations`` >= 1;
    - ``resolution`` in :data:`RESOLUTION_RANGE` (m);
    - ``sigma`` ``(min, max)`` with ``resolution / SIGMA_FACTOR <= min <= max <= side *
      SIGMA_FACTOR``, ``side = size * resolution``;
    - ``peak`` ``(min, max)`` with ``0 < min <= max <= MAX_PEAK`` (a feature's mass: none
      negative);
    - ``spacing`` (``None``: ``side / 128``) with ``side / spacing >= MIN_GRID_CELLS``.
    """
    where = {**_NAMES, **(names or {})}

    def refuse(key: str, rule: str, value: Any) -> ConfigError:
        shown = list(value) if isinstance(value, tuple) else value
        return ConfigError(f"{where[key]}: must be {rule}, got {shown!r}")

    for key, value, least in (
        ("features", features, 0),
        ("robots", robots, 1),
        ("size", size, 2),
        ("iterations", iterations, 1),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise refuse(key, f"an integer >= {least}", value)
    lo_res, hi_res = RESOLUTION_RANGE
    if not (_finite(resolution) and lo_res <= resolution <= hi_res):
        raise refuse("resolution", f"a number of metres in [{lo_res:g}, {hi_res:g}]", resolution)
    side = float(size) * float(resolution)
    pairs = (
        ("sigma", sigma, float(resolution) / SIGMA_FACTOR, side * SIGMA_FACTOR, "m"),
        ("peak", peak, 0.0, MAX_PEAK, ""),
    )
    for key, value, low, high, unit in pairs:
        pair = tuple(value) if isinstance(value, (tuple, list)) else ()
        bound = f"{low:.6g} <= MIN" if low > 0 else "0 < MIN"
        rule = f"MIN MAX with {bound} <= MAX <= {high:.6g}{' ' + unit if unit else ''}"
        if key == "sigma":
            rule += f" (a map cell / {SIGMA_FACTOR:g} to the side x {SIGMA_FACTOR:g})"
        if len(pair) != 2 or not all(_finite(v) for v in pair):
            raise refuse(key, rule, value)
        a, b = float(pair[0]), float(pair[1])
        if not ((a >= low if low > 0 else a > 0) and a <= b <= high):
            raise refuse(key, rule, value)
    if spacing is not None:
        most = side / MIN_GRID_CELLS
        if not (_finite(spacing) and 0 < spacing <= most):
            rule = (
                f"a number of metres in (0, {most:.6g}] (at least {MIN_GRID_CELLS} grid cells "
                f"along the side of {side:.6g} m)"
            )
            raise refuse("spacing", rule, spacing)


#: Memory a feature takes while the world is drawn and written, about (measured: 530 bytes).
FEATURE_BYTES = 600


def check_world_memory(
    features: int, robots: int, size: int, *, names: dict[str, str] | None = None
) -> None:
    """Raise a one-line :class:`~swarmcov.errors.ConfigError` naming the parameter of the
    largest part when the world, drawn and then run, would need more memory than the limit
    (:func:`swarmcov.config.resources.memory_limit`): the features drawn and written
    (:data:`FEATURE_BYTES` each), the mission's navigator for ``robots`` (every other robot a
    neighbour, as the scenario sets it) and the ``size x size`` map the field is read into
    (:data:`MAP_BYTES_PER_CELL` a cell). Call it after :func:`check_parameters`."""
    from ..config.resources import check_memory, navigation_memory

    where = {**_NAMES, **(names or {})}
    parts = {
        "features": int(features) * FEATURE_BYTES,
        "robots": navigation_memory(int(robots), 0, None)["navigator"],
        "size": int(size) * int(size) * MAP_BYTES_PER_CELL,
    }
    what = {"features": "features", "robots": "navigator", "size": "map"}
    key = max(parts, key=lambda k: parts[k])
    check_memory(
        sum(parts.values()),
        f"{where[key]}: a world of {features} features, {robots} robots and a {size} x {size} map",
        parts=(what[key], parts[key], where[key]),
    )


@dataclass(frozen=True, eq=False)
class RandomWorld:
    """A drawn world: the CoverageControl ``environment``, start ``positions (n, 2)`` and the
    swarmcov ``scenario`` tables (paths relative to the folder it is written to)."""

    environment: Environment
    positions: np.ndarray
    scenario: dict[str, Any]
    params: dict[str, Any]

    def files(self) -> dict[str, bytes]:
        """File name -> bytes of the scenario folder."""
        header = (
            f"# {self.scenario['description']}\n"
            "# Written by `swarmcov world random`; the choices are explained in docs/fields.md.\n"
        )
        cc_header = "# CoverageControl parameters for the same world (its params file format)\n"
        return {
            ENV_FILE: format_environment(self.environment).encode(),
            POS_FILE: format_positions(self.positions).encode(),
            SCENARIO_FILE: (header + tomli_w.dumps(self.scenario)).encode(),
            PARAMS_FILE: (cc_header + tomli_w.dumps(self.params)).encode(),
        }


def _draw_robots(
    rng: np.random.Generator, count: int, side: float, radius: float, clearance: float
) -> np.ndarray:
    """``count`` positions uniform in the world, as CoverageControl's; a draw whose disc of
    ``radius`` comes within ``clearance`` of the boundary or of an earlier robot's disc is
    drawn again (CoverageControl's robots are points)."""
    lo = max(_EDGE, radius + clearance)
    hi = min(side - _EDGE, side - radius - clearance)
    if hi <= lo:
        raise ValueError(f"robots: a robot of radius {radius} does not fit in the world")
    out = np.zeros((count, 2))
    gap = 2.0 * radius + clearance
    for k in range(count):
        for _ in range(10_000):
            p = rng.uniform(_EDGE, side - _EDGE, size=2)
            if np.all((p >= lo) & (p <= hi)) and (
                k == 0 or np.min(np.linalg.norm(out[:k] - p, axis=1)) >= gap
            ):
                out[k] = p
                break
        else:
            raise ValueError(f"robots: cannot place {count} robots of radius {radius} apart")
    return out


def random_world(
    features: int = 32,
    robots: int = 32,
    size: int = 1024,
    seed: int = 0,
    *,
    resolution: float = 1.0,
    sigma: tuple[float, float] = CC_SIGMA,
    peak: tuple[float, float] = CC_PEAK,
    spacing: float | None = None,
    iterations: int = 100,
) -> RandomWorld:
    """A world of ``features`` circular BNDs and ``robots`` start positions on a
    ``size x size`` CoverageControl map of cells of ``resolution`` m, drawn from ``seed``.
    Parameters out of their ranges (:func:`check_parameters`) raise ConfigError."""
    check_seed(seed, "seed")
    check_parameters(features, robots, size, resolution, sigma, peak, spacing, iterations)
    check_world_memory(features, robots, size)
    side = size * float(resolution)
    rng = np.random.default_rng(seed)
    bnds = np.zeros((features, 6))
    for k in range(features):  # CoverageControl's order: mean x, mean y, sigma, peak
        mx, my = rng.uniform(_EDGE, side - _EDGE, size=2)
        s = sigma[0] if sigma[0] == sigma[1] else rng.uniform(*sigma)
        p = peak[0] if peak[0] == peak[1] else rng.uniform(*peak)
        bnds[k] = (mx, my, s, s, 0.0, p)
    spacing = side / GRID_CELLS if spacing is None else float(spacing)
    # the paper's ratios to the grid spacing (radius 0.02, clearance and delta 0.01 for 0.02):
    # the first reachable cell centre off a wall, 1.5 spacings, is where a robot can stand
    radius = spacing
    clearance = spacing / 2.0
    positions = _draw_robots(rng, robots, side, radius, clearance)
    mean_sigma = 0.5 * (sigma[0] + sigma[1])
    scenario: dict[str, Any] = {
        "name": "random_world",
        "description": (
            f"CoverageControl-style random world: {features} Gaussian features, {robots} "
            f"robots, {size} x {size} map of {resolution:g} m cells, seed {seed}"
        ),
        "world": {"domain": [0.0, side, 0.0, side], "spacing": spacing},
        "field": {
            "kind": "coverage_control",
            "file": ENV_FILE,
            "resolution": float(resolution),
            "map_size": int(size),
            "truncation": 2.0,
            "norm": 1.0,
            "noise_variance": 1e-4,
        },
        "robots": {
            "count": int(robots),
            "radius": radius,
            "clearance": clearance,
            "start": "file",
            "positions_file": POS_FILE,
        },
        "estimation": {"method": "auto", "kernel": "gaussian", "scale": 2.0 * mean_sigma**2},
        "navigation": {
            "v_max": CC_SPEED,
            "dt": CC_TIME_STEP,
            "k_prop": 0.5,
            "delta": radius / 2.0,
            "timeout": float(math.ceil(side / CC_SPEED)),
        },
        "mission": {"iterations": int(iterations), "strategy": 1},
    }
    params: dict[str, Any] = {
        "NumRobots": int(robots),
        "Environment": {
            "Maps": {
                "Resolution": float(resolution),
                "WorldMapSize": int(size),
                "RobotMapSize": int(size),
            },
            "IDF": {
                "NumGaussianFeatures": int(features),
                "TruncationBND": 2.0,
                "Norm": 1.0,
                "MinSigma": float(sigma[0]),
                "MaxSigma": float(sigma[1]),
                "MinPeak": float(peak[0]),
                "MaxPeak": float(peak[1]),
            },
        },
        "RobotModel": {
            "MaxRobotSpeed": CC_SPEED,
            "TimeStep": CC_TIME_STEP,
            "RobotInitDist": side,
        },
    }
    return RandomWorld(Environment(bnds), positions, scenario, params)


def write_random_world(out: str | Path, **kwargs: Any) -> Path:
    """Draw :func:`random_world` ``(**kwargs)`` and write its folder ``out`` atomically
    (``world.env``, ``world.pos``, ``scenario.toml``, ``coverage_control.toml``); ``out`` must
    be new or empty."""
    from ..io import write_files

    return write_files(out, random_world(**kwargs).files())
