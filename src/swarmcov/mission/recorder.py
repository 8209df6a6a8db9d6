"""The mission's recorder: per-iteration metrics from reporters that declare their columns, the
trajectory and per-iteration logs, and the running clearance statistics.

Each reporter is a function ``mission -> {column: value}``; :data:`REPORTERS` lists them in the
order of :data:`swarmcov.record.METRIC_COLUMNS` (checked when the recorder is built).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial import cKDTree

from .. import partition
from ..record import HYPERPARAMETER_COLUMNS, METRIC_COLUMNS, metric_columns

if TYPE_CHECKING:
    from .engine import Mission

__all__ = [
    "ISOLATION_RADII",
    "REPORTERS",
    "Recorder",
    "STALL_FRACTION",
    "STALL_WINDOW",
    "TURN_DISTANCES",
    "min_pair_distance",
    "nearest_distances",
    "normalized_cost",
    "nearest_distances_of_steps",
]

TIMED_STAGES = ("estimation", "partition", "planning", "navigation")

#: A stall is judged over this many navigation steps of one iteration.
STALL_WINDOW = 20
#: ... as a net displacement below this fraction of ``v_max * dt`` per step, ...
STALL_FRACTION = 0.02
#: ... never more than this many such displacements away in between (a turn is not a stall), ...
TURN_DISTANCES = 5.0
#: ... of a robot not at its goal whose nearest other robot's centre is farther than this many
#: radii (nobody near it: nothing but obstacles and the boundary can be holding it back), or of
#: any robot not at its goal in a deadlock: every robot as still (those at their goal too) and
#: another robot short of its goal within this many radii (they wait for each other, and nobody
#: moves who could make room).
ISOLATION_RADII = 6.0


def nearest_distances(positions: np.ndarray) -> np.ndarray:
    """Distance from each row of ``positions (n, 2)`` to its nearest other row, ``(n,)``
    (inf for a single robot)."""
    if len(positions) < 2:
        return np.full(len(positions), np.inf)
    d, _ = cKDTree(positions).query(positions, k=2)
    return d[:, 1]


def nearest_distances_of_steps(steps: np.ndarray) -> np.ndarray:
    """:func:`nearest_distances` of each of ``steps (s, n, 2)``, ``(s, n)``: the same values
    (``sqrt(dx * dx + dy * dy)`` of the nearest other robot, as ``cKDTree`` computes it), from
    all pairs at once, a block of steps at a time; above :data:`_ALL_PAIRS_MAX` robots (where
    all pairs would cost more than a tree) by :func:`nearest_distances` step by step."""
    s, n = steps.shape[:2]
    out = np.full((s, n), np.inf)
    if n < 2:
        return out
    if n > _ALL_PAIRS_MAX:
        for a in range(s):
            out[a] = nearest_distances(steps[a])
        return out
    block = max(1, _PAIRS_PER_BLOCK // (n * n))
    off_diagonal = ~np.eye(n, dtype=bool)
    for a in range(0, s, block):
        q = steps[a : a + block]
        dx = q[:, :, None, 0] - q[:, None, :, 0]
        dy = q[:, :, None, 1] - q[:, None, :, 1]
        d2 = np.where(off_diagonal, dx * dx + dy * dy, np.inf)
        out[a : a + block] = np.sqrt(d2.min(axis=2))
    return out


# Robot pairs per block of :func:`nearest_distances_of_steps` (memory: 8 bytes each, a few times).
_PAIRS_PER_BLOCK = 1 << 20
# The most robots for which it takes all pairs at once.
_ALL_PAIRS_MAX = 64


def _length(d: np.ndarray) -> np.ndarray:
    """``|d|`` over the last axis (of length 2), as ``sqrt(dx * dx + dy * dy)``."""
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])


def min_pair_distance(positions: np.ndarray) -> float:
    """Smallest distance between two rows of ``positions (n, 2)``; inf for fewer than two."""
    return float(nearest_distances(positions).min()) if len(positions) >= 2 else np.inf


def normalized_cost(cost: float, start: float) -> float:
    """``cost_normalized``: the true cost over its value at the start positions; 0 when that is
    0 (a field that is 0 wherever it is weighed, so the cost is 0 from any positions: nothing
    is left to cover), and inf for a cost above a start of 0."""
    if start > 0:
        return cost / start
    return 0.0 if cost <= 0 else math.inf


def _progress(m: Mission) -> dict[str, Any]:
    s = m._state
    return {"iteration": s.iteration, "mission_time_s": s.steps * m.config.navigation.dt}


def _variance(m: Mission) -> dict[str, Any]:
    var = m._state.variance
    return {
        "max_variance": float(var[m.space.reachable_free].max()),
        "mean_variance": float(var[m.world.free].mean()),
    }


def _costs(m: Mission) -> dict[str, Any]:
    density = np.clip(m._state.mean, 0.0, None)
    cost_true, cost_estimated = np.asarray(
        partition.coverage_cost(m.world, m._state.positions, np.stack([m.truth, density]))
    )
    start = m.recorder.initial_cost
    return {
        "cost_true": float(cost_true),
        "cost_estimated": float(cost_estimated),
        "cost_normalized": normalized_cost(float(cost_true), start),
    }


def _error(m: Mission) -> dict[str, Any]:
    free = m.world.free
    return {"mse": float(np.mean((m._state.mean[free] - m.truth[free]) ** 2))}


def _robots(m: Mission) -> dict[str, Any]:
    return {
        "explorers": int(m._state.explore.sum()),
        "arrived": int(m._state.arrived.sum()),
        "stalled_steps": m.recorder.stalled_in_iteration,
    }


def _timings(m: Mission) -> dict[str, Any]:
    return {f"t_{stage}_s": m.recorder.stage_time[stage] for stage in TIMED_STAGES}


def _hyperparameters(m: Mission) -> dict[str, Any]:
    """The learned hyperparameters (:data:`swarmcov.record.HYPERPARAMETER_COLUMNS`), only for an
    estimator that learns them."""
    h = getattr(m.estimator, "hyperparameters", None)
    if h is None:
        return {}
    values = (h.signal_variance, h.scale, h.noise_variance, h.log_likelihood)
    return {k: float(v) for k, v in zip(HYPERPARAMETER_COLUMNS, values, strict=True)}


#: The reporters of one metrics row, in column order.
REPORTERS: tuple[Callable[[Mission], dict[str, Any]], ...] = (
    _progress,
    _variance,
    _costs,
    _error,
    _robots,
    _timings,
    _hyperparameters,
)


class Recorder:
    """Collects what a mission produces, iteration by iteration and step by step."""

    def __init__(
        self,
        positions: np.ndarray,
        radius: float,
        least_clearance,
        *,
        initial_cost: float,
        stall_distance: float,
        arrival: float,
    ) -> None:
        self.radius = radius
        # positions (s, n, 2) -> the least clearance of each row from obstacles and boundary (s,)
        self._least_clearance = least_clearance
        #: The true coverage cost at the start positions (the normaliser of ``cost_normalized``).
        self.initial_cost = float(initial_cost)
        #: A stall's net displacement over STALL_WINDOW steps.
        self.stall_distance = stall_distance
        self._arrival = arrival
        self._window: list[np.ndarray] = []
        self._pending_goals: list[np.ndarray] = []  # of the last steps of positions, not counted
        self.stalled_in_iteration = 0
        self.stalled_steps = 0
        self.cost_rows: list[tuple[int, float, float, float]] = []
        self.rows: list[dict[str, Any]] = []
        self._measurements = np.zeros((64, 5))  # rows iteration, robot, x, y, value
        self._m = 0
        self.positions: list[np.ndarray] = [positions.copy()]
        self.step_iteration: list[int] = [0]
        self.logs: dict[str, list[np.ndarray]] = {
            k: []
            for k in (
                "goals",
                "explore",
                "centroids",
                "raw_centroids",
                "moved",
                "generators",
                "labels",
                "mean",
                "variance",
            )
        }
        self.route_rows: list[tuple[int, int, int, float, float]] = []
        self.min_robot = min_pair_distance(positions) - 2 * radius
        self.min_obstacle = float(least_clearance(positions[None])[0])
        self.collision_steps = 0
        self.stage_time = dict.fromkeys(TIMED_STAGES, 0.0)

    def checkpoint(self) -> dict[str, Any]:
        """What :meth:`restore` needs to undo everything recorded after this call: the lengths
        of the appended records and the values of the running statistics (cheap: nothing
        recorded is copied)."""
        return {
            "lists": {
                name: len(getattr(self, name))
                for name in ("positions", "step_iteration", "rows", "route_rows", "cost_rows")
            },
            "logs": {name: len(items) for name, items in self.logs.items()},
            "m": self._m,
            "window": list(self._window),
            "pending_goals": list(self._pending_goals),
            "stage_time": dict(self.stage_time),
            "values": {
                name: getattr(self, name)
                for name in (
                    "stalled_in_iteration",
                    "stalled_steps",
                    "min_robot",
                    "min_obstacle",
                    "collision_steps",
                )
            },
        }

    def restore(self, checkpoint: dict[str, Any]) -> None:
        """Back to the records of :meth:`checkpoint` (arrays are never changed in place once
        recorded, so cutting the lists back is enough)."""
        for name, n in checkpoint["lists"].items():
            del getattr(self, name)[n:]
        for name, n in checkpoint["logs"].items():
            del self.logs[name][n:]
        self._m = checkpoint["m"]
        self._window = list(checkpoint["window"])
        self._pending_goals = list(checkpoint["pending_goals"])
        self.stage_time = dict(checkpoint["stage_time"])
        for name, value in checkpoint["values"].items():
            setattr(self, name, value)

    @contextlib.contextmanager
    def timed(self, stage: str) -> Iterator[None]:
        """Add the wall time of the block to ``stage``'s time of the current iteration."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.stage_time[stage] += time.perf_counter() - t0

    def start_iteration(self, positions: np.ndarray) -> None:
        self.flush()
        self.stage_time = dict.fromkeys(TIMED_STAGES, 0.0)
        self._window = [positions]
        self.stalled_in_iteration = 0

    @property
    def measurements(self) -> np.ndarray:
        """Every measurement so far, ``(M, 5)`` rows iteration, robot, x, y, value (a view)."""
        return self._measurements[: self._m]

    def measured(self, iteration: int, robots: np.ndarray, points: np.ndarray, values) -> None:
        """Append measurements (the buffer doubles when full: O(1) amortised per row)."""
        rows = np.column_stack([np.full(len(points), iteration), robots, points, values])
        end = self._m + len(rows)
        if end > len(self._measurements):
            grown = np.zeros((max(end, 2 * len(self._measurements)), 5))
            grown[: self._m] = self._measurements[: self._m]
            self._measurements = grown
        self._measurements[self._m : end] = rows
        self._m = end

    def routes(self, iteration: int, routes) -> None:
        for i, route in enumerate(routes):
            for k, (x, y) in enumerate(route):
                self.route_rows.append((iteration, i, k, float(x), float(y)))

    def stepped(self, iteration: int, positions: np.ndarray, goals: np.ndarray) -> None:
        """Record one navigation step: its positions now, their clearances and stalls at the
        next :meth:`flush`."""
        self.positions.append(positions)
        self.step_iteration.append(iteration)
        self._pending_goals.append(goals)

    def flush(self) -> None:
        """The clearances and stalled robots of the steps recorded since the last flush, in
        their order: the stalled ones are not at their goal, moved less than
        :data:`STALL_FRACTION` of ``v_max * dt`` per step over the last :data:`STALL_WINDOW`
        steps of the iteration (never :data:`TURN_DISTANCES` times that far away in between),
        and have nobody within :data:`ISOLATION_RADII` radii or are in a deadlock (every robot
        as still and another short of its goal within that reach; one who waits while another
        moves, or alone among parked robots, is not stalled). The least obstacle clearance of
        each of these steps comes from one call and their robot distances from one pass over
        all pairs (per step, the geometry's nearest-edge search and the k-d tree cost more in
        call overhead than in search); each value is the one a query of its step alone
        gives."""
        if not self._pending_goals:
            return
        steps = np.stack(self.positions[-len(self._pending_goals) :])
        goals = np.stack(self._pending_goals)
        obstacle = self._least_clearance(steps)
        near = nearest_distances_of_steps(steps)
        self._pending_goals.clear()
        # the window before these steps, then the steps: step k moved from the positions
        # STALL_WINDOW entries before it, when the iteration has had that many
        seq = np.concatenate([np.stack(self._window), steps]) if self._window else steps
        first = len(seq) - len(steps)  # index of the first pending step in seq
        judged = np.arange(first, len(seq))
        judged = judged[judged >= STALL_WINDOW]
        if len(judged):
            k = judged - first
            moved = seq[judged] - seq[judged - STALL_WINDOW]
            to_goal = steps[k] - goals[k]
            still = _length(moved) < self.stall_distance
            # ... and never went farther than TURN_DISTANCES of it in the window (one that went
            # away and came back, a U-turn of its route or round another robot, is not still;
            # one hovering by its goal is)
            a, i = np.nonzero(still)
            if len(a):
                rows = (judged[a] - STALL_WINDOW)[:, None] + np.arange(1, STALL_WINDOW)[None, :]
                away = seq[rows, i[:, None]] - seq[judged[a] - STALL_WINDOW, i][:, None, :]
                still[a, i] = _length(away).max(axis=1) < TURN_DISTANCES * self.stall_distance
            short = _length(to_goal) >= self._arrival
            reach = ISOLATION_RADII * self.radius
            stalled = still & short & (near[k] > reach)
            # a deadlock: nobody moves anywhere, and robots short of their goals wait for each
            # other (another such within reach)
            for row in np.flatnonzero(np.all(still, axis=1)):
                waiting = np.flatnonzero(short[row])
                if len(waiting) >= 2:
                    p = steps[k[row], waiting]
                    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
                    np.fill_diagonal(d, np.inf)
                    stalled[row, waiting] |= d.min(axis=1) <= reach
            count = int(np.count_nonzero(stalled))
            self.stalled_in_iteration += count
            self.stalled_steps += count
        self._window = list(seq[-STALL_WINDOW:])
        robot = (
            near.min(axis=1) - 2 * self.radius
            if steps.shape[1] > 1
            else np.full(len(steps), np.inf)
        )
        self.min_robot = min(self.min_robot, float(robot.min()))
        self.min_obstacle = min(self.min_obstacle, float(obstacle.min()))
        self.collision_steps += int(np.count_nonzero((robot < 0) | (obstacle < 0)))

    def cost(self, step: int, time_s: float, cost_true: float) -> None:
        """One row of ``cost.csv``: the true coverage cost after navigation step ``step``."""
        normalized = normalized_cost(cost_true, self.initial_cost)
        self.cost_rows.append((step, time_s, cost_true, normalized))

    def log(self, **arrays: np.ndarray) -> None:
        for name, value in arrays.items():
            self.logs[name].append(value)

    def row(self, mission: Mission) -> dict[str, Any]:
        """The metrics row of the iteration just completed, appended and returned."""
        self.flush()
        row: dict[str, Any] = {}
        for reporter in REPORTERS:
            row.update(reporter(mission))
        if tuple(row) != metric_columns(row):
            raise RuntimeError(f"reporters give columns {tuple(row)}, expected {METRIC_COLUMNS}")
        self.rows.append(row)
        return row
