"""The worker processes that compute a played passage's groups ahead (passage_player.py).

Spawned processes (as commands/workers.py's) that end with the node: each asks the kernel
for SIGKILL when the thread that started it ends (Linux prctl PR_SET_PDEATHSIG), so a node that
stops mid-passage, or is killed, leaves no process computing a group nobody will publish. Only
the standard library is imported here: a worker loads this module before its first group.

    with passage_pool(2) as map_:
        for result in map_(run_group, tasks):   # in task order, 2 per worker in flight
            ...
"""

from __future__ import annotations

import ctypes
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from collections import deque
from contextlib import contextmanager
from multiprocessing import get_context
from typing import Callable, Iterable, Iterator

IN_FLIGHT_PER_WORKER = 2  # results that come back early do not pile up in memory
_PR_SET_PDEATHSIG = 1


def _start_worker(parent_pid: int) -> None:
    """A worker leaves SIGINT (a terminal's, sent to the whole process group) to the node, and
    dies with the thread that started it; if the node ended while the worker was starting (before
    the kernel could be asked), it ends at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    except (OSError, AttributeError):  # not Linux: the worker ends when its task queue closes
        pass
    if os.getppid() != parent_pid:
        os._exit(0)


@contextmanager
def passage_pool(workers: int):
    """A map(fn, tasks) on `workers` spawned processes, results in task order; the pool is shut
    down on exit without waiting for a group still running (it dies with this thread)."""
    # spawn: workers start clean (no copied numba/ROS state of this process)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_start_worker,
                               initargs=(os.getpid(),))

    def map_(fn: Callable, tasks: Iterable) -> Iterator:
        todo, flight = iter(tasks), deque()
        while True:
            while len(flight) < workers * IN_FLIGHT_PER_WORKER and (task := next(todo, None)) is not None:
                flight.append(pool.submit(fn, task))
            if not flight:
                return
            yield flight.popleft().result()

    try:
        yield map_
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
