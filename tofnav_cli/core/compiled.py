"""numba settings shared by every parallel kernel; import ``prange`` from here.

Open3D loads a TBB older than numba accepts: left to its default order numba would try TBB first and
print a warning on every run. OpenMP comes first, numba's own work queue (always present) when OpenMP is missing.
Worker processes are spawned, not forked (``cli/process.py``), as a forked OpenMP runtime is unsafe.
"""

from __future__ import annotations

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]  # type: ignore[attr-defined]  # tbb never reached
prange = numba.prange

__all__ = ["prange"]
