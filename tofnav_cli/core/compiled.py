"""numba settings shared by every compiled kernel; import ``prange`` from here.

Every package with kernels imports this module first (its ``__init__``), so that a compilation at
run time says so, once per process, on stderr: "compiling kernels (first run only)". The kernels are
cached on disk (``cache=True``, beside the sources, or numba's user cache where those are read-only)
and ``tofnav compile`` fills the cache at set-up (the Makefile's install step runs it); a cache hit
is no compilation and prints nothing.

Open3D loads a TBB older than numba accepts: left to its default order numba would try TBB first and
print a warning on every run. OpenMP comes first (libgomp1, installed by ``make``), numba's own work
queue (always present) when OpenMP is missing, TBB never in practice; a user's own
``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY`` wins. The work queue must not be entered
by two threads at once: tofnav calls the kernels from one thread per process.
Batch workers are spawned, not forked (dask.distributed's default), as a forked OpenMP runtime is unsafe.

OpenMP's threads wait passively between parallel regions (``OMP_WAIT_POLICY=PASSIVE``, unless the user
set it): by default libgomp spins a waiting thread for a while, and on two cores those spins take the
core from the chain's own thread (the Python code between kernels) and from the MCAP writer's thread.
libgomp reads the variable when it is loaded, at the first parallel kernel, after this module.
"""

from __future__ import annotations

import os
import sys

import numba
from numba.core import event

if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ and "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
prange = numba.prange
COMPILING_NOTICE = "tofnav: compiling kernels (first run only)"


class _FirstCompilation(event.Listener):
    """Says that kernels compile, at the first compilation of the process (not at cache loads)."""

    def __init__(self) -> None:
        self.said = False

    def on_start(self, event: object) -> None:
        if not self.said:
            self.said = True
            print(COMPILING_NOTICE, file=sys.stderr, flush=True)

    def on_end(self, event: object) -> None:
        pass


event.register("numba:compile", _FirstCompilation())  # type: ignore[no-untyped-call]

__all__ = ["COMPILING_NOTICE", "prange"]
