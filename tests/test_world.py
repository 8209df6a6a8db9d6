import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmcov.errors import ConfigError
from swarmcov.field import SensoryField
from swarmcov.world import World, check_positions, pack_positions


def test_grid_matches_paper():
    w = World()
    assert w.shape == (50, 50)
    np.testing.assert_allclose(w.xs, (np.arange(50) + 0.5) * 0.02)
    k = 7 * 50 + 3
    np.testing.assert_allclose(w.centres[k], [w.xs[3], w.ys[7]])
    assert w.flat_index(w.centres[[k]])[0] == k


def test_masks_against_direct_loop():
    w = World(obstacles=[[0.3, 0.4, 0.1], [0.7, 0.7, 0.05]])
    r, c = 0.02, 0.01
    free = np.zeros(w.shape, bool)
    reach = np.zeros(w.shape, bool)
    for j, y in enumerate(w.ys):
        for i, x in enumerate(w.xs):
            d = [np.hypot(x - ox, y - oy) - orad for ox, oy, orad in w.obstacles]
            free[j, i] = min(d) >= 0
            wall = min(x, 1 - x, y, 1 - y)
            reach[j, i] = min(d) >= r + c and wall >= r
    np.testing.assert_array_equal(w.free, free)
    np.testing.assert_array_equal(w.reachable(r, c), reach)
    assert (w.components(r, c) > 0).sum() == reach.sum()


def test_wall_splits_components():
    # a column of overlapping obstacles cuts the square in two
    obs = [[0.5, y, 0.06] for y in np.arange(0.0, 1.01, 0.05)]
    w = World(obstacles=obs)
    labels = w.components(0.02, 0.01)
    assert labels.max() == 2
    assert labels[25, 5] != labels[25, 45]


@pytest.mark.parametrize(
    "kwargs, key",
    [
        ({"spacing": 0}, "world.spacing"),
        ({"spacing": -0.1}, "world.spacing"),
        ({"domain": (1, 0, 0, 1)}, "world.domain"),
        ({"obstacles": [[0.5, 0.5, -0.1]]}, "world.obstacles[0]"),
        ({"obstacles": [[1.5, 0.5, 0.1]]}, "world.obstacles[0]"),
        ({"obstacles": [[0.5, 0.5]]}, "world.obstacles"),
    ],
)
def test_bad_world(kwargs, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        World(**kwargs)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 40),
    ox=st.floats(0.1, 0.9),
    oy=st.floats(0.1, 0.9),
    orad=st.floats(0.02, 0.2),
)
def test_packing_is_valid(n, ox, oy, orad):
    w = World(obstacles=[[ox, oy, orad]])
    r, c = 0.02, 0.01
    try:
        p = pack_positions(w, n, r, c)
    except ConfigError:
        return
    assert p.shape == (n, 2)
    check_positions(w, p, r)
    assert np.all(w.clearance(p, r) >= c - 1e-12)
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(n) * 9
    assert d.min() >= 2 * (r + c)


def test_too_many_robots():
    with pytest.raises(ConfigError, match="robots.count"):
        pack_positions(World(), 1000, 0.02, 0.01)


def test_check_positions_rejects():
    w = World(obstacles=[[0.5, 0.5, 0.1]])
    with pytest.raises(ConfigError, match="overlap"):
        check_positions(w, [[0.1, 0.1], [0.12, 0.1]], 0.02)
    with pytest.raises(ConfigError, match="obstacle"):
        check_positions(w, [[0.55, 0.5]], 0.02)
    with pytest.raises(ConfigError, match="domain"):
        check_positions(w, [[0.01, 0.5]], 0.02)


def test_field_formula_and_noise():
    f = SensoryField([[0.2, 0.2, 20.0], [0.8, 0.8, 7.0]], scale=0.04)
    x = np.array([[0.3, 0.1], [0.8, 0.8]])
    direct = [
        20 * np.exp(-((0.1) ** 2 + 0.1**2) / 0.04) + 7 * np.exp(-((0.5) ** 2 + 0.7**2) / 0.04),
        20 * np.exp(-(0.36 + 0.36) / 0.04) + 7.0,
    ]
    np.testing.assert_allclose(f(x), direct)
    rng = np.random.default_rng(1)
    pts = np.tile([[0.5, 0.5]], (20000, 1))
    y = f.measure(pts, rng, 0.01)
    assert abs(np.var(y) - 0.01) < 0.001
    assert abs(np.mean(y) - f(pts[:1])[0]) < 0.005
    np.testing.assert_array_equal(f.measure(x, rng, 0.0), f(x))
