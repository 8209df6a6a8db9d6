"""The one range of seeds swarmcov takes, everywhere: ``0 .. MAX_SEED`` (``2**63 - 1``).

A seed names a run (``swarmcov run --seed``, a sweep's or a benchmark's ``seeds``, a drawn
world's seed, ``Mission(config, seed)``, the environments' ``reset(seed=...)``), and it is
written where a run is recorded: ``summary.json``, the sweep's and the benchmark's tables, whose
seed column is a 64-bit integer. numpy's generators take larger seeds, but a seed that cannot be
written would fail after the work, so every entry point refuses it with :func:`check_seed`
before any work starts.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = ["MAX_SEED", "SEED_RANGE", "check_seed", "is_seed"]

#: The largest seed: the largest signed 64-bit integer (the seed columns' type).
MAX_SEED = 2**63 - 1
#: The range in words, as messages state it.
SEED_RANGE = f"an integer in 0 .. 2**63 - 1 ({MAX_SEED})"


def is_seed(value: Any) -> bool:
    """Whether ``value`` is an integer (not a bool) in ``0 .. MAX_SEED``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        return False
    return 0 <= int(value) <= MAX_SEED


def check_seed(value: Any, where: str = "seed") -> int:
    """``value`` as an int; a one-line :class:`ConfigError` ``<where>: must be an integer in 0
    .. 2**63 - 1 (...), got <value>`` unless it is one."""
    if not is_seed(value):
        raise ConfigError(f"{where}: must be {SEED_RANGE}, got {value!r}")
    return int(value)
