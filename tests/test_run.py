"""``gearctl run``: the typed pipeline on a tiny quick config, its files, summary, failures.

The quick runs here are layout checks (short horizons): they test what is written and how
statuses are recorded, not the numbers; the verdict matrix and interrupts have their own modules
under tests/run/.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import sys

import pytest

from gearctl.cli import main
from gearctl.config import RunConfig, apply_overrides, load_config_text
from gearctl.run import pipeline, stages
from gearctl.run.results import ROW_STATUSES, RunResults, SimulationRow, StageRecord

TINY = ('[simulation]\ncases = [1]\nbetter_design = false\n'
        '[controller]\nlaws = ["baseline", "gear"]\n')
MATRIX_KEYS = {"plant_model", "damping_ratio", "stiffness_scale", "controller", "status",
               "gear_speed_ripple_p2p_rad_per_s", "gear_speed_error_steady_mean_rad_per_s", "tracks"}


@pytest.fixture
def fast_report(monkeypatch):
    """A one-line report page (tests of the pipeline skip the report's figures)."""
    def write(results, out_dir):
        path = out_dir / "report.html"
        path.write_text("<html>" + " ".join(f"{n}:{r.status}" for n, r in results.stages.items()))
        return path

    monkeypatch.setattr(pipeline, "write_report", write)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny-run")
    cfg = d / "tiny.toml"
    cfg.write_text(TINY)
    out = d / "out"
    buf = io.StringIO()
    rendered = []

    def report(results, out_dir):  # the report's own tests render it; here: what it is given
        rendered.append(results)
        path = out_dir / "report.html"
        path.write_text("<html></html>")
        return path

    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(buf):
        mp.setattr(pipeline, "write_report", report)
        status = main(["run", str(cfg), "--quick", "--out", str(out), "--quiet", "--json"])
    return status, out, json.loads(buf.getvalue()), rendered


def test_every_stage_ok_and_typed(tiny_run):
    status, out, printed, rendered = tiny_run
    assert status == 0, printed["stages"]
    summary = json.loads((out / "summary.json").read_text())
    assert {n: s["status"] for n, s in summary["stages"].items()} == {
        n: "ok" for n in ("geometry", "stiffness", "harmonics", "normal_form", "design", "simulation",
                          "verdict", "stability", "report")}
    assert printed["config_hash"] == summary["config_hash"]
    assert summary["quick"] is True and "layout check" in summary["quick_note"]
    assert all(summary["timings_s"][n] >= 0 for n in summary["stages"])
    for rel in summary["files"]:
        assert (out / rel).is_file(), rel
    assert (out / "report.html").is_file()
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    (results,) = rendered  # the report renders the typed results
    assert isinstance(results, RunResults) and results.quick
    assert results.simulation.rows[0].result is not None and results.verdict.cells
    assert results.geometry.pair.pinion.teeth == 23 and "energy" in results.stiffness.curves


def test_summary_is_reproducible_metadata(tiny_run):
    _, out, _, _ = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    import gearctl

    v = summary["versions"]
    assert v["gearctl"] == gearctl.__version__
    assert v["python"] == ".".join(map(str, sys.version_info[:3]))
    import numpy

    assert v["numpy"] == numpy.__version__
    cfg = load_config_text(TINY).quick()
    assert summary["config_hash"] == pipeline.config_hash(cfg)
    assert re.fullmatch(r"[0-9a-f]{64}", summary["config_hash"])


def test_config_hash_follows_the_values_not_the_source():
    a = load_config_text(TINY, source="a.toml")
    b = load_config_text(TINY, source="b.toml")
    assert pipeline.config_hash(a) == pipeline.config_hash(b)
    c = apply_overrides(a, {"load.torque": "21N*m"})
    assert pipeline.config_hash(c) != pipeline.config_hash(a)


def test_rows_carry_status_tracking_and_metrics(tiny_run):
    _, out, _, _ = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["headline"]["rows"]
    assert [(r["case"], r["controller"]) for r in rows] == [(1, "baseline"), (1, "gear")]
    for r in rows:
        assert r["status"] in ROW_STATUSES
        # the whole quick horizon was simulated, not a part of it
        assert r["t_end_s"] == pytest.approx(RunConfig().quick().integrator.t_end)
        assert math.isfinite(r["gear_speed_ripple_p2p_rad_per_s"])
    assert summary["headline"]["quick"] is True
    assert "layout check" in summary["headline"]["verdict"][0]
    with open(out / "headline.csv", newline="") as fh:
        csv_rows = list(csv.DictReader(fh))
    assert [r["controller"] for r in csv_rows] == ["baseline", "gear"]
    assert float(csv_rows[0]["gear_speed_ripple_p2p_rad_per_s"]) == rows[0]["gear_speed_ripple_p2p_rad_per_s"]
    import numpy as np

    with np.load(out / "simulation" / "case1_gear.npz") as npz:
        assert npz["t"][-1] == pytest.approx(1.5, rel=1e-3)
    # the rows' files are written while the other rows run (a background thread): every row
    # names its file, the file is complete, and nothing half-written is left
    for r in rows:
        assert r["file"] == f"simulation/case1_{r['controller']}.npz"
        with np.load(out / r["file"]) as npz:
            assert json.loads(str(npz["summary_json"]))["t_end_s"] == pytest.approx(r["t_end_s"])
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_verdict_matrix_rows_in_summary(tiny_run):
    _, out, _, _ = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    rows = summary["verdict_matrix"]
    assert rows and all(MATRIX_KEYS <= set(r) for r in rows)
    models = {r["plant_model"] for r in rows}
    assert {"energy", "iso6336"} <= models  # computed for every plant model (FE when shipped)
    assert {r["controller"] for r in rows} == {"baseline", "gear"}
    for r in rows:
        assert r["status"] in ROW_STATUSES
        assert r["tracks"] in ("yes", "no", "unknown")
        if r["status"] != "ok":
            assert r["tracks"] == "no" and r["gear_speed_ripple_p2p_rad_per_s"] is None
    assert summary["verdict"]["quick"] is True
    assert summary["verdict"]["headline"].startswith("Quick mode (a layout check, not a result)")


def test_fe_auto_is_a_property_of_the_package_not_of_the_cache(monkeypatch, default_pair):
    from gearctl.stiffness import fe

    seen = set()
    for cached in (True, False):
        monkeypatch.setattr(fe, "is_cached", lambda *a, _c=cached, **k: _c)
        seen.add(stages.fe_decision("auto", default_pair))
    assert len(seen) == 1  # the cache state changes nothing
    assert stages.fe_decision("yes", default_pair)[0] is True
    assert stages.fe_decision("no", default_pair)[0] is False
    for shipped in (True, False):
        monkeypatch.setattr(stages, "fe_is_shipped", lambda pair, _s=shipped: _s)
        assert stages.fe_decision("auto", default_pair)[0] is shipped


def test_failed_stage_recorded_with_its_type_and_the_rest_kept(tmp_path, capsys, monkeypatch,
                                                               fast_report):
    import gearctl.stiffness as stiffness
    from gearctl.errors import SolverError

    real = stiffness.mesh_stiffness

    def flaky(pair, model="energy", *args, **kwargs):
        if model == "energy":
            raise SolverError("the energy integral did not converge")
        return real(pair, model, *args, **kwargs)

    monkeypatch.setattr(stiffness, "mesh_stiffness", flaky)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[stiffness]\nplant = "energy"\nmodels = ["iso6336"]\n')
    out = tmp_path / "out"
    status = main(["run", str(cfg), "--quick", "--out", str(out), "--quiet",
                   "--only", "geometry,stiffness,simulation"])
    assert status == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"]["stiffness"]["status"] == "ok"
    assert summary["stiffness"]["failed"] == {"energy": "SolverError: the energy integral did not converge"}
    sim = summary["stages"]["simulation"]
    assert sim["status"] == "failed" and sim["error_type"] == "GearctlError"
    assert "plant stiffness model 'energy'" in sim["message"] and "did not converge" in sim["message"]
    assert summary["stages"]["verdict"]["status"] == "not requested"
    assert (out / "stiffness_iso6336.csv").is_file() and (out / "geometry.json").is_file()
    printed = capsys.readouterr().out
    assert "report written to" in printed and "stage simulation: failed" in printed


def test_skipped_stage_names_what_it_needs(tmp_path, fast_report):
    cfg = load_config_text("").quick()
    out = tmp_path / "out"
    results = pipeline.run_pipeline(cfg, out, stages=("stiffness",))
    assert results.stages["stiffness"].status == "skipped"
    assert "geometry" in results.stages["stiffness"].message
    assert isinstance(results, RunResults) and results.stiffness is None


def test_report_failure_says_not_written_and_removes_the_old_report(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.html").write_text("<html>an old report</html>")
    (out / "summary.json").write_text("{}")

    def broken(results, out_dir):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pipeline, "write_report", broken)
    assert main(["run", "--out", str(out), "--quiet", "--only", "geometry"]) == 1
    printed = capsys.readouterr().out
    assert "report NOT written (OSError: [Errno 28] No space left on device)" in printed
    assert "report written to" not in printed
    assert not (out / "report.html").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stages"]["report"]["status"] == "failed"
    assert summary["stages"]["geometry"]["status"] == "ok"


def test_ctrl_c_while_writing_the_report_exits_130(tmp_path, monkeypatch, capsys):
    def interrupted(results, out_dir):
        (out_dir / "report.html").write_text("<html>half")
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "write_report", interrupted)
    out = tmp_path / "out"
    assert main(["run", "--out", str(out), "--quiet", "--only", "geometry"]) == 130
    assert "report NOT written" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["stages"]["report"]["status"] == "interrupted"
    assert not (out / "report.html").exists()


def test_headline_ranks_only_laws_that_track():
    ok = {"gear_tracking_error_steady_mean_rad": 1e-4, "gear_speed_error_steady_mean_rad_per_s": 1e-3}
    off = {"gear_tracking_error_steady_mean_rad": 0.5, "gear_speed_error_steady_mean_rad_per_s": 1e-3}
    key = "gear_speed_ripple_p2p_rad_per_s"
    rows = [SimulationRow(1, "baseline", "baseline", metrics={**off, key: 0.01}),
            SimulationRow(1, "gear", "gear", metrics={**ok, key: 0.03}),
            SimulationRow(1, "pinion", "pinion", status="diverged", diagnosis="diverged at t = 2.6 s"),
            SimulationRow(2, "gear", "gear", metrics={**off, key: 0.03})]
    best, verdict = stages.headline(rows, (1, 2))
    assert best == {1: "gear"}  # the smoother baseline does not track: not ranked
    assert "'gear'" in verdict[0] and "baseline: does not track" in verdict[0]
    assert "pinion: diverged" in verdict[0]
    assert verdict[1].startswith("Case 2: no law tracks")
    # the default run's case 1: the gear law with the recommended gains 1.0 % behind the gear law
    near = [SimulationRow(1, "gear", "gear", metrics={**ok, key: 0.02412}),
            SimulationRow(1, "gear, K 1.5e+06", "gear", metrics={**ok, key: 0.02436}),
            SimulationRow(1, "baseline", "baseline", metrics={**ok, key: 0.02970})]
    best, verdict = stages.headline(near, (1,))
    assert best == {1: "gear"}
    assert "'gear, K 1.5e+06' within 2% of it: a tie" in verdict[0] and "'baseline' within" not in verdict[0]


def test_step_checked_against_the_fastest_internal_mode():
    lam = 3.0e5  # |lambda| [1/s]: RK4 needs dt <= 1.5 / lam = 5e-6 s
    assert stages.stable_step(1e-5, lam, quick=True)[0] == pytest.approx(5e-6)
    dt, note = stages.stable_step(1e-5, lam, quick=False)
    assert dt == 1e-5 and "exceeds" in note
    assert stages.stable_step(1e-6, lam, quick=False) == (1e-6, "")


def test_stage_record_summary_has_no_result():
    rec = StageRecord("x", "X", status="failed", error_type="ValueError", message="bad", result=object())
    assert "result" not in rec.summary() and rec.summary()["error_type"] == "ValueError"


def test_warm_rerun_loads_data_not_pickles(tmp_path, monkeypatch, fast_report):
    monkeypatch.setenv("GEARCTL_CACHE_DIR", str(tmp_path / "cache"))
    cfg = tmp_path / "small.toml"
    cfg.write_text('[simulation]\ncases = [2]\nbetter_design = false\n[controller]\nlaws = ["baseline"]\n')
    rows = []
    for i in range(2):
        out = tmp_path / f"out{i}"
        assert main(["run", str(cfg), "--quick", "--out", str(out), "--quiet",
                     "--only", "geometry,stiffness,simulation"]) == 0
        rows.append(json.loads((out / "summary.json").read_text())["headline"]["rows"][0])
    assert rows[0]["from_cache"] is False and rows[1]["from_cache"] is True
    for key in ("gear_speed_ripple_p2p_rad_per_s", "peak_input_torque_N_m", "te_steady_p2p_rad"):
        assert rows[1][key] == rows[0][key]
    import numpy as np

    with np.load(tmp_path / "out0" / "simulation" / "case2_baseline.npz") as a, \
            np.load(tmp_path / "out1" / "simulation" / "case2_baseline.npz") as b:
        np.testing.assert_array_equal(a["omega2"], b["omega2"])  # the cached signals, exactly
    entries = [p for p in (tmp_path / "cache").rglob("*") if p.is_file() and "run-simulation" in str(p)]
    assert entries
    for p in entries:
        assert not p.name.endswith((".pickle", ".pkl")) and not p.read_bytes().startswith(b"\x80")
    # a changed setting is a different key: computed again
    cfg.write_text('[simulation]\ncases = [2]\nbetter_design = false\n[controller]\nlaws = ["baseline"]\n'
                   '[load]\namplitude = "0.5N*m"\n')
    out = tmp_path / "out2"
    assert main(["run", str(cfg), "--quick", "--out", str(out), "--quiet",
                 "--only", "geometry,stiffness,simulation"]) == 0
    row = json.loads((out / "summary.json").read_text())["headline"]["rows"][0]
    assert row["from_cache"] is False
    assert row["gear_speed_ripple_p2p_rad_per_s"] != rows[0]["gear_speed_ripple_p2p_rad_per_s"]


def test_invalid_geometry_in_config_exits_2_before_writing(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[pair]\nteeth = 5\n")
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: bad.toml: [pair]")
    assert not out.exists()


@pytest.mark.parametrize("argv", [["--only", "geometry,bogus"], ["--only", ""], ["--out", ""]])
def test_bad_flags_exit_2(tmp_path, capsys, argv):
    out = ["--out", str(tmp_path / "o")] if "--out" not in argv else []
    assert main(["run", *out, *argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert not (tmp_path / "o").exists()
