"""Memory a mission will need, estimated from its configuration before anything is built.

:func:`estimate_memory` gives upper estimates in bytes of the mission's largest parts;
:func:`check_resources` refuses a configuration whose total exceeds :func:`memory_limit`
(75% of physical memory, or ``SWARMCOV_MEMORY_LIMIT`` bytes), naming the size and the key to
change. The mission and the sweep call it before they start.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .model import Config

__all__ = [
    "IMAGE_BYTES_PER_PIXEL",
    "MEMORY_LIMIT_ENV",
    "check_decoded",
    "check_memory",
    "check_navigation",
    "check_resources",
    "estimate_memory",
    "memory_limit",
    "navigation_memory",
    "open_image",
]

MEMORY_LIMIT_ENV = "SWARMCOV_MEMORY_LIMIT"
"""Environment variable: the memory limit of one mission in bytes (e.g. ``8e9``)."""

PHYSICAL_FRACTION = 0.75
"""Default limit: this fraction of the machine's physical memory."""

_F = 8  # bytes of a float64 or an int64
GRID_BYTES_PER_CELL = 14 * _F
"""The mission's grids: centres (2), truth, mean, variance, density, labels, components,
distance maps of the planner and the partition (about 6), boolean masks: ~14 numbers a cell."""
RECORD_BYTES_PER_CELL = 12
"""Recorded per iteration and cell: labels (int32), mean and variance (float32)."""
RECORD_BYTES_PER_ROBOT_STEP = 2 * _F
"""Recorded per navigation step and robot: its position."""
NAVIGATOR_BYTES_PER_ROBOT = 32 * _F
"""Navigator state per robot (positions, velocities, grid cells, choice buffers)."""
NAVIGATOR_BYTES_PER_NEIGHBOR = 10 * _F
"""Navigator per robot and neighbour: its index and its velocity-obstacle region."""
RADIO_BYTES_PER_ROBOT_MEASUREMENT = 12
"""The radio's books per robot and measurement (:class:`swarmcov.communication.Network`):
who holds it, from whom, since when (three int32)."""

_HINTS = {
    "grid": "world.spacing",
    "estimator": "estimation.method (cells keeps q^2 numbers), robots.count or mission.iterations",
    "estimator_grid": "world.spacing (the grid's q cells), robots.count or mission.iterations",
    "estimator_basis": "estimation.variance_tol (the grid estimator keeps 2 r^2 numbers for its "
    "basis of rank r) or world.spacing",
    "navigator": "navigation.max_neighbors or robots.count",
    "record": "robots.count, mission.iterations or navigation.timeout",
    "radio": "robots.count, mission.iterations or sensing.every_steps",
}


def _cells(config: Config) -> int:
    xmin, xmax, ymin, ymax = config.world.domain
    s = config.world.spacing
    return max(1, round((xmax - xmin) / s)) * max(1, round((ymax - ymin) / s))


def _robots(config: Config) -> int:
    rc = config.robots
    return len(rc.positions) if rc.start == "positions" else rc.count


def measurement_count(config: Config) -> int:
    """Measurements over the whole mission: every robot once per iteration, plus every
    ``sensing.every_steps`` navigation steps when set, times the cells of a footprint."""
    mc = config.mission
    per_iteration = 1
    if config.sensing.every_steps:
        per_iteration += config.navigation.steps_per_iteration // config.sensing.every_steps
    return _robots(config) * mc.iterations * per_iteration * _per_robot(config)


def _per_robot(config: Config) -> int:
    """Values one robot measures at once: 1 (point sensor), or the cells of a footprint."""
    sc = config.sensing
    if sc.kind != "footprint":
        return 1
    h = config.world.spacing
    if sc.shape == "square":
        assert sc.size is not None  # the schema requires it of a square footprint
        side = int(sc.size / h) + 1
        return side * side
    assert sc.radius is not None  # the schema requires it of a disc footprint
    return int(math.pi * (sc.radius / h + 1) ** 2) + 1


def _grid_bytes(config: Config) -> int:
    """The grid estimator: its bases, ``P`` and ``P^{-1}`` (``2 r^2`` floats for the variance
    basis's rank ``r``), per-cell statistics and a solve's temporaries
    (:func:`swarmcov.estimation.information.grid_estimator_bytes`)."""
    from ..estimation.information import GridParams, grid_estimator_bytes

    xmin, xmax, ymin, ymax = config.world.domain
    s = config.world.spacing
    nx, ny = max(1, round((xmax - xmin) / s)), max(1, round((ymax - ymin) / s))
    e = config.estimation
    params = dict(e.params) if e.method == "grid" else {}
    return grid_estimator_bytes(
        nx, ny, s, e.kernel, e.scale, params.get("tol", GridParams.tol), params.get("variance_tol")
    )


def _exact_bytes(m: int, q: int) -> int:
    # Cholesky factor (lower triangle, m^2 / 2) and V = L^{-1} K(X, grid) (m x q at most)
    return _F * (m * m // 2 + m * q)


def estimate_memory(config: Config) -> dict[str, int]:
    """Upper estimates in bytes: ``grid`` (the mission's arrays on the ``q`` grid cells),
    ``estimator`` (exact GP: its factor and grid solve grow with the ``m`` measurements,
    ``8 (m^2 / 2 + m q)``; cells GP: the ``q x q`` posterior covariance; auto: both, the exact
    part up to its switch; grid: ``2 r^2`` floats for its basis of rank ``r`` and ``O(q)``,
    computed from the 1-D eigenvalues of the grid's axes; a user-registered estimator counts 0;
    the method is the one :func:`swarmcov.estimation.resolve_method` gives), ``navigator`` (per
    robot and
    per neighbour: all other robots unless ``navigation.max_neighbors``) and ``record`` (the
    per-iteration grids and per-step positions kept for the outputs). With a radio
    (``estimation.sharing`` other than ``"central"``) the estimator counts ``n + 1`` times (the
    mission's and each robot's) and ``radio`` is the network's books
    (:data:`RADIO_BYTES_PER_ROBOT_MEASUREMENT` per robot and measurement, and the store)."""
    q = _cells(config)
    n = _robots(config)
    m = measurement_count(config)
    from ..estimation import exact_limit, resolve_method

    method = resolve_method(config)  # the estimator the mission will build
    if method == "exact":
        est = _exact_bytes(m, q)
    elif method == "cells":
        est = _F * q * q
    elif method == "auto":
        switch = exact_limit(q)
        est = _exact_bytes(min(m, switch), q) + (_F * q * q if m > switch else 0)
    elif method == "grid":
        est = _grid_bytes(config)
    else:
        est = 0
    # the hrvo navigator's neighbour limit; any other navigator is counted with every robot
    limit = config.navigation.params.get("max_neighbors")
    k = n - 1 if limit is None else min(limit, n - 1)
    nav = n * (NAVIGATOR_BYTES_PER_ROBOT + NAVIGATOR_BYTES_PER_NEIGHBOR * max(k, 0))
    steps = config.mission.iterations * config.navigation.steps_per_iteration
    record = config.mission.iterations * q * RECORD_BYTES_PER_CELL
    record += (steps + 1) * n * RECORD_BYTES_PER_ROBOT_STEP + m * 4 * _F
    parts = {"grid": q * GRID_BYTES_PER_CELL, "estimator": est, "navigator": nav, "record": record}
    if config.sharing != "central":  # each robot its own estimator, and the network's books
        parts["estimator"] = (n + 1) * est
        parts["radio"] = n * m * RADIO_BYTES_PER_ROBOT_MEASUREMENT + m * 5 * _F
    return parts


def memory_limit() -> int | None:
    """The memory one mission may use, in bytes: ``SWARMCOV_MEMORY_LIMIT`` when set, else 75%
    of physical memory (``None`` when the system does not tell)."""
    raw = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if raw:
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{MEMORY_LIMIT_ENV}: must be a number of bytes > 0, got {raw!r}")
        return int(value)
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        return None
    return int(PHYSICAL_FRACTION * total) if total > 0 else None


def _size(nbytes: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if nbytes < 1024 or unit == "PiB":
            return f"{nbytes:.0f} {unit}" if unit == "B" else f"{nbytes:.1f} {unit}"
        nbytes /= 1024
    raise AssertionError  # pragma: no cover


def _limit_source() -> str:
    if os.environ.get(MEMORY_LIMIT_ENV, "").strip():
        return MEMORY_LIMIT_ENV
    return f"{PHYSICAL_FRACTION:.0%} of physical memory; {MEMORY_LIMIT_ENV} sets it"


def check_decoded(nbytes: int, what: str, limit: int | None = None) -> None:
    """Raise :class:`ConfigError` when reading an input file would take ``nbytes`` of memory,
    more than ``limit`` (default :func:`memory_limit`); ``what`` names the key and the file and
    says what its header claims (``world.map: m.yaml: image m.pgm of 20000 x 20000 pixels``)."""
    check_memory(nbytes, f"{what}: reading it", limit)


def check_memory(nbytes: int, what: str, limit: int | None = None, parts: Any = None) -> None:
    """Raise :class:`ConfigError` ``WHAT needs about N of memory, more than the limit of L``
    when ``nbytes`` exceeds ``limit`` (default :func:`memory_limit`); ``what`` starts with the
    key or option to change (``--features: 100000000 features``). ``parts``: ``(name, bytes,
    keys)`` of the largest part, named after the limit."""
    if limit is None:
        limit = memory_limit()
    if limit is not None and nbytes > limit:
        largest = ""
        if parts is not None:
            name, size, keys = parts
            largest = f"; the largest part is the {name} ({_size(size)}), which shrinks with {keys}"
        raise ConfigError(
            f"{what} needs about {_size(nbytes)} of memory, more than the limit of "
            f"{_size(limit)} ({_limit_source()}){largest}"
        )


def navigation_memory(robots: int, max_steps: int, max_neighbors: int | None) -> dict[str, int]:
    """Upper estimates in bytes of a navigation run (``swarmcov navigate``): ``frames`` (every
    step's positions, ``max_steps + 1`` of them) and ``navigator`` (per robot and per
    neighbour, all other robots unless ``max_neighbors``), as in :func:`estimate_memory`."""
    n = int(robots)
    k = n - 1 if max_neighbors is None else min(int(max_neighbors), n - 1)
    nav = n * (NAVIGATOR_BYTES_PER_ROBOT + NAVIGATOR_BYTES_PER_NEIGHBOR * max(k, 0))
    return {"frames": (int(max_steps) + 1) * n * RECORD_BYTES_PER_ROBOT_STEP, "navigator": nav}


def check_navigation(robots: int, max_steps: int, max_neighbors: int | None) -> None:
    """Raise :class:`ConfigError` when :func:`navigation_memory` exceeds the memory limit,
    naming ``robots`` and the key of the largest part."""
    parts = navigation_memory(robots, max_steps, max_neighbors)
    keys = {"frames": "robots or max_steps", "navigator": "robots or max_neighbors"}
    name = max(parts, key=lambda k: parts[k])
    check_memory(
        sum(parts.values()),
        f"robots: a navigation of {robots} robots for up to {max_steps} steps",
        parts=(name, parts[name], keys[name]),
    )


IMAGE_BYTES_PER_PIXEL = 48
"""Memory a decoded image takes per pixel, at most: Pillow's pixels (up to 4 bytes), their
floating-point copy (up to 4 channels of 8 bytes) and the channels' average (8 bytes)."""


@contextlib.contextmanager
def open_image(path: Path, where: str) -> Iterator[Any]:
    """The image at ``path`` opened by Pillow, its header read and nothing decoded yet, once
    :func:`check_decoded` has passed for its width and height (:data:`IMAGE_BYTES_PER_PIXEL`
    a pixel). A header that claims more pixels than Pillow decodes at all (its decompression-
    bomb limit, about 179 million) is refused as well, in one line naming ``where``. Errors of
    the file itself (missing, not an image) propagate as Pillow raises them."""
    from PIL import Image

    try:
        with warnings.catch_warnings():  # the size is checked here, not warned about
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)
    except Image.DecompressionBombError:
        limit = 2 * (Image.MAX_IMAGE_PIXELS or 0)
        raise ConfigError(
            f"{where}: image {path}: its header claims more than {limit} pixels, more than "
            "swarmcov decodes (a damaged file, or a decompression bomb)"
        ) from None
    with img:
        width, height = img.size
        check_decoded(
            width * height * IMAGE_BYTES_PER_PIXEL,
            f"{where}: image {path} of {width} x {height} pixels",
        )
        yield img


def check_resources(config: Config, limit: int | None = None) -> dict[str, int]:
    """Raise :class:`ConfigError` when :func:`estimate_memory` exceeds ``limit`` bytes
    (default :func:`memory_limit`); returns the estimate."""
    parts = estimate_memory(config)
    if limit is None:
        limit = memory_limit()
    total = sum(parts.values())
    if limit is not None and total > limit:
        name = max(parts, key=lambda k: parts[k])
        hint = _HINTS[name]
        if name == "estimator" and not _grows_with_measurements(config):
            hint = _HINTS["estimator_grid"]
        if name == "estimator" and config.estimation.method == "grid":
            hint = _HINTS["estimator_basis"]
        where = _limit_source()
        raise ConfigError(
            f"{_culprit(config, name, hint)}: the run needs about {_size(total)} of memory, more "
            f"than the limit of {_size(limit)} ({where}); the largest part is the {name} "
            f"({_size(parts[name])}), which shrinks with {hint}"
        )
    return parts


#: The keys that size each part, for naming the one to blame (:func:`_culprit`).
_SIZED_BY = {
    "grid": ("world.spacing",),
    "estimator": (
        "robots.count",
        "mission.iterations",
        "sensing.every_steps",
        "world.spacing",
        "estimation.method",
    ),
    "navigator": ("robots.count", "navigation.max_neighbors"),
    "record": ("robots.count", "mission.iterations", "navigation.timeout", "world.spacing"),
    "radio": ("robots.count", "mission.iterations", "sensing.every_steps"),
}


def _culprit(config: Config, part: str, hint: str) -> str:
    """The key to blame for ``part``: of the keys that size it, the one whose default would
    shrink it most (``robots.count = 1e6`` for the navigator, not ``navigation.max_neighbors``
    left unset; ``mission.iterations = 1e18`` for the record, not ``robots.count``); the first
    key of ``hint`` when none would."""
    from .schema import SECTIONS

    best, least = hint.split(" ")[0].rstrip(","), estimate_memory(config)[part]
    for key in _SIZED_BY.get(part, ()):
        section, name = key.split(".")
        field = SECTIONS[section].model_fields.get(name)
        if field is None or field.default == getattr(getattr(config, section), name):
            continue
        try:
            size = estimate_memory(config.replace_keys({key: field.default}))[part]
        except ConfigError:  # the default does not fit with the rest (counted positions)
            continue
        if size < least:
            best, least = key, size
    return best


def _grows_with_measurements(config: Config) -> bool:
    """Whether the estimator's size is mostly its measurements' (``m^2 / 2 > m q``)."""
    m, q = measurement_count(config), _cells(config)
    return config.estimation.method == "exact" and m > 2 * q
