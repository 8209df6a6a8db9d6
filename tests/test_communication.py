"""A swarm that talks over a radio (``[communication]``, :mod:`swarmcov.communication`).

- ``perfect`` (the default) is today's mission: nothing written, the same bytes.
- ``disk``: the link graph against pairwise distances (scipy) and, through walls, against
  shapely; loss against a binomial bound; latency, hops and bandwidth by tracing messages.
- each robot's own estimator: with a range above the world's diagonal, no loss and no latency,
  every robot has the centralised posterior; each robot's equals a fresh estimator fed exactly
  what it holds; at range 0 every robot is alone with its own measurements.
- clearance: robots that hear nobody still never overlap (the navigator senses them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from fixtures.results import files_without_clock
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist, squareform

import swarmcov
from swarmcov import registry
from swarmcov.communication import (
    BEACON_BYTES,
    MEASUREMENT_BYTES,
    Disk,
    Network,
    disk_links,
)
from swarmcov.communication.network import component_count
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.scenarios import load_scenario
from swarmcov.world import World

FAST = ["iterations=3", "navigation.timeout=2.0", "sensing.every_steps=5"]


def _config(*extra: str, scenario: str = "scenario1") -> swarmcov.Config:
    return apply_overrides(load_scenario(scenario), [*FAST, *extra])


def _disk(*extra: str, **kw) -> swarmcov.Config:
    return _config("communication.model=disk", *extra, **kw)


# ----------------------------------------------------------------------------- perfect
def test_perfect_is_the_default_and_is_not_written():
    config = _config()
    assert config.communication.model == "perfect" and config.sharing == "central"
    assert "communication" not in config.to_toml()
    explicit = _config("communication.model=perfect", "estimation.sharing=central")
    assert "communication" not in explicit.to_toml()
    assert 'sharing = "central"' in explicit.to_toml()
    plain = swarmcov.run(config, seed=1)
    assert plain.communication == {}
    assert "communication.npz" not in plain.files(snapshot=False)


def test_perfect_set_explicitly_gives_the_same_files():
    a = swarmcov.run(_config(), seed=2)
    b = swarmcov.run(_config("communication.model=perfect"), seed=2)
    fa, fb = files_without_clock(a), files_without_clock(b)
    assert fa[0].keys() == fb[0].keys()
    for name in fa[0]:
        assert fa[0][name] == fb[0][name], name
    assert fa[1] == fb[1] and fa[2] == fb[2]


def test_sharing_must_fit_the_model():
    with pytest.raises(ConfigError, match=r"^estimation\.sharing: 'central' needs communication"):
        _disk("estimation.sharing=central")
    with pytest.raises(ConfigError, match=r"^estimation\.sharing: 'flooding' needs a commun"):
        _config("estimation.sharing=flooding")
    assert _disk().sharing == "flooding"
    with pytest.raises(ConfigError, match=r"^estimation\.temporal: 'forgetting' \(a field that"):
        _disk(
            "estimation.method=cells",
            "estimation.temporal=forgetting",
            "estimation.process_noise=0.1",
        )
    assert registry.available("communication")[:2] == ("perfect", "disk")


def test_a_disk_config_round_trips_through_its_toml():
    from swarmcov.config import parse_toml

    config = _disk("communication.range_m=0.25", "communication.bandwidth=4")
    back = parse_toml(config.to_toml())
    assert back.communication == config.communication
    assert back.communication.params["bandwidth"] == 4
    assert math.isinf(_disk().communication.params["range_m"])


# ----------------------------------------------------------------------------- links
@pytest.mark.parametrize("r", [0.0, 0.05, 0.2, 0.5, math.inf])
def test_links_are_the_pairs_within_range(r):
    rng = np.random.default_rng(7)
    p = rng.random((40, 2))
    links = disk_links(p, r)
    assert links.dtype == bool and not links.diagonal().any()
    assert np.array_equal(links, links.T)
    pairs = cKDTree(p).query_pairs(r if math.isfinite(r) else 10.0)
    expected = np.zeros_like(links)
    for i, j in pairs:
        expected[i, j] = expected[j, i] = True
    assert np.array_equal(links, expected)
    d = squareform(pdist(p))
    assert np.array_equal(links, (d <= r) & ~np.eye(len(p), dtype=bool))


@pytest.mark.parametrize("r", [0.0, 0.1, 0.2, 0.3, 2.0])
def test_components_are_scipys(r):
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    p = np.random.default_rng(11).random((50, 2))
    links = disk_links(p, r)
    assert component_count(links) == connected_components(csr_matrix(links), directed=False)[0]


def test_walls_and_discs_cut_links():
    world = World(
        domain=(0.0, 1.0, 0.0, 1.0),
        spacing=0.02,
        obstacles=np.array([[0.3, 0.3, 0.08]]),
        rectangles=((0.6, 0.1, 0.65, 0.9),),
    )
    rng = np.random.default_rng(3)
    p = rng.random((30, 2))
    model = Disk(world, range_m=0.6, blocked_by_obstacles=True)
    links = model.links(p)
    open_links = Disk(world, range_m=0.6).links(p)
    geometry = world.geometry
    expected = np.zeros_like(links)
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            if np.hypot(*(p[i] - p[j])) > 0.6:
                continue
            line = shapely.LineString([p[i], p[j]])
            blocked = line.distance(shapely.Point(0.3, 0.3)) < 0.08
            blocked |= line.intersection(geometry).length > 0
            expected[i, j] = expected[j, i] = not blocked
    assert np.array_equal(links, expected)
    assert (open_links & ~links).any()  # some links were cut
    assert not (links & ~open_links).any()


# ----------------------------------------------------------------------------- messages
def _static(n_pos: np.ndarray, rounds: int, rng, **params) -> Network:
    net = Network(Disk(None, **params), n_pos)
    for t in range(rounds):
        net.round(t, n_pos, n_pos, n_pos, rng)
    return net


def test_loss_rate_is_within_a_binomial_bound():
    p = 0.3
    pos = np.random.default_rng(0).random((12, 2))
    net = _static(pos, 200, np.random.default_rng(5), range_m=math.inf, loss_probability=p)
    a = net.arrays(199)
    sent, lost, received = (
        a["sent_messages"].sum(),
        a["lost_messages"].sum(),
        a["received_messages"].sum(),
    )
    assert sent == 200 * 12 * 11  # every beacon goes out at once, one per link and step
    assert received == sent - lost
    assert abs(lost - p * sent) <= 5 * math.sqrt(sent * p * (1 - p))
    assert a["sent_bytes"].sum() == sent * BEACON_BYTES
    zero = _static(pos, 10, np.random.default_rng(5), range_m=math.inf)
    assert zero.arrays(9)["lost_messages"].sum() == 0


def test_no_loss_draws_nothing_from_the_generator():
    rng = np.random.default_rng(9)
    state = rng.bit_generator.state
    _static(np.random.default_rng(0).random((5, 2)), 5, rng, range_m=math.inf)
    assert rng.bit_generator.state == state


@pytest.mark.parametrize("k", [0, 1, 3])
def test_latency_and_hops_by_tracing_a_measurement(k):
    """Robots 0 - 1 - 2 on a line, 0 and 2 out of range: robot 0's measurement of step 0
    reaches 1 at step k and, forwarded at the next step, 2 at step 2k + 1."""
    pos = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    net = Network(Disk(None, range_m=0.15, latency_steps=k), pos)
    rng = np.random.default_rng(0)
    net.measured(np.array([[1, 0, 0.0, 0.0, 2.5]]), step=0)
    for t in range(2 * k + 3):
        net.round(t, pos, pos + 1, pos + 2, rng)
    assert net.arrival[:, 0].tolist() == [0, k, 2 * k + 1]
    assert net.source[:, 0].tolist() == [0, 0, 1]
    # beacons: robot 2 never hears robot 0; robot 1 heard each at the step its beacon left
    t_last = 2 * k + 2
    v = net.view(1, t_last, pos, pos + 1, pos + 2)
    assert v["age"].tolist() == [k, 0, k]
    assert np.array_equal(v["goals"][0], pos[0] + 1) and np.array_equal(
        v["generators"][2], pos[2] + 2
    )
    assert net.view(2, t_last, pos, pos, pos)["age"][0] == -1
    # the measurement never travels back to the robot it came from
    a = net.arrays(t_last)
    assert a["sent_messages"][:, 2].sum() == t_last + 1  # beacons only (to robot 1)


def test_bandwidth_sends_oldest_first():
    """Robot 0 holds 10 measurements and may send 3 messages a step: its beacon, then its
    measurements in order, 3 a step; the next beacon waits behind them."""
    pos = np.array([[0.0, 0.0], [0.1, 0.0]])
    net = Network(Disk(None, range_m=1.0, bandwidth=3), pos)
    rows = np.column_stack([np.ones(10), np.zeros(10), np.zeros((10, 2)), np.arange(10.0)])
    net.measured(rows, step=0)
    rng = np.random.default_rng(0)
    heard = []
    for t in range(6):
        net.round(t, pos, pos, pos, rng)
        heard.append(int(net.heard_step[1, 0]))
    # the beacon of step 0 goes first; the one queued at step 1 waits behind the backlog and
    # leaves at step 3 (the step it was sent, not queued, is what robot 1 heard); then one a step
    assert heard == [0, 0, 0, 3, 4, 5]
    assert net.arrival[1, :10].tolist() == [0, 0, 1, 1, 1, 2, 2, 2, 3, 3]
    assert net.holds(1).tolist() == list(range(10))
    sent = net.arrays(5)["sent_messages"][:, 0]
    assert sent.tolist() == [3, 3, 3, 3, 1, 1]
    b = net.arrays(5)["sent_bytes"][:, 0]
    assert b[0] == BEACON_BYTES + 2 * MEASUREMENT_BYTES and b[1] == 3 * MEASUREMENT_BYTES


def test_an_unlinked_robot_keeps_its_queue_until_in_range():
    far = np.array([[0.0, 0.0], [0.9, 0.0]])
    near = np.array([[0.0, 0.0], [0.1, 0.0]])
    net = Network(Disk(None, range_m=0.2), far)
    net.measured(np.array([[1, 0, 0.0, 0.0, 1.0]]), step=0)
    rng = np.random.default_rng(0)
    for t in range(3):
        net.round(t, far, far, far, rng)
    assert net.arrival[1, 0] == -1
    net.round(3, near, near, near, rng)
    assert net.arrival[1, 0] == 3


# ----------------------------------------------------------------------------- missions
def test_far_range_flooding_gives_every_robot_the_central_posterior():
    mission = swarmcov.Mission(_disk(), seed=3)
    checked = 0
    while not mission.done:
        observation = mission.observe()
        for i, local in enumerate(mission.local_observations):
            assert np.allclose(local.mean, observation.mean, rtol=1e-9, atol=1e-9)
            assert np.allclose(local.variance, observation.variance, rtol=1e-9, atol=1e-9)
            assert len(local.measurements) == len(mission.recorder.measurements)
            assert np.array_equal(local.positions[i], observation.positions[i])
            checked += 1
        mission.act(mission._decide_locally() if mission.decision_needed else None)
    assert checked == 3 * mission.config.robots.count
    result = mission.result()
    assert result.collisions == 0
    assert np.all(result.communication["components"][:-1] == 1)
    assert np.all(result.communication["disagreement"] < 1e-8)


def test_each_robot_holds_what_a_fresh_estimator_fed_its_measurements_gives():
    config = _disk("communication.range_m=0.15", "communication.loss_probability=0.3")
    mission = swarmcov.Mission(config, seed=5)
    mission.step()
    mission.step()
    mission.observe()  # the third iteration's decision point
    net = mission.network
    held = [net.holds(i) for i in range(net.n)]
    assert len({len(h) for h in held}) > 1  # the robots know different things
    for i, local in enumerate(mission.local_observations):
        fresh = registry.get("estimator", config.estimation.method).factory(config, mission.world)
        fresh.attach_grid(mission.world.centres)
        rows = net.store[held[i]]
        fresh.add(np.ascontiguousarray(rows[:, 2:4]), np.ascontiguousarray(rows[:, 4]))
        mean, var = fresh.grid_mean_variance()
        assert np.allclose(local.mean.ravel(), mean, rtol=1e-7, atol=1e-9)
        assert np.allclose(local.variance.ravel(), var, rtol=1e-7, atol=1e-9)
        assert np.array_equal(np.sort(held[i]), np.unique(held[i]))  # no measurement twice


def test_range_zero_leaves_each_robot_alone():
    mission = swarmcov.Mission(_disk("communication.range_m=0"), seed=4)
    result = mission.run()
    net = mission.network
    for i in range(net.n):
        assert np.all(net.store[net.holds(i), 1] == i)
        assert np.sum(net.store[:, 1] == i) == len(net.holds(i))
        assert np.all(net.heard_step[i] == -1)
    c = result.communication
    assert c["sent_messages"].sum() == 0 and c["received_bytes"].sum() == 0
    assert np.all(c["components"][:-1] == net.n)
    # nobody heard anybody, and yet nobody overlapped: the navigator senses its neighbours
    assert result.collisions == 0
    assert result.min_robot_clearance >= 0
    assert result.min_obstacle_clearance >= 0


def test_counts_add_up_over_a_mission():
    config = _disk("communication.range_m=0.2", "communication.loss_probability=0.1")
    result = swarmcov.run(config, seed=6)
    c = result.communication
    s, n = result.positions.shape[:2]
    assert c["sent_messages"].shape == (s, n) and c["components"].shape == (s,)
    assert c["received_messages"].sum() == c["sent_messages"].sum() - c["lost_messages"].sum()
    assert c["received_bytes"].sum() == c["sent_bytes"].sum() - c["lost_bytes"].sum()
    # every step but the last one had its round, at the positions of that step
    for t in (0, s // 2, s - 2):
        links = disk_links(result.positions[t], 0.2)
        assert c["links"][t] == np.triu(links, 1).sum()
    assert c["links"][-1] == -1
    assert c["disagreement"].shape == (result.iterations,)


def test_a_radio_run_is_reproducible_and_reads_back(tmp_path):
    config = _disk("communication.range_m=0.2", "communication.loss_probability=0.2")
    a, b = swarmcov.run(config, seed=8), swarmcov.run(config, seed=8)
    fa, fb = files_without_clock(a), files_without_clock(b)
    assert fa == fb
    assert "communication.npz" in fa[0]
    a.save(tmp_path / "run")
    back = swarmcov.load_run(tmp_path / "run")
    assert swarmcov.record.result_differences(back, a) == []


def test_an_interrupted_radio_step_is_rolled_back():
    config = _disk("communication.range_m=0.2", "communication.loss_probability=0.2")
    plain = files_without_clock(swarmcov.run(config, seed=2))
    mission = swarmcov.Mission(config, seed=2)
    mission.step()
    calls = {"n": 0}
    original = mission.navigator.step

    def interrupted(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 7:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    mission.navigator.step = interrupted
    with pytest.raises(KeyboardInterrupt):
        mission.step()
    assert mission.state.iteration == 1
    while not mission.done:
        mission.step()
    assert files_without_clock(mission.result()) == plain


def test_a_lossy_late_narrow_radio_through_obstacles_keeps_its_rules():
    config = _disk(
        "communication.range_m=0.4",
        "communication.loss_probability=0.2",
        "communication.latency_steps=2",
        "communication.bandwidth=5",
        "communication.blocked_by_obstacles=true",
    )
    mission = swarmcov.Mission(config, seed=7)
    result = mission.run()
    c = result.communication
    assert c["sent_messages"].max() <= 5
    assert result.collisions == 0
    model = Disk(mission.world, range_m=0.4, blocked_by_obstacles=True)
    assert len(mission.world.obstacles)  # scenario 1 has obstacles to block links
    for t in range(0, result.steps, 7):
        assert c["links"][t] == np.triu(model.links(result.positions[t]), 1).sum()
    cut = [
        np.triu(disk_links(result.positions[t], 0.4), 1).sum() - c["links"][t]
        for t in range(result.steps)
    ]
    assert max(cut) > 0  # the obstacles did cut links
    # what was lost or is still in flight was never received
    assert c["received_messages"].sum() <= c["sent_messages"].sum() - c["lost_messages"].sum()
