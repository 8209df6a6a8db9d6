"""The A* grid planner: reachable cells, components, A* with string pulling, goal resolution
and geodesic distances (see :mod:`swarmcov.planning` for the graph's construction).

Shapes: points ``(n, 2)``, flat cell indices ``k = j * nx + i`` of the world's ``(ny, nx)`` grid.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..config.rules import NonNegativeFloat, check_arguments
from ..errors import ConfigError
from ..world import World
from .sight import segment_clear

__all__ = ["GridPlanner"]

# Number of nearest reachable cells examined when anchoring a point to the grid; the cell
# containing the point and its 8 neighbours.
_ANCHOR_CANDIDATES = 9

_SQRT2 = math.sqrt(2.0)

# Upper bound on the distance-matrix entries held at once by :meth:`GridPlanner.geodesic_moment`
# (32 MB of float64).
_CHUNK_ENTRIES = 4_000_000
# Shortest-path rows are fixed for a planner's lifetime; keep up to this many bytes of them.
_GEODESIC_CACHE_BYTES = 256 * 2**20


class GridPlanner:
    """A* planner on the 8-connected grid of cells reachable by robots of ``radius``.

    Parameters
    ----------
    world:
        The domain, grid and obstacles.
    radius, clearance:
        Robot radius ``r`` and planning clearance ``c``; reachable cells are
        ``world.reachable(radius, clearance)`` and line of sight uses margin ``r + c``.

    Attributes
    ----------
    reachable: ``(ny, nx)`` bool, the reachable cells.
    graph: ``scipy.sparse.csr_matrix`` ``(ny*nx, ny*nx)``, symmetric edge weights ``spacing`` and
        ``spacing * sqrt(2)``.
    labels: ``(ny, nx)`` int, connected components of ``graph`` among reachable cells, numbered
        from 1 in C order of their first cell; 0 marks unreachable cells.
    margin: ``r + c``.
    """

    @check_arguments
    def __init__(self, world: World, radius: NonNegativeFloat, clearance: NonNegativeFloat) -> None:
        self.world = world
        self.radius = float(radius)
        self.clearance = float(clearance)
        self.margin = self.radius + self.clearance
        self.reachable = world.reachable(self.radius, self.clearance)
        self._reach_flat = self.reachable.ravel()
        self._reach_idx = np.flatnonzero(self._reach_flat)
        if len(self._reach_idx) == 0:
            raise ConfigError(
                f"world: no grid cell is reachable by a robot of radius {radius} with "
                f"clearance {clearance}"
            )
        self.graph = self._build_graph()
        self.labels = self._label_components()
        self._reach_tree = cKDTree(world.centres[self._reach_idx])
        self._comp_trees: dict[int, tuple[cKDTree, np.ndarray]] = {}
        self._comp_nearest: dict[int, np.ndarray] = {}
        self._geodesic_rows: dict[int, np.ndarray] = {}
        self._geodesic_dense: np.ndarray | None = None
        self._geodesic_done = np.zeros(0, dtype=bool)
        g = self.graph
        self._adj_ptr = g.indptr.tolist()
        self._adj_idx = g.indices.tolist()
        self._adj_w = g.data.tolist()

    # ------------------------------------------------------------ construction

    @classmethod
    def from_config(cls, config: Any, world: World) -> GridPlanner:
        """The registry's factory (``planning.method = "astar"``): the robots' radius and
        clearance."""
        return cls(world, config.robots.radius, config.robots.clearance)

    def _build_graph(self) -> sparse.csr_matrix:
        w = self.world
        ny, nx = w.shape
        reach = self.reachable
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        wts: list[np.ndarray] = []
        # forward offsets (dj, di); the reverse edges come from symmetry
        for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
            j0, j1 = 0, ny - dj
            i0, i1 = max(0, -di), nx - max(0, di)
            src = reach[j0:j1, i0:i1]
            dst = reach[j0 + dj : j1 + dj, i0 + di : i1 + di]
            ok = src & dst
            if dj != 0 and di != 0:
                # both orthogonal neighbours: (j, i + di) and (j + dj, i)
                ok &= reach[j0:j1, i0 + di : i1 + di] & reach[j0 + dj : j1 + dj, i0:i1]
            a = idx[j0:j1, i0:i1][ok]
            b = idx[j0 + dj : j1 + dj, i0 + di : i1 + di][ok]
            if len(a):
                clear = segment_clear(w.centres[a], w.centres[b], w.obstacle_set, self.margin)
                a, b = a[clear], b[clear]
            step = w.spacing * (_SQRT2 if (dj != 0 and di != 0) else 1.0)
            rows += [a, b]
            cols += [b, a]
            wts += [np.full(len(a), step), np.full(len(a), step)]
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        return sparse.csr_matrix((np.concatenate(wts), (r, c)), shape=(ny * nx, ny * nx))

    def _label_components(self) -> np.ndarray:
        _, raw = csgraph.connected_components(self.graph, directed=False)
        raw_reach = raw[self._reach_idx]
        # renumber from 1 in order of first appearance (C order), 0 for unreachable cells
        _, first = np.unique(raw_reach, return_index=True)
        order = np.argsort(first)
        new_of_raw = np.zeros(raw.max() + 1, dtype=int)
        new_of_raw[raw_reach[first[order]]] = np.arange(1, len(order) + 1)
        labels = np.zeros(self.world.ny * self.world.nx, dtype=int)
        labels[self._reach_idx] = new_of_raw[raw_reach]
        labels = labels.reshape(self.world.shape)
        labels.setflags(write=False)
        return labels

    def _component_tree(self, label: int) -> tuple[cKDTree, np.ndarray]:
        if label not in self._comp_trees:
            cells = np.flatnonzero(self.labels.ravel() == label)
            if len(cells) == 0:
                raise ValueError(f"no component with label {label}")
            self._comp_trees[label] = (cKDTree(self.world.centres[cells]), cells)
        return self._comp_trees[label]

    # ------------------------------------------------------------ anchoring
    def _anchor(self, points: np.ndarray, label: np.ndarray | None = None) -> np.ndarray:
        """Flat index of the reachable cell each point is anchored to, ``(n,)``.

        The nearest reachable cell (restricted to component ``label[k]`` when given) that is in
        line of sight of the point with margin ``r + c``; else one in line of sight with margin
        ``r`` (a robot may stand closer than ``r + c`` to an obstacle); else the nearest.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        n = len(pts)
        out = np.empty(n, dtype=int)
        if n == 0:
            return out
        groups: list[tuple[np.ndarray, cKDTree, np.ndarray]]
        if label is None:
            groups = [(np.arange(n), self._reach_tree, self._reach_idx)]
        else:
            lab = np.asarray(label, dtype=int).reshape(n)
            groups = [
                (np.flatnonzero(lab == v), *self._component_tree(int(v))) for v in np.unique(lab)
            ]
        for rows, tree, cells in groups:
            k = min(_ANCHOR_CANDIDATES, len(cells))
            _, nn = tree.query(pts[rows], k=k)
            cand = cells[np.asarray(nn).reshape(len(rows), k)]  # (g, k), nearest first
            p_rep = np.repeat(pts[rows], k, axis=0)
            c_pts = self.world.centres[cand.ravel()]
            choice = np.zeros(len(rows), dtype=int)
            done = np.zeros(len(rows), dtype=bool)
            for m in (self.margin, self.radius):
                vis = segment_clear(p_rep, c_pts, self.world.obstacle_set, m).reshape(len(rows), k)
                has = vis.any(axis=1) & ~done
                choice[has] = np.argmax(vis[has], axis=1)
                done |= has
            out[rows] = cand[np.arange(len(rows)), choice]
        return out

    def component_of(self, point: np.ndarray) -> int:
        """Component label (>= 1) of the reachable cell ``point`` is anchored to.

        That is the cell the robot stands on when it is reachable and in line of sight, else
        the nearest reachable cell in line of sight, else the nearest reachable cell.
        """
        return int(self.components_of(np.asarray(point, dtype=float).reshape(1, 2))[0])

    def components_of(self, points: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`component_of`, ``(n,)`` int."""
        return self.labels.ravel()[self._anchor(points)]

    def standable(self, points: np.ndarray) -> np.ndarray:
        """Whether a robot centred at each point keeps ``r + c`` from obstacles and ``r`` from
        the boundary, ``(n,)`` bool (the pointwise version of ``world.reachable``)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        return (self.world.obstacle_clearance(pts) >= self.margin) & (
            self.world.boundary_clearance(pts) >= self.radius
        )

    # ------------------------------------------------------------ goals
    def resolve_goal(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The goal itself when it is reachable from ``start``, else the centre of the nearest
        reachable cell of the start's component. ``(2,)``.

        A goal is reachable from ``start`` when a robot can stand on it (:meth:`standable`)
        and it belongs to the same component (:meth:`component_of`). Goals inside an inflated
        obstacle, outside the domain or in another component are moved.
        """
        s = np.asarray(start, dtype=float).reshape(1, 2)
        g = np.asarray(goal, dtype=float).reshape(1, 2)
        return self.resolve_goals(s, g)[0]

    def resolve_goals(self, starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`resolve_goal`, ``(n, 2)``."""
        s = np.asarray(starts, dtype=float).reshape(-1, 2)
        g = np.array(goals, dtype=float).reshape(-1, 2)
        if len(s) != len(g):
            raise ValueError(f"resolve_goals: {len(s)} starts but {len(g)} goals")
        comp = self.components_of(s)
        ok = self.standable(g) & (self.components_of(g) == comp)
        for v in np.unique(comp[~ok]):
            rows = np.flatnonzero(~ok & (comp == v))
            tree, cells = self._component_tree(int(v))
            _, nn = tree.query(g[rows])
            g[rows] = self.world.centres[cells[np.asarray(nn)]]
        return g

    # ------------------------------------------------------------ search
    def astar(self, start_cell: int, goal_cell: int) -> list[int] | None:
        """Shortest 8-connected path of flat cell indices from ``start_cell`` to ``goal_cell``.

        A* with the octile heuristic on :attr:`graph`. Returns ``None`` when ``goal_cell`` is
        not reachable from ``start_cell`` (or either is not a reachable cell).
        """
        n_cells = self.world.nx * self.world.ny
        s, t = int(start_cell), int(goal_cell)
        if not (0 <= s < n_cells and 0 <= t < n_cells):
            raise ValueError(f"astar: cell indices must be in [0, {n_cells}), got {s}, {t}")
        if not (self._reach_flat[s] and self._reach_flat[t]):
            return None
        if self.labels.flat[s] != self.labels.flat[t]:
            return None
        nx = self.world.nx
        h_step = self.world.spacing
        diag_extra = (_SQRT2 - 2.0) * h_step
        tj, ti = divmod(t, nx)

        def heuristic(k: int) -> float:
            j, i = divmod(k, nx)
            dx = abs(i - ti)
            dy = abs(j - tj)
            return h_step * (dx + dy) + diag_extra * min(dx, dy)

        ptr, nbr, wt = self._adj_ptr, self._adj_idx, self._adj_w
        g_cost = {s: 0.0}
        parent = {s: -1}
        closed: set[int] = set()
        heap = [(heuristic(s), 0.0, s)]
        while heap:
            _, g_u, u = heapq.heappop(heap)
            if u in closed:
                continue
            if u == t:
                path = [u]
                while parent[path[-1]] >= 0:
                    path.append(parent[path[-1]])
                return path[::-1]
            closed.add(u)
            for e in range(ptr[u], ptr[u + 1]):
                v = nbr[e]
                if v in closed:
                    continue
                g_v = g_u + wt[e]
                if g_v < g_cost.get(v, math.inf):
                    g_cost[v] = g_v
                    parent[v] = u
                    heapq.heappush(heap, (g_v + heuristic(v), g_v, v))
        return None

    def path_cost(self, path: Sequence[int]) -> float:
        """Sum of the edge weights along a cell path; raises if two cells are not adjacent."""
        p = np.asarray(path, dtype=int)
        if len(p) < 2:
            return 0.0
        w = np.asarray(self.graph[p[:-1], p[1:]]).ravel()
        if np.any(w <= 0):
            raise ValueError("path_cost: consecutive cells are not joined by a graph edge")
        return float(w.sum())

    # ------------------------------------------------------------ planning
    def _string_pull(self, start: np.ndarray, seq: np.ndarray) -> np.ndarray:
        """Reduce ``seq`` (cell centres then the goal, ``(L, 2)``) to the points where the line
        of sight from the last waypoint breaks, starting at ``start``; ends with ``seq[-1]``."""
        obstacles = self.world.obstacle_set
        last = len(seq) - 1
        anchor = start
        pos = 0
        out: list[np.ndarray] = []
        while True:
            vis = segment_clear(anchor[None, :], seq[pos:], obstacles, self.margin)
            if not vis[0]:
                w = pos  # only possible for start -> first cell or last cell -> goal
            elif vis.all():
                w = last
            else:
                w = pos + int(np.argmin(vis)) - 1
            out.append(seq[w])
            if w == last:
                return np.asarray(out)
            anchor = seq[w]
            pos = w + 1

    def plan(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Waypoints ``(k, 2)`` from ``start`` to the (resolved) goal.

        The goal is first moved by :meth:`resolve_goal` (unchanged when reachable). If the
        straight segment is clear with margin ``r + c`` the route is ``[goal]``. Otherwise A*
        runs from the start's anchor cell (:meth:`component_of`) to the goal's anchor cell in
        the same component, and the path is string-pulled to the cell centres where the line of
        sight breaks, ending with the exact goal.
        """
        return self.plan_many(
            np.asarray(start, dtype=float).reshape(1, 2),
            np.asarray(goal, dtype=float).reshape(1, 2),
        )[0]

    def plan_many(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray]:
        """:meth:`plan` for ``n`` robots; the line-of-sight test is vectorised and A* runs only
        for blocked robots. Returns a list of ``(k_i, 2)`` arrays."""
        s = np.asarray(starts, dtype=float).reshape(-1, 2)
        g = self.resolve_goals(s, goals)
        clear = segment_clear(s, g, self.world.obstacle_set, self.margin)
        routes: list[np.ndarray] = [g[k : k + 1].copy() for k in range(len(s))]
        blocked = np.flatnonzero(~clear)
        if len(blocked) == 0:
            return routes
        s_cells = self._anchor(s[blocked])
        comp = self.labels.ravel()[s_cells]
        g_cells = self._anchor(g[blocked], comp)
        centres = self.world.centres
        for k, sc, gc in zip(blocked, s_cells, g_cells, strict=True):
            path = self.astar(int(sc), int(gc))
            if path is None:  # cannot happen: both cells are in the same component
                raise RuntimeError(f"no path between cells {sc} and {gc} of one component")
            seq = np.vstack([centres[path], g[k]])
            routes[k] = self._string_pull(s[k], seq)
        return routes

    # ------------------------------------------------------------ geodesics
    def geodesic_voronoi(
        self, generators: np.ndarray, mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Labels ``(ny, nx)`` of the cells of ``mask`` (default free) by the generator
        ``(n, 2)`` nearest by path (:func:`~swarmcov.planning.cells.geodesic_voronoi`)."""
        from .cells import geodesic_voronoi

        return geodesic_voronoi(self, generators, mask)

    def geodesic(self, sources: np.ndarray) -> np.ndarray:
        """Shortest-path distances through reachable cells from each source cell, ``(s, ny*nx)``.

        ``sources`` are flat indices of reachable cells. Entries are ``inf`` for cells that are
        not reachable or lie in another component.
        """
        src = self._check_sources(sources)
        n_cells = self.world.nx * self.world.ny
        if len(src) == 0:
            return np.zeros((0, n_cells))
        return self._geodesic_block(src, None)

    def _geodesic_block(self, src: np.ndarray, cols: np.ndarray | None) -> np.ndarray:
        """Rows ``src`` (and columns ``cols``, or all) of the all-pairs distance matrix, computed
        by Dijkstra on first use and kept: a dense matrix when it fits the cache budget, else
        the most recent rows."""
        n_cells = self.world.nx * self.world.ny
        if n_cells * n_cells * 8 <= _GEODESIC_CACHE_BYTES:
            if self._geodesic_dense is None:
                self._geodesic_dense = np.empty((n_cells, n_cells))
                self._geodesic_done = np.zeros(n_cells, dtype=bool)
            missing = np.unique(src[~self._geodesic_done[src]])
            if len(missing):
                self._geodesic_dense[missing] = np.atleast_2d(
                    csgraph.dijkstra(self.graph, directed=True, indices=missing)
                )
                self._geodesic_done[missing] = True
            if cols is None:
                return self._geodesic_dense[src]
            return self._geodesic_dense[np.ix_(src, cols)]
        cache = self._geodesic_rows
        known = {int(k): cache[int(k)] for k in np.unique(src) if int(k) in cache}
        missing = np.array(sorted(set(src.tolist()) - known.keys()), dtype=int)
        if len(missing):
            rows = np.atleast_2d(csgraph.dijkstra(self.graph, directed=True, indices=missing))
            budget = max(1, _GEODESIC_CACHE_BYTES // (8 * n_cells))
            for k, row in zip(missing.tolist(), rows, strict=True):
                row.setflags(write=False)
                known[k] = row
                cache[k] = row
                while len(cache) > budget:  # oldest first: deterministic
                    del cache[next(iter(cache))]
        block = np.stack([known[int(k)] for k in src])
        return block if cols is None else block[:, cols]

    def geodesic_to_cells(self, sources: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Distances from each source cell to each target cell, ``(s, t)``, all finite.

        For a target ``c`` in the source's component this is the geodesic distance. For any
        other target (free but not reachable, an obstacle cell, or in another component) it is
        ``d(q, c') + |c' - c|`` with ``c'`` the reachable cell of the source's component nearest
        to ``c`` (Euclidean).
        """
        src = self._check_sources(sources)
        tgt = np.asarray(cells, dtype=int).ravel()
        n_cells = self.world.nx * self.world.ny
        if np.any((tgt < 0) | (tgt >= n_cells)):
            raise ValueError(f"geodesic_to_cells: cell indices must be in [0, {n_cells})")
        out = np.empty((len(src), len(tgt)))
        if len(src) == 0 or len(tgt) == 0:
            return out
        comp = self.labels.ravel()[src]
        centres = self.world.centres
        for v in np.unique(comp):
            rows = np.flatnonzero(comp == v)
            near = self._nearest_in_component(int(v))[tgt]
            extra = np.linalg.norm(centres[near] - centres[tgt], axis=1)
            out[rows] = self._geodesic_block(src[rows], near) + extra[None, :]
        return out

    def geodesic_moment(
        self, sources: np.ndarray, cells: np.ndarray, weights: np.ndarray
    ) -> np.ndarray:
        """``sum_c weights[c] * d(q, c)^2`` for each source cell ``q``, ``(s,)``.

        ``d`` is :meth:`geodesic_to_cells`; sources are processed in chunks so that memory
        stays bounded on fine grids. This is the objective of the moved centroid
        ``argmin_q sum_c phi(c) d(c, q)^2`` (method notes, section 3).
        """
        src = self._check_sources(sources)
        tgt = np.asarray(cells, dtype=int).ravel()
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape != tgt.shape:
            raise ValueError(f"geodesic_moment: {len(tgt)} cells but {len(w)} weights")
        chunk = max(1, _CHUNK_ENTRIES // (self.world.nx * self.world.ny))
        out = np.empty(len(src))
        for lo in range(0, len(src), chunk):
            d = self.geodesic_to_cells(src[lo : lo + chunk], tgt)
            out[lo : lo + chunk] = (d * d) @ w
        return out

    def _nearest_in_component(self, label: int) -> np.ndarray:
        """For every grid cell, the flat index of the nearest reachable cell of component
        ``label`` (itself for its own cells), ``(ny*nx,)``."""
        if label not in self._comp_nearest:
            tree, cells = self._component_tree(label)
            _, nn = tree.query(self.world.centres)
            near = cells[np.asarray(nn)]
            own = self.labels.ravel() == label
            near[own] = np.flatnonzero(own)
            self._comp_nearest[label] = near
        return self._comp_nearest[label]

    def _check_sources(self, sources: np.ndarray) -> np.ndarray:
        src = np.asarray(sources, dtype=int).ravel()
        n_cells = self.world.nx * self.world.ny
        if np.any((src < 0) | (src >= n_cells)):
            raise ValueError(f"geodesic: source indices must be in [0, {n_cells})")
        bad = src[~self._reach_flat[src]]
        if len(bad):
            raise ValueError(f"geodesic: source cells {bad.tolist()} are not reachable")
        return src
