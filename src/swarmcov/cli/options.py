"""What every subcommand's parser shares: one-line argparse errors and the ``--out`` type."""

from __future__ import annotations

import argparse
from typing import NoReturn

__all__ = ["Parser", "output_path", "seed"]


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr without the usage, e.g.
    ``swarmcov: error: argument --robots: invalid int value: '2.5'`` (status 2). Subcommand
    parsers are of the same class (argparse makes them of the parent's)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"swarmcov: error: {' '.join(message.split())}\n")


def output_path(value: str) -> str:
    """``--out``: any path but the empty one (which would silently mean the current or the
    default directory). A symbolic link is followed when written; one that points nowhere
    (dangling) is refused here, before any work, by every command."""
    if not value.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    from ..errors import ConfigError
    from ..io import output_target

    try:
        output_target(value)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--out: ")) from None
    return value


def seed(value: str) -> int:
    """``--seed``: an integer in swarmcov's one range of seeds (:mod:`swarmcov.seeds`)."""
    from ..seeds import SEED_RANGE, is_seed

    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {SEED_RANGE}, got {value!r}") from None
    if not is_seed(number):
        raise argparse.ArgumentTypeError(f"must be {SEED_RANGE}, got {value}")
    return number
