"""Independent, deterministic tasks in forked worker processes (the starts of a
multi-start: NLP cold starts, STPP starts).

The task function and its items are inherited by the workers through ``fork`` (they
may hold compiled models, ctypes libraries and other objects that cannot be pickled);
only the results travel back, pickled. Results come in item order, so a parallel run
returns what a serial run returns. An exception in the parent (an interrupt) terminates
the workers at once instead of waiting for their solves to end; workers ignore SIGINT
and die quietly on SIGTERM, so the parent alone reports the interrupt.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import signal
from concurrent.futures import ProcessPoolExecutor

_TASK = None  # (fn, items) of the map being run, inherited by the forked workers


#: Signals blocked while the workers are forked (:func:`map_forked`).
_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _worker_signals():
    """Workers leave SIGINT to the parent (which terminates them) and die quietly on
    SIGTERM, instead of inheriting the parent's handlers (:mod:`auvplan.interrupt`);
    then the signals blocked over the fork are let through."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)


def _call(i):
    fn, items = _TASK
    return fn(items[i])


def workers(jobs: int, n_items: int) -> int:
    """The number of processes for ``n_items`` tasks: ``jobs`` (0: one per core), at
    most one per task; 1 where ``fork`` is not available, in a daemonic process (a
    Dask or pool worker may not have children) and outside the main thread (forking a
    threaded process copies locks held by other threads)."""
    import threading

    jobs = (os.cpu_count() or 1) if jobs == 0 else jobs
    if ("fork" not in mp.get_all_start_methods() or mp.current_process().daemon
            or threading.current_thread() is not threading.main_thread()):
        return 1
    return max(1, min(jobs, n_items))


def map_forked(fn, items, jobs: int = 0) -> list:
    """``[fn(item) for item in items]``, in up to :func:`workers` forked processes.

    Parameters
    ----------
    fn : callable
        ``fn(item) -> result``; the result must be picklable.
    items : sequence
    jobs : int
        Processes (0: one per core; 1: in this process).

    Returns
    -------
    list
        The results in the order of ``items``.
    """
    global _TASK
    items = list(items)
    n = workers(jobs, len(items))
    if n <= 1:
        return [fn(item) for item in items]
    _TASK = (fn, items)
    pool = ProcessPoolExecutor(n, mp_context=mp.get_context("fork"),
                               initializer=_worker_signals)
    try:
        # a signal that arrives while a worker is forked would run the parent's handler
        # in the child before _worker_signals (a traceback from the child's fork hooks):
        # blocked over the submissions, which fork the workers, and delivered after
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        try:
            results = pool.map(_call, range(len(items)))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return list(results)
    except BaseException:
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        pool.shutdown(wait=True)
        _TASK = None
