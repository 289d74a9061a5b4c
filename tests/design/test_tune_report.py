"""The verdict, the recommendation criterion, ``gearctl tune`` and its report."""

from __future__ import annotations

import json
import math
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from gearctl.cli import main
from gearctl.design import ErrorDynamics
from gearctl.design.report import recommend_gains, thesis_design
from gearctl.errors import InputError


def test_recommendation_meets_its_stated_criterion():
    rec = recommend_gains(speed=400.0, teeth=23)
    ed = rec.design
    assert ed.damping_ratio == pytest.approx(1.0, abs=1e-12)
    ts = ed.impulse_info().settling_time
    # omega_n rounded down from the exact settling-time solution: settles no faster than 0.3 s,
    # and within the rounding (2 significant digits) of it
    assert 0.3 <= ts <= 0.3 * rec.criterion["omega_n_from_settling_rad_per_s"] / rec.omega_n + 1e-12
    assert rec.omega_n <= rec.criterion["omega_n_from_settling_rad_per_s"]
    assert rec.criterion["active_constraint"] == "settling_time"
    # the stated mesh bounds hold
    wm = 23 * 400.0
    assert float(ed.error_gain(wm)) * wm**2 <= 1.0
    assert rec.omega_n <= wm / 10
    # and it beats the thesis where the verdict says so
    th = thesis_design()
    assert ts < th.impulse_info().settling_time / 50
    assert ed.impulse_info().peak < th.impulse_info().peak
    assert "-0.1003" in rec.rationale and "Kp = 40, Ki = 4" in rec.rationale


def test_recommendation_caps_and_conflicts():
    low = recommend_gains(speed=2.0, teeth=23)  # w_m = 46 rad/s -> omega_n <= 4.6
    assert low.criterion["active_constraint"] == "bandwidth_separation_omega_n_max"
    assert low.omega_n <= 4.6
    ask = recommend_gains(speed=2.0, teeth=23, max_error_ratio=0.5)
    assert ask.criterion["notes"] and "cannot attenuate" in ask.rationale
    r3 = recommend_gains(order=3)
    p = r3.design.poles()
    assert r3.design.order == 3 and np.allclose(p.real, -r3.omega_n, rtol=1e-3)
    with pytest.raises(InputError, match="settling_time"):
        recommend_gains(settling_time=0.0)
    with pytest.raises(InputError, match="max_error_ratio"):
        recommend_gains(max_error_ratio=2.0)


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_json_thesis_and_keys(capsys):
    s = _json(capsys, ["tune", "--kp", "40", "--ki", "4", "--speed", "400rad/s", "--json"])
    for key in ("poles", "zeta", "omega_n_rad_per_s", "impulse_peak", "impulse_peak_time_s",
                "settling_time_s", "mesh_frequency_error_gain", "stable"):
        assert key in s
    poles = sorted(p[0] for p in s["poles"])
    assert poles[1] == pytest.approx(-0.10025, abs=1e-5) and poles[0] == pytest.approx(-39.8997, abs=1e-4)
    assert s["stable"] is True
    ed = ErrorDynamics.from_pi(40, 4)
    assert s["mesh_frequency_error_gain"] == pytest.approx(float(ed.error_gain(9200.0)), rel=1e-12)
    assert s["impulse_peak"] == pytest.approx(ed.impulse_info().peak, rel=1e-12)
    # rpm is converted at the edge
    s2 = _json(capsys, ["tune", "--kp", "40", "--ki", "4", "--speed", "3819.7186342rpm", "--json"])
    assert s2["mesh_frequency_rad_per_s"] == pytest.approx(9200.0, rel=1e-9)


def test_cli_poles_zeta_and_text(capsys):
    s = _json(capsys, ["tune", "--poles=-3+4j,-3-4j", "--json"])
    assert s["kp"] == pytest.approx(6.0) and s["ki"] == pytest.approx(25.0)
    assert sorted(p[1] for p in s["poles"]) == pytest.approx([-4.0, 4.0])
    s = _json(capsys, ["tune", "--poles=-5,-20", "--json"])
    assert (s["kp"], s["ki"]) == pytest.approx((25.0, 100.0))
    s = _json(capsys, ["tune", "--poles", "-5,-20", "--json"])  # no '=' needed
    assert (s["kp"], s["ki"]) == pytest.approx((25.0, 100.0))
    s = _json(capsys, ["tune", "--poles", "-3+4j,-3-4j", "--json"])
    assert s["zeta"] == pytest.approx(0.6)
    s = _json(capsys, ["tune", "--zeta", "1", "--omega-n", "20", "--json"])
    assert (s["kp"], s["ki"]) == pytest.approx((40.0, 400.0)) and s["zeta"] == pytest.approx(1.0)
    s = _json(capsys, ["tune", "--poles=-1,-2,-3", "--json"])
    assert s["order"] == 3 and s["gains"] == pytest.approx([6.0, 11.0, 6.0])
    assert main(["tune", "--zeta", "0.7", "--omega-n", "10"]) == 0
    out = capsys.readouterr().out
    assert "poles [rad/s]" in out and "recommended" in out


@pytest.mark.parametrize("argv, match", [
    (["--kp", "-1", "--ki", "4"], "unstable"),
    (["--kp", "0", "--ki", "4"], "marginal"),
    (["--kp", "40"], "go together"),
    (["--poles=-3+4j"], "conjugate"),
    (["--poles=a,b"], "numbers"),
    (["--poles=1,-2"], "negative real part"),
    (["--kp", "40", "--ki", "4", "--zeta", "1", "--omega-n", "3"], "one way only"),
    (["--kp", "nan", "--ki", "4"], "finite"),
    (["--speed", "-3", "--kp", "1", "--ki", "1"], "speed"),
    (["--grid", "2"], "grid"),
    (["--formats", "gif"], "formats"),
])
def test_cli_bad_input_exit_2(capsys, argv, match):
    assert main(["tune", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and re.search(match, err), err


def test_cli_allow_unstable_reports_instead_of_refusing(capsys):
    s = _json(capsys, ["tune", "--kp", "0", "--ki", "4", "--allow-unstable", "--json"])
    assert s["stable"] is False and s["stability"] == "marginal"
    assert s["impulse_peak"] is None and s["settling_time_s"] is None  # NaN -> null


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.imgs, self.depth_errors, self.stack = [], 0, 0, []

    def handle_starttag(self, tag, attrs):
        self.refs += [v for k, v in attrs if k in ("src", "href")]
        self.imgs += tag == "img"
        if tag not in ("meta", "img", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.depth_errors += 1


def test_cli_report_is_written_and_self_contained(tmp_path, capsys):
    out = tmp_path / "rep"
    s = _json(capsys, ["tune", "--zeta", "1", "--omega-n", "20", "--speed", "400", "--report", str(out),
                       "--grid", "8", "--formats", "png", "--no-pdf", "--json", "--nonlinear"])
    html = (out / "index.html").read_text(encoding="utf-8")
    assert s["report"].endswith("index.html")
    for name in ("fig5_8_impulse_effect_of_kp", "fig5_9_impulse_effect_of_ki", "bode_effect_of_kp",
                 "bode_effect_of_ki", "fig5_10_surface_max_impulse_error", "fig5_11_selected_design_impulse",
                 "surface_wide_settling_time", "surface_wide_mesh_effort_gain", "poles"):
        assert (out / f"{name}.png").stat().st_size > 1000, name
    assert not re.search(r"https?://", html)
    p = _Refs()
    p.feed(html)
    assert p.depth_errors == 0 and p.imgs >= 10
    assert all(r.startswith(("#", "data:image/png;base64,")) for r in p.refs)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["thesis"]["stable"] and summary["recommended"]["zeta"] == pytest.approx(1.0)
    assert math.isclose(summary["design"]["ki"], 400.0)
    assert "Verdict" in html and "-0.1003" in html
    # the opt-in section: the nonlinear optimum beside the ideal-polynomial recommendation
    assert "Gains from the nonlinear objective" in html and "ideal-polynomial recommendation" in html
    assert s["nonlinear"]["rows"][-1]["label"].startswith("nonlinear optimum")
    assert summary["nonlinear"]["rows"][0]["objective"] == pytest.approx(3.0, rel=1e-9)


def test_gains_from_the_nonlinear_objective_beside_the_ideal_polynomial():
    from gearctl.report.tune_report import nonlinear_gains

    design = ErrorDynamics.from_pi(60.0, 900.0)
    nl = nonlinear_gains(design, recommend_gains(400.0, 23).design, speed=400.0,
                         window={"t_settle": 0.001, "t_step": 0.003, "t_end": 0.006})
    rows = {r["label"].split(" (")[0]: r for r in nl["rows"]}
    # J is normalised at the thesis' gains: exactly the sum of the three weights there
    assert rows["thesis"]["objective"] == pytest.approx(3.0, rel=1e-9)
    assert {"ideal-polynomial recommendation", "this design", "nonlinear optimum"} <= set(rows)
    assert nl["success"], nl["solver_status"]
    opt = rows["nonlinear optimum"]["objective"]
    assert opt <= min(r["objective"] for r in nl["rows"]) + 1e-12  # no candidate beats it
    assert opt < 3.0


def test_cli_nonlinear_needs_report(capsys):
    assert main(["tune", "--kp", "40", "--ki", "4", "--nonlinear"]) == 2
    assert "--report" in capsys.readouterr().err
