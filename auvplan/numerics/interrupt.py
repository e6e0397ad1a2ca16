"""SIGINT and SIGTERM that cannot be swallowed.

A signal that arrives inside an Ipopt callback would raise there, and the wrapper
would turn it into a failed evaluation and carry on. So the handler also *records* the
signal: solver loops ask :func:`pending` (and stop Ipopt through its intermediate
callback) and call :func:`check` after every solve, which raises again.
"""
from __future__ import annotations

import signal
from contextlib import contextmanager

_pending: int | None = None
_deferred = 0  # > 0 inside deferred(): the handler records and does not raise


class Interrupted(BaseException):
    """SIGINT or SIGTERM was received; ``exit_code`` is 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.exit_code = 128 + signum


def _handler(signum, frame):
    global _pending
    _pending = signum
    if not _deferred:
        raise Interrupted(signum)


@contextmanager
def deferred():
    """A block in which a signal is only recorded: for native code calling back into
    Python (Ipopt), where an exception raised at an arbitrary bytecode of a callback
    cannot be caught. The solver loop polls :func:`pending` and stops; :func:`check`
    raises at the end of the block.
    """
    global _deferred
    _deferred += 1
    try:
        yield
    finally:
        _deferred -= 1
    check()


def install():
    """Install the handlers (main thread only); returns the previous ones."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}


def restore(previous):
    """Put back the handlers :func:`install` replaced, and forget a pending signal."""
    global _pending
    _pending = None
    for s, h in (previous or {}).items():
        signal.signal(s, h)


def pending() -> bool:
    """Whether a signal arrived that has not been raised yet."""
    return _pending is not None


def pending_error():
    """The :class:`Interrupted` of a pending signal, or None."""
    return None if _pending is None else Interrupted(_pending)


def check():
    """Raise :class:`Interrupted` if a signal arrived (even if it was swallowed)."""
    if _pending is not None:
        raise Interrupted(_pending)
