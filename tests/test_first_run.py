"""The first run of an installation says once that it compiles the kernels; later ones do not.

Each kernel is compiled for one list of argument types only, whatever its callers pass.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmcov.navigation import (
    COMPILE_SECONDS,
    compile_kernels,
    compile_notice,
    kernels_cached,
)
from swarmcov.navigation import _kernels as K

NOTICE = "compiling the navigation kernels once"


def _run(cache: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    cmd = [sys.executable, "-m", "swarmcov.cli", "run", "--iterations", "1", "--out", str(out)]
    return subprocess.run(
        [*cmd, *extra], env=env, capture_output=True, text=True, timeout=600, check=True
    )


@pytest.mark.slow
def test_first_run_says_once_that_it_compiles(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    first = _run(cache, tmp_path / "a")
    assert first.stderr.count(NOTICE) == 1, first.stderr
    assert first.stdout.count(NOTICE) == 0
    line = next(ln for ln in first.stderr.splitlines() if NOTICE in ln)
    assert line.startswith("swarmcov: ") and f"about {COMPILE_SECONDS} s" in line
    assert any(cache.rglob("*.nbi")), "the kernels were not cached"
    second = _run(cache, tmp_path / "b")
    assert NOTICE not in second.stderr + second.stdout
    # --quiet prints nothing, compiled or not
    quiet = _run(tmp_path / "empty-cache", tmp_path / "c", "--quiet")
    assert quiet.stderr == "" and quiet.stdout == ""


def test_kernels_cached_after_compile() -> None:
    compile_kernels()
    assert kernels_cached()
    assert compile_kernels() < 1.0  # already done: nothing to compile or load
    assert NOTICE in compile_notice() and str(COMPILE_SECONDS) in compile_notice()


_SIGNATURES_CHECK = """
import swarmcov
from swarmcov.navigation import _kernels as K
config = swarmcov.apply_overrides(swarmcov.load_scenario("scenario1"), ["iterations=2"])
swarmcov.run(config, seed=3)
nav = swarmcov.navigation.HRVONavigator(radius=0.05, v_max=1.0, dt=0.1, domain=(0, 2, 0, 2))
p = [[0.5, 0.5], [0.7, 0.5], [1.5, 1.5]]
nav.step_reference(p, [[0, 0]] * 3, [[1, 0], [-1, 0], [0, 1]])
compiled = [k for k in K._SIGNATURES if k.signatures]
assert K.navigate_step in compiled and K.hrvo_select in compiled
for kernel in compiled:
    declared = K.kernel_signature(kernel)
    got = [tuple(s) for s in kernel.signatures]
    assert got == [declared], (kernel.py_func.__name__, got, declared)
"""


def test_each_kernel_compiled_for_its_declared_types_only() -> None:
    """A mission and the reference step (callers passing literal constants, read-only and
    writable arrays) leave every kernel with exactly its declared signature. In a process of
    its own: a test calling a kernel directly, with other arrays, adds signatures to it in the
    process it runs in."""
    done = subprocess.run(
        [sys.executable, "-c", _SIGNATURES_CHECK], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]


def test_kernel_cached_is_false_for_unknown_types() -> None:
    compile_kernels()
    assert K.kernel_cached(K.navigate_step)
    assert not K.kernel_cached(K.navigate_step, (K._F8,))
