"""The two halves of an iteration: ``Mission.observe()`` and ``Mission.act(decision)``.

``step()`` is ``act(controller.decide(observe()))``: driving a mission by its halves with the
same decisions gives the bytes of ``run()``; each half is all or nothing; a wrong call or
decision is refused before any work, naming what is wrong."""

from __future__ import annotations

import numpy as np
import pytest
from fixtures.results import files_without_clock

import swarmcov
import swarmcov.mission  # (threadpoolctl sets KMP_DUPLICATE_LIB_OK when the mission loads it)
from swarmcov.config import apply_overrides
from swarmcov.controllers import Decision
from swarmcov.scenarios import load_scenario

FAST = ["iterations=3", "navigation.timeout=2.0", "sensing.every_steps=5"]


def _config(*extra: str) -> swarmcov.Config:
    return apply_overrides(load_scenario("scenario1"), [*FAST, *extra])


def _by_halves(mission: swarmcov.Mission, decide=None) -> list[dict]:
    """Drive ``mission`` by its halves; ``decide(observation)``: the decision (default the
    mission's own controller, with the mission's generator, as ``step()`` does)."""
    rows = []
    while not mission.done:
        observation = mission.observe()
        assert not mission.done  # an observed iteration is under way
        if not mission.decision_needed:
            rows.append(mission.act(None))
        elif decide is None:
            rows.append(mission.act(mission.controller.decide(observation, mission.rng)))
        else:
            rows.append(mission.act(decide(observation)))
    return rows


def _same(a, b) -> None:
    assert a[0].keys() == b[0].keys()
    for name in a[0]:
        assert a[0][name] == b[0][name], name
    assert a[1] == b[1] and a[2] == b[2]


@pytest.mark.parametrize(
    "extra",
    [(), ("var_threshold=0.3", "iterations=50")],
    ids=["iterations", "variance-threshold"],
)
def test_the_halves_with_the_controller_give_the_bytes_of_run(extra):
    config = _config(*extra)
    plain = swarmcov.run(config, seed=4)
    mission = swarmcov.Mission(config, seed=4)
    rows = _by_halves(mission)
    assert [r["iteration"] for r in rows] == list(range(1, len(rows) + 1))
    _same(files_without_clock(plain), files_without_clock(mission.result()))
    if extra:  # the threshold was met at a measurement: that iteration ran without a decision
        assert plain.reached_variance_threshold and len(rows) < 50


def test_observe_gives_what_the_controller_sees():
    seen = []

    class Recording:
        def __init__(self, inner):
            self.inner = inner

        def decide(self, observation, rng):
            seen.append(observation)
            return self.inner.decide(observation, rng)

    stepped = swarmcov.Mission(_config(), seed=1)
    stepped.controller = Recording(stepped.controller)
    stepped.step()
    halves = swarmcov.Mission(_config(), seed=1)
    observation = halves.observe()
    (expected,) = seen
    for name in expected.__dataclass_fields__:
        a, b = getattr(expected, name), getattr(observation, name)
        if isinstance(a, np.ndarray):
            assert a.tobytes() == b.tobytes() and a.shape == b.shape, name
            assert not b.flags.writeable, name
        elif name != "world":
            assert a == b, name
    assert observation.iteration == 1 and halves.state.iteration == 0


def test_outside_goals_are_the_goals_and_explore_is_recorded():
    config = _config("iterations=2")
    mission = swarmcov.Mission(config, seed=0)
    o = mission.observe()
    goal = np.array([0.3, 0.6])  # a free cell of scenario 1: kept as given
    row = mission.act(np.tile(goal, (o.n, 1)).tolist())  # a nested list is taken too
    assert row["iteration"] == 1 and row["explorers"] == 0
    np.testing.assert_array_equal(mission.state.goals, np.tile(goal, (o.n, 1)))
    o = mission.observe()
    explore = np.arange(o.n) % 2 == 0
    mission.act(Decision(goals=np.array(o.centroids), explore=explore))
    result = mission.result()
    np.testing.assert_array_equal(result.explore, [np.zeros(o.n, dtype=bool), explore])
    np.testing.assert_array_equal(result.goals[1], o.centroids)
    assert mission.done


def test_the_halves_with_outside_goals_equal_a_controller_giving_them():
    """Goals given to act() and the same goals given by a controller to step(): the same
    bytes (a controller that draws nothing)."""
    rng = np.random.default_rng(5)
    goals = [rng.uniform(0.05, 0.95, size=(8, 2)) for _ in range(3)]

    class Given:
        def decide(self, observation, rng):
            return Decision(goals[observation.iteration - 1], np.zeros(observation.n, bool))

    stepped = swarmcov.Mission(_config(), seed=2)
    stepped.controller = Given()
    while not stepped.done:
        stepped.step()
    halves = swarmcov.Mission(_config(), seed=2)
    _by_halves(halves, lambda o: goals[o.iteration - 1])
    _same(files_without_clock(stepped.result()), files_without_clock(halves.result()))


# ---------------------------------------------------------------------------- wrong calls


def test_act_without_an_observation_and_observe_twice_are_refused():
    mission = swarmcov.Mission(_config(), seed=0)
    with pytest.raises(RuntimeError, match=r"mission\.act: no observation .* call observe\(\)"):
        mission.act(np.zeros((8, 2)))
    o = mission.observe()
    for call in (mission.observe, mission.step):
        with pytest.raises(RuntimeError, match="iteration 1 was observed and waits for act"):
            call()
    mission.act(o.centroids)
    with pytest.raises(RuntimeError, match="no observation"):
        mission.act(o.centroids)
    while not mission.done:
        mission.act(mission.observe().centroids)
    with pytest.raises(RuntimeError, match="already done"):
        mission.observe()


BAD_DECISIONS = {
    "shape": (np.zeros((3, 2)), ValueError, r"goals must have shape \(8, 2\), got \(3, 2\)"),
    "flat": (np.zeros(16), ValueError, r"goals must have shape \(8, 2\), got \(16,\)"),
    "nan": (np.full((8, 2), np.nan), ValueError, r"goals must be finite, got \[nan, nan\]"),
    "inf": ([[0.5, 0.5]] * 7 + [[np.inf, 0.5]], ValueError, "finite.*for robot 7"),
    "strings": (np.full((8, 2), "a"), TypeError, "goals must be real numbers, got dtype <U1"),
    "bool": (np.ones((8, 2), bool), TypeError, "real numbers, got dtype bool"),
    "complex": (np.zeros((8, 2), complex), TypeError, "real numbers, got dtype complex128"),
    "ragged": ([[0.5, 0.5], [0.5]], TypeError, r"goals must be an array of shape \(8, 2\)"),
    "none": (
        None,
        TypeError,
        r"iteration \d needs a decision: a Decision or goals \(8, 2\), got None",
    ),
    "decision-shape": (
        Decision(np.zeros((8, 3)), np.zeros(8, bool)),
        ValueError,
        r"decision\.goals must have shape \(8, 2\), got \(8, 3\)",
    ),
    "explore-dtype": (
        Decision(np.full((8, 2), 0.5), np.zeros(8)),
        TypeError,
        "decision.explore must be bool, got dtype float64",
    ),
    "explore-shape": (
        Decision(np.full((8, 2), 0.5), np.zeros(7, bool)),
        ValueError,
        r"decision\.explore must have shape \(8,\), got \(7,\)",
    ),
}


def test_a_refused_decision_changes_nothing():
    """Every bad decision is refused, naming what is wrong; the mission then runs on as if it
    had never been given one."""
    plain = files_without_clock(swarmcov.run(_config(), seed=3))
    mission = swarmcov.Mission(_config(), seed=3)
    while not mission.done:
        o = mission.observe()
        for decision, error, message in BAD_DECISIONS.values():
            with pytest.raises(error, match=message):
                mission.act(decision)
        assert mission.decision_needed
        mission.act(mission.controller.decide(o, mission.rng))
    _same(plain, files_without_clock(mission.result()))


# ---------------------------------------------------------------------------- all or nothing

HALF_STAGES = {
    # stage: (object of the mission, method, the call of iteration 2 that raises, its half)
    "sensing": ("sensor", "measure", 1, "observe"),
    "estimator-read": ("estimator", "grid_mean_variance", 1, "observe"),
    "partition": ("partition", "split", 1, "observe"),
    "planning": ("planner", "plan_many", 1, "act"),
    "navigation": ("navigator", "step", 7, "act"),
    "sensing-along": ("sensor", "measure", 3, "act"),
    "metrics-row": ("recorder", "row", 1, "act"),
}


def _interrupt_once(mission, owner, method, nth):
    """``KeyboardInterrupt`` at the ``nth`` call of ``mission.owner.method`` in iteration 2
    (once iteration 1's metrics row is recorded, before iteration 2's is)."""
    target = getattr(mission, owner)
    real = getattr(target, method)
    calls = {"n": 0, "raised": False}

    def fake(*args, **kwargs):
        if len(mission.recorder.rows) == 1 and not calls["raised"]:
            calls["n"] += 1
            if calls["n"] == nth:
                calls["raised"] = True
                raise KeyboardInterrupt
        return real(*args, **kwargs)

    setattr(target, method, fake)
    return calls


@pytest.mark.parametrize("stage", list(HALF_STAGES))
def test_an_interrupted_half_is_rolled_back(stage):
    """A ``KeyboardInterrupt`` inside observe() leaves the mission as before it (observe again);
    inside act(), as after observe() (act again, with the same decision): the bytes of a run
    never interrupted, and the generator where it left it."""
    owner, method, nth, half = HALF_STAGES[stage]
    plain_mission = swarmcov.Mission(_config(), seed=2)
    plain = files_without_clock(plain_mission.run())
    mission = swarmcov.Mission(_config(), seed=2)
    calls = _interrupt_once(mission, owner, method, nth)
    while not mission.done:
        try:
            o = mission.observe()
        except KeyboardInterrupt:
            assert half == "observe" and mission._pending is None
            assert mission.state.iteration == 1 and not mission.decision_needed
            o = mission.observe()
        decision = mission.controller.decide(o, mission.rng)
        try:
            mission.act(decision)
        except KeyboardInterrupt:
            assert half == "act" and mission.decision_needed
            assert mission.state.iteration == 1
            mission.act(decision)
    assert calls["raised"]
    _same(plain, files_without_clock(mission.result()))
    assert mission.rng.bit_generator.state == plain_mission.rng.bit_generator.state


def test_a_failed_roll_back_of_a_half_breaks_the_mission():
    """Interrupted again while act() rolls back (its estimator's replay), the mission refuses
    every later call."""
    mission = swarmcov.Mission(_config(), seed=2)
    mission.step()
    o = mission.observe()

    def interrupted(*args):
        raise KeyboardInterrupt

    mission.recorder.row = interrupted  # after the measurements along reached the estimator
    mission._new_estimator = interrupted
    with pytest.raises(KeyboardInterrupt):
        mission.act(o.centroids)
    calls = (mission.observe, lambda: mission.act(o.centroids), mission.step, mission.result)
    for call in calls:
        with pytest.raises(RuntimeError, match="iteration 2 was interrupted and could not be"):
            call()
