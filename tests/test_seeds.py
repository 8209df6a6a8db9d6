"""Seeds: one range, 0 .. 2**63 - 1, checked by one function at every entry point (the command
line's --seed, Mission, a sweep's and a benchmark's seeds, a drawn world's seed, the
environments' reset), each refusing before any work with the same words."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pandas as pd
import pytest

from swarmcov import Mission, load_scenario
from swarmcov.errors import ConfigError
from swarmcov.experiments.benchmark import parse_benchmark
from swarmcov.experiments.sweep import parse_sweep
from swarmcov.scenarios.random_world import random_world
from swarmcov.seeds import MAX_SEED, SEED_RANGE, check_seed, is_seed

TOO_BIG = (2**63, 2**64, 2**70, 2**128)
REFUSED = re.escape(SEED_RANGE)


def test_the_range_is_that_of_a_signed_64_bit_column():
    # the bound is what a results table holds as a signed 64-bit column, as its other integers;
    # past 2**64 a seed cannot be written at all
    assert MAX_SEED == np.iinfo(np.int64).max
    assert pd.DataFrame({"seed": [0, MAX_SEED]})["seed"].dtype == np.int64
    pd.DataFrame({"seed": [0, MAX_SEED]}).to_parquet(None)
    with pytest.raises(OverflowError):
        pd.DataFrame({"seed": [0, 2**70]}).to_parquet(None)


@pytest.mark.parametrize("value", [0, 1, MAX_SEED, np.int64(MAX_SEED), np.uint64(MAX_SEED)])
def test_seeds_in_range_are_taken(value):
    assert is_seed(value) and check_seed(value) == int(value)


@pytest.mark.parametrize("value", [-1, *TOO_BIG, np.uint64(2**63), True, 1.0, "3", None])
def test_seeds_out_of_range_are_refused_naming_the_range(value):
    assert not is_seed(value)
    with pytest.raises(ConfigError, match=rf"^where: must be {REFUSED}, got "):
        check_seed(value, "where")


@pytest.mark.parametrize("seed", TOO_BIG)
def test_mission_refuses_a_seed_out_of_range(seed):
    with pytest.raises(ConfigError, match=rf"^seed: must be {REFUSED}"):
        Mission(load_scenario("scenario1"), seed=seed)


def test_mission_takes_the_largest_seed():
    assert Mission(load_scenario("scenario1"), seed=MAX_SEED).seed == MAX_SEED


@pytest.mark.parametrize("seed", [2**63, 2**70])
def test_sweep_seed_lists_are_bounded(seed):
    with pytest.raises(ConfigError, match=rf"seeds: each seed must be {REFUSED}, got {seed}$"):
        parse_sweep(f'scenario = "scenario1"\nseeds = [0, {seed}]\n')
    assert parse_sweep(f'scenario = "scenario1"\nseeds = [{MAX_SEED}]\n').seeds == (MAX_SEED,)


BENCH = """
seeds = {seeds}
marks = [1.0]
[[worlds]]
label = "w"
{world}
[[controllers]]
name = "lloyd"
"""


def test_benchmark_seeds_and_world_seeds_are_bounded():
    world = 'scenario = "scenario1"'
    with pytest.raises(ConfigError, match=rf"seeds: each seed must be {REFUSED}, got {2**70}$"):
        parse_benchmark(BENCH.format(seeds=f"[1, {2**70}]", world=world))
    drawn = f"random = {{ features = 2, robots = 2, size = 16 }}\nseeds = [{2**64}]"
    with pytest.raises(ConfigError, match=rf"seeds: each seed must be {REFUSED}, got {2**64}$"):
        parse_benchmark(BENCH.format(seeds="1", world=drawn))


def test_random_world_refuses_a_seed_out_of_range():
    with pytest.raises(ConfigError, match=rf"^seed: must be {REFUSED}"):
        random_world(2, 2, 16, seed=2**70)


def test_environment_reset_refuses_a_seed_out_of_range():
    pytest.importorskip("gymnasium")
    from swarmcov.envs import CoverageEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = CoverageEnv(scenario="scenario1", overrides=["iterations=2"], obs_size=(4, 4))
    for seed in (-1, 2**63, 2**70):
        with pytest.raises(ConfigError, match=rf"^reset\(seed=\.\.\.\): must be {REFUSED}"):
            env.reset(seed=seed)
    env.close()
