"""Independent, deterministic tasks in forked worker processes (the starts of a
multi-start: NLP cold starts, STPP starts): all at once (:func:`map_forked`) or one at
a time as a scheduler releases them (:class:`ForkedPool`).

The task function and its items are inherited by the workers through ``fork`` (they
may hold compiled models, ctypes libraries and other objects that cannot be pickled);
only the results travel back, pickled. Results come in item order, so a parallel run
returns what a serial run returns. An exception in the parent (an interrupt) terminates
the workers at once instead of waiting for their solves to end; workers ignore SIGINT
and die quietly on SIGTERM, so the parent alone reports the interrupt. A worker never
outlives its parent, however the parent ends (``kill -9``, the OOM killer, a batch
scheduler's time limit): on Linux the kernel kills it with the parent
(``prctl(PR_SET_PDEATHSIG)``), elsewhere a watch thread ends it within a second
(:func:`_die_with_parent`).

Every process pool of the package is this one (NLP cold starts, STPP starts, sweep
missions, robustness samples). Its tasks run with BLAS on one thread
(:func:`single_threaded_blas`): the processes are the parallelism, and the tasks'
matrices are small (12 x 12 to a few hundred), where BLAS threads only contend.
"""
from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager

_TASK = None  # the task function of the pool being run, inherited by the forked workers


#: Signals blocked while the workers are forked (:func:`_forking`).
_SIGNALS = {signal.SIGINT, signal.SIGTERM}


#: prctl(2) option: the signal the kernel sends this process when its parent dies.
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int):
    """End this worker when ``parent`` (the process that forked it) dies.

    On Linux the kernel sends SIGKILL at the parent's death (``PR_SET_PDEATHSIG``; the
    pool forks from the main thread, whose end is the process's). A parent that died
    before the call is seen by the parent id having changed. Elsewhere a daemon thread
    polls the parent id twice a second.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            _watch_parent(parent)
    else:
        _watch_parent(parent)
    if os.getppid() != parent:
        os._exit(1)


def _watch_parent(parent: int):
    def watch():
        while os.getppid() == parent:
            threading.Event().wait(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="auvplan-parent-watch", daemon=True).start()


def single_threaded_blas():
    """numpy's and SciPy's BLAS on one thread while the returned context is open (or,
    not used as a context, from now on in this process): ``threadpoolctl``'s limits.

    Workers that each run OpenBLAS's own threads oversubscribe the cores: the small
    dense products of the exact Hessian then run several times slower
    (docs/performance.md, "BLAS threads").
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _worker_start(parent: int):
    """A worker's first act: die with the parent (:func:`_die_with_parent`); leave
    SIGINT to the parent (which terminates it) and die quietly on SIGTERM, instead of
    inheriting the parent's handlers (:mod:`auvplan.numerics.interrupt`); BLAS on one thread
    (:func:`single_threaded_blas`); then let through the signals blocked over the
    fork.
    """
    _die_with_parent(parent)
    single_threaded_blas()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


@contextmanager
def _forking():
    """The block in which the pool forks its workers.

    SIGINT and SIGTERM are blocked in this thread, so a forked child starts with them
    blocked and takes them only after :func:`_worker_start` (the parent's handler
    run in a child printed a traceback from its fork hooks). Blocking one thread is
    not enough for the parent: the kernel may hand the signal to another thread
    (OpenBLAS's, say), and Python then runs the handler in the main thread all the
    same, where :class:`~auvplan.numerics.interrupt.Interrupted` raised between a fork and the
    pool's record of the child left that worker running after the parent had exited
    (seen in CI: a SIGINT test whose worker kept the test's stderr pipe open). So the
    handler only records the signal here (:func:`auvplan.numerics.interrupt.deferred`), and it is
    raised at the end of the block, when every forked worker is known to the pool.
    """
    from auvplan.numerics import interrupt

    with interrupt.deferred():
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def workers(jobs: int, n_items: int) -> int:
    """The number of processes for ``n_items`` tasks: ``jobs`` (0: one per core), at
    most one per task; 1 where ``fork`` is not available, in a daemonic process (a
    Dask or pool worker may not have children) and outside the main thread (forking a
    threaded process copies locks held by other threads).
    """
    jobs = (os.cpu_count() or 1) if jobs == 0 else jobs
    if ("fork" not in mp.get_all_start_methods() or mp.current_process().daemon
            or threading.current_thread() is not threading.main_thread()):
        return 1
    return max(1, min(jobs, n_items))


def map_forked(fn, items, jobs: int = 0) -> list:
    """``[fn(item) for item in items]``, in up to :func:`workers` forked processes
    (a :class:`ForkedPool` given every item at once).

    Parameters
    ----------
    fn : callable
        ``fn(item) -> result``; the result must be picklable.
    items : sequence
        Inherited by the workers with ``fn`` (only their indices are pickled).
    jobs : int
        Processes (0: one per core; 1: in this process).

    Returns
    -------
    list
        The results in the order of ``items``.
    """
    items = list(items)
    with ForkedPool(lambda i: fn(items[i]), jobs, len(items)) as pool:
        futures = [pool.submit(i) for i in range(len(items))]
        return [future.result() for future in futures]


def _call_item(item):
    return _TASK(item)


class ForkedPool:
    """Tasks submitted one at a time to forked workers, for a scheduler that decides
    what runs next (the STPP starts of a sweep over p,
    :func:`auvplan.methods.stpp.method.solve_series`).

    ``fn`` is inherited by the workers through ``fork``; each item is pickled to a
    worker, so items must be small and picklable. With one worker (:func:`workers`),
    :meth:`submit` runs the task at once in this process and returns a finished
    future. Leaving the block with an exception (an interrupt) terminates the workers
    at once instead of waiting for their tasks.

    Parameters
    ----------
    fn : callable
        ``fn(item) -> result``; the result must be picklable.
    jobs : int
        Processes (0: one per core; 1: in this process).
    n_items : int
        How many tasks there will be at most (no more workers than that).
    """

    def __init__(self, fn, jobs: int, n_items: int):
        self.fn = fn
        self.size = workers(jobs, n_items)
        self._pool = None

    def __enter__(self):
        global _TASK
        if self.size > 1:
            _TASK = self.fn
            self._pool = ProcessPoolExecutor(self.size, mp_context=mp.get_context("fork"),
                                             initializer=_worker_start,
                                             initargs=(os.getpid(),))
        return self

    def submit(self, item) -> Future:
        """Run ``fn(item)`` (in a worker when there are several)."""
        if self._pool is None:  # an error is raised here, as by a serial loop
            future = Future()
            with single_threaded_blas():
                future.set_result(self.fn(item))
            return future
        with _forking():  # a submission may fork the workers
            return self._pool.submit(_call_item, item)

    def __exit__(self, kind, value, tb):
        global _TASK
        if self._pool is None:
            return False
        try:
            if kind is not None:  # an interrupt or an error: the workers stop at once
                for proc in list(getattr(self._pool, "_processes", {}).values()):
                    proc.terminate()
                self._pool.shutdown(wait=False, cancel_futures=True)
        finally:
            self._pool.shutdown(wait=True)
            self._pool = None
            _TASK = None
        return False


class Scheduler:
    """A work queue on a :class:`ForkedPool`: items run in the order of their keys, and
    items may be added while others run (the STPP starts of a series over p, whose
    continuation starts are known only once the plan of p - 1 is,
    :class:`auvplan.methods.stpp.method.StppMethod`).

    Parameters
    ----------
    pool : ForkedPool
        An entered pool.
    """

    def __init__(self, pool: ForkedPool):
        self.pool = pool
        self._queue: list = []      # (key, item, tag), sorted by key
        self._running: dict = {}    # future -> tag

    def put(self, key, item, tag) -> None:
        """Queue ``item`` (given to the pool's function) under a sortable ``key``;
        ``tag`` comes back with its result.
        """
        self._queue.append((key, item, tag))
        self._queue.sort(key=lambda q: q[0])

    def finished(self) -> list:
        """Start the queued items of lowest key on the free workers, wait until at
        least one running item is done, and give back ``[(tag, result), ...]`` of those
        done.
        """
        while self._queue and len(self._running) < self.pool.size:
            _, item, tag = self._queue.pop(0)
            self._running[self.pool.submit(item)] = tag
        done, _ = wait(list(self._running), return_when=FIRST_COMPLETED)
        return [(self._running.pop(future), future.result()) for future in done]
