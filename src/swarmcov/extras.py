"""The optional parts of swarmcov and the packages each needs (the extras of ``pip install``).

``pip install swarmcov`` carries what a mission needs (``swarmcov run``, ``navigate``, ``plot``,
``view``, GIF animations). The rest comes with an extra:

- ``sweep``: sweeps, their reports, the benchmark and the paper's reproduction (``dask``,
  ``distributed``, ``pandas``, ``pyarrow``);
- ``envs``: the Gymnasium and PettingZoo environments of :mod:`swarmcov.envs`;
- ``video``: MP4 animations (``imageio-ffmpeg``; GIFs need nothing more);
- ``all``: the three.

:func:`require` is called before any work by what needs an extra; when a package is missing it
raises :class:`MissingExtra`, one line naming the extra to install, which the command line
prints as ``swarmcov: error: ...`` (exit status 2).
"""

from __future__ import annotations

from importlib.util import find_spec

__all__ = ["EXTRAS", "MissingExtra", "require"]

#: The importable modules each extra brings (the packages of ``pyproject.toml``'s extras).
EXTRAS: dict[str, tuple[str, ...]] = {
    "sweep": ("dask", "distributed", "pandas", "pyarrow"),
    "envs": ("gymnasium", "pettingzoo"),
    "video": ("imageio_ffmpeg",),
}


class MissingExtra(ImportError):
    """A package of an extra is not installed; the message is one line that names the extra,
    e.g. ``swarmcov sweep needs dask, which is not installed: pip install "swarmcov[sweep]"``."""


def require(extra: str, what: str) -> None:
    """Raise :class:`MissingExtra` unless every module of ``extra`` can be imported; ``what``
    names what needs it (``"swarmcov sweep"``). Nothing is imported."""
    for module in EXTRAS[extra]:
        if _missing(module):
            package = module.replace("_", "-")
            raise MissingExtra(
                f'{what} needs {package}, which is not installed: pip install "swarmcov[{extra}]"'
            )


def _missing(module: str) -> bool:
    try:
        return find_spec(module) is None
    except (ImportError, ValueError):
        return True
