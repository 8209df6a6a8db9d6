"""Navigation stage: HRVO velocities with a safety guarantee, and navigation-only runs.

Navigators are chosen by name from :mod:`swarmcov.registry` (``navigation.navigator``)."""

from ._kernels import COMPILE_SECONDS, compile_kernels, compile_notice, kernels_cached
from .base import Navigator
from .hrvo import HRVONavigator, hrvo_cone
from .presets import BLOCKS, PRESETS, blocks_spec, circle_spec
from .safety import safe_velocities
from .segments import geometry_segments, obstacle_segments
from .simulate import (
    NavigationResult,
    NavigationSpec,
    load_navigation,
    preferred_velocities,
    simulate,
)

__all__ = [
    "BLOCKS",
    "COMPILE_SECONDS",
    "PRESETS",
    "HRVONavigator",
    "NavigationResult",
    "NavigationSpec",
    "Navigator",
    "blocks_spec",
    "circle_spec",
    "compile_kernels",
    "compile_notice",
    "geometry_segments",
    "hrvo_cone",
    "kernels_cached",
    "load_navigation",
    "obstacle_segments",
    "preferred_velocities",
    "safe_velocities",
    "simulate",
]
