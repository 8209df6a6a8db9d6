"""Learning environments over :class:`swarmcov.Mission` (the ``envs`` extra:
``pip install "swarmcov[envs]"``; importing this package without it raises
:class:`swarmcov.extras.MissingExtra`, one line naming the extra).

Importing this package registers the Gymnasium environment ``swarmcov/Coverage-v0`` (and
nothing in :mod:`swarmcov.registry`). The environments drive their mission by its two halves,
:meth:`swarmcov.Mission.observe` and :meth:`swarmcov.Mission.act`::

    import gymnasium
    import swarmcov.envs

    env = gymnasium.make("swarmcov/Coverage-v0", scenario="scenario1", obs_size=(32, 32))
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(info["expert_action"])

:func:`parallel_env` gives the PettingZoo version, one agent per robot. See
``docs/learning.md`` for the spaces, the reward and the expert.
"""

from __future__ import annotations

from typing import Any

from ..extras import require

require("envs", "swarmcov.envs")

# imported after the check, which names the extra
import gymnasium  # noqa: E402

from .coverage import REWARDS, CoverageEnv, build_config  # noqa: E402

__all__ = [
    "ENV_ID",
    "REWARDS",
    "CoverageEnv",
    "build_config",
    "parallel_env",
]

ENV_ID = "swarmcov/Coverage-v0"
"""The Gymnasium id of :class:`CoverageEnv`."""

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="swarmcov.envs.coverage:CoverageEnv")


def parallel_env(**kwargs: Any):
    """The PettingZoo ``ParallelEnv`` (agents ``robot_0``, ``robot_1``, ...): see
    :class:`swarmcov.envs.parallel.CoverageParallelEnv` for the keywords."""
    from .parallel import CoverageParallelEnv

    return CoverageParallelEnv(**kwargs)
