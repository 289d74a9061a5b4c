"""Receding-horizon (nonlinear) MPC with its own zero-order hold (issue 16.1).

This module holds the torque itself (the compiled sampled-data loop of ``gearctl.drive`` cannot
call a solver per sample); see :mod:`gearctl.optimal.nmpc` for the NMPC inside a ``simulate``
scenario: at every sample t_k = k Ts the controller measures the plant state, solves its
horizon problem and applies u_k, held constant over [t_k, t_k + Ts) (zero-order hold). The
computation time is *ignored* in the simulation (the torque acts at t_k) and *measured* per
sample, so one can say at which Ts the controller would run in real time.

:class:`MPC` is the generic core: a discrete model x+ = F(x, u, p) (p: parameters such as the
reference time), a stage cost l(x, u, u_prev, p), box limits on u, a horizon N; direct multiple
shooting (states and inputs are decision variables, x_{i+1} = F(x_i, u_i) as equality
constraints). Two modes:

* ``"full"``: to convergence at every sample: IPOPT (the robust reference), FATROP (interior
  point exploiting the stage structure, detected by ``structure_detection='auto'``) or
  ``sqpmethod`` with a QP solver;
* ``"rti"``: real-time iteration -- one SQP step (``sqpmethod`` with ``max_iter`` 1) from the
  previous solution shifted by one sample (primal and multipliers), its QP solved by 'qrqp'
  (CasADi's active-set QP, default), 'osqp' or 'hpipm' (Riccati-based, given the OCP structure
  N, nx, nu, ng per stage).

Every problem is built with ``expand=True`` (SX evaluation of the whole NLP), which made the
solves ~10x faster than MX evaluation here.

:func:`gear_nmpc` builds it for the 2-DOF pair: model = pair2dof with the mesh stiffness as
``harmonics`` Fourier harmonics, RK4 with ``substeps`` steps per sample; cost on the gear-speed
error, the gear acceleration (the mesh-frequency ripple the gear feels), the torque above the
static one and the torque rate; |T1| limit. The plant is the true piecewise curve.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_int, check_positive
from gearctl.errors import InputError, SolverError
from gearctl.optimal.gains import SolverStats

__all__ = ["MPC", "MPCRun", "compare_with_gear_law", "gear_nmpc", "simulate_mpc"]

MODES = ("full", "rti")
#: Solvers: NLP solvers for 'full' (IPOPT, FATROP with the OCP structure detected), QP solvers of
#: the SQP step ('rti': one step; 'full': sqpmethod to convergence). HPIPM gets the OCP
#: structure (N, nx, nu, ng per stage) from the stage-wise ordering below.
NLP_SOLVERS = ("ipopt", "fatrop")
QP_SOLVERS = ("qrqp", "osqp", "hpipm")
SOLVERS = NLP_SOLVERS + QP_SOLVERS


def _curve(pair: Any, model: str) -> Any:
    """The pair's mesh stiffness curve of ``model`` (warnings of the model silenced)."""
    import warnings

    from gearctl.stiffness import mesh_stiffness

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mesh_stiffness(pair, model=model)


def _qp_options(name: str, N: int, nx: int, nu: int) -> dict[str, Any]:
    if name == "qrqp":
        return {"print_iter": False, "print_header": False, "error_on_fail": False}
    if name == "osqp":
        return {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000},
                "error_on_fail": False}
    # HPIPM: stage k holds x_k (nx) and u_k (nu, none at the last stage); the only general
    # constraint is x_0 = x0 at stage 0 (the input limits are bounds), the gaps are the dynamics
    return {"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [nx] + [0] * N,
            "error_on_fail": False, "hpipm": {"iter_max": 100}}


class MPC:
    """Multiple-shooting MPC of a discrete model (module docstring).

    The state is augmented with the previous input, z = [x; u_prev] (so a rate cost stays
    inside one stage), the decision vector is ordered stage-wise, w = [z_0, u_0, z_1, u_1, ...,
    z_N], and the constraints g = [z_1 - (F(x_0, u_0), u_0), z_0 - (x0, u_prev), z_2 - ...]:
    the form FATROP's structure detection and HPIPM's stage structure need.

    Parameters
    ----------
    F : casadi.Function
        ``(x, u, p) -> x_next`` (one sample).
    stage : callable
        ``stage(x, u, u_prev, p) -> scalar`` CasADi expression (the cost of one sample).
    nx, nu, n_p : int
        Sizes of x, u and p (the parameter vector of the whole horizon).
    N : int
        Horizon (samples, >= 1).
    u_min, u_max : float or array, optional
        Input limits (None: unbounded); bounds on the u_k.
    mode : str
        'full' (to convergence) or 'rti' (one SQP step per sample, warm-started).
    solver : str, optional
        One of :data:`SOLVERS`: 'ipopt' or 'fatrop' (full only), 'qrqp', 'osqp' or 'hpipm' (the
        QP of sqpmethod). Default: 'ipopt' for full, 'qrqp' for rti.
    qpsol : str, optional
        Former name of ``solver`` for the RTI QP (kept; ignored in 'full' mode without ``solver``).
    p_step : callable, optional
        ``p_step(p, i) -> p_i`` the parameters at stage i of the horizon (e.g. the reference
        at t + i Ts); default: the same p at every stage.
    terminal : callable, optional
        ``terminal(x_N, p_N)`` terminal cost.
    max_iter : int
        Iteration limit of the 'full' mode.
    jit : bool
        JIT-compile the NLP's functions with gcc -O2 (CasADi's 'shell' compiler): ~2x less CPU
        per RTI solve here, after a compilation of minutes (not cached).
    """

    def __init__(self, F: Any, stage: Callable[..., Any], nx: int, nu: int, n_p: int, N: int, *,
                 u_min: Any = None, u_max: Any = None, mode: str = "rti", solver: str | None = None,
                 qpsol: str | None = None, p_step: Callable[[Any, int], Any] | None = None,
                 terminal: Callable[..., Any] | None = None, max_iter: int = 200,
                 jit: bool = False):
        import casadi as ca

        self.N = check_int("horizon", N, 1, 10_000)
        self.mode = check_in("mode", mode, MODES)
        if solver is None:
            solver = (qpsol or "qrqp") if self.mode == "rti" else "ipopt"
        self.solver_kind = check_in("solver", solver, SOLVERS)
        if self.mode == "rti" and solver in NLP_SOLVERS:
            raise InputError(f"'solver' = {solver!r} is an interior-point NLP solver; the real-time "
                             f"iteration is one SQP step: choose one of {list(QP_SOLVERS)}, or "
                             "mode 'full'")
        self.qpsol = solver if solver in QP_SOLVERS else None
        max_iter = check_int("max_iter", max_iter, 1, 100_000)
        self.nx, self.nu, self.n_p = int(nx), int(nu), int(n_p)
        N = self.N
        # the state is augmented with the previous input (z = [x; u_prev]) so that a rate cost on
        # u_k - u_{k-1} stays inside one stage: no cross-stage Hessian block (HPIPM, FATROP)
        nz = nx + nu
        Z = [ca.MX.sym(f"z{i}", nz) for i in range(N + 1)]
        U = [ca.MX.sym(f"u{i}", nu) for i in range(N)]
        x0 = ca.MX.sym("x0", nx)
        up = ca.MX.sym("u_prev", nu)
        p = ca.MX.sym("p", n_p)
        J = 0
        w: list[Any] = []
        g: list[Any] = []
        for i in range(N):
            pi = p if p_step is None else p_step(p, i)
            xi, ui_prev = Z[i][:nx], Z[i][nx:]
            w += [Z[i], U[i]]
            J = J + stage(xi, U[i], ui_prev, pi)
            g.append(Z[i + 1] - ca.vertcat(F(xi, U[i], pi), U[i]))
            if i == 0:
                g.append(Z[0] - ca.vertcat(x0, up))
        w.append(Z[N])
        if terminal is not None:
            J = J + terminal(Z[N][:nx], p if p_step is None else p_step(p, N))
        wv = ca.vertcat(*w)
        self._nw = wv.shape[0]
        gv = ca.vertcat(*g)
        nlp = {"x": wv, "f": J, "g": gv, "p": ca.vertcat(x0, up, p)}
        common: dict[str, Any] = {"expand": True, "print_time": False}
        if jit:
            import shutil

            from gearctl.errors import MissingDependencyError

            if shutil.which("gcc") is None:
                raise MissingDependencyError("'jit' needs a C compiler (gcc) on the PATH")
            common.update({"jit": True, "compiler": "shell",
                           "jit_options": {"compiler": "gcc", "flags": ["-O2"], "verbose": False}})
        if solver == "ipopt":
            opts = {**common, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                    "ipopt.max_iter": max_iter}
            self.solver = ca.nlpsol("mpc_ipopt", "ipopt", nlp, opts)
            self.solver_name = "ipopt"
        elif solver == "fatrop":
            opts = {**common, "structure_detection": "auto", "equality": [True] * gv.shape[0],
                    "fatrop.print_level": 0, "fatrop.max_iter": max_iter,
                    # at 1e-8 FATROP stalls on the gear NMPC (return flag 2 after 21 iterations
                    # at IPOPT's answer to 1e-8 N*m); 1e-6 converges in ~7
                    "fatrop.tol": 1e-6}
            self.solver = ca.nlpsol("mpc_fatrop", "fatrop", nlp, opts)
            self.solver_name = "fatrop"
        else:
            opts = {**common, "qpsol": solver, "qpsol_options": _qp_options(solver, N, nz, nu),
                    "max_iter": 1 if self.mode == "rti" else max_iter, "print_header": False,
                    "print_iteration": False, "print_status": False, "error_on_fail": False,
                    "hessian_approximation": "exact"}
            if self.mode == "full":
                opts["tol_pr"], opts["tol_du"] = 1e-8, 1e-6
            self.solver = ca.nlpsol(f"mpc_sqp_{solver}", "sqpmethod", nlp, opts)
            self.solver_name = f"sqpmethod+{solver}" + (" (RTI)" if self.mode == "rti" else "")
        stage_len = nz + nu
        lbw = -np.inf * np.ones(self._nw)
        ubw = np.inf * np.ones(self._nw)
        iu = np.array([i * stage_len + nz + j for i in range(N) for j in range(nu)], dtype=int)
        if u_min is not None:
            lbw[iu] = np.tile(np.broadcast_to(np.asarray(u_min, float), (nu,)), N)
        if u_max is not None:
            ubw[iu] = np.tile(np.broadcast_to(np.asarray(u_max, float), (nu,)), N)
        self.lbw, self.ubw = lbw, ubw
        self._iu = iu
        self._ix = np.array([i * stage_len + j for i in range(N + 1) for j in range(nz)], dtype=int)
        self._nz = nz
        self._w: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start."""
        self._w = self._lam_g = self._lam_x = None

    def translate(self, dx: Any) -> None:
        """Add ``dx`` (nx,) to every state of the stored warm start (a change of coordinates)."""
        if self._w is None:
            return
        d = np.concatenate([np.asarray(dx, dtype=float).ravel(), np.zeros(self.nu)])
        X = self._w[self._ix].reshape(self.N + 1, self._nz) + d
        self._w[self._ix] = X.ravel()

    def solve(self, x0: Any, u_prev: Any, p: Any, *, shift: int = 1) -> tuple[np.ndarray, SolverStats]:
        """Solve at state ``x0``; return the first input and the solver's stats.

        The call is warm-started from the previous solution shifted by ``shift`` samples (the
        samples elapsed since it; primal values and, for the SQP solvers, the multipliers);
        ``shift=0``: unshifted (repeated calls at the same sample = further SQP iterations).
        """
        x0 = np.asarray(x0, dtype=float).ravel()
        nu, N, nz = self.nu, self.N, self._nz
        up = np.asarray(u_prev, float).ravel()
        z0 = np.concatenate([x0, up])
        w0 = np.empty(self._nw)
        if self._w is None:
            w0[self._ix] = np.tile(z0, N + 1)
            w0[self._iu] = np.tile(up, N)
            lam_g = np.zeros(nz * (N + 1))
            lam_x = np.zeros(self._nw)
        else:
            X = self._w[self._ix].reshape(N + 1, nz)
            U = self._w[self._iu].reshape(N, nu)
            k = min(max(int(shift), 0), N)
            if k:
                X = np.vstack([X[k:], np.repeat(X[-1:], k, axis=0)])
                U = np.vstack([U[k:], np.repeat(U[-1:], k, axis=0)])
            X[0] = z0
            w0[self._ix] = X.ravel()
            w0[self._iu] = U.ravel()
            lam_g, lam_x = self._lam_g, self._lam_x
        kw: dict[str, Any] = {}
        if self.qpsol is not None:  # the interior-point solvers are not warm-started in the duals
            kw = {"lam_g0": lam_g, "lam_x0": lam_x}
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=0.0, ubg=0.0,
                          p=np.concatenate([x0, up, np.asarray(p, float).ravel()]), **kw)
        wall = time.perf_counter() - t0
        st = self.solver.stats()
        status = str(st.get("return_status", "unknown"))
        finite = bool(np.all(np.isfinite(np.asarray(sol["x"]))))
        if self.mode == "full":
            ok = bool(st.get("success", False)) and finite
        else:
            # one SQP step stops at its iteration limit by design: success = the QP was solved
            ok = status in ("Maximum_Iterations_Exceeded", "Solve_Succeeded") and finite
        stats = SolverStats(self.solver_name, status, bool(ok), int(st.get("iter_count", -1)), wall)
        if finite:
            self._w = np.asarray(sol["x"]).ravel()
            self._lam_g = np.asarray(sol["lam_g"]).ravel()
            self._lam_x = np.asarray(sol["lam_x"]).ravel()
        else:
            self.reset()
        if self._w is None:
            return up[:nu].copy(), stats
        return self._w[self._iu[:nu]].copy(), stats


@dataclass
class MPCRun:
    """A simulated MPC run with its zero-order hold.

    Attributes
    ----------
    t : ndarray (n + 1,)
        Sample times [s].
    x : ndarray (n + 1, nx)
        Plant states at the samples.
    u : ndarray (n,)
        Held torques [N*m].
    solve_times_s : ndarray (n,)
        Wall time of every solve [s].
    statuses : list of str
    Ts : float
    solver : str
    metrics : dict
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    solve_times_s: np.ndarray
    statuses: list[str]
    Ts: float
    solver: str
    n_failed: int
    metrics: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: solve time mean/p99 against Ts, failures, metrics."""
        st = self.solve_times_s
        return {"solver": self.solver, "Ts_s": self.Ts, "n_samples": int(st.size),
                "solve_time_mean_s": float(np.mean(st)), "solve_time_p99_s": float(np.percentile(st, 99)),
                "real_time_at_this_Ts": bool(np.percentile(st, 99) < self.Ts),
                "n_failed_solves": self.n_failed, **self.metrics}

    def plot(self, ax: Any = None) -> Any:
        """Torque and gear speed over the run."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3.5))
        ax.step(self.t[:-1], self.u, where="post", label="T1 [N*m]")
        ax.set_xlabel("t [s]")
        ax.set_title(f"MPC ({self.solver}), Ts = {self.Ts:g} s")
        ax.legend()
        return ax


def gear_nmpc(pair: Any = None, *, Ts: float = 1e-4, horizon: int = 10, harmonics: int = 5,
              substeps: int = 4, speed: float | None = None, load: float = 20.0,
              torque_limit: float = 60.0,
              weights: tuple[float, float, float, float] = (1.0, 1e-6, 1e-3, 1e-6),
              damping_ratio: float | None = None, plant_model: str | None = None,
              mode: str = "rti", qpsol: str = "qrqp") -> tuple[MPC, dict[str, Any]]:
    """NMPC of the 2-DOF pair (module docstring) and what :func:`simulate_mpc` needs.

    Parameters
    ----------
    Ts : float
        Sample time [s].
    horizon : int
        N >= 1 samples.
    harmonics : int
        Fourier harmonics of the stiffness in the controller's model (>= 0).
    substeps : int
        RK4 steps per sample of the model.
    speed : float
        Pinion reference speed [rad/s] (default ``defaults.REFERENCE_SPEED``); the gear's is
        speed / i.
    load : float
        Load torque the model assumes [N*m].
    torque_limit : float
        |T1| <= torque_limit [N*m].
    weights : 4 floats >= 0
        On (omega2 - omega2_ref)^2 [(rad/s)^-2], gear acceleration^2, (T1 - T2/i)^2, (dT1)^2.
    """
    import casadi as ca

    from gearctl import defaults
    from gearctl.models import pair2dof
    from gearctl.symbolic.discrete import rk4_substeps
    if pair is None:
        from gearctl.catalog import default_pair

        pair = default_pair()
    Ts = check_positive("Ts", Ts, "s")
    N = check_int("horizon", horizon, 1, 10_000)
    nh = check_int("harmonics", harmonics, 0, 60)
    m = check_int("substeps", substeps, 1, 1000)
    speed = check_positive("speed", defaults.REFERENCE_SPEED if speed is None else speed, "rad/s")
    torque_limit = check_positive("torque_limit", torque_limit, "N*m")
    w = np.asarray(weights, dtype=float)
    if w.size != 4 or np.any(~np.isfinite(w)) or np.any(w < 0):
        raise InputError(f"'weights' must be 4 values >= 0 (speed, ripple, torque, rate) "
                         f"(got {list(weights)})")
    zeta = defaults.DAMPING_RATIO if damping_ratio is None else damping_ratio
    model_name = plant_model or defaults.PLANT_MODEL
    curve = _curve(pair, model_name)
    system = pair2dof(pair, curve.fourier(max(nh, 1)) if nh else float(curve.mean),
                      damping_ratio=zeta, output="gear")
    pv = np.asarray(system.param_values, dtype=float)
    pv[0] = load
    ratio = float(pair.gear_ratio)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    f = ca.Function("f", [x, u], [system.dynamics(x, u, ca.DM(pv))])
    xk = rk4_substeps(f, x, Ts / m, m, u)
    p = ca.SX.sym("p", 1)
    F = ca.Function("F", [x, u, p], [xk])
    w2ref = speed / ratio
    u_static = load / ratio

    def stage(xs: Any, us: Any, u_prev: Any, ps: Any) -> Any:
        a2 = f(xs, us)[3]
        return (w[0] * (xs[3] - w2ref) ** 2 + w[1] * a2**2 + w[2] * (us - u_static) ** 2
                + w[3] * (us - u_prev) ** 2)

    mpc = MPC(F, stage, 4, 1, 1, N, u_min=-torque_limit, u_max=torque_limit, mode=mode, qpsol=qpsol)
    info = {"Ts_s": Ts, "horizon": N, "harmonics": nh, "substeps": m, "speed_rad_per_s": speed,
            "load_N_m": load, "torque_limit_N_m": torque_limit, "weights": w.tolist(),
            "damping_ratio": zeta, "plant_model": model_name, "ratio": ratio,
            "mode": mode, "qpsol": qpsol if mode == "rti" else None, "pair": pair}
    return mpc, info


def simulate_mpc(mpc: MPC, info: dict[str, Any], *, t_end: float = 0.01, dt: float = 1e-6,
                 load_step: float = 0.0, t_step: float | None = None, quiet: bool | None = None) -> MPCRun:
    """Run ``mpc`` (from :func:`gear_nmpc`) against the true piecewise plant with a ZOH.

    The plant (:func:`gearctl.sim.cases.build_plant`: pair2dof with the exact piecewise curve)
    is integrated with RK4 at ``dt``; Ts must be a multiple of dt. Starts at the static
    operating point at speed. Computation time ignored (torque applied at the sample).

    Raises
    ------
    InputError
        t_end <= 0, Ts not a multiple of dt.
    SolverError
        More than 10 % of the solves failed (each failure keeps the previous torque).
    """
    import casadi as ca

    from gearctl._progress import progress
    from gearctl.catalog import default_pair
    from gearctl.models import operating_point, pair2dof
    from gearctl.sim.cases import plant_stiffness_model
    from gearctl.symbolic.discrete import rk4_substeps

    t_end = check_positive("t_end", t_end, "s")
    dt = check_positive("dt", dt, "s")
    Ts = float(info["Ts_s"])
    k = Ts / dt
    if abs(k - round(k)) > 1e-6 * k:
        raise InputError(f"'Ts' = {Ts!r} s must be a multiple of the plant step dt = {dt!r} s")
    n_sub = round(k)
    n = max(1, round(t_end / Ts))
    pair = info.get("pair") or default_pair()
    look = plant_stiffness_model(_curve(pair, info["plant_model"]))
    system = pair2dof(pair, look, damping_ratio=info["damping_ratio"], output="pinion")
    pv = np.asarray(system.param_values, dtype=float)
    load = float(info["load_N_m"])
    t_step = 0.5 * t_end if t_step is None else float(t_step)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    T2 = ca.SX.sym("T2")
    pp = ca.SX(ca.DM(pv))
    pp[0] = T2
    f = ca.Function("plant", [x, u, T2], [system.dynamics(x, u, pp)])
    step = ca.Function("rk4", [x, u, T2], [rk4_substeps(f, x, dt, 1, u, T2)])
    hold = step.fold(n_sub)
    ratio = float(info["ratio"])
    speed = float(info["speed_rad_per_s"])
    xk = operating_point(system, pinion_speed=speed, load_torque=load)[0]
    u_prev = np.array([load / ratio])
    ts, xs, us, times, statuses = [0.0], [xk.copy()], [], [], []
    failed = 0
    for i in progress(range(n), desc="MPC", quiet=quiet):
        t = i * Ts
        ui, st = mpc.solve(xk, u_prev, [t])
        if not st.success:
            failed += 1
            ui = u_prev
        times.append(st.wall_time_s)
        statuses.append(st.status)
        T2v = load + (load_step if t >= t_step - 0.5 * Ts else 0.0)
        xk = np.asarray(hold(xk, ui, T2v)).ravel()
        u_prev = np.asarray(ui, dtype=float).ravel()
        us.append(float(u_prev[0]))
        ts.append(t + Ts)
        xs.append(xk.copy())
    if failed > 0.1 * n:
        raise SolverError(f"{failed} of {n} MPC solves failed ({mpc.solver_name}; last status "
                          f"{statuses[-1]})")
    X = np.array(xs)
    U = np.array(us)
    e_w = X[:, 3] - speed / ratio
    run = MPCRun(np.array(ts), X, U, np.array(times), statuses, Ts, mpc.solver_name, failed)
    run.metrics = {"gear_speed_error_rms_rad_per_s": float(np.sqrt(np.mean(e_w**2))),
                   "gear_speed_error_max_rad_per_s": float(np.max(np.abs(e_w))),
                   "torque_rms_N_m": float(np.sqrt(np.mean(U**2))),
                   "torque_max_N_m": float(np.max(np.abs(U)))}
    return run


def compare_with_gear_law(run: MPCRun, info: dict[str, Any], *, load_step: float = 2.0,
                          t_step: float | None = None, dt: float = 2e-6,
                          controller_stiffness: str = "harmonics:10") -> dict[str, Any]:
    """The gear law (default gains, nominal load) on the same window as ``run``, same metrics.

    Both start at the static operating point at speed on the same true piecewise plant with the
    same unknown load step; the law runs in continuous time (RK4 at ``dt``), its signals sampled
    at the MPC's Ts.
    """
    from gearctl.optimal.gains import GainWindow

    Ts = run.Ts
    t_end = float(run.t[-1])
    t_step = 0.5 * t_end if t_step is None else float(t_step)
    win = GainWindow.from_scenario("gear", pair=info.get("pair"), speed=info["speed_rad_per_s"],
                                   load_step=load_step,
                                   t_settle=0.0, t_step=round(t_step / dt) * dt,
                                   t_end=round(t_end / dt) * dt, dt=dt,
                                   controller_stiffness=controller_stiffness,
                                   plant_model=info["plant_model"], load=info["load_N_m"],
                                   damping_ratio=info["damping_ratio"])
    _, sig = win.trace(win.reference_gains, every=round(Ts / dt))
    e_w, T1 = sig[0], sig[1][:-1]
    law = {"gear_speed_error_rms_rad_per_s": float(np.sqrt(np.mean(e_w**2))),
           "gear_speed_error_max_rad_per_s": float(np.max(np.abs(e_w))),
           "torque_rms_N_m": float(np.sqrt(np.mean(T1**2))),
           "torque_max_N_m": float(np.max(np.abs(T1)))}
    return {"nmpc": dict(run.metrics), "gear_law": law, "t_end_s": t_end, "load_step_N_m": load_step,
            "t_step_s": t_step, "Ts_s": Ts, "law_controller_stiffness": controller_stiffness}
