"""The train pipeline (gearctl.run.train) and its CLI: verdict logic, layout, Ctrl-C, bad input.

The simulations are replaced by a stub where only the bookkeeping is under test (ranking, the
headline, what an interrupt keeps); one real quick run of one law checks the files end to end.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import gearctl.run.train as tr
from gearctl.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "gearctl" / "examples"


def _cell(law, ripple, tracks=True, status="ok", zeta=0.07, scale=1.0):
    return {"law": law, "case": 1, "damping_ratio": zeta, "stiffness_scale": scale,
            "status": status, "tracks": tracks,
            "metrics": {"gear_speed_ripple_p2p_rad_per_s": ripple} if status == "ok" else {}}


def test_winners_rank_only_laws_that_track():
    cells = [_cell("baseline", 0.07), _cell("output-shaft", 0.01, tracks=False),
             _cell("intermediate", 0.1),
             _cell("baseline", 0.2, zeta=0.03), _cell("output-shaft", 0.05, zeta=0.03),
             _cell("baseline", math.nan, status="diverged", zeta=0.12),
             _cell("output-shaft", 0.3, tracks=False, zeta=0.12)]
    w = tr.train_winners(cells)
    assert w == {("file", 0.07, 1.0): "baseline", ("file", 0.03, 1.0): "output-shaft",
                 ("file", 0.12, 1.0): None}
    text = tr.train_headline(w, (0.03, 0.07, 0.12), (1.0,), "h")
    assert "No single law is smoothest" in text and "in 1 no law tracks" in text
    assert "the baseline law in 1 (zeta/scale 0.07/1)" in text
    assert "the output-shaft law in 1 (zeta/scale 0.03/1)" in text
    one = tr.train_headline({("file", 0.07, 1.0): "baseline"}, (0.07,), (1.0,), "h")
    assert one.startswith("The baseline law makes the output shaft smoothest") and "all 1" in one


def test_the_torque_limits_over_which_the_answer_holds():
    def cell(law, ripple, peak, scale=1.0, tracks=True):
        c = _cell(law, ripple, scale=scale, tracks=tracks)
        c["metrics"]["peak_input_torque_N_m"] = peak
        return c

    cells = [cell("baseline", 0.07, 16.7), cell("output-shaft", 0.01, 1e4),
             cell("intermediate", 0.05, -63.2), cell("input-shaft", 0.2, 40.0),
             cell("baseline", 0.07, 15.0, 0.9), cell("output-shaft", 0.01, 80.0, 0.9, tracks=False)]
    tr.flag_torque_limit(cells, 50.0)
    # 16.7: the largest peak of a winner; 63.2: the smallest peak of a law the limit removed that
    # tracks and is smoother than the winner (one that does not track or is rougher never counts)
    assert tr.torque_limit_range(cells) == (16.7, 63.2)
    note = tr.torque_limit_note(cells, 50.0)
    assert "holds for a torque limit from 16.7 N·m up to 63.2 N·m" in note
    # the range is what it says: just inside it the answer is the same, at its top it changes
    for limit, winner in ((16.7, "baseline"), (63.19, "baseline"), (63.2, "intermediate")):
        tr.flag_torque_limit(cells, limit)
        assert tr.train_winners(cells)[("file", 0.07, 1.0)] == winner, limit
    tr.flag_torque_limit(cells[:1] + cells[3:4], 50.0)
    assert tr.torque_limit_range(cells[:1] + cells[3:4]) == (16.7, math.inf)


def test_a_fit_outside_its_domain_is_a_caveat_of_the_answer(monkeypatch):
    import warnings

    import gearctl.stiffness as st

    real = st.mesh_stiffness

    def fake(pair, model="energy", **kw):
        if model == "energy":
            warnings.warn("fit extrapolated: theta_f = 0.15 rad outside [0.01, 0.12] rad", stacklevel=2)
        return real(pair, model="iso6336")

    monkeypatch.setattr(st, "mesh_stiffness", fake)
    monkeypatch.setattr(tr, "_TRAINS", {})
    monkeypatch.setattr(tr, "_CAVEATS", {})
    tr._train("two_stage", "energy")
    caveats = tr.model_caveats(["energy", "iso6336", None])
    assert list(caveats) == ["energy"] and len(caveats["energy"]) == 2  # one per stage
    assert caveats["energy"][0].startswith("stage 'stage1': fit extrapolated")
    note = tr._caveat_note(caveats)
    assert note.startswith(" Caveat: energy -- stage 'stage1': fit extrapolated")


def test_the_plant_model_is_an_axis_of_the_verdict():
    def cell(law, ripple, model, status="ok"):
        return {**_cell(law, ripple, status=status), "plant_model": model}

    cells = [cell("baseline", 0.07, "energy"), cell("output-shaft", 0.01, "energy"),
             cell("baseline", 0.07, "fe"), cell("output-shaft", 0.2, "fe"),
             cell("baseline", math.nan, "iso6336", status="not applicable")]
    w = tr.train_winners(cells)
    assert w == {("energy", 0.07, 1.0): "output-shaft", ("fe", 0.07, 1.0): "baseline"}
    text = tr.train_headline(w, (0.07,), (1.0,), "h", models=["energy", "fe"])
    assert "No single law is smoothest" in text and "plant stiffness energy, fe" in text
    assert "the output-shaft law in 1 (model/zeta/scale energy/0.07/1)" in text
    assert "the baseline law in 1 (model/zeta/scale fe/0.07/1)" in text
    assert tr._not_applicable_note({"energy-foundation": "stage 's1': no support\nmore"}) == (
        " Not applicable: energy-foundation (stage 's1': no support).")


def test_plant_models_build_every_stage_under_every_model(monkeypatch):
    import gearctl.stiffness as st
    from gearctl.errors import ModelNotApplicable

    real = st.mesh_stiffness

    def fake(pair, model="energy", **kw):
        if model == "fe":  # not solved here: the axis logic is under test
            raise ModelNotApplicable("fe: not in this test")
        return real(pair, model=model)

    monkeypatch.setattr(st, "mesh_stiffness", fake)
    monkeypatch.setattr(tr, "_TRAINS", {})
    ok, na = tr.plant_models("two_stage")
    assert "energy" in ok and "iso6336" in ok and "fe" not in ok
    assert na["fe"].startswith("stage 'stage1': fe: not in this test")
    energy = tr._train("two_stage", "energy")
    assert [m.stiffness.model for m in energy.meshes] == ["energy", "energy"]
    assert tr._train("two_stage") is not energy  # the file's own train is kept apart
    assert [m.stiffness.model for m in tr._train("two_stage").meshes] == ["iso6336", "iso6336"]


def test_torque_note_puts_the_winners_torque_beside_the_baselines():
    def cell(law, ripple, rms, peak, scale):
        c = _cell(law, ripple, scale=scale)
        c["metrics"].update(rms_input_torque_N_m=rms, peak_input_torque_N_m=peak)
        return c

    cells = [cell("baseline", 0.07, 13.5, 20.0, 1.0), cell("output-shaft", 0.01, 805.0, 1e5, 1.0),
             cell("baseline", 0.07, 13.4, 19.0, 0.9), cell("output-shaft", 0.2, 900.0, 2e5, 0.9)]
    w = tr.train_winners(cells)
    assert w == {("file", 0.07, 1.0): "output-shaft", ("file", 0.07, 0.9): "baseline"}
    note = tr.torque_note(cells, w)
    # the output-shaft law's torque is taken only where it wins (scale 1), beside the baseline's there
    assert "output-shaft up to 805 N·m RMS (peak 1e+05 N·m) where the baseline asks 13.5 N·m RMS" in note
    assert "baseline up to 13.4 N·m RMS" in note and "900" not in note
    assert tr.torque_note([_cell("baseline", 0.07)], {("file", 0.07, 1.0): "baseline"}) == ""


def test_a_law_above_the_motors_torque_limit_is_not_ranked():
    def cell(law, ripple, peak, scale=1.0, status="ok"):
        c = _cell(law, ripple, scale=scale, status=status)
        if status == "ok":
            c["metrics"].update(rms_input_torque_N_m=10.0, peak_input_torque_N_m=peak)
        return c

    cells = [cell("baseline", 0.07, 30.0), cell("output-shaft", 0.01, -1.9e4),
             cell("baseline", 0.07, 30.0, 0.9), cell("output-shaft", 0.05, 49.9, 0.9),
             cell("intermediate", math.nan, 1e9, 0.9, status="diverged")]
    assert tr.flag_torque_limit(cells, None) == 0  # no limit: nothing flagged, smoothest wins
    assert tr.train_winners(cells)[("file", 0.07, 1.0)] == "output-shaft"
    assert tr.flag_torque_limit(cells, 50.0) == 1  # |peak| counts; a diverged cell is not flagged
    assert [c["exceeds_torque_limit"] for c in cells] == [False, True, False, False, False]
    w = tr.train_winners(cells)
    assert w == {("file", 0.07, 1.0): "baseline", ("file", 0.07, 0.9): "output-shaft"}
    text = tr.train_headline(w, (0.07,), (0.9, 1.0), "h", torque_limit=50.0)
    assert "among the laws that track within the motor's 50 N·m" in text
    note = tr.torque_limit_note(cells, 50.0)
    assert note.startswith("Not ranked") and "output-shaft in 1 (peak 1.9e+04 N·m or more)" in note
    assert tr.torque_limit_note(cells, None) == ""
    assert "Every law stays within" in tr.torque_limit_note(cells[:1], 50.0)


def test_torque_limit_in_a_train_file_is_validated_and_leaves_the_cells_alone(tmp_path, capsys):
    from gearctl.models.train_config import load_train
    from gearctl.run.train_loop import TrainScenario

    text = (EXAMPLES / "two_stage.toml").read_text()
    base = load_train(EXAMPLES / "two_stage.toml")
    lines = [ln for ln in text.splitlines() if not ln.startswith("torque_limit")]
    free = tmp_path / "free.toml"
    free.write_text("\n".join(lines))
    unlimited = load_train(free)
    assert unlimited.torque_limit is None and base.torque_limit is not None
    # the limit is the verdict's flag, not the dynamics: the cells' cache keys are the same
    assert TrainScenario(base, law="baseline").key() == TrainScenario(unlimited, law="baseline").key()
    bad = tmp_path / "bad.toml"
    bad.write_text("\n".join(lines).replace("load_torque =", 'torque_limit = "-5N*m"\nload_torque ='))
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "torque_limit" in err and "> 0" in err, err


def test_a_cell_that_diverges_is_run_again_at_a_tighter_tolerance(tmp_path, monkeypatch):
    calls = []

    def fake(task):
        calls.append((task["law"], task["rtol"]))
        if task["law"] == "output-shaft" and task["rtol"] > 5e-6:  # the loose tolerance's failure
            return {**_cell(task["law"], math.nan, status="diverged"), "case": task["case"],
                    "damping_ratio": task["damping_ratio"], "diagnosis": "diverged at t = 0.08 s"}
        if task["law"] == "intermediate":  # diverges at every tolerance
            return {**_cell(task["law"], math.nan, status="diverged"), "case": task["case"],
                    "damping_ratio": task["damping_ratio"]}
        r = 0.01 if task["law"] == "output-shaft" else 0.07
        return {**_cell(task["law"], r), "case": task["case"], "damping_ratio": task["damping_ratio"]}

    monkeypatch.setattr(tr, "cell_outcome", fake)
    monkeypatch.setattr(tr, "default_workers", lambda: 1)
    monkeypatch.setattr(tr, "_normal_forms", lambda train: [])
    s = tr.run_train_pipeline("two_stage", tmp_path / "o", quick=True,
                              laws=["baseline", "output-shaft", "intermediate"])
    (c,) = [c for c in s["verdict"]["cells"] if c["law"] == "output-shaft"]
    assert c["status"] == "ok" and c["retried_rtol"] == pytest.approx(tr.VERDICT_RTOL / 10)
    assert c["first_attempt"]["status"] == "diverged"
    (d,) = [c for c in s["verdict"]["cells"] if c["law"] == "intermediate"]
    assert d["status"] == "diverged" and d["retried_rtol"] == pytest.approx(tr.VERDICT_RTOL / 10)
    assert s["verdict"]["winners"] == [{"plant_model": "file", "damping_ratio": 0.07,
                                        "stiffness_scale": 1.0, "law": "output-shaft"}]
    assert ("baseline", pytest.approx(tr.VERDICT_RTOL / 10)) not in calls  # only diverged cells
    assert "rtol 1e-06; diverged at the first" in (tmp_path / "o" / "report.html").read_text()


def test_ctrl_c_keeps_finished_cells_and_exits_130(tmp_path, monkeypatch, capsys):
    calls = []

    def fake(task):
        calls.append(task)
        if task["damping_ratio"] is not None:  # the verdict's cells: Ctrl-C
            raise KeyboardInterrupt
        return {**_cell(task["law"], 0.1), "case": task["case"], "damping_ratio": None}

    monkeypatch.setattr(tr, "cell_outcome", fake)
    monkeypatch.setattr(tr, "default_workers", lambda: 1)  # in-process: the stub need not pickle
    monkeypatch.setattr(tr, "_normal_forms", lambda train: [])
    out = tmp_path / "o"
    assert main(["run", "two_stage", "--out", str(out), "--quick", "-q"]) == 130
    assert "interrupted" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["interrupted"] is True
    assert [c["law"] for c in s["cases"]] == ["baseline", "input-shaft", "intermediate",
                                              "output-shaft"]
    assert s["verdict"]["cells"] == [] and "No condition" in s["headline"]
    html = (out / "report.html").read_text()
    assert "Interrupted" in html


def test_quick_run_of_one_law_writes_the_report_answer_first(tmp_path):
    out = tmp_path / "q"
    s = tr.run_train_pipeline("two_stage", out, quick=True, workers=1, laws=["baseline"])
    assert s["headline"].startswith("Quick mode")
    assert "baseline law makes the output shaft smoothest" in s["headline"]
    data = json.loads((out / "summary.json").read_text())
    (cell,) = data["verdict"]["cells"]
    m = cell["metrics"]
    assert cell["tracks"] is True and m["method"] == "auto"
    assert cell["t_end_s"] == pytest.approx(1.25) and "t_end" not in cell  # units in the keys
    assert 0 < m["gear_speed_ripple_p2p_rad_per_s"] < 1.0
    assert set(m["te_per_stage"]) == {"stage1", "stage2"}
    assert [r["relative_degree"] for r in data["normal_form"]] == [2, 3, 4]
    html = (out / "report.html").read_text()
    assert html.index("Answer") < html.index("Verdict matrix") < html.index("Normal form")


@pytest.mark.parametrize("edit, words", [
    (('center_distance = "105mm"', 'center_distance = "104mm"'), ["stage 'stage1'", "105"]),
    (("total_ratio = 7.875", "total_ratio = 8"), ["total_ratio", "stage1 2.5"]),
    (('driver = "intermediate"', 'driver = "output"'), ["stage 'stage2'"]),
    (('face_width = "30mm"', 'face_width = "30mm"\nhelix_angle = ["15deg", "15deg"]'),
     ["stage 'stage2'", "helix hands"]),
    (('face_width = "30mm"', 'face_width = "30mm"\nhelix_angle = ["15deg", "-12deg"]'),
     ["stage 'stage2'", "mismatched helix angles"]),
    (('face_width = "30mm"', 'face_width = "30mm"\nhelix_angle = ["15deg", "-15deg"]'),
     ["stage 'stage2'", "center_distance 166 mm", "beta 15 deg"]),  # a helical stage's a
])
@pytest.mark.parametrize("command", [["run", "{f}", "--out", "{o}"],
                                     ["simulate", "--train", "{f}", "--t-end", "1ms"]])
def test_bad_train_files_are_one_line_errors_naming_the_stage(tmp_path, capsys, edit, words,
                                                             command):
    text = (EXAMPLES / "two_stage.toml").read_text()
    assert edit[0] in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(edit[0], edit[1], 1 if "driver" in edit[0] else -1))
    o = tmp_path / "out"
    assert main([c.format(f=f, o=o) for c in command]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)
    assert not o.exists()


@pytest.mark.parametrize("argv, words", [
    (["simulate", "--train", "two_stage", "--plant", "6dof"], ["--plant", "pair option"]),
    (["simulate", "--train", "two_stage", "--teeth", "30", "--design", "x"],
     ["--teeth", "pair option"]),
    (["simulate", "--train", "two_stage", "--controller", "gearbox"], ["must be one of"]),
    (["simulate", "--controller", "output-shaft"], ["not a pair law", "--train"]),
    (["simulate", "--train", "two_stage", "--controller-stiffness", "harmonics:5"],
     ["scale:F"]),
    (["simulate", "--train", "two_stage", "--load-knowledge", "estimated"], ["'--load-knowledge'"]),
    (["run", "two_stage", "--only", "verdict"], ["'--only'", "train file"]),
    # the NMPC's own flags keep their defaults: the error is about the controller, not them
    (["simulate", "--train", "two_stage", "--controller", "nmpc"], ["'nmpc'", "must be one of"]),
    (["simulate", "--train", "two_stage", "--horizon", "5"], ["--horizon", "pair option"]),
])
def test_pair_only_options_with_a_train_are_one_line_errors(capsys, argv, words):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err, (w, err)


def test_cell_metrics_do_not_depend_on_storage_rate_or_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GEARCTL_CACHE_DIR", str(tmp_path))
    base = {"source": "two_stage", "law": "baseline", "case": 1, "t_end": 0.04, "dt": 5e-6,
            "settling": 0.0, "method": "rk4"}
    a = tr.cell_outcome({**base, "output_rate": 20e3})
    b = tr.cell_outcome({**base, "output_rate": 50e3})
    c = tr.cell_outcome({**base, "output_rate": 20e3})
    assert a["status"] == b["status"] == "ok"
    assert not a["from_cache"] and c["from_cache"]
    # the train's own damping ratio (None) and 0.07 are one run and one entry; each task keeps
    # its own fields (the verdict's cells are grouped by them)
    d = tr.cell_outcome({**base, "output_rate": 20e3, "damping_ratio": 0.07})
    assert d["from_cache"] and d["damping_ratio"] == 0.07 and c.get("damping_ratio") is None
    assert d["metrics"] == c["metrics"]
    for key in ("gear_speed_ripple_p2p_rad_per_s", "gear_speed_ripple_rms_rad_per_s",
                "gear_tracking_error_steady_mean_rad", "peak_input_torque_N_m"):
        assert b["metrics"][key] == pytest.approx(a["metrics"][key], rel=1e-9), key
        assert c["metrics"][key] == a["metrics"][key], key


def test_a_directory_named_like_a_shipped_example_does_not_hide_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two_stage").mkdir()  # e.g. the output of an earlier 'gearctl run ... --out two_stage'
    assert main(["train", "show", "two_stage", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "two-stage"
