"""The writer's background thread: order kept, results returned, failures raised to the caller."""

import threading
import time

import pytest

from tofnav_cli.io.ordered_worker import OrderedWorker


def test_calls_run_in_the_order_submitted_on_one_other_thread() -> None:
    worker = OrderedWorker(depth=4)
    seen: list[tuple[int, str]] = []
    for i in range(50):
        worker.submit(lambda i=i: seen.append((i, threading.current_thread().name)))
    assert worker.call(lambda: len(seen)) == 50  # a call waits for everything submitted before it
    worker.close()
    assert [i for i, _ in seen] == list(range(50))
    assert {name for _, name in seen} != {threading.current_thread().name}
    assert len({name for _, name in seen}) == 1


def test_a_failure_is_raised_once_by_the_next_submit_or_drain() -> None:
    worker = OrderedWorker()
    done: list[int] = []

    def fail() -> None:
        raise OSError("disk full")

    worker.submit(fail)
    with pytest.raises(OSError, match="disk full"):
        worker.drain()
    worker.drain()  # raised once
    worker.submit(fail)
    raised = False
    for _ in range(10_000):  # a submit after the failing call has run raises its failure
        try:
            worker.submit(time.sleep, 0.001)
        except OSError:
            raised = True
            break
    assert raised
    worker.submit(done.append, 2)
    worker.drain()
    assert done == [2]
    worker.close()


def test_the_backlog_is_bounded() -> None:
    worker = OrderedWorker(depth=2)
    gate = threading.Event()
    worker.submit(gate.wait)
    worker.submit(lambda: None)
    blocked = threading.Thread(target=worker.submit, args=(lambda: None,))
    blocked.start()
    blocked.join(timeout=0.2)
    assert blocked.is_alive()  # a third pending call waits for a free slot
    gate.set()
    blocked.join(timeout=5)
    assert not blocked.is_alive()
    worker.drain()
    worker.close()
