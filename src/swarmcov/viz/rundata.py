"""A run directory read back for drawing: the files of ``swarmcov run --out`` and what can be
derived from them (generators, Voronoi labels and the GP estimate at any iteration).

Nothing here re-runs the mission: generators are the robots' start positions at iteration 1 and
the previous iteration's (relocated) centroids afterwards (``partition.generators =
"centroids"``), or the robots' positions at the start of the iteration (``"positions"``); the
estimate after iteration ``K`` is the configured estimator refitted on the measurements of
iterations ``1..K`` (``measurements.csv``), which is what the mission computed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..world import World

__all__ = ["RunData", "load_run", "REQUIRED_FILES"]

REQUIRED_FILES = (
    "config.toml",
    "summary.json",
    "metrics.csv",
    "measurements.csv",
    "posterior.npz",
    "trajectory.npz",
)
_TRAJECTORY_KEYS = (
    "positions",
    "time",
    "iteration",
    "goals",
    "explore",
    "centroids",
    "raw_centroids",
    "moved",
    "routes",
    "radius",
    "clearance",
    "obstacles",
    "domain",
)
_POSTERIOR_KEYS = ("x", "y", "mean", "variance", "free", "truth")


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines:
        raise ConfigError(f"{path}: empty file")
    header = lines[0].split(",")
    body = [line.split(",") for line in lines[1:] if line]
    data = np.array(body, dtype=float).reshape(len(body), len(header))
    return {name: data[:, k] for k, name in enumerate(header)}


def _load_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in keys if k not in z.files]
        if missing:
            raise ConfigError(
                f"{path}: missing arrays {', '.join(missing)}; written by an older swarmcov?"
            )
        return {k: z[k] for k in z.files}


@dataclass(eq=False)
class RunData:
    """The arrays of one run directory. Shapes as in :class:`swarmcov.record.Result`:
    ``positions (steps+1, n, 2)``, ``time``/``iteration (steps+1,)``, ``goals``/``centroids``/
    ``raw_centroids (iterations, n, 2)``, ``explore``/``moved (iterations, n)``, ``routes (R, 5)``
    with columns iteration, robot, waypoint index, x, y; grid fields ``(ny, nx)``."""

    directory: Path
    config: Config
    summary: dict[str, Any]
    metrics: dict[str, np.ndarray]
    measurements: np.ndarray
    trajectory: dict[str, np.ndarray]
    posterior: dict[str, np.ndarray]
    _estimates: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)

    # -------------------------------------------------------------- plain views
    @property
    def positions(self) -> np.ndarray:
        return self.trajectory["positions"]

    @property
    def time(self) -> np.ndarray:
        return self.trajectory["time"]

    @property
    def step_iteration(self) -> np.ndarray:
        return self.trajectory["iteration"]

    @property
    def iterations(self) -> int:
        return int(len(self.trajectory["goals"]))

    @property
    def robots(self) -> int:
        return int(self.positions.shape[1])

    @property
    def radius(self) -> float:
        return float(self.trajectory["radius"])

    @property
    def clearance(self) -> float:
        return float(self.trajectory["clearance"])

    @cached_property
    def world(self) -> World:
        return World(
            domain=tuple(self.trajectory["domain"]),
            spacing=self.config.world.spacing,
            obstacles=self.trajectory["obstacles"],
        )

    @property
    def free(self) -> np.ndarray:
        return self.posterior["free"].astype(bool)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        xmin, xmax, ymin, ymax = self.world.domain
        return (xmin, xmax, ymin, ymax)

    def label(self) -> str:
        s = self.summary
        return f"{s['scenario']}, {s['robots']} robots, strategy {s['strategy']}, seed {s['seed']}"

    # -------------------------------------------------------------- per iteration
    def check_iteration(self, k: int) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise ConfigError(f"--iteration: must be an integer, got {k!r}")
        if not 1 <= k <= self.iterations:
            raise ConfigError(f"--iteration: must lie in [1, {self.iterations}], got {k}")
        return int(k)

    def start_index(self, k: int) -> int:
        """Trajectory index of the robots' positions when iteration ``k`` starts."""
        k = self.check_iteration(k)
        before = np.flatnonzero(self.step_iteration < k)
        return int(before[-1])

    def start_positions(self, k: int) -> np.ndarray:
        return self.positions[self.start_index(k)]

    def generators(self, k: int) -> np.ndarray:
        """Voronoi generators of iteration ``k`` ``(n, 2)``."""
        k = self.check_iteration(k)
        if k > 1 and self.config.partition.generators == "centroids":
            return self.trajectory["centroids"][k - 2]
        return self.start_positions(k)

    def labels(self, k: int) -> np.ndarray:
        """Voronoi labels ``(ny, nx)`` of the free cells at iteration ``k`` (-1 elsewhere)."""
        from ..partition import voronoi

        return voronoi(self.world, self.generators(k))

    def routes(self, k: int) -> list[np.ndarray]:
        """Iteration ``k``'s planned routes, robot ``i``'s as ``(1 + waypoints, 2)`` starting at
        its position."""
        k = self.check_iteration(k)
        rows = self.trajectory["routes"]
        rows = rows[rows[:, 0] == k]
        start = self.start_positions(k)
        out = []
        for i in range(self.robots):
            mine = rows[rows[:, 1] == i]
            mine = mine[np.argsort(mine[:, 2], kind="stable")]
            out.append(np.vstack([start[i : i + 1], mine[:, 3:5]]))
        return out

    def estimate(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and variance ``(ny, nx)`` after the measurements of iteration ``k``."""
        k = self.check_iteration(k)
        if k == self.iterations:
            return self.posterior["mean"], self.posterior["variance"]
        if k not in self._estimates:
            self.fit_estimates(k)
        return self._estimates[k]

    def fit_estimates(self, upto: int | None = None) -> None:
        """Refit the estimate of iterations ``1..upto`` (default: all) incrementally, adding
        each iteration's measurements in turn as the mission did, and keep them."""
        from ..estimation import make_estimator

        last = self.iterations if upto is None else self.check_iteration(upto)
        est = self.config.estimation
        gp = make_estimator(
            est.method,
            kernel=est.kernel,
            scale=est.scale,
            noise_variance=self.config.model_noise_variance,
        )
        gp.attach_grid(self.world.centres)
        it = self.measurements[:, 0]
        shape = self.world.shape
        for k in range(1, last + 1):
            m = self.measurements[it == k]
            if len(m):
                gp.add(m[:, 2:4], m[:, 4])
            if k == self.iterations:
                self._estimates[k] = (self.posterior["mean"], self.posterior["variance"])
            elif k not in self._estimates:
                mean, var = gp.grid_mean_variance()
                self._estimates[k] = (mean.reshape(shape), var.reshape(shape))


def load_run(directory: str | os.PathLike[str]) -> RunData:
    """Read a run directory; a missing or malformed file is a :class:`ConfigError`."""
    from ..scenarios import load_scenario

    d = Path(directory)
    if not d.is_dir():
        raise ConfigError(f"RUN_DIR: {d} is not a directory")
    missing = [name for name in REQUIRED_FILES if not (d / name).is_file()]
    if missing:
        raise ConfigError(
            f"RUN_DIR: {d} is not a run directory (missing {', '.join(missing)}); "
            "make one with swarmcov run --out"
        )
    try:
        config = load_scenario(str(d / "config.toml"))
        summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
        metrics = _read_csv(d / "metrics.csv")
        meas = _read_csv(d / "measurements.csv")
        trajectory = _load_npz(d / "trajectory.npz", _TRAJECTORY_KEYS)
        posterior = _load_npz(d / "posterior.npz", _POSTERIOR_KEYS)
    except (ValueError, OSError, KeyError) as exc:
        raise ConfigError(f"RUN_DIR: {d}: cannot read the run's files: {exc}") from None
    measurements = np.column_stack([meas[c] for c in ("iteration", "robot", "x", "y", "value")])
    return RunData(
        directory=d,
        config=config,
        summary=summary,
        metrics=metrics,
        measurements=measurements.reshape(-1, 5),
        trajectory=trajectory,
        posterior=posterior,
    )
