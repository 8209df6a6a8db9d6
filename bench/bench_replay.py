"""Replay benchmark: size and open-to-first-render time of ``swarmcov view`` for Scenario 2 with
16 robots and 100 iterations (seed 0), against the targets 10 MB and 2 s.

The page is built with the default cap on frames. The render time is what the page itself
reports (``render_ms`` of its status element: ``performance.now()`` when the first frame has
been drawn, counted from the start of navigation, so it includes reading the file, parsing the
embedded data, decoding the arrays and drawing), read from a ``chromium --headless --dump-dom``
run with a fresh profile, median of 3; the time to launch and close the browser (``wall``) is
shown beside it but not counted. Needs headless Chromium (``/usr/bin/chromium``, the Debian
package ``chromium``).

    python bench/bench_replay.py [--run-dir RUN_DIR] [--repeats 3]

Exit status 1 when a target is not met.
"""

from __future__ import annotations

import argparse
import html
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import Results

import swarmcov
from swarmcov.config import apply_overrides
from swarmcov.replay import write_replay

TARGET_MB = 10.0
TARGET_S = 2.0
CHROMIUM = Path("/usr/bin/chromium")
FLAGS = (
    "--headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
    "--disable-background-networking --disable-component-update --disable-sync "
    "--window-size=1280,900"
).split() + ["--host-resolver-rules=MAP * ~NOTFOUND"]


def open_page(page: Path, profile: Path) -> tuple[float, float]:
    """``(render_s, wall_s)`` of one headless Chromium load of ``page``."""
    t0 = time.perf_counter()
    dom = subprocess.run(
        [str(CHROMIUM), *FLAGS, f"--user-data-dir={profile}", "--dump-dom", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    wall = time.perf_counter() - t0
    m = re.search(r'<pre id="replay-status"[^>]*>(.*?)</pre>', dom, flags=re.DOTALL)
    if not m:
        raise RuntimeError("the page did not report a first render")
    status = json.loads(html.unescape(m.group(1)))
    return status["render_ms"] / 1000.0, wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--run-dir", help="an existing run directory (default: run the mission)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    rec = Results("bench_replay")
    if not CHROMIUM.exists():
        print(f"{CHROMIUM} not found: apt-get install chromium", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if args.run_dir:
            source: object = args.run_dir
            label = args.run_dir
        else:
            config = apply_overrides(
                swarmcov.load_scenario("scenario2"), ["robots=16", "iterations=100"]
            )
            source = swarmcov.run(config, seed=0)
            label = "scenario2, 16 robots, 100 iterations, seed 0"
        t0 = time.perf_counter()
        try:
            info = write_replay(source, work / "run.html")  # type: ignore[arg-type]
        except swarmcov.ConfigError as exc:
            print(f"bench_replay: {exc}", file=sys.stderr)
            return 2
        build_s = time.perf_counter() - t0
        runs = [open_page(info.path, work / f"profile{k}") for k in range(args.repeats)]
    render = statistics.median(r for r, _ in runs)
    wall = statistics.median(w for _, w in runs)
    size_mb = info.size / 1e6
    print(f"run: {label}; {info.frames} frames of {info.steps} steps (every {info.stride})")
    print(f"{'measure':26s} {'value':>9s} {'target':>9s}  met")
    rows = [
        ("file size (MB)", size_mb, TARGET_MB, size_mb <= TARGET_MB),
        (f"first render (s, median {args.repeats})", render, TARGET_S, render <= TARGET_S),
    ]
    for name, value, target, ok in rows:
        print(f"{name:26s} {value:9.3f} {target:9.1f}  {'yes' if ok else 'no'}")
    print(f"{'build the page (s)':26s} {build_s:9.3f} {'':>9s}  -")
    print(f"{'browser launch to exit (s)':26s} {wall:9.3f} {'':>9s}  -")
    met = all(ok for *_, ok in rows)
    line = (
        f"target (scenario2, 16 robots, 100 iterations: <= {TARGET_MB:.0f} MB, first render "
        f"<= {TARGET_S:.0f} s): {'met' if met else 'not met'} "
        f"({size_mb:.1f} MB, {render:.2f} s)"
    )
    print(line)
    rec.table(
        "measures", [{"measure": n, "value": v, "target": t, "met": ok} for n, v, t, ok in rows]
    )
    rec.value("run", label)
    rec.value("frames", info.frames)
    rec.value("steps", info.steps)
    rec.value("stride", info.stride)
    rec.value("size_bytes", info.size)
    rec.value("render_s", [r for r, _ in runs])
    rec.value("browser_wall_s", [w for _, w in runs])
    rec.value("build_s", build_s)
    rec.target(line, met)
    rec.save()
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
