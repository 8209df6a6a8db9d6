"""The coverage mission as a PettingZoo ``ParallelEnv``: one agent per robot.

Agents ``robot_0 .. robot_{n-1}`` act at once; each one's action is its own goal
(``Box(0, 1, (2,), float32)``, normalised coordinates) and the joint action is one step of
:class:`~swarmcov.envs.CoverageEnv`, whose mission, planner and navigator do the rest. Each agent
observes its own position, its ``k`` nearest neighbours within ``comm_range`` and the
``window x window`` cells of the posterior around it; every agent gets the team reward. See
``docs/learning.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..config import Config
from ..config.resources import check_memory
from ..errors import ConfigError
from ..mission.blas import one_blas_thread
from .coverage import ACTION_RANGES, CoverageEnv
from .features import local_windows, nearest_neighbors, to_unit

__all__ = ["CoverageParallelEnv"]


class CoverageParallelEnv(ParallelEnv):
    """Keywords: ``scenario``, ``overrides``, ``set``, ``reward`` and ``expert`` as for
    :class:`CoverageEnv`; ``comm_range`` (domain units, default 0.3): how far an agent sees
    other robots; ``neighbors`` (default 4): how many of them (the nearest, padded);
    ``window`` (cells, default 7): the side of the local posterior windows; ``action_range``
    (``"unit"`` or ``"symmetric"``) as for :class:`CoverageEnv`: each agent's action, its
    ``position`` and its expert action in ``[0, 1]`` or ``[-1, 1]``."""

    metadata = {"name": "swarmcov_coverage_v0", "render_modes": []}

    def __init__(
        self,
        scenario: str | Config = "scenario1",
        overrides: list[str] | tuple[str, ...] = (),
        set: dict[str, Any] | None = None,
        comm_range: float = 0.3,
        window: int = 7,
        neighbors: int = 4,
        reward: str = "true",
        expert: bool = True,
        render_mode: str | None = None,
        action_range: str = "unit",
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode: this environment does not render, got {render_mode!r}")
        if not (isinstance(comm_range, (int, float)) and comm_range >= 0):
            raise ConfigError(f"comm_range: must be a number >= 0, got {comm_range!r}")
        if not (isinstance(window, int) and window >= 1):
            raise ConfigError(f"window: must be an integer >= 1, got {window!r}")
        if not (isinstance(neighbors, int) and neighbors >= 1):
            raise ConfigError(f"neighbors: must be an integer >= 1, got {neighbors!r}")
        self.env = CoverageEnv(
            scenario,
            overrides,
            set,
            obs_size=(1, 1),
            reward=reward,
            expert=expert,
            action_range=action_range,
        )
        self.world = self.env.world
        ny, nx = self.world.shape
        n = self.env.n_robots
        # per agent a window of the mean and of the variance (float64 gathered, float32 handed
        # out), and the two grids padded by the window
        check_memory(
            2 * (n * window * window * (8 + 4) + 8 * (ny + window) * (nx + window)),
            f"window: a window of {window} x {window} cells for each of {n} robots",
        )
        self.comm_range = float(comm_range)
        self.window = window
        self.k = neighbors
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self.env.n_robots)]
        self.agents: list[str] = []
        w, k = window, neighbors
        lo = ACTION_RANGES[action_range]
        obs_space = spaces.Dict(
            {
                "position": spaces.Box(lo, 1.0, shape=(2,), dtype=np.float32),
                "neighbors": spaces.Box(-1.0, 1.0, shape=(k, 2), dtype=np.float32),
                "neighbor_mask": spaces.MultiBinary(k),
                "mean": spaces.Box(-np.inf, np.inf, shape=(w, w), dtype=np.float32),
                "variance": spaces.Box(0.0, np.inf, shape=(w, w), dtype=np.float32),
            }
        )
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {
            a: spaces.Box(lo, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents
        }

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        _, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        with one_blas_thread():
            return self._observe(), self._infos(info)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step: the episode is over (or not started); call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for {', '.join(missing)}")
        unknown = [repr(a) for a in actions if a not in self.agents]
        if unknown:
            raise ValueError(
                f"actions: {', '.join(unknown)} is not an agent of this episode; agents: "
                f"{', '.join(self.agents)}"
            )
        joint = np.stack([self._action(a, actions[a]) for a in self.agents])
        _, reward, terminated, truncated, info = self.env.step(joint)
        agents = self.agents
        with one_blas_thread():
            obs, infos = self._observe(), self._infos(info)
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _action(self, agent: str, action: Any) -> np.ndarray:
        """``agent``'s action as float32 of its space's shape; a ValueError naming the agent."""
        shape = self.action_spaces[agent].shape
        try:
            a = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError):
            raise ValueError(
                f"actions[{agent!r}]: must be {shape[0]} numbers (a goal in the unit square), "
                f"got {action!r}"
            ) from None
        if a.shape != shape:
            raise ValueError(
                f"actions[{agent!r}]: must have shape {shape} (a goal in the unit square), got "
                f"shape {a.shape}"
            )
        return a

    def close(self) -> None:
        self.env.close()

    def render(self) -> None:
        return None

    # ------------------------------------------------------------------ views
    def _observe(self) -> dict[str, dict[str, np.ndarray]]:
        positions, mean, variance = self.env.snapshot()
        unit = to_unit(self.world, positions)
        position = self.env._action(unit)  # in the action range
        index, mask = nearest_neighbors(positions, self.comm_range, self.k)
        offsets = np.where(mask[..., None] > 0, unit[np.maximum(index, 0)] - unit[:, None, :], 0)
        offsets = offsets.astype(np.float32)
        means = local_windows(self.world, mean, positions, self.window, fill=0.0)
        variances = local_windows(
            self.world, np.maximum(variance, 0.0), positions, self.window, fill=0.0
        )
        return {
            a: {
                "position": position[i].copy(),
                "neighbors": offsets[i].copy(),
                "neighbor_mask": mask[i].copy(),
                "mean": means[i].copy(),
                "variance": variances[i].copy(),
            }
            for i, a in enumerate(self.possible_agents)
        }

    def _infos(self, info: dict[str, Any]) -> dict[str, dict[str, Any]]:
        team = {k: v for k, v in info.items() if k not in ("expert_action", "expert_explore")}
        out = {}
        for i, a in enumerate(self.possible_agents):
            out[a] = dict(team)
            if "expert_action" in info:
                out[a]["expert_action"] = info["expert_action"][i].copy()
                out[a]["expert_explore"] = bool(info["expert_explore"][i])
        return out
