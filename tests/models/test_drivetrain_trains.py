"""Two- and three-stage trains (issue 14.3): relative degrees derived by hand, energy, bad input.

Hand derivation (rigid shafts, bodies a -> b -> c, meshes 1: a-b, 2: b-c, angles positive in
each body's drive sense, delta_1 = r_a th_a - r_b1 th_b, delta_2 = r_b2 th_b - r_c th_c,
F_j = k_j delta_j + c_j delta_j'):

    J_c th_c'' = r_c F_2 - T_L
    J_b th_b'' = r_b1 F_1 - r_b2 F_2
    J_a th_a'' = -r_a F_1 + u

Output y = th_c. With mesh damping: y'' holds th_b' (through c_2 delta_2'), y''' holds th_b''
and so th_a' (through c_1 delta_1'), y'''' holds th_a'' and so u: r = 4 with
alpha = r_a r_b1 r_b2 r_c c_1 c_2 / (J_a J_b J_c). Without damping each mesh costs two
derivatives instead of one: r = 6, alpha = r_a r_b1 r_b2 r_c k_1 k_2 / (J_a J_b J_c).
For the intermediate shaft y = th_b: r = 3 (alpha = r_b1 r_a c_1 / (J_a J_b)) with damping,
r = 4 (alpha = r_b1 r_a k_1 / (J_a J_b)) without.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gearctl.errors import InputError
from gearctl.geometry import GearPair, SpurGear
from gearctl.models.drivetrain import Body, Drivetrain, Mesh, Shaft
from gearctl.models.train_config import load_train, train_from_dict

EXAMPLES = Path(__file__).resolve().parents[2] / "gearctl" / "examples"
RNG = np.random.default_rng(143)


def _pair(m, z1, z2, b=20e-3):
    return GearPair(SpurGear(module=m, teeth=z1, face_width=b, bore_diameter=20e-3),
                    SpurGear(module=m, teeth=z2, face_width=b, bore_diameter=20e-3))


def _two_stage(k1, k2, zeta, load=50.0):
    p1, p2 = _pair(3e-3, 20, 50), _pair(4e-3, 20, 63)
    bodies = (Body("a", 6e-4), Body("b", 8e-3), Body("c", 0.1))
    meshes = (Mesh("s1", p1, "a", "b", k1, damping_ratio=zeta),
              Mesh("s2", p2, "b", "c", k2, damping_ratio=zeta))
    return Drivetrain(bodies, meshes, motor="a", load="c", load_torque=load,
                      total_ratio=2.5 * 3.15, name="t2")


def _radii(train):
    m1, m2 = train.meshes
    return (m1.pair.pinion.base_radius, m1.pair.gear.base_radius, m2.pair.pinion.base_radius,
            m2.pair.gear.base_radius)


@pytest.mark.parametrize("zeta", [0.07, 0.0])
def test_two_stage_relative_degree_and_alpha_by_hand(zeta):
    k1, k2 = 4e8, 6e8
    train = _two_stage(k1, k2, zeta)
    ra, rb1, rb2, rc = _radii(train)
    Ja, Jb, Jc = (b.inertia for b in train.bodies)
    c1, c2 = (m["c"] for m in train.system("output-shaft").metadata["meshes"])
    if zeta == 0.0:
        assert c1 == c2 == 0.0
    for output, r_expected, alpha_hand in (
            ("output-shaft", 4 if zeta else 6,
             ra * rb1 * rb2 * rc * (c1 * c2 if zeta else k1 * k2) / (Ja * Jb * Jc)),
            ("b", 3 if zeta else 4, rb1 * ra * (c1 if zeta else k1) / (Ja * Jb))):
        sys = train.system(output)
        nf = sys.normal_form()
        assert nf.relative_degree == r_expected, output
        assert len(nf.eta_indices) == sys.n - r_expected
        for _ in range(3):
            x = RNG.standard_normal(sys.n) * np.r_[np.ones(3), 400 * np.array([1, 0.4, 0.127])]
            assert float(nf.alpha(x, sys.param_values)) == pytest.approx(alpha_hand, rel=1e-10)


def test_three_stage_example_relative_degrees():
    train = load_train(EXAMPLES / "three_stage.toml")
    # damped meshes: one derivative per mesh after the first two -> r = 2 + stages downstream
    assert train.system("output-shaft").normal_form().relative_degree == 5
    assert train.system("shaft3").normal_form().relative_degree == 4
    assert train.system("shaft2").normal_form().relative_degree == 3
    assert train.system("input-shaft").normal_form().relative_degree == 2
    assert train.summary()["total_ratio"] == pytest.approx(15.75, rel=1e-12)


def _energy(train, sys, x, k_of):
    n = len(train.bodies)
    q, dq = x[:n], x[n:]
    J = np.array([b.inertia for b in train.bodies])
    E = 0.5 * np.sum(J * dq**2)
    idx = {b.name: i for i, b in enumerate(train.bodies)}
    for j, m in enumerate(train.meshes):
        a, b = idx[m.driver], idx[m.driven]
        d = m.pair.pinion.base_radius * q[a] - m.pair.gear.base_radius * q[b]
        E += 0.5 * k_of[j](q[a]) * d**2
    return E


def test_undamped_unloaded_two_stage_conserves_energy():
    """Constant stiffness: E = kinetic + mesh springs is conserved exactly; with a varying
    stiffness k(theta_a) the force k delta is not the gradient of 1/2 k delta^2, so
    dE/dt = 1/2 k'(theta_a) theta_a' delta^2 per mesh (parametric excitation), and E(t) - E(0)
    must equal that integral."""
    z1 = 20
    kc = (4e8, 6e8)
    for varying in (False, True):
        if varying:
            stiff = (lambda t: kc[0] * (1 + 0.3 * ca.cos(z1 * t)),
                     lambda t: kc[1] * (1 + 0.2 * ca.sin(20 * t)))
            k_of = (lambda t: kc[0] * (1 + 0.3 * np.cos(z1 * t)),
                    lambda t: kc[1] * (1 + 0.2 * np.sin(20 * t)))
        else:
            stiff = kc
            k_of = (lambda t: kc[0], lambda t: kc[1])
        train = _two_stage(*stiff, zeta=0.0, load=0.0)
        sys = train.system("output-shaft")
        ra, rb1, rb2, rc = _radii(train)
        x = sys.x
        d1 = ra * x[0] - rb1 * x[1]
        d2 = rb2 * x[1] - rc * x[2]
        dk = [ca.jacobian(ca.SX(stiff[j](x[j])) if varying else ca.SX(0), x[j]) for j in (0, 1)]
        work = 0.5 * (dk[0] * x[3] * d1**2 + dk[1] * x[4] * d2**2)
        rhs_f = ca.Function("rhs", [x], [ca.vertcat(
            ca.substitute(sys.xdot, ca.vertcat(sys.u, sys.p), ca.DM([0.0, *sys.param_values])),
            work)])

        def rhs(t, z, rhs_f=rhs_f):
            return np.array(rhs_f(z[:6]), dtype=float).reshape(-1)

        x0 = np.array([1e-5, 0.0, 0.0, 400.0, 160.0 + 3.0, 50.79])
        # 5 ms: ~30 periods of the fastest mesh mode, ~40 mesh periods of stage 1
        sol = solve_ivp(rhs, (0.0, 0.005), np.r_[x0, 0.0], method="DOP853", rtol=1e-12,
                        atol=1e-14)
        E0 = _energy(train, sys, x0, k_of)
        E1 = _energy(train, sys, sol.y[:6, -1], k_of)
        W = sol.y[6, -1]
        assert abs(E1 - E0 - W) < 1e-9 * E0
        if not varying:
            assert W == 0.0
        else:  # the parametric work is not negligible: the check has teeth
            assert abs(W) > 1e-6 * E0


def test_train_from_example_two_stage_summary():
    train = load_train("two_stage")
    s = train.summary()
    assert s["total_ratio"] == pytest.approx(7.875, rel=1e-12)
    assert [st["center_distance_m"] for st in s["stages"]] == pytest.approx([0.105, 0.166])
    sys = train.system("output-shaft")
    x, u, p = train.operating_point(sys, 400.0)
    # static balance: mesh forces T_m / r_a and T_L / r_c (rigid-kinematics stiffness)
    F = [float(m["force"](x, p)) for m in sys.metadata["meshes"]]
    ra = train.meshes[0].pair.pinion.base_radius
    rc = train.meshes[1].pair.gear.base_radius
    assert F[0] == pytest.approx(u[0] / ra, rel=1e-9)
    assert F[1] == pytest.approx(100.0 / rc, rel=1e-9)
    xdot = np.array(sys.dynamics(x, u, p), dtype=float).reshape(-1)
    assert np.max(np.abs(xdot[3:])) < 1e-6 * 400


def _example_dict():
    return tomllib.loads((EXAMPLES / "two_stage.toml").read_text())


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["train"]["stages"][1].update(driver="nowhere"), ["stage 'stage2'", "nowhere"]),
    (lambda d: d["train"]["bodies"].append({"name": "loose", "extra_inertia": 1e-3}),
     ["'loose'", "not connect"]),
    (lambda d: d["train"]["stages"][0].update(center_distance="106mm"),
     ["stage 'stage1'", "center_distance", "105"]),
    (lambda d: d["train"]["stages"][1].update(module=["4mm", "5mm"]),
     ["stage 'stage2'", "mismatched modules"]),
    (lambda d: d["train"]["stages"][0].update(ratio=2.0), ["stage 'stage1'", "ratio"]),
    (lambda d: d["train"].update(total_ratio=8.0), ["7.875", "total_ratio", "stage1 2.5"]),
    (lambda d: d["train"]["stages"][0].update(helix_angle="15deg"),  # helical: a is m_n z / 2cos(b)
     ["stage 'stage1'", "beta 15 deg", "108.704 mm"]),
    (lambda d: d["train"]["stages"][0].update(modul="3mm"), ["stage 'stage1'", "unknown key"]),
])
def test_bad_trains_name_the_stage(mutate, words):
    d = copy.deepcopy(_example_dict())
    mutate(d)
    with pytest.raises(InputError) as exc:
        train_from_dict(d)
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_bad_python_objects():
    p = _pair(3e-3, 20, 50)
    with pytest.raises(InputError, match="inertia"):
        Body("a", -1.0)
    with pytest.raises(InputError, match="shaft 'x'"):
        Shaft("x", ("a", "a"), 1e4)
    with pytest.raises(InputError, match=r"stage 's1'.*driver body 'z'"):
        Drivetrain((Body("a", 1e-3), Body("b", 1e-2)), (Mesh("s1", p, "z", "b", 1e8),),
                   motor="a", load="b")
    tr = Drivetrain((Body("a", 1e-3), Body("b", 1e-2)), (Mesh("s1", p, "a", "b", 1e8),),
                    motor="a", load="b")
    with pytest.raises(InputError, match="output"):
        tr.system("nothing")
    assert math.isclose(tr.summary()["total_ratio"], 2.5)


def test_torsional_shaft_adds_two_to_the_relative_degree():
    """A flexible coupling between the output gear and the load: the load's angle sees the
    undamped coupling spring (two more derivatives) behind the damped meshes."""
    p1, p2 = _pair(3e-3, 20, 50), _pair(4e-3, 20, 63)
    bodies = (Body("a", 6e-4), Body("b", 8e-3), Body("c", 0.01), Body("load", 0.1))
    tr = Drivetrain(bodies, (Mesh("s1", p1, "a", "b", 4e8), Mesh("s2", p2, "b", "c", 6e8)),
                    motor="a", load="load", shafts=(Shaft("coupling", ("c", "load"), 2e4),))
    assert tr.system("output-shaft").normal_form().relative_degree == 6
    assert tr.system("c").normal_form().relative_degree == 4
