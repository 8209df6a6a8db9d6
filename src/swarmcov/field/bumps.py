"""The paper's field: a sum of weighted Gaussian bumps, and the measurement model
y = phi(x) + N(0, sigma^2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["SensoryField"]


@dataclass(frozen=True, eq=False)
class SensoryField:
    """phi(x) = sum_k w_k exp(-|x - m_k|^2 / scale) (paper eqs. 23-26, squared form).

    ``bumps`` is ``(k, 3)`` of ``(x, y, weight)``.
    """

    bumps: np.ndarray
    scale: float = 0.04

    def __post_init__(self) -> None:
        b = np.asarray(self.bumps, dtype=float).reshape(-1, 3)
        b.setflags(write=False)
        object.__setattr__(self, "bumps", b)

    @classmethod
    def from_config(cls, config: Any, world: Any) -> SensoryField:
        """The registry's factory (``field.kind = "bumps"``): ``field.bumps`` and ``scale``."""
        return cls(np.asarray(config.field.bumps).reshape(-1, 3), config.field.scale)

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """phi at ``points (q, 2)``, returns ``(q,)``; a static field ignores the time ``t``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(self.bumps) == 0:
            return np.zeros(len(pts))
        d2 = np.sum((pts[:, None, :] - self.bumps[None, :, :2]) ** 2, axis=2)
        return np.exp(-d2 / self.scale) @ self.bumps[:, 2]

    def measure(
        self, points: np.ndarray, rng: np.random.Generator, noise_variance: float
    ) -> np.ndarray:
        """Noisy measurements ``phi(points) + N(0, noise_variance)``, ``(q,)``."""
        values = self(points)
        if noise_variance > 0:
            values = values + rng.normal(0.0, np.sqrt(noise_variance), size=values.shape)
        return values
