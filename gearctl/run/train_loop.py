"""Robust closed loops of a gear train: the pair's laws, derived on a train, through the pair's loop.

A :class:`~gearctl.models.drivetrain.Drivetrain` gets what the pair has (issue 14):

``baseline``
    PI on the motor speed scaled by the rigid-body inertia seen at the motor,
    ``J = sum_b J_b (w_b / w_motor)^2``, plus the rigid feedforward ``J theta_m_ref'' + T_L_hat / i``
    (:func:`gearctl.sim.controllers.baseline_controller` for a train). It knows nothing of the
    meshes.
``input-shaft``
    The collocated law: the normal form of the controller's train model with output the motor
    angle (relative degree 2), its ``tracking_law`` with the thesis' gains (Ki, Kp) = (4, 40) --
    the pair's ``pinion`` law.
``<body>`` and ``output-shaft``
    The law of an intermediate shaft or of the output shaft: the normal form with that body's
    angle as the output (relative degree r = d + 2 with mesh damping, d the number of meshes
    between the motor and the body: 3 for the intermediate shaft of a two-stage train, 4 for its
    output shaft) and *integral action* on that angle
    (:func:`gearctl.sim.controllers.integral_tracking_law`), so it tracks under an unknown or
    nominal load and a mismatched model: error dynamics of order r + 1 with the thesis' two poles
    (-0.1003 and -39.9 rad/s) and r - 1 poles at :data:`EXTRA_POLE` = -400 rad/s -- for r = 3 that
    is exactly the pair's gear law (:func:`gearctl.sim.controllers.default_gains`).

The controller has its *own* model: the same train with every mesh stiffness scaled by
``stiffness_scale`` (the pair's ``scale:F``): for the input-shaft law (relative degree 2, no
derivative of k) the exact piecewise curve, as the pair's pinion law; for the others a Fourier
series of
:data:`CONTROLLER_HARMONICS` = 10 harmonics (the pair's ``harmonics:10``; smooth, so the normal
form differentiates it -- the output-shaft law of a two-stage train differentiates the last
mesh's stiffness twice). The exact piecewise curve as the model (the pair's "full" for its gear
law) makes the intermediate-shaft law of ``two_stage`` diverge at 0.46 s at every step tried
(5, 2 and 1 us), so it is not used for trains. The plant's damping ratio (mesh damping c = 2 zeta
sqrt(k_mean m_e) of its own mean stiffness), and the load ``known`` (the true T_L(t)) or
``nominal`` (its constant nominal value) -- the same settings as the pair.

The plant is the train with the exact piecewise curve of every mesh (each mesh with its own
period 2 pi / z_driver and phase), and the whole loop is assembled by the pair's
:func:`gearctl.sim.closed_loop.build_closed_loop` and integrated by
:func:`gearctl.sim.integrate.integrate` (compiled RK4, full-rate statistics, the 100 Hz high-pass
ripple filter, divergence checks, Ctrl-C), through a :class:`TrainEnds` view of the train: the
loop's "pinion" is the motor body and its "gear" the load body, with the overall ratio. So the
metrics of a train run are the pair's, with these meanings: ``gear_speed_ripple_*`` the output
shaft's speed error (against the motor reference over the total ratio) through the 100 Hz
high-pass, ``gear_tracking_error_*`` the output angle against the kinematic image of the motor
reference, ``te_*`` the overall transmission error theta_out - theta_motor / i [rad] and
``mesh_force``/``dynamic_factor`` those of the last stage; ``te_per_stage`` adds each mesh's TE
(the driven body's angle lag -delta_j / r_b [rad]) from the stored samples (at least
:data:`gearctl.defaults.MIN_SAMPLES_PER_MESH_PERIOD` per period of the fastest mesh).

Load cases: the thesis' cases 1-3 (:func:`gearctl.sim.loads.case_load`: 20 N*m, 20 + sin, random
19-21 N*m) scaled to the train's load torque (``T_L / 20``: the same +/-5 % variations).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_int, check_positive, check_range
from gearctl.errors import InputError
from gearctl.models.drivetrain import Drivetrain

__all__ = ["CONTROLLER_HARMONICS", "EXTRA_POLE", "LAW_ALIASES", "LOAD_KNOWLEDGE", "TrainEnds",
           "TrainScenario", "build_train_loop", "fastest_mode", "law_names", "resolve_law",
           "scaled_case_load", "simulate_train_case", "stable_step", "train_law_gains"]

#: Poles beyond the thesis' two of an intermediate/output-shaft law (and its integrator) [rad/s].
EXTRA_POLE = -400.0
#: Pair law names accepted for a train: the pinion law is the input-shaft law, the gear law the
#: output-shaft law.
LAW_ALIASES = {"pinion": "input-shaft", "gear": "output-shaft"}
#: What a train's controller may know about the load (an observer is not derived for trains).
LOAD_KNOWLEDGE = ("known", "nominal")
#: Harmonics of each mesh stiffness in a controller's model (module docstring).
CONTROLLER_HARMONICS = 10
#: Version of the computation (part of every cache key).
VERSION = 1


def law_names(train: Drivetrain) -> list[str]:
    """The laws of ``train``: baseline, input-shaft, every intermediate body, output-shaft."""
    inner = [b.name for b in train.bodies if b.name not in (train.motor, train.load)]
    return ["baseline", "input-shaft", *inner, "output-shaft"]


def resolve_law(train: Drivetrain, law: str) -> str:
    """Canonical law name (aliases ``pinion``/``gear`` and the motor/load body names resolved).

    Raises InputError listing the valid names.
    """
    law = LAW_ALIASES.get(law, law)
    if law == train.motor:
        law = "input-shaft"
    elif law == train.load:
        law = "output-shaft"
    valid = law_names(train)
    if law not in valid:
        raise InputError(f"train {train.name!r}: controller {law!r} must be one of {valid} "
                         f"(or {', '.join(LAW_ALIASES)})")
    return law


def _body_of(train: Drivetrain, law: str) -> str:
    return {"baseline": train.motor, "input-shaft": train.motor,
            "output-shaft": train.load}.get(law, law)


# ================================================================== the train seen from its ends
@dataclass(frozen=True)
class _End:
    teeth: int
    base_radius: float
    polar_moment_of_inertia: float
    face_width: float


@dataclass(frozen=True)
class TrainEnds:
    """The train as the pair's loop and integrator see it: motor body = "pinion", load = "gear".

    ``gear_ratio`` is the overall ratio; ``gear.base_radius`` the last stage's driven base radius
    (so the static mesh force T_L / r_b is the last stage's) and ``pinion.base_radius`` that over
    the ratio (so rb1 / rb2 = 1 / i); ``pinion.teeth`` the tooth count that gives, at the motor
    speed, the highest mesh frequency of the train (the storage rate resolves the fastest mesh).
    Inertias are the motor and load bodies'.
    """

    pinion: _End
    gear: _End
    gear_ratio: float

    @classmethod
    def of(cls, train: Drivetrain) -> TrainEnds:
        speeds = train.speed_ratios()
        ratio = 1.0 / speeds[train.load]
        last = [m for m in train.meshes if m.driven == train.load]
        last_m = last[-1] if last else train.meshes[-1]
        rb2 = float(last_m.section.gear.base_radius)
        z_eff = max(m.pair.pinion.teeth * abs(speeds[m.driver]) for m in train.meshes)
        first = train.meshes[0].pair.pinion
        return cls(_End(math.ceil(z_eff - 1e-9), rb2 / ratio, train.body(train.motor).inertia,
                        float(first.face_width)),
                   _End(int(last_m.pair.gear.teeth), rb2, train.body(train.load).inertia,
                        float(last_m.pair.gear.face_width)), ratio)


def _shaft_reference_class() -> Any:
    from gearctl.sim.reference import Reference

    @dataclass(frozen=True)
    class ShaftReference(Reference):
        """The pair's Reference plus any shaft of the train: the motor profile times the shaft's
        kinematic speed ratio, minus its static offset (``offsets``: body -> (ratio, offset))."""

        offsets: tuple[tuple[str, float, float], ...] = ()

        def casadi_vector(self, t: Any, output: str, n: int) -> Any:
            import casadi as ca

            table = {b: (s, o) for b, s, o in self.offsets}
            if output not in table:
                return Reference.casadi_vector(self, t, output, n)
            s, o = table[output]
            # the profile's acceleration is piecewise linear: derivatives of order > 4 vanish
            items = [s * self.profile.casadi(t, k) - (o if k == 0 else 0.0) if k <= 4 else 0.0 * t
                     for k in range(n)]
            return ca.vertcat(*items)

    return ShaftReference


# ================================================================== scenario
@dataclass(frozen=True)
class TrainScenario:
    """One closed-loop run of a train (SI).

    Attributes
    ----------
    train : Drivetrain
    law : str
        :func:`law_names` (or an alias, :data:`LAW_ALIASES`).
    case : int
        Load case 1, 2 or 3 (scaled to the train's load torque, :func:`scaled_case_load`).
    load_knowledge : str
        'known' or 'nominal' (default 'nominal': the controller assumes the nominal load).
    damping_ratio : float or None
        Mesh damping ratio of every stage, plant and controller [-] (None: the train's own).
    stiffness_scale : float
        The controller's mesh stiffness = scale x the plant's [-] (default 1).
    kp, ki : float
        The thesis' error dynamics s^2 + Kp s + Ki [1/s, 1/s^2] (default 40, 4).
    t_end : float
        Horizon [s].
    dt : float or None
        RK4 step [s] (None: :func:`stable_step` of the loop's fastest mode).
    output_rate : float or None
        Storage rate [Hz] (None: resolves the fastest mesh; the headline metrics are full rate).
    speedup : float
        The thesis' run-up profile (400 rad/s at the motor at 3 s) runs this many times faster.
    settling : float
        Time after the run-up before the steady window [s].
    seed : int
        Seed of the random load (case 3).
    controller_harmonics : int
        Harmonics of the Fourier series of each mesh stiffness in the controller's model
        (default :data:`CONTROLLER_HARMONICS`).
    method : str
        'rk4' (fixed step ``dt``) or 'auto' (the compiled adaptive Dormand-Prince 5(4) at
        ``rtol``; the train verdict uses it, see :mod:`gearctl.run.train`).
    rtol : float
        Tolerance of 'auto' [-].
    """

    train: Drivetrain
    law: str = "output-shaft"
    case: int = 1
    load_knowledge: str = "nominal"
    damping_ratio: float | None = None
    stiffness_scale: float = 1.0
    kp: float = 40.0
    ki: float = 4.0
    t_end: float = 2.0
    dt: float | None = None
    output_rate: float | None = None
    speedup: float = 1.0
    settling: float = 0.5
    seed: int = 0
    controller_harmonics: int = CONTROLLER_HARMONICS
    method: str = "rk4"
    rtol: float = 1e-6

    def __post_init__(self) -> None:
        if not isinstance(self.train, Drivetrain):
            raise InputError(f"'train' must be a Drivetrain (got {type(self.train).__name__})")
        object.__setattr__(self, "law", resolve_law(self.train, self.law))
        object.__setattr__(self, "case", check_int("case", self.case, 1, 3))
        lk = "known" if self.load_knowledge == "exact" else self.load_knowledge
        check_in("load_knowledge", lk, LOAD_KNOWLEDGE)
        object.__setattr__(self, "load_knowledge", lk)
        zetas = {m.damping_ratio for m in self.train.meshes}
        if self.damping_ratio is None and len(zetas) == 1 and all(
                m.damping is None for m in self.train.meshes):
            # one ratio for every mesh: the same run as giving it (and the same cache entry)
            object.__setattr__(self, "damping_ratio", float(zetas.pop()))
        if self.damping_ratio is not None:
            object.__setattr__(self, "damping_ratio", check_range(
                "damping_ratio", self.damping_ratio, 0.0, 1.0, high_inclusive=False))
        object.__setattr__(self, "stiffness_scale", check_range(
            "stiffness_scale", self.stiffness_scale, 0.1, 10.0))
        check_positive("kp", self.kp, "1/s")
        check_positive("ki", self.ki, "1/s^2")
        check_range("t_end", self.t_end, 0.0, 1e4, "s", low_inclusive=False)
        if self.dt is not None:
            check_range("dt", self.dt, 1e-9, 1e-3, "s")
        if self.output_rate is not None:
            check_positive("output_rate", self.output_rate, "Hz")
        check_range("speedup", self.speedup, 0.1, 100.0)
        check_range("settling", self.settling, 0.0, 1e3, "s")
        check_in("method", self.method, ("rk4", "auto"))
        check_range("rtol", self.rtol, 1e-10, 1e-2)
        object.__setattr__(self, "controller_harmonics", check_int(
            "controller_harmonics", self.controller_harmonics, 1, 200))

    def profile(self) -> Any:
        """The motor's reference: the thesis' run-up :attr:`speedup` times faster."""
        from gearctl.sim.reference import AccelerationProfile, default_profile

        p = default_profile()
        if self.speedup == 1.0:
            return p
        return AccelerationProfile(tuple(t / self.speedup for t in p.times), tuple(p.values),
                                   p.gain * self.speedup)

    @property
    def steady_start(self) -> float:
        """Start of the steady window [s]: end of the run-up + settling."""
        return float(self.profile().end_of_motion_change) + self.settling

    def key(self) -> dict[str, Any]:
        """Everything that determines the run (cache keys)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "train"}
        out["train"] = _train_key(self.train)
        out["version"] = VERSION
        return out


def _train_key(train: Drivetrain) -> dict[str, Any]:
    s = train.summary()
    s.pop("torque_limit_N_m", None)  # the verdict's flag, not the dynamics: cells stay shared
    s["stiffness"] = [getattr(m.stiffness, "model", repr(m.stiffness)) for m in train.meshes]
    s["stiffness_mean"] = [float(getattr(m.stiffness, "mean", math.nan)) for m in train.meshes]
    s["damping"] = [(m.damping, m.damping_ratio) for m in train.meshes]
    return s


def scaled_case_load(case: int, load_torque: float, duration: float, seed: int = 0) -> Any:
    """The thesis' load case ``case`` scaled from its 20 N*m to ``load_torque`` [N*m]."""
    from gearctl.sim.loads import case_load

    base = case_load(check_int("case", case, 1, 3), duration=max(duration, 0.01), seed=seed)
    f = float(load_torque) / 20.0
    return dataclasses.replace(base, mean=base.mean * f, amplitude=base.amplitude * f,
                               values=tuple(v * f for v in base.values), nominal=base.nominal * f,
                               label=f"case {case} scaled to {load_torque:g} N*m")


def _with_stiffness(train: Drivetrain, scale: float, damping_ratio: float | None,
                    harmonics: int | None = None) -> Drivetrain:
    """The train with every mesh stiffness as the exact piecewise curve (``harmonics`` None: the
    plant) or its ``harmonics``-term Fourier series (a controller's model), times ``scale``."""
    from gearctl.sim.controllers import PiecewiseStiffness, RecurrenceFourier

    meshes = []
    for m in train.meshes:
        k = m.stiffness
        if hasattr(k, "fourier") and hasattr(k, "breaks"):
            k = (PiecewiseStiffness(k, scale) if harmonics is None
                 else RecurrenceFourier(k.fourier(harmonics), scale))
        elif scale != 1.0:
            raise InputError(f"stage {m.name!r}: a stiffness scale needs a MeshStiffness "
                             f"(got {type(k).__name__})")
        zeta = m.damping_ratio if damping_ratio is None else damping_ratio
        meshes.append(dataclasses.replace(m, stiffness=k, damping_ratio=zeta,
                                          damping=m.damping if damping_ratio is None else None))
    return dataclasses.replace(train, meshes=tuple(meshes))


def train_law_gains(law: str, relative_degree: int, kp: float = 40.0, ki: float = 4.0
                    ) -> tuple[float, ...]:
    """Error-dynamics gains [K0..] of a train law (module docstring).

    baseline and input-shaft: (Ki, Kp). A law of relative degree r with integral action: order
    r + 1, the roots of s^2 + Kp s + Ki and r - 1 poles at :data:`EXTRA_POLE`.
    """
    from gearctl.design.pi import ErrorDynamics, gains_from_poles

    if law in ("baseline", "input-shaft"):
        return (float(ki), float(kp))
    r = check_int("relative_degree", relative_degree, 2, 12)
    roots = ErrorDynamics((ki, kp)).poles()
    return tuple(float(g) for g in gains_from_poles([*roots.tolist(), *([EXTRA_POLE] * (r - 1))]))


def _baseline(train: Drivetrain, gains: tuple[float, float]) -> Any:
    import casadi as ca

    from gearctl.sim.closed_loop import Controller

    speeds = train.speed_ratios()
    nb = len(train.bodies)
    J = sum(b.inertia * speeds[b.name] ** 2 for b in train.bodies)
    i = 1.0 / speeds[train.load]
    m = [b.name for b in train.bodies].index(train.motor)
    x = ca.SX.sym("x", 2 * nb)
    yd = ca.SX.sym("yd", 3)
    K = ca.SX.sym("K", 2)
    p = ca.SX.sym("p", 1)
    u = J * (yd[2] + K[1] * (yd[1] - x[nb + m]) + K[0] * (yd[0] - x[m])) + p[0] / i
    law = ca.Function("train_baseline_law", [x, yd, K, p], [u], ["x", "yd", "gains", "p"], ["u"])
    return Controller("baseline", law, "pinion", 2, tuple(gains), np.array([train.load_torque]), 0,
                      None, {"kind": "baseline", "J_rigid": J, "gains": list(gains)},
                      full_state=True)


def _model_law(model: Drivetrain, law: str, kp: float, ki: float) -> tuple[Any, Any]:
    """(Controller, the controller model's system) of a normal-form law."""
    from gearctl.sim.closed_loop import Controller
    from gearctl.sim.controllers import integral_tracking_law

    body = _body_of(model, law)
    system = model.system(body)
    nf = system.normal_form()
    r = int(nf.relative_degree)
    g = train_law_gains(law, r, kp, ki)
    p_values = np.asarray(system.param_values, dtype=float)
    key = {"kind": law, "gains": list(g), "model": _train_key(model), "r": r}
    # the reference of an intermediate or the output shaft: the motor profile times its ratio
    # (ShaftReference; the pair's "gear" reference stops at the 4th derivative, r = 5 needs 5)
    output = "pinion" if law == "input-shaft" else body
    if law == "input-shaft":
        return Controller(law, nf.tracking_law, output, r, g, p_values, 0, system.dynamics, key,
                          full_state=True), system
    lawf, rhs = integral_tracking_law(nf, p_values)
    return Controller(law, lawf, output, r, g, p_values, 0, system.dynamics, key, full_state=True,
                      n_states=1, state_rhs=rhs), system


def build_train_loop(sc: TrainScenario) -> Any:
    """The closed loop of ``sc`` (a :class:`gearctl.sim.closed_loop.ClosedLoop`)."""
    from gearctl.sim.closed_loop import Plant, build_closed_loop

    train = sc.train
    plant_train = _with_stiffness(train, 1.0, sc.damping_ratio)
    psys = plant_train.system("input-shaft")
    names = [b.name for b in train.bodies]
    nb = len(names)
    mi, li = names.index(train.motor), names.index(train.load)
    last = [m for m in psys.metadata["meshes"] if m["driven"] == train.load][-1]
    ends = TrainEnds.of(train)
    plant = Plant(psys.dynamics, np.asarray(psys.param_values, dtype=float), 0,
                  {"theta1": mi, "theta2": li, "omega1": nb + mi, "omega2": nb + li},
                  last["force"], ends, "train",
                  {"train": _train_key(plant_train), "damping_ratio": sc.damping_ratio})
    # a law of relative degree 2 never differentiates k: it knows the exact curve (the pair's
    # pinion law); the others a Fourier series (module docstring)
    exact = sc.law in ("baseline", "input-shaft")
    model = _with_stiffness(train, sc.stiffness_scale, sc.damping_ratio,
                            None if exact else sc.controller_harmonics)
    if sc.law == "baseline":
        controller = _baseline(model, train_law_gains("baseline", 2, sc.kp, sc.ki))
        csys = model.system("input-shaft")
    else:
        controller, csys = _model_law(model, sc.law, sc.kp, sc.ki)
    load = scaled_case_load(sc.case, train.load_torque, sc.t_end, sc.seed)
    speeds = train.speed_ratios()
    # references refer each controlled shaft to its statically deflected position under the
    # nominal load, as the controller's own model predicts it (the pair's gear offset)
    xs, _, _ = model.operating_point(csys, 0.0, float(load.nominal))
    offsets = tuple((b, float(speeds[b]), float(-xs[j])) for j, b in enumerate(names))
    ref_cls = _shaft_reference_class()
    reference = ref_cls(sc.profile(), ends.gear_ratio, 0.0, offsets)
    x_init, _, _ = plant_train.operating_point(psys, 0.0, float(load.evaluate(0.0)))
    return build_closed_loop(plant, controller, reference, load, sc.load_knowledge, 200.0,
                             tuple(x_init.tolist()))


def fastest_mode(loop: Any, n_angles: int = 24) -> float:
    """Largest |eigenvalue| of the closed loop's Jacobian [1/s] over frozen states of a steady run.

    The Jacobian of the loop's right-hand side is evaluated at the statically deflected state
    turned rigidly through ``n_angles`` motor angles spread over several mesh periods (each mesh
    at many phases of its own stiffness; the meshes' periods are incommensurate in general), at
    the time the run-up ends. It covers the mesh modes at their stiffest angles and the laws'
    fast internal modes (-k/c of a damped mesh).
    """
    import casadi as ca

    n = loop.n_states
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n)
    J = ca.Function("train_loop_jacobian", [t, x], [ca.jacobian(loop.rhs(t, x), x)])
    t0 = float(loop.reference.profile.end_of_motion_change)
    # kinematic angle of every body per motor angle (the ShaftReference's table, body order)
    ratios = np.array([s for _, s, _ in loop.reference.offsets])
    nb = ratios.size
    period = 2.0 * math.pi / max(loop.plant.pair.pinion.teeth, 1)  # the fastest mesh's
    x0 = np.asarray(loop.x0, dtype=float)
    lam = 0.0
    for k in range(n_angles):
        # golden-ratio spread over 7 periods of the fastest mesh: every mesh at many phases
        xk = x0.copy()
        xk[:nb] += 7.0 * period * (k * 0.61803398875 % 1.0) * ratios
        vals = np.linalg.eigvals(np.array(J(t0, xk), dtype=float))
        lam = max(lam, float(np.max(np.abs(vals))))
    return lam


def stable_step(lam: float, max_dt: float = 5e-6, factor: float | None = None) -> float:
    """RK4 step [s]: min(max_dt, factor / lam), rounded down to two significant digits.

    ``factor`` defaults to :data:`gearctl.run.stages.RK4_STEP_FACTOR` (1.5; RK4's real-axis
    stability limit is |lambda| dt ~ 2.8).
    """
    from gearctl.run.stages import RK4_STEP_FACTOR, step_for_mode

    return step_for_mode(lam, max_dt, RK4_STEP_FACTOR if factor is None else factor)


def _te_per_stage(train: Drivetrain, x: np.ndarray, t: np.ndarray, t0: float) -> dict[str, Any]:
    names = [b.name for b in train.bodies]
    w = t >= t0 - 1e-12
    out = {}
    for m in train.meshes:
        a, b = names.index(m.driver), names.index(m.driven)
        rb = float(m.section.gear.base_radius)
        te = -(float(m.section.pinion.base_radius) * x[a] - rb * x[b]) / rb
        seg = te[w] if w.sum() >= 2 else te
        out[m.name] = {"te_steady_mean_rad": float(seg.mean()),
                       "te_steady_p2p_rad": float(seg.max() - seg.min()),
                       "te_steady_p2p_m": float((seg.max() - seg.min()) * rb)}
    return out


def simulate_train_case(sc: TrainScenario, desc: str = "", keep_result: bool = False
                        ) -> dict[str, Any]:
    """Run ``sc`` and return its metrics (the pair's :meth:`SimulationResult.metrics` keys, see the
    module docstring for their train meanings) plus ``te_per_stage``, ``tracks``, ``dt_s`` and
    ``fastest_mode_1_per_s``; with ``keep_result`` also ``result`` (the SimulationResult).

    Raises
    ------
    DivergenceError, Interrupted
        As :func:`gearctl.sim.integrate.integrate`.
    """
    from gearctl.run.results import tracks
    from gearctl.sim.cases import result_from_output
    from gearctl.sim.integrate import integrate

    loop = build_train_loop(sc)
    lam = fastest_mode(loop)
    dt = sc.dt if sc.dt is not None else stable_step(lam)
    rate = {} if sc.output_rate is None else {"output_rate": sc.output_rate}
    # divergence: |overall TE| > 0.1 rad (the pair's threshold) or a speed above 100x the top one
    if sc.method == "auto":
        out = integrate(loop, t_end=sc.t_end, method="auto", rtol=sc.rtol, max_speed=4e4,
                        desc=desc or f"train {sc.law}", **rate)
    else:
        out = integrate(loop, t_end=sc.t_end, method="rk4", dt=dt, max_speed=4e4,
                        desc=desc or f"train {sc.law}", **rate)
    res = result_from_output(loop, out, None, label=f"{sc.train.name}: {sc.law}, case {sc.case}")
    res.info["steady_start_s"] = sc.steady_start
    m = dict(res.metrics())
    m["te_per_stage"] = _te_per_stage(sc.train, out.x, out.t, res.steady_start)
    m["tracks"] = tracks("ok", m)
    m["dt_s"] = float(dt) if sc.method == "rk4" else math.nan
    m["method"] = sc.method
    m["rtol"] = float(sc.rtol) if sc.method == "auto" else math.nan
    m["rejected_steps"] = int(out.rejected)
    m["fastest_mode_1_per_s"] = float(lam)
    m["relative_degree"] = int(loop.controller.relative_degree)
    m["gains"] = list(loop.controller.gains)
    m["steps"] = int(out.steps)
    m["steady_start_s"] = float(res.steady_start)
    m["output_rate_Hz"] = float(res.info.get("output_rate_Hz", math.nan))
    if keep_result:
        m["result"] = res
    return m
