"""The learning environments: Gymnasium and PettingZoo API conformance, the spaces, the reward,
termination, seeding, the expert, and the example."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import swarmcov  # noqa: E402
import swarmcov.envs  # noqa: E402
from swarmcov.controllers import Decision  # noqa: E402
from swarmcov.envs import ENV_ID, CoverageEnv  # noqa: E402
from swarmcov.envs.features import (  # noqa: E402
    Downsampler,
    area_weights,
    from_unit,
    local_windows,
    nearest_neighbors,
    to_unit,
)
from swarmcov.partition import coverage_cost  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FAST = ["iterations=4", "navigation.timeout=1.0"]
KW = {"scenario": "scenario1", "overrides": FAST, "obs_size": (8, 8)}

# Unbounded posterior means (and variances above) are declared as infinite bounds on purpose.
INFINITE_BOUNDS = "ignore:.*Box observation space (minimum|maximum) value is.*infinity"


def test_importing_the_package_and_an_episode_register_no_controller():
    code = (
        "import swarmcov; before = swarmcov.available('controller'); "
        "import swarmcov.envs, gymnasium; "
        "assert swarmcov.envs.ENV_ID in gymnasium.registry; "
        "env = gymnasium.make(swarmcov.envs.ENV_ID, overrides=['iterations=1']); "
        "env.reset(seed=0); env.step(env.action_space.sample()); "
        "assert swarmcov.available('controller') == before, swarmcov.available('controller')"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=600)


def make(**kw):
    return gymnasium.make(ENV_ID, **{**KW, **kw})


def rollout(env, actions=None, seed=0):
    """Observations, rewards and infos of one episode (``actions``: a list, else expert)."""
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "rewards": [], "infos": [info], "ends": []}
    while True:
        a = info["expert_action"] if actions is None else actions[len(out["rewards"])]
        obs, r, term, trunc, info = env.step(a)
        out["obs"].append(obs)
        out["rewards"].append(r)
        out["infos"].append(info)
        out["ends"].append((term, trunc))
        if term or trunc:
            return out


def same_obs(a, b):
    return all(np.array_equal(a[k], b[k]) for k in ("positions", "mean", "variance"))


# ---------------------------------------------------------------------------- features


def test_area_weights_are_block_averages_and_keep_the_mean():
    w = area_weights(6, 3)
    np.testing.assert_allclose(w, np.kron(np.eye(3), [[0.5, 0.5]]))
    rng = np.random.default_rng(0)
    grid = rng.normal(size=(50, 50))
    down = Downsampler((50, 50), (32, 32))(grid)
    assert down.shape == (32, 32) and down.dtype == np.float32
    assert down.mean() == pytest.approx(grid.mean(), abs=1e-5)
    assert grid.min() <= down.min() and down.max() <= grid.max()


def test_unit_coordinates_round_trip_and_clip():
    world = swarmcov.World(domain=(-1.0, 3.0, 0.0, 2.0), spacing=0.1)
    pts = np.array([[-1.0, 0.0], [3.0, 2.0], [1.0, 0.5]])
    unit = to_unit(world, pts)
    np.testing.assert_allclose(unit, [[0, 0], [1, 1], [0.5, 0.25]])
    np.testing.assert_allclose(from_unit(world, unit), pts, atol=1e-6)
    np.testing.assert_allclose(from_unit(world, [[-0.5, 1.5]]), [[-1.0, 2.0]])


def test_local_windows_read_the_grid_around_each_point_with_padding():
    world = swarmcov.World(domain=(0.0, 1.0, 0.0, 1.0), spacing=0.1)
    grid = np.arange(100.0).reshape(10, 10)  # value 10 j + i
    pts = np.array([[0.55, 0.35], [0.05, 0.05]])  # cells (j, i) = (3, 5) and (0, 0)
    win = local_windows(world, grid, pts, 3, fill=-1.0)
    np.testing.assert_array_equal(win[0], grid[2:5, 4:7])
    np.testing.assert_array_equal(win[1][1:, 1:], grid[:2, :2])
    assert (win[1][0] == -1).all() and (win[1][:, 0] == -1).all()


def test_nearest_neighbors_within_range_nearest_first():
    pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.3], [2.0, 2.0]])
    index, mask = nearest_neighbors(pts, comm_range=0.35, k=3)
    assert index[0].tolist() == [1, 2, -1] and mask[0].tolist() == [1, 1, 0]
    assert index[3].tolist() == [-1, -1, -1]
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    for i in range(len(pts)):
        found = index[i][mask[i] > 0]
        assert np.all(np.diff(d[i, found]) >= 0)
        assert np.all(d[i, found] <= 0.35)


# ---------------------------------------------------------------------------- the halves


def test_the_env_waits_between_the_halves_of_each_iteration():
    """After reset and after each step, the mission has observed its next iteration and waits
    for its decision, in the caller's thread."""
    import threading

    threads = threading.active_count()
    env = make()
    _, info = env.reset(seed=0)
    mission = env.unwrapped.mission
    for it in range(1, 5):
        assert mission.decision_needed and not mission.done
        assert mission.state.iteration == it - 1  # the iteration is under way
        assert env.unwrapped.decision.iteration == it
        _, _, term, trunc, info = env.step(info["expert_action"])
        assert threading.active_count() == threads
    assert (term or trunc) and mission.done and not mission.decision_needed
    assert env.unwrapped.decision is None
    env.close()


# ---------------------------------------------------------------------------- gymnasium


@pytest.mark.filterwarnings(INFINITE_BOUNDS)
@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_check_env_unwrapped_and_wrapped():
    from gymnasium.utils.env_checker import check_env

    env = make()
    check_env(env.unwrapped)
    check_env(env)
    env.close()


def test_spaces_and_observations():
    env = make(obs_size=(16, 12))
    n = 8
    assert env.action_space.shape == (n, 2) and env.action_space.dtype == np.float32
    assert (env.action_space.low == 0).all() and (env.action_space.high == 1).all()
    space = env.observation_space
    assert space["positions"].shape == (n, 2)
    assert space["mean"].shape == space["variance"].shape == (16, 12)
    obs, info = env.reset(seed=3)
    assert space.contains(obs)
    base = env.unwrapped
    o = base.decision
    np.testing.assert_allclose(
        obs["positions"], (o.positions - [0.0, 0.0]) / [1.0, 1.0], atol=1e-6
    )  # scenario 1's domain is the unit square
    # area-weighted: the observed maps average the posterior over the domain
    assert obs["mean"].mean() == pytest.approx(o.mean.mean(), rel=1e-4)
    assert obs["variance"].mean() == pytest.approx(o.variance.mean(), rel=1e-4)
    env.close()


def test_observation_is_the_decision_point():
    """The posterior observed already holds the measurements at the robots' positions."""
    env = make(obs_size=None)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    world = base.world
    cells = world.cell_index(base.decision.positions)
    var = obs["variance"][cells[:, 0], cells[:, 1]]
    assert var.max() < 0.1  # prior variance is 1; a measured cell is far below
    assert obs["variance"].max() > 0.9  # and far away cells are still near the prior
    env.close()


def test_reward_is_the_decrease_of_the_normalized_true_cost():
    env = make()
    run = rollout(env)
    base = env.unwrapped
    info0 = run["infos"][0]
    truth = base.mission.truth
    p0 = from_unit(base.world, run["obs"][0]["positions"])
    assert info0["cost_true"] == pytest.approx(coverage_cost(base.world, p0, truth), rel=1e-4)
    ncost = [1.0] + [i["cost_normalized"] for i in run["infos"][1:]]
    np.testing.assert_allclose(run["rewards"], -np.diff(ncost), atol=1e-12)
    rows = base.mission.recorder.rows
    np.testing.assert_allclose(
        ncost[1:], [r["cost_true"] / info0["cost_true"] for r in rows], rtol=1e-12
    )
    # the mission's own normalised cost has the same normaliser
    np.testing.assert_allclose(ncost[1:], [r["cost_normalized"] for r in rows], rtol=1e-9)
    assert sum(run["rewards"]) == pytest.approx(1.0 - ncost[-1])
    env.close()


def test_estimated_reward_reads_the_estimated_cost():
    env = make(reward="estimated")
    run = rollout(env)
    rows = env.unwrapped.mission.recorder.rows
    c0 = run["infos"][0]["cost_estimated"]
    ncost = [1.0] + [r["cost_estimated"] / c0 for r in rows]
    np.testing.assert_allclose(run["rewards"], -np.diff(ncost), atol=1e-12)
    # info["cost_normalized"] stays the true one
    true0 = run["infos"][0]["cost_true"]
    got = [i["cost_normalized"] for i in run["infos"][1:]]
    np.testing.assert_allclose(got, [r["cost_true"] / true0 for r in rows], rtol=1e-12)
    env.close()


def test_same_seed_same_episode_and_other_seed_another():
    a, b, c = rollout(make(), seed=5), rollout(make(), seed=5), rollout(make(), seed=6)
    assert len(a["obs"]) == len(b["obs"])
    assert all(same_obs(x, y) for x, y in zip(a["obs"], b["obs"], strict=True))
    assert a["rewards"] == b["rewards"]
    assert not same_obs(a["obs"][1], c["obs"][1])


def test_reset_without_a_seed_continues_the_seeded_stream():
    env = make()
    env.reset(seed=11)
    _, first = env.reset()
    env.reset(seed=11)
    _, again = env.reset()
    assert first["mission_seed"] == again["mission_seed"] != 11
    env.close()


def test_expert_draws_do_not_touch_the_mission():
    """The same actions with and without the expert give the same episode."""
    with_expert = rollout(make(), seed=2)
    actions = [i["expert_action"] for i in with_expert["infos"][:-1]]
    without = rollout(make(expert=False), actions=actions, seed=2)
    assert all(same_obs(x, y) for x, y in zip(with_expert["obs"], without["obs"], strict=True))
    assert with_expert["rewards"] == without["rewards"]
    assert "expert_action" not in without["infos"][0]


class Centroids:
    """A deterministic controller (no random draws): every robot to its centroid."""

    def decide(self, observation, rng):
        return Decision(np.array(observation.centroids), np.zeros(observation.n, dtype=bool))


def test_following_the_expert_is_the_mission_of_the_expert():
    """With a deterministic expert, following info['expert_action'] reproduces the plain
    mission run by that controller: the env observes at the controller's decision point."""
    swarmcov.register("controller", "centroids_test", lambda c, w, p: Centroids(), replace=True)
    try:
        overrides = FAST + ["controller.name=centroids_test"]
        env = make(overrides=overrides)
        run = rollout(env, seed=4)
        config = swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), overrides)
        result = swarmcov.run(config, seed=4)
        env_goals = env.unwrapped.mission.result().goals
        np.testing.assert_allclose(env_goals, result.goals, atol=1e-5)
        ours = [i["cost_true"] for i in run["infos"][1:]]
        np.testing.assert_allclose(ours, result.metrics["cost_true"], rtol=1e-4)
        env.close()
    finally:
        swarmcov.registry.unregister("controller", "centroids_test")


def test_env_mission_equals_a_mission_given_the_same_goals():
    env = make(expert=False)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(size=(8, 2)).astype(np.float32) for _ in range(4)]
    rollout(env, actions=actions, seed=1)
    config = env.unwrapped.config
    mission = swarmcov.Mission(config, seed=1)
    for a in actions:
        mission.observe()
        mission.act(from_unit(env.unwrapped.world, a))
    ours, ref = env.unwrapped.mission.result(), mission.result()
    np.testing.assert_array_equal(ours.positions, ref.positions)
    np.testing.assert_array_equal(ours.measurements, ref.measurements)
    env.close()


def test_any_action_is_safe_and_goals_in_obstacles_are_moved():
    env = make()
    obs, _ = env.reset(seed=0)
    action = np.full((8, 2), 0.2, dtype=np.float32)  # the centre of scenario 1's big obstacle
    env.step(action)
    base = env.unwrapped
    goals = base.mission.state.goals
    assert base.world.clearance(goals, base.config.robots.radius).min() >= 0
    rng = np.random.default_rng(1)
    while True:
        _, _, term, trunc, info = env.step(rng.uniform(size=(8, 2)).astype(np.float32))
        if term or trunc:
            break
    assert info["collisions"] == 0
    assert base.mission.result().collisions == 0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(action)
    env.close()


def test_bad_actions_raise():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((8, 2), np.nan))
    env.close()


def test_truncated_by_iterations_terminated_by_threshold():
    run = rollout(make(), seed=0)
    assert run["ends"][-1] == (False, True) and len(run["rewards"]) == 4
    assert all(e == (False, False) for e in run["ends"][:-1])
    # a threshold met at the second measurement ends the mission: terminated
    env = make(overrides=["iterations=50", "navigation.timeout=1.0", "var_threshold=0.3"])
    run = rollout(env, seed=0)
    assert run["ends"][-1] == (True, False)
    assert run["infos"][-1]["max_variance"] < 0.3
    assert run["infos"][-1]["iteration"] < 50
    env.close()


def test_truncated_by_time_limit():
    env = make(overrides=["iterations=50", "navigation.timeout=1.0", "mission.time_limit_s=1.5"])
    run = rollout(env, seed=0)
    assert run["ends"][-1] == (False, True)
    assert run["infos"][-1]["mission_time_s"] >= 1.5
    env.close()


def test_config_errors():
    with pytest.raises(swarmcov.ConfigError, match="reward"):
        CoverageEnv(reward="nope")
    with pytest.raises(swarmcov.ConfigError, match="var_threshold"):
        CoverageEnv(overrides=["var_threshold=2.0"]).reset(seed=0)
    env = CoverageEnv(set={"robots.count": 3, "iterations": 2})
    assert env.action_space.shape == (3, 2)


@pytest.mark.parametrize("size", [(2.5, 3), (8, 0), (8,), (8, 8, 8), (8, True), "88", (8, np.nan)])
def test_obs_size_must_be_two_integers_never_truncated(size):
    with pytest.raises(swarmcov.ConfigError, match=r"^obs_size: must be two integers >= 1"):
        CoverageEnv(**{**KW, "obs_size": size})


def test_obs_size_takes_integral_numbers_as_the_configuration_does():
    env = CoverageEnv(**{**KW, "obs_size": (np.int64(6), 4.0)})
    assert env.obs_size == (6, 4) and all(type(v) is int for v in env.obs_size)
    assert env.observation_space["mean"].shape == (6, 4)


def test_sync_vector_env():
    venv = gymnasium.vector.SyncVectorEnv([lambda: make() for _ in range(2)])
    obs, info = venv.reset(seed=[1, 2])
    assert obs["positions"].shape == (2, 8, 2) and info["expert_action"].shape == (2, 8, 2)
    ends = 0
    for _ in range(5):
        obs, reward, term, trunc, info = venv.step(info["expert_action"])
        assert reward.shape == (2,) and venv.observation_space.contains(obs)
        ends += int(np.sum(term | trunc))
    assert ends == 2  # both missions end at their fourth step, then reset
    venv.close()


# ---------------------------------------------------------------------------- pettingzoo


def penv(**kw):
    args = {"scenario": "scenario1", "overrides": ["iterations=3", "navigation.timeout=1.0"]}
    return swarmcov.envs.parallel_env(**{**args, "comm_range": 0.2, "window": 5, **kw})


def test_parallel_api():
    from pettingzoo.test import parallel_api_test

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(penv(), num_cycles=10)


def test_parallel_observations_and_team_reward():
    env = penv(neighbors=3)
    obs, infos = env.reset(seed=0)
    assert env.agents == [f"robot_{i}" for i in range(8)]
    base = env.env
    positions, mean, variance = base.snapshot()
    unit = to_unit(base.world, positions)
    for i, agent in enumerate(env.agents):
        o = obs[agent]
        assert env.observation_space(agent).contains(o)
        np.testing.assert_allclose(o["position"], unit[i])
        d = np.linalg.norm(positions - positions[i], axis=1)
        d[i] = np.inf
        in_range = np.sort(d[d <= 0.2])[:3]
        assert o["neighbor_mask"].sum() == len(in_range)
        got = np.linalg.norm(o["neighbors"][o["neighbor_mask"] > 0], axis=1)
        np.testing.assert_allclose(got, in_range, atol=1e-6)  # unit square: same scale
        j, k = base.world.cell_index(positions[i : i + 1])[0]
        assert o["mean"][2, 2] == pytest.approx(mean[j, k], rel=1e-6)
        assert env.action_space(agent).contains(infos[agent]["expert_action"])
    actions = {a: infos[a]["expert_action"] for a in env.agents}
    _, rewards, term, trunc, _ = env.step(actions)
    assert len(set(rewards.values())) == 1
    env.close()


def test_parallel_actions_are_checked_per_agent():
    env = penv()
    _, infos = env.reset(seed=0)
    good = {a: infos[a]["expert_action"] for a in env.agents}
    with pytest.raises(ValueError, match=r"^actions\['robot_3'\]: must have shape \(2,\) .*, got "
                       r"shape \(3,\)$"):  # fmt: skip
        env.step({**good, "robot_3": np.zeros(3)})
    with pytest.raises(ValueError, match=r"^actions\['robot_5'\]: must be 2 numbers"):
        env.step({**good, "robot_5": "left"})
    with pytest.raises(ValueError, match=r"^actions: 'robot_99' is not an agent of this episode; "
                       r"agents: robot_0, robot_1, "):  # fmt: skip
        env.step({**good, "robot_99": np.zeros(2)})
    env.step(good)  # the refused calls changed nothing: the episode goes on
    env.close()


def test_observation_and_window_sizes_go_through_the_memory_check(monkeypatch):
    """``obs_size`` and ``window`` too large for memory are refused when the environment is
    made, naming the argument (not a MemoryError at the first observation); the estimate is
    the arrays an observation holds."""
    from swarmcov.envs.coverage import observation_bytes

    refused = swarmcov.ConfigError
    huge = r"^obs_size: an observation of 1000000 x 1000000 cells needs about [\d.]+ TiB of "
    with pytest.raises(refused, match=huge + "memory, more than the limit of "):
        CoverageEnv(**{**KW, "obs_size": (10**6, 10**6)})
    wide = r"^window: a window of 100000 x 100000 cells for each of 8 robots needs about "
    with pytest.raises(refused, match=wide + r"[\d.]+ TiB of memory"):
        swarmcov.envs.parallel_env(scenario="scenario1", overrides=FAST, window=100000)
    # the bound is the memory limit: what fits under it is made, what does not is refused
    grid = CoverageEnv(**KW).world.shape
    monkeypatch.setenv("SWARMCOV_MEMORY_LIMIT", str(observation_bytes(grid, (500, 500))))
    assert CoverageEnv(**{**KW, "obs_size": (500, 500)}).obs_size == (500, 500)
    with pytest.raises(refused, match=r"^obs_size: an observation of 501 x 500 cells"):
        CoverageEnv(**{**KW, "obs_size": (501, 500)})
    one = observation_bytes(grid, (1, 1))
    assert observation_bytes(grid, (1000, 1000)) - one > 2 * 4 * 1000 * 1000  # two float32 grids


# ---------------------------------------------------------------------------- docs, example


def _learning_blocks() -> list[str]:
    import re

    text = (ROOT / "docs" / "learning.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
@pytest.mark.parametrize("needs", ["stable_baselines3", "supersuit"])
def test_learning_doc_sb3_recipes_run(needs):
    """The Stable-Baselines3 and the SuperSuit recipe of docs/learning.md, where installed."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip(needs)
    (block,) = [
        b
        for b in _learning_blocks()
        if f"import {needs}" in b or (needs == "stable_baselines3" and "check_env(env)" in b)
    ]
    ns: dict = {"__name__": "example"}
    exec(compile(block, f"learning.md: {needs} recipe", "exec"), ns)
    assert ns["model"].num_timesteps >= 64


@pytest.mark.slow
def test_learning_doc_examples_run():
    """The Python blocks of docs/learning.md but the SB3 recipes, in order, as written (a full
    Scenario 1)."""
    blocks = [b for b in _learning_blocks() if "stable_baselines3" not in b]
    assert len(blocks) == 3
    ns: dict = {"__name__": "example"}
    exec(compile(blocks[0], "learning.md block 1", "exec"), ns)
    assert (ns["terminated"] or ns["truncated"]) and ns["info"]["collisions"] == 0
    ns["env"].close()
    exec(compile(blocks[1], "learning.md block 2", "exec"), ns)
    exec(compile(blocks[2], "learning.md block 3", "exec"), ns)
    assert set(ns["rewards"]) == {f"robot_{i}" for i in range(8)}
    ns["env"].close()


def test_imitation_example_prints_the_table():
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "imitation.py"), "--quick"],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    ).stdout
    lines = [line for line in out.splitlines() if line.strip()]
    header = next(i for i, line in enumerate(lines) if line.startswith("policy"))
    names = [line.split()[0] for line in lines[header + 1 : header + 4]]
    assert names == ["expert", "imitation", "random"]
    for line in lines[header + 1 : header + 4]:
        assert 0.0 < float(line.split()[1]) < 2.0


# ---------------------------------------------------------------------------- SB3 options

SB3_KW = {"action_range": "symmetric", "observation": "image", "obs_size": (36, 36)}


def test_symmetric_actions_are_the_unit_actions_rescaled():
    """The same goals as unit actions and as symmetric ones: the same episode; the expert's
    action and the observed positions are 2 u - 1."""
    unit = rollout(make(), seed=3)
    sym_env = make(action_range="symmetric")
    assert (sym_env.action_space.low == -1).all() and (sym_env.action_space.high == 1).all()
    actions = [2 * i["expert_action"] - 1 for i in unit["infos"][:-1]]
    sym = rollout(sym_env, actions=actions, seed=3)
    # the same goals up to the float32 rounding of 2 u - 1 and back
    np.testing.assert_allclose(sym["rewards"], unit["rewards"], rtol=0, atol=1e-6)
    for a, b in zip(unit["obs"], sym["obs"], strict=True):
        np.testing.assert_allclose(b["positions"], 2 * a["positions"] - 1, atol=1e-5)
        np.testing.assert_allclose(b["mean"], a["mean"], atol=1e-4)
        assert sym_env.observation_space.contains(b)
    for a, b in zip(unit["infos"], sym["infos"], strict=True):
        np.testing.assert_allclose(b["expert_action"], 2 * a["expert_action"] - 1, atol=1e-5)
    sym_env.close()


def test_image_observation_is_the_maps_quantised_channel_first():
    maps_env, image_env = make(obs_size=(36, 36)), make(**SB3_KW)
    space = image_env.observation_space
    n = 8
    assert space["maps"].shape == (2, 36, 36) and space["maps"].dtype == np.uint8
    assert space["positions"].shape == (2 * n,)
    a, _ = maps_env.reset(seed=1)
    b, _ = image_env.reset(seed=1)
    assert space.contains(b)
    scale = image_env.unwrapped.mean_scale
    assert scale == pytest.approx(float(image_env.unwrapped.mission.truth.max()))
    expect_mean = np.rint(255 * np.clip(a["mean"] / np.float32(scale), 0, 1)).astype(np.uint8)
    expect_var = np.rint(255 * np.clip(a["variance"], 0, 1)).astype(np.uint8)
    np.testing.assert_array_equal(b["maps"][0], expect_mean)
    np.testing.assert_array_equal(b["maps"][1], expect_var)
    np.testing.assert_allclose(b["positions"], (2 * a["positions"] - 1).reshape(-1), atol=1e-6)
    assert b["maps"][1].max() > 200 and b["maps"][1].min() < 50  # prior far, measured near
    maps_env.close()
    image_env.close()


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_image_layout_passes_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    env = make(**SB3_KW)
    check_env(env.unwrapped)
    env.close()


def test_sb3_option_errors():
    with pytest.raises(swarmcov.ConfigError, match="action_range: must be one of unit, symmetric"):
        CoverageEnv(action_range="[-1, 1]")
    with pytest.raises(swarmcov.ConfigError, match="observation: must be one of maps, image"):
        CoverageEnv(observation="flat")
    for bad in (0, -1.0, float("nan"), True, "1"):
        with pytest.raises(swarmcov.ConfigError, match="mean_scale: must be a finite number > 0"):
            CoverageEnv(observation="image", mean_scale=bad)


def test_stable_baselines3_check_env_gives_no_warning_and_ppo_runs():
    """Runs where Stable-Baselines3 is installed (it is in no extra of the project)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env

    env = CoverageEnv(scenario="scenario1", overrides=FAST, **SB3_KW)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    model = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=8)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    env.close()


def test_parallel_symmetric_action_range():
    env = penv(action_range="symmetric")
    obs, infos = env.reset(seed=0)
    base = env.env
    unit = to_unit(base.world, base.snapshot()[0])
    for i, agent in enumerate(env.agents):
        space = env.action_space(agent)
        assert (space.low == -1).all() and (space.high == 1).all()
        assert env.observation_space(agent).contains(obs[agent])
        np.testing.assert_allclose(obs[agent]["position"], 2 * unit[i] - 1, atol=1e-6)
        assert space.contains(infos[agent]["expert_action"])
    env.step({a: infos[a]["expert_action"] for a in env.agents})
    env.close()
