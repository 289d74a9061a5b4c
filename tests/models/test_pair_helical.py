"""Helical pairs in the 2-DOF and 6-DOF models: spur limit, axial bearing reaction, energy."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gearctl.errors import InputError
from gearctl.geometry import HelicalPair
from gearctl.models import operating_point, pair2dof, pair6dof

RNG = np.random.default_rng(1415)
K = 1.3e9  # a constant mesh stiffness along the transverse line of action [N/m]


def _k(theta):
    """A mesh-periodic stiffness (23 teeth) as an SX callable [N/m]."""
    import casadi as ca

    return K * (1.0 + 0.2 * ca.cos(23 * theta) + 0.05 * ca.sin(46 * theta))


def _rk4(f, x, dt, n):
    out = [x]
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


@pytest.fixture(scope="module")
def helical0(default_pair):
    return HelicalPair.from_spur(default_pair, 0.0)


@pytest.fixture(scope="module")
def helical15(default_pair):
    return HelicalPair.from_spur(default_pair, math.radians(15.0))


def test_spur_limit_2dof_equations_and_simulation(default_pair, helical0):
    spur, hel = pair2dof(default_pair, _k, output="gear"), pair2dof(helical0, _k, output="gear")
    assert hel.metadata["helical"] and not spur.metadata["helical"]
    p = spur.param_values
    for _ in range(3):
        x = RNG.standard_normal(4) * [1e-2, 1e-2, 400, 200]
        a = np.array(spur.dynamics(x, [7.0], p)).ravel()
        b = np.array(hel.dynamics(x, [7.0], p)).ravel()
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)
        assert float(hel.normal_form().beta(x, p)) == pytest.approx(float(spur.normal_form().beta(x, p)),
                                                                    rel=1e-12)
    assert float(hel.metadata["axial_force"](x, p)) == 0.0
    x0 = operating_point(spur, pinion_speed=300.0)[0]
    traj = [_rk4(lambda x, s=s: np.array(s.dynamics(x, [10.0], p)).ravel(), x0, 2e-6, 150)
            for s in (spur, hel)]
    np.testing.assert_allclose(traj[1], traj[0], rtol=1e-12, atol=1e-14)


def test_spur_limit_6dof_equations_and_simulation(default_pair, helical0):
    spur, hel = pair6dof(default_pair, _k), pair6dof(helical0, _k)
    assert (spur.n, hel.n) == (12, 16)
    keep = [0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13]  # helical state without z1, z2, dz1, dz2
    p = spur.param_values
    for _ in range(3):
        x = RNG.standard_normal(16) * ([1e-2, 1e-2] + [1e-6] * 6 + [400, 200] + [1e-2] * 6)
        a = np.array(spur.dynamics(x[keep], [5.0], p)).ravel()
        b = np.array(hel.dynamics(x, [5.0], p)).ravel()
        np.testing.assert_allclose(b[keep], a, rtol=1e-12, atol=0)
    x0 = operating_point(spur, pinion_speed=300.0)[0]
    xh = np.zeros(16)
    xh[keep] = x0
    t_s = _rk4(lambda x: np.array(spur.dynamics(x, [20.0], p)).ravel(), x0, 1e-6, 150)
    t_h = _rk4(lambda x: np.array(hel.dynamics(x, [20.0], p)).ravel(), xh, 1e-6, 150)
    np.testing.assert_allclose(t_h[:, keep], t_s, rtol=1e-12, atol=1e-16)
    assert np.all(t_h[:, [6, 7, 14, 15]] == 0.0)  # beta = 0: no axial motion


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_axial_bearing_reaction_at_static_equilibrium(default_pair, sign):
    beta = sign * math.radians(15.0)
    hp = HelicalPair.from_spur(default_pair, beta)
    s = pair6dof(hp, _k, axial_bearing_stiffness=(1.5e8, 3e8))
    T2 = 35.0
    x0, u0, p = operating_point(s, pinion_speed=0.0, load_torque=T2, theta1=0.021)
    xdot = np.array(s.dynamics(x0, u0, p)).ravel()
    F = float(s.metadata["mesh_force"](x0, p))
    assert np.max(np.abs(xdot[8:])) < 1e-9 * F / s.metadata["m1"]
    # closed form from the ISO 21771 relations, independent of the geometry code
    g = default_pair.gear
    alpha_t = math.atan(math.tan(g.pressure_angle) / math.cos(beta))
    r_b2 = 0.5 * g.teeth * g.module / math.cos(beta) * math.cos(alpha_t)
    tan_bb = math.tan(abs(beta)) * math.cos(alpha_t)
    F_a = T2 / r_b2 * tan_bb
    assert F == pytest.approx(T2 / r_b2, rel=1e-12)
    assert float(s.metadata["axial_force"](x0, p)) == pytest.approx(F_a, rel=1e-12)
    assert 1.5e8 * x0[6] == pytest.approx(-sign * F_a, rel=1e-12)  # pinion bearing
    assert 3e8 * x0[7] == pytest.approx(sign * F_a, rel=1e-12)  # gear bearing
    assert u0[0] == pytest.approx(T2 * hp.transverse.pinion.base_radius / r_b2, rel=1e-12)


def _energy_rate(s, x, xdot, kb, kz):
    """E = kinetic + bearing springs + (1/2) k delta^2 (constant k); returns (E, dE/dt from xdot)."""
    n = s.f
    q, dq, ddq = x[:n], x[n:], xdot[n:]
    m = s.metadata
    M = np.array([m["J1"], m["J2"], m["m1"], m["m2"], m["m1"], m["m2"], m["m1"], m["m2"]])
    springs = np.r_[kb, kz]
    r1, r2 = m["r1"], m["r2"]
    tb = math.tan(m["base_helix_angle"])
    lever = np.array([r1, -r2, 1, -1, 0, 0, tb, -tb])
    delta, ddelta = lever @ q, lever @ dq
    E = 0.5 * dq @ (M * dq) + 0.5 * springs @ q[2:] ** 2 + 0.5 * K * delta**2
    dE = dq @ (M * ddq) + springs @ (q[2:] * dq[2:]) + K * delta * ddelta
    return E, dE, ddelta


def test_energy_balance_6dof_helical(helical15):
    kb, kz = [4e8, 5e8, 6e8, 7e8], [1.5e8, 2.5e8]
    undamped = pair6dof(helical15, K, damping=0.0, bearing_damping=0.0, axial_bearing_damping=0.0,
                        bearing_stiffness=kb, axial_bearing_stiffness=kz, load=0.0)
    p = undamped.param_values
    x0 = RNG.standard_normal(16) * ([1e-4, 1e-4] + [1e-6] * 6 + [400, 200] + [1e-2] * 6)
    f = lambda x: np.array(undamped.dynamics(x, [0.0], p)).ravel()  # noqa: E731
    traj = _rk4(f, x0, 2e-7, 400)
    energies = [_energy_rate(undamped, x, f(x), kb, kz)[0] for x in traj[::50]]
    assert np.ptp(energies) < 1e-9 * energies[0]
    # with damping: dE/dt = -c_m delta'^2 - sum c_b v^2 (the axial term is in delta')
    cb, cz, c_m = [30.0, 40.0, 50.0, 60.0], [20.0, 25.0], 2000.0
    damped = pair6dof(helical15, K, damping=c_m, bearing_damping=cb, axial_bearing_damping=cz,
                      bearing_stiffness=kb, axial_bearing_stiffness=kz, load=0.0)
    for x in traj[::100]:
        _, dE, ddelta = _energy_rate(damped, x, np.array(damped.dynamics(x, [0.0], p)).ravel(), kb, kz)
        loss = c_m * ddelta**2 + np.r_[cb, cz] @ x[10:] ** 2
        assert dE == pytest.approx(-loss, rel=1e-9)


def test_helical_normal_form_and_bad_input(helical15):
    s = pair6dof(helical15, _k, output="gear", n_harmonics=2)
    assert s.normal_form().relative_degree == 3
    with pytest.raises(InputError, match="axial_bearing_stiffness"):
        pair6dof(helical15, K, axial_bearing_stiffness=(1e8, 1e8, 1e8))
    with pytest.raises(InputError, match="axial_bearing_stiffness"):
        pair6dof(helical15, K, axial_bearing_stiffness=-1.0)
    assert pair2dof(helical15, K).metadata["r1"] == helical15.transverse.pinion.base_radius


def test_cli_simulate_helical(capsys):
    from gearctl.cli import main

    rc = main(["simulate", "--helix-angle", "15deg", "--plant-model", "energy", "--t-end", "0.02",
               "--dt", "5us", "--integrator", "rk4", "--json", "-q"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 4000 and math.isfinite(out["gear_speed_ripple_p2p_rad_per_s"])


def test_plant_stiffness_of_a_helical_pair_follows_the_sliced_curve(helical15):
    """The closed loop's piecewise plant stiffness ends its pieces at the sliced curve's kinks:
    within the 64 slices' own step (0.5 % of the mean), where one piece missed it by 3.5 %."""
    from gearctl.sim.controllers import PiecewiseStiffness
    from gearctl.stiffness import mesh_stiffness

    k = mesh_stiffness(helical15, "energy")
    pw = PiecewiseStiffness(k)
    assert len(pw.pieces) == 4
    th = np.linspace(0.0, k.period, 4001)
    err = np.abs(pw.evaluate(th) - k.evaluate(th)).max() / k.mean
    assert err < 5e-3
