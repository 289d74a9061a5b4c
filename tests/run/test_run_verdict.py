"""The verdict matrix: one cell against a full run, not-applicable models, the headline sentence,
the per-cell RK4 step against the normal form's internal mode."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from gearctl.config import RunConfig, load_config_text
from gearctl.errors import ModelNotApplicable
from gearctl.run import pipeline, verdict
from gearctl.run.results import VerdictCell, VerdictMatrixResult
from gearctl.run.simulation import replace_integrator, run_task

TRACKING = {"gear_tracking_error_steady_mean_rad": 1e-3, "gear_speed_error_steady_mean_rad_per_s": 1e-3}
LOST = {"gear_tracking_error_steady_mean_rad": 3.0, "gear_speed_error_steady_mean_rad_per_s": 1e-3}


def test_a_cell_reproduces_the_full_case_1_run():
    """The cell (run-up 4x faster, 0.5 s settling, 1 s steady window) against case 1 with the
    thesis' run-up (3 s, 1 s settling, 1 s steady window) at the same RK4 step: the steady ripple
    of the same plant and law agrees within 2 % peak-to-peak and 1 % RMS (measured: 1e-8 and
    1e-5; against the 20 s run at 1 us, 1.3 % and 0.02 %, see docs/running.md)."""
    cfg = RunConfig()
    cfg = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, cache=False))
    pair = cfg.gear_pair()
    from gearctl.stiffness import mesh_stiffness

    curve = mesh_stiffness(pair, "iso6336", n_points=360)
    cell = verdict.cell_task(replace_integrator(cfg, t_end=2.25), pair, "iso6336", curve, 0.07, 1.0,
                             "baseline")
    assert cell.config.integrator.dt <= verdict.MAX_DT
    full = dataclasses.replace(cell, config=replace_integrator(cell.config, t_end=5.0), speedup=1.0,
                               settling=1.0)
    a, b = run_task(cell), run_task(full)
    assert a.status == b.status == "ok"
    assert a.metrics["steady_window_start_s"] == pytest.approx(1.25)
    assert b.metrics["steady_window_start_s"] == pytest.approx(4.0)
    for key, rel in (("gear_speed_ripple_p2p_rad_per_s", 0.02), ("gear_speed_ripple_rms_rad_per_s", 0.01)):
        assert a.metrics[key] == pytest.approx(b.metrics[key], rel=rel), key
    assert a.metrics["final_pinion_speed_rad_per_s"] == pytest.approx(400.0, rel=1e-3)


def test_a_model_outside_its_domain_is_a_not_applicable_cell(tmp_path, monkeypatch, fast_report):
    import gearctl.stiffness as stiffness

    real = stiffness.mesh_stiffness

    def fake(pair, model="energy", *args, **kwargs):
        if model == "energy-foundation":
            raise ModelNotApplicable("energy-foundation: support ratio h_f = 8.7 outside 1.4 <= h_f <= 7")
        return real(pair, model, *args, **kwargs)

    monkeypatch.setattr(stiffness, "mesh_stiffness", fake)
    cfg = load_config_text('[stiffness]\nplant = "energy"\nfe = "no"\n'
                           'models = ["energy", "energy-foundation"]\n[controller]\nlaws = ["baseline"]\n')
    results = pipeline.run_pipeline(cfg, tmp_path, quick=True, stages=("geometry", "stiffness", "verdict"))
    assert results.stages["stiffness"].status == "ok" and results.stages["verdict"].status == "ok"
    assert "energy-foundation" in results.stiffness.not_applicable
    v = results.verdict
    cells = {c.plant_model: c for c in v.cells}
    assert set(cells) == {"energy", "energy-foundation", "iso6336"}
    na = cells["energy-foundation"]
    assert na.status == "not applicable" and "h_f = 8.7" in na.diagnosis and na.tracks is False
    assert cells["energy"].status == "ok" and cells["iso6336"].status == "ok"
    assert all(k[0] != "energy-foundation" for k in v.winners)  # never ranked, never a failure
    reason = "support ratio h_f = 8.7 outside 1.4 <= h_f <= 7"
    assert f"Not applicable: energy-foundation ({reason})." in v.headline
    rows = json.loads((tmp_path / "summary.json").read_text())["verdict_matrix"]
    assert [r["status"] for r in rows if r["plant_model"] == "energy-foundation"] == ["not applicable"]


def _result(cells, **kw):
    models = sorted({c.plant_model for c in cells})
    r = VerdictMatrixResult(cells, models, sorted({c.damping_ratio for c in cells}),
                            sorted({c.stiffness_scale for c in cells}),
                            sorted({c.controller for c in cells}), run_up="run-up 4x faster", **kw)
    r.winners = verdict.winners(r)
    r.tie_margin = verdict.TIE_MARGIN
    r.ties = verdict.ties(r)
    r.headline = verdict.matrix_headline(r)
    return r


def _cell(model, zeta, law, ripple, metrics=TRACKING, status="ok"):
    m = {**metrics, "gear_speed_ripple_p2p_rad_per_s": ripple} if status == "ok" else {}
    return VerdictCell(model, zeta, 1.0, law, status, metrics=m)


def test_headline_names_one_winner_only_when_it_wins_everywhere():
    one = _result([_cell("fe", z, "gear", 0.01) for z in (0.03, 0.07)]
                  + [_cell("fe", z, "baseline", 0.02) for z in (0.03, 0.07)])
    assert one.winners == {("fe", 0.03, 1.0): "gear", ("fe", 0.07, 1.0): "gear"}
    assert one.headline.startswith("The gear law is the smoothest law that tracks in all 2 conditions")
    assert "mesh damping ratio 0.03, 0.07" in one.headline and "run-up 4x faster" in one.headline
    split = _result([_cell("fe", 0.03, "gear", 0.01), _cell("fe", 0.03, "baseline", 0.02),
                     _cell("fe", 0.07, "gear", 0.03), _cell("fe", 0.07, "baseline", 0.02)])
    assert split.headline.startswith("No single law is smoothest")
    assert "the gear law in 1" in split.headline and "the baseline law in 1" in split.headline
    assert split.win_counts() == {"gear": 1, "baseline": 1}


def test_laws_within_the_tie_margin_tie_and_the_headline_survives_the_integrator():
    """The condition of the default run whose winner flipped with the integrator (FE plant,
    zeta 0.12, scale 0.9; ripple p2p [rad/s] of baseline and gear law): RK4 at the cell's former
    stable step put the baseline 1.0 % ahead, the adaptive integrator the gear law 0.44 % ahead.
    Both are a tie at the 2 % margin, so these counts and sentences are the same; a clear win
    elsewhere stays (docs/running.md, Ties: what the margin does and does not guarantee)."""
    clear = [_cell("iso6336", 0.07, "baseline", 0.020), _cell("iso6336", 0.07, "gear", 0.030)]
    lost = _cell("fe", 0.12, "pinion", 0.204, metrics=LOST)
    rk4 = _result([*clear, _cell("fe", 0.12, "baseline", 0.02414020778),
                   _cell("fe", 0.12, "gear", 0.02439415700), lost])
    auto = _result([*clear, _cell("fe", 0.12, "baseline", 0.02397124312),
                    _cell("fe", 0.12, "gear", 0.02386980835), lost])
    assert rk4.winners[("fe", 0.12, 1.0)] == "baseline" and auto.winners[("fe", 0.12, 1.0)] == "gear"
    assert rk4.ties == {("fe", 0.12, 1.0): ["baseline", "gear"]}
    assert auto.ties == {("fe", 0.12, 1.0): ["gear", "baseline"]}
    for r in (rk4, auto):
        assert r.win_counts() == {"baseline": 1, "tie": 1}
        assert "in 1 the smoothest laws tie" in r.headline
        assert "baseline = gear at fe, zeta 0.12" in r.headline
        assert "the baseline law in 1" in r.headline and "the gear law" not in r.headline
    assert rk4.headline == auto.headline
    # just outside the margin: a win
    wide = _result([_cell("fe", 0.12, "baseline", 0.0200), _cell("fe", 0.12, "gear", 0.0200 * 1.0201)])
    assert wide.ties == {} and wide.win_counts() == {"baseline": 1}
    inside = _result([_cell("fe", 0.12, "baseline", 0.0200), _cell("fe", 0.12, "gear", 0.0200 * 1.0199)])
    assert inside.win_counts() == {"tie": 1} and inside.headline.startswith("No law wins any of the 1")
    summary = inside.summary()
    assert summary["winners"][0]["tied_laws"] == ["baseline", "gear"] and summary["tie_margin"] == 0.02


def test_a_smoother_law_that_does_not_track_is_never_the_winner():
    r = _result([_cell("iso6336", 0.07, "baseline", 0.001, metrics=LOST),
                 _cell("iso6336", 0.07, "gear", 0.05),
                 _cell("iso6336", 0.07, "pinion", math.nan, status="diverged")])
    assert r.winners == {("iso6336", 0.07, 1.0): "gear"}
    nobody = _result([_cell("iso6336", 0.07, "baseline", 0.001, metrics=LOST)])
    assert nobody.winners == {("iso6336", 0.07, 1.0): None}
    assert nobody.headline.startswith("No law tracks in any of the 1 conditions")


def test_cell_step_covers_the_gear_law_internal_mode(default_pair):
    """The step rule's estimate of the gear law's internal mode -k/c against the eigenvalue the
    normal form finds (zero dynamics linearised at 400 rad/s): at least it, and within 35 %."""
    from gearctl.models import operating_point, pair2dof
    from gearctl.stiffness import mesh_stiffness

    curve = mesh_stiffness(default_pair, "iso6336", n_points=360)
    system = pair2dof(default_pair, curve, damping_ratio=0.07, output="gear", n_harmonics=10, load=20.0)
    nf = system.normal_form()
    x_op, _, p_op = operating_point(system, pinion_speed=400.0, load_torque=20.0)
    lam = max(abs(z) for z in nf.internal_stability(x_op, p_op).eigenvalues)
    est = verdict.fastest_mode(default_pair, curve, 0.07, 1.0, "gear")
    assert lam <= est <= 1.35 * lam
    assert verdict.fastest_mode(default_pair, curve, 0.03, 1.0, "gear") == pytest.approx(est * 0.07 / 0.03)
    for law in ("baseline", "gear"):
        dt = verdict.cell_step(default_pair, curve, 0.03, 1.1, law)
        assert dt <= verdict.MAX_DT
        assert dt * verdict.fastest_mode(default_pair, curve, 0.03, 1.1, law) <= verdict.RK4_STEP_FACTOR


def test_divergence_classified_physical_or_numerical_by_halving_the_step(default_pair):
    """The gear law with a 10 % stiffness over-estimate at zeta = 0.12 on the energy plant diverges
    at the same time with half the step (physical); the same law at zeta = 0.07 with a 10 us step,
    beyond RK4's stability limit for its -k/c mode, runs on with 5 us (numerical). The adaptive
    integrator's check runs at a tenth of its tolerance and finds the first one physical too."""
    from gearctl.stiffness import mesh_stiffness

    cfg = RunConfig()
    cfg = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, cache=False))
    curve = mesh_stiffness(default_pair, "energy", n_points=120)
    auto = run_task(verdict.cell_task(replace_integrator(cfg, t_end=0.1, method="auto"), default_pair,
                                      "energy", curve, 0.12, 1.1, "gear"))
    assert auto.status == "diverged"
    assert auto.diagnosis.startswith("diverged (physical: with a tenth of the tolerance, rtol 1e-07")
    cfg = replace_integrator(cfg, method="rk4")
    phys = run_task(verdict.cell_task(replace_integrator(cfg, t_end=0.1), default_pair, "energy", curve,
                                      0.12, 1.1, "gear"))
    assert phys.status == "diverged" and phys.diagnosis.startswith("diverged (physical")
    task = verdict.cell_task(replace_integrator(cfg, t_end=0.1), default_pair, "energy", curve, 0.07, 1.0,
                             "gear")
    assert verdict.fastest_mode(default_pair, curve, 0.07, 1.0, "gear") * 1e-5 > 2.8  # RK4 limit
    num = run_task(dataclasses.replace(task, config=replace_integrator(task.config, dt=1e-5)))
    assert num.status == "diverged" and num.diagnosis.startswith("diverged (numerical")
    assert run_task(task).status == "ok"  # the cell's own step


def test_stability_stage_charts_the_pinion_law_on_the_run_plant(tmp_path, fast_report):
    cfg = load_config_text('[stiffness]\nplant = "energy"\nmodels = ["energy"]\n')
    results = pipeline.run_pipeline(cfg, tmp_path, quick=True, stages=("geometry", "stiffness", "stability"))
    assert results.stages["stability"].status == "ok", results.stages["stability"].message
    st = results.stability
    assert st.controller == "pinion" and st.plant_model == "energy" and len(st.speeds) == 41
    assert st.speeds[0] == 100.0 and st.speeds[-1] == pytest.approx(440.0)
    s = json.loads((tmp_path / "summary.json").read_text())["stability"]
    for lo, hi in s["unstable_bands_rad_per_s"]:
        assert 100.0 <= lo <= hi <= 440.0
    assert set(s["run_up"]) >= {"entries_s", "exits_s", "growth_exponent"}
    assert s["unstable_bands_by_damping_ratio"].keys() == {"0.07"}
    assert st.chart.unstable_bands(damping_ratio=0.07) == s["unstable_bands_rad_per_s"]


def test_a_law_above_the_torque_limit_is_flagged_and_never_wins():
    """Issue 15.2: the smoother law asks for a peak |T1| above [drive] torque_limit -> flagged,
    the other law wins the condition; a limit above both peaks flags nothing."""
    ripple = "gear_speed_ripple_p2p_rad_per_s"
    smooth = {**TRACKING, "peak_input_torque_N_m": 80.0, ripple: 0.01}
    rough = {**TRACKING, "peak_input_torque_N_m": 12.0, ripple: 0.2}
    limit = 50.0
    cells = [VerdictCell("fe", 0.07, 1.0, law, "ok", metrics=m,
                         exceeds_torque_limit=verdict.exceeds_limit("ok", m, limit))
             for law, m in (("gear", smooth), ("pinion", rough))]
    assert [c.exceeds_torque_limit for c in cells] == [True, False]
    assert _result(cells).winners == {("fe", 0.07, 1.0): "pinion"}
    assert not verdict.exceeds_limit("ok", smooth, 100.0) and not verdict.exceeds_limit("ok", smooth, None)
    assert not verdict.exceeds_limit("diverged", smooth, 1.0)
    assert cells[0].summary()["exceeds_torque_limit"] is True


def test_a_tiny_torque_limit_flags_every_cell_of_the_matrix(tmp_path, fast_report):
    """[drive] torque_limit = 0.5 N*m, far below the ~10 N*m the pinion needs against 20 N*m:
    every finished cell is flagged, no law wins, and the headline and the CSV say so."""
    cfg = load_config_text('[stiffness]\nplant = "energy"\nfe = "no"\nmodels = ["energy"]\n'
                           '[controller]\nlaws = ["baseline", "pinion"]\n[drive]\ntorque_limit = 0.5\n')
    results = pipeline.run_pipeline(cfg, tmp_path, quick=True, stages=("geometry", "stiffness", "verdict"))
    v = results.verdict
    ok = [c for c in v.cells if c.status == "ok"]
    assert ok and all(c.exceeds_torque_limit for c in ok)
    assert all(c.metrics["peak_input_torque_N_m"] > 0.5 for c in ok)
    assert all(w is None for w in v.winners.values())
    assert f"{len(ok)} cell(s) ask for a peak |T1| above the drive's torque limit 0.5 N*m" in v.headline
    assert "exceeds_torque_limit" in (tmp_path / "verdict_matrix.csv").read_text().splitlines()[0]


def test_one_fold_length_keeps_every_cell_at_or_above_the_storage_rate():
    dts = [5e-6, 3.1e-6, 1.2e-6, 8.3e-7]
    for rate in (15000.0, 10000.0, 1e6):
        n = verdict.fold_length(dts, rate)
        assert all(1.0 / (n * dt) >= rate * (1 - 1e-12) for dt in dts) or n == 1
        assert n == 1 or 1.0 / ((n + 1) * max(dts)) < rate  # the largest such n
    assert verdict.fold_length(dts, 15000.0) == 13  # 1 / (15 kHz * 5 us) = 13.3
