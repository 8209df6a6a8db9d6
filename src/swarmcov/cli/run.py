"""``swarmcov run`` (one coverage mission) and ``swarmcov scenarios`` (the presets)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..config import apply_overrides
from ..io import check_output_dir, safe_name
from .options import output_path, seed
from .progress import progress_bar

__all__ = ["add_commands"]


def _default_out(name: str, seed: int) -> Path:
    """``swarmcov-runs/<name>-seed<seed>`` (``-2``, ``-3``, ... when taken), the scenario's
    name made one safe folder name."""
    base = Path("swarmcov-runs") / f"{safe_name(Path(name).stem)}-seed{seed}"
    candidate, k = base, 1
    while candidate.exists():
        k += 1
        candidate = base.with_name(f"{base.name}-{k}")
    return candidate


def _cmd_run(args: argparse.Namespace) -> int:
    from ..mission import Mission
    from ..navigation import compile_kernels, compile_notice, kernels_cached
    from ..scenarios import load_scenario, scenario_seed

    config = load_scenario(args.scenario)
    # the file's seed (a run's config.toml states it) unless --seed is given
    seed = args.seed if args.seed is not None else (scenario_seed(args.scenario) or 0)
    overrides = list(args.set or [])
    for flag, key in (
        ("robots", "robots"),
        ("strategy", "strategy"),
        ("iterations", "iterations"),
        ("var_threshold", "var_threshold"),
    ):
        value = getattr(args, flag)
        if value is not None:
            overrides.append(f"{key}={value}")
    config = apply_overrides(config, overrides)
    out = Path(args.out) if args.out is not None else _default_out(config.name, seed)
    check_output_dir(out)
    if not kernels_cached():  # first run: compile before the bar starts, and say so
        if not args.quiet:
            print(compile_notice(), file=sys.stderr, flush=True)
        compile_kernels()
    mission = Mission(config, seed=seed)  # its checks (seed, memory, start) before the bar
    bar = progress_bar(config.mission.iterations, args.quiet, "it")

    def progress(it: int, total: int, row: dict[str, float]) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix(max_var=f"{row['max_variance']:.3f}", refresh=False)

    try:
        result = mission.run(progress)
    finally:
        if bar is not None:
            bar.close()
    result.save(out)
    s = result.summary()
    if not args.quiet:
        print(
            f"{s['scenario']}: {s['robots']} robots, {s['iterations']} iterations, "
            f"mission time {s['mission_time_s']:.2f} s, wall {s['wall_time_s']:.1f} s, "
            f"max variance {s['final_max_variance']:.3f}, collisions {s['collisions']} -> {out}"
        )
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ..scenarios import scenario_descriptions

    for name, desc in scenario_descriptions().items():
        print(f"{name:12s} {desc}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``run`` and ``scenarios`` subcommands."""
    r = sub.add_parser("run", help="run a coverage mission")
    r.add_argument("scenario", nargs="?", default="scenario1", help="preset name or TOML file")
    r.add_argument("--robots", type=int, help="number of robots (robots.count)")
    r.add_argument("--strategy", type=int, choices=(1, 2), help="termination strategy")
    r.add_argument(
        "--seed", type=seed, help="random seed (default: the scenario file's seed, else 0)"
    )
    r.add_argument("--iterations", type=int, help="N_total (mission.iterations)")
    r.add_argument(
        "--var-threshold", dest="var_threshold", type=float, help="stop when max variance < X"
    )
    r.add_argument(
        "--set", action="append", metavar="SECTION.KEY=VALUE", help="override a configuration key"
    )
    r.add_argument("--out", type=output_path, help="output directory (must not exist or be empty)")
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("scenarios", help="list the scenario presets")
    s.set_defaults(func=_cmd_scenarios)
