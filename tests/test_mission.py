"""End-to-end missions: presets, reproducibility, the output contract."""

import json

import numpy as np
import pytest
from fixtures.results import files_without_clock
from scipy.linalg import cho_factor, cho_solve

import swarmcov
from swarmcov import partition
from swarmcov.config import apply_overrides
from swarmcov.errors import ConfigError
from swarmcov.scenarios import list_scenarios, load_scenario

SHORT = ["iterations=3", "navigation.timeout=2.0"]


def _short(name, *extra):
    return apply_overrides(load_scenario(name), [*SHORT, *extra])


@pytest.mark.parametrize("name", list_scenarios())
def test_every_preset_runs_safely_and_reproducibly(name):
    result = swarmcov.run(_short(name), seed=1)
    again = swarmcov.run(_short(name), seed=1)
    np.testing.assert_array_equal(result.positions, again.positions)
    np.testing.assert_array_equal(result.measurements, again.measurements)
    np.testing.assert_array_equal(result.posterior_variance, again.posterior_variance)
    s = result.summary()
    assert 1 <= s["iterations"] <= 3
    assert s["collisions"] == 0
    assert s["min_robot_clearance"] >= 0
    assert s["min_obstacle_clearance"] >= 0
    assert result.positions.shape == (result.steps + 1, s["robots"], 2)
    if result.config.sensing.kind == "point" and not result.config.sensing.every_steps:
        assert len(result.measurements) == s["iterations"] * s["robots"]


def test_same_seed_same_bytes():
    config = _short("scenario1")
    a = files_without_clock(swarmcov.run(config, seed=7))
    b = files_without_clock(swarmcov.run(config, seed=7))
    assert a[0].keys() == b[0].keys()
    for name in a[0]:
        assert a[0][name] == b[0][name], name
    assert a[1] == b[1] and a[2] == b[2]
    c = files_without_clock(swarmcov.run(config, seed=8))
    assert c[0]["measurements.csv"] != a[0]["measurements.csv"]


@pytest.mark.slow
def test_same_bytes_whatever_the_blas_threads():
    """One or two BLAS threads in the caller: the mission's files are the same bytes.

    Without the mission's own one-thread limit the two differ here from iteration 25 on
    (last bits of the variance) and the trajectories part at iteration 52.
    """
    from threadpoolctl import threadpool_limits

    config = apply_overrides(load_scenario("scenario2"), ["iterations=40", "robots=16"])
    runs = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            runs.append(files_without_clock(swarmcov.run(config, seed=0)))
    (fa, sa, ra), (fb, sb, rb) = runs
    assert fa.keys() == fb.keys()
    for name in fa:
        assert fa[name] == fb[name], name
    assert sa == sb and ra == rb


def test_outputs_follow_the_contract(tmp_path):
    config = _short("scenario2", "robots=4")
    result = swarmcov.run(config, seed=2)
    out = result.save(tmp_path / "run")
    names = {p.name for p in out.iterdir()}
    assert names == {
        "config.toml",
        "summary.json",
        "metrics.csv",
        "measurements.csv",
        "posterior.npz",
        "trajectory.npz",
        "history.npz",
        "provenance.json",
        "snapshot.png",
    }
    summary = json.loads((out / "summary.json").read_text())
    for key in (
        "swarmcov_version scenario seed robots strategy iterations mission_time_s wall_time_s "
        "final_max_variance final_mean_variance final_cost_true final_cost_estimated final_mse "
        "reached_variance_threshold min_robot_clearance min_obstacle_clearance collisions"
    ).split():
        assert key in summary, key
    assert summary["reached_variance_threshold"] is None
    traj = np.load(out / "trajectory.npz")
    steps = traj["positions"].shape[0] - 1
    assert summary["mission_time_s"] == pytest.approx(steps * config.navigation.dt)
    assert traj["goals"].shape == (summary["iterations"], 4, 2)
    assert traj["explore"].shape == (summary["iterations"], 4)
    np.testing.assert_allclose(np.diff(traj["time"]), config.navigation.dt)
    # min clearance in the summary is the minimum over the stored trajectory
    p = traj["positions"]
    d = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=3) + np.eye(4) * 1e9
    assert summary["min_robot_clearance"] == pytest.approx(d.min() - 2 * config.robots.radius)
    _assert_posterior_matches_measurements(out)
    # the history holds what each iteration's partition and decision were computed from
    hist = np.load(out / "history.npz")
    post = np.load(out / "posterior.npz")
    iters = summary["iterations"]
    assert hist["generators"].shape == (iters, 4, 2)
    assert hist["labels"].shape == hist["mean"].shape == (iters, *post["mean"].shape)
    assert np.array_equal(hist["mean"][-1], post["mean"].astype(np.float32))
    np.testing.assert_array_equal(hist["generators"][0], traj["positions"][0])
    np.testing.assert_array_equal(hist["generators"][1:], traj["centroids"][:-1])
    for k in range(iters):
        labels = partition.voronoi(result.world, hist["generators"][k])
        np.testing.assert_array_equal(hist["labels"][k], labels)
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["versions"]["numpy"] == np.__version__
    # the resolved configuration re-runs to the same mission
    again = swarmcov.run(swarmcov.load_scenario(str(out / "config.toml")), seed=2)
    np.testing.assert_array_equal(again.positions, result.positions)


def _assert_posterior_matches_measurements(out):
    """The saved posterior is the GP given exactly measurements.csv (direct batch solve)."""
    rows = np.loadtxt(out / "measurements.csv", delimiter=",", skiprows=1)
    post = np.load(out / "posterior.npz")
    x, y = rows[:, 2:4], rows[:, 4]
    gx, gy = np.meshgrid(post["x"], post["y"])
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    scale, noise = float(post["scale"]), float(post["noise_variance"])

    def k(a, b):
        return np.exp(-np.sum((a[:, None] - b[None]) ** 2, axis=2) / scale)

    f = cho_factor(k(x, x) + noise * np.eye(len(x)))
    ks = k(x, grid)
    mean = ks.T @ cho_solve(f, y)
    var = 1 - np.sum(ks * cho_solve(f, ks), axis=0)
    np.testing.assert_allclose(post["mean"].ravel(), mean, atol=1e-8)
    np.testing.assert_allclose(post["variance"].ravel(), var, atol=1e-8)


def test_measuring_along_trajectories(tmp_path):
    base = _short("scenario1", "robots=4")
    plain = swarmcov.run(base, seed=3)
    along = swarmcov.run(apply_overrides(base, ["mission.measure_every_steps=5"]), seed=3)
    assert len(along.measurements) > len(plain.measurements)
    # every along-trajectory measurement was taken at a recorded trajectory position
    pos = along.positions.reshape(-1, 2)
    m = along.measurements[:, 2:4]
    d = np.min(np.linalg.norm(m[:, None] - pos[None], axis=2), axis=1)
    assert d.max() == 0.0
    _assert_posterior_matches_measurements(along.save(tmp_path / "along"))


def test_variance_threshold_stops_and_strategy2_runs():
    config = _short("scenario3", "iterations=40", "strategy=2", "robots=6")
    result = swarmcov.run(config, seed=0)
    s = result.summary()
    m = result.metrics
    if s["reached_variance_threshold"]:
        assert m["max_variance"][-1] < 0.5
        assert np.all(m["max_variance"][:-1] >= 0.5)
    else:
        assert s["iterations"] == 40
    assert s["collisions"] == 0


def test_bad_seed():
    with pytest.raises(ConfigError, match="seed"):
        swarmcov.run(_short("scenario1"), seed=-1)


def test_cut_off_pocket_does_not_block_the_threshold():
    # Scenario 2's obstacle (0.85, 0.8, 0.15) seals off the top-right corner for robots of radius
    # 0.02 with clearance 0.01: that pocket can never be measured, so it must not count.
    config = apply_overrides(load_scenario("scenario3"), ["iterations=40", "robots=9"])
    result = swarmcov.run(config, seed=0)
    world = result.world
    pocket = world.flat_index(np.array([[0.97, 0.97]]))[0]
    assert world.reachable(0.02, 0.01).ravel()[pocket]  # reachable cell, but cut off
    assert result.summary()["reached_variance_threshold"] is True
    assert result.metrics["max_variance"][-1] < 0.5
    assert result.posterior_variance.ravel()[pocket] > 0.5


# ------------------------------------------------------------------ an interrupted step
STEP_STAGES = {
    # stage: (object of the mission, method, the call of iteration 2 that raises)
    "sensing": ("sensor", "measure", 1),
    "estimator-add": ("estimator", "add", 1),
    "estimator-read": ("estimator", "grid_mean_variance", 1),
    "partition": ("partition", "split", 1),
    "controller": ("controller", "decide", 1),
    "planning": ("planner", "plan_many", 1),
    "navigation": ("navigator", "step", 7),
    "sensing-along": ("sensor", "measure", 3),
    "metrics-row": ("recorder", "row", 1),
}


def _interrupt(mission, owner, method, nth, after=False):
    """``KeyboardInterrupt`` at the ``nth`` call of ``mission.owner.method`` in iteration 2
    (just before the real call, or just after it returned), once."""
    target = getattr(mission, owner)
    real = getattr(target, method)
    calls = {"n": 0, "raised": False}

    def fake(*args, **kwargs):
        if mission._state.iteration == 1 and not calls["raised"]:
            calls["n"] += 1
            if calls["n"] == nth:
                calls["raised"] = True
                if not after:
                    raise KeyboardInterrupt
                real(*args, **kwargs)
                raise KeyboardInterrupt
        return real(*args, **kwargs)

    setattr(target, method, fake)
    return calls


def _stepped(config, seed=2, *, interrupt=None, retries=1):
    mission = swarmcov.Mission(config, seed=seed)
    calls = _interrupt(mission, *interrupt) if interrupt else None
    while not mission.done:
        try:
            mission.step()
        except KeyboardInterrupt:
            retries -= 1
            assert retries >= 0, "interrupted more than once"
    if calls is not None:
        assert calls["raised"], "the interruption never happened"
    return mission


STEP_CONFIG = ["sensing.every_steps=5", "iterations=3", "navigation.timeout=2.0"]
_PLAIN = {}


def _plain():
    """The uninterrupted run's files and its generator's state at the end (made once)."""
    if not _PLAIN:
        mission = _stepped(apply_overrides(load_scenario("scenario1"), STEP_CONFIG))
        _PLAIN["files"] = files_without_clock(mission.result())
        _PLAIN["rng"] = mission.rng.bit_generator.state
    return _PLAIN


@pytest.mark.parametrize("stage", list(STEP_STAGES))
def test_an_interrupted_step_is_rolled_back(stage):
    """A ``KeyboardInterrupt`` in any stage of iteration 2, then more steps: the same bytes as a
    run that was never interrupted (not iteration 2's measurements twice), and the generator
    where the uninterrupted run left it."""
    config = apply_overrides(load_scenario("scenario1"), STEP_CONFIG)
    owner, method, nth = STEP_STAGES[stage]
    after = stage in ("sensing", "estimator-add")  # what it did is there, then Ctrl-C
    mission = _stepped(config, interrupt=(owner, method, nth, after))
    again = mission.result()
    a, b = _plain()["files"], files_without_clock(again)
    assert a[0].keys() == b[0].keys()
    for name in a[0]:
        assert a[0][name] == b[0][name], name
    assert a[1] == b[1] and a[2] == b[2]
    assert np.array_equal(np.unique(again.measurements[:, 0]), [1, 2, 3])
    assert mission.rng.bit_generator.state == _plain()["rng"]


@pytest.mark.parametrize("method", ["exact", "cells", "auto", "grid"])
def test_a_rolled_back_estimator_gives_the_same_bytes(method):
    """Every estimator, rebuilt by replaying its calls after an interrupted controller,
    gives the posterior of the uninterrupted run bit for bit."""
    config = apply_overrides(
        load_scenario("scenario1"), [*STEP_CONFIG, f"estimation.method={method}"]
    )
    plain = _stepped(config).result()
    again = _stepped(config, interrupt=("controller", "decide", 1)).result()
    assert plain.posterior_variance.tobytes() == again.posterior_variance.tobytes()
    assert plain.posterior_mean.tobytes() == again.posterior_mean.tobytes()
    assert plain.measurements.tobytes() == again.measurements.tobytes()
    assert plain.positions.tobytes() == again.positions.tobytes()


def test_a_failed_roll_back_breaks_the_mission():
    """Interrupted again while it rolls back, the mission refuses every later call."""
    config = apply_overrides(load_scenario("scenario1"), STEP_CONFIG)
    mission = swarmcov.Mission(config, seed=2)
    mission.step()
    _interrupt(mission, "controller", "decide", 1)

    def interrupted_again():
        raise KeyboardInterrupt

    mission._new_estimator = interrupted_again
    with pytest.raises(KeyboardInterrupt):
        mission.step()
    for call in (mission.step, mission.run, mission.result, lambda: mission.state):
        with pytest.raises(
            RuntimeError,
            match="iteration 2 was interrupted and could not be rolled back; build a new Mission",
        ):
            call()
