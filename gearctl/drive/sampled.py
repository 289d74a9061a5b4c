"""The sampled-data closed loop: a digital law at Ts around the continuous plant, compiled.

The blocks are those of :func:`gearctl.sim.cases.build_loop` (plant, law, reference, load); only
the wiring differs from :mod:`gearctl.sim.closed_loop`, because a digital drive holds its torque:

at each sample instant t_k = k Ts
    1. the sensors read the shaft angles (exact, or an encoder: count-interval centre of
       ``floor(theta / q + noise)``, q = 2 pi / counts) and the speeds (exact, or backward
       differences of the readings through a discrete first-order low-pass);
    2. the law computes ``u_k = law(x_meas, y_d(t_k), gains, T2_hat(t_k))``;
    3. the command held over [t_k, t_{k+1}) is ``u_k`` (delay 0) or ``u_{k-1}`` (delay 1), after
       the rate limit ``|u - u_prev| <= R Ts`` and the saturation ``|u| <= T_max``;
between samples
    4. the plant and the current loop (first-order lag, bandwidth f_c; its output clipped to
       ``T_max`` again) are integrated by RK4 at the step ``dt`` (Ts/dt steps per sample).

Everything discrete (held command, delayed command, last readings, speed filters) is part of
the accumulator of one CasADi ``mapaccum`` over the samples of a chunk, with the RK4 substeps
folded inside; the chunk is JIT-compiled once (cached on disk) and called from Python once per
~10,000 steps, like the continuous loop. Full-rate extremes (TE, gear speed, applied torque,
mesh force) are kept per stored interval, so the usual :class:`~gearctl.sim.result.SimulationResult`
metrics apply unchanged. The adaptive integrator is not used (every sample instant would be an
event). With an observer (:mod:`gearctl.drive.observers`) the law acts on the estimate
updated at t_k from the readings; the prediction uses the command held over the previous sample
(the current-loop lag is not in the observer's model).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._progress import progress
from gearctl.drive.options import DriveOptions, samples_per_step
from gearctl.errors import DivergenceError, InputError

__all__ = ["SampledLoop", "SampledResult", "build_sampled_loop", "simulate_sampled"]

#: Discrete states: held/delayed command, last applied command, last readings, filtered speeds.
DISCRETE_STATES = ("u_pending", "u_last", "theta1_read_prev", "theta2_read_prev",
                   "omega1_filtered", "omega2_filtered")
#: Full-rate statistics kept per stored interval, as the continuous integrators keep them
#: (gearctl.sim.closed_loop.EXTREME_NAMES / INTEGRAL_NAMES): minima and maxima of ...
STAT_EXTREMES = ("te", "omega2", "torque", "mesh_force", "gear_speed_error",
                 "pinion_tracking_error", "gear_tracking_error", "ripple")
#: ... and integrals (``*_sq``: of the square) of these, by the rectangle rule per RK4 step.
STAT_INTEGRALS = ("te", "te_sq", "torque", "torque_sq", "mesh_force", "mesh_force_sq",
                  "gear_speed_error", "gear_speed_error_sq", "ripple", "ripple_sq",
                  "pinion_tracking_error", "gear_tracking_error")
N_EXT = len(STAT_EXTREMES)
N_INT = len(STAT_INTEGRALS)
#: The ripple: the gear speed error through a 2nd-order Butterworth high-pass (two states
#: integrated with the plant), as gearctl.sim.integrate defines it.
N_AUX = 2


def _ripple_filter() -> tuple[float, float]:
    """(cutoff [Hz], damping ratio) of the continuous integrators' ripple filter."""
    try:
        from gearctl.sim.integrate import RIPPLE_CUTOFF_HZ, RIPPLE_ZETA
    except ImportError:  # an integrator without the filter: the same definition
        return 100.0, 1.0 / math.sqrt(2.0)
    return float(RIPPLE_CUTOFF_HZ), float(RIPPLE_ZETA)


@dataclass(eq=False)
class SampledLoop:
    """A :class:`~gearctl.sim.closed_loop.ClosedLoop`'s blocks wired as a sampled-data loop.

    Attributes
    ----------
    loop : ClosedLoop
        The continuous loop whose blocks are used (never modified).
    options : DriveOptions
    dt : float
        RK4 step [s].
    n_sub : int
        RK4 steps per sample, Ts/dt.
    n_cont : int
        Continuous states: plant, the ripple filter (2), the current loop (1, if any).
    """

    loop: Any
    options: DriveOptions
    dt: float
    n_sub: int
    n_cont: int

    @property
    def n_x_obs(self) -> int:
        """States the observer estimates: 4 (the shafts), 5 with the load torque, or 0."""
        if self.options.observer == "none":
            return 0
        return 5 if self.options.estimate_load else 4

    @property
    def n_obs(self) -> int:
        """Observer states in the accumulator: estimate (n_x_obs) and its covariance (n_x_obs^2)."""
        return self.n_x_obs + self.n_x_obs**2

    @property
    def n_z(self) -> int:
        """The law's own states (the gear law's integrator), discrete here (forward Euler)."""
        from gearctl.drive.iosys import law_state_count

        return law_state_count(self.loop.controller)

    @property
    def n_state(self) -> int:
        """Size of the controller's state: discrete states, the law's states, the observer's."""
        return len(DISCRETE_STATES) + self.n_z + self.n_obs

    @property
    def n_acc(self) -> int:
        """Size of the per-sample accumulator [t; continuous; controller state]."""
        return 1 + self.n_cont + self.n_state


def build_sampled_loop(loop: Any, options: DriveOptions, dt: float) -> SampledLoop:
    """Check ``options`` against ``loop`` and the step ``dt`` [s]; see the module docstring."""
    if not isinstance(options, DriveOptions):
        raise InputError(f"'options' must be a gearctl.drive.DriveOptions (got {type(options).__name__})")
    n_sub = samples_per_step(options.sample_time, dt)
    ctrl = loop.controller
    if getattr(ctrl, "full_state", False):
        raise InputError("the sampled loop supports 2-DOF laws (controller_dof='2dof')")
    from gearctl.drive.iosys import law_state_count

    if loop.n_states != loop.plant.n_states + law_state_count(ctrl):
        raise InputError("the sampled loop does not run the continuous disturbance observer: use "
                         "load_knowledge 'known' or 'nominal'")
    options.check_law(ctrl.kind)
    if options.observer != "none" and ctrl.dynamics is None:
        raise InputError(f"observer {options.observer!r} needs a law with a model (the {ctrl.kind} "
                         "law has none)")
    n_cont = loop.plant.n_states + N_AUX + (1 if options.current_bandwidth is not None else 0)
    return SampledLoop(loop, options, float(dt), n_sub, n_cont)


# ------------------------------------------------------------------------------ symbolic blocks
def _load_hat(sl: SampledLoop, t: Any) -> Any:
    loop = sl.loop
    return loop.load.casadi(t) if loop.load_knowledge == "known" else float(loop.load.nominal)


def _law_torque(sl: SampledLoop, t: Any, xc: Any, z: Any = None) -> Any:
    import casadi as ca

    loop = sl.loop
    c = loop.controller
    r = int(c.relative_degree)
    yd = loop.reference.casadi_vector(t, c.output, r + 1)
    pc = ca.SX(ca.DM(np.asarray(c.p_values, dtype=float)))
    pc[c.load_index] = _load_hat(sl, t)
    gains = ca.DM(np.asarray(c.gains, dtype=float))
    return c.law(xc, yd, gains, pc, z) if sl.n_z else c.law(xc, yd, gains, pc)


def observer_function(sl: SampledLoop) -> Any:
    """The observer step (gearctl.drive.observers.discrete_ekf) of this loop, or None."""
    from gearctl.drive import observers as obs

    o = sl.options
    if o.observer == "none":
        return None
    c = sl.loop.controller
    step = obs.model_step(c.dynamics, c.p_values, c.load_index, o.sample_time)
    C = obs.measurement_matrix(o.measure)
    Q, R = obs.noise_matrices(o.sample_time, o.measure, o.encoder_step, o.encoder_noise_counts)
    if o.estimate_load:
        step, C, Q = obs.augment_with_load(step, C, Q, o.sample_time, o.load_noise)
    gain = None
    if o.observer == "linear":
        gain = _averaged_gain(sl, step, C, Q, R)
    return obs.discrete_ekf(step, C, Q, R, gain)


def _averaged_gain(sl: SampledLoop, step: Any, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> Any:
    from gearctl.drive.margins import _operating_state
    from gearctl.drive.observers import steady_gain

    loop = sl.loop
    pair = loop.plant.pair
    T2 = float(loop.load.nominal)
    u_op = T2 * pair.pinion.base_radius / pair.gear.base_radius
    idx = loop.plant.index
    gains = []
    for th in (np.arange(8) + 0.5) * pair.mesh_period / 8:
        x = _operating_state(loop.plant, float(th), 0.0, T2)
        x4 = np.array([x[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2")]
                      + ([T2] if sl.options.estimate_load else []))
        gains.append(steady_gain(step, x4, u_op, T2, C, Q, R)[0])
    return np.mean(gains, axis=0)


def n_measurements(options: DriveOptions) -> int:
    """Entries of the controller's measurement vector (module ``gearctl.drive.sampled``)."""
    if options.encoder_counts is None:
        return 4
    return 1 if options.measure == "pinion" else 2


def controller_step_function(sl: SampledLoop) -> Any:
    """The digital controller as one CasADi Function, shared by the simulation and the C export.

    ``(state, meas, ref) -> (state_next, out)``:

    * ``state`` = [u_pending, u_last, theta1_read_prev, theta2_read_prev, omega1_filtered,
      omega2_filtered] [N*m, N*m, rad, rad, rad/s, rad/s], then the law's own states (the gear
      law's integral of its error, advanced by forward Euler: z + Ts z'), then with an observer
      the estimate [theta1, theta2, omega1, omega2] and its covariance P (16, column-major);
    * ``meas`` = exact [theta1, theta2, omega1, omega2] without an encoder, else the encoder
      readings [theta1] (measure 'pinion') or [theta1, theta2] [rad];
    * ``ref`` = [y_d, y_d', ..., y_d^(r), T2_hat] of the law's output [rad/s^k] and the load
      torque the law assumes [N*m];
    * ``out`` = [command to hold now, the law's requested torque] [N*m].
    """
    import casadi as ca

    o = sl.options
    key = ("drive_controller", tuple(sorted(o.summary().items())))
    cache = sl.loop.compiled
    if key in cache:
        return cache[key]
    c = sl.loop.controller
    r = int(c.relative_degree)
    nd = len(DISCRETE_STATES)
    n_z = sl.n_z
    state = ca.SX.sym("state", sl.n_state)
    z = state[nd:nd + n_z]
    io = nd + n_z  # start of the observer's states
    meas = ca.SX.sym("meas", n_measurements(o))
    ref = ca.SX.sym("ref", r + 2)
    Ts = o.sample_time
    u_pending, u_last, th1_prev, th2_prev, w1f, w2f = (state[i] for i in range(nd))
    if o.encoder_counts is None:
        th1m, th2m, w1m, w2m = (meas[i] for i in range(4))
        th1r, th2r, w1f_new, w2f_new = th1m, th2m, w1f, w2f
    else:
        th1m = meas[0]
        th2m = meas[1] if meas.shape[0] > 1 else ca.SX(0.0)
        fb = o.speed_filter_bandwidth
        a = 0.0 if fb is None else math.exp(-2 * math.pi * fb * Ts)
        w1f_new = a * w1f + (1 - a) * (th1m - th1_prev) / Ts
        w2f_new = a * w2f + (1 - a) * (th2m - th2_prev) / Ts
        th1r, th2r, w1m, w2m = th1m, th2m, w1f_new, w2f_new
    obs_new: list[Any] = []
    observer = observer_function(sl)
    T2_law = ref[r + 1]
    if observer is not None:
        nx = sl.n_x_obs
        xo, Po = state[io:io + nx], state[io + nx:]
        y = meas[:1] if o.measure == "pinion" else meas[:2]
        x_post, P_post, _, _ = observer(xo, Po, u_last, ref[r + 1], y)
        obs_new = [x_post, P_post]
        th1m, th2m, w1m, w2m = (x_post[i] for i in range(4))
        if o.estimate_load:
            T2_law = x_post[4]  # the law acts on the estimated load
    pc = ca.SX(ca.DM(np.asarray(c.p_values, dtype=float)))
    pc[c.load_index] = T2_law
    xm = ca.vertcat(th1m, th2m, w1m, w2m)
    gains = ca.DM(np.asarray(c.gains, dtype=float))
    z_next: list[Any] = []
    if n_z:
        u_req = c.law(xm, ref[:r + 1], gains, pc, z)
        z_next = [z + Ts * c.state_rhs(xm, ref[:r + 1], z)]
    else:
        u_req = c.law(xm, ref[:r + 1], gains, pc)
    u_cmd = u_req if o.delay == 0 else u_pending
    if o.torque_rate_limit is not None:
        du = o.torque_rate_limit * Ts
        u_cmd = u_last + ca.fmin(ca.fmax(u_cmd - u_last, -du), du)
    if o.torque_limit is not None:
        u_cmd = ca.fmin(ca.fmax(u_cmd, -o.torque_limit), o.torque_limit)
    state_next = ca.vertcat(u_req, u_cmd, th1r, th2r, w1f_new, w2f_new, *z_next, *obs_new)
    f = ca.Function("drive_controller", [state, meas, ref], [state_next, ca.vertcat(u_cmd, u_req)],
                    ["state", "meas", "ref"], ["state_next", "out"])
    cache[key] = f
    return f


def _continuous_rhs(sl: SampledLoop) -> Any:
    """Function (t, xc, u_cmd) -> (xc', extremes signals (N_EXT), integrands (N_INT))."""
    import casadi as ca

    loop, o = sl.loop, sl.options
    plant = loop.plant
    n_p = plant.n_states
    t = ca.SX.sym("t")
    xc = ca.SX.sym("xc", sl.n_cont)
    u = ca.SX.sym("u")
    x = xc[:n_p]
    a, b = xc[n_p], xc[n_p + 1]
    if o.current_bandwidth is not None:
        T_act = xc[n_p + N_AUX]
        T = T_act if o.torque_limit is None else ca.fmin(ca.fmax(T_act, -o.torque_limit), o.torque_limit)
    else:
        T = u
    pp = ca.SX(ca.DM(np.asarray(plant.p_values, dtype=float)))
    pp[plant.load_index] = loop.load.casadi(t)
    xdot = plant.dynamics(x, T, pp)
    idx = plant.index
    ratio = plant.pair.gear_ratio
    ref = loop.reference.casadi_vector(t, "pinion", 2)
    te = x[idx["theta2"]] - x[idx["theta1"]] / ratio
    e = x[idx["omega2"]] - ref[1] / ratio          # gear speed error (kinematic reference)
    ep = ref[0] - x[idx["theta1"]]                  # pinion tracking error
    eg = x[idx["theta2"]] - ref[0] / ratio          # gear tracking error
    fc, zeta = _ripple_filter()
    w = 2.0 * math.pi * fc
    r = e - a - 2.0 * zeta * b
    xdot = ca.vertcat(xdot, w * b, w * r)
    if o.current_bandwidth is not None:
        xdot = ca.vertcat(xdot, 2.0 * math.pi * o.current_bandwidth * (u - T_act))
    F = plant.mesh_force(x, pp)
    ext = ca.vertcat(te, x[idx["omega2"]], T, F, e, ep, eg, r)
    integ = ca.vertcat(te, te**2, T, T**2, F, F**2, e, e**2, r, r**2, ep, eg)
    return ca.Function("drive_rhs", [t, xc, u], [xdot, ext, integ])


def _sample_function(sl: SampledLoop, q: int) -> Any:
    """Function (acc, noise) -> (acc_next, stored (n_p+3, q), stats (2*N_EXT+N_INT, q), law)."""
    import casadi as ca

    loop = sl.loop
    plant = loop.plant
    n_p, n_c = plant.n_states, sl.n_cont
    dt = sl.dt
    m = sl.n_sub // q
    rhs = _continuous_rhs(sl)

    # ---- one RK4 step with the extremes (held command u)
    s = ca.SX.sym("s", 1 + n_c + 2 * N_EXT + N_INT)
    u = ca.SX.sym("u")
    t, xc = s[0], s[1:1 + n_c]
    lo, hi = s[1 + n_c:1 + n_c + N_EXT], s[1 + n_c + N_EXT:1 + n_c + 2 * N_EXT]
    acc_int = s[1 + n_c + 2 * N_EXT:]
    k1, y, yi = rhs(t, xc, u)
    k2, _, _ = rhs(t + dt / 2, xc + dt / 2 * k1, u)
    k3, _, _ = rhs(t + dt / 2, xc + dt / 2 * k2, u)
    k4, _, _ = rhs(t + dt, xc + dt * k3, u)
    x_new = xc + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("drive_rk4", [s, u], [ca.vertcat(t + dt, x_new, ca.fmin(lo, y), ca.fmax(hi, y),
                                                        acc_int + dt * yi)])
    folded = step.fold(m)
    txm = ca.MX.sym("tx", 1 + n_c)
    um = ca.MX.sym("u")
    init = ca.vertcat(txm, ca.DM.inf(N_EXT), -ca.DM.inf(N_EXT), ca.DM.zeros(N_INT))
    out = folded(init, ca.repmat(um, 1, m))
    _, y0, _ = rhs(txm[0], txm[1:], um)
    interval = ca.Function("drive_interval", [txm, um],
                           [out[:1 + n_c], out[1 + n_c:], y0[2]])
    inner = interval.mapaccum("drive_intervals", q, 1, {})

    instant = _instant_function(sl)

    accm = ca.MX.sym("acc", sl.n_acc)
    nm = ca.MX.sym("noise", 2)
    u_c, d_n, u_r, meas_m = instant(accm, nm)
    nd = len(DISCRETE_STATES)
    tx_all, ext, T_start = inner(accm[:1 + n_c], ca.repmat(u_c, 1, q))
    tx_end = tx_all[:, -1]
    acc_next = ca.vertcat(tx_end, d_n)
    stored = ca.vertcat(tx_all[1:1 + n_p + N_AUX, :], T_start)
    law_rec = ca.vertcat(u_r, u_c, meas_m)
    if sl.n_obs:
        law_rec = ca.vertcat(law_rec, d_n[nd + sl.n_z:nd + sl.n_z + sl.n_x_obs])
    return ca.Function("drive_sample", [accm, nm], [acc_next, stored, ext, law_rec])


def _instant_function(sl: SampledLoop) -> Any:
    """Function (acc, noise) -> (u_cmd, controller state next, u_req, meas): the sample instant.

    ``acc`` = [t_k; continuous states; controller state] (the first ``n_acc`` entries of the
    accumulator), ``noise`` = encoder noise of the two shafts [counts].
    """
    import casadi as ca

    loop, o = sl.loop, sl.options
    plant = loop.plant
    n_p, n_c = plant.n_states, sl.n_cont
    idx = plant.index
    acc = ca.SX.sym("acc", sl.n_acc)
    noise = ca.SX.sym("noise", 2)
    tk = acc[0]
    xk = acc[1:1 + n_p]
    th1, th2 = xk[idx["theta1"]], xk[idx["theta2"]]
    if o.encoder_counts is None:
        meas = ca.vertcat(th1, th2, xk[idx["omega1"]], xk[idx["omega2"]])
    else:
        qe = o.encoder_step
        reads = [(ca.floor(th / qe + noise[i]) + 0.5) * qe for i, th in enumerate((th1, th2))]
        meas = ca.vertcat(*reads[:n_measurements(o)])
    c = loop.controller
    ref = ca.vertcat(loop.reference.casadi_vector(tk, c.output, int(c.relative_degree) + 1),
                     _load_hat(sl, tk))
    d_new, out = controller_step_function(sl)(acc[1 + n_c:], meas, ref)
    u_cmd, u_req = out[0], out[1]
    return ca.Function("drive_instant", [acc, noise], [u_cmd, d_new, u_req, meas])


def _chunk_function(sl: SampledLoop, q: int, n_samples: int) -> Any:
    import casadi as ca

    from gearctl.sim.integrate import compile_casadi

    o = sl.options
    # kept on the continuous loop's cache of compiled functions: a second run reuses it
    key = ("sampled", sl.dt, q, n_samples, tuple(sorted(o.summary().items())))
    cache = sl.loop.compiled
    if key in cache:
        return cache[key]
    sample = _sample_function(sl, q)
    many = sample.mapaccum("drive_samples", n_samples, 1, {})
    acc = ca.MX.sym("acc", sl.n_acc)
    noise = ca.MX.sym("noise", 2, n_samples)
    accs, stored, ext, law = many(acc, noise)
    tag = f"{sl.n_sub}x{q}x{n_samples}_d{o.delay}"
    chunk = ca.Function(f"gearctl_drive_chunk_{tag}", [acc, noise], [accs[:, -1], stored, ext, law],
                        ["acc", "noise"], ["acc_end", "stored", "extremes", "law"])
    compiled = compile_casadi(chunk)
    cache[key] = compiled
    return compiled


def _initial_command(sl: SampledLoop, x0: np.ndarray) -> float:
    """The law's torque at t = 0 on the exact initial state (the drive's output before start)."""
    import casadi as ca

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 4)
    z = ca.SX.sym("z", sl.n_z)
    f = ca.Function("u0", [t, x, z], [_law_torque(sl, t, x, z)])
    idx = sl.loop.plant.index
    xc = [x0[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2")]
    return float(f(0.0, xc, x0[sl.loop.plant.n_states:sl.loop.plant.n_states + sl.n_z]))


# ------------------------------------------------------------------------------ results
@dataclass(eq=False)
class SampledResult:
    """A sampled-data run: the usual :class:`SimulationResult` plus what the drive adds.

    Attributes
    ----------
    result : SimulationResult
        Signals (``torque`` is the torque applied to the pinion) and full-rate extremes.
    sample_t : ndarray, shape (n_k,)
        Sample instants [s].
    requested_torque : ndarray, shape (n_k,)
        The law's torque u_k before delay, rate limit and saturation [N*m].
    command : ndarray, shape (n_k,)
        The held command after the limits [N*m].
    options : DriveOptions
    """

    result: Any
    sample_t: np.ndarray
    requested_torque: np.ndarray
    command: np.ndarray
    options: DriveOptions
    info: dict[str, Any] = field(default_factory=dict)
    #: Observer estimates [theta1, theta2, omega1, omega2(, T2)] after each sample's update,
    #: (4, n_k) or (5, n_k) with ``estimate_load``.
    estimates: np.ndarray | None = None
    #: What the controller read at each sample (``controller_step_function``'s ``meas``), (n_m, n_k).
    measurements: np.ndarray | None = None
    #: The controller's state at t = 0 (``controller_step_function``'s ``state``).
    initial_state: np.ndarray | None = None
    #: The continuous loop whose blocks ran.
    loop: Any = field(default=None, repr=False)

    def references(self) -> np.ndarray:
        """The controller's ``ref`` input at each sample, (r + 2, n_k) (numpy, from the blocks)."""
        loop = self.loop
        c = loop.controller
        fn = loop.reference.pinion if c.output == "pinion" else loop.reference.gear
        t = self.sample_t
        rows = [np.asarray(fn(t, k), dtype=float) for k in range(int(c.relative_degree) + 1)]
        T2 = (np.asarray(loop.load.evaluate(t), dtype=float) if loop.load_knowledge == "known"
              else np.full(t.size, float(loop.load.nominal)))
        return np.vstack([*rows, T2])

    def estimation_error(self) -> np.ndarray | None:
        """Estimate minus the true state at the sample instants, (4, n_k) (None: no observer);
        with ``estimate_load`` a fifth row, the load torque's [N*m].

        Needs the result stored at least once per sample (it is: see ``simulate_sampled``).
        """
        if self.estimates is None:
            return None
        r = self.result
        names = ("theta1", "theta2", "omega1", "omega2", "load")[:self.estimates.shape[0]]
        true = np.vstack([np.interp(self.sample_t, r.t, r.signals[k]) for k in names])
        return self.estimates - true

    def torque_spectrum(self, steady: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One-sided amplitude spectrum of the applied torque (mean removed, Hann window).

        Returns (frequency [Hz], amplitude [N*m]) from the stored samples (of the steady window
        when ``steady``); an amplitude is that of the sinusoid at that frequency.
        """
        r = self.result
        t, T = r.t, r.signals["torque"]
        if steady:
            m = t >= r.steady_start
            t, T = t[m], T[m]
        if T.size < 8:
            return np.array([]), np.array([])
        h = float(t[1] - t[0])
        w = np.hanning(T.size)
        spec = np.fft.rfft((T - T.mean()) * w)
        amp = 2.0 * np.abs(spec) / np.sum(w)
        return np.fft.rfftfreq(T.size, h), amp

    def drive_metrics(self) -> dict[str, Any]:
        """Saturation, the torque the law asked for, and the torque spectrum's peak."""
        o = self.options
        lim = o.torque_limit
        req = self.requested_torque
        sat = np.abs(req) > lim if lim is not None else np.zeros(req.shape, bool)
        f, a = self.torque_spectrum()
        i = int(np.argmax(a[1:]) + 1) if a.size > 1 else None
        mesh_hz = self.info.get("mesh_frequency_Hz", math.nan)
        j = int(np.argmin(np.abs(f - mesh_hz))) if (a.size and math.isfinite(mesh_hz)) else None
        return {
            "peak_requested_torque_N_m": float(np.max(np.abs(req))) if req.size else math.nan,
            "saturation_time_s": float(np.count_nonzero(sat) * o.sample_time),
            "saturated_samples": int(np.count_nonzero(sat)),
            "exceeds_torque_limit": bool(np.any(sat)),
            "torque_spectrum_peak_Hz": float(f[i]) if i is not None else math.nan,
            "torque_spectrum_peak_N_m": float(a[i]) if i is not None else math.nan,
            "torque_amplitude_at_mesh_frequency_N_m": float(a[j]) if j is not None else math.nan,
        }

    def summary(self) -> dict[str, Any]:
        """The result's summary, the drive metrics and the drive options."""
        out = dict(self.result.summary())
        out.update(self.drive_metrics())
        out["drive"] = self.options.summary()
        out.update({k: v for k, v in self.info.items() if k.endswith(("_s", "_Hz"))})
        return out


def simulate_sampled(config: Any, options: DriveOptions, *, t_end: float | None = None,
                     dt: float | None = None, output_rate: float | None = None,
                     chunk_steps: int = 10_000, max_te: float = 0.1, max_speed: float = 1e5,
                     desc: str = "simulate (sampled)", method: str | None = None,
                     rtol: float | None = None) -> SampledResult:
    """Run the sampled-data closed loop of ``config`` with the drive ``options``.

    Parameters
    ----------
    config : SimulationConfig or ClosedLoop
        From :func:`gearctl.sim.cases.scenario` (its ``t_end``, ``dt``, ``output_rate`` are the
        defaults) or an assembled loop (then give ``t_end`` and ``dt``).
    options : DriveOptions
        Sample time, delay, actuator and sensors.
    t_end, dt, output_rate : float, optional
        Horizon [s], RK4 step [s], storage rate [Hz] (rounded so that a sample holds a whole
        number of stored intervals; at most one stored interval per sample below 1/Ts). With
        ``method='auto'`` ``dt`` is not used and one interval per sample is stored.
    chunk_steps : int
        RK4 steps per compiled call.
    method : str, optional
        'rk4' (fixed step ``dt``, Ts a whole multiple of it) or 'auto' (adaptive DOPRI5 on each
        zero-order-hold segment, the sample instants and stiffness jumps as events; see
        :mod:`gearctl.drive.adaptive`). Default: the config's ``method``, else 'rk4'.
    rtol : float, optional
        Tolerance of 'auto' [-], in [1e-10, 1e-2] (default: the config's, else
        :data:`gearctl.defaults.RTOL`).
    max_te, max_speed : float
        Divergence thresholds [rad], [rad/s].

    Returns
    -------
    SampledResult

    Raises
    ------
    DivergenceError
        With ``.time`` (and ``.partial`` = the SampledResult up to there).
    """
    from gearctl import defaults

    cfg = None
    if hasattr(getattr(config, "plant", None), "dynamics"):  # an assembled loop
        loop = config
    else:
        from gearctl.sim.cases import build_loop

        cfg, loop = config, build_loop(config)
    t_end = float(t_end if t_end is not None else (cfg.t_end if cfg is not None else defaults.T_END))
    dt = float(dt if dt is not None else (cfg.dt if cfg is not None else defaults.DT))
    if output_rate is None:
        output_rate = getattr(cfg, "output_rate", None)
    if output_rate is None:  # the mesh-resolving default of gearctl.defaults
        top = float(np.max(np.abs(loop.reference.pinion(np.linspace(0.0, t_end, 201), 1))))
        output_rate = defaults.default_output_rate(loop.plant.pair.pinion.teeth, max(top, 1.0))
    from gearctl._validate import check_in, check_positive, check_range

    t_end = check_positive("t_end", t_end, "s")
    output_rate = check_positive("output_rate", output_rate, "Hz")
    if method is None:
        method = getattr(cfg, "method", None) or "rk4"
        if rtol is None:
            rtol = getattr(cfg, "rtol", None)
    check_in("method", method, ("rk4", "auto"))
    auto = method == "auto"
    if auto:
        from gearctl.drive import adaptive
        from gearctl.sim.integrate import RTOL_RANGE

        rtol = check_range("rtol", defaults.RTOL if rtol is None else rtol, *RTOL_RANGE)
        dt = options.sample_time  # no fixed step: one segment per sample
    sl = build_sampled_loop(loop, options, dt)
    Ts = options.sample_time
    q = max(1, min(sl.n_sub, round(Ts * output_rate)))
    while sl.n_sub % q:
        q -= 1
    n_total = max(1, math.ceil(t_end / Ts - 1e-9))
    n_chunk = max(1, min(n_total, round(chunk_steps / sl.n_sub)))
    if auto:
        n_chunk = max(1, min(n_total, round(0.01 / Ts)))  # ~10 ms of samples per call
        n_att = n_att0 = adaptive.initial_attempts(Ts)
        n_att_max = n_att
        h_max = min(Ts, 1e-4)
    n_chunks = math.ceil(n_total / n_chunk)
    t0c = _time.perf_counter()

    def compiled_chunk() -> Any:
        if auto:
            return adaptive.dopri_chunk_function(sl, n_chunk, n_att, rtol, h_max)
        return _chunk_function(sl, q, n_chunk)

    chunk = compiled_chunk()
    compile_time = _time.perf_counter() - t0c

    plant = loop.plant
    n_p = plant.n_states
    x0 = np.asarray(loop.x0, dtype=float)
    u0 = _initial_command(sl, x0)
    if options.torque_limit is not None:
        u0 = float(np.clip(u0, -options.torque_limit, options.torque_limit))
    idx = plant.index
    qe = options.encoder_step
    rng = np.random.default_rng(options.seed)

    def read(theta: float) -> float:
        return (math.floor(theta / qe) + 0.5) * qe if qe else theta

    xc0 = np.concatenate([x0[:n_p], np.zeros(N_AUX), [u0] if sl.n_cont > n_p + N_AUX else []])
    d0 = [u0, u0, read(x0[idx["theta1"]]), read(x0[idx["theta2"]]), x0[idx["omega1"]],
          x0[idx["omega2"]]]
    obs0: list[float] = []
    if sl.n_obs:
        x4 = [x0[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2")]
        P0 = np.diag([max(qe, 1e-9) ** 2] * 2 + [1e-4, 1e-4])
        if options.estimate_load:  # starts from the load the law is told, +-max(|T2|, 1 N*m)
            T2_0 = float(loop.load.nominal)
            x4.append(T2_0)
            P0 = np.diag([*np.diag(P0), max(abs(T2_0), 1.0) ** 2])
        obs0 = [*x4, *P0.ravel(order="F")]
    z0 = x0[n_p:n_p + sl.n_z]
    acc = np.concatenate([[0.0], xc0, d0, z0, obs0, [min(Ts, 1e-6), 1e-4] if auto else []])
    acc0 = acc.copy()
    accepted = rejected = 0
    n_store = n_chunks * n_chunk * q
    stored = np.empty((n_p + N_AUX + 1, n_store))
    ext = np.empty((2 * N_EXT + N_INT, n_store))
    n_m = n_measurements(options)
    law = np.empty((2 + n_m + sl.n_x_obs, n_chunks * n_chunk))
    done = 0
    err: DivergenceError | None = None
    t_start = _time.perf_counter()
    interrupted = False
    try:
        for c in progress(range(n_chunks), total=n_chunks, desc=desc):
            acc[0] = c * n_chunk * Ts
            noise = (rng.normal(0.0, options.encoder_noise_counts, size=(n_chunk, 2)).T
                     if options.encoder_noise_counts > 0 else np.zeros((2, n_chunk)))
            if auto:
                n_att = n_att0  # each chunk starts from the base budget
                chunk = compiled_chunk()
                while True:
                    acc_end, st, ex, lw, extra = (np.asarray(v) for v in chunk(acc, noise))
                    if np.all(extra[0] > 0.5) or not np.all(np.isfinite(acc_end)):
                        break
                    n_att *= 2  # a segment needed more attempts: recompute with twice the budget
                    if n_att > 4096:
                        from gearctl.errors import SolverError

                        raise SolverError(f"the adaptive sampled loop needs more than 4096 steps per "
                                          f"sample near t = {acc[0]:.6g} s; rtol = {rtol:g} cannot be "
                                          "met there: use a looser 'rtol' or method 'rk4'")
                    t1c = _time.perf_counter()
                    chunk = compiled_chunk()
                    compile_time += _time.perf_counter() - t1c
                n_att_max = max(n_att_max, n_att)
                accepted += int(extra[1].sum())
                rejected += int(extra[2].sum())
            else:
                acc_end, st, ex, lw = (np.asarray(v) for v in chunk(acc, noise))
            sl_s = slice(c * n_chunk * q, (c + 1) * n_chunk * q)
            stored[:, sl_s], ext[:, sl_s] = st, ex
            law[:, c * n_chunk:(c + 1) * n_chunk] = lw
            x = st[:n_p]
            te = x[idx["theta2"]] - x[idx["theta1"]] / plant.pair.gear_ratio
            bad = (~np.all(np.isfinite(x), axis=0)) | (np.abs(te) > max_te) | \
                  (np.abs(x[idx["omega1"]]) > max_speed) | (np.abs(x[idx["omega2"]]) > max_speed)
            if np.any(bad):
                first = c * n_chunk * q + int(np.flatnonzero(bad)[0])
                t_bad = (first + 1) * Ts / q
                err = DivergenceError(f"sampled-data loop diverged at t = {t_bad:.6g} s (Ts = {Ts:g} s, "
                                      f"delay {options.delay}): the digital law is unstable here; see "
                                      "'gearctl margins' for its loop margins", time=t_bad)
                done = first
                break
            acc = acc_end.ravel().copy()
            done = (c + 1) * n_chunk * q
    except KeyboardInterrupt:
        interrupted = True
    wall = _time.perf_counter() - t_start
    n_keep = min(done, n_total * q)
    timing = dict(wall_time_s=wall, compile_time_s=compile_time, steps=n_keep * (sl.n_sub // q))
    if auto:
        timing.update(steps=accepted, rejected_steps=rejected, method="auto+zoh", rtol=rtol,
                      attempts_per_sample=n_att_max)
    out = _result(sl, x0, stored[:, :n_keep], ext[:, :n_keep], law[:, :n_keep // q], q, u0, cfg,
                  timing, acc0[1 + sl.n_cont:sl.n_acc])
    if err is not None:
        err.partial = out
        raise err
    if interrupted:
        from gearctl.errors import Interrupted

        raise Interrupted(f"sampled-data simulation interrupted at t = {n_keep * Ts / q:.6g} s",
                          partial=out)
    return out


def _result(sl: SampledLoop, x0: np.ndarray, stored: np.ndarray, ext: np.ndarray, law: np.ndarray,
            q: int, u0: float, cfg: Any, timing: dict[str, Any],
            initial_state: np.ndarray) -> SampledResult:
    import casadi as ca

    from gearctl.sim.result import SimulationResult

    loop, o = sl.loop, sl.options
    plant = loop.plant
    pair = plant.pair
    n_p = plant.n_states
    idx = plant.index
    h = o.sample_time / q
    n = stored.shape[1]
    t = np.arange(n + 1) * h
    X = np.concatenate([x0[:n_p, None], stored[:n_p]], axis=1)
    aux = np.concatenate([np.zeros((N_AUX, 1)), stored[n_p:n_p + N_AUX]], axis=1)
    it = n_p + N_AUX
    torque = np.concatenate([stored[it], stored[it, -1:]]) if n else np.array([u0])
    T2 = np.asarray(loop.load.evaluate(t), dtype=float).reshape(-1)
    P = np.repeat(np.asarray(plant.p_values, dtype=float)[:, None], t.size, axis=1)
    P[plant.load_index] = T2
    xs, us, ps = ca.SX.sym("x", n_p), ca.SX.sym("u"), ca.SX.sym("p", P.shape[0])
    f = ca.Function("post", [xs, us, ps], [plant.dynamics(xs, us, ps), plant.mesh_force(xs, ps)])
    xdot, F = (np.asarray(v) for v in f.map(t.size)(X, torque.reshape(1, -1), P))
    ref = loop.reference
    th1, th2 = X[idx["theta1"]], X[idx["theta2"]]
    nominal = float(loop.load.nominal)
    signals = {
        "theta1": th1, "theta2": th2, "omega1": X[idx["omega1"]], "omega2": X[idx["omega2"]],
        "alpha1": xdot[idx["omega1"]], "alpha2": xdot[idx["omega2"]], "torque": torque,
        "mesh_force": F.ravel(), "load": T2,
        "load_estimate": T2 if loop.load_knowledge == "known" else np.full(t.size, nominal),
        "theta1_ref": ref.pinion(t, 0), "omega1_ref": ref.pinion(t, 1), "alpha1_ref": ref.pinion(t, 2),
        "omega2_ref": ref.pinion(t, 1) / pair.gear_ratio,
        "te": th2 - th1 / pair.gear_ratio,
        "te_loa": pair.gear.base_radius * th2 - pair.pinion.base_radius * th1,
        "tracking_error": ref.pinion(t, 0) - th1,
    }
    extremes = {k: np.vstack([ext[i], ext[N_EXT + i]]) for i, k in enumerate(STAT_EXTREMES)}
    integrals = {k: ext[2 * N_EXT + i] for i, k in enumerate(STAT_INTEGRALS)}
    settling = cfg.settling if cfg is not None else 1.0
    info = {
        "label": (cfg.label if cfg is not None else "") + f", sampled at {o.sample_time:g} s",
        "steps": int(timing["steps"]), "rejected_steps": int(timing.get("rejected_steps", 0)),
        "wall_time_s": timing["wall_time_s"],
        "compile_time_s": timing["compile_time_s"],
        "steps_per_s": timing["steps"] / timing["wall_time_s"] if timing["wall_time_s"] > 0 else math.nan,
        "method": timing.get("method", "rk4+zoh"),
        "dt_s": sl.dt if "rtol" not in timing else math.nan,
        "t_end_s": float(t[-1]), "output_rate_Hz": 1.0 / h,
        "interrupted": False, "steady_start_s": float(ref.profile.end_of_motion_change) + settling,
        "ripple_window_s": 0.01, "static_mesh_force_N": nominal / pair.gear.base_radius,
        "rb1_m": pair.pinion.base_radius, "rb2_m": pair.gear.base_radius,
    }
    if "rtol" in timing:
        info.update(rtol=timing["rtol"], attempts_per_sample=timing["attempts_per_sample"])
    if cfg is not None:
        info["config"] = cfg.summary()
    fc, zeta = _ripple_filter()
    try:  # a SimulationResult with full-rate integrals and the ripple filter (gearctl.sim.result)
        res = SimulationResult(t, signals, extremes, info, integrals=integrals, ripple_states=aux,
                               integration={"ripple_cutoff_Hz": fc, "ripple_zeta": zeta,
                                            "decimation": int(sl.n_sub // q),
                                            "pinion_teeth": int(pair.pinion.teeth)})
    except TypeError:  # one that derives its metrics from the samples and four extremes
        res = SimulationResult(t, signals, extremes, info)
    top = float(np.max(np.abs(ref.pinion(t, 1)))) if t.size else 0.0
    k_t = np.arange(law.shape[1]) * o.sample_time
    n_m = n_measurements(o)
    est = law[2 + n_m:2 + n_m + sl.n_x_obs] if sl.n_obs else None
    return SampledResult(res, k_t, law[0], law[1], o,
                         {"mesh_frequency_Hz": pair.pinion.teeth * top / (2 * math.pi),
                          "sample_rate_Hz": 1.0 / o.sample_time}, est, law[2:2 + n_m],
                         initial_state, loop)
