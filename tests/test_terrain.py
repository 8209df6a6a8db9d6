"""The ``terrain`` field and preset: matplotlib's sample elevation model, normalised."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import cbook

import swarmcov
from swarmcov.errors import ConfigError
from swarmcov.field.terrain import terrain_elevation


def test_terrain_field_is_the_normalised_dem_at_its_cell_centres() -> None:
    dem = cbook.get_sample_data("jacksboro_fault_dem.npz")
    raw = np.asarray(dem["elevation"], dtype=float)
    assert dem["ymin"] > dem["ymax"]  # the file's first row is the north
    elevation, ref = terrain_elevation()
    np.testing.assert_array_equal(elevation, raw[::-1])
    assert ref["lat_min"] < ref["lat_max"] and ref["lon_min"] < ref["lon_max"]
    assert ref["lon_max"] - ref["lon_min"] == pytest.approx(raw.shape[1] * ref["dx"], rel=1e-3)

    config = swarmcov.load_scenario("terrain")
    mission = swarmcov.Mission(config.replace_key("mission.iterations", 1), seed=0)
    field = mission.field
    rows, cols = raw.shape
    r = np.array([0, 5, rows // 2, rows - 1])
    c = np.array([0, 7, cols // 2, cols - 1])
    # swarmcov row k (from the south) is the file's row rows - 1 - k
    points = np.column_stack([(c + 0.5) / cols, (r + 0.5) / rows])
    expected = (raw[rows - 1 - r, c] - raw.min()) / (raw.max() - raw.min())
    np.testing.assert_allclose(field(points), expected, rtol=1e-12, atol=1e-12)
    truth = mission.truth
    assert 0.0 <= truth.min() < 0.2 and 0.8 < truth.max() <= 1.0


def test_terrain_preset_starts_from_a_tenth_of_the_domain_not_the_truth() -> None:
    config = swarmcov.load_scenario("terrain")
    assert config.field.kind == "terrain"
    assert config.estimation.hyperparameters == "marginal_likelihood"
    xmin, xmax, _, _ = config.world.domain
    assert config.estimation.scale == pytest.approx((0.1 * (xmax - xmin)) ** 2)


def test_terrain_refuses_keys_it_does_not_read() -> None:
    with pytest.raises(ConfigError, match="field.file: not read by kind = 'terrain'"):
        swarmcov.load_scenario("terrain").replace_key("field.file", "x.npy")
