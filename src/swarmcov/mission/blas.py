"""The mission's BLAS pin: its linear algebra runs on one BLAS thread (see
:class:`~swarmcov.Mission`)."""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_BLAS: list[ThreadpoolController] = []


def one_blas_thread() -> AbstractContextManager[Any]:
    """A context in which BLAS runs on one thread (the controller is built once per process).
    With more threads, even a small product wakes BLAS's worker threads, which then spin for a
    while on the cores the mission needs; and a multi-threaded BLAS may sum in another order."""
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0].limit(limits=1, user_api="blas")
