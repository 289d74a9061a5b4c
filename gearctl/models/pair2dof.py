"""2-DOF torsional spur-gear pair with position-dependent mesh stiffness (thesis Eqs. 5.60-5.62).

Equations (SI; r1, r2 base radii, delta = r1 theta1 - r2 theta2 the mesh deflection along the
line of action [m]):

    J1 theta1'' + r1 c_m delta' + r1 k_m(theta1, phi1) delta =  T1
    J2 theta2'' - r2 c_m delta' - r2 k_m(theta1, phi1) delta = -T2

Sign convention: the thesis writes ``+T2`` on the right of Eqs. 5.57/5.61 and calls T2 the
load; here T2 > 0 is a *resisting* load torque on the gear, so it enters with a minus sign (in
steady operation T1 = T2 r1/r2 > 0 and the deflection delta = T2/(r2 k_m) > 0).

Parameters p (``system.param_names``):

    p[0] = T2   load torque on the gear, resisting [N*m]           (default 20)
    p[1] = s    stiffness scale factor: k_m -> s * k_m [-]          (default 1)
    p[2] = phi1 stiffness phase, k_m(theta1 + phi1) [rad]          (default ``phase``)

The mesh damping c_m is a number (not a parameter), so that a zero damping is structurally
zero and the gear output's relative degree becomes 4 exactly.

Helical pairs (:class:`~gearctl.geometry.HelicalPair`): the equations are the same in the
transverse section -- r1, r2 are the *transverse* base radii, delta the deflection along the
transverse line of action and k_m the stiffness along it, which is what the slicing model
(:mod:`gearctl.stiffness.helical`) returns (each slice is a transverse spur section, so no
projection is applied; a stiffness k_n normal to the flank would enter as k_n cos^2(beta_b)).
The mesh force along the transverse line of action F_t = k_m delta + c_m delta' has an axial
component F_a = F_t tan(beta_b) (transverse base helix angle beta_b) that loads the bearings; the
bearings of this model are rigid, so F_a does no work and does not enter the torsional equations.
It is reported as ``metadata["axial_force"]`` (casadi Function (x, p) -> F_a [N]); the 6-DOF model
(:func:`~gearctl.models.pair6dof`) gives the shafts axial freedom.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from gearctl._validate import check_finite, check_range
from gearctl.errors import InputError
from gearctl.models._common import (
    MAX_PINION_SPEED,
    PairConstants,
    check_load,
    check_output,
    helix,
    load_default,
    mesh_damping,
    spur_section,
    stiffness_expression,
)
from gearctl.symbolic.underactuated import UnderactuatedSystem

__all__ = ["PAIR2DOF_PARAMS", "operating_point", "pair2dof"]

PAIR2DOF_PARAMS = ("T2", "s", "phi1")


def _pair_numbers(pair: Any) -> tuple[float, float, float, float, float]:
    pair = spur_section(pair)
    try:
        r1, r2 = float(pair.pinion.base_radius), float(pair.gear.base_radius)
        J1 = float(pair.pinion.polar_moment_of_inertia)
        J2 = float(pair.gear.polar_moment_of_inertia)
        period = float(pair.mesh_period)
    except AttributeError:
        raise InputError(f"'pair' must be a gearctl.geometry.GearPair or HelicalPair (got "
                         f"{type(pair).__name__})") from None
    return r1, r2, J1, J2, period


def pair2dof(
    pair: Any,
    stiffness: Any,
    damping: float | None = None,
    damping_ratio: float = 0.07,
    output: str = "pinion",
    n_harmonics: int = 10,
    load: str | float = "parameter",
    phase: float = 0.0,
    *,
    symbolic_constants: bool = False,
) -> UnderactuatedSystem:
    """Build the 2-DOF pair as an :class:`~gearctl.symbolic.UnderactuatedSystem`.

    Parameters
    ----------
    pair : GearPair or HelicalPair
        Geometry: base radii r1, r2 [m], polar moments J1, J2 [kg*m^2], mesh period [rad] (of the
        transverse section for a helical pair; see the module docstring).
    stiffness : MeshStiffness, FourierSeries, float or callable
        Mesh stiffness along the line of action [N/m]: a ``MeshStiffness`` (its Fourier series
        with ``n_harmonics`` harmonics), a ``FourierSeries``, a constant, or a callable mapping an
        SX angle theta1 + phi1 [rad] to SX stiffness.
    damping : float, optional
        Mesh damping c_m [N*s/m]; default from ``damping_ratio``.
    damping_ratio : float
        zeta [-] of the mean-stiffness mesh mode: c_m = 2 zeta sqrt(k_mean m_e),
        m_e = J1 J2 / (J1 rb2^2 + J2 rb1^2) (default 0.07).
    output : {"pinion", "gear", "mesh-deflection"}
        y = theta1 (collocated, the thesis' choice), theta2 (non-collocated: relative degree 3
        with damping, 4 without) or delta = r1 theta1 - r2 theta2 [m].
    n_harmonics : int
        Harmonics of the Fourier series when ``stiffness`` is a MeshStiffness.
    load : "parameter" or float
        The load torque T2 is always p[0]; a number sets its default value [N*m] (default 20).
    phase : float
        Default stiffness phase phi1 [rad] (p[2]).
    symbolic_constants : bool
        Keep J1, J2, r1, r2 and c_m as symbols (appended to p with their values as defaults) so
        that ``str(normal_form)`` reads like the thesis' formulas; the numbers are the same. A
        zero damping is then only numerically zero (the relative-degree search notes it).

    Returns
    -------
    UnderactuatedSystem
        State x = [theta1, theta2, dtheta1, dtheta2], input u = [T1] [N*m], parameters
        p = [T2, s, phi1]; ``metadata`` holds r1, r2, J1, J2, c_m, k_mean, the mesh period and
        ``stiffness_function`` (casadi Function (theta1, p) -> k_m [N/m]).
    """
    output = check_output(output)
    r1, r2, J1, J2, period = _pair_numbers(pair)
    phase = check_finite("phase", phase, "rad")
    T2_default = load_default(load)

    th = ca.SX.sym("theta", 2)
    q = ca.vertcat(ca.SX.sym("theta1"), ca.SX.sym("theta2"))
    dq = ca.vertcat(ca.SX.sym("dtheta1"), ca.SX.sym("dtheta2"))
    del th
    T2, s, phi1 = ca.SX.sym("T2"), ca.SX.sym("s"), ca.SX.sym("phi1")
    p = ca.vertcat(T2, s, phi1)
    K, k_mean, k_desc = stiffness_expression(stiffness, q[0], phi1, n_harmonics, period)
    km = s * K
    consts0 = PairConstants(r1, r2, J1, J2, k_mean, 0.0, period)
    c_m = mesh_damping(damping, damping_ratio, k_mean, consts0.equivalent_mass)
    consts = PairConstants(r1, r2, J1, J2, k_mean, c_m, period)
    module = float(spur_section(pair).pinion.module)
    T2_default = check_load("load", T2_default, r2, k_mean, module)
    helical, beta_b, _ = helix(pair)

    names = list(PAIR2DOF_PARAMS)
    values = [T2_default, 1.0, phase]
    if symbolic_constants:
        consts_sym = [ca.SX.sym(n) for n in ("J1", "J2", "r1", "r2", "c_m")]
        J1s, J2s, r1s, r2s, cms = consts_sym
        p = ca.vertcat(p, *consts_sym)
        names += ["J1", "J2", "r1", "r2", "c_m"]
        values += [J1, J2, r1, r2, c_m]
    else:
        J1s, J2s, r1s, r2s, cms = J1, J2, r1, r2, c_m
    delta = r1s * q[0] - r2s * q[1]
    ddelta = r1s * dq[0] - r2s * dq[1]
    mesh_force = km * delta + cms * ddelta  # along the line of action [N]
    M = ca.diag(ca.vertcat(J1s, J2s))
    k = ca.vertcat(r1s * mesh_force, -r2s * mesh_force)
    g = ca.vertcat(0, -T2)
    B = ca.SX([[1.0], [0.0]])
    y = {"pinion": q[0], "gear": q[1], "mesh-deflection": delta}[output]

    theta_sym = ca.SX.sym("theta1_eval")
    stiff_fun = ca.Function("mesh_stiffness", [theta_sym, p], [ca.substitute(km, q[0], theta_sym)],
                            ["theta1", "p"], ["k_m"])
    omega_ref = 400.0
    system = UnderactuatedSystem(
        q, dq, M, k, g, B, y, p, values,
        param_names=names,
        aliases=[(km, ("k_m", r"k_m\left(\theta_1 + \phi_1\right)"))],
        # angles ~1 rad, speeds ~ the operating speed: keeps the numerical checks representative
        sample_scale=[1.0, 1.0, omega_ref, omega_ref * r1 / r2],
        name=f"pair2dof[{output}]",
        metadata={"model": "2dof", "output": output, "constants": consts, "r1": r1, "r2": r2,
                  "J1": J1, "J2": J2, "c_m": c_m, "k_mean": k_mean, "period": period,
                  "module": module,
                  "stiffness": k_desc, "stiffness_function": stiff_fun,
                  "mesh_force": ca.Function("mesh_force", [ca.vertcat(q, dq), p], [mesh_force],
                                            ["x", "p"], ["F"]),
                  "helical": helical, "base_helix_angle": beta_b,
                  "axial_force": ca.Function("axial_force", [ca.vertcat(q, dq), p],
                                             [math.tan(beta_b) * mesh_force], ["x", "p"], ["F_a"])},
    )
    return system


def operating_point(system: UnderactuatedSystem, pinion_speed: float = 400.0,
                    load_torque: float | None = None, theta1: float = 0.0,
                    p: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady operating point of a gear-pair model: constant speed, static mesh deflection.

    Parameters
    ----------
    system : UnderactuatedSystem
        Built by :func:`pair2dof` or :func:`~gearctl.models.pair6dof`.
    pinion_speed : float
        Pinion speed Omega1 [rad/s] (default 400); the gear runs at Omega1 r1/r2.
    load_torque : float, optional
        Load T2 [N*m] (default: the system's default p[0]).
    theta1 : float
        Pinion angle [rad] at which the deflection balances the load, delta = T2/(r2 k_m(theta1)).
    p : array_like, optional
        Parameters (default param_values); ``load_torque`` overrides p[0].

    Returns
    -------
    x_op : ndarray (n,)
        State at the operating point.
    u_op : ndarray (1,)
        Balancing pinion torque T1 = T2 r1/r2 [N*m].
    p_op : ndarray (n_p,)
        Parameters used.
    """
    if "constants" not in system.metadata:
        raise InputError("'system' must be a gear-pair model from gearctl.models")
    w1 = check_range("pinion_speed", pinion_speed, -MAX_PINION_SPEED, MAX_PINION_SPEED, "rad/s")
    th1 = check_finite("theta1", theta1, "rad")
    pv = system.param_vector(p)
    c: PairConstants = system.metadata["constants"]
    if load_torque is not None:
        module = system.metadata.get("module")
        pv[0] = (check_load("load_torque", load_torque, c.r2, c.k_mean, module) if module
                 else check_finite("load_torque", load_torque, "N*m"))
    km = float(system.metadata["stiffness_function"](th1, pv))
    delta = pv[0] / (c.r2 * km)
    x = np.zeros(system.n)
    f = system.f
    x[0] = th1
    x[1] = (c.r1 * th1 - delta) / c.r2
    x[f] = w1
    x[f + 1] = w1 * c.r1 / c.r2
    if system.metadata.get("model") == "6dof":
        x = system.metadata["static_state"](x, pv)
    return x, np.array([pv[0] * c.r1 / c.r2]), pv


def natural_frequency(system: UnderactuatedSystem) -> float:
    """Mesh-mode natural frequency sqrt(k_mean / m_e) [rad/s] of a gear-pair model."""
    c: PairConstants = system.metadata["constants"]
    return math.sqrt(c.k_mean / c.equivalent_mass)
