"""``swarmcov/Coverage-v0``: a Gymnasium environment over :class:`swarmcov.Mission`.

One environment step is one iteration of the paper's Algorithm 1 whose goals are the action.
The environment calls the two halves of the iteration itself (:meth:`swarmcov.Mission.observe`
and :meth:`swarmcov.Mission.act`), so an observation is taken at the decision point: after the
iteration's measurement, posterior and partition, exactly what the paper's controller sees. The
action (every robot's goal, normalised) is the decision given to ``act``; the mission's own
planner and navigator (HRVO) then move the robots, so the safety invariant holds whatever the
policy does. Spaces, reward, termination, seeding and the expert are specified in
``docs/learning.md``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import registry
from ..config import Config, apply_overrides
from ..config.resources import check_memory
from ..controllers import Observation
from ..errors import ConfigError
from ..mission import Mission, build_world, start_positions
from ..mission.blas import one_blas_thread
from ..partition import coverage_cost
from ..scenarios import load_scenario
from ..seeds import check_seed
from .features import Downsampler, from_unit, to_unit

__all__ = ["ACTION_RANGES", "OBSERVATIONS", "REWARDS", "CoverageEnv", "build_config"]

REWARDS = {"true": "cost_true", "estimated": "cost_estimated"}
"""The reward options and the metrics column each one reads."""

ACTION_RANGES = {"unit": 0.0, "symmetric": -1.0}
"""The action range options and the lower bound of each (the upper is 1): ``"unit"``, the
normalised coordinates ``[0, 1]``; ``"symmetric"``, ``[-1, 1]`` (``2 u - 1``), as
Stable-Baselines3 asks for."""

OBSERVATIONS = ("maps", "image")
"""The observation layouts: ``"maps"``, the positions ``(n, 2)`` and the two maps ``(my, mx)``
float32; ``"image"``, a channel-first ``uint8`` image ``(2, my, mx)`` of the two maps and the
positions as a flat vector ``(2 n,)``, as Stable-Baselines3 takes them."""

SEED_BOUND = 2**31 - 1


def build_config(
    scenario: str | Config = "scenario1",
    overrides: list[str] | tuple[str, ...] = (),
    set: dict[str, Any] | None = None,
) -> Config:
    """The scenario (a preset name, a TOML path or a :class:`Config`) with ``overrides``
    (``"section.key=value"`` strings) and then ``set`` (``{dotted key: value}``) applied."""
    config = scenario if isinstance(scenario, Config) else load_scenario(scenario)
    config = apply_overrides(config, list(overrides))
    return config.replace_keys(dict(set)) if set else config


def observation_bytes(grid: tuple[int, int], size: tuple[int, int]) -> int:
    """Memory of one observation's posterior resampled from ``grid (ny, nx)`` to ``size (my,
    mx)``, at most: the box filters' weights (``my ny + mx nx``, a few times over while made)
    and, for the mean and the variance, the product of the first filter ``(my, nx)`` and the
    result ``(my, mx)`` in float64 and as float32."""
    (ny, nx), (my, mx) = grid, size
    weights = 4 * 8 * (my * ny + mx * nx)
    return weights + 2 * (8 * my * nx + (8 + 4) * my * mx)


def _obs_size(value: Any) -> tuple[int, int]:
    """``(rows, columns)``, each an integer >= 1 (an integral float such as ``32.0`` is taken
    as ``32``, as the configuration takes it; ``2.5`` is refused, never truncated)."""
    items = tuple(value) if isinstance(value, (tuple, list, np.ndarray)) else ()
    numbers = [
        v
        for v in items
        if isinstance(v, (int, float, np.integer, np.floating))
        and not isinstance(v, bool)
        and np.isfinite(v)
        and v == int(v)
        and v >= 1
    ]
    if len(items) != 2 or len(numbers) != 2:
        raise ConfigError(f"obs_size: must be two integers >= 1 (rows, columns), got {value!r}")
    return int(numbers[0]), int(numbers[1])


class CoverageEnv(gym.Env):
    """The coverage mission as a Gymnasium environment (``n`` robots, grid ``(ny, nx)``).

    - action: ``Box(0, 1, (n, 2), float32)``, every robot's goal in normalised coordinates;
    - observation: ``Dict(positions (n, 2) in [0, 1], mean (my, mx), variance (my, mx))``
      float32, the posterior resampled to ``obs_size = (my, mx)`` by area averaging;
    - reward: the decrease of the normalised coverage cost (``reward="true"``: on the true
      field, ``"estimated"``: on the clipped posterior mean);
    - ``info["expert_action"] (n, 2)``: the goals of the scenario's controller for the same
      decision (``expert=False`` skips it).

    ``action_range="symmetric"`` makes the action (and the observed positions, and the
    expert's action) ``2 u - 1`` in ``[-1, 1]``; ``observation="image"`` gives
    ``Dict(maps (2, my, mx) uint8, positions (2 n,))``: the clipped posterior mean over
    ``mean_scale`` (default: the true field's maximum on the grid, a constant of the scenario)
    and the variance (prior 1), each clipped to ``[0, 1]`` and rounded to ``0 .. 255``. With
    both and ``obs_size`` at least ``(36, 36)`` (the smallest image of SB3's ``CnnPolicy``),
    Stable-Baselines3's ``check_env`` gives no warning.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Config = "scenario1",
        overrides: list[str] | tuple[str, ...] = (),
        set: dict[str, Any] | None = None,
        obs_size: tuple[int, int] | None = (32, 32),
        reward: str = "true",
        expert: bool = True,
        render_mode: str | None = None,
        action_range: str = "unit",
        observation: str = "maps",
        mean_scale: float | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode: this environment does not render, got {render_mode!r}")
        if reward not in REWARDS:
            raise ConfigError(f"reward: must be one of {', '.join(REWARDS)}, got {reward!r}")
        if not isinstance(action_range, str) or action_range not in ACTION_RANGES:
            raise ConfigError(
                f"action_range: must be one of {', '.join(ACTION_RANGES)}, got {action_range!r}"
            )
        if not isinstance(observation, str) or observation not in OBSERVATIONS:
            raise ConfigError(
                f"observation: must be one of {', '.join(OBSERVATIONS)}, got {observation!r}"
            )
        if mean_scale is not None and not (
            isinstance(mean_scale, (int, float))
            and not isinstance(mean_scale, bool)
            and np.isfinite(mean_scale)
            and mean_scale > 0
        ):
            raise ConfigError(f"mean_scale: must be a finite number > 0, got {mean_scale!r}")
        config = build_config(scenario, overrides, set)
        # the mission's (its controller is not asked: the actions are its decisions) and the
        # expert's configuration
        self.config = self.expert_config = config
        self.world = build_world(self.config)
        self.n_robots = len(start_positions(self.config, self.world))
        size = self.world.shape if obs_size is None else _obs_size(obs_size)
        check_memory(
            observation_bytes(self.world.shape, size),
            f"obs_size: an observation of {size[0]} x {size[1]} cells",
        )
        self.obs_size: tuple[int, int] = (size[0], size[1])
        self._downsample = Downsampler(self.world.shape, self.obs_size)
        self.reward_column = REWARDS[reward]
        self.expert = bool(expert)
        self.render_mode = render_mode
        n = self.n_robots
        self.action_range, self.observation = action_range, observation
        lo = ACTION_RANGES[action_range]
        self.action_space = spaces.Box(lo, 1.0, shape=(n, 2), dtype=np.float32)
        if observation == "maps":
            self.observation_space = spaces.Dict(
                {
                    "positions": spaces.Box(lo, 1.0, shape=(n, 2), dtype=np.float32),
                    "mean": spaces.Box(-np.inf, np.inf, shape=self.obs_size, dtype=np.float32),
                    "variance": spaces.Box(0.0, np.inf, shape=self.obs_size, dtype=np.float32),
                }
            )
        else:
            self.observation_space = spaces.Dict(
                {
                    "maps": spaces.Box(0, 255, shape=(2, *self.obs_size), dtype=np.uint8),
                    "positions": spaces.Box(lo, 1.0, shape=(2 * n,), dtype=np.float32),
                }
            )
            if mean_scale is None:  # the field's peak: field factories take no seed
                entry = registry.get("field", config.field.kind, key="field.kind")
                peak = float(np.max(entry.factory(config, self.world)(self.world.centres)))
                mean_scale = peak if np.isfinite(peak) and peak > 0 else 1.0
        self.mean_scale = None if mean_scale is None else float(mean_scale)
        self.mission: Mission | None = None
        self._observation: Observation | None = None  # the decision point, None once over

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:  # before gymnasium seeds its generator with it
            check_seed(seed, "reset(seed=...)")
        super().reset(seed=seed)
        mission_seed = int(self.np_random.integers(SEED_BOUND)) if seed is None else int(seed)
        with one_blas_thread():
            return self._reset(mission_seed)

    def step(self, action):
        with one_blas_thread():
            return self._step(action)

    def _reset(self, mission_seed: int):
        self.close()
        self.mission = mission = Mission(self.config, seed=mission_seed)
        o = mission.observe()
        if not mission.decision_needed:
            raise ConfigError(
                "mission: ends before its first decision (the variance threshold is met at the "
                "first measurement); lower mission.var_threshold"
            )
        self._observation = o
        self._setup_expert(mission, mission_seed)
        densities = np.stack([mission.truth, np.clip(o.mean, 0.0, None)])
        costs = np.asarray(coverage_cost(self.world, o.positions, densities))
        start = {"cost_true": float(costs[0]), "cost_estimated": float(costs[1])}
        # a start cost of zero (no positive density anywhere) normalises by 1
        self._scale = {k: (v if v > 0 else 1.0) for k, v in start.items()}
        self._ncost = start[self.reward_column] / self._scale[self.reward_column]
        info = {"mission_seed": mission_seed, "iteration": 0, **start}
        info["cost_normalized"] = start["cost_true"] / self._scale["cost_true"]
        return self._observe(o.positions, o.mean, o.variance), self._with_expert(info, o)

    def _step(self, action):
        mission = self.mission
        if mission is None or self._observation is None:
            raise RuntimeError("step: the episode is over (or not started); call reset()")
        a = np.asarray(action, dtype=float)
        if a.shape != (self.n_robots, 2) or not np.isfinite(a).all():
            raise ValueError(
                f"action: must be finite with shape ({self.n_robots}, 2), got {a.shape}"
            )
        # an error from here on ends the episode (the mission is all or nothing, the episode
        # between its halves is not)
        self._observation = None
        row = mission.act(from_unit(self.world, self._unit(a)))
        o = None
        if not mission.done:  # the next decision point
            o = mission.observe()
            if not mission.decision_needed:  # the threshold is met: its iteration, undecided
                row, o = mission.act(None), None
        self._observation = o
        ncost = row[self.reward_column] / self._scale[self.reward_column]
        reward, self._ncost = self._ncost - ncost, ncost
        terminated = truncated = False
        if o is None:  # the mission is over
            terminated = self._ended_early(mission, row)
            truncated = not terminated
            s = mission.state
            obs = self._observe(s.positions, s.mean, s.variance)
        else:
            obs = self._observe(o.positions, o.mean, o.variance)
        info = {
            "iteration": int(row["iteration"]),
            "cost_true": float(row["cost_true"]),
            "cost_estimated": float(row["cost_estimated"]),
            "cost_normalized": float(row["cost_true"]) / self._scale["cost_true"],
            "max_variance": float(row["max_variance"]),
            "mission_time_s": float(row["mission_time_s"]),
            "collisions": int(mission.recorder.collision_steps),
        }
        if o is not None:
            info = self._with_expert(info, o)
        elif self.expert:  # no decision is left: staying put keeps the info keys uniform
            info["expert_action"] = self._action(to_unit(self.world, mission.state.positions))
            info["expert_explore"] = np.zeros(self.n_robots, dtype=bool)
        return obs, float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        """End the episode (the mission stays readable, as ``self.mission``)."""
        self._observation = None

    # ------------------------------------------------------------------ state and views
    @property
    def decision(self) -> Observation | None:
        """The controller's :class:`Observation` at the current decision point (read-only
        arrays, valid until the next ``step``), None once the episode is over."""
        return self._observation

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the last observation was made from: positions ``(n, 2)`` (domain coordinates)
        and the posterior ``mean``, ``variance`` ``(ny, nx)`` on the mission's grid (copies)."""
        if self.mission is None:
            raise RuntimeError("snapshot: call reset() first")
        o = self.decision
        src = self.mission.state if o is None else o
        return np.array(src.positions), np.array(src.mean), np.array(src.variance)

    def _action(self, unit: np.ndarray) -> np.ndarray:
        """Normalised coordinates in ``[0, 1]`` to the action range (float32)."""
        if self.action_range == "unit":
            return unit
        return (2 * unit.astype(np.float32) - 1).astype(np.float32)

    def _unit(self, action: np.ndarray) -> np.ndarray:
        """An action (float64) to normalised coordinates."""
        return action if self.action_range == "unit" else (action + 1) / 2

    def _observe(self, positions, mean, variance) -> dict[str, np.ndarray]:
        pos = self._action(to_unit(self.world, positions))
        mean = self._downsample(mean)
        variance = np.maximum(self._downsample(variance), np.float32(0.0))
        if self.observation == "maps":
            return {"positions": pos, "mean": mean, "variance": variance}
        assert self.mean_scale is not None  # set with the image layout

        def level(x: np.ndarray) -> np.ndarray:
            return np.rint(255 * np.clip(x, 0.0, 1.0)).astype(np.uint8)

        maps = np.stack([level(mean / np.float32(self.mean_scale)), level(variance)])
        return {"maps": maps, "positions": pos.reshape(-1)}

    def _ended_early(self, mission: Mission, row: dict[str, Any]) -> bool:
        """Whether the variance threshold or the strategy (not the iteration count or the time
        limit) ended the mission."""
        threshold = self.config.mission.var_threshold
        if threshold is not None and row["max_variance"] < threshold:
            return True
        return bool(mission.strategy.mission_over(mission.state))

    # ------------------------------------------------------------------ expert
    def _setup_expert(self, mission: Mission, mission_seed: int) -> None:
        if not self.expert:
            return
        c = self.expert_config
        entry = registry.get("controller", c.controller.name, key="controller.name")
        self._expert = entry.factory(c, mission.world, mission.planner)
        # the expert's draws are its own: a child of the mission's seed, never the mission's rng
        self._expert_rng = np.random.default_rng(np.random.SeedSequence(mission_seed).spawn(1)[0])
        self._expert_explore = np.zeros(self.n_robots, dtype=bool)

    def expert_goals(self, observation: Observation) -> tuple[np.ndarray, np.ndarray]:
        """The expert's goals ``(n, 2)`` (domain coordinates) and decisions ``(n,)`` for a
        decision point; draws from the expert's own generator and remembers its decisions
        (the expert's previous ``explore`` replaces the recorded one, all False)."""
        o = replace(observation, explore=self._expert_explore)
        decision = self._expert.decide(o, self._expert_rng)
        self._expert_explore = np.asarray(decision.explore, dtype=bool).copy()
        return np.asarray(decision.goals, dtype=float), self._expert_explore.copy()

    def _with_expert(self, info: dict[str, Any], observation: Observation) -> dict[str, Any]:
        if self.expert:
            goals, explore = self.expert_goals(observation)
            info["expert_action"] = self._action(to_unit(self.world, goals))
            info["expert_explore"] = explore
        return info
