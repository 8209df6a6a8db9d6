"""``swarmcov world random`` (a CoverageControl-style random scenario folder) and ``swarmcov
world export`` (a scenario's world and start positions in CoverageControl's files)."""

from __future__ import annotations

import argparse
import math

from ..errors import ConfigError
from ..io import check_output_dir
from .options import output_path, seed

__all__ = ["add_commands"]


def _cmd_random(args: argparse.Namespace) -> int:
    from ..scenarios.random_world import (
        SCENARIO_FILE,
        check_parameters,
        check_world_memory,
        write_random_world,
    )

    options = ("features", "robots", "size", "resolution", "sigma", "peak", "spacing")
    check_parameters(
        args.features,
        args.robots,
        args.size,
        args.resolution,
        tuple(args.sigma),
        tuple(args.peak),
        args.spacing,
        args.iterations,
        names={**{k: f"--{k}" for k in options}, "iterations": "--iterations"},
    )
    names = {k: f"--{k}" for k in ("features", "robots", "size")}
    check_world_memory(args.features, args.robots, args.size, names=names)
    check_output_dir(args.out)
    try:
        out = write_random_world(
            args.out,
            features=args.features,
            robots=args.robots,
            size=args.size,
            seed=args.seed,
            resolution=args.resolution,
            sigma=tuple(args.sigma),
            peak=tuple(args.peak),
            spacing=args.spacing,
            iterations=args.iterations,
        )
    except ValueError as exc:
        raise ConfigError(f"world random: {exc}") from None
    print(out / SCENARIO_FILE)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from ..config import apply_overrides
    from ..scenarios import load_scenario
    from ..scenarios.export import export_world

    config = apply_overrides(load_scenario(args.scenario), list(args.set or []))
    check_output_dir(args.out)
    out = export_world(config, args.out, scale=args.scale, ignore_obstacles=args.ignore_obstacles)
    print(out)
    return 0


def _finite_positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _nonnegative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``world`` subcommands."""
    w = sub.add_parser(
        "world", help="benchmark worlds: CoverageControl-style random worlds, export"
    )
    wsub = w.add_subparsers(dest="world_command", required=True)

    r = wsub.add_parser(
        "random",
        help="draw a random world as CoverageControl does; write world.env, world.pos, "
        "scenario.toml",
    )
    r.add_argument("--features", type=_nonnegative, default=32, help="Gaussian features (32)")
    r.add_argument("--robots", type=_positive, default=32, help="robots (32)")
    r.add_argument("--size", type=_positive, default=1024, help="map cells along a side (1024)")
    r.add_argument("--resolution", type=float, default=1.0, help="map cell side in m (1)")
    r.add_argument("--seed", type=seed, default=0, help="random seed (0)")
    r.add_argument(
        "--sigma",
        type=float,
        nargs=2,
        default=(40.0, 60.0),
        metavar=("MIN", "MAX"),
        help="feature standard deviation range in m (40 60)",
    )
    r.add_argument(
        "--peak",
        type=float,
        nargs=2,
        default=(6.0, 10.0),
        metavar=("MIN", "MAX"),
        help="feature scale (mass) range (6 10)",
    )
    r.add_argument("--spacing", type=float, help="swarmcov grid spacing (default: side / 128)")
    r.add_argument("--iterations", type=_positive, default=100, help="mission iterations (100)")
    r.add_argument("--out", type=output_path, required=True, help="output directory (new or empty)")
    r.set_defaults(func=_cmd_random)

    e = wsub.add_parser(
        "export",
        help="a scenario's field and start positions as CoverageControl's world.env and world.pos",
    )
    e.add_argument("scenario", help="preset name or TOML file")
    e.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a key, e.g. robots.count=16 (repeatable)",
    )
    e.add_argument(
        "--scale",
        type=_finite_positive,
        default=1.0,
        help="multiply every length by this factor (default 1)",
    )
    e.add_argument(
        "--ignore-obstacles", action="store_true", help="export a world with obstacles without them"
    )
    e.add_argument("--out", type=output_path, required=True, help="output directory (new or empty)")
    e.set_defaults(func=_cmd_export)
