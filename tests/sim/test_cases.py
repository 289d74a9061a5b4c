"""Closed loops built from the real models (pair2dof + normal form): physics checks and outputs."""

from __future__ import annotations

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from gearctl.catalog import default_pair
from gearctl.cli import main
from gearctl.errors import DivergenceError, InputError
from gearctl.sim.cases import compare_controllers, scenario, simulate
from gearctl.sim.controllers import parse_stiffness_spec
from gearctl.sim.loads import constant_load, random_load

PAIR = default_pair()
R1, R2 = PAIR.pinion.base_radius, PAIR.gear.base_radius
J1, J2 = PAIR.pinion.polar_moment_of_inertia, PAIR.gear.polar_moment_of_inertia


class ConstantStiffness:
    """k(theta) = k0 in the duck-typed form the models accept."""

    def __init__(self, k0):
        self.mean = k0
        self.period = PAIR.mesh_period

    def casadi(self, theta, phase=0.0):
        return self.mean + 0.0 * theta


def test_energy_balance_without_damping_and_load():
    k0 = 2.0e8
    stiff = ConstantStiffness(k0)
    dt = 1e-6
    res = simulate(case=None, controller="pinion", load=0.0, plant_stiffness=stiff,
                   controller_stiffness=stiff, damping_ratio=0.0, t_end=0.02, dt=dt,
                   output_rate=1.0 / dt, initial="unloaded")
    s = res.signals
    delta = R1 * s["theta1"] - R2 * s["theta2"]
    energy = 0.5 * J1 * s["omega1"] ** 2 + 0.5 * J2 * s["omega2"] ** 2 + 0.5 * k0 * delta**2
    work = cumulative_trapezoid(s["torque"] * s["omega1"], res.t, initial=0.0)
    assert work[-1] > 0
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-6 * np.max(np.abs(work))


def test_pinion_error_decays_with_the_pi_poles():
    # exact knowledge (the controller and the plant share the piecewise model): e'' + 40 e' + 4 e = 0
    e0 = 1e-3
    x0 = (-e0, -e0 * R1 / R2, 0.0, 0.0)
    res = simulate(case=1, controller="pinion", x0=x0, t_end=0.5, dt=1e-5)
    e = res.tracking_error
    p1, p2 = np.roots([1.0, 40.0, 4.0])
    exact = e0 * (p2 * np.exp(p1 * res.t) - p1 * np.exp(p2 * res.t)) / (p2 - p1)
    assert np.max(np.abs(e - exact)) < 1e-7 * e0
    m = res.t > 0.25
    slope = np.polyfit(res.t[m], np.log(e[m]), 1)[0]
    assert slope == pytest.approx(max(p1, p2), rel=1e-4)


def test_gear_law_with_exact_knowledge_holds_the_output_shaft():
    # a smooth (10-harmonic ISO 6336) stiffness known exactly: the loop is linear in the error, so the gear
    # speed error is the order-4 error dynamics' response to the one initial error there is --
    # the rest lag at theta1 = 0 differs from the mean lag the reference is lowered by
    from scipy.linalg import expm

    from gearctl.design.pi import ErrorDynamics
    from gearctl.sim.cases import static_gear_lag
    from gearctl.stiffness import mesh_stiffness

    series = mesh_stiffness(PAIR, model="iso6336").fourier(10)
    kw = dict(case=1, plant_stiffness=series, controller_stiffness=series, t_end=0.2, dt=5e-6)
    gear = simulate(controller="gear", **kw)
    pinion = simulate(controller="pinion", **kw)
    e0 = -static_gear_lag(series, PAIR, 20.0) - gear.signals["theta2"][0]
    assert 1e-8 < abs(e0) < 1e-5
    A, _, _ = ErrorDynamics(gear.info["config"]["gains"]).companion  # state [Z, e, e', e'']
    predicted = np.array([(expm(A * t) @ np.array([0.0, e0, 0.0, 0.0]))[2] for t in gear.t])
    err_gear = gear.omega2 - gear.omega2_ref  # = -e'
    np.testing.assert_allclose(err_gear, -predicted, rtol=0, atol=1e-4 * np.max(np.abs(predicted)))
    err_pinion = np.max(np.abs(pinion.omega2 - pinion.omega2_ref))
    assert err_pinion > 100 * np.max(np.abs(err_gear))  # the collocated law leaves the mesh mode


def test_disturbance_observer_estimates_an_unexpected_load():
    # the gear law needs T2 (it enters theta2''); true 25 N*m, the controller was told 20 N*m
    load = dataclasses.replace(constant_load(25.0), nominal=20.0)
    kw = dict(case=None, controller="gear", load=load, t_end=0.1, dt=1e-5)
    est = simulate(load_knowledge="estimated", **kw)
    nom = simulate(load_knowledge="nominal", **kw)
    assert est.load_estimate[0] == pytest.approx(20.0)
    assert est.load_estimate[-1] == pytest.approx(25.0, abs=1e-3)
    assert np.all(nom.load_estimate == 20.0)

    def gear_error(r):
        return abs(r.omega2[-1] - r.omega2_ref[-1])

    # the integral action rejects the unknown load too (it is a constant error in the law's
    # theta2''' model), but only at the pace of its slow poles; the observer removes it in ~1/L
    assert gear_error(est) < 0.5 * gear_error(nom)


def test_random_load_inside_compiled_code_matches_the_table():
    load = random_load(duration=0.1, seed=5)
    res = simulate(case=None, controller="baseline", load=load, t_end=0.1, dt=1e-5)
    t = res.t
    away = np.abs(t / 0.01 - np.round(t / 0.01)) > 1e-6
    np.testing.assert_allclose(res.load[away], load.evaluate(t[away]), rtol=0, atol=1e-12)


def test_summary_outputs_and_files(tmp_path):
    res = simulate(case=2, controller="baseline", t_end=0.05, dt=1e-5, integrator="rk4")
    s = res.summary()
    for key in ("final_pinion_speed_rad_per_s", "te_at_1s_rad", "te_at_10s_rad", "te_at_15s_rad",
                "te_steady_p2p_rad", "gear_speed_ripple_p2p_rad_per_s", "gear_speed_ripple_rms_rad_per_s",
                "peak_input_torque_N_m", "rms_input_torque_N_m", "dynamic_factor", "steps", "wall_time_s"):
        assert key in s
    assert math.isnan(s["te_at_1s_rad"])  # beyond the horizon
    assert s["steps"] == 5000
    json.dumps(s)
    np.testing.assert_allclose(res.te_loa, R2 * res.te, rtol=1e-9, atol=1e-18)
    assert s["peak_input_torque_N_m"] >= np.max(np.abs(res.torque))
    path = res.to_npz(tmp_path / "r.npz")
    with np.load(path) as data:
        np.testing.assert_array_equal(data["te"], res.te)
        assert json.loads(str(data["summary_json"]))["steps"] == 5000
        for name, value in res.signals.items():  # every signal bit for bit
            np.testing.assert_array_equal(data[name], value)
    import zipfile

    with zipfile.ZipFile(path) as zf:  # deflated where it pays (sim.result._write_npz), else stored
        kinds = {i.filename: i.compress_type for i in zf.infolist()}
        assert kinds["t.npy"] == kinds["load.npy"] == kinds["summary_json.npy"] == zipfile.ZIP_DEFLATED
        assert set(kinds.values()) <= {zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    fig = res.plot()
    assert len(fig.axes) >= 8
    res.to_csv(tmp_path / "r.csv")


def test_divergence_through_simulate_names_the_time():
    with pytest.raises(DivergenceError, match="diverged at t =") as info:
        simulate(case=1, controller="pinion", t_end=0.2, dt=4e-4, initial="unloaded", integrator="rk4")
    assert info.value.partial.t[-1] < info.value.time


def test_auto_integrator_on_the_piecewise_plant():
    kw = dict(case=1, controller="pinion", t_end=0.2)
    rk = simulate(dt=1e-6, integrator="rk4", **kw)
    au = simulate(integrator="auto", rtol=1e-6, **kw)
    assert au.info["steps"] < rk.info["steps"] / 3
    assert np.max(np.abs(au.te - rk.te)) < 0.02 * np.ptp(rk.te[rk.t > 0.1])


def test_comparison_table_and_validation():
    table = compare_controllers(cases=(1,), t_end=0.02, dt=1e-5)
    assert [r["controller"] for r in table.rows] == ["baseline", "pinion", "gear"]
    assert "gear speed ripple" in table.to_markdown()
    assert table.best(1)["controller"] in ("baseline", "pinion", "gear")
    with pytest.raises(InputError, match="controller"):
        scenario(controller="pid")
    with pytest.raises(InputError, match="harmonics"):
        parse_stiffness_spec("harmonics")
    assert parse_stiffness_spec("harmonics:5,scale:0.95").label == "harmonics:5,scale:0.95"
    assert parse_stiffness_spec("phase:0.01").phase == pytest.approx(0.01)


def test_cli_json(capsys):
    status = main(["simulate", "--t-end", "0.02", "--dt", "1e-5", "--integrator", "rk4", "--controller",
                   "baseline", "--json"])
    assert status == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 2000
    assert main(["simulate", "--controller-stiffness", "scale:-1", "--t-end", "0.01"]) == 2


def test_casadi_reference_of_gear_law_is_relative_degree_three():
    from gearctl.sim.controllers import make_controller
    from gearctl.stiffness import mesh_stiffness

    ctrl = make_controller("gear", PAIR, mesh_stiffness(PAIR, model="energy"), "harmonics:3")
    # r = 3 plus the integrator: s^4 + K3 s^3 + K2 s^2 + K1 s + K0 has the thesis' poles, -400
    # and the integrator's -400
    assert ctrl.relative_degree == 3 and len(ctrl.gains) == 4 and ctrl.n_states == 1
    poles = np.sort(np.roots([1.0, *ctrl.gains[::-1]]).real)
    np.testing.assert_allclose(poles, np.sort([*np.roots([1, 40, 4]).real, -400.0, -400.0]),
                               rtol=1e-6)
    assert isinstance(ctrl.law, ca.Function) and ctrl.law.n_in() == 5


def test_overestimated_stiffness_destabilises_the_collocated_law():
    # with the law cancelling s*k, the mesh mode sees k (r2^2/J2 - (s - 1) r1^2/J1): it turns
    # unstable once s > 1 + (r2^2/J2) / (r1^2/J1) (1.2504 for the default pair)
    s_crit = 1.0 + (R2**2 / J2) / (R1**2 / J1)
    assert s_crit == pytest.approx(1.2504, abs=5e-5)
    kw = dict(case=1, controller="pinion", t_end=0.02, dt=1e-6, initial="unloaded")
    simulate(controller_stiffness=f"scale:{s_crit - 0.05:.4f}", **kw)
    with pytest.raises(DivergenceError):
        simulate(controller_stiffness=f"scale:{s_crit + 0.05:.4f}", **kw)


@pytest.mark.parametrize("argv,flag", [
    # issue 13.6/13.16: absurd integrator settings and gains are one-line errors (exit 2)
    (["--integrator", "auto", "--rtol", "10"], "--rtol"),
    (["--integrator", "auto", "--rtol", "1e-300"], "--rtol"),
    (["--dt", "1e-300s"], "--dt"),
    (["--dt", "0.1s", "--t-end", "0.01s"], "--dt"),
    (["--t-end", "1e300s"], "--t-end"),
    (["--damping-ratio", "1e300"], "--damping-ratio"),
    (["--damping-ratio", "1"], "--damping-ratio"),
    (["--damping-ratio", "-0.1"], "--damping-ratio"),
    (["--kp", "1e300"], "K1"),
    (["--controller", "pinion", "--kp", "1e-300", "--ki", "1e-300"], "pole"),
    (["--output-rate", "-1Hz"], "--output-rate"),
])
def test_cli_refuses_absurd_settings(capsys, argv, flag):
    assert main(["simulate", "-q", "--t-end", "0.01s", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and flag in err


def test_rk4_step_may_exceed_nothing_but_the_horizon():
    with pytest.raises(InputError, match="'dt'"):
        scenario(t_end=1e-4, dt=1e-3, method="rk4")
    assert scenario(t_end=1e-4, dt=1e-3, method="auto").dt == 1e-3  # the adaptive one ignores dt
