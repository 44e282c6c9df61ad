"""One background thread that runs submitted calls in the order given, with a bounded backlog.

The MCAP writer compresses each full chunk (lz4 by default, zstd or none on request). The compressor,
the CRC and the file write release the GIL, so on a thread of their own they run while the caller goes
on with the next frame; the bound keeps memory flat when the caller is faster than the disk.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar, TypeVarTuple

T = TypeVar("T")
Ts = TypeVarTuple("Ts")


class OrderedWorker:
    """Runs calls one at a time, first in first out, on one thread; a failure is raised to the caller.

    ``submit`` returns at once (it waits only while ``depth`` calls are pending); ``call`` waits for
    its result; ``drain`` waits for everything submitted. The first exception of a submitted call is
    raised by the next ``submit``, ``call`` or ``drain``.
    """

    def __init__(self, depth: int = 64, name: str = "tofnav-worker") -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._slots = threading.BoundedSemaphore(depth)
        self._pending: deque[Future[object]] = deque()

    def _release(self, _: Future[object]) -> None:
        self._slots.release()

    def _raise_failures(self, wait: bool = False) -> None:
        while self._pending and (wait or self._pending[0].done()):
            error = self._pending.popleft().exception()
            if error is not None:
                raise error

    def submit(self, fn: Callable[[*Ts], object], *args: *Ts) -> None:
        self._raise_failures()
        self._slots.acquire()
        future = self._pool.submit(fn, *args)
        future.add_done_callback(self._release)
        self._pending.append(future)

    def call(self, fn: Callable[[*Ts], T], *args: *Ts) -> T:
        self.drain()
        return self._pool.submit(fn, *args).result()

    def drain(self) -> None:
        self._raise_failures(wait=True)

    def close(self, cancel: bool = False) -> None:
        """Stop the thread after the call in progress; ``cancel`` drops the calls not yet started."""
        self._pool.shutdown(wait=True, cancel_futures=cancel)
        self._pending.clear()
