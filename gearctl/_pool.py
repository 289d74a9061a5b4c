"""A process pool that survives a dead worker and never outlives its parent.

:func:`run_tasks` runs ``fn(task)`` for every task on ``workers`` spawned processes and yields
``(index, ok, result_or_exception)`` as tasks finish (issue 13.5, 13.10):

- each worker runs one task at a time, so a worker that dies (kill -9, segfault, out of memory)
  fails only the task it was running (a :class:`WorkerDied` in the tuple); a new worker replaces
  it and the other tasks go on;
- workers ignore SIGINT (Ctrl-C in a terminal reaches the whole process group; only the parent
  decides) and die with their parent: ``PR_SET_PDEATHSIG`` (Linux, via ctypes) sends them SIGKILL
  when the parent dies, and a watchdog thread exits them when their parent pid changes (every
  POSIX system);
- Ctrl-C in the parent stops the pool: the tasks that had already finished are yielded, the
  workers are terminated, and :class:`KeyboardInterrupt` is raised.

``workers == 1`` runs the tasks in this process, in order (an exception of ``fn`` is yielded as a
failure; Ctrl-C propagates after the finished tasks were yielded).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import wait as mp_wait
from typing import Any

from gearctl._interrupt import raise_if_pending
from gearctl.errors import SolverError

__all__ = ["WorkerDied", "caused_by_interrupt", "run_tasks"]

#: seconds between two checks of the parent pid by a worker's watchdog
WATCHDOG_PERIOD = 0.5
_PR_SET_PDEATHSIG = 1


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is, or was caused by, Ctrl-C.

    Ctrl-C that lands inside a C extension (CasADi's SWIG wrappers) can surface as
    ``SystemError: <function ...> returned a result with an exception set`` with the
    ``KeyboardInterrupt`` as its cause: that is an interrupt, not a failure of the task.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


class WorkerDied(SolverError):
    """The worker process running a task died (killed, crashed) before returning a result."""


class TaskFailed(SolverError):
    """A task raised an exception that could not be sent back from its worker as it was."""


def _die_with_parent(parent_pid: int) -> None:
    """Make this process exit when ``parent_pid`` is no longer its parent."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watchdog() -> None:
        while True:
            time.sleep(WATCHDOG_PERIOD)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watchdog, name="gearctl-parent-watchdog", daemon=True).start()


def _worker_main(conn: Any, fn: Callable[[Any], Any], parent_pid: int, quiet: bool) -> None:
    """Loop of one worker: receive (index, task), send (index, ok, value); None ends it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent_pid)
    if quiet:
        os.environ["GEARCTL_QUIET"] = "1"
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, task = msg
        try:
            reply = (index, True, fn(task))
        except BaseException as exc:
            reply = (index, False, exc)
        try:
            conn.send(reply)
        except Exception as exc:  # the result or the exception does not pickle
            conn.send((index, False, TaskFailed(f"{type(reply[2]).__name__}: {reply[2]} "
                                                f"(could not be returned from the worker: {exc})")))


def _signal_name(code: int | None) -> str:
    if code is None:
        return "exit status unknown"
    if code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


class _Worker:
    def __init__(self, ctx: Any, fn: Callable[[Any], Any], quiet: bool):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, fn, os.getpid(), quiet),
                                daemon=True, name="gearctl-worker")
        self.proc.start()
        child.close()
        self.task: int | None = None

    def stop(self, wait: float = 1.0) -> None:
        with contextlib.suppress(Exception):
            if self.proc.is_alive():
                self.proc.terminate()
            self.proc.join(wait)
            if self.proc.is_alive():
                self.proc.kill()
                self.proc.join(wait)
        with contextlib.suppress(Exception):
            self.conn.close()


def _serial(fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[tuple[int, bool, Any]]:
    for i, task in enumerate(tasks):
        raise_if_pending()  # a Ctrl-C a destructor swallowed (gearctl._interrupt)
        try:
            value = fn(task)
        except KeyboardInterrupt:  # Ctrl-C (errors.Interrupted too): it stops, never fails
            raise
        except Exception as exc:
            if caused_by_interrupt(exc):
                raise KeyboardInterrupt from exc
            yield i, False, exc
        else:
            yield i, True, value


def _parallel(fn: Callable[[Any], Any], tasks: Sequence[Any], workers: int,
              quiet: bool) -> Iterator[tuple[int, bool, Any]]:
    ctx = multiprocessing.get_context("spawn")
    pending: deque[int] = deque(range(len(tasks)))
    pool: list[_Worker] = []
    done = 0
    total = len(tasks)

    def assign(w: _Worker) -> None:
        while pending:
            i = pending.popleft()
            try:
                w.conn.send((i, tasks[i]))
            except (BrokenPipeError, EOFError, OSError):
                pending.appendleft(i)  # the worker is gone; its sentinel will say so
                return
            except Exception as exc:  # the task does not pickle: fail it, try the next
                finished.append((i, False, TaskFailed(f"task {i} cannot be sent to a worker: {exc}")))
                continue
            w.task = i
            return

    finished: deque[tuple[int, bool, Any]] = deque()
    try:
        for _ in range(min(workers, total)):
            w = _Worker(ctx, fn, quiet)
            pool.append(w)
            assign(w)
        while done < total:
            while finished:
                done += 1
                yield finished.popleft()
            if done >= total:
                break
            try:
                raise_if_pending()  # a Ctrl-C a destructor swallowed (gearctl._interrupt)
                ready = mp_wait([w.conn for w in pool] + [w.proc.sentinel for w in pool], timeout=1.0)
            except KeyboardInterrupt:
                # keep what has already arrived, then stop
                for w in pool:
                    with contextlib.suppress(Exception):
                        while w.task is not None and w.conn.poll():
                            idx, ok, value = w.conn.recv()
                            w.task = None
                            finished.append((idx, ok, value))
                while finished:
                    yield finished.popleft()
                raise
            for w in list(pool):
                got = False
                if w.conn in ready or w.proc.sentinel in ready:
                    with contextlib.suppress(EOFError, OSError):
                        if w.conn.poll():
                            try:
                                idx, ok, value = w.conn.recv()
                            except (EOFError, OSError):
                                raise
                            except Exception as exc:  # a result that does not unpickle here
                                idx, ok, value = w.task, False, TaskFailed(
                                    f"result of task {w.task} could not be read: {exc}")
                            w.task = None
                            finished.append((idx, ok, value))
                            got = True
                if not got and (w.proc.sentinel in ready or not w.proc.is_alive()):
                    w.proc.join(0.5)
                    if w.task is not None:
                        finished.append((w.task, False, WorkerDied(
                            f"the worker running task {w.task} died ({_signal_name(w.proc.exitcode)})")))
                        w.task = None
                    w.stop(0.1)
                    pool.remove(w)
                    if pending or any(x.task is not None for x in pool):
                        nw = _Worker(ctx, fn, quiet)
                        pool.append(nw)
                        assign(nw)
                    continue
                if w.task is None and pending:
                    assign(w)
            if not pool and pending:  # every worker died and none could be started
                nw = _Worker(ctx, fn, quiet)
                pool.append(nw)
                assign(nw)
        while finished:
            yield finished.popleft()
    finally:
        for w in pool:
            with contextlib.suppress(Exception):
                if w.task is None:
                    w.conn.send(None)
        deadline = time.monotonic() + 0.5
        for w in pool:
            if w.task is None:
                w.proc.join(max(0.0, deadline - time.monotonic()))
            w.stop(0.5)


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], workers: int, desc: str = "",
              *, quiet: bool | None = None) -> Iterator[tuple[int, bool, Any]]:
    """Run ``fn(task)`` for every task and yield ``(index, ok, value)`` as tasks finish.

    Parameters
    ----------
    fn : callable
        Top-level (picklable) function of one argument; with ``workers > 1`` it runs in spawned
        processes, so it and the tasks must pickle.
    tasks : sequence
        The arguments, one per call.
    workers : int
        Worker processes (>= 1); 1 runs in this process, in order.
    desc : str
        Progress-bar label (no bar when empty or silenced).
    quiet : bool, optional
        Silence the progress bars inside the workers (default: True with ``workers > 1``, so bars
        of many processes never interleave; the parent's bar counts the tasks).

    Yields
    ------
    tuple of (int, bool, object)
        Task index, whether it succeeded, and its return value or the exception it raised (a
        :class:`WorkerDied` when its worker died).

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C in the parent, after the tasks that had finished were yielded.
    """
    workers = int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1 (got {workers})")
    tasks = list(tasks)
    if workers == 1 or not tasks:
        gen = _serial(fn, tasks)
    else:
        gen = _parallel(fn, tasks, workers, True if quiet is None else quiet)
    if desc:
        from gearctl._progress import progress

        gen = progress(gen, total=len(tasks), desc=desc)
    yield from gen
