"""Atomic output: a run's directory appears complete or not at all."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["atomic_output_dir", "check_output_dir", "write_json", "write_text_atomic"]


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Validate that ``path`` can be created as an output directory, before any work starts.

    A directory that exists and is not empty is refused (nothing a user made is overwritten);
    the parent must exist or be creatable and be writable.
    """
    dest = Path(path)
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"--out: {dest} exists and is not a directory")
    if dest.is_dir() and any(dest.iterdir()):
        raise ConfigError(f"--out: {dest} exists and is not empty; choose a new directory")
    parent = dest.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out: {probe} is not a writable directory")
    return dest


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary directory next to ``path``; move it to ``path`` when the block succeeds.

    On any exception the temporary directory is removed and ``path`` is untouched.
    """
    dest = check_output_dir(path)
    parent = dest.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=parent))
    try:
        yield tmp
        if dest.is_dir():
            dest.rmdir()  # empty by check_output_dir
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    dest = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", dir=dest.absolute().parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> None:
    """Write ``data`` as indented, key-sorted JSON, atomically."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
