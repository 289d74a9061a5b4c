"""Observers: the EKF's covariance against control.dlqe, and estimation on a noisy encoder run."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gearctl.drive.observers import discrete_ekf, measurement_matrix, noise_matrices
from gearctl.drive.options import DriveOptions
from gearctl.drive.sampled import simulate_sampled


def test_ekf_covariance_converges_to_dlqe_on_a_linear_model():
    """On a linear model the EKF's Riccati recursion must reach control.dlqe's steady prior
    covariance (a lightly damped two-mass, ZOH at 1 ms, motor angle measured)."""
    import control as ct

    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-400, 400, -0.4, 0.4], [800, -800, 0.8, -0.8]], float)
    B = np.array([[0], [0], [1], [0]], float)
    sysd = ct.c2d(ct.ss(A, B, np.eye(4), 0), 1e-3)
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    x, u, T2 = ca.SX.sym("x", 4), ca.SX.sym("u"), ca.SX.sym("T2")
    step = ca.Function("lin", [x, u, T2], [ca.DM(Ad) @ x + ca.DM(Bd) * u])
    C = measurement_matrix("pinion")
    Q, R = np.diag([1e-8, 1e-8, 1e-4, 1e-4]), np.array([[1e-6]])
    ekf = discrete_ekf(step, C, Q, R)
    P, xh = np.eye(4).ravel(), np.zeros(4)
    for _ in range(3000):
        xh, P, _, Pp = (np.asarray(v).ravel() for v in ekf(xh, P, 0.0, 0.0, [0.0]))
    _, P_dlqe, _ = ct.dlqe(Ad, np.eye(4), C, Q, R)
    assert np.max(np.abs(Pp.reshape(4, 4) - P_dlqe)) < 1e-9 * np.max(np.abs(P_dlqe))


def test_noise_matrices_encoder_variance():
    Q, R = noise_matrices(1e-4, "both", 2 * np.pi / 4096, 0.5)
    q = 2 * np.pi / 4096
    assert R.shape == (2, 2) and R[0, 0] == pytest.approx(q**2 / 12 + (0.5 * q) ** 2)
    assert Q[2, 2] == pytest.approx((200.0 * 1e-4) ** 2)


@pytest.mark.parametrize("observer", ["ekf", "linear"])
def test_observer_on_a_noisy_motor_encoder(loops, observer):
    """Pinion law, motor encoder only (131072 counts, 0.5 count RMS noise), 50 kHz: the observer
    estimates the gear shaft it never sees. Without it the same law on two quantised encoders
    and differentiated speeds demands ~30 N*m RMS of torque noise (measured)."""
    counts = 131072
    q = 2 * np.pi / counts
    o = DriveOptions(2e-5, 0, encoder_counts=counts, encoder_noise_counts=0.5, measure="pinion",
                     observer=observer, seed=3)
    r = simulate_sampled(loops["pinion"], o, t_end=0.02, dt=1e-6, output_rate=5e4)
    e = r.estimation_error()[:, 50:]  # after the first millisecond
    rms = np.sqrt(np.mean(e**2, axis=1))
    assert rms[0] < q / 2  # pinion angle: better than the count
    te_err = e[1] - e[0] / loops["pinion"].plant.pair.gear_ratio
    static_te = 20.0 / (loops["pinion"].plant.pair.gear.base_radius ** 2 * 2e8)  # k >= 2e8 N/m: strict
    assert np.sqrt(np.mean(te_err**2)) < 0.2 * static_te  # the mesh deflection, never measured
    torque = r.result.signals["torque"]
    assert np.std(torque[torque.size // 2:]) < 1.0  # N*m


def test_load_torque_as_an_observer_state_converges_to_the_true_step(loops, monkeypatch):
    """EKF with T2 as a random-walk state, motor encoder only (131072 counts, 0.5 count RMS noise),
    20 kHz; the true load steps 20 -> 25 N*m at 5 ms while the law is told 20 N*m. The estimate
    sits at 20 before the step and at 25 after it (mean error < 0.2 N*m, measured 0.018), and the
    law acts on it. (Evaluated in CasADi's VM: the same Function, without the 30 s compile.)"""
    import gearctl.sim.integrate as integ
    from gearctl.sim.closed_loop import build_closed_loop
    from gearctl.sim.loads import table_load

    monkeypatch.setattr(integ, "compile_casadi", lambda f: f)
    L = loops["pinion"]
    load = table_load([0.0, 0.005, 0.0051, 1.0], [20.0, 20.0, 25.0, 25.0], nominal=20.0)
    loop = build_closed_loop(L.plant, L.controller, L.reference, load, "nominal", x0=L.x0)
    o = DriveOptions(5e-5, 0, encoder_counts=131072, encoder_noise_counts=0.5, measure="pinion",
                     observer="ekf", seed=3, estimate_load=True)
    r = simulate_sampled(loop, o, t_end=0.025, dt=1e-6, output_rate=2e4)
    t, T2_hat = r.sample_t, r.estimates[4]
    before, after = (t > 0.002) & (t < 0.005), t > 0.015
    assert abs(np.mean(T2_hat[before]) - 20.0) < 0.2
    assert abs(np.mean(T2_hat[after]) - 25.0) < 0.2
    err = r.estimation_error()[4]
    assert np.sqrt(np.mean(err[after] ** 2)) < 1.0  # N*m, noise of the estimate (measured 0.26)
    # the law used the estimate: its torque rose by the step times r_b1/r_b2 (not stayed at 20's)
    pair = loop.plant.pair
    torque = r.requested_torque
    rise = np.mean(torque[after]) - np.mean(torque[before])
    assert rise == pytest.approx(5.0 * pair.pinion.base_radius / pair.gear.base_radius, rel=0.1)


def test_estimate_load_needs_an_observer():
    from gearctl.errors import InputError

    with pytest.raises(InputError, match="'estimate_load' needs an observer"):
        DriveOptions(1e-4, estimate_load=True)
