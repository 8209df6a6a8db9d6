"""The worked examples of docs/architecture.md run as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from swarmcov import registry

DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
OBSERVE_ACT = [block for block in BLOCKS if "mission.observe()" in block]
STAGES = [block for block in BLOCKS if block not in OBSERVE_ACT]
REGISTERED = [("controller", "mean_times_variance"), ("sensor", "saturating"), ("estimator", "idw")]


@pytest.fixture
def clean_registry():
    yield
    for kind, name in REGISTERED:
        registry.unregister(kind, name)


def test_three_examples_are_documented() -> None:
    assert len(STAGES) == 3 and len(OBSERVE_ACT) == 1
    for block, (kind, name) in zip(STAGES, REGISTERED, strict=True):
        assert f'check_stage("{kind}", "{name}")' in block  # each checks its stage


@pytest.mark.parametrize("index", range(len(STAGES)))
def test_example_runs(index: int, clean_registry) -> None:
    name = f"{DOC.name} block {BLOCKS.index(STAGES[index]) + 1}"
    # as written: not under this file's ``from __future__ import annotations``
    exec(compile(STAGES[index], name, "exec", dont_inherit=True), {"__name__": "example"})
    kind, name = REGISTERED[index]
    assert name in registry.available(kind)


def test_observe_and_act_example_runs() -> None:
    ns: dict = {"__name__": "example"}
    exec(compile(OBSERVE_ACT[0], f"{DOC.name}: observe and act", "exec"), ns)
    mission = ns["mission"]
    assert mission.done and ns["row"]["iteration"] == 3
    result = mission.result()
    np.testing.assert_array_equal(result.goals, result.extras["centroids"])
