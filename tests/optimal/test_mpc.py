"""MPC (issue 16.1): the long-horizon unconstrained limit is the discrete LQR."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl

from gearctl.errors import InputError
from gearctl.optimal.mpc import MPC


def _linear_mpc(mode, N=120, u_max=None, solver=None):
    import casadi as ca

    A = np.array([[1.0, 0.1], [-0.05, 0.98]])
    B = np.array([[0.005], [0.1]])
    Q = np.diag([1.0, 0.1])
    R = np.array([[0.5]])
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 1)
    F = ca.Function("F", [x, u, p], [ca.DM(A) @ x + ca.DM(B) @ u])

    def stage(xs, us, up, ps):
        return ca.bilin(ca.DM(Q), xs, xs) + ca.bilin(ca.DM(R), us, us)

    mpc = MPC(F, stage, 2, 1, 1, N, mode=mode, u_min=None if u_max is None else -u_max,
              u_max=u_max, solver=solver)
    return mpc, A, B, Q, R


@pytest.mark.parametrize("mode, solver", [("full", None), ("rti", None), ("full", "fatrop"),
                                          ("rti", "hpipm"), ("full", "hpipm")])
def test_long_horizon_unconstrained_mpc_is_the_discrete_lqr(mode, solver):
    mpc, A, B, Q, R = _linear_mpc(mode, solver=solver)
    P = sl.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    for x0 in ([1.0, 0.0], [0.3, -2.0]):
        u0, st = mpc.solve(x0, [0.0], [0.0])
        assert st.success, st.status
        np.testing.assert_allclose(u0, -K @ np.array(x0), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("mode, solver", [("full", "ipopt"), ("full", "fatrop"), ("rti", "hpipm")])
def test_torque_limit_is_respected_and_active(mode, solver):
    mpc, A, B, Q, R = _linear_mpc(mode, N=60, u_max=0.5, solver=solver)
    P = sl.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    assert abs((K @ np.array([5.0, 0.0]))[0]) > 0.5
    u0, st = mpc.solve([5.0, 0.0], [0.0], [0.0])
    assert st.success
    assert abs(u0[0]) == pytest.approx(0.5, abs=1e-7)  # the unconstrained LQR asks for more


def test_bad_horizon_and_solver_are_refused():
    with pytest.raises(InputError, match="horizon"):
        _linear_mpc("full", N=0)
    with pytest.raises(InputError, match="one SQP step"):
        _linear_mpc("rti", N=5, solver="fatrop")
    with pytest.raises(InputError, match="solver"):
        _linear_mpc("full", N=5, solver="nope")


def test_nmpc_on_the_gear_pair_respects_the_torque_limit_and_reports_times():
    from gearctl.optimal.mpc import gear_nmpc, simulate_mpc

    mpc, info = gear_nmpc(Ts=1e-4, horizon=5, harmonics=3, torque_limit=10.5, mode="rti")
    run = simulate_mpc(mpc, info, t_end=2e-3, dt=5e-6, load_step=2.0, quiet=True)
    s = run.summary()
    assert s["n_failed_solves"] == 0 and s["n_samples"] == 20
    assert np.all(np.abs(run.u) <= 10.5 + 1e-9)
    assert np.max(np.abs(run.u)) == pytest.approx(10.5, abs=1e-6)  # the step needs more: active
    assert s["solve_time_p99_s"] >= s["solve_time_mean_s"] > 0
    with pytest.raises(InputError, match="multiple of the plant step"):
        simulate_mpc(mpc, info, t_end=1e-3, dt=3e-6)
