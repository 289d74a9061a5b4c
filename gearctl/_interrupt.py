"""Ctrl-C that cannot be lost.

Python prints a :class:`KeyboardInterrupt` raised while a destructor (``__del__``) or a weakref
callback runs as "Exception ignored in ..." and drops it: the program runs on as if Ctrl-C had
never been pressed. Measured in a process sweep: the SIGINT landed in ``pyarrow``'s
``ParquetWriter.__del__`` during the results table's write, and the sweep computed every
remaining point and exited 0 (``tests/faults/test_signals.py``).

Inside :func:`sticky_sigint` (the CLI wraps every command in it) the SIGINT handler records the
interrupt before it raises; :func:`raise_if_pending` re-raises it at the long loops' checkpoints
(:func:`gearctl._pool.run_tasks` between tasks and before each wait, a sweep after each table
write), so an interrupt that a destructor swallowed stops the work at the next checkpoint, and
the CLI exits 130 even if the command finished.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["pending", "raise_if_pending", "sticky_sigint"]

_PENDING = False


def _handler(signum: int, frame: object) -> None:
    global _PENDING
    _PENDING = True
    raise KeyboardInterrupt


def pending() -> bool:
    """Whether a Ctrl-C arrived inside :func:`sticky_sigint` (delivered or swallowed)."""
    return _PENDING


def raise_if_pending() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C arrived inside :func:`sticky_sigint`."""
    if _PENDING:
        raise KeyboardInterrupt


@contextlib.contextmanager
def sticky_sigint() -> Iterator[None]:
    """Record every SIGINT while the block runs (see the module docstring).

    Only in the main thread and only over Python's own handler (a handler someone else installed,
    or SIGINT ignored, is left alone). The previous handler is restored on exit and the record
    cleared.
    """
    global _PENDING
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    _PENDING = False
    previous = signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _PENDING = False
