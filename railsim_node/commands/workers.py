"""Where `railsim simulate` runs its pieces of work: in this process, on local processes
(`--workers N`, spawned) or on a Dask distributed scheduler (`--scheduler tcp://HOST:PORT`). A
sweep runs its cases here, a train passage its wheel groups.

    with ordered_map(workers=2, scheduler=None) as map_:
        for result in map_(run_group, tasks):   # results in task order
            ...

`ordered_map` keeps a bounded number of tasks in flight (2 per worker), so results that come back
faster than they are used do not pile up in memory. A local worker process that dies (killed,
out of memory) breaks its pool: the tasks not yet handed out are resubmitted once to a fresh pool
(a task that kills its worker again ends the run with one line). Dask reschedules the tasks of a
lost worker itself; when it gives up (KilledWorker) the run ends with one line.
"""

from __future__ import annotations

import os
import signal
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from multiprocessing import get_context
from typing import Callable, Iterable, Iterator

from . import CommandError
from .progress import write

IN_FLIGHT_PER_WORKER = 2
POOL_RESTARTS = 1


def default_workers() -> int:
    return os.cpu_count() or 1


def spawn_pool(workers: int, initializer: Callable | None = None) -> ProcessPoolExecutor:
    # spawn: workers start clean (no copied numba/ROS state of this process)
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=initializer)


def _ignore_interrupts() -> None:
    """A passage's worker leaves a terminal's SIGINT (sent to the whole process group) to the
    command, which stops between two groups (DeferredSignals) and shuts the pool down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def dask_client(address: str):
    """A connected distributed.Client (closed on exit), or one line naming --scheduler."""
    try:
        from distributed import Client
    except ImportError:
        raise CommandError("--scheduler: needs the 'distributed' package (pip install distributed)") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise CommandError(f"--scheduler {address}: cannot connect ({exc}); give the tcp://HOST:PORT of a "
                           f"running Dask scheduler") from None
    if client.dashboard_link:
        write(f"Dask dashboard: {client.dashboard_link}")
    try:
        yield client
    finally:
        client.close()


class _LocalMap:
    """map(fn, tasks) on a pool of spawned processes, in task order, a bounded number in flight."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = spawn_pool(workers, _ignore_interrupts)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)

    def __call__(self, fn: Callable, tasks: Iterable) -> Iterator:
        todo = iter(tasks)
        flight: deque = deque()  # (task, future), in task order
        restarts = 0
        while True:
            while len(flight) < self.workers * IN_FLIGHT_PER_WORKER:
                task = next(todo, _END)
                if task is _END:
                    break
                flight.append((task, self.pool.submit(fn, task)))
            if not flight:
                return
            task, future = flight[0]
            try:
                result = future.result()
            except BrokenProcessPool:
                if restarts >= POOL_RESTARTS:
                    raise CommandError("--workers: a worker process died again (killed or out of memory) "
                                       "while running the same work; nothing was completed") from None
                restarts += 1
                write(f"--workers: a worker process died; rerunning {len(flight)} unfinished task(s) "
                      f"on a fresh pool")
                self.pool.shutdown(wait=True, cancel_futures=True)
                self.pool = spawn_pool(self.workers, _ignore_interrupts)
                flight = deque((t, self.pool.submit(fn, t)) for t, _ in flight)
                continue
            flight.popleft()
            yield result


_END = object()


def _dask_map(client, ahead: int) -> Callable:
    def map_(fn: Callable, tasks: Iterable) -> Iterator:
        from distributed import KilledWorker
        todo = iter(tasks)
        flight: deque = deque()
        while True:
            while len(flight) < ahead:
                task = next(todo, _END)
                if task is _END:
                    break
                flight.append(client.submit(fn, task, pure=False))
            if not flight:
                return
            try:
                result = flight[0].result()
            except KilledWorker as exc:
                raise CommandError(f"--scheduler: the Dask workers died running a task ({exc}); "
                                   f"nothing was completed") from None
            flight.popleft()
            yield result
    return map_


@contextmanager
def ordered_map(workers: int, scheduler: str | None = None, tasks: int | None = None):
    """A map(fn, tasks) giving results in task order: the builtin map for one worker, else local
    processes (at most `tasks` of them), or the Dask scheduler at `scheduler`."""
    if scheduler:
        with dask_client(scheduler) as client:
            n = sum(client.nthreads().values()) or 1
            yield _dask_map(client, n * IN_FLIGHT_PER_WORKER)
        return
    n = min(workers, tasks) if tasks is not None else workers
    if n <= 1:
        yield map
        return
    local = _LocalMap(n)
    try:
        yield local
    finally:
        local.close()
