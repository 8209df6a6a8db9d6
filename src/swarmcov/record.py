"""Record: a mission's result and the files it is saved as (the output contract).

Every file but the wall-clock fields (``wall_time_s`` in ``summary.json`` and the ``t_*_s``
columns of ``metrics.csv``) is byte-identical for the same configuration and seed.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .config import Config
from .io import atomic_output_dir
from .world import World

__all__ = ["Result", "METRIC_COLUMNS", "npz_bytes", "write_files"]

METRIC_COLUMNS = (
    "iteration",
    "mission_time_s",
    "max_variance",
    "mean_variance",
    "cost_true",
    "cost_estimated",
    "mse",
    "explorers",
    "arrived",
    "t_estimation_s",
    "t_partition_s",
    "t_planning_s",
    "t_navigation_s",
)
_INT_COLUMNS = {"iteration", "explorers", "arrived"}


def npz_bytes(**arrays: Any) -> bytes:
    """Like ``numpy.savez_compressed`` but with fixed zip timestamps, so equal data gives equal
    bytes."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())
    return out.getvalue()


def _fmt(value: float) -> str:
    return repr(float(value))


def _json_number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(eq=False)
class Result:
    """Everything a mission produced. Arrays are named with their shapes:

    ``positions (steps+1, n, 2)``, ``time (steps+1,)``, ``iteration (steps+1,)``,
    ``goals (iterations, n, 2)``, ``explore (iterations, n)``, ``measurements (M, 5)`` with
    columns iteration, robot, x, y, value; posterior and true field on the grid ``(ny, nx)``.
    """

    config: Config
    seed: int
    world: World
    metrics: dict[str, np.ndarray]
    measurements: np.ndarray
    posterior_mean: np.ndarray
    posterior_variance: np.ndarray
    positions: np.ndarray
    time: np.ndarray
    iteration: np.ndarray
    goals: np.ndarray
    explore: np.ndarray
    min_robot_clearance: float
    min_obstacle_clearance: float
    collisions: int
    reached_variance_threshold: bool | None
    wall_time_s: float
    true_field: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return len(self.metrics["iteration"])

    @property
    def steps(self) -> int:
        return len(self.time) - 1

    def summary(self) -> dict[str, Any]:
        """The fields of ``summary.json``."""
        m = self.metrics
        free = self.world.free
        return {
            "swarmcov_version": __version__,
            "scenario": self.config.name,
            "seed": self.seed,
            "robots": int(self.positions.shape[1]),
            "strategy": self.config.mission.strategy,
            "iterations": self.iterations,
            "steps": self.steps,
            "measurements": int(len(self.measurements)),
            "mission_time_s": float(self.steps * self.config.navigation.dt),
            "wall_time_s": float(self.wall_time_s),
            "final_max_variance": float(m["max_variance"][-1]),
            "final_mean_variance": float(self.posterior_variance[free].mean()),
            "final_cost_true": float(m["cost_true"][-1]),
            "final_cost_estimated": float(m["cost_estimated"][-1]),
            "final_mse": float(m["mse"][-1]),
            "var_threshold": self.config.mission.var_threshold,
            "reached_variance_threshold": self.reached_variance_threshold,
            "min_robot_clearance": _json_number(self.min_robot_clearance),
            "min_obstacle_clearance": _json_number(self.min_obstacle_clearance),
            "collisions": int(self.collisions),
        }

    def metrics_csv(self) -> str:
        lines = [",".join(METRIC_COLUMNS)]
        for k in range(self.iterations):
            cells = []
            for col in METRIC_COLUMNS:
                v = self.metrics[col][k]
                cells.append(str(int(v)) if col in _INT_COLUMNS else _fmt(v))
            lines.append(",".join(cells))
        return "\n".join(lines) + "\n"

    def measurements_csv(self) -> str:
        lines = ["iteration,robot,x,y,value"]
        for it, robot, x, y, v in self.measurements:
            lines.append(f"{int(it)},{int(robot)},{_fmt(x)},{_fmt(y)},{_fmt(v)}")
        return "\n".join(lines) + "\n"

    def files(self, *, snapshot: bool = True) -> dict[str, bytes]:
        """The run's files as ``name -> bytes`` (what :meth:`save` writes)."""
        est = self.config.estimation
        out = {
            "config.toml": self.config.to_toml().encode(),
            "summary.json": (
                json.dumps(self.summary(), indent=2, sort_keys=True, allow_nan=False) + "\n"
            ).encode(),
            "metrics.csv": self.metrics_csv().encode(),
            "measurements.csv": self.measurements_csv().encode(),
            "posterior.npz": npz_bytes(
                x=self.world.xs,
                y=self.world.ys,
                mean=self.posterior_mean,
                variance=self.posterior_variance,
                free=self.world.free,
                truth=self.true_field,
                kernel=np.array(est.kernel),
                scale=np.array(est.scale),
                noise_variance=np.array(self.config.model_noise_variance),
            ),
            "trajectory.npz": npz_bytes(
                positions=self.positions,
                time=self.time,
                iteration=self.iteration,
                goals=self.goals,
                explore=self.explore,
                radius=np.array(self.config.robots.radius),
                clearance=np.array(self.config.robots.clearance),
                obstacles=self.world.obstacles,
                domain=np.array(self.world.domain),
                **self.extras,
            ),
        }
        if snapshot:
            from .viz import snapshot as draw_snapshot

            buf = io.BytesIO()
            draw_snapshot(self, buf)
            out["snapshot.png"] = buf.getvalue()
        return out

    def save(self, directory: str | os.PathLike[str], *, snapshot: bool = True) -> Path:
        """Write the run's files into ``directory`` (which must not exist or be empty),
        atomically: on failure nothing is left behind."""
        return write_files(directory, self.files(snapshot=snapshot))


def write_files(directory: str | os.PathLike[str], files: dict[str, bytes]) -> Path:
    """Write ``name -> bytes`` into a new ``directory`` atomically."""
    dest = Path(directory)
    with atomic_output_dir(dest) as tmp:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
    return dest
