"""Partition stage: grid Voronoi cells, masses and centroids, relocation, coverage cost.

Implements the "Compute Voronoi and Centroid" block of the paper's Algorithm 1 with the
readings of the method notes, section 3:

- every cell of a mask (default: the free cells) belongs to its nearest generator; the cell
  ``V_i^new`` is ``V_i`` minus the obstacles because only free cells are labelled (or, with
  ``cells = "geodesic"``, to the generator nearest by path, so that cells stay connected);
- mass and centroid use the density clipped below at 0 (a GP mean can be negative); an empty or
  massless cell keeps its generator as centroid;
- a centroid the robot cannot reach moves to ``argmin_q sum_c phi(c) d(c, q)^2`` over reachable
  cells ``q`` of its Voronoi cell, ``d`` geodesic (default) or Euclidean;
- the coverage cost ``H(p, phi) = sum_i sum_{c in V_i(p)} |c - p_i|^2 phi(c) dA``.

Shapes: grid fields and masks ``(ny, nx)``; labels ``(ny, nx)`` int with ``-1`` outside the
mask; positions, generators and centroids ``(n, 2)``; flat cell indices ``j * nx + i``.
All functions are pure: they take arrays and return new arrays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from .config.rules import check_arguments
from .world import World

__all__ = [
    "CELLS",
    "DISTANCES",
    "Cells",
    "VoronoiPartition",
    "GeodesicFn",
    "coverage_cost",
    "mass_centroid",
    "relocate_centroids",
    "voronoi",
]

#: Distances accepted by :func:`relocate_centroids`.
DISTANCES = ("geodesic", "euclidean")

#: Cell rules of :class:`VoronoiPartition`: nearest generator (the paper) or nearest by path.
CELLS = ("euclidean", "geodesic")

#: ``geodesic(sources (s,), targets (t,)) -> (s, t)`` shortest-path distances from reachable
#: source cells to any target cells (flat indices); ``inf`` where no path exists, e.g.
#: ``GridPlanner.geodesic_to_cells``.
GeodesicFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

# Relative tolerance under which two generator distances count as a tie (lowest index wins).
_TIE_RTOL = 1e-12
# Neighbours examined for ties; five or more generators equidistant from one cell centre
# resolve to the lowest index among the nearest _TIE_K returned by the tree.
_TIE_K = 4


# ------------------------------------------------------------------ validation helpers
def _grid(world: World, arr: np.ndarray, name: str, dtype: type | None = None) -> np.ndarray:
    a = np.asarray(arr) if dtype is None else np.asarray(arr, dtype=dtype)
    if a.shape != world.shape:
        raise ValueError(f"{name}: must have the grid shape {world.shape}, got {a.shape}")
    return a


def _points(arr: np.ndarray, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or (n is not None and a.shape[0] != n):
        want = "(n, 2)" if n is None else f"({n}, 2)"
        raise ValueError(f"{name}: must have shape {want}, got {a.shape}")
    return a


def _labels(world: World, labels: np.ndarray, n: int) -> np.ndarray:
    lab = _grid(world, labels, "labels")
    if not np.issubdtype(lab.dtype, np.integer):
        raise TypeError(f"labels: must be integers, got dtype {lab.dtype}")
    if lab.size and (lab.min() < -1 or lab.max() >= n):
        raise ValueError(
            f"labels: values must lie in [-1, {n - 1}], got [{lab.min()}, {lab.max()}]"
        )
    return lab.ravel()


def _group_first(groups: np.ndarray, *keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position of the smallest element of each group, by ``keys`` in priority order.

    Returns ``(group_ids, positions)``; the last tie-break is the position itself.
    """
    order = np.lexsort((np.arange(len(groups)), *reversed(keys), groups))
    g_sorted = groups[order]
    ids, first = np.unique(g_sorted, return_index=True)
    return ids, order[first]


# ------------------------------------------------------------------------ partition
def voronoi(world: World, generators: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Grid Voronoi partition: each cell of ``mask`` goes to its nearest generator.

    Parameters
    ----------
    world:
        The grid.
    generators:
        ``(n, 2)`` generator positions (robots or previous centroids), ``n >= 1``.
    mask:
        Boolean ``(ny, nx)`` cells to label; default ``world.free`` (so the result is the
        paper's ``V_i^new``, the Voronoi cell minus the obstacles).

    Returns
    -------
    labels:
        int ``(ny, nx)``: index of the nearest generator (Euclidean distance between the cell
        centre and the generator), ``-1`` outside ``mask``. Equidistant generators (relative
        tolerance 1e-12) resolve to the lowest index.
    """
    gen = _points(generators, "generators")
    n = len(gen)
    if n == 0:
        raise ValueError("generators: need at least one generator, got none")
    if not np.all(np.isfinite(gen)):
        raise ValueError("generators: positions must be finite")
    m = world.free if mask is None else _grid(world, mask, "mask", dtype=bool)
    sel = np.flatnonzero(m.ravel())
    out = np.full(world.nx * world.ny, -1, dtype=np.intp)
    if sel.size:
        k = min(n, _TIE_K)
        dist, idx = cKDTree(gen).query(world.centres[sel], k=k)
        if k == 1:
            out[sel] = idx
        else:
            tie = dist <= dist[:, :1] * (1.0 + _TIE_RTOL)
            out[sel] = np.min(np.where(tie, idx, n), axis=1)
    return out.reshape(world.shape)


def _weighted_sums(
    world: World, lab: np.ndarray, density: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mass ``(n,)`` and first moment ``(n, 2)`` of the clipped density over each label."""
    phi = np.clip(_grid(world, density, "density", dtype=float).ravel(), 0.0, None)
    sel = lab >= 0
    g = lab[sel]
    w = phi[sel] * world.cell_area
    c = world.centres[sel]
    mass = np.bincount(g, weights=w, minlength=n)
    moment = np.column_stack(
        [
            np.bincount(g, weights=w * c[:, 0], minlength=n),
            np.bincount(g, weights=w * c[:, 1], minlength=n),
        ]
    )
    return mass, moment


def mass_centroid(
    world: World, labels: np.ndarray, density: np.ndarray, n: int, fallback: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mass and centroid of each Voronoi cell under the density clipped below at 0.

    ``M_i = sum_{c in V_i} max(phi(c), 0) dA`` and ``C_i = (1 / M_i) sum_{c in V_i} c phi(c) dA``.

    Parameters
    ----------
    labels:
        int ``(ny, nx)`` from :func:`voronoi`, ``-1`` for unlabelled cells.
    density:
        ``(ny, nx)`` density (e.g. the GP mean ``phi_hat``); negative values count as 0.
    n:
        Number of cells.
    fallback:
        ``(n, 2)`` centroid of a cell that is empty or has zero mass (its generator).

    Returns
    -------
    mass:
        ``(n,)``.
    centroid:
        ``(n, 2)``.
    """
    lab = _labels(world, labels, n)
    fb = _points(fallback, "fallback", n)
    mass, moment = _weighted_sums(world, lab, density, n)
    centroid = fb.copy()
    pos = mass > 0
    centroid[pos] = moment[pos] / mass[pos, None]
    return mass, centroid


# ------------------------------------------------------------------------ relocation
def _in_domain(world: World, pts: np.ndarray) -> np.ndarray:
    xmin, xmax, ymin, ymax = world.domain
    finite = np.all(np.isfinite(pts), axis=1)
    with np.errstate(invalid="ignore"):
        return (
            finite
            & (pts[:, 0] >= xmin)
            & (pts[:, 0] <= xmax)
            & (pts[:, 1] >= ymin)
            & (pts[:, 1] <= ymax)
        )


def relocate_centroids(
    world: World,
    labels: np.ndarray,
    density: np.ndarray,
    centroids: np.ndarray,
    reachable: np.ndarray,
    robot_components: np.ndarray,
    components: np.ndarray,
    *,
    distance: str = "geodesic",
    geodesic: GeodesicFn | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Move every centroid its robot cannot reach to the best reachable cell of its cell.

    A centroid is unreachable when it is not finite, lies outside the domain, its grid cell is
    not ``reachable``, or its cell lies in a component other than its robot's. It then moves to
    the centre of the cell ``q`` minimising ``J_i(q) = sum_{c in V_i} max(phi(c), 0) d(c, q)^2``
    (eq. 13 of the paper) over the candidates:

    - the reachable cells of ``V_i`` in the robot's component;
    - if ``V_i`` has none, every reachable cell of the robot's component (the same objective
      then picks, for Euclidean ``d``, the cell of the component nearest the centroid).

    ``robot_components[i] <= 0`` means the robot's component is unknown and drops the component
    condition. Euclidean ``d``: ``J_i(q) = M_i |q - C_i|^2 + const`` with ``C_i`` the weighted
    mean of ``V_i``, so the minimiser is the candidate nearest ``C_i`` (exact, vectorised).
    Geodesic ``d``: ``J_i`` is summed from ``geodesic(candidates, mass cells)``; a non-finite
    distance (a mass cell not connected to the candidate) counts as the Euclidean distance. The
    minimiser is exact but found by branch and bound (Euclidean and triangle-inequality lower
    bounds), so not every candidate is passed to ``geodesic``. With zero mass the candidate
    nearest the given centroid is chosen. Remaining ties go to the candidate nearest the
    centroid, then the lowest flat index. A robot with no candidate at all keeps its centroid
    (``moved`` False).

    Parameters
    ----------
    labels:
        int ``(ny, nx)`` Voronoi labels of the centroids' generators.
    density:
        ``(ny, nx)`` density ``phi_hat`` (clipped below at 0 here).
    centroids:
        ``(n, 2)`` centroids from :func:`mass_centroid`.
    reachable:
        Boolean ``(ny, nx)``, e.g. ``world.reachable(r, c)``.
    robot_components:
        int ``(n,)``: component label of each robot in ``components``.
    components:
        int ``(ny, nx)`` component labels of the reachable cells (0 elsewhere),
        e.g. ``world.components(r, c)``.
    distance:
        ``"geodesic"`` (default) or ``"euclidean"``.
    geodesic:
        Required for ``distance="geodesic"``: ``geodesic(sources, targets) -> (s, t)``
        path lengths between flat cell indices, ``inf`` where not connected; any path length
        is at least the Euclidean distance, which the search relies on. It is called with
        batches of candidates (reachable cells) as sources and the cells of positive density
        of ``V_i`` (any cells) as targets.

    Returns
    -------
    new:
        ``(n, 2)`` centroids; reachable ones are returned unchanged.
    moved:
        ``(n,)`` bool, True where a centroid was moved.
    """
    if distance not in DISTANCES:
        raise ValueError(f"distance: must be one of {list(DISTANCES)}, got {distance!r}")
    if distance == "geodesic" and geodesic is None:
        raise ValueError('geodesic: a distance function is required for distance="geodesic"')
    cen = _points(centroids, "centroids")
    n = len(cen)
    lab = _labels(world, labels, n)
    reach = _grid(world, reachable, "reachable", dtype=bool).ravel()
    comp = _grid(world, components, "components").ravel()
    rc = np.asarray(robot_components).astype(np.intp, copy=False)
    if rc.shape != (n,):
        raise ValueError(f"robot_components: must have shape ({n},), got {rc.shape}")
    phi = np.clip(_grid(world, density, "density", dtype=float).ravel(), 0.0, None)
    mass, moment = _weighted_sums(world, lab, density, n)

    # Which centroids stay.
    inside = _in_domain(world, cen)
    cell = world.flat_index(np.where(inside[:, None], cen, 0.0))
    ok = inside & reach[cell] & ((rc <= 0) | (comp[cell] == rc))
    new = cen.copy()
    moved = np.zeros(n, dtype=bool)
    todo = np.flatnonzero(~ok)
    if todo.size == 0:
        return new, moved

    # Point each robot's cells are pulled to (Euclidean objective) and the tie-break anchor.
    target = cen.copy()
    pos = mass > 0
    target[pos] = moment[pos] / mass[pos, None]
    centres = world.centres

    # Candidates inside each robot's own Voronoi cell, all robots at once.
    labelled = (lab >= 0) & reach
    cand_all = np.flatnonzero(labelled)
    owner = lab[cand_all]
    match = (rc[owner] <= 0) | (comp[cand_all] == rc[owner])
    cand_all, owner = cand_all[match], owner[match]
    sort = np.argsort(owner, kind="stable")
    cand_all, owner = cand_all[sort], owner[sort]
    starts = np.searchsorted(owner, np.arange(n + 1))

    if distance == "euclidean":
        keep = np.isin(owner, todo)
        cells, own = cand_all[keep], owner[keep]
        d_target = np.sum((centres[cells] - target[own]) ** 2, axis=1)
        d_anchor = np.sum((centres[cells] - cen[own]) ** 2, axis=1)
        ids, first = _group_first(own, d_target, d_anchor)
        new[ids] = centres[cells[first]]
        moved[ids] = True
        rest = np.setdiff1d(todo, ids)
    else:
        rest = todo

    for i in rest:
        cells = cand_all[starts[i] : starts[i + 1]]
        if cells.size == 0:
            cells = np.flatnonzero(reach & ((comp == rc[i]) if rc[i] > 0 else True))
        if cells.size == 0:
            continue
        anchor = np.sum((centres[cells] - cen[i]) ** 2, axis=1)
        if distance == "euclidean":
            cost = np.sum((centres[cells] - target[i]) ** 2, axis=1)
            best = cells[np.lexsort((cells, anchor, cost))[0]]
        else:
            mass_cells = np.flatnonzero((lab == i) & (phi > 0))
            best = _geodesic_argmin(geodesic, world, cells, anchor, mass_cells, phi)  # type: ignore[arg-type]
        new[i] = centres[best]
        moved[i] = True
    return new, moved


# Entries of one (candidates x mass cells) distance block.
_CHUNK_ENTRIES = 2_000_000


def _geodesic_argmin(
    geodesic: GeodesicFn,
    world: World,
    cells: np.ndarray,
    anchor: np.ndarray,
    mass_cells: np.ndarray,
    phi: np.ndarray,
) -> int:
    """Flat index of the candidate minimising ``J(q) = sum_c phi(c) d(q, c)^2``, geodesic ``d``.

    Every candidate is evaluated (in chunks of bounded memory); the planner keeps its
    shortest-path rows, so after the first iterations this is a gather and a matrix product.
    Non-finite distances to mass cells count as Euclidean. Ties: smaller ``anchor``, then lower
    flat index.
    """
    if mass_cells.size == 0:
        return int(cells[np.lexsort((cells, anchor))[0]])
    centres = world.centres
    w = phi[mass_cells]
    cost = np.empty(len(cells))
    chunk = max(1, _CHUNK_ENTRIES // len(mass_cells))
    for lo in range(0, len(cells), chunk):
        src = cells[lo : lo + chunk]
        d = np.asarray(geodesic(src, mass_cells), dtype=float)
        if d.shape != (len(src), len(mass_cells)):
            raise ValueError(
                f"geodesic: must return shape (sources, targets) = "
                f"({len(src)}, {len(mass_cells)}), got {d.shape}"
            )
        bad = ~np.isfinite(d)
        if bad.any():
            euclid = np.linalg.norm(centres[src][:, None, :] - centres[mass_cells][None], axis=2)
            d = np.where(bad, euclid, d)
        cost[lo : lo + chunk] = (d * d) @ w
    return int(cells[np.lexsort((cells, anchor, cost))[0]])


# ---------------------------------------------------------------------- coverage cost
def coverage_cost(world: World, positions: np.ndarray, density: np.ndarray) -> float | np.ndarray:
    """Coverage cost ``H(p, phi) = sum_i sum_{c in V_i(p)} |c - p_i|^2 max(phi(c), 0) dA``.

    ``V_i(p)`` are the Voronoi cells of ``positions`` (``(n, 2)``) over the free cells. The
    density is clipped below at 0, so the true ``phi`` (non-negative) and the GP mean
    ``phi_hat`` are treated alike. ``density`` is ``(ny, nx)`` (returns a float) or a stack
    ``(k, ny, nx)`` of densities on the same cells (returns ``(k,)``).
    """
    pos = _points(positions, "positions")
    dens = np.asarray(density, dtype=float)
    single = dens.ndim == 2
    stack = dens[None] if single else dens
    if stack.ndim != 3:
        raise ValueError(f"density: must be (ny, nx) or (k, ny, nx), got {dens.shape}")
    _grid(world, stack[0], "density")
    lab = voronoi(world, pos).ravel()
    phi = np.clip(stack.reshape(len(stack), -1), 0.0, None)
    sel = np.flatnonzero(lab >= 0)
    d2 = np.sum((world.centres[sel] - pos[lab[sel]]) ** 2, axis=1)
    cost = (phi[:, sel] @ d2) * world.cell_area
    return float(cost[0]) if single else cost


@dataclass(frozen=True)
class Cells:
    """One partition: ``labels (ny, nx)`` int, ``raw_centroids (n, 2)`` from
    :func:`mass_centroid`, ``centroids (n, 2)`` after :func:`relocate_centroids`, ``moved (n,)``
    bool (relocated)."""

    labels: np.ndarray
    raw_centroids: np.ndarray
    centroids: np.ndarray
    moved: np.ndarray


class VoronoiPartition:
    """The paper's partition stage: grid Voronoi of the free cells, mass and centroid of the
    clipped density, unreachable centroids relocated.

    ``generators = "centroids"`` (Algorithm 1) uses the previous iteration's centroids as
    generators from the second iteration on; ``"positions"`` always uses the robots'
    positions. ``cells = "euclidean"`` (the paper's reading) labels each free cell by the
    nearest generator (:func:`voronoi`); ``"geodesic"`` by the generator nearest by path,
    ``geodesic_cells(generators (n, 2)) -> labels (ny, nx)`` (e.g.
    ``GridPlanner.geodesic_voronoi``), so that cells do not reach across walls. ``distance``
    and ``geodesic`` are those of :func:`relocate_centroids`; ``components`` are the
    planner's component labels ``(ny, nx)``.
    """

    @check_arguments
    def __init__(
        self,
        world: World,
        components: np.ndarray,
        *,
        generators: Literal["centroids", "positions"] = "centroids",
        distance: Literal["geodesic", "euclidean"] = "geodesic",
        geodesic: GeodesicFn | None = None,
        cells: Literal["euclidean", "geodesic"] = "euclidean",
        geodesic_cells: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        if cells == "geodesic" and geodesic_cells is None:
            raise ValueError(
                'geodesic_cells: a labelling function is required for cells="geodesic"'
            )
        self.cells = cells
        self.geodesic_cells = geodesic_cells
        self.world = world
        self.components = components
        self.generator_rule = generators
        self.distance = distance
        self.geodesic = geodesic

    @classmethod
    def from_config(cls, config: Any, world: World, planner: Any) -> VoronoiPartition:
        """The registry's factory (``partition.method = "voronoi"``): ``partition.generators``,
        ``distance`` and ``cells`` (unset: ``"euclidean"``), the planner's components, its
        geodesic distances to the cells and (for geodesic cells) its geodesic labelling."""
        p = config.partition
        return cls(
            world,
            planner.labels,
            generators=p.generators,
            distance=p.distance,
            geodesic=planner.geodesic_to_cells,
            cells=p.cells or "euclidean",
            geodesic_cells=getattr(planner, "geodesic_voronoi", None),
        )

    def generators(
        self, iteration: int, positions: np.ndarray, previous_centroids: np.ndarray
    ) -> np.ndarray:
        """The generators ``(n, 2)`` of iteration ``iteration`` (1-based)."""
        if iteration > 1 and self.generator_rule == "centroids":
            return previous_centroids
        return positions

    def split(
        self,
        generators: np.ndarray,
        density: np.ndarray,
        reachable: np.ndarray,
        robot_components: np.ndarray,
    ) -> Cells:
        """Partition the free cells among ``generators`` and place each cell's centroid."""
        n = len(generators)
        if self.cells == "geodesic":
            labels = np.asarray(self.geodesic_cells(generators))  # type: ignore[misc]
        else:
            labels = voronoi(self.world, generators)
        _, raw = mass_centroid(self.world, labels, density, n, generators)
        centroids, moved = relocate_centroids(
            self.world,
            labels,
            density,
            raw,
            reachable,
            robot_components,
            self.components,
            distance=self.distance,
            geodesic=self.geodesic,
        )
        return Cells(labels=labels, raw_centroids=raw, centroids=centroids, moved=moved)
