"""Parameter sweeps: axis parsing, tidy results, failures recorded, resume, processes and Dask."""

from __future__ import annotations

import importlib.util
import time

import numpy as np
import pytest

import gearctl
from gearctl import sweep as sw
from gearctl.cli import main
from gearctl.config import RunConfig
from gearctl.errors import InputError


def test_parse_grid_list_range_and_random():
    a = sw.parse_axis("load.torque=18:22:5")
    assert a.key == "load.torque" and [float(v) for v in a.values] == [18.0, 19.0, 20.0, 21.0, 22.0]
    b = sw.parse_axis("integrator.t_end=0.5s:2s:4")
    assert b.values[0] == "0.5s" and b.values[-1] == "2.0s"
    c = sw.parse_axis("controller.laws=pinion,gear")
    assert c.values == ("pinion", "gear")
    d = sw.parse_axis("pair=table-4.2-case-1..10")
    assert d.values == tuple(f"table-4.2-case-{i}" for i in range(1, 11))
    e = sw.parse_axis("controller.stiffness_scale~normal(1,0.05)")
    assert isinstance(e, sw.RandomAxis) and (e.a, e.b) == (1.0, 0.05)
    for bad in ("load.torque", "load.torque=1:2:x", "load.torque=1mm:2N*m:3", "x~uniform(2,1)",
                "x~normal(1,-1)", "load.torque=3:1:0", "k=a,,b"):
        with pytest.raises(InputError):
            sw.parse_axis(bad)


def test_points_are_validated_up_front():
    with pytest.raises(InputError, match=r"load\.torqe"):
        sw.sweep_points(RunConfig(), [sw.parse_axis("load.torqe=1,2")])
    with pytest.raises(InputError, match=r"controller\.kp"):
        sw.sweep_points(RunConfig(), [sw.parse_axis("controller.kp=1,-2")])
    pts = sw.sweep_points(RunConfig(), [sw.parse_axis("load.torque=18,20"),
                                        sw.parse_axis("controller.kp~uniform(20,60)")], samples=3, seed=1)
    assert len(pts) == 6
    kps = [cfg.controller.kp for _, cfg in pts]
    assert all(20 <= k <= 60 for k in kps) and len(set(kps)) == 6
    again = sw.sweep_points(RunConfig(), [sw.parse_axis("load.torque=18,20"),
                                          sw.parse_axis("controller.kp~uniform(20,60)")], samples=3, seed=1)
    assert [c.controller.kp for _, c in again] == kps  # seeded


def test_geometry_sweep_serial_tidy_table_and_resume(tmp_path):
    axes = ["pair=table-4.2-case-1..4", "material.youngs_modulus=190:210:2"]
    res = sw.run_sweep(RunConfig(), axes, metric="geometry", out_dir=tmp_path)
    assert res.computed == 8 and res.skipped == 0 and res.n_failed == 0
    rows = sw.read_results(tmp_path / "results.csv")
    assert len(rows) == 8
    for row in rows:
        # the config of every row is in the table, and the metric matches an independent evaluation
        assert row["config.pair.case"] == row["pair.case"]
        assert row["material.youngs_modulus"] == pytest.approx(row["config.material.youngs_modulus"])
        ref = gearctl.get_case(row["pair.case"]).contact_ratio
        assert row["contact_ratio"] == pytest.approx(ref, rel=1e-12)
    masses = {r["pair.case"]: r["pinion_mass_kg"] for r in rows}
    assert masses["table-4.2-case-1"] == pytest.approx(gearctl.get_case("table-4.2-case-1").pinion.mass)
    # widening one axis resumes: only the new points run
    res2 = sw.run_sweep(RunConfig(), ["pair=table-4.2-case-1..4", "material.youngs_modulus=190:210:3"],
                        metric="geometry", out_dir=tmp_path)
    assert res2.skipped == 8 and res2.computed == 4
    assert len(sw.read_results(tmp_path / "results.csv")) == 12
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_failed_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    # 5 teeth passes the schema but is not a valid gear: the worker fails, the others go on
    res = sw.run_sweep(RunConfig(), ["pair.teeth=23,5,30"], metric="geometry", out_dir=tmp_path)
    status = {r["pair.teeth"]: r["status"] for r in res.rows}
    assert status == {23: "ok", 5: "error", 30: "ok"}
    bad = next(r for r in res.rows if r["pair.teeth"] == 5)
    assert "InputError" in bad["error"] and "[pair]" in bad["error"]
    assert res.n_failed == 1
    # resuming skips everything (failures included) unless asked to retry them
    resumed = sw.run_sweep(RunConfig(), ["pair.teeth=23,5,30"], metric="geometry", out_dir=tmp_path)
    assert resumed.computed == 0
    again = sw.run_sweep(RunConfig(), ["pair.teeth=23,5,30"], metric="geometry", out_dir=tmp_path,
                         retry_failed=True)
    assert again.computed == 1 and again.skipped == 2


def test_interrupted_sweep_keeps_finished_points_and_resumes(tmp_path, monkeypatch):
    calls = []

    def flaky(cfg):
        calls.append(cfg.load.torque)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return [{"torque_twice_N_m": 2 * cfg.load.torque}]

    monkeypatch.setitem(sw.METRICS, "flaky", flaky)
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(RunConfig(), ["load.torque=1,2,3,4"], metric="flaky", out_dir=tmp_path)
    rows = sw.read_results(tmp_path / "results.csv")
    assert [r["load.torque"] for r in rows] == [1.0, 2.0]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    res = sw.run_sweep(RunConfig(), ["load.torque=1,2,3,4"], metric="flaky", out_dir=tmp_path)
    assert res.skipped == 2 and res.computed == 2
    assert [r["torque_twice_N_m"] for r in res.rows] == [2.0, 4.0, 6.0, 8.0]


def _comparable(rows):
    drop = {"point_wall_time_s", "warnings"}
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


@pytest.fixture(scope="module")
def serial_stiffness_rows():
    axes = ["pair=table-4.2-case-1..4", "controller.stiffness_scale=0.9,1.1"]
    base = RunConfig().quick()
    return axes, base, sw.run_sweep(base, axes, metric="stiffness").rows


def test_process_pool_equals_serial(serial_stiffness_rows, tmp_path):
    axes, base, serial = serial_stiffness_rows
    ex, close = sw.make_executor("processes", workers=2)
    try:
        rows = sw.run_sweep(base, axes, metric="stiffness", executor=ex, out_dir=tmp_path).rows
    finally:
        close()
    assert _comparable(rows) == _comparable(serial)
    k = [r["k_mean_N_per_m"] for r in rows if r["model"] == "energy"]
    assert all(np.isfinite(k))


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed missing")
def test_dask_local_cluster_equals_local_run(serial_stiffness_rows, tmp_path):
    from distributed import LocalCluster

    axes, base, serial = serial_stiffness_rows
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        ex, close = sw.make_executor("dask", scheduler=cluster.scheduler_address, timeout=10)
        try:
            rows = sw.run_sweep(base, axes, metric="stiffness", executor=ex, out_dir=tmp_path).rows
        finally:
            close()
    assert _comparable(rows) == _comparable(serial)


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed missing")
def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    t0 = time.perf_counter()
    status = main(["sweep", "load.torque=18,20", "--executor", "dask", "--scheduler",
                   "tcp://127.0.0.1:9", "--connect-timeout", "1", "--out", str(tmp_path / "o"), "-q"])
    elapsed = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert status == 2 and "cannot reach the Dask scheduler" in err
    assert elapsed < 15  # a clear error within seconds, not a hang
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed missing")
def test_a_server_that_is_not_dask_fails_fast(tmp_path, capsys):
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()
    port = server.getsockname()[1]
    try:
        t0 = time.perf_counter()
        status = main(["sweep", "load.torque=18,20", "--metric", "geometry", "--executor", "dask",
                       "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "1",
                       "--out", str(tmp_path / "o"), "-q"])
        elapsed = time.perf_counter() - t0
    finally:
        server.close()
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert "Dask" in err
    assert elapsed < 15  # the silent server must not stall the sweep for minutes
    assert not (tmp_path / "o").exists()


def test_cli_sweep_geometry(tmp_path, capsys):
    status = main(["sweep", "pair=table-4.2-case-1..3", "--metric", "geometry", "--executor", "serial",
                   "--out", str(tmp_path), "--json", "-q"])
    assert status == 0
    out = capsys.readouterr().out
    assert '"points": 3' in out
    assert len(sw.read_results(tmp_path / "results.csv")) == 3


def test_cli_sweep_bad_axis_exit_2(tmp_path, capsys):
    assert main(["sweep", "load.torque=1:2:zz", "--out", str(tmp_path / "x"), "-q"]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_simulation_sweep_matches_direct_simulation(tmp_path):
    """The real closed-loop simulation as the point function, at a tiny horizon."""
    from gearctl.config import apply_overrides
    from gearctl.pipeline import simulate_case

    base = apply_overrides(RunConfig().quick(), {"integrator.t_end": "0.05s", "simulation.cases": "1",
                                                 "controller.laws": "pinion,gear"})
    res = sw.run_sweep(base, ["controller.stiffness_scale=0.95,1.05"], metric="simulate", out_dir=tmp_path)
    assert res.n_failed == 0 and len(res.rows) == 4
    assert {(r["controller.stiffness_scale"], r["controller"]) for r in res.rows} == {
        (s, law) for s in (0.95, 1.05) for law in ("pinion", "gear")}
    row = next(r for r in res.rows if r["controller"] == "gear" and r["controller.stiffness_scale"] == 1.05)
    direct = simulate_case(apply_overrides(base, {"controller.stiffness_scale": 1.05}), 1, "gear").summary()
    for key in ("final_pinion_speed_rad_per_s", "peak_input_torque_N_m", "pinion_tracking_error_max_rad"):
        assert row[key] == pytest.approx(direct[key], rel=1e-12)
    # a wrong stiffness scale changes the answer: the metric really depends on the swept key
    other = next(r for r in res.rows if r["controller"] == "gear" and r["controller.stiffness_scale"] == 0.95)
    assert other["peak_input_torque_N_m"] != row["peak_input_torque_N_m"]
    assert len(sw.read_results(tmp_path / "results.csv")) == 4


def test_parquet_table_matches_csv_when_pyarrow_is_present(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    sw.run_sweep(RunConfig(), ["pair.teeth=23,5,30"], metric="geometry", out_dir=tmp_path)
    table = pq.read_table(tmp_path / "results.parquet")
    rows = sw.read_results(tmp_path / "results.csv")
    assert table.num_rows == len(rows)
    assert table.column("status").to_pylist() == [r["status"] for r in rows]
    assert table.column("contact_ratio").to_pylist() == [r["contact_ratio"] for r in rows]


# --------------------------------------------------------------------------- reliability (issue 13)


def test_a_second_sweep_into_the_same_directory_merges(tmp_path, capsys):
    """Issue 13.2: a different sweep of the same metric adds its rows; another metric is refused."""
    sw.run_sweep(RunConfig(), ["load.torque=18,19,20"], metric="geometry", out_dir=tmp_path)
    res = sw.run_sweep(RunConfig(), ["load.torque=21"], metric="geometry", out_dir=tmp_path)
    assert res.computed == 1 and len(res.rows) == 1
    rows = sw.read_results(tmp_path / "results.csv")
    assert sorted(r["load.torque"] for r in rows) == [18.0, 19.0, 20.0, 21.0]
    import json

    record = json.loads((tmp_path / "sweep.json").read_text())
    assert record["metric"] == "geometry" and len(record["sweeps"]) == 2
    # repeating the first sweep resumes all of it and keeps the fourth row
    again = sw.run_sweep(RunConfig(), ["load.torque=18,19,20"], metric="geometry", out_dir=tmp_path)
    assert again.skipped == 3 and again.computed == 0
    assert len(sw.read_results(tmp_path / "results.csv")) == 4
    with pytest.raises(InputError, match="holds a 'geometry' sweep"):
        sw.run_sweep(RunConfig(), ["load.torque=21"], metric="stiffness", out_dir=tmp_path)
    assert main(["sweep", "load.torque=21", "--metric", "stiffness", "--executor", "serial",
                 "--out", str(tmp_path), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert len(sw.read_results(tmp_path / "results.csv")) == 4  # nothing lost


@pytest.mark.parametrize("damage", ["latin1", "no_point_hash", "empty_hash_cell", "short_row", "nul"])
def test_damaged_results_csv_is_moved_aside_and_recomputed(tmp_path, damage):
    """Issue 13.18: a damaged table is never a traceback; it is kept aside and the points recomputed."""
    sw.run_sweep(RunConfig(), ["load.torque=18,19"], metric="geometry", out_dir=tmp_path)
    path = tmp_path / "results.csv"
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    if damage == "latin1":
        path.write_bytes(text.encode("utf-8") + "caf\xe9\n".encode("latin-1"))
    elif damage == "no_point_hash":
        path.write_text(text.replace("point_hash", "pont_hash", 1))
    elif damage == "empty_hash_cell":
        h = sw.read_results(path)[0]["point_hash"]
        path.write_text(text.replace(h, "", 1))
    elif damage == "short_row":
        path.write_text("\n".join([lines[0], lines[1], lines[2][:20]]) + "\n")
    else:
        path.write_bytes(text.encode() + b"\x00\x00\n")
    with pytest.warns(RuntimeWarning, match="damaged"):
        res = sw.run_sweep(RunConfig(), ["load.torque=18,19"], metric="geometry", out_dir=tmp_path)
    assert res.computed == 2 and res.n_failed == 0
    aside = list(tmp_path.glob("results.csv.damaged-*"))
    assert len(aside) == 1 and aside[0].read_bytes() != path.read_bytes()
    assert len(sw.read_results(path)) == 2


def test_point_hashes_are_text_and_carry_the_version(tmp_path, monkeypatch):
    """Issue 13.18: a hash of digits with a leading zero still matches; a new version recomputes."""
    monkeypatch.setattr(sw, "point_hash", lambda cfg, metric: "0389068099185861")
    sw.run_sweep(RunConfig(), ["load.torque=18"], metric="geometry", out_dir=tmp_path)
    row = sw.read_results(tmp_path / "results.csv")[0]
    assert row["point_hash"] == "0389068099185861"
    assert sw.run_sweep(RunConfig(), ["load.torque=18"], metric="geometry", out_dir=tmp_path).skipped == 1
    monkeypatch.undo()
    h1 = sw.point_hash(RunConfig(), "geometry")
    monkeypatch.setattr(gearctl, "__version__", "99.0")
    assert sw.point_hash(RunConfig(), "geometry") != h1


@pytest.mark.parametrize("spec", ["load.torque=1:2:100000000", "pair=case-1..1000000",
                                  "load.torque~uniform(-1e308,1e308)", "load.torque~normal(0,1e307)",
                                  "load.torque=1e400:2:3", "load.torque=nan:2:3"])
def test_absurd_axes_are_refused(spec):
    with pytest.raises(InputError, match="sweep axis"):
        sw.parse_axis(spec)


def test_sizes_samples_and_seed_are_bounded():
    axes = [sw.parse_axis("load.torque~uniform(18,20)")]
    for samples, seed, what in ((100_000_000, 0, "samples"), (3, -1, "seed"), (3, 2**40, "seed"),
                                (3, 10**400, "seed")):
        with pytest.raises(InputError, match=what):
            sw.sweep_points(RunConfig(), axes, samples=samples, seed=seed)
    grid = [sw.parse_axis("load.torque=1:2:1000"), sw.parse_axis("controller.kp=1:2:1000")]
    with pytest.raises(InputError, match="1000000 points"):
        sw.sweep_points(RunConfig(), grid)


@pytest.mark.parametrize("argv, what", [
    (["--seed", "-1", "--samples", "3"], "--seed"), (["--samples", "100000000"], "--samples"),
    (["--out", ""], "--out"), (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9",
                                "--connect-timeout", "nan"], "--connect-timeout"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "inf"],
     "--connect-timeout"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "-1"],
     "--connect-timeout"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--worker-timeout", "0"],
     "--worker-timeout")])
def test_cli_refuses_bad_sweep_options_in_one_line(tmp_path, capsys, monkeypatch, argv, what):
    monkeypatch.chdir(tmp_path)
    try:
        status = main(["sweep", "load.torque~uniform(18,20)", "--metric", "geometry", "-q", *argv])
    except SystemExit as exc:  # refused by the argument parser
        status = exc.code
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert what in err
    assert list(tmp_path.iterdir()) == []  # nothing written (an empty --out is not the cwd)


def test_dead_worker_fails_only_its_point(tmp_path, monkeypatch):
    """Issue 13.5: kill -9 of one worker records that point as failed; the pool goes on."""
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).parent / "faults"))
    import _fault_workers as fw

    res = sw.run_sweep(RunConfig(), ["load.torque=1,2,3,4,5"], metric=fw.metric_kill_at_torque_3,
                       executor=sw.LocalProcesses(2), out_dir=tmp_path)
    status = {r["load.torque"]: r["status"] for r in res.rows}
    assert status == {1.0: "ok", 2.0: "ok", 3.0: "error", 4.0: "ok", 5.0: "ok"}
    bad = next(r for r in res.rows if r["load.torque"] == 3.0)
    assert "WorkerDied" in bad["error"] and "SIGKILL" in bad["error"]
    assert [r["torque_twice_N_m"] for r in res.rows if r["status"] == "ok"] == [2.0, 4.0, 8.0, 10.0]
    # the failed point is retried on request (and dies again, alone)
    again = sw.run_sweep(RunConfig(), ["load.torque=1,2,3,4,5"], metric=fw.metric_kill_at_torque_3,
                         executor=sw.LocalProcesses(2), out_dir=tmp_path, retry_failed=True)
    assert again.computed == 1 and again.skipped == 4


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed missing")
def test_dask_scheduler_without_workers_gives_up(tmp_path, monkeypatch, capsys):
    """Issue 13.9: no worker for longer than worker_timeout -> one error, with a 'waiting' line first."""
    from distributed import LocalCluster

    from gearctl.errors import SolverError

    monkeypatch.setenv("GEARCTL_QUIET", "0")
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        ex, close = sw.make_executor("dask", scheduler=cluster.scheduler_address, timeout=10)
        try:
            with pytest.raises(SolverError, match="no worker for 1 s"):
                sw.run_sweep(RunConfig(), ["load.torque=18,19"], metric="geometry", executor=ex,
                             out_dir=tmp_path, worker_timeout=1.0)
        finally:
            close()
    assert "waiting for workers" in capsys.readouterr().err
    assert sw.read_results(tmp_path / "results.csv") == []


def test_batched_executor_gives_the_rows_of_the_serial_one(tmp_path, capsys, monkeypatch):
    """Four points (load x stiffness scale, one structure) batched in one compiled call: the same
    metric rows as the serial executor (tests/sim/test_batch.py: a diverging run fails alone)."""
    from gearctl.config import RunConfig, apply_overrides
    from gearctl.sweep import make_executor, run_sweep

    base = apply_overrides(RunConfig(), {"integrator.t_end": "0.02s", "integrator.dt": "1e-5s",
                                         "integrator.method": "rk4",
                                         "integrator.output_rate": "2kHz", "simulation.cases": "1",
                                         "controller.laws": "pinion", "stiffness.plant": "energy"})
    axes = ["controller.stiffness_scale=0.95,1.05", "load.torque=18,22"]
    tables = {}
    for kind in ("serial", "batched"):
        ex, close = make_executor(kind, workers=2)
        try:
            tables[kind] = run_sweep(base, axes, executor=ex, out_dir=tmp_path / kind)
        finally:
            close()
    key = "gear_speed_ripple_p2p_rad_per_s"
    assert tables["batched"].n_failed == 0 and len(tables["batched"].rows) == 4
    assert [r[key] for r in tables["batched"].rows] == [r[key] for r in tables["serial"].rows]
    assert len({r[key] for r in tables["batched"].rows}) == 4  # four different runs
    # the default integrator (adaptive) is not batched: the points run one by one, and it says so
    auto = apply_overrides(base, {"integrator.method": "auto"})
    monkeypatch.setenv("GEARCTL_QUIET", "0")
    ex, close = make_executor("batched", workers=1)
    try:
        one = run_sweep(auto, ["load.torque=18"], executor=ex, out_dir=tmp_path / "auto")
    finally:
        close()
    assert one.n_failed == 0 and len(one.rows) == 1
    assert "batches RK4 scenarios only; 1 point(s)" in capsys.readouterr().err
    with pytest.raises(InputError, match="'simulate' metric only"):
        run_sweep(base, axes, metric="stiffness", executor=sw.Batched(), out_dir=tmp_path / "stiff")
    assert not (tmp_path / "stiff").exists()  # refused before anything is written
