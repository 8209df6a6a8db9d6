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
    assert list_scenarios() == ["scenario1", "scenario2", "scenario3", "swarm256"]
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
