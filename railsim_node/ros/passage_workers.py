"""The worker processes that compute a played passage's groups ahead (passage_player.py).

Spawned processes (railsim_node/workers.py's LocalPool, as the command's) that end with the node:
each asks the kernel for SIGKILL when the thread that started it ends (Linux prctl
PR_SET_PDEATHSIG), so a node that stops mid-passage, or is killed, leaves no process computing a
group nobody will publish. A worker that dies breaks the pool: the unfinished groups run once more
on a fresh pool; a second death raises WorkerDiedError. Only the standard library (and
railsim_node.workers, railsim_node.errors, which import only it) is imported here: a worker loads
this module before its first group.

    with passage_pool(2, on_restart=log) as map_:
        for result in map_(run_group, tasks):   # in task order, 2 per worker in flight
            ...
"""

from __future__ import annotations

import ctypes
import os
import signal
from contextlib import contextmanager
from typing import Callable

from ..errors import RailsimError
from ..workers import LocalPool

_PR_SET_PDEATHSIG = 1


class WorkerDiedError(RailsimError, RuntimeError):
    """A worker process died again (killed, out of memory) while the same groups were rerun."""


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


def _died_again() -> WorkerDiedError:
    return WorkerDiedError("workers: a worker process died again (killed or out of memory) while rerunning the "
                           "same groups; the passage cannot go on")


@contextmanager
def passage_pool(workers: int, on_restart: Callable[[int], None]):
    """A map(fn, tasks) on `workers` spawned processes, results in task order; on_restart(n) is
    told when a worker died and n unfinished groups run again on a fresh pool. The pool is shut
    down on exit without waiting for a group still running (it dies with this thread)."""
    with LocalPool(workers, _start_worker, (os.getpid(),), on_restart=on_restart, died_again=_died_again,
                   wait_on_close=False) as pool:
        yield pool
