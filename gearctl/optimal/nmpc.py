"""The NMPC in the loop of a ``simulate`` scenario (``gearctl simulate --controller nmpc``).

:func:`simulate_nmpc` runs the 2-DOF pair's NMPC (:class:`gearctl.optimal.mpc.MPC`, multiple
shooting) at the sample time Ts against the *true piecewise* plant of a
:class:`~gearctl.sim.cases.SimulationConfig` (its pair, plant stiffness model, damping ratio,
reference profile and load case):

* controller model: pair2dof with the stiffness as ``harmonics`` Fourier harmonics of the
  plant's curve, ``substeps`` RK4 steps per sample; its load T2 is the true load at the sample
  (``load_knowledge='known'``, held over the horizon: no preview) or the nominal one
  ('nominal'); the disturbance observer is not available for the NMPC;
* stage cost (weights in this order, all >= 0):
  ``w_theta (theta2 - theta2_ref)^2 + w_omega (omega2 - omega2_ref)^2 + w_acc (alpha2 -
  alpha2_ref)^2 + w_u (T1 - T1_ff)^2 + w_rate (T1 - T1_prev)^2`` with the kinematic gear
  reference (theta1_ref / i and its derivatives) and the rigid-body feed-forward torque
  ``T1_ff = T2/i + (J1 + J2/i^2) alpha1_ref``; |T1| <= torque_limit as bounds;
* zero-order hold: the torque chosen at t_k is held until the next one acts; the plant (and the
  ripple filter of :mod:`gearctl.sim.integrate`, a 2nd-order Butterworth high-pass at 100 Hz on
  the gear speed error) is integrated by RK4 at ``cfg.dt``; Ts must be a multiple of dt;
* computation time: ``delay='ignored'`` applies u_k at t_k (the solve is instantaneous);
  ``delay='measured'`` applies it ``d_k = ceil(solve time / Ts)`` samples later (at least one),
  and the controller, busy meanwhile, next measures the state at that sample; an integer d
  applies every u_k d samples later (a fixed computation delay, the controller solving at every
  sample). With a delay the NMPC solves, by default, from the state its own model predicts at
  the sample its torque will act (the torques already committed applied through the model:
  delay compensation; ``compensate=False`` solves from the measured state);
* the RTI is initialised by :data:`RTI_INIT_ITERATIONS` SQP steps at the first state before the
  run (not timed); solve times are wall-clock, the CPU times of the same solves are reported
  beside them (``solve_cpu_time_*``: the machine may be shared);
* the run starts at ``t_start`` at the static operating point on the reference (theta1 =
  theta1_ref(t_start), the speeds of the reference, the mesh deflected by the load).

Metrics carry the keys of :meth:`gearctl.sim.result.SimulationResult.metrics` where the same
definition applies, computed at the full integration rate over the simulated window (the steady
window is the laws': after the run-up plus the settling time; on a shorter run the second half of
the simulated window, ``steady_window_truncated``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_int, check_positive
from gearctl.errors import InputError, Interrupted, ModelNotApplicable, SolverError
from gearctl.optimal.mpc import MODES, MPC, SOLVERS, _curve

__all__ = ["DEFAULT_WEIGHTS", "DELAYS", "NMPCResult", "build_nmpc", "simulate_nmpc"]

#: Default stage weights: gear angle [1/rad^2], gear speed [(rad/s)^-2], gear acceleration
#: [(rad/s^2)^-2], torque above the feed-forward [1/(N*m)^2], torque rate [1/(N*m)^2].
DEFAULT_WEIGHTS = (1.0e4, 1.0, 1.0e-6, 1.0e-3, 1.0e-6)
WEIGHT_NAMES = ("angle", "speed", "acceleration", "torque", "rate")
#: The weights' JSON keys, with their units.
WEIGHT_KEYS = ("angle_per_rad2", "speed_s2_per_rad2", "acceleration_s4_per_rad2",
               "torque_per_N2m2", "rate_per_N2m2")
#: How the computation time enters the simulation.
DELAYS = ("ignored", "measured")
#: Per-stage parameters: theta2_ref, omega2_ref, alpha2_ref, T1_ff, T2.
N_STAGE_P = 5
#: SQP steps at the first state before an RTI run (a cold RTI's first torques are far from the
#: optimum: one step from a constant initial guess).
RTI_INIT_ITERATIONS = 20


def _check_weights(weights: Any) -> np.ndarray:
    w = np.asarray(DEFAULT_WEIGHTS if weights is None else weights, dtype=float).ravel()
    if w.size != len(WEIGHT_NAMES):
        raise InputError(f"'weights' must be {len(WEIGHT_NAMES)} values ({', '.join(WEIGHT_NAMES)}) "
                         f"(got {list(np.atleast_1d(weights))})")
    for name, v in zip(WEIGHT_NAMES, w.tolist()):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"'weights': the {name} weight must be finite and >= 0 (got {v!r})")
    if not np.any(w[:3] > 0):
        raise InputError("'weights': at least one of the angle, speed, acceleration weights must "
                         "be > 0 (otherwise the NMPC tracks nothing)")
    return w


def _delay(delay: Any) -> str | int:
    if isinstance(delay, str):
        if delay.isdigit():
            return check_int("delay", int(delay), 0, 10_000)
        return check_in("delay", delay, DELAYS)
    return check_int("delay", delay, 0, 10_000)


def build_nmpc(cfg: Any, *, Ts: float = 1e-4, horizon: int = 10, harmonics: int = 5,
               substeps: int = 2, mode: str = "rti", solver: str | None = None,
               torque_limit: float = 60.0, weights: Any = None,
               max_iter: int = 100, t_start: float = 0.0,
               jit: bool = False) -> tuple[MPC, dict[str, Any]]:
    """The NMPC of ``cfg``'s pair (module docstring) and what the loop needs.

    Parameters
    ----------
    cfg : SimulationConfig
        From :func:`gearctl.sim.cases.scenario` (2-DOF plant).
    Ts : float
        Sample time [s].
    horizon : int
        N >= 1 samples.
    harmonics : int
        Fourier harmonics of the stiffness in the model, >= 0 (0: the mean stiffness).
    substeps : int
        RK4 steps per sample of the model, >= 1.
    mode, solver : str
        See :class:`~gearctl.optimal.mpc.MPC`.
    torque_limit : float
        |T1| <= torque_limit [N*m].
    weights : 5 floats >= 0, optional
        :data:`DEFAULT_WEIGHTS` order.
    jit : bool
        JIT-compile the solver's functions (:class:`~gearctl.optimal.mpc.MPC`).
    t_start : float
        Start of the run [s] (the torque limit is checked against the reference from here to
        ``cfg.t_end``).

    Raises
    ------
    InputError
        A value out of range; a torque limit below the torque the reference needs.
    ModelNotApplicable
        A 6-DOF plant or a disturbance-observer load estimate (not built for the NMPC).
    """
    import casadi as ca

    from gearctl.symbolic.discrete import rk4_substeps

    if cfg.plant not in ("2dof", "6dof"):
        raise ModelNotApplicable(f"the NMPC is built on the 2-DOF or 6-DOF model (got plant "
                                 f"{cfg.plant!r})")
    if cfg.load_knowledge not in ("known", "nominal"):
        raise ModelNotApplicable(f"the NMPC uses the load 'known' or 'nominal' (got "
                                 f"{cfg.load_knowledge!r}: no disturbance observer for the NMPC)")
    Ts = check_positive("Ts", Ts, "s")
    N = check_int("horizon", horizon, 1, 10_000)
    nh = check_int("harmonics", harmonics, 0, 60)
    m = check_int("substeps", substeps, 1, 1000)
    torque_limit = check_positive("torque_limit", torque_limit, "N*m")
    check_in("mode", mode, MODES)
    if solver is not None:
        check_in("solver", solver, SOLVERS)
    w = _check_weights(weights)
    pair = cfg.pair
    ratio = float(pair.gear_ratio)
    J_eq = pair.pinion.polar_moment_of_inertia + pair.gear.polar_moment_of_inertia / ratio**2
    # feasibility: the rigid-body torque of the reference at its peak acceleration and peak load
    tt = np.linspace(float(t_start), cfg.t_end, 2001)
    need = float(np.max(np.abs(float(np.max(cfg.load.evaluate(tt))) / ratio
                               + J_eq * cfg.profile.evaluate(tt, order=2))))
    if need > torque_limit:
        raise InputError(f"'torque_limit' = {torque_limit:g} N*m is infeasible: the reference needs "
                         f"{need:.4g} N*m (rigid-body inertia torque + load/ratio) between t_start and t_end")
    curve = _curve(pair, cfg.plant_model)
    system = _builder(cfg.plant)(pair, curve.fourier(max(nh, 1)) if nh else float(curve.mean),
                                 damping_ratio=cfg.damping_ratio, output="gear")
    nx, fq = int(system.n), int(system.f)
    pv = np.asarray(system.param_values, dtype=float)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 1)
    T2 = ca.SX.sym("T2")
    pp = ca.SX(ca.DM(pv))
    pp[0] = T2
    f = ca.Function("f", [x, u, T2], [system.dynamics(x, u, pp)])
    xk = rk4_substeps(f, x, Ts / m, m, u, T2)
    ps = ca.SX.sym("ps", N_STAGE_P)
    F = ca.Function("F", [x, u, ps], [ca.substitute(xk, T2, ps[4])])

    def stage(xs: Any, us: Any, u_prev: Any, pi: Any) -> Any:
        a2 = f(xs, us, pi[4])[fq + 1]
        return (w[0] * (xs[1] - pi[0]) ** 2 + w[1] * (xs[fq + 1] - pi[1]) ** 2 + w[2] * (a2 - pi[2]) ** 2
                + w[3] * (us - pi[3]) ** 2 + w[4] * (us - u_prev) ** 2)

    def terminal(xs: Any, pi: Any) -> Any:
        return w[0] * (xs[1] - pi[0]) ** 2 + w[1] * (xs[fq + 1] - pi[1]) ** 2

    def p_step(p: Any, i: int) -> Any:
        return p[N_STAGE_P * i:N_STAGE_P * (i + 1)]

    mpc = MPC(F, stage, nx, 1, N_STAGE_P * (N + 1), N, u_min=-torque_limit, u_max=torque_limit,
              mode=mode, solver=solver, p_step=p_step, terminal=terminal, max_iter=max_iter,
              jit=jit)
    mpc.model_step = F  # (x, u, stage parameters) -> x one sample later: the delay compensation
    info = {"Ts_s": Ts, "horizon": N, "harmonics": nh, "substeps": m, "mode": mode,
            "solver": mpc.solver_name, "torque_limit_N_m": torque_limit,
            "weights": dict(zip(WEIGHT_KEYS, w.tolist())), "ratio": ratio, "J_eq_kg_m2": J_eq,
            "torque_needed_N_m": need, "jit": bool(jit), "model": cfg.plant, "n_states": nx}
    return mpc, info


def _builder(plant: str) -> Any:
    from gearctl.models import pair2dof, pair6dof

    return pair2dof if plant == "2dof" else pair6dof


def _plant_hold(cfg: Any, dt: float, n_sub: int) -> tuple[Any, Any, Any]:
    """(hold Function over one sample, plant system, mesh-force Function) of the true plant."""
    import casadi as ca

    from gearctl.sim.cases import plant_stiffness_model
    from gearctl.sim.integrate import RIPPLE_CUTOFF_HZ, RIPPLE_ZETA

    look = plant_stiffness_model(_curve(cfg.pair, cfg.plant_model))
    system = _builder(cfg.plant)(cfg.pair, look, damping_ratio=cfg.damping_ratio, output="pinion")
    n, fq = int(system.n), int(system.f)
    pv = np.asarray(system.param_values, dtype=float)
    ratio = float(cfg.pair.gear_ratio)
    t = ca.SX.sym("t")
    xa = ca.SX.sym("xa", n + 2)
    u = ca.SX.sym("u")
    wc = 2.0 * math.pi * RIPPLE_CUTOFF_HZ
    mf = system.metadata["mesh_force"]

    def rhs(tt: Any, z: Any) -> tuple[Any, Any]:
        pp = ca.SX(ca.DM(pv))
        pp[0] = cfg.load.casadi(tt)
        xd = system.dynamics(z[:n], u, pp)
        e = z[fq + 1] - cfg.profile.casadi(tt, order=1) / ratio
        r = e - z[n] - 2.0 * RIPPLE_ZETA * z[n + 1]
        te = z[1] - z[0] / ratio
        eg = z[1] - cfg.profile.casadi(tt, order=0) / ratio
        sig = ca.vertcat(e, r, te, eg, u, mf(z[:n], pp), z[fq])
        return ca.vertcat(xd, wc * z[n + 1], wc * r), sig

    k1, sig = rhs(t, xa)
    k2, _ = rhs(t + dt / 2, xa + dt / 2 * k1)
    k3, _ = rhs(t + dt / 2, xa + dt / 2 * k2)
    k4, _ = rhs(t + dt, xa + dt * k3)
    acc = ca.vertcat(t, xa)
    nxt = ca.vertcat(t + dt, xa + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    step = ca.Function("nmpc_plant_step", [acc, u], [nxt, sig])
    ma = step.mapaccum("nmpc_plant_hold", n_sub)
    a0 = ca.SX.sym("a0", n + 3)
    uu = ca.SX.sym("uu")
    A, S = ma(a0, ca.repmat(uu, 1, n_sub))
    hold = ca.Function("nmpc_hold", [a0, uu], [A[:, -1], S])
    return hold, system, mf


@dataclass
class NMPCResult:
    """An NMPC run in the loop of a scenario.

    Attributes
    ----------
    t : ndarray (n + 1,)
        Sample times [s].
    x : ndarray (n + 1, 4)
        Plant states at the samples (theta1, theta2 [rad], omega1, omega2 [rad/s]).
    u : ndarray (n,)
        Torque acting over each sample [N*m].
    solve_times_s : ndarray (m,)
        Wall time of every solve [s] (m < n with the measured delay: the controller is busy).
    delays : ndarray (m,)
        Samples between each solve's measurement and its torque acting.
    commands : ndarray (m,)
        The torque each solve chose [N*m].
    statuses : list of str
    metrics : dict
        Keys as :meth:`SimulationResult.metrics` (module docstring).
    info : dict
        Settings (Ts, horizon, solver, weights, delay, ...).
    interrupted : bool
        Ctrl-C stopped the run: everything here is the computed part only.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    solve_times_s: np.ndarray
    delays: np.ndarray
    commands: np.ndarray
    statuses: list[str]
    n_failed: int
    metrics: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    interrupted: bool = False

    def summary(self) -> dict[str, Any]:
        """JSON-able: settings, solve times against Ts, failures, metrics (units in the keys)."""
        st = self.solve_times_s
        Ts = float(self.info["Ts_s"])
        p99 = float(np.percentile(st, 99)) if st.size else math.nan
        return {"controller": "nmpc", **{k: v for k, v in self.info.items() if k != "pair"},
                "n_samples": int(self.u.size), "n_solves": int(st.size),
                "n_failed_solves": int(self.n_failed),
                "solve_time_mean_s": float(np.mean(st)) if st.size else math.nan,
                "solve_time_p99_s": p99, "solve_time_max_s": float(np.max(st)) if st.size else math.nan,
                "real_time_at_this_Ts": bool(p99 < Ts),
                "delay_samples_mean": float(np.mean(self.delays)) if self.delays.size else math.nan,
                "delay_samples_max": int(np.max(self.delays)) if self.delays.size else 0,
                "t_start_s": float(self.t[0]), "t_reached_s": float(self.t[-1]),
                "interrupted": bool(self.interrupted), **self.metrics}

    def plot(self, ax: Any = None) -> Any:
        """Held torque and gear speed error over the run."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3.5))
        ax.step(self.t[:-1], self.u, where="post", label="T1 [N*m]")
        ax.set_xlabel("t [s]")
        ax.set_title(f"NMPC ({self.info.get('solver')}), Ts = {self.info.get('Ts_s'):g} s, "
                     f"delay {self.info.get('delay')}")
        ax.legend()
        return ax


def _metrics(cfg: Any, t: np.ndarray, S: np.ndarray, t_start: float, t_end: float,
             x_last: np.ndarray, fq: int = 2) -> dict[str, float]:
    """Full-rate metrics from the per-step signals S (7, n) at the step start times t (n,)."""
    e, r, te, eg, T1, Fm, _ = S
    steady_start = float(cfg.profile.end_of_motion_change) + float(cfg.settling)
    truncated = t_end <= steady_start
    t0 = 0.5 * (t_start + t_end) if truncated else steady_start
    m = t >= t0 - 1e-12
    f_static = float(cfg.load.nominal) / cfg.pair.gear.base_radius

    def rms(v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(v**2)))

    return {
        "final_pinion_speed_rad_per_s": float(x_last[fq]),
        "final_gear_speed_rad_per_s": float(x_last[fq + 1]),
        "te_steady_mean_rad": float(np.mean(te[m])), "te_steady_rms_rad": rms(te[m]),
        "te_steady_p2p_rad": float(np.ptp(te[m])),
        "gear_speed_ripple_p2p_rad_per_s": float(np.ptp(r[m])),
        "gear_speed_ripple_rms_rad_per_s": rms(r[m]),
        "gear_speed_error_max_rad_per_s": float(np.max(np.abs(e[m]))),
        "gear_speed_error_steady_mean_rad_per_s": float(np.mean(e[m])),
        "gear_speed_error_steady_rms_rad_per_s": rms(e[m]),
        "gear_tracking_error_max_rad": float(np.max(np.abs(eg))),
        "gear_tracking_error_steady_mean_rad": float(np.mean(eg[m])),
        "peak_input_torque_N_m": float(np.max(np.abs(T1))),
        "rms_input_torque_N_m": rms(T1), "rms_input_torque_steady_N_m": rms(T1[m]),
        "max_mesh_force_steady_N": float(np.max(Fm[m])),
        "dynamic_factor": float(np.max(Fm[m])) / f_static,
        "steady_window_start_s": t0, "steady_window_truncated": bool(truncated),
    }


def simulate_nmpc(cfg: Any, *, Ts: float = 1e-4, horizon: int = 10, harmonics: int = 5,
                  substeps: int = 2, mode: str = "rti", solver: str | None = None,
                  torque_limit: float = 60.0, weights: Any = None, delay: Any = "ignored",
                  t_start: float = 0.0, max_failed: float = 0.1, compensate: bool = True,
                  jit: bool = False, quiet: bool | None = None) -> NMPCResult:
    """Run the NMPC of ``cfg``'s pair in the loop from ``t_start`` to ``cfg.t_end`` (module docstring).

    Parameters
    ----------
    cfg : SimulationConfig
        The scenario (pair, plant model, damping, reference, load case, ``dt``, ``t_end``).
    Ts, horizon, harmonics, substeps, mode, solver, torque_limit, weights
        See :func:`build_nmpc`.
    delay : 'ignored', 'measured' or int >= 0
        How the computation time enters (module docstring).
    t_start : float
        Start time on the scenario's reference [s], 0 <= t_start < t_end.
    compensate : bool
        With a delay: solve from the state the model predicts at the sample the torque will act
        (the committed torques applied through the NMPC's own model; 'measured' predicts with the
        previous solve's delay). False: solve from the measured state (no compensation).
    max_failed : float
        Fraction of failed solves above which the run is a :class:`SolverError` (a failed solve
        keeps the previous torque and is counted).

    Raises
    ------
    InputError
        Ts not a multiple of dt, t_start out of range, bad settings (see :func:`build_nmpc`).
    SolverError
        Too many failed solves (the message names the last status).
    Interrupted
        Ctrl-C; ``partial`` is the :class:`NMPCResult` of the computed samples.
    """
    from gearctl._progress import progress
    from gearctl.models import operating_point

    dt = float(cfg.dt)
    Ts = check_positive("Ts", Ts, "s")
    k = Ts / dt
    if k < 1 - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        raise InputError(f"'Ts' = {Ts!r} s must be a whole multiple of the integration step "
                         f"'dt' = {dt!r} s")
    n_sub = round(k)
    t_start = float(t_start)
    if not (0.0 <= t_start < cfg.t_end - Ts / 2):
        raise InputError(f"'t_start' = {t_start!r} s must be in [0, t_end - Ts) = [0, "
                         f"{cfg.t_end - Ts:g}) s")
    dly = _delay(delay)
    mpc, info = build_nmpc(cfg, Ts=Ts, horizon=horizon, harmonics=harmonics, substeps=substeps,
                           mode=mode, solver=solver, torque_limit=torque_limit, weights=weights,
                           t_start=t_start, jit=jit)
    info["delay"] = dly
    info["delay_compensation"] = bool(compensate) and dly not in ("ignored", 0)
    info["t_start_s"] = t_start
    info["load_knowledge"] = cfg.load_knowledge
    info["plant_model"] = cfg.plant_model
    hold, system, _ = _plant_hold(cfg, dt, n_sub)
    ratio, J_eq, N = info["ratio"], info["J_eq_kg_m2"], mpc.N
    n = max(1, round((cfg.t_end - t_start) / Ts))
    T2_0 = float(cfg.load.evaluate(t_start))
    th1 = float(cfg.profile.evaluate(t_start, order=0))
    w1 = float(cfg.profile.evaluate(t_start, order=1))
    xk = operating_point(system, pinion_speed=w1, load_torque=T2_0, theta1=th1)[0]
    if cfg.initial == "unloaded" and t_start == 0.0:
        xk = np.zeros(system.n)
        xk[0], xk[1], xk[system.f], xk[system.f + 1] = th1, th1 / ratio, w1, w1 / ratio
    nominal = float(cfg.load.nominal)

    # the NMPC sees the angles shifted by whole mesh periods (pinion 2 pi/z1, gear 2 pi/z2): the
    # mesh phase and the deflection are unchanged, and the angles stay O(2 pi/z) instead of
    # O(1000 rad), whose tiny differences (the deflection ~1e-5 rad) IPOPT cannot resolve
    P1 = 2.0 * math.pi / cfg.pair.pinion.teeth
    P2 = 2.0 * math.pi / cfg.pair.gear.teeth

    base = [math.floor(float(xk[0]) / P1)]

    def shift(theta1: float) -> float:
        """The periods subtracted: re-based (warm start translated) once theta1 has moved on
        by 64 mesh periods, so the warm start never sees a jump of the coordinates."""
        m_new = math.floor(theta1 / P1)
        if abs(m_new - base[0]) >= 64:
            mpc.translate(offset(base[0] - m_new))
            base[0] = m_new
        return base[0]

    def params(t: float, m: float = 0.0) -> np.ndarray:
        ts = t + Ts * np.arange(N + 1)
        T2 = float(cfg.load.evaluate(t)) if cfg.load_knowledge == "known" else nominal
        a1 = cfg.profile.evaluate(ts, order=2)
        P = np.column_stack([cfg.profile.evaluate(ts, order=0) / ratio - m * P2,
                             cfg.profile.evaluate(ts, order=1) / ratio, a1 / ratio,
                             T2 / ratio + J_eq * a1, np.full(N + 1, T2)])
        return P.ravel()

    acc = np.concatenate([[t_start], xk, [0.0, 0.0]])
    nx, fq = int(system.n), int(system.f)

    def offset(m: float) -> np.ndarray:
        """Whole mesh periods on the two shaft angles (the state's first two entries)."""
        d = np.zeros(nx)
        d[0], d[1] = m * P1, m * P2
        return d

    u_act = float(T2_0 / ratio + J_eq * cfg.profile.evaluate(t_start, order=2))
    u_last_cmd = np.array([u_act])
    pending: list[tuple[int, float]] = []  # (sample index from which it acts, torque)
    busy_until = 0
    d_last = 1  # the measured delay's first guess [samples]

    def predict(x: np.ndarray, i: int, d: int, u_now: float) -> np.ndarray:
        """The model's state d samples on, under the torques already committed (compensation)."""
        T2 = float(cfg.load.evaluate(t_start + i * Ts)) if cfg.load_knowledge == "known" else nominal
        ps = np.array([0.0, 0.0, 0.0, 0.0, T2])
        u = u_now
        for j in range(i, i + d):
            for k, v in pending:
                if k <= j:
                    u = v
            x = np.asarray(mpc.model_step(x, u, ps)).ravel()
        return x
    last_solve = 0  # the sample of the previous solve (the RTI's initial solves are at sample 0)
    ts_, xs, us, times, delays, statuses, sig = [t_start], [xk.copy()], [], [], [], [], []
    cmds: list[float] = []
    cpu: list[float] = []
    failed = 0
    interrupted = False
    if mode == "rti":  # initialise the RTI at the first state (not part of the run's timings)
        m = shift(acc[1])
        for _ in range(RTI_INIT_ITERATIONS):
            mpc.solve(acc[1:1 + nx] - offset(m), u_last_cmd,
                      params(t_start, m), shift=0)
    try:
        for i in progress(range(n), desc="NMPC", quiet=quiet):
            t = t_start + i * Ts
            if dly != "measured" or i >= busy_until:
                # the sample the torque will act at (measured: the previous solve's delay)
                d_plan = 0 if (dly == "ignored" or not compensate) else (
                    dly if isinstance(dly, int) else d_last)
                x_solve = predict(acc[1:1 + nx].copy(), i, d_plan, float(u_act)) if d_plan else acc[1:1 + nx]
                m = shift(float(x_solve[0]))
                c0 = time.process_time()
                ui, st = mpc.solve(x_solve - offset(m), u_last_cmd,
                                   params(t + d_plan * Ts, m), shift=i + d_plan - last_solve)
                last_solve = i + d_plan
                cpu.append(time.process_time() - c0)
                if not st.success:
                    failed += 1
                    ui = u_last_cmd
                # the QP meets the bounds to its tolerance (~1e-8 N*m); the drive saturates exactly
                ui = np.clip(np.asarray(ui, dtype=float), -torque_limit, torque_limit)
                times.append(st.wall_time_s)
                statuses.append(st.status)
                d = (dly if isinstance(dly, int) else
                     0 if dly == "ignored" else max(1, math.ceil(st.wall_time_s / Ts - 1e-12)))
                delays.append(d)
                d_last = d
                pending.append((i + d, float(np.asarray(ui).ravel()[0])))
                cmds.append(pending[-1][1])
                u_last_cmd = np.asarray(ui, dtype=float).ravel()
                if dly == "measured":
                    busy_until = i + d
            while pending and pending[0][0] <= i:
                u_act = pending.pop(0)[1]
            a_next, S = hold(acc, u_act)
            acc = np.asarray(a_next).ravel()
            sig.append(np.asarray(S))
            us.append(u_act)
            ts_.append(t + Ts)
            xs.append(acc[1:1 + nx].copy())
            if not np.all(np.isfinite(acc)):
                raise SolverError(f"the plant state became non-finite at t = {t + Ts:.6g} s")
    except KeyboardInterrupt:
        interrupted = True
    if not us:
        raise Interrupted("interrupted before the first sample", partial=None)
    S = np.hstack(sig)
    tt = t_start + dt * np.arange(S.shape[1])
    res = NMPCResult(np.array(ts_), np.array(xs), np.array(us), np.array(times), np.array(delays),
                     np.array(cmds), statuses, failed, info=info, interrupted=interrupted)
    res.info["solve_cpu_time_mean_s"] = float(np.mean(cpu)) if cpu else math.nan
    res.info["solve_cpu_time_p99_s"] = float(np.percentile(cpu, 99)) if cpu else math.nan
    res.metrics = _metrics(cfg, tt, S, t_start, float(res.t[-1]), res.x[-1], fq)
    if interrupted:
        raise Interrupted(f"interrupted at t = {res.t[-1]:.6g} s", partial=res)
    if failed > max_failed * max(len(times), 1):
        raise SolverError(f"{failed} of {len(times)} NMPC solves failed ({mpc.solver_name}; last "
                          f"status {statuses[-1]!r})")
    return res
