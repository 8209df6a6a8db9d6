"""Worlds of every obstacle kind: polygons (convex, concave, on the boundary), rectangles,
thick walls, circles and occupancy maps, against references computed shape by shape with
shapely; line of sight against shapely's segment distance; the circle cover; geodesic cells;
map files; and missions whose trajectories never enter an obstacle (clearance recomputed from
``trajectory.npz`` against the exact geometry, not the navigator's circles)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import swarmcov
from swarmcov.config import read_toml
from swarmcov.errors import ConfigError
from swarmcov.planning import GridPlanner, segment_clear
from swarmcov.record import load_run
from swarmcov.world import OccupancyMap, World, circle_cover, read_map, write_map
from swarmcov.world import shapes as shapes_module
from swarmcov.world.shapes import GEOM_TOL, ObstacleSet, circle_segments_clear

R, C = 0.03, 0.025  # robot radius and clearance (the clearance >= spacing / 2, the cover's)
SPACING = 0.05  # 20 x 20 cells on the unit square
HYP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------- references
def _wall(x0: float, y0: float, x1: float, y1: float, width: float) -> shapely.Polygon:
    """A wall as shapely draws it: the segment buffered by width / 2 with square caps."""
    if (x0, y0) == (x1, y1):
        return shapely.box(x0 - width / 2, y0 - width / 2, x0 + width / 2, y0 + width / 2)
    return shapely.LineString([(x0, y0), (x1, y1)]).buffer(width / 2, cap_style="square")


def _shapes(spec: dict) -> list[shapely.Geometry]:
    """Every non-circle obstacle of a world specification, one shapely polygon each."""
    out = [shapely.Polygon(p) for p in spec.get("polygons", [])]
    out += [shapely.box(*r) for r in spec.get("rectangles", [])]
    out += [_wall(*w) for w in spec.get("walls", [])]
    return out


def _reference_clearance(spec: dict, points: np.ndarray) -> np.ndarray:
    """Signed distance to the nearest obstacle, point by point with shapely and hypot."""
    shapes = _shapes(spec)
    union = shapely.union_all(shapes) if shapes else None
    out = []
    for x, y in points:
        best = math.inf
        for cx, cy, cr in spec.get("obstacles", []):
            best = min(best, math.hypot(x - cx, y - cy) - cr)
        if union is not None:
            p = shapely.Point(x, y)
            if union.contains(p):
                best = min(best, -union.boundary.distance(p))
            else:
                best = min(best, union.distance(p))
        out.append(best)
    return np.array(out)


def _reference_segment_clear(spec: dict, a: np.ndarray, b: np.ndarray, margin: float):
    """shapely's segment distance to every obstacle (circles: to the centre, minus the
    radius), and whether it is >= margin; ``(n,)`` distances and ``(n,)`` bool."""
    union = shapely.union_all(_shapes(spec)) if _shapes(spec) else None
    dist = []
    for p, q in zip(a, b, strict=True):
        seg = shapely.LineString([p, q]) if not np.array_equal(p, q) else shapely.Point(p)
        d = math.inf
        for cx, cy, cr in spec.get("obstacles", []):
            d = min(d, seg.distance(shapely.Point(cx, cy)) - cr)
        if union is not None:
            d = min(d, seg.distance(union))
        dist.append(d)
    dist = np.array(dist)
    return dist, dist >= margin


def _world(spec: dict, spacing: float = SPACING) -> World:
    return World(spacing=spacing, **spec)


# --------------------------------------------------------------------------- strategies
@st.composite
def convex_polygons(draw):
    cx, cy = draw(st.floats(0.1, 0.9)), draw(st.floats(0.1, 0.9))
    offsets = draw(
        st.lists(st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)), min_size=3, max_size=8)
    )
    hull = shapely.MultiPoint([(cx + dx, cy + dy) for dx, dy in offsets]).convex_hull
    assume(isinstance(hull, shapely.Polygon) and hull.area > 1e-3)
    # offsets all to one side can put the hull wholly past the domain, which a world refuses
    assume(hull.intersects(shapely.box(0.0, 0.0, 1.0, 1.0)))
    return [list(v) for v in hull.exterior.coords[:-1]]


@st.composite
def star_polygons(draw):
    """Star-shaped about a centre, vertices at increasing angles: simple, usually concave."""
    cx, cy = draw(st.floats(0.1, 0.9)), draw(st.floats(0.1, 0.9))
    k = draw(st.integers(5, 9))
    jitter = draw(st.lists(st.floats(0.0, 0.8), min_size=k, max_size=k))
    radii = draw(st.lists(st.floats(0.03, 0.2), min_size=k, max_size=k))
    angles = [2 * math.pi * (i + j) / k for i, j in enumerate(jitter)]
    return [
        [cx + r * math.cos(t), cy + r * math.sin(t)] for r, t in zip(radii, angles, strict=True)
    ]


@st.composite
def boundary_rectangles(draw):
    """A rectangle reaching over one side of the unit square."""
    side = draw(st.sampled_from(["left", "right", "bottom", "top"]))
    a = draw(st.floats(0.0, 0.8))
    w = draw(st.floats(0.05, 0.2))
    depth = draw(st.floats(0.05, 0.3))
    return {
        "left": [-0.1, a, depth, a + w],
        "right": [1.0 - depth, a, 1.1, a + w],
        "bottom": [a, -0.1, a + w, depth],
        "top": [a, 1.0 - depth, a + w, 1.1],
    }[side]


@st.composite
def door_walls(draw):
    """A wall across the square at x = 0.5 with a door one robot (with clearance) wide, plus
    a little: the rooms on both sides are joined through it."""
    width = draw(st.floats(0.02, 0.06))
    gap = 2 * (R + C) + draw(st.floats(1.5, 3.0)) * SPACING
    low = draw(st.floats(0.1, 0.9 - gap))
    return [[0.5, 0.0, 0.5, low - width / 2, width], [0.5, low + gap + width / 2, 0.5, 1.0, width]]


@st.composite
def worlds(draw):
    spec: dict = {}
    polys = draw(st.lists(st.one_of(convex_polygons(), star_polygons()), max_size=3))
    rects = draw(st.lists(boundary_rectangles(), max_size=2))
    walls = draw(door_walls()) if draw(st.booleans()) else []
    circles = draw(
        st.lists(
            st.tuples(st.floats(0.1, 0.9), st.floats(0.1, 0.9), st.floats(0.02, 0.1)), max_size=2
        )
    )
    assume(polys or rects or walls)
    if polys:
        spec["polygons"] = polys
    if rects:
        spec["rectangles"] = rects
    if walls:
        spec["walls"] = walls
    if circles:
        spec["obstacles"] = [list(c) for c in circles]
    return spec


# --------------------------------------------------------------------------- masks
@HYP
@given(spec=worlds())
def test_masks_and_clearance_equal_shape_by_shape_references(spec):
    w = _world(spec)
    ref = _reference_clearance(spec, w.centres)
    np.testing.assert_allclose(w.obstacle_clearance(w.centres), ref, rtol=0, atol=1e-12)
    wall = np.minimum.reduce(
        [w.centres[:, 0], 1 - w.centres[:, 0], w.centres[:, 1], 1 - w.centres[:, 1]]
    )
    inside = np.array(
        [any(s.contains(shapely.Point(p)) for s in _shapes(spec)) for p in w.centres]
    ) | np.array(
        [
            any(math.hypot(x - a, y - b) < r for a, b, r in spec.get("obstacles", []))
            for x, y in w.centres
        ]
    )
    np.testing.assert_array_equal(w.free.ravel(), ~inside)
    reach = (ref >= R + C) & (wall >= R)
    np.testing.assert_array_equal(w.reachable(R, C).ravel(), reach)
    p = GridPlanner(w, R, C)
    np.testing.assert_array_equal(p.reachable, w.reachable(R, C))


@HYP
@given(spec=worlds(), data=st.data())
def test_segment_clear_equals_shapely_segment_distance(spec, data):
    w = _world(spec)
    n = 40
    pts = np.array(
        data.draw(
            st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=2 * n, max_size=2 * n)
        )
    )
    a, b = pts[:n], pts[n:]
    b[:3] = a[:3]  # a few points
    margin = data.draw(st.sampled_from([0.0, R, R + C, 0.1]))
    dist, want = _reference_segment_clear(spec, a, b, margin)
    got = segment_clear(a, b, w, margin)
    far = np.abs(dist - margin) > 1e-9  # ties at the margin go either way
    if margin == 0.0:  # touching is clear, crossing an interior is not
        far &= dist != 0.0
    np.testing.assert_array_equal(got[far], want[far])
    np.testing.assert_array_equal(segment_clear(a, b, w.obstacle_set, margin), got)


def _near_the_edges(edges: np.ndarray, margin: float, rng: np.random.Generator):
    """Segments along and across the edges at distances within round-off of ``margin`` (both
    sides), on the edges and inside: where a filter of the exact test could go wrong."""
    k = rng.integers(0, len(edges), 60)
    e = edges[k]
    d = e[:, 2:] - e[:, :2]
    n = np.column_stack([-d[:, 1], d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
    off = margin * rng.choice([1.0, 1 + 1e-15, 1 - 1e-15, 1 + 1e-11, 1 - 1e-11, 0.0, -1.0], 60)
    side = rng.choice([-1.0, 1.0], 60)[:, None]
    t0, t1 = rng.uniform(-0.2, 0.6, (2, 60, 1))
    a = e[:, :2] + t0 * d + side * off[:, None] * n
    b = e[:, :2] + (t0 + t1) * d + side * off[:, None] * n
    across = rng.random(60) < 0.3  # from the offset line straight through the edge
    b[across] = a[across] - 2 * side[across] * off[across, None] * n[across]
    b[:5] = a[:5]  # points
    return a, b


@pytest.mark.filterwarnings("ignore:invalid value encountered in linestrings")  # the nan
@HYP
@given(spec=worlds(), seed=st.integers(0, 2**32 - 1))
def test_fast_segment_test_gives_shapelys_answers(spec, seed):
    """With few edges, segments are decided by a numpy pass unless within round-off of the
    margin: the answers equal shapely's (``_shapes_clear_exact``) bit for bit, random segments
    and segments built to sit on the margin alike."""
    shapes = _world(spec).obstacle_set
    assume(shapes.has_shapes)
    rng = np.random.default_rng(seed)
    for margin in (R, R + C, 0.1):
        a, b = _near_the_edges(shapes.edges, margin, rng)
        a = np.vstack([a, rng.uniform(-0.1, 1.1, (40, 2))])
        b = np.vstack([b, rng.uniform(-0.1, 1.1, (40, 2))])
        a[-1, 0] = np.nan  # not a number: undecided, left to shapely
        thr = margin - GEOM_TOL * margin
        want = shapes._shapes_clear_exact(a, b, thr)
        np.testing.assert_array_equal(shapes.shapes_clear(a, b, margin), want)
        assert want.any() and not want.all()


@HYP
@given(spec=worlds(), seed=st.integers(0, 2**32 - 1))
def test_least_clearance_of_each_row_is_the_exact_least(spec, seed):
    """``World.least_clearance`` equals the row minima of ``World.clearance`` bit for bit,
    with rows whose least point lies on an edge, inside an obstacle or outside the domain, and
    so does its path without the estimate (too many edges)."""
    w = _world(spec)
    rng = np.random.default_rng(seed)
    steps = rng.uniform(-0.05, 1.05, (30, 7, 2))
    if w.has_shapes:
        e = w.obstacle_set.edges[rng.integers(0, len(w.obstacle_set.edges), 10)]
        t = rng.uniform(0, 1, (10, 1))
        steps[:10, 0] = e[:, :2] + t * (e[:, 2:] - e[:, :2])  # on the surface
    steps[10:15, 1:] = steps[10:15, :1]  # rows of equal points
    steps[20, 3, 1] = np.nan  # a row with a point not a number
    want = w.clearance(steps.reshape(-1, 2), R).reshape(30, 7).min(axis=1)
    np.testing.assert_array_equal(w.least_clearance(steps, R), want)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(shapes_module, "_CLEARANCE_EDGES", 0)
        np.testing.assert_array_equal(w.least_clearance(steps, R), want)


@HYP
@given(seed=st.integers(0, 2**32 - 1), margin=st.sampled_from([R, R + C, 0.1]))
def test_fast_circle_test_gives_the_numpy_tests_answers(seed, margin):
    """Segments decided by the compiled pass get the exact numpy test's answers, random ones
    and ones tangent to a circle's limit within round-off on either side."""
    from swarmcov.world.shapes import _circle_segments_clear_exact

    rng = np.random.default_rng(seed)
    obs = np.column_stack([rng.uniform(0.1, 0.9, (5, 2)), rng.uniform(0.02, 0.1, 5)])
    k = rng.integers(0, 5, 80)
    need = obs[k, 2] + margin
    fac = rng.choice([1.0, 1 + 1e-15, 1 - 1e-15, 1 - GEOM_TOL, 1 + 1e-11, 1 - 1e-11, 0.5], 80)
    u = rng.normal(size=(80, 2))
    u /= np.linalg.norm(u, axis=1)[:, None]
    foot = obs[k, :2] + (fac * need)[:, None] * u  # the segment passes through it, tangent
    along = np.column_stack([-u[:, 1], u[:, 0]]) * rng.uniform(0.0, 0.3, (80, 1))
    a = np.vstack([foot - along, rng.uniform(-0.1, 1.1, (40, 2))])
    b = np.vstack([foot + along, rng.uniform(-0.1, 1.1, (40, 2))])
    b[:5] = a[:5]  # points
    b[-1, 1] = np.nan  # not a number: undecided, left to the numpy test
    want = _circle_segments_clear_exact(a, b, obs, margin)
    np.testing.assert_array_equal(circle_segments_clear(a, b, obs, margin), want)
    assert want.any() and not want.all()


def test_circle_only_worlds_keep_their_arrays_and_bits():
    obs = [[0.2, 0.2, 0.12], [0.8, 0.8, 0.12], [0.8, 0.2, 0.05]]
    w = World(obstacles=obs)
    assert w.geometry is None and not w.has_shapes
    assert w.navigation_obstacles is w.obstacles
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 1, (200, 2)), rng.uniform(0, 1, (200, 2))
    np.testing.assert_array_equal(
        segment_clear(a, b, w, 0.03), circle_segments_clear(a, b, w.obstacles, 0.03)
    )
    np.testing.assert_array_equal(segment_clear(a, b, w, 0.03), segment_clear(a, b, obs, 0.03))
    d = np.linalg.norm(a[:, None] - w.obstacles[None, :, :2], axis=2) - w.obstacles[:, 2]
    assert np.array_equal(w.obstacle_clearance(a), d.min(axis=1))


# --------------------------------------------------------------------------- circle cover
@HYP
@given(spec=worlds(), tol=st.sampled_from([0.01, 0.025, 0.05]))
def test_circle_cover_covers_the_surface_within_tolerance(spec, tol):
    w = _world(spec)
    discs = w.circle_cover(tol)
    geom = w.geometry
    box = shapely.box(0, 0, 1, 1)
    surface = geom.intersection(box).boundary.difference(box.exterior.buffer(1e-9))
    # inscribed polygons of the discs: covering with them is covering with the discs
    union = shapely.union_all([shapely.Point(x, y).buffer(r, quad_segs=64) for x, y, r in discs])
    assert surface.difference(union).length < 1e-9
    depth = -ObstacleSet(np.zeros((0, 3)), geom).shape_clearance(discs[:, :2])
    assert np.all(discs[:, 2] <= depth + tol + 1e-12)  # the disc of radius depth is inside
    nav = w.navigation_obstacles
    np.testing.assert_array_equal(nav[: len(w.obstacles)], w.obstacles)


def test_outside_every_disc_is_outside_every_polygon():
    """Robots (discs of radius R) kept out of the cover are out of the polygons: every point
    where a robot may stand among the discs is at least R from the exact geometry."""
    spec = {
        "polygons": [[[0.2, 0.2], [0.6, 0.25], [0.4, 0.4], [0.55, 0.7], [0.15, 0.6]]],
        "walls": [[0.7, 0.1, 0.7, 0.9, 0.04]],
    }
    w = World(spacing=0.02, **spec)
    discs = w.navigation_obstacles
    pts = np.random.default_rng(0).uniform(0, 1, (20000, 2))
    ok = np.all(
        np.linalg.norm(pts[:, None] - discs[None, :, :2], axis=2) >= discs[:, 2] + R, axis=1
    )
    # a robot starts outside the obstacles and keeps R from the domain's boundary
    outside = (w.obstacle_clearance(pts) > 0) & (w.boundary_clearance(pts) >= R)
    assert np.all(w.obstacle_clearance(pts[ok & outside]) >= R - 1e-12)


# --------------------------------------------------------------------------- doors and cells
@pytest.mark.parametrize(
    "extra, joined",
    [(-2 * C - 0.01, False), (-0.01, False), (2.5 * SPACING, True)],
    ids=["narrower-than-a-robot", "narrower-than-robot-and-clearance", "wide-enough"],
)
def test_a_door_narrower_than_a_robot_is_closed(extra, joined):
    gap = 2 * (R + C) + extra
    t = 0.04
    walls = [[0.5, 0.0, 0.5, 0.4 - t / 2, t], [0.5, 0.4 + gap + t / 2, 0.5, 1.0, t]]
    w = World(spacing=SPACING, walls=walls)
    p = GridPlanner(w, R, C)
    left, right = p.components_of(np.array([[0.2, 0.5], [0.8, 0.5]]))
    assert (left == right) == joined
    route = p.plan(np.array([0.2, 0.5]), np.array([0.8, 0.5]))
    if joined:
        assert np.allclose(route[-1], [0.8, 0.5])
        legs = np.vstack([[0.2, 0.5], route])
        assert segment_clear(legs[:-1], legs[1:], w, R + C).all()
    else:  # the goal moves to the start's side
        assert route[-1][0] < 0.5


def test_geodesic_cells_follow_paths_and_stay_connected():
    walls = [[0.5, 0.0, 0.5, 0.6, 0.04]]  # rooms joined above the wall
    w = World(spacing=SPACING, walls=walls)
    p = GridPlanner(w, R, C)
    gens = np.array([[0.4, 0.2], [0.6, 0.2], [0.5, 0.9]])
    labels = p.geodesic_voronoi(gens)
    reach = p.reachable.ravel()
    anchors = p._anchor(gens)
    d = p.geodesic(anchors) + np.linalg.norm(gens - w.centres[anchors], axis=1)[:, None]
    cells = np.flatnonzero(reach)
    best = np.argmin(d[:, cells], axis=0)
    margin = np.sort(d[:, cells], axis=0)
    clear = margin[1] - margin[0] > 1e-9  # no tie
    np.testing.assert_array_equal(labels.ravel()[cells][clear], best[clear])
    # the Euclidean cell of [0.4, 0.2] reaches across the wall; the geodesic one does not
    near_left, near_right = w.flat_index(np.array([[0.45, 0.2], [0.55, 0.2]]))
    assert labels.ravel()[near_left] == 0 and labels.ravel()[near_right] == 1
    from scipy.sparse import csgraph

    for k in range(len(gens)):
        own = np.flatnonzero((labels.ravel() == k) & reach)
        sub = p.graph[own][:, own]
        assert csgraph.connected_components(sub, directed=False)[0] == 1
    assert np.all((labels >= 0) == w.free)


# --------------------------------------------------------------------------- maps
def test_map_round_trip_and_ros_semantics(tmp_path):
    rng = np.random.default_rng(5)
    occupied = rng.random((30, 40)) < 0.2
    unknown = (rng.random((30, 40)) < 0.1) & ~occupied
    path = write_map(tmp_path / "m.yaml", occupied, 0.05, (1.0, -0.5), unknown=unknown)
    m = read_map(path)
    np.testing.assert_array_equal(m.occupied, occupied)
    np.testing.assert_array_equal(m.unknown, unknown)
    assert m.extent == (1.0, 3.0, -0.5, 1.0)
    w = World(map=str(path), spacing=0.05)  # cells are the pixels
    assert w.domain == m.extent
    np.testing.assert_array_equal(w.free, ~(occupied | unknown)[::-1])  # row 0 is the top
    again = World(
        map=OccupancyMap(occupied=occupied, unknown=unknown, resolution=0.05, origin=(1.0, -0.5)),
        spacing=0.05,
    )
    np.testing.assert_array_equal(again.free, w.free)


@pytest.mark.parametrize("negate", [0, 1])
def test_map_thresholds_follow_ros(tmp_path, negate):
    values = np.arange(256, dtype=np.uint8).reshape(16, 16)
    (tmp_path / "g.pgm").write_bytes(b"P5\n16 16\n255\n" + values.tobytes())
    (tmp_path / "g.yaml").write_text(
        f"image: g.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: {negate}\n"
        "occupied_thresh: 0.6\nfree_thresh: 0.3\n"
    )
    m = read_map(tmp_path / "g.yaml")
    p = values / 255.0 if negate else (255.0 - values) / 255.0
    np.testing.assert_array_equal(m.occupied, p > 0.6)
    np.testing.assert_array_equal(m.unknown, (p <= 0.6) & (p >= 0.3))


def _yaml_map(tmp_path, **values: str) -> Path:
    """A 4 x 6 free map whose YAML holds ``values`` as they are written."""
    (tmp_path / "f.pgm").write_bytes(b"P5\n6 4\n255\n" + bytes([254]) * 24)
    keys = {"resolution": "0.05", "origin": "[0.0, 0.0, 0.0]", **values}
    text = "image: f.pgm\n" + "".join(f"{k}: {v}\n" for k, v in keys.items())
    (tmp_path / "f.yaml").write_text(text)
    return tmp_path / "f.yaml"


# What C++'s stream extraction reads whole as a double, as ROS's map_server (yaml-cpp) reads a
# scalar; PyYAML's YAML 1.1 resolver types the first three as strings (a float needs a dot).
ROS_NUMBERS = ["5e-2", "5E-2", "1e-1", "0.05", "5", "+0.5", ".05", "5.", "'0.05'", '"5e-2"']


@pytest.mark.parametrize("text", ROS_NUMBERS)
def test_map_numbers_are_read_as_ros_reads_them(tmp_path, text):
    import yaml

    plain = text.strip("'\"")
    m = read_map(_yaml_map(tmp_path, resolution=text, origin=f"[{text}, -1e-1, 0]"))
    assert m.resolution == float(plain)
    assert m.origin == (float(plain), -0.1)
    if text in ("5e-2", "5E-2", "1e-1"):  # the resolver PyYAML follows would not type them
        assert isinstance(yaml.safe_load(f"r: {text}")["r"], str)


@pytest.mark.parametrize("text", ["0x10", "1_000", ".inf", "-.inf", ".nan", "true", "5e-2m", "''"])
def test_map_numbers_ros_does_not_read_are_refused(tmp_path, text):
    with pytest.raises(ConfigError, match=r"resolution must be a finite number, got "):
        read_map(_yaml_map(tmp_path, resolution=text))


@pytest.mark.parametrize("text, ok", [("'1'", True), ("+1", True), ("true", False), ("1.0", False)])
def test_map_negate_is_an_integer_as_ros_reads_it(tmp_path, text, ok):
    path = _yaml_map(tmp_path, negate=text)
    if ok:
        assert read_map(path).occupied.all()  # negated: the white pixels are occupied
    else:
        with pytest.raises(ConfigError, match=r"negate must be 0 or 1, got "):
            read_map(path)


@pytest.mark.parametrize("resolution", ["1.0e+306", "1e7", "1e-7", "1e-300"])
def test_map_cells_out_of_range_are_refused(tmp_path, resolution):
    with pytest.raises(ConfigError, match=r"resolution must be a cell side of 1e-06 to 1e\+06 m"):
        read_map(_yaml_map(tmp_path, resolution=resolution))


def test_map_cells_must_span_many_float64_spacings_of_its_coordinates(tmp_path):
    # the largest coordinate of a 6-pixel-wide map of 5 cm cells at origin x is x + 0.3; the
    # cell spans 2**16 spacings of it while np.spacing(x + 0.3) <= 0.05 / 2**16
    from swarmcov.world.occupancy import MIN_CELL_SPACINGS

    limit = 0.05 / MIN_CELL_SPACINGS
    ok = 2.0 ** math.floor(math.log2(limit / np.finfo(float).eps))  # spacing(ok) <= limit
    assert np.spacing(ok) <= limit < np.spacing(2 * ok)
    assert read_map(_yaml_map(tmp_path, origin=f"[{ok - 1.0!r}, 0, 0]")).origin[0] == ok - 1.0
    with pytest.raises(ConfigError, match=r"too coarse for cells of 0\.05 m: a cell must span"):
        read_map(_yaml_map(tmp_path, origin=f"[{2 * ok!r}, 0, 0]"))
    with pytest.raises(ConfigError, match=r"too coarse for cells of 0\.05 m"):
        OccupancyMap(occupied=np.zeros((4, 6), bool), resolution=0.05, origin=(0.0, -4 * ok))


def test_png_maps_average_their_colour_channels(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (12, 9, 3), dtype=np.uint8)
    Image.fromarray(rgb, "RGB").save(tmp_path / "c.png")
    (tmp_path / "c.yaml").write_text("image: c.png\nresolution: 1.0\norigin: [0.0, 0.0, 0.0]\n")
    m = read_map(tmp_path / "c.yaml")
    p = (255.0 - rgb.astype(float).mean(axis=2)) / 255.0
    np.testing.assert_array_equal(m.occupied, p > 0.65)
    np.testing.assert_array_equal(m.unknown, (p <= 0.65) & (p >= 0.196))


def test_map_in_a_scenario_file_is_read_against_its_folder(tmp_path):
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[:, 29:31] = True  # a wall down the middle ...
    occupied[18:22, 29:31] = False  # ... with a door
    (tmp_path / "maps").mkdir()
    write_map(tmp_path / "maps" / "floor.yaml", occupied, 0.05)
    (tmp_path / "s.toml").write_text(
        '[world]\nmap = "maps/floor.yaml"\nspacing = 0.05\n'
        "[robots]\ncount = 2\nradius = 0.03\nclearance = 0.02\n"
    )
    config = read_toml(tmp_path / "s.toml")
    assert Path(config.world.map).is_absolute()
    assert config.world.domain == (0.0, 3.0, 0.0, 2.0)
    w = World.from_config(config.world)
    np.testing.assert_array_equal(w.free, ~occupied[::-1])
    # a domain larger than the map: the rest is unknown, hence blocked
    big = World(map=config.world.map, domain=(0.0, 4.0, 0.0, 2.0), spacing=0.05)
    assert not big.free[:, 60:].any() and big.free[:, :60].sum() == w.free.sum()


@pytest.mark.parametrize(
    "key, value, message",
    [
        (
            "world.polygons",
            [[[0, 0], [1, 1], [1, 0], [0, 1]]],
            "world.polygons[0]: must be a simple",
        ),
        ("world.polygons", [[[0, 0], [1, 1]]], "world.polygons: must be a list of polygons"),
        ("world.rectangles", [[0.5, 0.5, 0.2, 0.9]], "world.rectangles[0]: need xmin < xmax"),
        ("world.rectangles", [[2.0, 2.0, 3.0, 3.0]], "world.rectangles[0]: lies outside"),
        ("world.walls", [[0.1, 0.1, 0.9, 0.1, 0.0]], "world.walls[0]: width must be > 0"),
        (
            "world.walls",
            [[0.1, 0.1, 0.9]],
            "world.walls: must be a list of [x0, y0, x1, y1, width]",
        ),
        ("world.map", "/nonexistent/map.yaml", "world.map: /nonexistent/map.yaml"),
    ],
)
def test_bad_world_keys_are_one_line_errors(key, value, message):
    with pytest.raises(ConfigError) as err:
        swarmcov.load_scenario("scenario1").replace_key(key, value)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_shipped_office_map_is_the_drawn_one():
    from importlib import resources

    from swarmcov.scenarios.office_map import office_map

    shipped = read_map(Path(str(resources.files("swarmcov.scenarios"))) / "office.yaml")
    drawn = office_map()
    np.testing.assert_array_equal(shipped.occupied, drawn.occupied)
    np.testing.assert_array_equal(shipped.unknown, drawn.unknown)
    assert shipped.extent == drawn.extent == (0.0, 20.0, 0.0, 12.0)


# --------------------------------------------------------------------------- missions
def _exact_clearance(world: World, positions: np.ndarray, radius: float) -> np.ndarray:
    """Clearance of robots at ``positions`` from the exact shapes and circles, by shapely."""
    pts = shapely.points(positions)
    d = shapely.distance(world.geometry, pts)
    d = np.where(shapely.contains(world.geometry, pts), -1.0, d)  # inside: a collision
    for cx, cy, cr in world.obstacles:
        d = np.minimum(d, np.hypot(positions[:, 0] - cx, positions[:, 1] - cy) - cr)
    return d - radius


def _trajectory_clearance(result, tmp_path: Path) -> float:
    out = result.save(tmp_path / "run", snapshot=False)
    with np.load(out / "trajectory.npz") as z:
        positions = z["positions"].reshape(-1, 2)
    np.testing.assert_array_equal(load_run(out).positions, result.positions)  # reads the world
    world = World.from_config(result.config.world)
    return float(_exact_clearance(world, positions, result.config.robots.radius).min())


@settings(
    max_examples=10,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(spec=worlds(), seed=st.integers(0, 3))
def test_missions_on_random_polygon_worlds_never_enter_an_obstacle(spec, seed, tmp_path_factory):
    base = swarmcov.load_scenario("scenario1")
    keys = {f"world.{k}": v for k, v in spec.items()}
    keys.setdefault("world.obstacles", [])
    keys.update(
        {
            "world.spacing": SPACING,
            "robots.count": 4,
            "robots.radius": R,
            "robots.clearance": C,
            "navigation.timeout": 3.0,
            "navigation.delta": 0.02,
            "iterations": 3,
        }
    )
    try:
        config = base.replace_keys(keys)
        result = swarmcov.run(config, seed=seed)
    except ConfigError:  # no room for the robots
        assume(False)
        return
    assert result.collisions == 0
    assert _trajectory_clearance(result, tmp_path_factory.mktemp("m")) >= -1e-9


@pytest.mark.parametrize("name", ["office", "warehouse", "maze"])
def test_new_presets_keep_robots_out_of_every_obstacle(name, tmp_path):
    config = swarmcov.apply_overrides(
        swarmcov.load_scenario(name), ["iterations=2", "navigation.timeout=15.0"]
    )
    world = World.from_config(config.world)
    assert world.has_shapes
    result = swarmcov.run(config, seed=0)
    assert result.collisions == 0
    assert _trajectory_clearance(result, tmp_path) >= -1e-9
    moved = np.linalg.norm(result.positions[-1] - result.positions[0], axis=1)
    assert moved.max() > 1.0  # the robots went somewhere


def test_polygon_world_pickles():
    import pickle

    w = World(polygons=[[[0.2, 0.2], [0.6, 0.3], [0.3, 0.7]]], walls=[[0.8, 0.0, 0.8, 0.5, 0.05]])
    _ = w.free, w.navigation_obstacles
    again = pickle.loads(pickle.dumps(w))
    np.testing.assert_array_equal(again.free, w.free)
    np.testing.assert_array_equal(again.navigation_obstacles, w.navigation_obstacles)


def test_circle_cover_of_nothing_is_empty():
    assert circle_cover(None, 0.1).shape == (0, 3)
    with pytest.raises(ValueError, match="tolerance"):
        circle_cover(shapely.box(0, 0, 1, 1), 0.0)
