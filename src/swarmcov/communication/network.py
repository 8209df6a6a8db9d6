"""The radio network of a mission: who holds which measurement, what each robot last heard of
the others, and every message sent, lost and delivered.

The network's clock is the navigation step. At each step ``t`` the mission calls
:meth:`Network.round` once, with the robots' positions at ``t`` and after the measurements
taken at ``t`` (:meth:`Network.measured`). A round:

1. **links**: the model's link graph at the positions (:meth:`~.models.Disk.links`);
2. **queues**: for every link ``i -> j``, robot ``i`` queues one *beacon* (its position, goal
   and Voronoi generator, read when the beacon is sent; at most one beacon to ``j`` waits in
   the queue, so a beacon always carries the newest state) and, store and forward (flooding),
   every measurement it holds that it has not yet queued for ``j``, except those it received
   from ``j``: each measurement crosses each directed link at most once, and a lost one is not
   sent again over that link (there are no acknowledgements; it may still reach ``j`` by
   another robot);
3. **sending**: each robot sends, oldest first, the queued messages whose link is up now, at
   most ``bandwidth`` of them; the others wait (a message to a robot out of range waits until
   it is in range again). Each message sent is lost with probability ``loss_probability``,
   one draw of the mission's generator per message sent (no draw when it is 0);
4. **delivery**: a message sent at step ``t`` is delivered at the round of step
   ``t + latency_steps``, in range or not by then (it was on the air at ``t``). What robot
   ``j`` receives at step ``t`` it forwards from step ``t + 1`` on (one hop per step).

Messages and bytes are counted per robot and step: sent (lost ones included), lost (by their
sender) and received (duplicates included: a robot may receive a measurement it already holds
by another path). Sizes are :data:`MEASUREMENT_BYTES` and :data:`BEACON_BYTES`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "BEACON_BYTES",
    "HEADER_BYTES",
    "MEASUREMENT_BYTES",
    "Network",
    "component_count",
]

#: Every message's header: kind (1 byte), flags (1), sender (2), receiver (2), length (2).
HEADER_BYTES = 8
#: A measurement: header, its id (4 bytes), the robot that took it (2), its iteration (2),
#: then x, y and the value as float64.
MEASUREMENT_BYTES = HEADER_BYTES + 8 + 3 * 8
#: A beacon: header, then the sender's position, goal and generator as float64.
BEACON_BYTES = HEADER_BYTES + 6 * 8

_BEACON = -1  # the measurement id of a beacon in the queue and in flight


class Network:
    """The network of ``n`` robots starting at ``positions (n, 2)`` under ``model``.

    Every robot starts knowing every robot's start position (the deployment plan), as its
    last heard position, goal and generator, of age "never heard" (``heard_step == -1``).

    State (read it, do not write it): ``store (M, 5)`` every measurement taken, rows
    iteration, robot, x, y, value (ids are row numbers); ``holds(i)``: the ids robot ``i``
    holds, in the order it got them; ``source (n, M)``: who gave robot ``i`` measurement ``m``
    (``i`` itself for its own; -1: not held); ``arrival (n, M)``: the step it got it (-1);
    ``heard_positions``, ``heard_goals``, ``heard_generators (n, n, 2)``: what robot ``i``
    last heard of robot ``j`` (row ``i``), ``heard_step (n, n)``: the step that beacon was
    sent (-1: never heard).
    """

    def __init__(self, model: Any, positions: np.ndarray) -> None:
        p = np.array(positions, dtype=float).reshape(-1, 2)
        n = len(p)
        self.model = model
        self.n = n
        self._m = 0  # measurements in the store
        cap = 64
        self._store = np.zeros((cap, 5))
        # (n, M) int32 each: memory 12 bytes per robot and measurement
        self.source = np.full((n, cap), -1, dtype=np.int32)
        self.arrival = np.full((n, cap), -1, dtype=np.int32)
        self._log = np.zeros((n, cap), dtype=np.int32)
        self._loglen = np.zeros(n, dtype=np.int64)
        self._cursor = np.zeros((n, n), dtype=np.int64)
        self._queue = np.zeros((0, 4), dtype=np.int64)  # src, dst, step queued, id
        self._beacon_queued = np.zeros((n, n), dtype=bool)
        self._flight = np.zeros((0, 5), dtype=np.int64)  # arrive, src, dst, id, step sent
        self._payload = np.zeros((0, 6))
        self.heard_positions = np.repeat(p[None], n, axis=0)
        self.heard_goals = self.heard_positions.copy()
        self.heard_generators = self.heard_positions.copy()
        self.heard_step = np.full((n, n), -1, dtype=np.int64)
        #: one row per round: (step, links, components) and the per-robot counts
        self.rounds: list[tuple[int, int, int]] = []
        self.counts: list[np.ndarray] = []  # (5, n) int64: sent, lost, received msgs; bytes
        # the last round's link graph, its number of links and of connected components
        self._graph: tuple[np.ndarray, int, int] = (np.zeros((n, n), dtype=bool), 0, n)

    # ------------------------------------------------------------------ state
    @property
    def store(self) -> np.ndarray:
        return self._store[: self._m]

    def holds(self, robot: int) -> np.ndarray:
        """The ids of the measurements ``robot`` holds, in the order it got them."""
        return self._log[robot, : self._loglen[robot]]

    def held(self, robot: int) -> int:
        return int(self._loglen[robot])

    def checkpoint(self) -> dict[str, Any]:
        """What :meth:`restore` needs to go back here: the small state copied, the lengths of
        what only grows (the store, the robots' holdings, the rounds)."""
        small: tuple[str, ...] = (
            "_queue",
            "_beacon_queued",
            "_flight",
            "_payload",
            "_cursor",
            "_loglen",
        )
        small += ("heard_positions", "heard_goals", "heard_generators", "heard_step")
        saved = {k: getattr(self, k).copy() for k in small}
        saved.update(_m=self._m, rounds=len(self.rounds), _graph=self._graph)
        return saved

    def restore(self, saved: dict[str, Any]) -> None:
        """Back to a :meth:`checkpoint`: what robots got since is forgotten."""
        for r in range(self.n):
            later = self._log[r, saved["_loglen"][r] : self._loglen[r]]
            self.source[r, later] = -1
            self.arrival[r, later] = -1
        self._store[saved["_m"] : self._m] = 0.0
        for k, v in saved.items():
            if k == "rounds":
                del self.rounds[v:]
                del self.counts[v:]
            elif isinstance(v, np.ndarray):
                setattr(self, k, v.copy())
            else:
                setattr(self, k, v)

    def _grow(self, need: int) -> None:
        cap = self._store.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)

        def wider(a: np.ndarray, fill: int) -> np.ndarray:
            out = np.full((a.shape[0], new), fill, dtype=a.dtype)
            out[:, :cap] = a
            return out

        store = np.zeros((new, 5))
        store[:cap] = self._store
        self._store = store
        self.source = wider(self.source, -1)
        self.arrival = wider(self.arrival, -1)
        self._log = wider(self._log, 0)

    def _append_log(self, robots: np.ndarray, ids: np.ndarray) -> None:
        """Append ``ids[k]`` to the log of ``robots[k]``, in order."""
        for r in np.unique(robots):
            take = ids[robots == r]
            start = self._loglen[r]
            self._log[r, start : start + len(take)] = take
            self._loglen[r] = start + len(take)

    # ------------------------------------------------------------------ events
    def measured(self, rows: np.ndarray, step: int) -> None:
        """Measurements ``rows (k, 5)`` (iteration, robot, x, y, value) taken at ``step``: each
        robot holds its own."""
        rows = np.asarray(rows, dtype=float).reshape(-1, 5)
        k = len(rows)
        if not k:
            return
        self._grow(self._m + k)
        ids = np.arange(self._m, self._m + k)
        self._store[ids] = rows
        self._m += k
        robots = rows[:, 1].astype(np.int64)
        self.source[robots, ids] = robots
        self.arrival[robots, ids] = step
        self._append_log(robots, ids)

    def round(
        self,
        step: int,
        positions: np.ndarray,
        goals: np.ndarray,
        generators: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        """One round at navigation ``step`` (see the module's docstring)."""
        n, model = self.n, self.model
        links = np.asarray(model.links(positions), dtype=bool)
        entries = self._new_entries(links, step)
        queue = np.concatenate([self._queue, entries]) if len(entries) else self._queue
        up = links[queue[:, 0], queue[:, 1]]
        chosen = np.flatnonzero(up)
        if model.bandwidth is not None and len(chosen):
            chosen = chosen[_rank_within(queue[chosen, 0]) < model.bandwidth]
        sent = queue[chosen]
        self._queue = np.delete(queue, chosen, axis=0)
        beacon = sent[:, 3] == _BEACON
        self._beacon_queued[sent[beacon, 0], sent[beacon, 1]] = False
        size = np.where(beacon, BEACON_BYTES, MEASUREMENT_BYTES)
        counts = np.zeros((6, n), dtype=np.int64)
        counts[0] = np.bincount(sent[:, 0], minlength=n)
        counts[3] = np.bincount(sent[:, 0], weights=size, minlength=n).astype(np.int64)
        keep = np.ones(len(sent), dtype=bool)
        if model.loss_probability > 0 and len(sent):
            keep = rng.random(len(sent)) >= model.loss_probability
        counts[1] = np.bincount(sent[~keep, 0], minlength=n)
        counts[4] = np.bincount(sent[~keep, 0], weights=size[~keep], minlength=n).astype(np.int64)
        sent = sent[keep]
        src = sent[:, 0]
        payload = np.zeros((len(sent), 6))
        b = sent[:, 3] == _BEACON
        payload[b, 0:2] = positions[src[b]]
        payload[b, 2:4] = goals[src[b]]
        payload[b, 4:6] = generators[src[b]]
        arrive = np.full(len(sent), step + model.latency_steps, dtype=np.int64)
        flight = np.column_stack([arrive, src, sent[:, 1], sent[:, 3], np.full(len(sent), step)])
        self._flight = np.concatenate([self._flight, flight.astype(np.int64)])
        self._payload = np.concatenate([self._payload, payload])
        self._deliver(step, counts)
        if self.rounds and np.array_equal(links, self._graph[0]):
            n_links, components = self._graph[1], self._graph[2]
        else:
            n_links, components = int(links.sum()) // 2, component_count(links)
            self._graph = (links, n_links, components)
        self.rounds.append((int(step), n_links, components))
        self.counts.append(counts)

    def _new_entries(self, links: np.ndarray, step: int) -> np.ndarray:
        """The messages queued at this round, in order: the beacons, then each robot's new
        measurements per link, oldest first."""
        bi, bj = np.nonzero(links & ~self._beacon_queued)
        self._beacon_queued[bi, bj] = True
        parts = [np.column_stack([bi, bj, np.full(len(bi), step), np.full(len(bi), _BEACON)])]
        pending = links & (self._cursor < self._loglen[:, None])
        for i in np.flatnonzero(pending.any(axis=1)):
            ln = self._loglen[i]
            for j in np.flatnonzero(pending[i]):
                ids = self._log[i, self._cursor[i, j] : ln]
                ids = ids[self.source[i, ids] != j]  # not back to the robot it came from
                self._cursor[i, j] = ln
                if len(ids):
                    parts.append(
                        np.column_stack(
                            [
                                np.full(len(ids), i),
                                np.full(len(ids), j),
                                np.full(len(ids), step),
                                ids,
                            ]
                        )
                    )
        return np.concatenate(parts).astype(np.int64).reshape(-1, 4)

    def _deliver(self, step: int, counts: np.ndarray) -> None:
        due = self._flight[:, 0] <= step
        if not np.any(due):
            return
        got, payload = self._flight[due], self._payload[due]
        self._flight, self._payload = self._flight[~due], self._payload[~due]
        n = self.n
        beacon = got[:, 3] == _BEACON
        size = np.where(beacon, BEACON_BYTES, MEASUREMENT_BYTES)
        counts[2] = np.bincount(got[:, 2], minlength=n)
        counts[5] = np.bincount(got[:, 2], weights=size, minlength=n).astype(np.int64)
        b, pb = got[beacon], payload[beacon]
        self.heard_positions[b[:, 2], b[:, 1]] = pb[:, 0:2]
        self.heard_goals[b[:, 2], b[:, 1]] = pb[:, 2:4]
        self.heard_generators[b[:, 2], b[:, 1]] = pb[:, 4:6]
        self.heard_step[b[:, 2], b[:, 1]] = b[:, 4]
        m = got[~beacon]
        if not len(m):
            return
        key = m[:, 2] * self._store.shape[0] + m[:, 3]
        _, first = np.unique(key, return_index=True)
        m = m[np.sort(first)]  # one copy of each (robot, measurement), in arrival order
        m = m[self.source[m[:, 2], m[:, 3]] < 0]  # new to the robot
        self.source[m[:, 2], m[:, 3]] = m[:, 1]
        self.arrival[m[:, 2], m[:, 3]] = step
        self._append_log(m[:, 2], m[:, 3])

    # ------------------------------------------------------------------ views
    def view(
        self, robot: int, step: int, positions: np.ndarray, goals: np.ndarray, generators: Any
    ) -> dict[str, np.ndarray]:
        """What ``robot`` knows at ``step``: every robot's last heard position, goal and
        generator (its own exact: ``positions``, ``goals``, ``generators`` are the mission's)
        and their age in steps (0 for itself; ``-1``: never heard, the start known from the
        deployment plan)."""
        pos = self.heard_positions[robot].copy()
        goal = self.heard_goals[robot].copy()
        gen = self.heard_generators[robot].copy()
        pos[robot], goal[robot], gen[robot] = positions[robot], goals[robot], generators[robot]
        heard = self.heard_step[robot]
        age = np.where(heard >= 0, step - heard, -1)
        age[robot] = 0
        return {"positions": pos, "goals": goal, "generators": gen, "age": age}

    def arrays(self, steps: int) -> dict[str, np.ndarray]:
        """The counts as arrays over the ``steps + 1`` steps of the trajectory: ``(S, n)``
        int64 ``sent_messages``, ``lost_messages``, ``received_messages`` and the same in
        bytes; ``(S,)`` ``links`` (undirected) and ``components`` of the link graph (-1 at a
        step without a round: the last one, when the mission ended there)."""
        s, n = steps + 1, self.n
        counts = np.zeros((6, s, n), dtype=np.int64)
        links = np.full(s, -1, dtype=np.int64)
        components = np.full(s, -1, dtype=np.int64)
        for (step, nl, nc), c in zip(self.rounds, self.counts, strict=True):
            if step < s:
                counts[:, step] = c
                links[step], components[step] = nl, nc
        names = ("sent_messages", "lost_messages", "received_messages")
        out = {name: counts[k] for k, name in enumerate(names)}
        out.update(
            {name.replace("messages", "bytes"): counts[k + 3] for k, name in enumerate(names)}
        )
        out["links"], out["components"] = links, components
        return out


def component_count(links: np.ndarray) -> int:
    """The number of connected components of the undirected graph ``links (n, n)`` bool: each
    node's label is the least index it reaches, spread along the links until nothing changes
    (at most the graph's diameter passes of ``O(n^2)``)."""
    n = len(links)
    labels = np.arange(n)
    while True:
        heard = np.where(links, labels[None, :], n).min(axis=1, initial=n)
        new = np.minimum(labels, heard)
        if np.array_equal(new, labels):
            return int(len(np.unique(labels)))
        labels = new


def _rank_within(groups: np.ndarray) -> np.ndarray:
    """Each entry's rank among the entries of its group, in order (0 for the first)."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    starts = np.searchsorted(g, g, side="left")
    rank = np.empty(len(groups), dtype=np.int64)
    rank[order] = np.arange(len(groups)) - starts
    return rank
