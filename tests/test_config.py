import numpy as np
import pytest

from swarmcov.config import Config, apply_overrides, parse_toml
from swarmcov.errors import ConfigError
from swarmcov.scenarios import list_scenarios, load_scenario, scenario_descriptions


def test_defaults_are_the_papers():
    c = Config()
    n = c.navigation
    assert (n.v_max, n.k_prop, n.w, n.dt, n.timeout, n.delta) == (0.2, 3.0, 1.0, 0.05, 10.0, 0.01)
    assert n.steps_per_iteration == 200
    assert (c.robots.radius, c.robots.clearance) == (0.02, 0.01)
    assert c.world.spacing == 0.02
    assert (c.estimation.kernel, c.estimation.scale) == ("gaussian", 0.04)
    assert c.model_noise_variance == 0.01
    assert c.partition.distance == "geodesic"


def test_presets_registered_and_described():
    assert list_scenarios() == [
        "maze",
        "office",
        "plume",
        "scenario1",
        "scenario2",
        "scenario3",
        "spill",
        "swarm256",
        "terrain",
        "warehouse",
    ]
    for name, desc in scenario_descriptions().items():
        assert desc, name
        assert load_scenario(name).name == name


def test_scenario_values():
    s1 = load_scenario("scenario1")
    assert s1.world.obstacles == (
        (0.2, 0.2, 0.12),
        (0.8, 0.8, 0.12),
        (0.8, 0.2, 0.05),
        (0.2, 0.8, 0.05),
    )
    assert s1.robots.count == 8 and s1.mission.iterations == 100 and s1.mission.strategy == 1
    s3 = load_scenario("scenario3")
    assert s3.mission.var_threshold == 0.5
    assert s3.world == load_scenario("scenario2").world


def test_toml_round_trip():
    c = apply_overrides(
        load_scenario("scenario2"), ["robots=12", "estimation.kernel='exponential'"]
    )
    again = parse_toml(c.to_toml())
    assert again == parse_toml(again.to_toml())
    assert again.robots.count == 12 and again.estimation.kernel == "exponential"
    assert again.to_dict() == c.to_dict()


@pytest.mark.parametrize(
    "text, key",
    [
        ("[world]\nspacingg = 0.1\n", "world.spacingg"),
        ("[worlds]\n", "worlds"),
        ("[robots]\nradius = -1\n", "robots.radius"),
        ("[robots]\ncount = 0\n", "robots.count"),
        ("[navigation]\nv_max = 0\n", "navigation.v_max"),
        ("[navigation]\ndt = -0.1\n", "navigation.dt"),
        ("[mission]\nstrategy = 3\n", "mission.strategy"),
        ("[estimation]\nkernel = 'matern'\n", "estimation.kernel"),
        ("[partition]\ndistance = 'manhattan'\n", "partition.distance"),
        ("[world]\nspacing = \n", "malformed TOML"),
        ("[robots]\nstart = 'positions'\n", "robots.positions"),
    ],
)
def test_bad_config_names_key(text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        parse_toml(text)


def test_bad_override():
    with pytest.raises(ConfigError, match="nosuch"):
        apply_overrides(Config(), ["nosuch.key=1"])
    with pytest.raises(ConfigError, match="section.key=value"):
        apply_overrides(Config(), ["robots"])


def test_unknown_scenario():
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    with pytest.raises(ConfigError, match="does not exist"):
        load_scenario("missing/file.toml")


def test_override_of_field_noise_reaches_the_model():
    c = apply_overrides(load_scenario("scenario1"), ["field.noise_variance=0.05"])
    assert c.field.noise_variance == 0.05 and c.model_noise_variance == 0.05
    c = apply_overrides(c, ["estimation.noise_variance=0.2"])
    assert c.field.noise_variance == 0.05 and c.model_noise_variance == 0.2


# ------------------------------------------------------------------ schema and its messages
import dataclasses  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Literal  # noqa: E402

from pydantic import ValidationError  # noqa: E402

from swarmcov import registry  # noqa: E402
from swarmcov.config import (  # noqa: E402
    NOISE_FLOOR,
    RobotsConfig,
    WorldConfig,
    read_toml,
)
from swarmcov.config.rules import PositiveFloat  # noqa: E402
from swarmcov.config.schema import SECTIONS  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures" / "runs"
NEW_KEYS = {
    "field": ["kind"],
    "estimation": ["hyperparameters", "refit_every", "refit_growth", "fit_points"],
    "partition": ["method", "cells"],
    "mission": ["time_limit_s"],
    "navigation": ["obstacle_horizon_s", "robot_horizon_s", "unstick"],
}
NEW_TABLES = ["sensing", "planning", "controller", "metrics"]


def _tables(text: str) -> dict[str, list[str]]:
    """TOML text as table name -> its lines (the top-level keys under "")."""
    out: dict[str, list[str]] = {"": []}
    current = ""
    for line in text.splitlines():
        if line.startswith("[") and not line.startswith("[["):
            current = line.strip("[]")
            out[current] = []
        elif line.strip():
            out[current].append(line)
    return out


@pytest.mark.parametrize(
    "run", sorted(f"{p.parent.name}/{p.name}" for p in FIXTURES.glob("*/*") if p.is_dir())
)
def test_to_toml_keeps_every_existing_line_in_order(run):
    """Today's files: every line as before, in the same order; new keys appended at the end of
    their table, new tables after [mission]; the former [decision] table is now [controller]."""
    old_text = (FIXTURES / run / "config.toml").read_text()
    new_text = read_toml(FIXTURES / run / "config.toml").to_toml()
    old, new = _tables(old_text), _tables(new_text)
    decision = old.pop("decision")
    # mission.measure_every_steps is now sensing.every_steps
    (moved,) = [ln for ln in old["mission"] if ln.startswith("measure_every_steps = ")]
    old["mission"].remove(moved)
    assert moved.replace("measure_every_steps", "every_steps") in new["sensing"]
    assert list(new) == [*old, *NEW_TABLES]
    for table, lines in old.items():
        keys = NEW_KEYS.get(table, [])
        kept = [ln for ln in new[table] if ln.split(" = ")[0] not in keys]
        assert kept == lines, table
        assert new[table][len(lines) :] == [ln for ln in new[table] if ln.split(" = ")[0] in keys]
    assert new["controller"] == ['name = "prabowo2019"', *decision]
    assert (
        tomllib.loads(new_text)["controller"]["probability"]
        == tomllib.loads(old_text)["decision"]["probability"]
    )


def test_types_after_validation():
    c = parse_toml("[world]\ndomain = [0, 2, 0, 1]\nobstacles = [[1, 0.5, 0.1]]\n")
    assert c.world.domain == (0.0, 2.0, 0.0, 1.0) and all(type(v) is float for v in c.world.domain)
    assert c.world.obstacles == ((1.0, 0.5, 0.1),)
    assert type(c.robots.count) is int and c.robots.center is None
    assert c.world == WorldConfig(domain=[0, 2, 0, 1], obstacles=[[1, 0.5, 0.1]])
    again = parse_toml(c.to_toml())
    assert hash(again) == hash(parse_toml(again.to_toml()))
    with pytest.raises(ValidationError, match="frozen"):
        c.world.spacing = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "text, message",
    [
        ("[robots]\nradius = -1\n", "robots.radius: must be a finite number > 0, got -1"),
        ("[robots]\nradius = 'a'\n", "robots.radius: must be a finite number > 0, got 'a'"),
        ("[robots]\ncount = 2.5\n", "robots.count: must be an integer >= 1, got 2.5"),
        ("[robots]\ncount = true\n", "robots.count: must be an integer >= 1, got True"),
        ("[world]\ndomain = 'x'\n", "world.domain: must be [xmin, xmax, ymin, ymax], got 'x'"),
        (
            "[world]\nspacingg = 0.1\n",
            "world.spacingg: unknown key; allowed keys of [world]: domain, map, obstacles, "
            "polygons, rectangles, spacing, walls",
        ),
        ("world = 3\n", "world: must be a table of keys, got 3"),
        (
            "[estimation]\nkernel = 'matern'\n",
            "estimation.kernel: must be one of 'gaussian', 'exponential', got 'matern'",
        ),
        (
            "[navigation]\ntimeout = 0.01\n",
            "navigation.timeout: must be >= navigation.dt (0.05), got 0.01",
        ),
        (
            "[mission]\ntime_limit_s = 0\n",
            "mission.time_limit_s: must be a finite number > 0, got 0",
        ),
        (  # a quoted number is text, not a number
            "[navigation]\nv_max = '0.3'\n",
            "navigation.v_max: must be a finite number > 0, got '0.3'",
        ),
        (
            "[controller]\nprobability = 'cubic'\n",
            "controller.probability: must be one of 'linear', 'squared', got 'cubic'",
        ),
        (
            "[controller]\ngain = 1\n",
            "controller.gain: unknown key; allowed keys of [controller]: name, probability",
        ),
    ],
)
def test_error_is_one_line_with_key_rule_and_value(text, message):
    with pytest.raises(ConfigError) as err:
        parse_toml(text)
    assert str(err.value) == message


def test_strategy_error_lists_numbers_and_names():
    with pytest.raises(ConfigError) as err:
        parse_toml("[mission]\nstrategy = 3\n")
    names = ", ".join(repr(n) for n in registry.available("strategy"))
    assert str(err.value) == f"mission.strategy: must be 1, 2 or one of {names}, got 3"
    assert "'all_arrived', 'majority_arrived'" in names


def test_unknown_table_lists_the_allowed_ones():
    with pytest.raises(ConfigError) as err:
        parse_toml("[worlds]\n")
    msg = str(err.value)
    assert msg.startswith("worlds: unknown table or key; allowed: ")
    assert all(name in msg for name in ("name", "description", *SECTIONS))


def test_sections_built_directly_raise_config_error():
    with pytest.raises(ConfigError, match=r"^robots\.radius: "):
        RobotsConfig(radius=0)


@pytest.mark.parametrize(
    "key, kind, default",
    [
        ("field.kind", "field", "bumps"),
        ("sensing.kind", "sensor", "point"),
        ("estimation.method", "estimator", "exact"),
        ("partition.method", "partition", "voronoi"),
        ("planning.method", "planner", "astar"),
        ("navigation.navigator", "navigator", "hrvo"),
        ("controller.name", "controller", "prabowo2019"),
    ],
)
def test_stage_names_come_from_the_registry(key, kind, default):
    section, name = key.split(".")
    assert getattr(getattr(Config(), section), name) == default
    with pytest.raises(ConfigError) as err:
        Config().replace_key(key, "bogus")
    for valid in registry.available(kind):
        assert repr(valid) in str(err.value)
    assert str(err.value).startswith(f"{key}: must be one of ") and "got 'bogus'" in str(err.value)
    entry = registry.get(kind, default)
    registry.register(kind, "mine", entry.factory, params=entry.params)
    try:
        assert getattr(getattr(Config().replace_key(key, "mine"), section), name) == "mine"
    finally:
        registry.unregister(kind, "mine")
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        Config().replace_key(key, "mine")


@dataclasses.dataclass(frozen=True)
class _GreedyParams:
    gain: float = 2.0
    mode: Literal["near", "far"] = "near"


@pytest.fixture
def greedy():
    registry.register("controller", "greedy", lambda *a: None, params=_GreedyParams)
    yield
    registry.unregister("controller", "greedy")


def test_controller_parameters_validated_against_the_entry(greedy):
    c = parse_toml("[controller]\nname = 'greedy'\nmode = 'far'\n")
    assert c.controller.name == "greedy"
    assert dict(c.controller.params) == {"gain": 2.0, "mode": "far"}  # defaults filled in
    with pytest.raises(TypeError):
        c.controller.params["gain"] = 1.0  # type: ignore[index]
    assert parse_toml(c.to_toml()).controller == c.controller
    assert '[controller]\nname = "greedy"\ngain = 2.0\nmode = "far"\n' in c.to_toml()
    with pytest.raises(ConfigError) as err:
        parse_toml("[controller]\nname = 'greedy'\nprobability = 'linear'\n")
    assert str(err.value) == (
        "controller.probability: unknown key; allowed keys of [controller]: gain, mode, name"
    )
    with pytest.raises(ConfigError, match=r"^controller\.mode: must be one of 'near', 'far'"):
        parse_toml("[controller]\nname = 'greedy'\nmode = 'up'\n")
    with pytest.raises(ConfigError, match=r"^controller\.gain: .*got 'x'"):
        parse_toml("[controller]\nname = 'greedy'\ngain = 'x'\n")


class _Frozen:
    """A navigator with a key of its own, registered as a class (its Params, its factory)."""

    @dataclasses.dataclass(frozen=True)
    class Params:
        stiffness: PositiveFloat = 1.0

    def __init__(self, stiffness: float) -> None:
        self.stiffness = stiffness

    @classmethod
    def from_config(cls, config, world):
        return cls(**config.navigation.params)

    def step(self, positions, velocities, preferred):
        return np.zeros_like(velocities)


def test_the_navigators_keys_are_its_own():
    """HRVO's keys of [navigation] (w, the horizons, the neighbours) are the hrvo navigator's:
    another navigator refuses them and has its own; the mission's keys serve every navigator,
    and the default table is written in the order its files always had."""
    assert list(Config().to_dict()["navigation"]) == [
        "navigator", "v_max", "k_prop", "w", "dt", "timeout", "delta", "obstacle_horizon_s",
        "unstick",
    ]  # fmt: skip
    hrvo = Config().navigation
    assert dict(hrvo.params) == {
        "w": 1.0, "neighbor_distance": None, "max_neighbors": None, "obstacle_horizon_s": 1.0,
        "robot_horizon_s": None,
    }  # fmt: skip
    assert hrvo.w == 1.0 and hrvo.v_max == 0.2  # a key of the navigator, one of the mission
    entry = registry.register("navigator", "frozen", _Frozen)
    try:
        assert entry.params is _Frozen.Params and entry.stage is _Frozen
        frozen = parse_toml("[navigation]\nnavigator = 'frozen'\nstiffness = 3\nv_max = 0.3\n")
        assert dict(frozen.navigation.params) == {"stiffness": 3.0}
        assert frozen.navigation.v_max == 0.3
        with pytest.raises(ConfigError) as err:
            parse_toml("[navigation]\nnavigator = 'frozen'\nw = 2.0\n")
        assert str(err.value) == (
            "navigation.w: unknown key; allowed keys of [navigation]: delta, dt, k_prop, "
            "navigator, stiffness, timeout, unstick, v_max"
        )
        with pytest.raises(ConfigError, match=r"^navigation\.stiffness: must be a finite number"):
            parse_toml("[navigation]\nnavigator = 'frozen'\nstiffness = 0\n")
        # choosing the navigator resets the table's navigator keys to its defaults
        assert dict(Config().replace_key("navigation.navigator", "frozen").navigation.params) == {
            "stiffness": 1.0
        }
    finally:
        registry.unregister("navigator", "frozen")


def test_switching_controller_resets_its_parameters(greedy):
    squared = Config().replace_key("decision.probability", "squared")
    g = squared.replace_key("controller.name", "greedy")
    assert dict(g.controller.params) == {"gain": 2.0, "mode": "near"}
    back = g.replace_key("controller.name", "prabowo2019")
    assert dict(back.controller.params) == {"probability": "linear"}
    both = squared.replace_keys([("controller.gain", 5.0), ("controller.name", "greedy")])
    assert both.controller.params["gain"] == 5.0
    same = squared.replace_key("controller.name", "prabowo2019")  # same controller: kept
    assert same.controller.params["probability"] == "squared"


def test_legacy_decision_table_reads_into_the_controller():
    c = parse_toml("[decision]\nprobability = 'squared'\n")
    assert c.controller.params["probability"] == "squared"
    assert c.decision.probability == "squared"
    assert "[decision]" not in c.to_toml() and "decision" not in c.to_dict()
    assert c == Config().replace_key("decision.probability", "squared")
    assert c == parse_toml("[controller]\nprobability = 'squared'\n")
    assert parse_toml(
        "[decision]\nprobability = 'squared'\n[controller]\nprobability = 'squared'\n"
    )
    with pytest.raises(ConfigError, match=r"^decision\.probability: conflicts with controller"):
        parse_toml("[decision]\nprobability = 'squared'\n[controller]\nprobability = 'linear'\n")
    with pytest.raises(ConfigError, match=r"^decision\.colour: unknown key"):
        parse_toml("[decision]\ncolour = 1\n")


def test_strategy_names_normalised_to_the_papers_numbers():
    for name, number in (("all_arrived", 1), ("majority_arrived", 2)):
        c = Config().replace_key("strategy", name)
        assert c.mission.strategy == number
        assert c.to_toml() == Config().replace_key("strategy", number).to_toml()
    entry = registry.get("strategy", "all_arrived")
    registry.register("strategy", "patient", entry.factory)
    try:
        c = parse_toml("[mission]\nstrategy = 'patient'\n")
        assert c.mission.strategy == "patient"
        assert parse_toml(c.to_toml()).mission == c.mission
    finally:
        registry.unregister("strategy", "patient")


def test_time_limit_is_optional_and_written_last_in_mission():
    assert Config().mission.time_limit_s is None and "time_limit_s" not in Config().to_toml()
    c = Config().replace_key("mission.time_limit_s", 12.5)
    assert list(c.to_dict()["mission"])[-1] == "time_limit_s" and c.mission.time_limit_s == 12.5
    with pytest.raises(ConfigError, match=r"^mission\.time_limit_s: .*got inf"):
        Config().replace_key("mission.time_limit_s", float("inf"))


# ------------------------------------------------------------------ start positions
def test_setting_positions_switches_the_start_mode():
    c = apply_overrides(
        load_scenario("scenario1"), ["robots.positions=[[0.5, 0.3], [0.5, 0.7]]", "robots=2"]
    )
    assert c.robots.start == "positions" and c.robots.positions == ((0.5, 0.3), (0.5, 0.7))
    back = c.replace_key("robots.start", "pack")
    assert back.robots.start == "pack" and back.robots.positions == ()
    with pytest.raises(ConfigError) as err:
        apply_overrides(load_scenario("scenario1"), ["robots.positions=[[0.5, 0.3]]"])
    assert str(err.value) == "robots.count: must equal the number of robots.positions (1), got 8"
    with pytest.raises(ConfigError, match=r"robots\.positions: given with start = 'pack'"):
        parse_toml("[robots]\npositions = [[0.5, 0.5]]\n")


@pytest.mark.parametrize(
    "positions, needle",
    [
        ("[[1.5, 0.5]]", "domain"),
        ("[[0.2, 0.2]]", "obstacle"),  # scenario1 has an obstacle of radius 0.12 at (0.2, 0.2)
        ("[[0.5, 0.5], [0.52, 0.5]]", "overlap"),
    ],
)
def test_invalid_positions_rejected_before_the_run(positions, needle):
    n = positions.count("[") - 1
    with pytest.raises(ConfigError, match=needle) as err:
        apply_overrides(
            load_scenario("scenario1"), [f"robots.positions={positions}", f"robots={n}"]
        )
    assert str(err.value).startswith("robots.positions[")


# ------------------------------------------------------------------ finite results
def test_noise_variance_floor():
    with pytest.raises(ConfigError, match=r"^estimation\.noise_variance: .*>= 1e-10.*got 1e-300"):
        Config().replace_key("estimation.noise_variance", 1e-300)
    c = Config().replace_keys([("field.noise_variance", 1e-300)])
    with pytest.raises(ConfigError, match=r"^estimation\.noise_variance: must be set >= 1e-10"):
        c.to_toml()
    assert Config().replace_key("estimation.noise_variance", NOISE_FLOOR).model_noise_variance == (
        NOISE_FLOOR
    )


def test_noise_floor_keeps_the_exact_gp_finite():
    """A noise-free field with the model noise at the floor: repeated measurements of the same
    cells (the Cholesky factor's weak point) still give a finite posterior."""
    import swarmcov

    c = apply_overrides(
        load_scenario("scenario1"),
        [
            "iterations=12",
            "navigation.timeout=2.0",
            "field.noise_variance=0",
            f"estimation.noise_variance={NOISE_FLOOR!r}",
            "mission.measure_every_steps=4",
        ],
    )
    result = swarmcov.run(c, seed=0)
    assert np.isfinite(result.summary()["final_max_variance"])


def test_field_weights_bounded_so_the_truth_is_finite():
    from swarmcov.config import MAX_FIELD_WEIGHT
    from swarmcov.field import SensoryField
    from swarmcov.world import World

    with pytest.raises(ConfigError, match=r"^field\.bumps\[1\]: .*got 1e\+308"):
        parse_toml("[field]\nbumps = [[0.5, 0.5, 1.0], [0.5, 0.5, 1e308]]\n")
    bumps = [[0.5, 0.5, MAX_FIELD_WEIGHT]] * 4 + [[0.2, 0.2, -MAX_FIELD_WEIGHT]]
    c = Config().replace_key("field.bumps", bumps)
    truth = SensoryField(np.asarray(c.field.bumps), c.field.scale)(World().centres)
    assert np.all(np.isfinite(truth))


@dataclasses.dataclass(frozen=True)
class _EveryParams:
    every: int = 20


def test_any_stage_table_takes_its_entrys_parameters():
    """A registered stage with a ``params`` class gets its keys in its table, validated,
    defaults filled in, readable as attributes, written after the table's own keys."""
    entry = registry.get("strategy", "all_arrived")
    registry.register("strategy", "every", entry.factory, params=_EveryParams)
    try:
        c = parse_toml("[mission]\nstrategy = 'every'\nevery = 5\n")
        assert c.mission.params == {"every": 5} and c.mission.every == 5
        assert list(c.to_dict()["mission"])[-1] == "every"
        assert parse_toml(c.to_toml()).mission == c.mission
        assert c.replace_key("strategy", 1).mission.params == {}  # back to strategy 1: reset
        assert Config().replace_key("strategy", "every").mission.every == 20
        with pytest.raises(
            ConfigError,
            match=r"^mission\.every: must be an integer, got 'x'|"
            r"^mission\.every: .*got 'x'",
        ):
            parse_toml("[mission]\nstrategy = 'every'\nevery = 'x'\n")
        with pytest.raises(ConfigError, match=r"^mission\.every: unknown key; allowed keys"):
            parse_toml("[mission]\nevery = 5\n")  # strategy 1 has no parameters
    finally:
        registry.unregister("strategy", "every")
    with pytest.raises(AttributeError):
        _ = Config().mission.every


# The overrides that give each error docs/configuration.md quotes under "## Errors", by key path.
DOCUMENTED_ERRORS = {
    "robots.radius": ["robots.radius=-1"],
    "world.spacingg": ["world.spacingg=0.1"],
    "navigation.timeout": ["navigation.timeout=0.01"],
    "robots.positions[1]": [
        "robots.count=2",
        'robots.start="positions"',
        "robots.positions=[[0.5, 0.5], [0.53, 0.5]]",
    ],
}


def test_the_errors_docs_quote_are_the_ones_printed():
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "configuration.md").read_text(encoding="utf-8")
    section = text.split("\n## Errors\n", 1)[1].split("\n## ", 1)[0]
    quoted = [line[4:] for line in section.splitlines() if line.startswith("    ")]
    assert sorted(line.split(":")[0] for line in quoted) == sorted(DOCUMENTED_ERRORS)
    for line in quoted:
        sets = DOCUMENTED_ERRORS[line.split(":")[0]]
        with pytest.raises(ConfigError) as info:
            apply_overrides(load_scenario("scenario1"), sets)
        assert str(info.value) == line
