"""Results of pieces of work run elsewhere, in task order with a bounded number in flight: the one
loop under `railsim simulate`'s local processes and Dask (commands/workers.py) and the node's
passage workers (ros/passage_workers.py).

    results = in_order(submit, tasks, in_flight=4, on_error=policy)   # submit(task) -> a future

At most `in_flight` tasks are submitted and not yet taken, so results that come back faster than
they are used do not pile up in memory. `LocalPool` is that loop on spawned local processes with
one policy for a worker that dies: the unfinished tasks run again, once, on a fresh pool.

Only the standard library is imported here: a node's passage worker loads this module (through
its initializer, in ros/passage_workers.py) before its first group.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Callable, Iterable, Iterator

IN_FLIGHT_PER_WORKER = 2
POOL_RESTARTS = 1  # a pool broken by a dead worker is replaced this often per map, then the map fails

_END = object()


def spawn_pool(workers: int, initializer: Callable | None = None, initargs: tuple = ()) -> ProcessPoolExecutor:
    # spawn: workers start clean (no copied numba/ROS state of this process)
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=initializer,
                               initargs=initargs)


def in_order(submit: Callable[[object], Future], tasks: Iterable, in_flight: int,
             on_error: Callable[[BaseException, int], None]) -> Iterator:
    """The results of `submit(task)` for every task, in task order, at most `in_flight` pending.

    When the oldest pending result raises `exc`, `on_error(exc, pending)` decides: it raises (the
    map ends with that) or returns, and then every pending task is submitted again."""
    todo = iter(tasks)
    flight: deque = deque()  # (task, future), in task order
    while True:
        while len(flight) < in_flight and (task := next(todo, _END)) is not _END:
            flight.append((task, _submitted(submit, task)))
        if not flight:
            return
        try:
            result = flight[0][1].result()
        except Exception as exc:  # noqa: BLE001  (the policy decides; it re-raises what it does not handle)
            on_error(exc, len(flight))
            flight = deque((t, _submitted(submit, t)) for t, _ in flight)
            continue
        flight.popleft()
        yield result


def _submitted(submit: Callable[[object], Future], task) -> Future:
    """submit(task), or a future holding what it raised (a pool that broke since the last
    result): the error then comes out, in order, where the policy sees it."""
    try:
        return submit(task)
    except Exception as exc:  # noqa: BLE001
        failed: Future = Future()
        failed.set_exception(exc)
        return failed


class LocalPool:
    """map(fn, tasks) on `workers` spawned processes, in task order, IN_FLIGHT_PER_WORKER each.

    A worker process that dies (killed, out of memory) breaks the pool: `on_restart(n)` is told,
    the n unfinished tasks are submitted to a fresh pool, and if a worker dies again in the same
    map, `died_again()` (an exception) is raised. Any other error of a task is raised as it is.
    `close` shuts the pool down, waiting for running tasks unless `wait_on_close` is false."""

    def __init__(self, workers: int, initializer: Callable | None = None, initargs: tuple = (), *,
                 on_restart: Callable[[int], None], died_again: Callable[[], BaseException],
                 wait_on_close: bool = True):
        self.workers = workers
        self._spawn = lambda: spawn_pool(workers, initializer, initargs)  # noqa: E731
        self._on_restart, self._died_again, self._wait_on_close = on_restart, died_again, wait_on_close
        self.pool = self._spawn()

    def __call__(self, fn: Callable, tasks: Iterable) -> Iterator:
        restarts = 0

        def on_error(exc: BaseException, unfinished: int) -> None:
            nonlocal restarts
            if not isinstance(exc, BrokenProcessPool):
                raise exc
            if restarts >= POOL_RESTARTS:
                raise self._died_again() from None
            restarts += 1
            self._on_restart(unfinished)
            self._replace_pool()

        return in_order(lambda task: self.pool.submit(fn, task), tasks, self.workers * IN_FLIGHT_PER_WORKER,
                        on_error)

    def _replace_pool(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)  # broken: its other workers are already ended
        self.pool = self._spawn()

    def close(self) -> None:
        self.pool.shutdown(wait=self._wait_on_close, cancel_futures=True)

    def __enter__(self) -> "LocalPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
