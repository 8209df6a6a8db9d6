"""swarmcov: collision-free multi-robot coverage control with Gaussian Process estimation."""

__version__ = "0.1.0"
