"""swarmcov: collision-free multi-robot coverage control with Gaussian Process estimation.

>>> import swarmcov
>>> config = swarmcov.load_scenario("scenario1")
>>> result = swarmcov.run(config, seed=0)          # doctest: +SKIP
>>> result.save("runs/scenario1")                  # doctest: +SKIP
"""

from importlib.metadata import PackageNotFoundError as _NotInstalled
from importlib.metadata import version as _version

try:
    __version__ = _version("swarmcov")
except _NotInstalled:  # pragma: no cover - run from a source tree that is not installed
    __version__ = "0+unknown"

from typing import TYPE_CHECKING as _TYPE_CHECKING  # noqa: E402

if _TYPE_CHECKING:
    from .config import Config, apply_overrides
    from .errors import ConfigError
    from .estimation import GaussianProcess
    from .mission import Mission, run
    from .record import Result, load_run
    from .registry import available, register
    from .robots import Driver
    from .scenarios import list_scenarios, load_scenario
    from .world import World

# The public names are imported when first used, so that ``import swarmcov.cli`` (the command
# line's entry point) loads no numerical library before its error handling is in place.
_LAZY = {
    "Config": ".config",
    "apply_overrides": ".config",
    "ConfigError": ".errors",
    "GaussianProcess": ".estimation",
    "Mission": ".mission",
    "run": ".mission",
    "Result": ".record",
    "load_run": ".record",
    "available": ".registry",
    "register": ".registry",
    "Driver": ".robots",
    "list_scenarios": ".scenarios",
    "load_scenario": ".scenarios",
    "World": ".world",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'swarmcov' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "Config",
    "ConfigError",
    "Driver",
    "GaussianProcess",
    "Mission",
    "Result",
    "World",
    "__version__",
    "apply_overrides",
    "available",
    "list_scenarios",
    "load_run",
    "load_scenario",
    "register",
    "run",
]
