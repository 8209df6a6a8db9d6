"""Real robots: dynamics models (``robots.dynamics``) and the driver of robots simulated or
running elsewhere."""

from .driver import Driver
from .dynamics import (
    DoubleIntegrator,
    DoubleIntegratorParams,
    Dynamics,
    SingleIntegrator,
    Unicycle,
    UnicycleParams,
)

__all__ = [
    "DoubleIntegrator",
    "DoubleIntegratorParams",
    "Driver",
    "Dynamics",
    "SingleIntegrator",
    "Unicycle",
    "UnicycleParams",
]
