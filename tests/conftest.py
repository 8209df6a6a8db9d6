"""What every test must leave as it found it.

The suite runs in random order and split over processes (pytest-randomly, pytest-xdist), so a
test that changes the process's shared state breaks whichever test happens to come next. Each
test is checked, at its teardown, for the state that earlier failures came from: the signal
dispositions and the main thread's blocked signals (a Ctrl-C test needs Python's own SIGINT
handler, and SIGINT delivered), the working directory, the
environment, the umask and ``tempfile``'s directory. A test that leaves one changed fails
there, under its own name, instead of a later test failing for no visible reason.
"""

from __future__ import annotations

import os
import signal
import tempfile
from typing import Any

import pytest

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGPIPE)
#: The environment variables that change what the project does (its own, numba's and numpy's
#: CPU settings, the interpreter's, the temporary and home folders, the locale). Others are not
#: watched: libraries set some when first imported (threadpoolctl: KMP_DUPLICATE_LIB_OK), and
#: Dask's nanny writes its workers' thread limits (OMP_NUM_THREADS, OPENBLAS_NUM_THREADS, ...)
#: DASK_* and PYTHONHASHSEED into the parent's environment whenever it starts a worker, for the
#: whole life of a cluster fixture; the mission sets its own BLAS threads (threadpoolctl).
WATCHED_VARIABLES = (
    "SWARMCOV", "NUMBA", "NPY", "PYTHONPATH", "PYTHONWARNINGS", "TMP", "TEMP", "HOME", "PATH",
    "LANG", "LC_", "TZ",
)  # fmt: skip


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _shared_state() -> dict[str, Any]:
    return {
        "signal handlers": {s.name: signal.getsignal(s) for s in SIGNALS},
        "blocked signals": sorted(signal.pthread_sigmask(signal.SIG_BLOCK, [])),
        "working directory": os.getcwd(),
        "environment": {k: v for k, v in os.environ.items() if k.startswith(WATCHED_VARIABLES)},
        "umask": _umask(),
        "tempfile.tempdir": tempfile.tempdir,
    }


@pytest.fixture(autouse=True)
def _leaves_shared_state_alone(request: pytest.FixtureRequest):
    before = _shared_state()
    yield
    after = _shared_state()
    changed = [key for key in before if before[key] != after[key]]
    if "environment" in changed:
        env_before, env_after = before["environment"], after["environment"]
        names = sorted(
            k for k in env_before.keys() | env_after.keys() if env_before.get(k) != env_after.get(k)
        )
        changed[changed.index("environment")] = f"environment ({', '.join(names)})"
    if changed:
        pytest.fail(f"{request.node.nodeid} left changed: {'; '.join(changed)}", pytrace=False)
