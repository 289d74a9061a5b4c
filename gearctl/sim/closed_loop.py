"""Assembly of the closed loop of thesis Fig. 6.1 as one CasADi SX right-hand side.

Blocks (chapter 6.2): reference profile -> inverse kinematics -> inverse dynamic model (the
controller, with *its own* model of the pair) -> nonlinear plant (the *true* pair) -> error
dynamics (the PI gains inside the tracking law). The plant and the control law are CasADi
Functions handed in (:class:`Plant`, :class:`Controller`); this module only wires them to time,
the reference and the load, so the same assembly serves the 2-DOF and the 6-DOF plant and any law.

The closed-loop state is ``x = [plant state; controller state]`` (the controller state is empty,
or the disturbance observer's one state for ``load_knowledge="estimated"``, followed by the law's
own states ``Controller.n_states``: the gear law's integral of its tracking error).

Disturbance observer (``"estimated"``)
--------------------------------------
The controller's model of the gear reads ``J2 w2' = r2 F_hat(x) - T2``, where ``r2 F_hat`` is the
mesh torque on the gear predicted by the controller's stiffness model. With the observer state
``z`` and ``T2_hat = z - L J2 w2`` the choice ``z' = L (r2 F_hat(x) - T2_hat)`` gives
``T2_hat' = L (T2 - T2_hat)`` when the model is exact: a first-order estimate of the load with
bandwidth ``L`` [rad/s] (default 200 rad/s) that needs no acceleration measurement.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_positive
from gearctl.errors import InputError
from gearctl.sim.loads import Load
from gearctl.sim.reference import Reference

__all__ = ["EXTREME_NAMES", "INTEGRAL_NAMES", "LOAD_KNOWLEDGE", "OUTPUT_NAMES", "ClosedLoop",
           "Controller", "Plant", "RuntimeParams", "build_closed_loop"]

#: What the controller knows about the load torque.
LOAD_KNOWLEDGE = ("known", "nominal", "estimated")

#: Rows of :attr:`ClosedLoop.outputs`. The last three are the tracking errors every law is measured
#: by: gear speed error ``omega2 - omega1_ref/(z2/z1)`` [rad/s], pinion tracking error
#: ``theta1_ref - theta1`` [rad] and gear tracking error ``theta2 - theta1_ref/(z2/z1)`` [rad]
#: (against the kinematic reference, whatever the law itself tracks).
OUTPUT_NAMES = ("te", "omega2", "torque", "mesh_force", "load", "load_estimate", "theta1_ref",
                "omega1_ref", "alpha1_ref", "alpha1", "alpha2", "gear_speed_error",
                "pinion_tracking_error", "gear_tracking_error")
#: Signals whose full-rate minimum and maximum over every storage interval the integrators keep
#: (``ripple`` is the gear speed error through the integrator's high-pass ripple filter, see
#: :mod:`gearctl.sim.integrate`).
EXTREME_NAMES = ("te", "omega2", "torque", "mesh_force", "gear_speed_error",
                 "pinion_tracking_error", "gear_tracking_error", "ripple")
N_EXTREMES = len(EXTREME_NAMES)
#: Integrands whose full-rate integral over every storage interval the integrators keep
#: (``*_sq`` = the square of the signal): means and RMS values come from these.
INTEGRAL_NAMES = ("te", "te_sq", "torque", "torque_sq", "mesh_force", "mesh_force_sq",
                  "gear_speed_error", "gear_speed_error_sq", "ripple", "ripple_sq",
                  "pinion_tracking_error", "gear_tracking_error")
N_INTEGRALS = len(INTEGRAL_NAMES)


@dataclass(frozen=True, eq=False)
class Plant:
    """The true (simulated) gear pair.

    Attributes
    ----------
    dynamics : casadi.Function
        ``(x, u, p) -> xdot``; ``u = [T1]`` pinion torque [N*m].
    p_values : ndarray
        Numerical parameter vector ``p`` (the load slot is overwritten by T2(t)).
    load_index : int
        Index of the load torque T2 in ``p``.
    index : dict
        State indices of ``theta1``, ``theta2``, ``omega1``, ``omega2``.
    mesh_force : casadi.Function
        ``(x, p) -> F`` dynamic mesh force along the line of action [N] (stiffness + damping).
    pair : GearPair
        The pair (radii, tooth counts, inertias).
    name : str
        Label ("2dof", "6dof").
    key : dict
        JSON-able description of everything that determines the plant (cache keys).
    """

    dynamics: Any
    p_values: np.ndarray
    load_index: int
    index: dict[str, int]
    mesh_force: Any
    pair: Any
    name: str = "2dof"
    key: dict[str, Any] = field(default_factory=dict)
    #: Pinion angles in [0, period) where the true stiffness jumps, and its period [rad]
    #: (used by the event-aware adaptive integrator; empty when unknown or smooth).
    stiffness_breaks: tuple[float, ...] = ()
    stiffness_period: float = 0.0

    @property
    def n_states(self) -> int:
        """Number of plant states."""
        return int(self.dynamics.size1_in(0))


@dataclass(frozen=True, eq=False)
class Controller:
    """A control law ``u = law(x_c, yd, gains, p_c)`` acting on measured pinion/gear states.

    Attributes
    ----------
    kind : str
        'baseline', 'pinion' or 'gear'.
    law : casadi.Function
        ``(x, yd, gains, p) -> u``; ``x`` is the controller model's state
        [theta1, theta2, omega1, omega2], ``yd`` the reference and its derivatives
        ``[yd, yd', ..., yd^(r)]`` for :attr:`output`, ``gains`` ``[K0, ..., K_{r-1}]``.
    output : str
        Tracked output: 'pinion' or 'gear'.
    relative_degree : int
        r (2 for the pinion law and the baseline, 3 for the gear law with damping).
    gains : tuple of float
        Error-dynamics gains [K0, ..., K_{r-1}] (s^r + K_{r-1} s^{r-1} + ... + K0).
    p_values : ndarray
        The controller model's parameter vector (its own stiffness is inside the law).
    load_index : int
        Index of the load torque T2 in ``p_values`` (filled with the known/nominal/estimated T2).
    dynamics : casadi.Function or None
        The controller model's ``(x, u, p) -> xdot`` (used by the disturbance observer).
    key : dict
        JSON-able description (cache keys).
    """

    kind: str
    law: Any
    output: str
    relative_degree: int
    gains: tuple[float, ...]
    p_values: np.ndarray
    load_index: int
    dynamics: Any = None
    key: dict[str, Any] = field(default_factory=dict)
    #: True when the law's model has the plant's full state (a 6-DOF law on the 6-DOF plant).
    full_state: bool = False
    #: Number of the law's own states z (the gear law's error integrator; start at 0). With
    #: n_states > 0 the law is ``(x, yd, gains, p, z) -> u`` and ``state_rhs(x, yd, z) -> z'``.
    n_states: int = 0
    state_rhs: Any = None


@dataclass(frozen=True)
class RuntimeParams:
    """Numbers of a closed loop that are runtime inputs of its compiled code, not constants.

    They are carried as constant states appended to the closed-loop state (``x' = 0``; RK4 and
    DOPRI5 keep a state with zero derivative exactly), so one compiled library serves every loop
    of the same structure whatever their values, and the integrators need no extra input
    (:mod:`gearctl.sim.shared`).

    Attributes
    ----------
    names : tuple of str
        Names of the appended states, in order.
    values : tuple of float
        Their values (the initial -- and constant -- state).
    plant_slots, controller_slots : dict of int to str
        Index in ``Plant.p_values`` / ``Controller.p_values`` -> the runtime name that fills it.
    gains : tuple of str
        Names of the error-dynamics gains ``[K0, ...]`` (empty: ``Controller.gains`` baked in).
    gear_offset : str
        Name of the gear reference's offset [rad] (empty: ``Reference.gear_offset`` baked in).
    """

    names: tuple[str, ...] = ()
    values: tuple[float, ...] = ()
    plant_slots: dict[int, str] = field(default_factory=dict)
    controller_slots: dict[int, str] = field(default_factory=dict)
    gains: tuple[str, ...] = ()
    gear_offset: str = ""
    #: Names of the load's mean and amplitude [N*m] (constant and sinusoidal loads) and of the
    #: nominal load the controller assumes (empty: baked in).
    load_mean: str = ""
    load_amplitude: str = ""
    load_nominal: str = ""

    def __post_init__(self) -> None:
        if len(self.names) != len(self.values) or len(set(self.names)) != len(self.names):
            raise InputError("RuntimeParams: 'names' must be distinct and match 'values' in length")
        used = [*self.plant_slots.values(), *self.controller_slots.values(), *self.gains,
                *(n for n in (self.gear_offset, self.load_mean, self.load_amplitude, self.load_nominal)
                  if n)]
        unknown = sorted(set(used) - set(self.names))
        if unknown:
            raise InputError(f"RuntimeParams: unknown name(s) {', '.join(unknown)}")

    def key(self) -> dict[str, Any]:
        """The structure (names and slots, not the values)."""
        return {"names": list(self.names), "plant": sorted(self.plant_slots.items()),
                "controller": sorted(self.controller_slots.items()), "gains": list(self.gains),
                "gear_offset": self.gear_offset, "load": [self.load_mean, self.load_amplitude,
                                                          self.load_nominal]}


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The assembled closed loop ``x' = rhs(t, x)`` with its output map.

    Attributes
    ----------
    rhs : casadi.Function
        ``(t, x) -> xdot``.
    rhs_outputs : casadi.Function
        ``(t, x) -> (xdot, y)`` with ``y`` the rows of :data:`OUTPUT_NAMES` (shared subexpressions,
        so the extremes cost almost nothing inside the integrator).
    n_states : int
        Plant + controller states.
    x0 : ndarray
        Initial state (at rest unless given).
    plant, controller, reference, load : the blocks.
    load_knowledge : str
    key : dict
        JSON-able description of the whole loop (the compiled code's cache key).
    """

    rhs: Any
    rhs_outputs: Any
    n_states: int
    x0: np.ndarray
    plant: Plant
    controller: Controller
    reference: Reference
    load: Load
    load_knowledge: str
    observer_bandwidth: float
    key: dict[str, Any]
    #: Compiled integrator functions of this loop (filled by gearctl.sim.integrate; they call
    #: through shared zero-copy buffers, so one loop must not be integrated by two threads at once:
    #: build one loop per thread).
    compiled: dict[Any, Any] = field(default_factory=dict, repr=False)
    #: Runtime numbers carried as the last ``len(runtime.names)`` constant states (None: none).
    runtime: RuntimeParams | None = None

    def outputs(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Evaluate the output rows at times ``t`` (n,) and states ``x`` (n_states, n) -> (n_y, n).

        Long arrays go through one compiled, mapped function reused chunk by chunk (compiled once
        per loop, cached on disk), short ones through CasADi's virtual machine.
        """
        from gearctl.sim.integrate import evaluate_mapped

        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.asarray(x, dtype=float).reshape(self.n_states, -1)
        return evaluate_mapped(self, "outputs", self.rhs_outputs, [t.reshape(1, -1), x], 1)

    def derivative(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """xdot at times ``t`` (n,) and states ``x`` (n_states, n)."""
        from gearctl.sim.integrate import evaluate_mapped

        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.asarray(x, dtype=float).reshape(self.n_states, -1)
        return evaluate_mapped(self, "rhs", self.rhs, [t.reshape(1, -1), x], 0)


def build_closed_loop(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    load: Load,
    load_knowledge: str = "known",
    observer_bandwidth: float = 200.0,
    x0: Sequence[float] | None = None,
    runtime: RuntimeParams | None = None,
) -> ClosedLoop:
    """Wire plant, controller, reference and load into one SX right-hand side.

    Parameters
    ----------
    plant : Plant
        True pair.
    controller : Controller
        Control law with its own model.
    reference : Reference
        Pinion reference and inverse kinematics.
    load : Load
        True load torque T2(t) on the gear [N*m].
    load_knowledge : str
        'known' (the controller uses the true T2(t)), 'nominal' (``load.nominal``) or 'estimated'
        (disturbance observer, module docstring). 'exact' is accepted for 'known'.
    observer_bandwidth : float
        Observer bandwidth L [rad/s] (only for 'estimated').
    x0 : sequence of float, optional
        Initial plant state (default: at rest, zero deflection).
    runtime : RuntimeParams, optional
        Numbers that become constant states appended to ``x`` instead of constants of the graph
        (gains, parameter slots of the plant and the controller, the gear reference offset):
        the loop then has ``len(runtime.names)`` more states, its right-hand side is the same
        Function for every value, and the values are in ``x0``.
    """
    import casadi as ca

    if load_knowledge == "exact":
        load_knowledge = "known"
    check_in("load_knowledge", load_knowledge, LOAD_KNOWLEDGE)
    observer_bandwidth = check_positive("observer_bandwidth", observer_bandwidth, "rad/s")
    n_p = plant.n_states
    n_obs = 1 if load_knowledge == "estimated" else 0
    n_c = n_obs + int(controller.n_states)
    n_r = len(runtime.names) if runtime is not None else 0
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", n_p + n_c + n_r)
    rt = {name: x[n_p + n_c + i] for i, name in enumerate(runtime.names)} if runtime else {}
    xp = x[:n_p]
    idx = plant.index
    th1, th2, w1, w2 = (xp[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2"))
    xc = xp if controller.full_state else ca.vertcat(th1, th2, w1, w2)

    T2 = _load_expression(load, t, rt, runtime)
    pair = plant.pair
    J2 = pair.gear.polar_moment_of_inertia
    pc_base = ca.DM(np.asarray(controller.p_values, dtype=float))

    def controller_params(T2_value: Any) -> Any:
        pc = ca.SX(pc_base)
        for i, name in (runtime.controller_slots.items() if runtime else ()):
            pc[i] = rt[name]
        pc[controller.load_index] = T2_value
        return pc

    xdot_c: list[Any] = []
    if load_knowledge == "known":
        T2_hat = T2
    elif load_knowledge == "nominal":
        T2_hat = rt[runtime.load_nominal] if runtime is not None and runtime.load_nominal \
            else ca.SX(float(load.nominal))
    else:
        if controller.dynamics is None:
            raise InputError("load_knowledge='estimated' needs a controller with a model "
                             "('dynamics'); the baseline has none")
        z = x[n_p]
        T2_hat = z - observer_bandwidth * J2 * w2
        xd_model = controller.dynamics(xc, 0.0, controller_params(0.0))
        mesh_torque_gear = J2 * xd_model[idx["omega2"] if controller.full_state else 3]
        xdot_c.append(observer_bandwidth * (mesh_torque_gear - T2_hat))

    r = controller.relative_degree
    if runtime is not None and runtime.gear_offset and controller.output == "gear":
        import dataclasses

        yd = dataclasses.replace(reference, gear_offset=0.0).casadi_vector(t, "gear", r + 1)
        yd[0] = yd[0] - rt[runtime.gear_offset]
    else:
        yd = reference.casadi_vector(t, controller.output, r + 1)
    if runtime is not None and runtime.gains:
        if len(runtime.gains) != len(controller.gains):
            raise InputError(f"RuntimeParams: {len(runtime.gains)} gains for a law with "
                             f"{len(controller.gains)}")
        gains = ca.vertcat(*(rt[g] for g in runtime.gains))
    else:
        gains = ca.DM(np.asarray(controller.gains, dtype=float))
    if controller.n_states:
        zc = x[n_p + n_obs:n_p + n_c]
        u = controller.law(xc, yd, gains, controller_params(T2_hat), zc)
        xdot_c.append(controller.state_rhs(xc, yd, zc))
    else:
        u = controller.law(xc, yd, gains, controller_params(T2_hat))

    pp = ca.SX(ca.DM(np.asarray(plant.p_values, dtype=float)))
    for i, name in (runtime.plant_slots.items() if runtime else ()):
        pp[i] = rt[name]
    pp[plant.load_index] = T2
    xdot_p = plant.dynamics(xp, u, pp)
    xdot = ca.vertcat(xdot_p, *xdot_c, ca.SX.zeros(n_r))

    ratio = pair.gear_ratio
    te = th2 - th1 / ratio
    F = plant.mesh_force(xp, pp)
    ref1 = reference.casadi_vector(t, "pinion", 3)
    y = ca.vertcat(te, w2, u, F, T2, T2_hat, ref1, xdot_p[idx["omega1"]], xdot_p[idx["omega2"]],
                   w2 - ref1[1] / ratio, ref1[0] - th1, th2 - ref1[0] / ratio)
    # common subexpressions: the controller's and the plant's stiffness/mesh force often coincide
    xdot_y = ca.cse(ca.vertcat(xdot, y))
    xdot, y = xdot_y[:xdot.shape[0]], xdot_y[xdot.shape[0]:]
    rhs = ca.Function("closed_loop_rhs", [t, x], [xdot], ["t", "x"], ["xdot"])
    rhs_out = ca.Function("closed_loop_rhs_out", [t, x], [xdot, y], ["t", "x"], ["xdot", "y"])

    x_init = initial_state(n_p, n_c, x0, idx, n_obs, float(load.nominal), observer_bandwidth * J2,
                           runtime)
    key = {"plant": plant.key, "controller": controller.key, "load": load.key(),
           "reference": {"profile": reference.profile.summary(), "ratio": reference.ratio,
                         "gear_offset": reference.gear_offset},
           "load_knowledge": load_knowledge, "observer_bandwidth": observer_bandwidth}
    if runtime is not None:
        key["runtime"] = runtime.key()
    return ClosedLoop(rhs, rhs_out, n_p + n_c + n_r, x_init, plant, controller, reference, load,
                      load_knowledge, observer_bandwidth, key, runtime=runtime)


def initial_state(n_p: int, n_c: int, x0: Sequence[float] | None, index: dict[str, int], n_obs: int,
                  nominal: float, observer_gain: float, runtime: RuntimeParams | None = None) -> np.ndarray:
    """The closed loop's initial state: ``x0`` (plant, or plant + controller; default at rest),
    the observer at the nominal load (``T2_hat(0) = nominal``; ``observer_gain`` = L J2 [kg*m^2/s])
    and the runtime numbers at the end."""
    n_r = len(runtime.names) if runtime is not None else 0
    x_init = np.zeros(n_p + n_c + n_r)
    if runtime is not None:
        x_init[n_p + n_c:] = np.asarray(runtime.values, dtype=float)
    if x0 is not None:
        x0a = np.asarray(x0, dtype=float).ravel()
        if x0a.size not in (n_p, n_p + n_c):
            raise InputError(f"'x0' must have {n_p} (or {n_p + n_c}) entries (got {x0a.size})")
        x_init[: x0a.size] = x0a
    if n_obs and (x0 is None or np.asarray(x0).size == n_p):
        x_init[n_p] = nominal + observer_gain * x_init[index["omega2"]]
    return x_init


def _load_expression(load: Load, t: Any, rt: dict[str, Any], runtime: RuntimeParams | None) -> Any:
    """T2(t), with the mean and amplitude of a constant or sinusoidal load as runtime numbers
    when ``runtime`` names them (the same operations as ``Load.casadi``)."""
    import math

    import casadi as ca

    if runtime is None or not runtime.load_mean:
        return load.casadi(t)
    if load.kind == "constant":
        return rt[runtime.load_mean] + 0.0 * t
    if load.kind == "sinusoid" and runtime.load_amplitude:
        return rt[runtime.load_mean] + rt[runtime.load_amplitude] * ca.sin(
            2 * math.pi * load.frequency * t + load.phase)
    raise InputError(f"RuntimeParams: a runtime load mean needs a constant or sinusoidal load "
                     f"(got {load.kind!r})")
