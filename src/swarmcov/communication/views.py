"""Each robot's own estimator (``estimation.sharing = "flooding"``): fed exactly the
measurements the robot holds (its own and those it received, :class:`~.network.Network`), in
the order it got them, and read at each decision."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..controllers import Observation
from ..mission.blas import one_blas_thread
from ..mission.state import readonly
from .network import Network

if TYPE_CHECKING:  # pragma: no cover
    from ..mission import Mission

__all__ = ["RobotEstimators", "disagreement", "local_views"]


class RobotEstimators:
    """One estimator per robot, built by ``new_estimator()``, fed from ``network``."""

    def __init__(self, network: Network, new_estimator: Callable[[], Any]) -> None:
        self.network = network
        self._new = new_estimator
        n = network.n
        self.estimators = [new_estimator() for _ in range(n)]
        self.fed = np.zeros(n, dtype=np.int64)
        # each robot's calls in order: (first, end) entries of its holdings added, None a read
        self.calls: list[list[tuple[int, int] | None]] = [[] for _ in range(n)]

    def posterior(self, robot: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot ``robot``'s posterior mean and variance on the grid (flat), after adding what
        it has received since its last read."""
        est, net = self.estimators[robot], self.network
        end = net.held(robot)
        first = int(self.fed[robot])
        if end > first:
            self._add(est, net.holds(robot)[first:end])
            self.calls[robot].append((first, end))
            self.fed[robot] = end
        self.calls[robot].append(None)
        return est.grid_mean_variance()

    def _add(self, estimator: Any, ids: np.ndarray) -> None:
        rows = self.network.store[ids]
        estimator.add(np.ascontiguousarray(rows[:, 2:4]), np.ascontiguousarray(rows[:, 4]))

    def checkpoint(self) -> tuple[list[int], np.ndarray]:
        return [len(c) for c in self.calls], self.fed.copy()

    def restore(self, saved: tuple[list[int], np.ndarray]) -> None:
        """Back to ``saved``: a robot's estimator that was called since is rebuilt by replaying
        its calls (the network must be restored first: its holdings only grow, so the replayed
        ones are the same)."""
        lengths, fed = saved
        self.fed = fed.copy()
        for robot, length in enumerate(lengths):
            calls = self.calls[robot]
            if len(calls) == length:
                continue
            del calls[length:]
            with one_blas_thread():
                est = self._new()
                held = self.network.holds(robot)
                for call in calls:
                    if call is None:
                        est.grid_mean_variance()
                    else:
                        self._add(est, held[call[0] : call[1]])
            self.estimators[robot] = est


def local_views(mission: Mission, it: int) -> tuple[tuple[Observation, ...], np.ndarray]:
    """Each robot's own observation at iteration ``it`` and every robot's posterior mean
    ``(n, ny, nx)``.

    Robot ``i`` sees its own posterior (:class:`RobotEstimators`) and the partition, by the
    mission's partition stage, of the generators it knows: its own and the last heard of the
    others (:meth:`Network.view`); the positions are its own and the last heard; ``arrived``
    its own, and for the others whether their last heard position is within
    ``navigation.delta`` of their last heard goal; ``explore`` its own (the others' are not on
    the radio: False); ``measurements`` the rows it holds. The mission's centroids become each
    robot's own centroid (its next generator). Once the variance threshold is met nobody
    decides: no observation."""
    m = mission
    s, n, net, estimators = m._state, len(m._state.positions), m.network, m.robot_estimators
    assert net is not None and estimators is not None
    means, views = [], []
    own_centroids, own_raw = s.centroids.copy(), s.raw_centroids.copy()
    own_moved = np.array(s.moved, dtype=bool)
    rc, nc = m.config.robots, m.config.navigation
    for i in range(n):
        mean, var = estimators.posterior(i)
        mean, var = mean.reshape(m.world.shape), var.reshape(m.world.shape)
        means.append(mean)
        if m._below_threshold:
            continue
        v = net.view(i, s.steps, s.positions, s.goals, s.generators)
        gens = m.partition.generators(it, v["positions"], v["generators"])
        comp = m.planner.components_of(v["positions"])
        density = np.clip(mean, 0.0, None)
        cells = m.partition.split(gens, density, m.space.reachable, comp)
        arrived = np.linalg.norm(v["positions"] - v["goals"], axis=1) < nc.delta
        arrived[i] = s.arrived[i]
        explore = np.zeros(n, dtype=bool)
        explore[i] = s.explore[i]
        own_centroids[i], own_raw[i] = cells.centroids[i], cells.raw_centroids[i]
        own_moved[i] = cells.moved[i]
        views.append(
            Observation(
                world=m.world,
                radius=rc.radius,
                clearance=rc.clearance,
                iteration=it,
                positions=readonly(v["positions"]),
                mean=readonly(mean),
                variance=readonly(var),
                density=readonly(density),
                labels=readonly(cells.labels),
                centroids=readonly(cells.centroids),
                raw_centroids=readonly(cells.raw_centroids),
                reachable=readonly(m.space.reachable),
                components=readonly(m.space.components),
                robot_components=readonly(comp),
                arrived=readonly(arrived),
                explore=readonly(explore),
                keep_decisions=bool(m.strategy.keeps_decisions and it > 1),
                truth=readonly(m.truth),
                measurements=readonly(net.store[net.holds(i)]),
            )
        )
    if views:
        s.centroids, s.raw_centroids, s.moved = own_centroids, own_raw, own_moved
    return tuple(views), np.array(means)


def disagreement(means: np.ndarray, free: np.ndarray) -> float:
    """The robots' disagreement: the mean over pairs ``i < j`` of the RMSE over the free cells
    between their posterior means ``means (n, ny, nx)`` (0 for one robot)."""
    m = np.asarray(means)[:, free]
    n = len(m)
    if n < 2:
        return 0.0
    total = 0.0
    for i in range(n - 1):
        d = m[i + 1 :] - m[i]
        total += float(np.sqrt(np.mean(d * d, axis=1)).sum())
    return total / (n * (n - 1) / 2)
