"""Robot dynamics (``robots.dynamics``, :mod:`swarmcov.robots.dynamics`).

- ``single_integrator`` is the default and writes the files of a configuration that never
  named it, byte for byte (the fixtures of tests/test_engine_fixtures.py and
  tests/test_observe_act.py guard the engine's results themselves);
- the unicycle's commands realise a velocity exactly for the point ahead of the axle (checked
  against the point's derivative by finite differences) and stay within their bounds; every
  step of a mission's trajectory is a straight drive along the heading of at most
  ``v_max dt`` and a turn of at most ``omega_max dt``, recomputed from the files;
- the double integrator's velocity, recomputed from the trajectory, changes by at most
  ``a_max dt`` a step except at the emergency stops it counts;
- random worlds for each model, checked from the files they write: zero overlaps of real
  discs (recomputed distances) and no isolated robot held short of a clear waypoint
  (the progress check of tests/test_fuzz.py; robots that jam one another in a one-lane
  passage are not isolated: the mission's ``stalled_steps`` counts them, and
  ``docs/robots.md`` reports how often);
- an interrupted step of a unicycle mission is rolled back, headings included.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fixtures.results import assert_same_files, files_without_clock
from test_fuzz import (
    FIRST_SEED,
    STALL_BOUND,
    TOL,
    Run,
    draw,
    load,
    pair_distances,
    stalls,
    surface_clearance,
)

import swarmcov
from swarmcov.config import apply_overrides, parse_toml
from swarmcov.errors import ConfigError
from swarmcov.robots import DoubleIntegrator, Unicycle
from swarmcov.scenarios import load_scenario

FAST = ["iterations=3", "navigation.timeout=3.0"]
MODELS = ["single_integrator", "double_integrator", "unicycle"]


def _config(*extra: str, scenario: str = "scenario2") -> swarmcov.Config:
    return apply_overrides(load_scenario(scenario), [*FAST, *extra])


# ------------------------------------------------------------------------ configuration
def test_the_default_is_the_single_integrator_and_writes_the_same_files(tmp_path):
    config = _config()
    assert config.robots.dynamics == "single_integrator"
    named = config.replace_keys({"robots.dynamics": "single_integrator"})
    assert "dynamics" not in config.to_toml() and "dynamics" not in named.to_toml()
    assert_same_files(
        files_without_clock(swarmcov.run(config, seed=1)),
        files_without_clock(swarmcov.run(named, seed=1)),
    )


def test_dynamics_parameters_are_keys_of_robots_and_round_trip():
    config = _config("robots.dynamics=unicycle", "robots.omega_max=2.5", "robots.lookahead=0.03")
    assert config.robots.params == {"omega_max": 2.5, "lookahead": 0.03, "heading": 0.0}
    text = config.to_toml()
    assert 'dynamics = "unicycle"' in text and "omega_max = 2.5" in text
    assert parse_toml(text).robots == config.robots
    unset = _config("robots.dynamics=unicycle")
    assert "lookahead" not in unset.to_toml()  # its default: half the radius
    assert parse_toml(unset.to_toml()).robots == unset.robots


@pytest.mark.parametrize(
    "sets, message",
    [
        (["robots.dynamics=bicycle"], r"robots\.dynamics: must be one of 'single_integrator'"),
        (
            ["robots.dynamics=double_integrator", "robots.a_max=0"],
            r"robots\.a_max: must be a finite number > 0",
        ),
        (
            ["robots.dynamics=unicycle", "robots.omega_max=-1"],
            r"robots\.omega_max: must be a finite number > 0",
        ),
        (["robots.dynamics=unicycle", "robots.heading=nan"], r"robots\.heading: .*finite"),
        (["robots.a_max=1"], r"robots\.a_max: unknown key; allowed keys of \[robots\]"),
        (
            ["robots.dynamics=double_integrator", "robots.omega_max=1"],
            r"robots\.omega_max: unknown key.*a_max",
        ),
    ],
)
def test_bad_dynamics_are_refused_naming_the_key(sets, message):
    with pytest.raises(ConfigError, match=message):
        _config(*sets)


# ------------------------------------------------------------------------------ the models
def test_unicycle_commands_move_the_point_ahead_at_the_velocity_asked():
    """``v = u . h``, ``omega = u . h_perp / l`` realise ``u`` for ``c + l h``: checked by the
    point's central finite difference along the commanded motion (an independent
    derivative), and clipped to the bounds when asked too much."""
    rng = np.random.default_rng(0)
    ahead, dt = 0.02, 1e-6
    uni = Unicycle(v_max=10.0, omega_max=100.0, lookahead=ahead)
    uni.reset(np.zeros((50, 2)))
    uni.theta = rng.uniform(-math.pi, math.pi, 50)
    u = rng.normal(size=(50, 2)) * 0.3
    v, omega = uni.commands(u)

    def point(t: float) -> np.ndarray:  # the exact unicycle motion under constant (v, omega)
        th = uni.theta + omega * t
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(omega != 0, v / omega * (np.sin(th) - np.sin(uni.theta)), v * t * 0)
            y = np.where(omega != 0, -v / omega * (np.cos(th) - np.cos(uni.theta)), 0)
        return np.column_stack([x + ahead * np.cos(th), y + ahead * np.sin(th)])

    derivative = (point(dt) - point(-dt)) / (2 * dt)
    np.testing.assert_allclose(derivative, u, rtol=1e-6, atol=1e-9)
    slow = Unicycle(v_max=0.1, omega_max=1.0, lookahead=ahead)
    slow.reset(np.zeros((50, 2)))
    slow.theta = uni.theta
    v, omega = slow.commands(u * 10)
    assert np.all(np.abs(v) <= 0.1) and np.all(np.abs(omega) <= 1.0)
    assert np.any(np.abs(v) == 0.1) and np.any(np.abs(omega) == 1.0)


def test_double_integrator_limits_the_change_of_velocity():
    di = DoubleIntegrator(a_max=2.0)
    di.reset(np.zeros((3, 2)))
    desired = np.array([[1.0, 0.0], [0.05, 0.0], [0.0, -3.0]])
    proposal = di.propose(desired, dt=0.05)  # at most 0.1 away from the last velocity (0)
    np.testing.assert_allclose(proposal, [[0.1, 0.0], [0.05, 0.0], [0.0, -0.1]])
    di.commit(proposal, 0.05)
    di.commit(np.zeros((3, 2)), 0.05)  # the projection stopped two of them at once
    assert di.hard_brakes == 0  # 0.1 and 0.05 are within a_max * dt = 0.1
    di.commit(np.array([[0.3, 0.0], [0.0, 0.0], [0.0, 0.0]]), 0.05)
    assert di.hard_brakes == 1


def _steps(result) -> tuple[np.ndarray, np.ndarray]:
    """The displacement of every step ``(S, n, 2)`` and the step's mission iteration."""
    return np.diff(result.positions, axis=0), result.iteration[1:]


def test_a_unicycle_mission_drives_along_its_heading_within_its_bounds(tmp_path):
    config = _config("robots.dynamics=unicycle", "robots.omega_max=3.0", "robots.heading=1.0")
    mission = swarmcov.Mission(config, seed=2)
    saved = mission.run().save(tmp_path / "run")
    with np.load(saved / "trajectory.npz") as z:
        positions, heading = z["positions"], z["heading"]
    assert heading.shape == positions.shape[:2]
    np.testing.assert_array_equal(heading[0], 1.0)
    d = np.diff(positions, axis=0)
    dt, v_max = config.navigation.dt, config.navigation.v_max
    h = np.stack([np.cos(heading[:-1]), np.sin(heading[:-1])], axis=-1)
    forward = np.sum(d * h, axis=-1)
    sideways = d[..., 0] * h[..., 1] - d[..., 1] * h[..., 0]
    assert np.abs(sideways).max() < 1e-12  # no sideways motion: a unicycle
    assert np.abs(forward).max() <= v_max * dt * (1 + 1e-12)
    turn = (np.diff(heading, axis=0) + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(turn).max() <= 3.0 * dt * (1 + 1e-12)
    assert np.abs(turn).max() > 2.9 * dt  # the bound was reached: it is the bound that held
    assert np.abs(forward).max() > 0.5 * v_max * dt  # and the robots moved


def test_a_double_integrator_mission_keeps_its_acceleration():
    config = _config("robots.dynamics=double_integrator", "robots.a_max=0.5")
    mission = swarmcov.Mission(config, seed=2)
    result = mission.run()
    dt = config.navigation.dt
    v = np.diff(result.positions, axis=0) / dt
    v = np.concatenate([np.zeros((1, *v.shape[1:])), v])  # from rest
    change = np.linalg.norm(np.diff(v, axis=0), axis=-1) / dt
    over = int(np.count_nonzero(change > 0.5 * (1 + 1e-6)))
    assert over == mission.dynamics.hard_brakes
    assert over <= 0.01 * change.size
    assert change.max() > 0.45  # the robots accelerated at the bound


def test_an_interrupted_unicycle_step_is_rolled_back():
    config = _config("robots.dynamics=unicycle")
    plain = files_without_clock(swarmcov.run(config, seed=4))
    mission = swarmcov.Mission(config, seed=4)
    real, calls = mission.navigator.step, {"n": 0}

    def fake(*args):
        calls["n"] += 1
        if calls["n"] == 70:
            raise KeyboardInterrupt
        return real(*args)

    mission.navigator.step = fake
    while not mission.done:
        try:
            mission.step()
        except KeyboardInterrupt:
            pass
    assert calls["n"] > 70
    assert_same_files(plain, files_without_clock(mission.result()))


# ------------------------------------------------------------------------- random worlds
DRAWS = 4
"""Random worlds per dynamics model (the draws of tests/test_fuzz.py's sequence)."""


@pytest.fixture(scope="module")
def random_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Run]]:
    rng = np.random.default_rng(FIRST_SEED + 25)
    draws = []
    while len(draws) < DRAWS:
        d = draw(rng, len(draws))
        try:
            config = apply_overrides(load_scenario("scenario1"), list(d.overrides))
            swarmcov.Mission(config, seed=d.seed)  # the start packing fits
        except ConfigError:
            continue
        draws.append((d, config))
    root = tmp_path_factory.mktemp("robots")
    out: dict[str, list[Run]] = {}
    for model in MODELS:
        out[model] = []
        for d, config in draws:
            c = config.replace_keys({"robots.dynamics": model})
            result = swarmcov.run(c, seed=d.seed)
            out[model].append(Run(d, result.save(root / f"{model}-{d.index}")))
    return out


@pytest.mark.parametrize("model", MODELS)
def test_random_worlds_real_discs_never_overlap(random_runs, model):
    for run in random_runs[model]:
        traj, summary = load(run)
        p, r = traj["positions"], float(traj["radius"])
        assert summary["collisions"] == 0, run.draw
        if p.shape[1] > 1:
            assert pair_distances(p).min() >= 2 * r - TOL, run.draw
        clearance = surface_clearance(p.reshape(-1, 2), traj["obstacles"], traj["domain"])
        assert clearance.min() >= r - TOL, run.draw
        assert ("heading" in traj) == (model == "unicycle")


@pytest.mark.parametrize("model", MODELS)
def test_random_worlds_isolated_robots_do_not_stall(random_runs, model):
    """A robot alone, short of a waypoint it sees, gets closer to it within
    :data:`~test_fuzz.STALL_BOUND` steps (recomputed from the files; robots jammed together
    in a passage are not alone, and the mission's ``stalled_steps`` counts them)."""
    for run in random_runs[model]:
        traj, _ = load(run)
        delta = swarmcov.load_run(run.directory).config.navigation.delta
        longest, where = stalls(traj, delta, blocked_rays=True)
        assert longest <= STALL_BOUND, (run.draw, where)


def test_the_replay_and_the_snapshot_draw_the_heading(tmp_path):
    from swarmcov.replay import decode_array, embedded_data, write_replay

    config = _config("robots.dynamics=unicycle", "iterations=1")
    run_dir = swarmcov.run(config, seed=0).save(tmp_path / "run")
    out = tmp_path / "run.html"
    write_replay(run_dir, out, max_frames=50)
    frames = embedded_data(out.read_text(encoding="utf-8"))["frames"]
    step = decode_array(frames["step"])
    with np.load(run_dir / "trajectory.npz") as z:
        expected = z["heading"][step].astype(np.float32)
    np.testing.assert_array_equal(decode_array(frames["heading"]), expected)
    ideal = swarmcov.run(_config("iterations=1"), seed=0).save(tmp_path / "ideal")
    write_replay(ideal, tmp_path / "ideal.html", max_frames=50)
    assert "heading" not in embedded_data((tmp_path / "ideal.html").read_text())["frames"]
    # the snapshot's ticks: the unicycle's picture differs from the one without them
    from swarmcov.viz import snapshot_png

    result = swarmcov.load_run(run_dir)
    plain = swarmcov.load_run(run_dir)
    plain.extras.pop("heading")
    assert snapshot_png(result) != snapshot_png(plain)
