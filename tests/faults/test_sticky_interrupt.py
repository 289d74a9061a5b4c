"""A Ctrl-C that lands in a destructor is dropped by Python ("Exception ignored in ..."); inside
gearctl it is recorded and re-raised at the next checkpoint (gearctl._interrupt)."""

from __future__ import annotations

import os
import signal

import pytest

from gearctl._interrupt import pending, raise_if_pending, sticky_sigint


class _SwallowsCtrlC:
    """Sends SIGINT to this process from its destructor: the handler runs inside ``__del__``."""

    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10_000):  # the handler runs between these bytecodes, inside __del__
            pass


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_an_interrupt_a_destructor_swallowed_is_recorded_and_raised_again():
    before = signal.getsignal(signal.SIGINT)
    assert before is signal.default_int_handler
    with sticky_sigint():
        _SwallowsCtrlC()  # collected at once; its KeyboardInterrupt is dropped by Python
        assert pending()  # ... but recorded
        with pytest.raises(KeyboardInterrupt):
            raise_if_pending()
    assert not pending() and signal.getsignal(signal.SIGINT) is before
    # without the context Python drops it for good: the control case of this test
    _SwallowsCtrlC()
    assert not pending()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_run_tasks_stops_at_the_next_task_after_a_swallowed_interrupt():
    from gearctl._pool import run_tasks

    ran = []

    def task(i):
        ran.append(i)
        if i == 0:
            _SwallowsCtrlC()
        return i

    with sticky_sigint(), pytest.raises(KeyboardInterrupt):
        for _ in run_tasks(task, [0, 1, 2], 1):
            pass
    assert ran == [0]  # the interrupt stopped the serial loop before task 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_the_cli_exits_130_when_a_command_swallowed_the_interrupt(monkeypatch, capsys):
    import gearctl.cli.cmd_geometry as geo
    from gearctl.cli import main

    real = geo.run

    def swallowing(args):
        _SwallowsCtrlC()
        return real(args)  # the command itself finishes

    monkeypatch.setattr(geo, "run", swallowing)  # the parser built by main() takes it
    assert main(["geometry", "--json"]) == 130
    assert "interrupted" in capsys.readouterr().err
    monkeypatch.setattr(geo, "run", real)
    assert main(["geometry", "--json"]) == 0  # nothing pending is carried over
