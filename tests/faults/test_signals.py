"""Fault injection on ``gearctl sweep``: SIGINT at several moments, kill -9 of a worker and of the parent.

Checks (issue 13.1, 13.5, 13.10): exit 130 on Ctrl-C, only finished points kept (every kept row
has the full horizon, never a truncated run), resume completes the sweep, a killed worker fails only
its point, and no worker outlives its parent. Tiny simulations (0.3 s horizon) keep it short.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gearctl.sweep import read_results

REPO = Path(__file__).resolve().parents[2]
T_END = 0.3
AXES = ["simulation.cases=1", "controller.laws=baseline", f"integrator.t_end={T_END}s",
        "integrator.dt=10us"]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    os.chmod(cache, 0o700)
    e = {**os.environ, "GEARCTL_CACHE_DIR": str(cache), "PYTHONPATH": str(REPO), "GEARCTL_QUIET": "1"}
    # compile the closed loop once, so every timed run below starts warm
    subprocess.run([sys.executable, "-m", "gearctl", "sweep", "load.torque=18", *AXES, "--executor", "serial",
                    "--out", str(tmp_path_factory.mktemp("warm")), "-q"], env=e, check=True,
                   capture_output=True, timeout=300)
    return e


def _sweep(env, out, torques, *extra, **kw):
    cmd = [sys.executable, "-m", "gearctl", "sweep", f"load.torque={torques}", *AXES, "--out", str(out), "-q",
           *extra]
    return subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _rows(out):
    try:
        return read_results(out / "results.csv")
    except (OSError, ValueError):
        return []


def _wait_rows(proc, out, n, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if len(_rows(out)) >= n:
            return True
        time.sleep(0.05)
    return len(_rows(out)) >= n


def _children(pid):
    """Direct child pids of ``pid`` that are multiprocessing workers."""
    kids = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    workers = []
    for c in kids:
        try:
            if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes():
                workers.append(c)
        except OSError:
            pass
    return workers


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _gone(pids, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def _check_kept_rows(rows):
    """Every kept row is a finished run: status ok and the full horizon of its point."""
    assert rows, "nothing was kept"
    for r in rows:
        assert r["status"] == "ok", r
        assert r["t_end_s"] == pytest.approx(r["config.integrator.t_end"], rel=1e-3), (
            f"a truncated run was kept: {r['t_end_s']} s of {r['config.integrator.t_end']} s")


def _wait_file(proc, path, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None and not path.exists():
        time.sleep(0.02)
    return path.exists()


class _StderrWatch:
    """Collects a child's stderr in a thread, to wait for the integrator's progress bar."""

    def __init__(self, proc):
        self.text = ""
        self._t = threading.Thread(target=self._read, args=(proc.stderr,), daemon=True)
        self._t.start()

    def _read(self, fh):
        while True:
            chunk = fh.read(1)
            if not chunk:
                return
            self.text += chunk

    def wait_for(self, needle, count, proc, timeout=120.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end and proc.poll() is None:
            if self.text.count(needle) >= count:
                return True
            time.sleep(0.02)
        return False


@pytest.mark.parametrize("moment", ["first_point", "second_point"])
def test_sigint_inside_the_integrator_keeps_finished_points_and_resumes(env, tmp_path, moment):
    """SIGINT while RK4 runs (its progress bar is on screen) in a serial sweep: the truncated run
    is never kept (the integrator raises errors.Interrupted), exit 130, and a rerun resumes."""
    out = tmp_path / "S"
    # the long point must outlast two refreshes of its progress bar on a fast machine (it is
    # interrupted; the resume runs it whole): 8 s at 1 us, 2-3 s of integration
    horizons = "8s,0.3s" if moment == "first_point" else "0.3s,8s"
    axes = [a for a in AXES if not a.startswith("integrator.t_end")] + [f"integrator.t_end={horizons}"]
    cmd = [sys.executable, "-m", "gearctl", "sweep", "load.torque=18", *axes, "--executor", "serial",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, env={**env, "GEARCTL_QUIET": "0"}, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watch = _StderrWatch(proc)
    try:
        if moment == "second_point":
            assert _wait_rows(proc, out, 1)
        # the bar of the long point's integrator: RK4 is running
        bar = "simulate baseline"
        assert watch.wait_for(bar, watch.text.count(bar) + 2, proc), watch.text[-500:]
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    time.sleep(0.2)
    err = watch.text
    assert proc.returncode == 130, (err[-800:], _rows(out))
    last = err.strip().splitlines()[-1].split("\r")[-1]
    assert "Traceback" not in err and last.startswith("error: interrupted"), last
    kept = _rows(out)
    assert len(kept) == (0 if moment == "first_point" else 1), kept
    if kept:
        _check_kept_rows(kept)
        assert kept[0]["integrator.t_end"] == pytest.approx(0.3)
    resumed = subprocess.run([*cmd, "-q", "--json"], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f'"skipped_points": {len(kept)}' in resumed.stdout
    rows = _rows(out)
    assert sorted(r["integrator.t_end"] for r in rows) == [0.3, 8.0]
    _check_kept_rows(rows)


def test_sigint_process_sweep_exits_130_and_leaves_no_worker(env, tmp_path):
    out = tmp_path / "P"
    proc = _sweep(env, out, "18,19,20,21,22,23", "--executor", "processes", "--workers", "2")
    try:
        assert _wait_rows(proc, out, 1)
        workers = _children(proc.pid)
        assert workers, "no worker processes found"
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the workers get it too
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    _check_kept_rows(_rows(out))
    assert len(_rows(out)) < 6
    assert _gone(workers), "a worker outlived the interrupted sweep"


def test_kill_9_of_a_worker_fails_one_point_and_of_the_parent_leaves_no_worker(env, tmp_path):
    out = tmp_path / "K"
    proc = _sweep(env, out, "18,19,20", "--executor", "processes", "--workers", "2")
    try:
        end = time.monotonic() + 60
        while not _children(proc.pid) and time.monotonic() < end:
            time.sleep(0.05)
        victim = _children(proc.pid)[0]
        os.kill(victim, signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err  # one failed point, the sweep went on
    rows = _rows(out)
    assert sorted(r["load.torque"] for r in rows) == [18.0, 19.0, 20.0]
    failed = [r for r in rows if r["status"] != "ok"]
    assert len(failed) == 1 and "WorkerDied" in failed[0]["error"], failed
    _check_kept_rows([r for r in rows if r["status"] == "ok"])
    # kill -9 of the parent: its workers exit too (no orphans blocked forever)
    out2 = tmp_path / "K2"
    proc = _sweep(env, out2, "30,31,32,33", "--executor", "processes", "--workers", "2")
    try:
        end = time.monotonic() + 60
        while len(_children(proc.pid)) < 2 and time.monotonic() < end:
            time.sleep(0.05)
        workers = _children(proc.pid)
        assert workers
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _gone(workers), "workers outlived their killed parent"
