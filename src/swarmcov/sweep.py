"""Sweeps: many missions over a parameter grid and seeds (placeholder until implemented)."""

from __future__ import annotations

import argparse


def add_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register the ``sweep`` and ``report`` subcommands."""
