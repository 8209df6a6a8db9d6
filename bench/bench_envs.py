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

``--baseline REV`` also times the code of a revision (default: the last one whose environment
ran its mission on a worker thread, handing every decision over through queues) in a temporary
git worktree: each seed runs once with each code, in its own subprocess (compilation excluded
there too), the two alternating which goes first; the table then gives both and the paired
ratios of this code's step to the baseline's (same seed, same iteration, same trajectory).
Code without ``Mission.observe`` replays the goals through its ``external`` controller.

    python bench/bench_envs.py [--iterations 40] [--seeds 4] [--baseline [REV]]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium
import numpy as np
from _results import Results

import swarmcov
import swarmcov.envs
from swarmcov.envs.features import from_unit

TARGET_RATIO = 1.10
ROOT = Path(__file__).resolve().parents[1]
BASELINE = "1b189d5"  # the last commit with the worker thread and its hand-overs
HALVES = hasattr(swarmcov.Mission, "observe")  # else the code of the baseline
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
    if HALVES:
        replay = swarmcov.Mission(config, seed=seed)
    else:
        swarmcov.envs.register_external()
        replay = swarmcov.Mission(config.replace_key("controller.name", "external"), seed=seed)
    env, env_replay = _make(overrides, True), _make(overrides, False)
    world = env.unwrapped.world
    _, info = env.reset(seed=seed)
    env_replay.reset(seed=seed)
    out: dict = {}

    def step_env(action):
        out["env"] = env.step(action)

    def step_replay(action):
        if HALVES:
            replay.observe()
            replay.act(from_unit(world, action))
        else:
            replay.controller.set_goals(from_unit(world, action))
            replay.step()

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


def _child(iterations: int, seed: int) -> int:
    """One seed's runs as JSON on stdout (``--child``, in a baseline comparison)."""
    _one_seed(["iterations=2", "navigation.timeout=0.5"], 0, {k: [] for k in NAMES})  # compile
    runs: Runs = {k: [] for k in NAMES}
    gap = _one_seed([f"iterations={iterations}"], seed, runs)
    print(json.dumps({"runs": runs, "gap": gap, "file": swarmcov.__file__}))
    return 0


def _in_child(src: Path, iterations: int, seed: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    cmd = [
        sys.executable,
        __file__,
        "--child",
        "--iterations",
        str(iterations),
        "--seed",
        str(seed),
    ]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    if not got["file"].startswith(str(src)):
        raise RuntimeError(f"the child imported {got['file']}, not the code under {src}")
    return got


def _compare(args, rec: Results) -> int:
    """This code against ``args.baseline``, seed by seed in subprocesses, alternating."""
    runs: dict[str, Runs] = {"baseline": {k: [] for k in NAMES}, "now": {k: [] for k in NAMES}}
    gaps = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
            check=True,
            capture_output=True,
        )
        try:
            trees = [("baseline", base / "src"), ("now", ROOT / "src")]
            for seed in range(args.seeds):
                for name, src in trees[seed % 2 :] + trees[: seed % 2]:  # each first in turn
                    got = _in_child(src, args.iterations, seed)
                    for k in NAMES:
                        runs[name][k] += [tuple(x) for x in got["runs"][k]]
                    gaps.append(got["gap"])
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=True
            )
    print(
        f"scenario1, {args.iterations} iterations x {args.seeds} seeds, this code and "
        f"{args.baseline} (baseline); final positions of mission and environment within "
        f"{max(gaps):.1e}"
    )
    print(
        f"  {'':14s} {'baseline wall':>13s} {'cpu':>6s}  {'now wall':>8s} {'cpu':>6s}"
        "   now / baseline (paired): wall, cpu"
    )
    table = []
    for k in NAMES:
        med = {
            name: [1e3 * float(np.nanmedian([t[i] for t in runs[name][k]])) for i in (0, 1)]
            for name in runs
        }
        rw, rc = (_paired(runs["now"][k], runs["baseline"][k], i) for i in (0, 1))
        table.append({"step": k, "what": NAMES[k], "baseline_wall_ms": med["baseline"][0],
                      "baseline_cpu_ms": med["baseline"][1], "wall_ms": med["now"][0],
                      "cpu_ms": med["now"][1], "ratio_wall": rw, "ratio_cpu": rc})  # fmt: skip
        print(
            f"  {k:14s} {med['baseline'][0]:13.2f} {med['baseline'][1]:6.2f}  "
            f"{med['now'][0]:8.2f} {med['now'][1]:6.2f}   {rw:5.3f}, {rc:5.3f}   {NAMES[k]}"
        )
    for name in runs:
        w, c = (_paired(runs[name]["env replay"], runs[name]["mission replay"], i) for i in (0, 1))
        e, ec = (_paired(runs[name]["env+expert"], runs[name]["mission"], i) for i in (0, 1))
        print(
            f"{name:8s}: env replay / mission replay {w:.3f}, {c:.3f} (wall, cpu); "
            f"env+expert / mission {e:.3f}, {ec:.3f}"
        )
        rec.value(f"{name}_env_over_mission", {"wall": e, "cpu": ec})
        rec.value(f"{name}_replay_ratio", {"wall": w, "cpu": c})
    env_now = _paired(runs["now"]["env+expert"], runs["baseline"]["env+expert"], 0)
    verdict = "met" if env_now <= 1.0 else "not met"
    line = (
        f"target: env step no slower than the baseline's (wall, paired): {env_now:.3f} x, {verdict}"
    )
    print(line)
    rec.table("compare", table)
    rec.value("iterations", args.iterations)
    rec.value("seeds", args.seeds)
    rec.value("baseline", args.baseline)
    rec.value("max_final_gap", max(gaps))
    rec.target(line, verdict == "met")
    rec.save()
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--baseline", nargs="?", const=BASELINE, default=None, metavar="REV")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        return _child(args.iterations, args.seed)
    if args.baseline is not None:
        return _compare(args, Results("bench_envs_baseline", packages=("gymnasium", "pettingzoo")))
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
