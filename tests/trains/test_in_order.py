"""railsim_node/workers.py: the one ordered, bounded, in-flight loop under the command's local
processes and Dask and the node's passage workers, and its local pool's policy for a dead worker.
The loop is driven with futures the test completes itself (out of order, failing); the pool with
real spawned processes whose task ends the process."""

import os
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import pytest

from railsim_node.workers import LocalPool, in_order


def _never(exc, pending):
    raise exc


def test_results_come_in_task_order_with_at_most_in_flight_submitted_and_not_taken():
    submitted: list[tuple[int, Future]] = []

    class Lazy(Future):
        """Completes every pending future, the newest first, when a result is asked for."""

        def result(self, timeout=None):
            for task, f in reversed(submitted):
                if not f.done():
                    f.set_result(task * 10)
            return super().result(timeout)

    def submit(task):
        submitted.append((task, Lazy()))
        return submitted[-1][1]

    seen = []
    for result in in_order(submit, range(10), 3, _never):
        seen.append(result)
        assert len(submitted) - len(seen) <= 2  # 3 in flight while the oldest was awaited
    assert seen == [t * 10 for t in range(10)]
    assert [t for t, _ in submitted] == list(range(10))


def test_an_error_goes_to_the_policy_in_order_and_pending_tasks_are_resubmitted():
    outcomes = {1: [10], 2: [ValueError("broken"), 20], 3: [30, 30]}
    submitted = []

    def submit(task):
        submitted.append(task)
        f: Future = Future()
        out = outcomes[task].pop(0)
        f.set_exception(out) if isinstance(out, BaseException) else f.set_result(out)
        return f

    told = []
    assert list(in_order(submit, [1, 2, 3], 2, lambda exc, n: told.append((str(exc), n)))) == [10, 20, 30]
    assert told == [("broken", 2)]  # tasks 2 and 3 were in flight: both submitted again
    assert submitted == [1, 2, 3, 2, 3]


def test_a_policy_that_raises_ends_the_map_and_a_failing_submit_reaches_it():
    def submit(task):
        if task == 2:
            raise BrokenProcessPool("gone")
        f: Future = Future()
        f.set_result(task)
        return f

    def policy(exc, n):
        assert isinstance(exc, BrokenProcessPool)
        raise RuntimeError("no more")

    results = in_order(submit, [1, 2, 3], 4, policy)
    assert next(results) == 1
    with pytest.raises(RuntimeError, match="no more"):
        next(results)


def test_a_local_pool_reruns_a_dead_workers_tasks_once_then_raises_its_error():
    """os._exit as the task: the worker process ends (as one killed does) every time it runs."""
    restarts = []
    with LocalPool(1, on_restart=restarts.append, died_again=lambda: RuntimeError("died again")) as pool:
        with pytest.raises(RuntimeError, match="died again"):
            list(pool(os._exit, [3]))
        assert restarts == [1]
        assert list(pool(abs, [-1, -2, 3])) == [1, 2, 3]  # the fresh pool works; a new map may restart again
