"""Where `railsim simulate` runs its pieces of work: in this process, on local processes
(`--workers N`, spawned) or on a Dask distributed scheduler (`--scheduler tcp://HOST:PORT`). A
sweep runs its cases here, a train passage its wheel groups.

    with ordered_map(workers=2, scheduler=None) as map_:
        for result in map_(run_group, tasks):   # results in task order
            ...

`ordered_map` keeps a bounded number of tasks in flight (2 per worker; the loop is
railsim_node/workers.py's, shared with the node), so results that come back faster than they are
used do not pile up in memory. A local worker process that dies (killed, out of memory) breaks
its pool: the tasks not yet handed out are resubmitted once to a fresh pool (a task that kills its
worker again ends the run with one line). Dask reschedules the tasks of a lost worker itself; when
it gives up (KilledWorker) the run ends with one line.
"""

from __future__ import annotations

import os
import signal
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

from ..workers import IN_FLIGHT_PER_WORKER, LocalPool, in_order
from . import CommandError
from .progress import write


def default_workers() -> int:
    return os.cpu_count() or 1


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


def _local_map(workers: int) -> LocalPool:
    """The command's pool: a dead worker's tasks rerun once (said on stdout), then one line."""
    def died_again() -> CommandError:
        return CommandError("--workers: a worker process died again (killed or out of memory) while running the "
                            "same work; nothing was completed")

    return LocalPool(workers, _ignore_interrupts,
                     on_restart=lambda n: write(f"--workers: a worker process died; rerunning {n} unfinished "
                                                f"task(s) on a fresh pool"),
                     died_again=died_again)


def _dask_map(client, ahead: int) -> Callable:
    def on_error(exc: BaseException, _pending: int) -> None:
        from distributed import KilledWorker
        if isinstance(exc, KilledWorker):
            raise CommandError(f"--scheduler: the Dask workers died running a task ({exc}); "
                               f"nothing was completed") from None
        raise exc

    def map_(fn: Callable, tasks: Iterable) -> Iterator:
        return in_order(lambda task: client.submit(fn, task, pure=False), tasks, ahead, on_error)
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
    with _local_map(n) as local:
        yield local
