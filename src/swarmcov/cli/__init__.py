"""Command line: ``swarmcov run | scenarios | navigate | sweep | report | plot | animate |
reproduce``.

``main(argv)`` can be called in-process; it returns the exit status. Invalid input gives one line
on stderr and status 2, and nothing is written. Each group of subcommands is one module of this
package with an ``add_commands(subparsers)``; the library modules know nothing of the command
line.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from importlib import import_module
from typing import TYPE_CHECKING

from . import progress

if TYPE_CHECKING:
    import argparse

__all__ = ["main"]

#: The subcommand groups (modules of this package), in the order of ``swarmcov --help``; they
#: are imported inside :func:`main`, so that a Ctrl-C while they load is one line, not a
#: traceback.
_GROUPS = ("run", "navigate", "sweep", "benchmark", "viz", "view", "reproduce", "world")
_INTERRUPTED = "swarmcov: interrupted; nothing was written"


def _parser() -> argparse.ArgumentParser:
    from .. import __version__
    from .options import Parser

    p = Parser(
        prog="swarmcov",
        description="Collision-free multi-robot coverage control with Gaussian Process estimation.",
    )
    p.add_argument("--version", action="version", version=f"swarmcov {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for name in _GROUPS:
        import_module(f"{__name__}.{name}").add_commands(sub)
    return p


def _error(line: str) -> None:
    """``line`` on stderr at the start of a line of its own (after any progress bar)."""
    progress.end_line()
    print(line, file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Invalid input, or a command whose extra is not installed: one line, status 2 (the second
    names the extra to install, :mod:`swarmcov.extras`). A failed write (a full disk, a
    read-only file system): one line naming the file, status 1. Ctrl-C, also while the modules
    load: one line, 130.
    """
    try:
        return _main(argv)
    except KeyboardInterrupt:
        _error(_INTERRUPTED)
        return 130
    finally:
        progress.end_line()  # a bar cleared in a log file still needs its line ended


def _main(argv: Sequence[str] | None) -> int:
    from ..errors import ConfigError
    from ..extras import MissingExtra
    from ..io import describe_os_error

    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return int(args.func(args))
    except (ConfigError, MissingExtra) as exc:  # bad input; a package of an extra missing
        _error(f"swarmcov: error: {' '.join(str(exc).splitlines())}")
        return 2
    except BrokenPipeError:  # e.g. `swarmcov scenarios | head -1`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:
        _error(f"swarmcov: error: {describe_os_error(exc)}")
        return 1
