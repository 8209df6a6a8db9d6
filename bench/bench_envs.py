"""Environment benchmark: one ``CoverageEnv.step`` against one ``Mission.step``, same run.

Scenario 1 (default 40 iterations, ``--seeds`` missions each); for each seed the four below
are stepped in turn, iteration by iteration, each going first in turn, so drifts of the
machine and the order hit all alike:

- ``mission``: the plain mission with the paper's controller, per ``Mission.step``. Its
  controller draws from the generator the environment's expert draws from (a child of the
  seed) instead of the mission's, so it decides as the expert does and the four share one
  trajectory (up to the float32 rounding of the actions);
- ``env+expert``: the Gymnasium environment on the same config and seed following its expert's
  actions, per ``env.step`` (the paper's controller runs as the expert, outside the mission);
- ``env replay``: the environment with the expert off, replaying those actions;
- ``mission replay``: a plain mission given the same goals by hand (``observe()``, then
  ``act(goals)``), so ``env replay / mission replay`` is the environment's overhead alone (its
  observation, its checks).

Compilation is excluded (one untimed short round first). Prints the median wall and CPU time
(the process's, all threads) per step of each and the medians of the per-step ratios to the
mission's step (paired: the same iteration of the same trajectory). The target is an
environment step with the expert at most 1.10 x a mission step (wall time, paired). The
environment runs its mission in the caller's thread (``observe``, then ``act``).

    python bench/bench_envs.py [--iterations 40] [--seeds 4]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium
import numpy as np
from _results import Results

import swarmcov
import swarmcov.envs
from swarmcov.envs.features import from_unit

TARGET_RATIO = 1.10
NAMES = {
    "mission": "Mission.step, the paper's controller (the expert's draws)",
    "env+expert": "env.step, following info['expert_action']",
    "env replay": "env.step, expert off, the same actions",
    "mission replay": "Mission.observe + act, the same goals",
}

Runs = dict[str, list[tuple[float, float]]]


class _OwnDraws:
    """A controller drawing from its own generator, not the mission's."""

    def __init__(self, inner, rng: np.random.Generator) -> None:
        self.inner, self.rng = inner, rng

    def decide(self, observation, rng):
        return self.inner.decide(observation, self.rng)


def _timed(fn, *args):
    """``fn(*args)`` and its ``(wall, cpu)`` seconds (cpu: the process's, every thread)."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, (time.perf_counter() - t0, time.process_time() - c0)


def _make(overrides: list[str], expert: bool):
    return gymnasium.make(
        "swarmcov/Coverage-v0", scenario="scenario1", overrides=overrides, expert=expert
    )


def _one_seed(overrides: list[str], seed: int, runs: Runs) -> float:
    """Steps the four in turn, appends their step times to ``runs``; returns the largest
    distance between the final positions of the mission and the environment."""
    config = swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), overrides)
    mission = swarmcov.Mission(config, seed=seed)
    expert_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    mission.controller = _OwnDraws(mission.controller, expert_rng)
    replay = swarmcov.Mission(config, seed=seed)
    env, env_replay = _make(overrides, True), _make(overrides, False)
    world = env.unwrapped.world
    _, info = env.reset(seed=seed)
    env_replay.reset(seed=seed)
    out: dict = {}

    def step_env(action):
        out["env"] = env.step(action)

    def step_replay(action):
        replay.observe()
        replay.act(from_unit(world, action))

    def step_mission(action):
        mission.step()

    stages = [
        ("env+expert", step_env),
        ("env replay", env_replay.step),
        ("mission replay", step_replay),
        ("mission", step_mission),
    ]
    running, it = True, 0
    while running:
        action = info["expert_action"]
        for name, fn in stages[it % 4 :] + stages[: it % 4]:  # each goes first in turn
            if name == "mission" and mission.done:  # (the same trajectory: does not happen)
                runs[name].append((np.nan, np.nan))
            else:
                runs[name].append(_timed(fn, action)[1])
        _, _, term, trunc, info = out["env"]
        running, it = not (term or trunc), it + 1
    gap = float(np.abs(mission.state.positions - env.unwrapped.mission.state.positions).max())
    env.close()
    env_replay.close()
    return gap


def _paired(a: list[tuple[float, float]], b: list[tuple[float, float]], k: int) -> float:
    ratios = [x[k] / y[k] for x, y in zip(a, b, strict=True) if np.isfinite(y[k])]
    return statistics.median(ratios)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--seeds", type=int, default=4)
    args = p.parse_args()
    rec = Results("bench_envs", packages=("gymnasium", "pettingzoo"))
    _one_seed(["iterations=2", "navigation.timeout=0.5"], 0, {k: [] for k in NAMES})  # compile

    overrides = [f"iterations={args.iterations}"]
    runs: Runs = {k: [] for k in NAMES}
    gaps = [_one_seed(overrides, seed, runs) for seed in range(args.seeds)]
    print(
        f"scenario1, {args.iterations} iterations x {args.seeds} seeds; final positions of the "
        f"mission and the environment within {max(gaps):.1e}"
    )
    print(f"  {'':14s} {'wall ms':>8s} {'cpu ms':>8s}   paired ratio to mission: wall, cpu")
    table = []
    for name in NAMES:
        wall = np.nanmedian([t[0] for t in runs[name]])
        cpu = np.nanmedian([t[1] for t in runs[name]])
        rw, rc = (_paired(runs[name], runs["mission"], k) for k in (0, 1))
        table.append({"step": name, "what": NAMES[name], "wall_ms": 1e3 * wall,
                      "cpu_ms": 1e3 * cpu, "ratio_wall": rw, "ratio_cpu": rc})  # fmt: skip
        print(
            f"  {name:14s} {1e3 * wall:8.2f} {1e3 * cpu:8.2f}   {rw:5.3f}, {rc:5.3f}"
            f"   {NAMES[name]}"
        )
    w, c = (_paired(runs["env replay"], runs["mission replay"], k) for k in (0, 1))
    print(f"env replay / mission replay (the environment's own work): {w:.3f}, {c:.3f}")
    ratio = _paired(runs["env+expert"], runs["mission"], 0)
    cpu_ratio = _paired(runs["env+expert"], runs["mission"], 1)
    verdict = "met" if ratio <= TARGET_RATIO else "not met"
    line = (
        f"target: env step (with expert) <= {TARGET_RATIO:.2f} x mission step (wall): "
        f"{ratio:.3f} x, {verdict} (cpu {cpu_ratio:.3f} x)"
    )
    print(line)
    rec.table("steps", table)
    rec.value("iterations", args.iterations)
    rec.value("seeds", args.seeds)
    rec.value("max_final_gap", max(gaps))
    rec.value("driver_ratio", {"wall": w, "cpu": c})
    rec.target(line, verdict == "met")
    rec.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
