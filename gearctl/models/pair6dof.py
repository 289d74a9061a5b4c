"""6-DOF spur-gear pair on elastic bearings with backlash, friction and transmission error.

Thesis Eqs. 5.49-5.54 (after Kahraman & Singh). Coordinates (SI):
q = [theta1, theta2, y1, y2, x1, x2]: rotations [rad], translations along the line of action (y)
and across it (x) [m]. With the dynamic transmission error along the line of action

    delta = r1 theta1 - r2 theta2 + y1 - y2 - e(theta1)

and the mesh force F = k_m(theta1, phi1) g(delta) + c_m g'(delta) delta' [N]:

    J1 theta1'' + r1 F                      =  T1 - F_f R1
    J2 theta2'' - r2 F                      = -T2 - F_f R2
    m1 y1'' + F + c_by1 y1' + k_by1 y1      = 0
    m2 y2'' - F + c_by2 y2' + k_by2 y2      = 0
    m1 x1'' + c_bx1 x1' + k_bx1 x1          =  F_f
    m2 x2'' + c_bx2 x2' + k_bx2 x2          = -F_f

Choices where the thesis is silent or inconsistent (see docs/symbolic.md):

* Eq. 5.52 prints ``+ c_m (...)`` for the gear; the mesh force on the gear is the reaction of the
  one on the pinion, so both stiffness *and* damping terms enter with a minus sign.
* Backlash g(delta): a smoothed dead zone of half-width b,
  ``g(d) = eps [softplus((d - b)/eps) - softplus((-d - b)/eps)]`` -> d - b above b, d + b below
  -b, 0 inside; ``eps`` = ``backlash_smoothing`` (default b/20). b = 0 gives g(d) = d exactly.
  The damping acts only in contact (multiplied by g'(delta), which is 1 without backlash).
* Friction: one effective tooth contact at s = s_A + rb1 * wrap(theta1 + phi1) on the line of
  action (distance from N1; wrap to one mesh period) with arms R1 = s, R2 = N1N2 - s, normal
  load N = F, sliding speed v_s = theta1' R1 - theta2' R2 and
  ``F_f = mu N tanh(v_s / v_f)`` (smooth Coulomb, ``friction_velocity`` v_f). Signs as printed
  in Eqs. 5.49-5.54. Default mu = 0 (p[4]).
* Transmission error: a mesh-periodic profile error e(theta1) = e_a sin(h 2 pi (theta1 + phi1)/P)
  (h = ``te_harmonic``), so the system stays autonomous; e_a is p[3] (default 0).

Parameters p (``system.param_names``): [T2 (N*m, resisting load), s (stiffness scale),
phi1 (rad), e_a (m), mu (-)].

Helical pairs (:class:`~gearctl.geometry.HelicalPair`): 8 degrees of freedom,
q = [theta1, theta2, y1, y2, x1, x2, z1, z2] with the axial translations z1, z2 [m] of both gears
on axial bearings (k_bz1, k_bz2, c_bz1, c_bz2). r1, r2 are the transverse base radii, k_m the
stiffness along the transverse line of action (the slicing model's result; a flank-normal
stiffness k_n would enter as k_n cos^2(beta_b)), and the contact displacement along that line
gains the axial term of the inclined contact lines::

    delta = r1 theta1 - r2 theta2 + y1 - y2 + h tan(beta_b) (z1 - z2) - e(theta1)

    m1 z1'' + c_bz1 z1' + k_bz1 z1 + h tan(beta_b) F = 0
    m2 z2'' + c_bz2 z2' + k_bz2 z2 - h tan(beta_b) F = 0

beta_b the transverse base helix angle, h = +1 for a right-hand pinion and -1 for a left-hand
one (z counted positive along the common axis direction in which the right-hand pinion's flank
normal has its axial component); F is the mesh force along the transverse line of action, so
the axial mesh force is F_a = F tan(beta_b) on each gear, opposite on the two, carried by the
axial bearings: at static equilibrium |k_bz1 z1| = |k_bz2 z2| = T2 tan(beta_b) / r2. The force
field is the gradient of (1/2) k_m delta^2, so the undamped model conserves energy. Assumed,
not modelled: no tilting (the moment r F_a of the axial force about an axis across the shaft is
taken by the bearings without rotation), no axial coupling of friction, and the slicing
model's own assumptions (:mod:`gearctl.stiffness.helical`). With beta = 0 the z equations
decouple and the other twelve states are the spur model's exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from gearctl._validate import check_finite, check_int, check_positive
from gearctl.errors import InputError
from gearctl.models._common import (
    PairConstants,
    check_load,
    check_output,
    helix,
    load_default,
    mesh_damping,
    spur_section,
    stiffness_expression,
)
from gearctl.models.pair2dof import _pair_numbers
from gearctl.symbolic.underactuated import UnderactuatedSystem

__all__ = ["PAIR6DOF_PARAMS", "pair6dof"]

PAIR6DOF_PARAMS = ("T2", "s", "phi1", "e_a", "mu")

#: Default radial bearing stiffness [N/m] (rolling-element bearings of this size: 1e8-1e9).
DEFAULT_BEARING_STIFFNESS = 5e8
#: Default bearing damping ratio [-] of each mass on its bearing.
DEFAULT_BEARING_DAMPING_RATIO = 0.05
#: Default axial bearing stiffness of a helical pair's gears [N/m]: rolling bearings are
#: axially softer than radially (deep-groove and angular-contact bearings of this size:
#: 1e8-5e8 N/m); an assumption, as is the radial value.
DEFAULT_AXIAL_BEARING_STIFFNESS = 2e8


def _four(name: str, value: Any, unit: str, allow_zero: bool) -> list[float]:
    vals = [value] * 4 if np.ndim(value) == 0 else list(value)
    if len(vals) != 4:
        raise InputError(f"'{name}' must be a number or 4 numbers (y1, y2, x1, x2) [{unit}] "
                         f"(got {len(vals)})")
    return [check_positive(name, v, unit, allow_zero=allow_zero) for v in vals]


def _pair_of(name: str, value: Any, unit: str, allow_zero: bool) -> list[float]:
    vals = [value] * 2 if np.ndim(value) == 0 else list(value)
    if len(vals) != 2:
        raise InputError(f"'{name}' must be a number or 2 numbers (z1, z2) [{unit}] (got {len(vals)})")
    return [check_positive(name, v, unit, allow_zero=allow_zero) for v in vals]


def _softplus(z: ca.SX) -> ca.SX:
    return ca.fmax(z, 0) + ca.log1p(ca.exp(-ca.fabs(z)))


def pair6dof(
    pair: Any,
    stiffness: Any,
    damping: float | None = None,
    damping_ratio: float = 0.07,
    output: str = "pinion",
    n_harmonics: int = 10,
    load: str | float = "parameter",
    phase: float = 0.0,
    *,
    bearing_stiffness: float | Sequence[float] = DEFAULT_BEARING_STIFFNESS,
    bearing_damping: float | Sequence[float] | None = None,
    bearing_damping_ratio: float = DEFAULT_BEARING_DAMPING_RATIO,
    backlash: float = 0.0,
    backlash_smoothing: float | None = None,
    friction: float = 0.0,
    friction_velocity: float = 0.01,
    te_amplitude: float = 0.0,
    te_harmonic: int = 1,
    axial_bearing_stiffness: float | Sequence[float] = DEFAULT_AXIAL_BEARING_STIFFNESS,
    axial_bearing_damping: float | Sequence[float] | None = None,
) -> UnderactuatedSystem:
    """Build the 6-DOF pair (thesis Eqs. 5.49-5.54) as an UnderactuatedSystem.

    Parameters
    ----------
    pair, stiffness, damping, damping_ratio, output, n_harmonics, load, phase
        As in :func:`~gearctl.models.pair2dof` (mesh stiffness [N/m], c_m [N*s/m], ...).
    bearing_stiffness : float or 4 floats
        k_by1, k_by2, k_bx1, k_bx2 [N/m] (default 5e8).
    bearing_damping : float or 4 floats, optional
        c_by1, c_by2, c_bx1, c_bx2 [N*s/m]; default 2 zeta_b sqrt(k_b m_i).
    bearing_damping_ratio : float
        zeta_b [-] (default 0.05).
    backlash : float
        Half-width b of the dead zone [m] (default 0: no backlash).
    backlash_smoothing : float, optional
        Smoothing length eps of the dead zone [m] (default b/20).
    friction : float
        Default friction coefficient mu [-] (p[4], default 0).
    friction_velocity : float
        Sliding speed v_f of the smooth sign tanh(v_s/v_f) [m/s].
    te_amplitude : float
        Default transmission-error amplitude e_a [m] (p[3], default 0).
    te_harmonic : int
        Harmonic h of the mesh frequency of e(theta1).
    axial_bearing_stiffness : float or 2 floats
        k_bz1, k_bz2 [N/m] of a helical pair's axial bearings (default 2e8); ignored for a spur
        pair.
    axial_bearing_damping : float or 2 floats, optional
        c_bz1, c_bz2 [N*s/m]; default 2 zeta_b sqrt(k_bz m_i) with ``bearing_damping_ratio``.

    Returns
    -------
    UnderactuatedSystem
        State x = [q; dq] (12; 16 for a helical pair, with z1, z2), input u = [T1] [N*m],
        p = [T2, s, phi1, e_a, mu]. ``metadata["axial_force"]`` is F_a = F tan(beta_b) [N]
        (0 for a spur pair), ``metadata["helical"]`` says which.
    """
    output = check_output(output)
    r1, r2, J1, J2, period = _pair_numbers(pair)
    helical, beta_b, hand = helix(pair)
    pair = spur_section(pair)  # transverse section of a helical pair (beta_b kept above)
    m1, m2 = float(pair.pinion.mass), float(pair.gear.mass)
    phase = check_finite("phase", phase, "rad")
    T2_default = load_default(load)
    kb = _four("bearing_stiffness", bearing_stiffness, "N/m", allow_zero=False)
    zb = check_positive("bearing_damping_ratio", bearing_damping_ratio, allow_zero=True)
    masses = [m1, m2, m1, m2]
    cb = ([2 * zb * math.sqrt(k * m) for k, m in zip(kb, masses)] if bearing_damping is None
          else _four("bearing_damping", bearing_damping, "N*s/m", allow_zero=True))
    b = check_positive("backlash", backlash, "m", allow_zero=True)
    eps = (b / 20.0 if b > 0 else 0.0) if backlash_smoothing is None else check_positive(
        "backlash_smoothing", backlash_smoothing, "m")
    mu0 = check_positive("friction", friction, allow_zero=True)
    vf = check_positive("friction_velocity", friction_velocity, "m/s")
    ea0 = check_finite("te_amplitude", te_amplitude, "m")
    h = check_int("te_harmonic", te_harmonic, minimum=1)
    kz = _pair_of("axial_bearing_stiffness", axial_bearing_stiffness, "N/m", allow_zero=False)
    cz = ([2 * zb * math.sqrt(k * m) for k, m in zip(kz, (m1, m2))] if axial_bearing_damping is None
          else _pair_of("axial_bearing_damping", axial_bearing_damping, "N*s/m", allow_zero=True))

    names = ["theta1", "theta2", "y1", "y2", "x1", "x2"] + (["z1", "z2"] if helical else [])
    nq = len(names)
    q = ca.vertcat(*[ca.SX.sym(n) for n in names])
    dq = ca.vertcat(*[ca.SX.sym("d" + n) for n in names])
    th1, th2, y1, y2, x1, x2 = (q[i] for i in range(6))
    w1, w2, vy1, vy2, vx1, vx2 = (dq[i] for i in range(6))
    tb = hand * math.tan(beta_b)  # h tan(beta_b): axial lever of the inclined contact lines
    T2, s, phi1, e_a, mu = (ca.SX.sym(n) for n in PAIR6DOF_PARAMS)
    p = ca.vertcat(T2, s, phi1, e_a, mu)

    K, k_mean, k_desc = stiffness_expression(stiffness, th1, phi1, n_harmonics, period)
    km = s * K
    c_m = mesh_damping(damping, damping_ratio, k_mean,
                       PairConstants(r1, r2, J1, J2, k_mean, 0.0, period).equivalent_mass)
    consts = PairConstants(r1, r2, J1, J2, k_mean, c_m, period)
    T2_default = check_load("load", T2_default, r2, k_mean, float(pair.pinion.module))

    arg = h * 2.0 * math.pi * (th1 + phi1) / period
    e = e_a * ca.sin(arg)
    de = e_a * ca.cos(arg) * (h * 2.0 * math.pi / period) * w1
    delta = r1 * th1 - r2 * th2 + y1 - y2 - e
    ddelta = r1 * w1 - r2 * w2 + vy1 - vy2 - de
    if helical:
        delta = delta + tb * (q[6] - q[7])
        ddelta = ddelta + tb * (dq[6] - dq[7])
    if b > 0:
        g_d = eps * (_softplus((delta - b) / eps) - _softplus((-delta - b) / eps))
        # g'(delta) = sigmoid((delta - b)/eps) + sigmoid((-delta - b)/eps): 1 in contact, 0 in the gap
        gate = 0.5 * (2.0 + ca.tanh(0.5 * (delta - b) / eps) + ca.tanh(0.5 * (-delta - b) / eps))
    else:
        g_d, gate = delta, 1.0
    F = km * g_d + c_m * gate * ddelta

    s_A, _ = pair.path_of_contact
    n1n2 = float(pair.line_of_action_length)
    wrapped = (th1 + phi1) - period * ca.floor((th1 + phi1) / period)
    R1 = float(s_A) + r1 * wrapped
    R2 = n1n2 - R1
    v_s = w1 * R1 - w2 * R2
    Ff = mu * F * ca.tanh(v_s / vf)

    M = ca.diag(ca.vertcat(J1, J2, m1, m2, m1, m2))
    kvec = ca.vertcat(
        r1 * F + Ff * R1,
        -r2 * F + Ff * R2,
        F + cb[0] * vy1 + kb[0] * y1,
        -F + cb[1] * vy2 + kb[1] * y2,
        cb[2] * vx1 + kb[2] * x1 - Ff,
        cb[3] * vx2 + kb[3] * x2 + Ff,
    )
    g = ca.vertcat(0, -T2, 0, 0, 0, 0)
    if helical:
        M = ca.diag(ca.vertcat(J1, J2, m1, m2, m1, m2, m1, m2))
        kvec = ca.vertcat(kvec, tb * F + cz[0] * dq[6] + kz[0] * q[6],
                          -tb * F + cz[1] * dq[7] + kz[1] * q[7])
        g = ca.vertcat(g, 0, 0)
    B = ca.SX.zeros(nq, 1)
    B[0] = 1.0
    y = {"pinion": th1, "gear": th2, "mesh-deflection": delta}[output]

    x_sym = ca.vertcat(q, dq)
    theta_sym = ca.SX.sym("theta1_eval")
    stiff_fun = ca.Function("mesh_stiffness", [theta_sym, p], [ca.substitute(km, th1, theta_sym)],
                            ["theta1", "p"], ["k_m"])
    g_fun = ca.Function("backlash", [x_sym, p], [g_d, km, e])

    def static_state(x: np.ndarray, pv: np.ndarray) -> np.ndarray:
        """Bearing deflections and theta2 such that the mesh force balances the load T2 = p[0]."""
        out = np.array(x, dtype=float)
        force = pv[0] / r2
        out[2], out[3] = -force / kb[0], force / kb[1]
        out[4] = out[5] = 0.0
        out[nq + 2:] = 0.0
        axial = 0.0
        if helical:  # the axial bearings carry F_a = F tan(beta_b)
            out[6], out[7] = -tb * force / kz[0], tb * force / kz[1]
            axial = tb * (out[6] - out[7])
        _, kv, ev = (float(v) for v in g_fun(out, pv))
        d = _dead_zone_inverse(force / kv, b, eps)
        out[1] = (r1 * out[0] - d + out[2] - out[3] + axial - ev) / r2
        return out

    return UnderactuatedSystem(
        q, dq, M, kvec, g, B, y, p, [T2_default, 1.0, phase, ea0, mu0],
        param_names=list(PAIR6DOF_PARAMS),
        aliases=[(km, ("k_m", r"k_m\left(\theta_1 + \phi_1\right)"))],
        sample_scale=([1.0, 1.0] + [1e-5] * (nq - 2) + [400.0, 400.0 * r1 / r2] + [1e-2] * (nq - 2)),
        name=f"pair6dof[{output}]",
        metadata={"model": "6dof", "output": output, "constants": consts, "r1": r1, "r2": r2,
                  "J1": J1, "J2": J2, "m1": m1, "m2": m2, "c_m": c_m, "k_mean": k_mean,
                  "period": period, "stiffness": k_desc, "stiffness_function": stiff_fun,
                  "bearing_stiffness": kb, "bearing_damping": cb, "backlash": b,
                  "backlash_smoothing": eps, "friction_velocity": vf, "te_harmonic": h,
                  "static_state": static_state, "module": float(pair.pinion.module),
                  "mesh_force": ca.Function("mesh_force", [x_sym, p], [F], ["x", "p"], ["F"]),
                  "helical": helical, "base_helix_angle": beta_b,
                  "axial_bearing_stiffness": kz if helical else [],
                  "axial_bearing_damping": cz if helical else [],
                  "axial_force": ca.Function("axial_force", [x_sym, p], [math.tan(beta_b) * F],
                                             ["x", "p"], ["F_a"])},
    )


def _dead_zone_inverse(target: float, b: float, eps: float) -> float:
    """delta with g(delta) = target for the smoothed dead zone (Newton; exact for b = 0)."""
    if b == 0:
        return target
    sig = lambda z: 0.5 * (1.0 + math.tanh(0.5 * z))  # noqa: E731
    sp = lambda z: max(z, 0.0) + math.log1p(math.exp(-abs(z)))  # noqa: E731
    d = target + math.copysign(b, target) if target != 0 else 0.0
    for _ in range(100):
        gv = eps * (sp((d - b) / eps) - sp((-d - b) / eps))
        dg = sig((d - b) / eps) + sig((-d - b) / eps)
        step = (gv - target) / dg
        d -= step
        if abs(step) <= 1e-15 * max(abs(d), 1e-30):
            break
    return d
