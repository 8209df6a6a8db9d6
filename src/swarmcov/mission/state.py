"""The mission's state, and the read-only copy of it that :attr:`Mission.state` gives."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["MissionState", "readonly"]


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a`` that cannot be made writable again.

    A read-only *view* of the mission's arrays is not enough: numpy lets ``flags.writeable =
    True`` back on for a view whose base is writable (as the mission's own arrays are), and so
    would a copy that owns its memory. The copy here lives in an immutable ``bytes`` object
    (``np.frombuffer``), which numpy never makes writable (``flags.writeable = True`` raises
    ValueError), and nothing reachable from it leads back to the mission's arrays. The cost is
    one copy of each array handed out (:attr:`Mission.state`, a controller's observation):
    ``bench/bench_readonly.py`` measured 30 us for all the arrays of one state and one
    observation of Scenario 1 or the office, 1.2 ms with 32 robots and a footprint sensor's
    9 MB of measurements, under 0.05% of a mission step in each."""
    c = np.ascontiguousarray(a)
    return np.frombuffer(c.tobytes(), dtype=c.dtype).reshape(c.shape)


@dataclass
class MissionState:
    """Everything the mission knows between two stage calls. Shapes: ``positions``,
    ``velocities``, ``goals``, ``centroids``, ``raw_centroids``, ``generators (n, 2)``;
    ``explore``, ``arrived``, ``moved (n,)`` bool; ``mean``, ``variance``, ``labels (ny, nx)``
    (labels -1 outside free space, all -1 before the first partition); ``routes``: one
    ``(k, 2)`` waypoint array per robot; ``iteration``: iterations completed; ``steps``:
    navigation steps completed; ``time_s``: simulated mission time."""

    positions: np.ndarray
    velocities: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    labels: np.ndarray
    generators: np.ndarray
    centroids: np.ndarray
    raw_centroids: np.ndarray
    moved: np.ndarray
    goals: np.ndarray
    explore: np.ndarray
    arrived: np.ndarray
    routes: tuple[np.ndarray, ...]
    iteration: int = 0
    steps: int = 0
    time_s: float = 0.0

    def view(self) -> MissionState:
        """A copy of the record whose arrays are read-only copies of this state's (see
        :func:`readonly`): writing to them, even after trying to re-enable writing, cannot
        change the mission."""
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = readonly(v)
            elif f.name == "routes":
                v = tuple(readonly(r) for r in v)
            values[f.name] = v
        return MissionState(**values)
