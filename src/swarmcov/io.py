"""Atomic output: every file and run directory swarmcov writes appears complete or not at all.

This module is the one place that writes output files:

- :func:`atomic_output_dir` / :func:`write_files` — a run directory (temporary sibling
  directory, then one rename);
- :func:`atomic_output_file` — a single file written by someone else (e.g. an encoder that
  needs a path), renamed into place when the block succeeds;
- :func:`write_bytes_atomic`, :func:`write_text_atomic`, :func:`write_json` — a single file
  from memory.

What is written follows the umask (``0o666`` / ``0o777`` less the umask, like a plain ``open``
and ``mkdir``). A temporary directory holds a marker file naming its owner (host, process id and
the process's start time); :func:`remove_stale_temporaries` removes those whose owner is gone,
and :func:`atomic_output_dir` does so in the directory it writes into. A Ctrl-C arriving while a
temporary directory is being made or removed is held until that is done, so an interrupted
write leaves nothing behind. An output path that is a symbolic link is followed
(:func:`output_target`); :func:`safe_name` turns a label into a name that stays in its folder.
A failed write raises :class:`OSError` with ``filename`` set to the destination (e.g.
``errno.ENOSPC`` for a full disk).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import secrets
import shutil
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = [
    "OWNER_FILE",
    "STALE_UNMARKED_S",
    "atomic_output_dir",
    "atomic_output_file",
    "check_distinct_names",
    "check_output_dir",
    "describe_os_error",
    "interrupts_deferred",
    "output_target",
    "remove_stale_temporaries",
    "safe_name",
    "umask",
    "write_bytes_atomic",
    "write_files",
    "write_json",
    "write_text_atomic",
]

#: Marker file inside a temporary output directory: JSON ``{"host", "pid", "start"}`` of the
#: process writing it (removed before the directory is renamed into place).
OWNER_FILE = ".swarmcov-owner"
#: An empty temporary directory of ours without a marker (killed between creating it and
#: writing the marker, or made by an older swarmcov), or any whose marker holds no owner (empty
#: or garbled: killed while writing it), is stale after this many seconds (or once older than
#: the machine's boot).
STALE_UNMARKED_S = 3600.0
_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def _reason(exc: OSError) -> str:
    if exc.errno in _DISK_FULL:
        return "no space left on device (disk full)"
    return exc.strerror or str(exc) or type(exc).__name__


def describe_os_error(exc: OSError) -> str:
    """One line saying what went wrong where, e.g. ``no space left on device (disk full)
    writing /data/run/posterior.npz``."""
    if exc.errno in _DISK_FULL:
        return f"{_reason(exc)}{f' writing {exc.filename}' if exc.filename else ''}"
    return f"{exc.filename}: {_reason(exc)}" if exc.filename else _reason(exc)


def umask() -> int:
    """The process's umask, read without changing it where the system says it (Linux)."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------------------ interrupts
@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold Ctrl-C (SIGINT) for the block: one arriving meanwhile is handled when the block
    ends (``KeyboardInterrupt`` raised there). Only in the main thread and when SIGINT has a
    Python handler; elsewhere the block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):
        yield
        return
    caught: list[Any] = []
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            previous(signal.SIGINT, caught[0])


# ---------------------------------------------------------------------- temporary owners
def _boot_id() -> str:
    try:
        with open("/proc/sys/kernel/random/boot_id", encoding="ascii") as fh:
            return fh.read().strip()
    except OSError:
        return ""


def _start_token(pid: int) -> str | None:
    """Boot id and start time of process ``pid`` (Linux ``/proc``), None where unknown."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
        start = stat[stat.rindex(b")") + 2 :].split()[19].decode("ascii")
    except (OSError, ValueError, IndexError):
        return None
    return f"{_boot_id()}:{start}"


def _owner() -> dict[str, Any]:
    pid = os.getpid()
    return {"host": socket.gethostname(), "pid": pid, "start": _start_token(pid)}


def _owner_gone(owner: Any) -> bool:
    """True only when the marker's process is certainly not running: same host, and its
    process id is free or now belongs to a process started at another time."""
    if not isinstance(owner, dict) or owner.get("host") != socket.gethostname():
        return False
    pid = owner.get("pid")
    if isinstance(pid, bool) or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        pass
    started, now = owner.get("start"), _start_token(pid)
    return started is not None and now is not None and started != now


def _is_stale(entry: Path, unmarked: bool, mine: bool) -> bool:
    try:
        with open(entry / OWNER_FILE, encoding="utf-8") as fh:
            owner = json.load(fh)
    except FileNotFoundError:
        if unmarked:
            return True
        try:
            empty = not any(entry.iterdir())
            age = time.time() - entry.stat().st_mtime
        except OSError:
            return False
        return mine and empty and age >= STALE_UNMARKED_S
    except ValueError:  # empty or garbled: its owner was killed while writing it
        return _marker_abandoned(entry / OWNER_FILE)
    except OSError:  # not ours to read
        return False
    if not isinstance(owner, dict):
        return _marker_abandoned(entry / OWNER_FILE)
    return _owner_gone(owner)


def _boot_time() -> float | None:
    """When this machine booted (Linux ``/proc/stat``), None where unknown."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("btime "):
                    return float(line.split()[1])
    except (OSError, ValueError):
        pass
    return None


def _marker_abandoned(marker: Path) -> bool:
    """Whether a marker that holds no owner (empty or garbled) was abandoned: its owner writes
    it right after making the directory, in one short write, so a marker still without an
    owner once it is older than this machine's boot (older than every process running) or
    than :data:`STALE_UNMARKED_S` belongs to a process that was killed while writing it."""
    try:
        written = marker.stat().st_mtime
    except OSError:
        return False
    boot = _boot_time()
    return (boot is not None and written < boot) or time.time() - written >= STALE_UNMARKED_S


def remove_stale_temporaries(
    directory: str | os.PathLike[str], name: str | None = None, *, unmarked: bool = False
) -> list[Path]:
    """Remove the temporary directories (``.NAME.tmp-*``) in ``directory`` whose owner (see
    :data:`OWNER_FILE`) is gone; returns what was removed.

    Nothing else is touched: not a directory of a process still running, of another host, or
    without a readable marker -- unless ``unmarked`` (for a directory that only one locked
    writer uses), or it is an empty one of ``name`` older than :data:`STALE_UNMARKED_S`."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in list(Path(directory).iterdir()):
            if not entry.name.startswith(".") or ".tmp-" not in entry.name:
                continue
            if entry.is_symlink() or not entry.is_dir():
                continue
            mine = name is not None and entry.name.startswith(f".{name}.tmp-")
            if _is_stale(entry, unmarked, mine):
                with interrupts_deferred():
                    shutil.rmtree(entry, ignore_errors=True)
                removed.append(entry)
    return removed


def _make_temporary_dir(parent: Path, name: str) -> Path:
    """A new ``.NAME.tmp-*`` directory in ``parent`` holding its owner marker. Call it with
    interrupts deferred (the caller must be able to remove what it returns)."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.tmp-", dir=parent))
    try:
        with open(tmp / OWNER_FILE, "x", encoding="utf-8") as fh:
            json.dump(_owner(), fh)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return tmp


# ------------------------------------------------------------------------------ names
#: Longest name :func:`safe_name` gives (file systems allow 255 bytes; room is left for a
#: suffix such as ``-s<seed>`` or ``.png``).
MAX_NAME = 100
_NAME_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_.")


def safe_name(text: str) -> str:
    """``text`` as one file or folder name that stays where it is put: every character other
    than an ASCII letter, a digit, ``-``, ``_`` or ``.`` becomes ``_``, and so does a leading
    ``.`` (no hidden names, no ``.`` or ``..``); a name longer than :data:`MAX_NAME` keeps its
    start and ends in ``-`` and 8 hex digits of its SHA-256. A name that is already safe is
    kept as it is. Different texts can give the same name (``"s1 n3"`` and ``"s1_n3"``):
    callers that name several files refuse such pairs (:func:`check_distinct_names`)."""
    import hashlib

    name = "".join(ch if ch in _NAME_CHARS else "_" for ch in text) or "_"
    if name.startswith("."):
        name = "_" + name[1:]
    if len(name) > MAX_NAME:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        name = f"{name[: MAX_NAME - 9]}-{digest}"
    return name


def check_distinct_names(texts: list[str], where: str) -> None:
    """A ConfigError naming the first two of ``texts`` whose :func:`safe_name` is the same,
    letter case aside (file systems that ignore case would hold one file for both)."""
    seen: dict[str, str] = {}
    for text in texts:
        key = safe_name(text).casefold()
        if key in seen and seen[key] != text:
            raise ConfigError(
                f"{where}: labels {seen[key]!r} and {text!r} give the same file name "
                f"{safe_name(text)!r} (only letters, digits, '-', '_' and '.' are kept, letter "
                "case aside); make them differ in those"
            )
        seen.setdefault(key, text)


def output_target(path: str | os.PathLike[str]) -> Path:
    """Where an output ``path`` writes: ``path`` itself, or where it points when it is a
    symbolic link (the link is kept and followed). A link that points nowhere (dangling, or a
    loop), as ``path`` or as a missing parent of it, raises a ConfigError before any work."""
    given = Path(path)
    probe = given
    while True:
        if probe.is_symlink():
            if not probe.exists():
                raise ConfigError(
                    f"--out: {probe} is a symbolic link to {os.readlink(probe)}, which does not "
                    "exist; create it, or remove the link"
                )
            break
        if probe.exists() or probe.parent == probe:
            break
        probe = probe.parent
    return Path(os.path.realpath(given)) if given.is_symlink() else given


def _check_destination(path: str | os.PathLike[str]) -> Path:
    if os.fspath(path) == "":
        raise ConfigError("--out: must not be empty")
    given = Path(path)
    dest = output_target(given)
    if dest.exists() and not dest.is_dir():
        raise ConfigError(f"--out: {given} exists and is not a directory")
    if dest.is_dir() and any(dest.iterdir()):
        raise ConfigError(f"--out: {given} exists and is not empty; choose a new directory")
    return dest


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Validate that ``path`` can be created as an output directory, before any work starts.

    An empty path, or a directory that exists and is not empty, is refused (nothing a user made
    is overwritten); the nearest existing parent must be a writable directory where a
    temporary directory and a file in it can be made (one is made and removed: file systems
    such as ``/proc`` and ``/sys`` refuse it even to root, and a full disk is found here).
    """
    dest = _check_destination(path)
    probe = dest.absolute().parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out: {probe} is not a writable directory")
    try:
        with interrupts_deferred():
            tmp = _make_temporary_dir(probe, dest.name or "out")
            try:
                extra = sorted(set(os.listdir(tmp)) - {OWNER_FILE})
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create a directory in {probe}: {_reason(exc)}") from None
    if extra:
        raise ConfigError(
            f"--out: {probe} is not an ordinary file system (a new directory there holds "
            f"{', '.join(extra[:3])})"
        )
    return dest


def _make_parents(parent: Path) -> list[Path]:
    """Create ``parent`` and its missing ancestors; returns those created, outermost first."""
    missing = []
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    missing.reverse()
    for d in missing:
        d.mkdir(exist_ok=True)
    return missing


@contextlib.contextmanager
def atomic_output_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary directory next to ``path``; move it to ``path`` when the block succeeds.

    On any exception (Ctrl-C included) the temporary directory and the parents made for it are
    removed and ``path`` is untouched; an :class:`OSError` without a file name gets ``path``.
    Stale temporary directories of dead swarmcov processes beside ``path`` are removed first.
    A symbolic link at ``path`` to an empty directory is followed: the directory it points to
    is the one replaced (the link is kept); a dangling link is refused (:func:`output_target`).
    """
    dest = _check_destination(path)
    parent = dest.absolute().parent
    made: list[Path] = []
    tmp: Path | None = None
    try:
        with interrupts_deferred():
            made = _make_parents(parent)
        remove_stale_temporaries(parent, dest.name)
        with interrupts_deferred():
            tmp = _make_temporary_dir(parent, dest.name)
        yield tmp
        with interrupts_deferred():
            (tmp / OWNER_FILE).unlink()
            os.chmod(tmp, 0o777 & ~umask())
            if dest.is_dir():
                dest.rmdir()  # empty by the check above
            os.replace(tmp, dest)
    except BaseException as exc:
        with interrupts_deferred():
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
            for d in reversed(made):
                with contextlib.suppress(OSError):
                    d.rmdir()
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(dest)
        raise


def write_files(directory: str | os.PathLike[str], files: Mapping[str, bytes]) -> Path:
    """Write ``name -> bytes`` into a new ``directory`` atomically; returns the directory."""
    dest = Path(directory)
    with atomic_output_dir(dest) as tmp:
        for name, data in files.items():
            try:
                with open(tmp / name, "xb") as fh:
                    fh.write(data)
            except OSError as exc:
                exc.filename = str(dest / name)
                raise
    return dest


def _new_temporary(dest: Path) -> Path:
    """Create an empty hidden file next to ``dest`` with the permissions of a plain ``open``
    (``0o666`` less the umask, unlike :func:`tempfile.mkstemp`'s ``0o600``)."""
    parent = dest.absolute().parent
    while True:
        tmp = parent / f".{dest.stem}.tmp-{secrets.token_hex(4)}{dest.suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return tmp


@contextlib.contextmanager
def atomic_output_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s directory (same suffix, hidden name); when the block
    succeeds it replaces ``path`` by one rename, on any exception (Ctrl-C included) it is
    removed; an :class:`OSError` gets ``path`` as its file name. A symbolic link at ``path``
    is followed (its target is replaced, the link kept)."""
    dest = output_target(path)
    tmp: Path | None = None
    try:
        with interrupts_deferred():
            tmp = _new_temporary(dest)
        yield tmp
        os.replace(tmp, dest)
    except BaseException as exc:
        if tmp is not None:
            with interrupts_deferred(), contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        if isinstance(exc, OSError) and (exc.filename is None or ".tmp-" in str(exc.filename)):
            exc.filename = str(dest)
        raise


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename; returns the path."""
    dest = Path(path)
    with atomic_output_file(dest) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return dest


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and a rename."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write ``data`` as indented, key-sorted JSON, atomically."""
    return write_text_atomic(
        path, json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"
    )
