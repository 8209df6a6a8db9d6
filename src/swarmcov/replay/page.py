"""The replay page: :func:`build_replay` fills the template shipped with the package
(``replay.html``, with ``replay.js`` inlined) with a run's data; :func:`write_replay` writes it
atomically. The page is one file: no network request, no external script, style or font.
"""

from __future__ import annotations

import html
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import ConfigError
from ..io import output_target, write_bytes_atomic
from ..record import Result
from ..viz.rundata import RunData
from .data import DEFAULT_MAX_FRAMES, check_max_frames, replay_data

__all__ = [
    "ReplayInfo",
    "SUFFIXES",
    "build_replay",
    "check_output",
    "embedded_data",
    "write_replay",
]

#: File name endings the replay is written under.
SUFFIXES = (".html", ".htm")
_DATA_ID = 'id="replay-data">'


def _resource(name: str) -> str:
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def _json_for_script(data: dict[str, Any]) -> str:
    """JSON that can sit inside a ``<script>`` element: no ``<``, so neither ``</script>`` nor
    ``<!--`` can occur; JSON.parse reads ``\\u003c`` back as ``<``."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False, ensure_ascii=True)
    return text.replace("<", "\\u003c")


def _fill(template: str, values: dict[str, str]) -> str:
    out = template
    for key, value in values.items():
        marker = "{{" + key + "}}"
        if marker not in template:
            raise RuntimeError(f"replay template: no {marker}")
        out = out.replace(marker, value)
    return out


def build_replay(
    source: str | os.PathLike[str] | Result | RunData,
    *,
    max_frames: int = DEFAULT_MAX_FRAMES,
    field_encoding: str = "auto",
) -> str:
    """The replay page of a run (directory, ``Result`` or ``RunData``) as HTML text; see
    :func:`swarmcov.replay.replay_data` for ``max_frames`` and ``field_encoding``."""
    return _page(replay_data(source, max_frames=max_frames, field_encoding=field_encoding))


def _page(data: dict[str, Any]) -> str:
    script = _resource("replay.js")
    if "</script" in script.lower():
        raise RuntimeError("replay.js must not contain a closing script tag")
    # the data goes in last, so no marker inside it can be replaced
    page = _fill(
        _resource("replay.html"),
        {
            "version": html.escape(__version__),
            "title": html.escape(data["title"]),
            "script": script,
        },
    )
    return page.replace("{{data}}", _json_for_script(data), 1)


def embedded_data(page: str) -> dict[str, Any]:
    """The data dict embedded in a replay page (the inverse of :func:`build_replay`)."""
    start = page.find(_DATA_ID)
    if start < 0:
        raise ConfigError("not a swarmcov replay page (no replay-data element)")
    start += len(_DATA_ID)
    end = page.find("</script>", start)
    return json.loads(page[start:end])


@dataclass(frozen=True)
class ReplayInfo:
    """What :func:`write_replay` wrote: ``frames`` shown of ``steps`` navigation steps, every
    ``stride``-th; ``size`` in bytes."""

    path: Path
    frames: int
    steps: int
    stride: int
    size: int
    notes: tuple[str, ...]


def check_output(path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Validate the replay's output path before any work: an ``.html``/``.htm`` name in an
    existing directory; an existing file only with ``overwrite``."""
    dest = Path(path)
    if dest.suffix.lower() not in SUFFIXES:
        raise ConfigError(f"--out: must end in .html or .htm, got {str(dest)!r}")
    dest = output_target(dest)  # a link is followed, a dangling one refused
    if dest.is_dir():
        raise ConfigError(f"--out: {dest} is a directory")
    if dest.exists() and not overwrite:
        raise ConfigError(f"--out: {dest} already exists; pass --overwrite to replace it")
    parent = dest.absolute().parent
    if not parent.is_dir():
        raise ConfigError(f"--out: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out: {parent} is not a writable directory")
    return dest


def write_replay(
    source: str | os.PathLike[str] | Result | RunData,
    out: str | os.PathLike[str],
    *,
    max_frames: int = DEFAULT_MAX_FRAMES,
    overwrite: bool = False,
    field_encoding: str = "auto",
) -> ReplayInfo:
    """Write the replay page of a run to ``out`` (atomically: complete or not at all).

    Raises :class:`ConfigError` for a bad run directory (see :func:`swarmcov.load_run`), a run
    without history, a bad ``max_frames``, or an ``out`` that exists (without ``overwrite``)
    or cannot be written.
    """
    dest = check_output(out, overwrite=overwrite)
    check_max_frames(max_frames)
    data = replay_data(source, max_frames=max_frames, field_encoding=field_encoding)
    page = _page(data)
    encoded = page.encode("utf-8")
    write_bytes_atomic(dest, encoded)
    frames = data["frames"]
    return ReplayInfo(
        path=dest,
        frames=int(frames["step"]["shape"][0]),
        steps=int(frames["steps"]),
        stride=int(frames["stride"]),
        size=len(encoded),
        notes=tuple(data["notes"]),
    )
