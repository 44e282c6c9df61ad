"""numba settings shared by every parallel kernel; import ``prange`` from here.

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

import numba

if "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ and "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
prange = numba.prange

__all__ = ["prange"]
