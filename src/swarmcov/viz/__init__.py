"""Figures and animations drawn from a run's files (headless, Agg).

- :func:`snapshot` — the ``snapshot.png`` of every run directory (from a ``Result``;
  :func:`snapshot_png` its bytes);
- :func:`plot_run` — the paper's Figure 3 a-h from a run directory (``swarmcov plot``);
- :func:`animate_run` — the mission over time as MP4 or GIF (``swarmcov animate``);
- :class:`RunData` — the view of a ``Result`` both draw from (read by
  :func:`swarmcov.load_run`; nothing the mission knew is recomputed).

See ``docs/figures.md``.
"""

from __future__ import annotations

import importlib
from typing import Any

#: File formats of ``swarmcov plot``.
FORMATS = ("png", "svg", "pdf")

# Submodules import matplotlib; load them on first use so the CLI starts fast.
_LAZY = {
    "snapshot": "._snapshot",
    "snapshot_png": "._snapshot",
    "animate_run": ".animation",
    "AnimationInfo": ".animation",
    "plot_run": ".figures",
    "FIGURE3": ".figures",
    "RunData": ".rundata",
    "open_run": ".rundata",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "snapshot",
    "snapshot_png",
    "plot_run",
    "animate_run",
    "AnimationInfo",
    "RunData",
    "open_run",
    "FIGURE3",
    "FORMATS",
]
