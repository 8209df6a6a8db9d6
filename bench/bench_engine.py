"""Engine benchmark: the mission engine against the code before it, in the same run.

Checks out a baseline revision (default: the last commit before the engine) into a temporary
git worktree and times Scenario 2 with 16 robots (100 iterations) with both, alternating, each in
its own subprocess (compilation excluded: every process first runs one untimed short mission),
both with the paper's navigator (``navigation.obstacle_horizon_s = inf`` and
``navigation.unstick = false`` where the code has the keys; the baseline predates them), so that
both run the same mission.
Prints wall time and real-time factor per repeat, the medians and their ratio; the target is a
real-time factor within 5% of the baseline's (ratio >= 0.95).

    python bench/bench_engine.py [--baseline REV] [--repeats 3] [--iterations 100]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _results import Results

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "0000152"
TARGET_RATIO = 0.95

CHILD = r"""
import json, sys, time
import swarmcov
from swarmcov.config import apply_overrides
iterations = int(sys.argv[1])
warm = ["iterations=1", "navigation.timeout=0.5"]
swarmcov.run(apply_overrides(swarmcov.load_scenario("scenario1"), warm), seed=0)
overrides = [f"iterations={iterations}", "robots=16"]
# the paper's navigator: the infinite horizon and no unsticking, where the code has the keys
# (code older than them has neither and is that navigator)
config = swarmcov.load_scenario("scenario2")
for key in ("navigation.obstacle_horizon_s=inf", "navigation.unstick=false"):
    try:
        config = apply_overrides(config, [key])
    except swarmcov.ConfigError:
        pass
config = apply_overrides(config, overrides)
t0 = time.perf_counter()
result = swarmcov.run(config, seed=0)
wall = time.perf_counter() - t0
print(json.dumps({"wall": wall, "mission": result.summary()["mission_time_s"],
                  "file": swarmcov.__file__}))
"""


def _measure(src: Path, iterations: int) -> dict[str, float]:
    env = {"PYTHONPATH": str(src), "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(iterations)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--baseline", default=BASELINE)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--iterations", type=int, default=100)
    args = p.parse_args()
    rec = Results("bench_engine")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.baseline],
            check=True,
            capture_output=True,
        )
        try:
            runs: dict[str, list[dict[str, float]]] = {"baseline": [], "engine": []}
            for k in range(args.repeats):
                for name, src in (("baseline", base / "src"), ("engine", ROOT / "src")):
                    r = _measure(src, args.iterations)
                    runs[name].append(r)
                    rtf = r["mission"] / r["wall"]
                    print(f"repeat {k + 1} {name:8s} wall {r['wall']:7.3f} s  RTF {rtf:6.1f}")
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                check=False,
                capture_output=True,
            )
    med = {k: statistics.median(r["mission"] / r["wall"] for r in v) for k, v in runs.items()}
    same = runs["baseline"][0]["mission"] == runs["engine"][0]["mission"]
    print()
    print(f"{'code':10s} {'median RTF':>10s}")
    for k, v in med.items():
        print(f"{k:10s} {v:10.1f}")
    ratio = med["engine"] / med["baseline"]
    print(f"ratio engine / baseline: {ratio:.3f} (same mission time: {same})")
    met = ratio >= TARGET_RATIO and same  # a ratio of two different missions says nothing
    why = "" if same else " (the two ran different missions)"
    line = f"target: real-time factor within 5% of the baseline: {'met' if met else 'NOT met'}{why}"
    print(line)
    rec.table(
        "repeats",
        [{"repeat": k + 1, "code": name, "wall_s": r["wall"], "mission_s": r["mission"],
          "rtf": r["mission"] / r["wall"]}
         for name, v in runs.items() for k, r in enumerate(v)],
    )  # fmt: skip
    rec.value("baseline", args.baseline)
    rec.value("median_rtf", med)
    rec.value("ratio", ratio)
    rec.value("same_mission_time", same)
    rec.target(line, met)
    rec.save()
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
