"""Navigators registered by name."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError
from .base import Navigator
from .hrvo import HRVONavigator

__all__ = ["NAVIGATORS", "make_navigator"]

NAVIGATORS: dict[str, type] = {"hrvo": HRVONavigator}


def make_navigator(name: str, **kwargs: Any) -> Navigator:
    """Build the navigator registered as ``name`` with keyword arguments ``kwargs``."""
    try:
        cls = NAVIGATORS[name]
    except KeyError:
        allowed = ", ".join(sorted(NAVIGATORS))
        raise ConfigError(f"navigator: unknown name {name!r}; allowed: {allowed}") from None
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"navigator {name!r}: {exc}") from None
