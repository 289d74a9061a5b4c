"""The two views of a law's periodic dynamics at constant pinion speed, as PeriodicSystems.

``internal``
    The law's internal (zero) dynamics from :mod:`gearctl.symbolic`'s normal form of the 2-DOF
    pair with the *true* plant stiffness: the output follows its reference exactly (constant
    speed ``w``) and the internal coordinates ``eta`` evolve under the linearizing law. For the
    pinion law this is the gear riding on the mesh spring with the pinion pinned to its
    reference, ``J2 theta2'' = rb2 (k(theta1)(rb1 theta1 - rb2 theta2) + c_m delta') - T2`` -- a
    damped Hill equation. Parameters ``q = [c_m, s]``: the mesh damping [N*s/m] (from the damping
    ratio) and the scale s of the true stiffness, both symbolic, so a chart over either is one
    compiled function mapped over all cells.
``closed_loop``
    The whole loop of :func:`gearctl.sim.cases.build_loop` (plant, the law with its own model,
    load knowledge, observer) with the reference ``theta1_ref = theta_start + w t``. The blocks
    come from ``build_loop``; they are wired here once more with a *symbolic* speed ``w``
    (``build_closed_loop`` bakes the reference into its function), the same way as
    :func:`gearctl.sim.closed_loop.build_closed_loop` does -- a test checks both right-hand sides
    agree. ``q = [s]`` scales the true plant's stiffness (the law keeps its own model: a
    controller-plant mismatch). The damping ratio is a number inside the blocks: each value is
    one more build.

The true stiffness jumps where the contact number changes: each smooth piece of the piecewise
(Chebyshev) curve is continued smoothly beyond its ends (:class:`PieceStiffness`) and used on its
own segment of the period, so every segment's vector field is smooth and the jumps are handled
by event location and saltation matrices (:mod:`gearctl.stability.floquet`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gearctl.errors import InputError
from gearctl.models._common import spur_section
from gearctl.stability.floquet import PeriodicSystem

__all__ = ["VIEWS", "PieceStiffness", "closed_loop_system", "internal_system", "loop_config"]

VIEWS = ("internal", "closed_loop")


class PieceStiffness:
    """One smooth piece of a :class:`~gearctl.sim.controllers.PiecewiseStiffness`, continued.

    ``casadi(theta, phase) = scale * poly_j(theta + phase + offset - unwrap)``: the Chebyshev
    polynomial of piece ``j`` without the floor reduction and the ``if_else`` selection, so it is
    smooth for every angle (valid on ``[lo_j, hi_j] + unwrap``).

    Attributes
    ----------
    mean : float
        The whole curve's mean (times its scale) [N/m], so damping from a damping ratio is the
        one of the true curve.
    """

    def __init__(self, pw: Any, j: int, unwrap: float = 0.0):
        self.pw, self.j, self.unwrap = pw, int(j), float(unwrap)
        self.mean = float(pw.mean)
        self.period = float(pw.period)
        self.model = getattr(pw, "model", "mesh")

    def casadi(self, theta: Any, phase: Any = 0.0) -> Any:
        """Smooth CasADi expression of the piece [N/m]."""
        import casadi as ca

        t = theta + phase + self.pw.offset - self.unwrap
        return self.pw.scale * self.pw._piece_value(self.j, t, ca)

    def evaluate(self, theta: Any, phase: float = 0.0) -> np.ndarray:
        """The *whole* curve in numpy [N/m] (numeric uses such as the static gear lag must see the
        true curve, not the continuation of one piece)."""
        return np.asarray(self.pw.evaluate(theta, phase), dtype=float)

    def piece(self, theta: Any, phase: float = 0.0) -> np.ndarray:
        """The continued piece in numpy [N/m] (what :meth:`casadi` evaluates)."""
        t = np.asarray(theta, dtype=float) + phase + self.pw.offset - self.unwrap
        return self.pw.scale * np.asarray(self.pw._piece_value(self.j, t, np), dtype=float)

    def key(self) -> dict[str, Any]:
        """Cache-key description."""
        return {"piece": self.j, "unwrap": self.unwrap, **self.pw.key()}


def _segments(pw: Any) -> tuple[list[tuple[int, float]], tuple[float, ...], float]:
    """Segments (piece index, unwrap) of one period starting mid piece 0, their end angles and
    the start angle theta_start [rad]."""
    P = pw.period
    lo0, hi0, _ = pw.pieces[0]
    theta_start = 0.5 * (lo0 + hi0)
    segs = [(j, 0.0) for j in range(len(pw.pieces))] + [(0, P)]
    events = tuple(float(hi) for _, hi, _ in pw.pieces)
    return segs, events, theta_start


def _piecewise(curve: Any, scale: float = 1.0) -> Any:
    from gearctl.sim.controllers import PiecewiseStiffness

    if not (hasattr(curve, "breaks") and hasattr(curve, "evaluate") and hasattr(curve, "period")):
        raise InputError("the stability analysis needs the plant stiffness as a MeshStiffness "
                         f"(a curve with breaks; got {type(curve).__name__})")
    return PiecewiseStiffness(curve, scale=scale)


def loop_config(controller: str = "pinion", **scenario_kwargs: Any) -> Any:
    """The :class:`~gearctl.sim.cases.SimulationConfig` the analysis is about.

    ``scenario`` keywords as for :func:`gearctl.sim.cases.scenario`; the load is replaced by its
    nominal constant value (a periodic orbit needs a periodic load), the plant must be '2dof'.
    """
    from gearctl import defaults
    from gearctl.sim.cases import scenario
    from gearctl.sim.loads import constant_load

    kw = dict(scenario_kwargs)
    kw.setdefault("plant_model", defaults.PLANT_MODEL)
    kw.setdefault("damping_ratio", defaults.DAMPING_RATIO)
    kw.setdefault("load_knowledge", defaults.LOAD_KNOWLEDGE)
    if kw.get("plant", "2dof") != "2dof":
        raise InputError(f"the stability analysis supports plant='2dof' (got {kw.get('plant')!r})")
    cfg = scenario(controller=controller, **kw)
    load = constant_load(float(cfg.load.nominal))
    return cfg.evolve(load=load, case=None)


def _true_curve(cfg: Any) -> Any:
    from gearctl.sim.cases import _curve

    return _curve(cfg.plant_stiffness, cfg.pair, cfg.plant_model)


def _shift_for(names: list[str], P: float, ratio: float) -> np.ndarray:
    out = np.zeros(len(names))
    for i, nm in enumerate(names):
        if nm in ("theta1", "q1"):
            out[i] = P
        elif nm in ("theta2", "q2"):
            out[i] = P / ratio
    return out


def _omega_max(pieces: tuple[Any, ...], guess: Any, w: float, q: np.ndarray,
               bounds: Sequence[float], theta_start: float, shift: np.ndarray) -> float:
    """Largest |eigenvalue| of the Jacobian of each segment inside its own angular range (sets
    the RK4 step size; outside its range a piece's polynomial continuation means nothing)."""
    import casadi as ca

    f = pieces[0]
    n = int(f.size1_in(1))
    t, x, ws, qs = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("w"), ca.SX.sym("q", f.size1_in(3))
    best = 0.0
    x0 = np.asarray(guess(w, q), dtype=float)
    for j, seg in enumerate(pieces):
        jac = ca.Function("j", [t, x, ws, qs], [ca.jacobian(seg(t, x, ws, qs), x)])
        for th in np.linspace(bounds[j], bounds[j + 1], 5):
            frac = (th - theta_start) / (bounds[-1] - bounds[0])
            A = np.array(jac((th - theta_start) / w, x0 + frac * shift, w, q), dtype=float)
            if np.all(np.isfinite(A)):
                best = max(best, float(np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)))
    return best


def internal_system(cfg: Any) -> PeriodicSystem:
    """The law's internal dynamics at constant speed as a PeriodicSystem (module docstring).

    Parameters
    ----------
    cfg : SimulationConfig
        From :func:`loop_config` ('pinion' or 'gear' law; the baseline has no internal dynamics).

    Returns
    -------
    PeriodicSystem
        State eta (the normal form's internal coordinates); ``q = [c_m, s]``.
    """
    import casadi as ca

    from gearctl.models import pair2dof
    from gearctl.models._common import PairConstants

    if cfg.controller == "baseline":
        raise InputError("the baseline law does not linearize the pair, so it has no internal "
                         "dynamics: use view='closed_loop'")
    pw = _piecewise(_true_curve(cfg))
    segs, events, theta_start = _segments(pw)
    pair = spur_section(cfg.pair)  # a helical pair: its transverse section (the 2-DOF model's)
    ratio = float(pair.gear_ratio)
    P = pw.period
    T2 = float(cfg.load.nominal)
    output = cfg.controller  # 'pinion' or 'gear'
    grid = (np.arange(8192) + 0.5) * (P / 8192)
    lag = T2 * float(np.mean(1.0 / pw.evaluate(grid))) / pair.gear.base_radius**2
    t, w = ca.SX.sym("t"), ca.SX.sym("w")
    q = ca.SX.sym("q", 2)
    fields, angle_fun, nf0, sys0 = [], None, None, None
    for j, unwrap in segs:
        system = pair2dof(pair, PieceStiffness(pw, j, unwrap), damping_ratio=cfg.damping_ratio,
                          output=output, symbolic_constants=True)
        nf = system.normal_form()
        names = list(system.param_names)
        pv = ca.SX(ca.DM(system.param_vector(None)))
        pv[names.index("T2")] = T2
        pv[names.index("s")] = q[1]
        pv[names.index("c_m")] = q[0]
        r = int(nf.relative_degree)
        theta_ref = theta_start + w * t
        if output == "pinion":
            yd = [theta_ref, w] + [0.0] * (r - 1)
        else:
            offset = lag  # the static lag build_loop's gear reference is offset by
            yd = [theta_ref / ratio - offset, w / ratio] + [0.0] * (r - 1)
        yd = ca.vertcat(*yd)
        eta = ca.SX.sym("eta", nf.n_eta)
        fields.append(ca.Function(f"internal_{j}", [t, eta, w, q], [nf.zero_dynamics(eta, yd, pv)]))
        if angle_fun is None:
            x_full = nf.reconstruct_state(eta, yd, pv)
            angle_fun = ca.Function("angle", [t, eta, w, q], [x_full[0]])
            nf0, sys0 = nf, system
    assert nf0 is not None and sys0 is not None
    eta_names = list(nf0.eta_names)
    shift = _shift_for(eta_names, P, ratio)
    consts: PairConstants = sys0.metadata["constants"]
    c_nominal = float(sys0.metadata["c_m"])
    r1, r2 = consts.r1, consts.r2

    def guess(wv: float, qv: np.ndarray) -> np.ndarray:
        s = float(qv[1])
        k0 = float(pw.evaluate(np.array([theta_start]))[0]) * s
        delta = T2 / (r2 * k0)
        if output == "gear":
            th2 = theta_start / ratio - lag
            th1 = (delta + r2 * th2) / r1
        else:
            th1 = theta_start
            th2 = (r1 * th1 - delta) / r2
        full = {"theta1": th1, "theta2": th2, "dtheta1": wv, "dtheta2": wv / ratio}
        return np.array([full[nm] for nm in eta_names])

    def modes(qv: np.ndarray) -> np.ndarray:
        s = float(qv[1]) if np.size(qv) > 1 else 1.0
        k = pw.mean * s
        return np.array([math.sqrt(k * r2**2 / consts.J2), math.sqrt(k * r1**2 / consts.J1),
                         math.sqrt(k / consts.equivalent_mass)])

    w_ref = 400.0
    q_nom = np.array([c_nominal, 1.0])
    pieces = tuple(fields)
    wmax = _omega_max(pieces, guess, w_ref, q_nom, [theta_start, *events, theta_start + P],
                      theta_start, shift)
    info = {"view": "internal", "controller": cfg.controller,
            "plant_model": getattr(pw, "model", cfg.plant_model),
            "internal_coordinates": eta_names, "c_m_nominal_N_s_per_m": c_nominal,
            "k_mean_N_per_m": pw.mean, "m_e_kg": consts.equivalent_mass,
            "rb1_m": r1, "rb2_m": r2, "J1_kg_m2": consts.J1, "J2_kg_m2": consts.J2,
            "teeth": int(pair.pinion.teeth), "load_N_m": T2,
            "pinned_gear_mode_rad_per_s": float(modes(q_nom)[0]),
            "free_mesh_mode_rad_per_s": float(modes(q_nom)[2])}
    return PeriodicSystem(pieces, angle_fun, events, P, theta_start, shift, tuple(eta_names),
                          ("c_m", "s"), guess, max(wmax, float(modes(q_nom).max())), modes, info)


def damping_coefficient(system: PeriodicSystem, damping_ratio: float) -> float:
    """c_m [N*s/m] of a damping ratio for the internal view: 2 zeta sqrt(k_mean m_e)."""
    info = system.info
    return 2.0 * float(damping_ratio) * math.sqrt(info["k_mean_N_per_m"] * info["m_e_kg"])


# ------------------------------------------------------------------------------ closed loop
def _loop_rhs(loop: Any, theta_start: float) -> Any:
    """``(t, x, w, q) -> xdot`` of ``loop``'s blocks with the constant-speed reference
    ``theta_start + w t`` and the true stiffness scaled by q[0] (mirrors build_closed_loop)."""
    import casadi as ca

    plant, controller = loop.plant, loop.controller
    n_p = plant.n_states
    n_obs = 1 if loop.load_knowledge == "estimated" else 0
    n_z = int(getattr(controller, "n_states", 0) or 0)  # the law's own states (an integrator)
    n_c = n_obs + n_z
    if loop.n_states != n_p + n_c:
        raise InputError(f"the closed-loop view knows the plant, observer and law states; this "
                         f"loop has {loop.n_states - n_p - n_c} other state(s)")
    t, w = ca.SX.sym("t"), ca.SX.sym("w")
    x = ca.SX.sym("x", n_p + n_c)
    q = ca.SX.sym("q", 1)
    xp = x[:n_p]
    idx = plant.index
    th1, th2, w1, w2 = (xp[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2"))
    xc = xp if controller.full_state else ca.vertcat(th1, th2, w1, w2)
    T2 = loop.load.casadi(t)
    J2 = plant.pair.gear.polar_moment_of_inertia
    pc_base = ca.DM(np.asarray(controller.p_values, dtype=float))

    def controller_params(value: Any) -> Any:
        pc = ca.SX(pc_base)
        pc[controller.load_index] = value
        return pc

    xdot_c = []
    L = loop.observer_bandwidth
    if loop.load_knowledge == "known":
        T2_hat = T2
    elif loop.load_knowledge == "nominal":
        T2_hat = ca.SX(float(loop.load.nominal))
    else:
        z = x[n_p]
        T2_hat = z - L * J2 * w2
        xd_model = controller.dynamics(xc, 0.0, controller_params(0.0))
        mesh_torque_gear = J2 * xd_model[idx["omega2"] if controller.full_state else 3]
        xdot_c.append(L * (mesh_torque_gear - T2_hat))
    r = controller.relative_degree
    ref = loop.reference
    theta = theta_start + w * t
    if controller.output == "gear":
        yd = [theta / ref.ratio - ref.gear_offset, w / ref.ratio]
    else:
        yd = [theta, w]
    yd = ca.vertcat(*(yd + [0.0] * (r + 1 - 2)))
    gains = ca.DM(np.asarray(controller.gains, dtype=float))
    if n_z:
        zc = x[n_p + n_obs:]
        u = controller.law(xc, yd, gains, controller_params(T2_hat), zc)
        xdot_c.append(controller.state_rhs(xc, yd, zc))
    else:
        u = controller.law(xc, yd, gains, controller_params(T2_hat))
    pp = ca.SX(ca.DM(np.asarray(plant.p_values, dtype=float)))
    pp[plant.load_index] = T2
    pp[1] = pp[1] * q[0]  # pair2dof's stiffness scale s
    xdot = ca.vertcat(plant.dynamics(xp, u, pp), *xdot_c)
    return ca.Function("loop_rhs", [t, x, w, q], [xdot], ["t", "x", "w", "q"], ["xdot"])


def closed_loop_system(cfg: Any) -> PeriodicSystem:
    """The whole closed loop of ``cfg`` at constant speed as a PeriodicSystem (module docstring).

    Returns
    -------
    PeriodicSystem
        State = the loop's state (plant [theta1, theta2, omega1, omega2] + observer); ``q = [s]``.
    """
    import casadi as ca

    from gearctl.models import operating_point, pair2dof
    from gearctl.sim.cases import _curve, build_loop
    from gearctl.sim.controllers import parse_stiffness_spec

    curve = _true_curve(cfg)
    pw = _piecewise(curve)
    segs, events, theta_start = _segments(pw)
    spec = parse_stiffness_spec(cfg.controller_stiffness)
    if spec.phase != 0.0:
        raise InputError("the closed-loop stability view does not support a controller phase "
                         "error (its stiffness would jump at other angles than the plant's)")
    ctrl_pw = None
    if cfg.controller != "baseline" and spec.harmonics is None:
        ccurve = cfg.controller_stiffness_curve
        if ccurve is None:
            ccurve = _curve(None, cfg.pair, cfg.controller_model) if cfg.controller_model else curve
        ctrl_pw = _piecewise(ccurve, spec.scale)
        if len(ctrl_pw.breaks) != len(pw.breaks) or not np.allclose(ctrl_pw.breaks, pw.breaks,
                                                                     atol=1e-12):
            raise InputError("the controller's stiffness model jumps at other angles than the "
                             "plant's: not supported by the closed-loop stability view")
    fields = []
    loop0 = None
    for j, unwrap in segs:
        kw: dict[str, Any] = {"plant_stiffness": PieceStiffness(pw, j, unwrap)}
        if ctrl_pw is not None:
            kw["controller_stiffness"] = PieceStiffness(ctrl_pw, j, unwrap)
        loop = build_loop(cfg.evolve(**kw))
        fields.append(_loop_rhs(loop, theta_start))
        if loop0 is None:
            loop0 = loop
    assert loop0 is not None
    n = loop0.n_states
    idx = loop0.plant.index
    t, x, w, q = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("w"), ca.SX.sym("q", 1)
    angle = ca.Function("angle", [t, x, w, q], [x[idx["theta1"]]])
    pair = spur_section(cfg.pair)  # a helical pair: its transverse section (the 2-DOF model's)
    ratio = float(pair.gear_ratio)
    n_obs = 1 if cfg.load_knowledge == "estimated" else 0
    names = (["theta1", "theta2", "omega1", "omega2"] + (["observer"] if n_obs else [])
             + [f"law_state{i}" for i in range(n - 4 - n_obs)])
    shift = np.zeros(n)
    shift[idx["theta1"]] = pw.period
    shift[idx["theta2"]] = pw.period / ratio
    T2 = float(cfg.load.nominal)
    system2 = pair2dof(pair, pw, damping_ratio=cfg.damping_ratio, output="pinion")
    consts = system2.metadata["constants"]

    def guess(wv: float, qv: np.ndarray) -> np.ndarray:
        pv = system2.param_vector(None)
        pv[1] = float(qv[0])
        xo = operating_point(system2, pinion_speed=wv, load_torque=T2, theta1=theta_start, p=pv)[0]
        out = np.zeros(n)
        for nm in ("theta1", "theta2", "omega1", "omega2"):
            out[idx[nm]] = xo[{"theta1": 0, "theta2": 1, "omega1": 2, "omega2": 3}[nm]]
        if n_obs:
            out[4] = T2 + loop0.observer_bandwidth * pair.gear.polar_moment_of_inertia * wv / ratio
        return out  # the law's own states (an error integral) start at 0

    def modes(qv: np.ndarray) -> np.ndarray:
        s = float(qv[0]) if np.size(qv) else 1.0
        k = pw.mean * s
        return np.array([math.sqrt(k * consts.r2**2 / consts.J2),
                         math.sqrt(k * consts.r1**2 / consts.J1),
                         math.sqrt(k / consts.equivalent_mass)])

    pieces = tuple(fields)
    w_ref = 400.0
    wmax = _omega_max(pieces, guess, w_ref, np.array([1.0]),
                      [theta_start, *events, theta_start + pw.period], theta_start, shift)
    info = {"view": "closed_loop", "controller": cfg.controller,
            "plant_model": getattr(pw, "model", cfg.plant_model),
            "load_knowledge": cfg.load_knowledge, "damping_ratio": cfg.damping_ratio,
            "k_mean_N_per_m": pw.mean, "teeth": int(pair.pinion.teeth), "load_N_m": T2,
            "gains": list(loop0.controller.gains),
            "pinned_gear_mode_rad_per_s": float(modes(np.array([1.0]))[0]),
            "free_mesh_mode_rad_per_s": float(modes(np.array([1.0]))[2])}
    return PeriodicSystem(pieces, angle, events, pw.period, theta_start, shift, tuple(names),
                          ("s",), guess, max(wmax, float(modes(np.array([1.0])).max())), modes,
                          info)
