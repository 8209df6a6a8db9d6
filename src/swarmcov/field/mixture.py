"""A mixture of weighted bivariate normal densities (CoverageControl's BND features).

phi(x) = sum_k w_k N(x; m_k, S_k) with ``S_k = [[sx^2, rho sx sy], [rho sx sy, sy^2]]``: each
component is a normalised probability density times its weight, so ``w_k`` is the component's
mass over the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GaussianMixtureField", "COMPONENT_COLUMNS"]

COMPONENT_COLUMNS = ("mx", "my", "sx", "sy", "rho", "weight")
"""The columns of :attr:`GaussianMixtureField.components`."""


@dataclass(frozen=True, eq=False)
class GaussianMixtureField:
    """``components (k, 6)`` of ``(mx, my, sx, sy, rho, weight)`` (:data:`COMPONENT_COLUMNS`),
    with ``sx, sy > 0`` and ``|rho| < 1``; ``field(points (q, 2)) -> (q,)``."""

    components: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.components, dtype=float).reshape(-1, 6)
        if np.any(c[:, 2:4] <= 0) or np.any(np.abs(c[:, 4]) >= 1) or not np.isfinite(c).all():
            raise ValueError("components: need finite values, sx, sy > 0 and |rho| < 1")
        c.setflags(write=False)
        object.__setattr__(self, "components", c)

    def __call__(self, points: np.ndarray, t: float = 0.0) -> np.ndarray:
        """phi at ``points (q, 2)``, returns ``(q,)``; a static field ignores the time ``t``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        c = self.components
        if len(c) == 0:
            return np.zeros(len(pts))
        mx, my, sx, sy, rho, w = c.T
        u = (pts[:, None, 0] - mx) / sx  # (q, k)
        v = (pts[:, None, 1] - my) / sy
        one_minus = 1.0 - rho * rho
        q = (u * u - 2.0 * rho * u * v + v * v) / one_minus
        norm = w / (2.0 * np.pi * sx * sy * np.sqrt(one_minus))
        return np.exp(-0.5 * q) @ norm
