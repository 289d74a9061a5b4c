"""Loop margins of a gearctl law on the real (flexible) plant, continuous or sampled.

The loop is broken at the plant input (the pinion torque T1). The closed loop is linearised
about the steady, statically loaded mesh: the plant's exact CasADi Jacobians ``A, B`` and the
law's state-feedback gain ``K = -du/dx`` (the tracking law at zero error), so that the loop gain
and the closed loop are

    L(s) = K (sI - A)^-1 B,                x' = (A - B K) x.

Mesh angle
----------
The mesh stiffness k(theta1) makes the linearisation about a *rotating* pair periodic. Its
frozen-time Jacobians are not a valid LTI model: for the gear law (which differentiates k) the
terms k'(theta1) omega1 give frozen eigenvalues in the right half plane at 400 rad/s although the
periodic loop is stable (measured: +88 ... +126 1/s at every frozen angle). The LTI views offered
here therefore freeze the mesh *angle* (the speed terms k' omega1, which excite the loop
parametrically, are left to the Floquet analysis of ``gearctl.stability``):

``"averaged"`` (default)
    ``A, K`` averaged over ``n_angles`` uniformly spaced pinion angles of one mesh period.
a number
    frozen at that pinion angle [rad] (e.g. inside the single- or the double-contact zone).

With the angle frozen the closed-loop poles are the error-dynamics poles plus the linearised
internal dynamics (tested). The speed enters through the mesh frequency z1 Omega1: the summary
gives the sensitivity |S| = 1/|1 + L| there, the factor by which the loop rejects mesh-frequency
disturbances at that speed.

Sampling (``sample_time``): zero-order hold on T1 (``control.c2d(..., 'zoh')``) and a
computation delay of ``delay`` samples (z^-N), the law reading the states at the sample instants.
Margins: gain crossovers (|L| = 1) and phase crossovers (L real and negative) are bracketed on a
dense logarithmic grid and refined by Brent's method on the exact frequency response (python-
control's ``stability_margins`` is used for well-conditioned transfer functions; on these loops,
stiffness ~1e8, its polynomial method is ill-conditioned). Conventions as python-control's: the
gain margin closest to 0 dB, the phase margin of smallest magnitude; the delay margin is the
smallest ``(PM_i mod 360 deg) / omega_i`` over all gain crossovers [s] (0 when the loop is
already unstable).

Continuous time delay (``time_delay`` tau [s], continuous loops only; a sampled loop has its
``delay`` in samples): ``delay_model='exact'`` multiplies the frequency response by
``e^{-j omega tau}`` (margins exact; the closed-loop poles, which are infinitely many, are those
of the loop with a Pade approximant of order :data:`POLES_PADE_ORDER`), ``'pade'`` puts
``control.pade(tau, pade_order)`` in series with the loop (a rational model; margins and poles of
that model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_finite, check_int, check_positive
from gearctl.errors import InputError

__all__ = ["DELAY_MODELS", "LoopMargins", "linear_loop", "loop_margins", "margins_of"]

#: How a continuous time delay enters the margins (module docstring).
DELAY_MODELS = ("exact", "pade")
#: Order of the Pade approximant whose closed-loop poles stand for the exact delay's.
POLES_PADE_ORDER = 10


def _control() -> Any:
    import control

    return control


@dataclass(frozen=True)
class LinearLoop:
    """The linearised loop at one operating point: ``x' = A x + B u``, ``u = -K x``.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        Pinion-torque column [1/(kg*m^2)].
    K : ndarray, shape (1, n)
        Linearised law [N*m per unit state].
    state_names : tuple of str
    speed : float
        Pinion speed Omega1 [rad/s].
    mesh_angle : str or float
        'averaged' or the frozen pinion angle [rad].
    """

    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    state_names: tuple[str, ...]
    speed: float
    mesh_angle: Any

    def loop_gain(self, sample_time: float | None = None, delay: int = 0) -> Any:
        """L = K (sI - A)^-1 B (continuous) or z^-N K (zI - Ad)^-1 Bd (ZOH, Ts) as StateSpace."""
        ct = _control()
        sys = ct.ss(self.A, self.B, self.K, np.zeros((1, 1)), inputs=["T1"], outputs=["T1_fb"],
                    states=list(self.state_names), name="loop_gain")
        if sample_time is None:
            if delay:
                raise InputError("'delay' [samples] needs a 'sample_time'")
            return sys
        sysd = ct.c2d(sys, sample_time, method="zoh")
        if delay:
            zdel = ct.ss(np.diag(np.ones(delay - 1), -1) if delay > 1 else np.zeros((1, 1)),
                         np.eye(delay, 1), np.eye(1, delay, delay - 1), np.zeros((1, 1)),
                         sample_time)
            sysd = ct.series(zdel, sysd)
        return sysd

    def closed_loop_poles(self, sample_time: float | None = None, delay: int = 0) -> np.ndarray:
        """Poles of the loop closed with negative unit feedback through :meth:`loop_gain`."""
        ct = _control()
        L = self.loop_gain(sample_time, delay)
        cl = ct.feedback(L, 1)
        return np.sort_complex(np.linalg.eigvals(np.asarray(cl.A)))


def _operating_state(plant: Any, theta1: float, speed: float, load_torque: float) -> np.ndarray:
    """Steady state at pinion angle theta1: static deflection T2/(r2 k(theta1)), rigid speeds."""
    pair = plant.pair
    r1, r2 = pair.pinion.base_radius, pair.gear.base_radius
    idx = plant.index
    p = np.asarray(plant.p_values, dtype=float).copy()
    p[plant.load_index] = load_torque
    probe = 1e-6  # [m]; the mesh force is linear in the deflection, so F/probe = k exactly
    x = np.zeros(plant.n_states)
    x[idx["theta1"]] = theta1
    x[idx["theta2"]] = (r1 * theta1 - probe) / r2
    k = float(plant.mesh_force(x, p)) / probe
    delta = load_torque / (r2 * k) if k > 0 else 0.0  # k = 0: a rigid test plant
    x[idx["theta2"]] = (r1 * theta1 - delta) / r2
    x[idx["omega1"]] = speed
    x[idx["omega2"]] = speed * r1 / r2
    return x


def _jacobians(loop: Any) -> Any:
    """CasADi Function (x, yd, T2) -> (A, B, K) of the plant and the law."""
    import casadi as ca

    plant, c = loop.plant, loop.controller
    if c.full_state:
        raise InputError("loop margins: 6-DOF laws that measure the full state are not supported")
    from gearctl.drive.iosys import law_state_count

    n_z = law_state_count(c)
    if loop.n_states != plant.n_states + n_z:
        raise InputError("loop margins: the loop has a disturbance observer (load_knowledge="
                         f"{loop.load_knowledge!r}); use 'known' or 'nominal'")
    n = plant.n_states
    r = int(c.relative_degree)
    x = ca.SX.sym("x", n)
    yd = ca.SX.sym("yd", r + 1)
    T2 = ca.SX.sym("T2")
    idx = plant.index
    xc = ca.vertcat(*(x[idx[k]] for k in ("theta1", "theta2", "omega1", "omega2")))
    pc = ca.SX(ca.DM(np.asarray(c.p_values, dtype=float)))
    pc[c.load_index] = T2
    z = ca.SX.sym("z", n_z)
    gains = ca.DM(np.asarray(c.gains, dtype=float))
    u = c.law(xc, yd, gains, pc, z) if n_z else c.law(xc, yd, gains, pc)
    pp = ca.SX(ca.DM(np.asarray(plant.p_values, dtype=float)))
    pp[plant.load_index] = T2
    us = ca.SX.sym("u")
    f_open = plant.dynamics(x, us, pp)
    # the law's own states (the gear law's integrator) join the loop: z' = state_rhs(x, yd, z)
    xz = ca.vertcat(x, z)
    f_all = ca.vertcat(f_open, c.state_rhs(xc, yd, z)) if n_z else f_open
    A = ca.jacobian(f_all, xz)
    B = ca.jacobian(f_all, us)
    K = -ca.jacobian(u, xz)
    return ca.Function("loop_jacobians", [x, us, yd, T2, z], [A, B, K, u])


def linear_loop(loop: Any, speed: float, mesh_angle: Any = "averaged", n_angles: int = 32,
                load_torque: float | None = None) -> LinearLoop:
    """Linearise ``loop`` (a :class:`~gearctl.sim.closed_loop.ClosedLoop`) at constant speed.

    Parameters
    ----------
    loop : ClosedLoop
        From :func:`gearctl.sim.cases.build_loop`.
    speed : float
        Pinion speed Omega1 [rad/s].
    mesh_angle : 'averaged' or float
        Module docstring.
    n_angles : int
        Angles per mesh period for 'averaged' [-].
    load_torque : float, optional
        T2 [N*m] (default: the load's nominal value).
    """
    speed = check_finite("speed", speed, "rad/s")
    T2 = float(loop.load.nominal) if load_torque is None else check_finite("load_torque",
                                                                         load_torque, "N*m")
    pair = loop.plant.pair
    period = float(pair.mesh_period)
    if isinstance(mesh_angle, str):
        if mesh_angle != "averaged":
            raise InputError(f"'mesh_angle' must be 'averaged' or a pinion angle [rad] "
                             f"(got {mesh_angle!r})")
        n_angles = check_int("n_angles", n_angles, minimum=1, maximum=4096)
        angles = (np.arange(n_angles) + 0.5) * period / n_angles
    else:
        angles = np.array([check_finite("mesh_angle", mesh_angle, "rad")])
    jac = _jacobians(loop)
    c = loop.controller
    r = int(c.relative_degree)
    idx = loop.plant.index
    u_op = T2 * pair.pinion.base_radius / pair.gear.base_radius
    As, Bs, Ks = [], [], []
    for th in angles:
        x = _operating_state(loop.plant, float(th), 0.0, T2)  # angle frozen (module docstring)
        y, dy = ((x[idx["theta1"]], x[idx["omega1"]]) if c.output == "pinion"
                 else (x[idx["theta2"]], x[idx["omega2"]]))
        yd = np.zeros(r + 1)
        yd[0], yd[1] = y, dy
        A, B, K, _ = jac(x, u_op, yd, T2, np.zeros(jac.size1_in(4)))
        As.append(np.asarray(A))
        Bs.append(np.asarray(B))
        Ks.append(np.asarray(K))
    names = ["x"] * loop.plant.n_states
    for k, i in idx.items():
        names[i] = k
    names += [f"z{i}" for i in range(As[0].shape[0] - len(names))]
    label = "averaged" if isinstance(mesh_angle, str) else float(angles[0])
    return LinearLoop(np.mean(As, axis=0), np.mean(Bs, axis=0), np.mean(Ks, axis=0), tuple(names),
                      speed, label)


@dataclass
class LoopMargins:
    """Gain, phase and delay margins of one loop gain (continuous or sampled).

    Attributes
    ----------
    gain_margin : float
        Gain margin [-] (inf when the phase never crosses -180 deg).
    phase_margin : float
        Phase margin [deg].
    delay_margin : float
        Extra delay the loop tolerates, PM [rad] / omega_c [s].
    crossover : float
        Gain-crossover frequency omega_c [rad/s].
    phase_crossover : float
        Phase-crossover frequency [rad/s].
    stability_margin : float
        Smallest distance of the Nyquist curve to -1 [-].
    closed_loop_poles : ndarray
        Poles of the closed loop [1/s] (continuous) or [-] (z-plane).
    loop_gain : control.StateSpace
    info : dict
        Operating point and settings.
    """

    gain_margin: float
    phase_margin: float
    delay_margin: float
    crossover: float
    phase_crossover: float
    stability_margin: float
    closed_loop_poles: np.ndarray
    loop_gain: Any = field(repr=False)
    info: dict[str, Any] = field(default_factory=dict)
    #: Every gain crossover [rad/s] and its phase margin [deg].
    all_crossovers: np.ndarray = field(default_factory=lambda: np.array([]), repr=False)
    all_phase_margins: np.ndarray = field(default_factory=lambda: np.array([]), repr=False)
    #: A continuous time delay applied exactly, e^{-j omega tau}, outside ``loop_gain`` [s].
    exact_delay: float = 0.0

    @property
    def sample_time(self) -> float | None:
        """Ts [s] or None (continuous)."""
        return self.info.get("sample_time_s")

    @property
    def closed_loop_stable(self) -> bool:
        """All closed-loop poles strictly stable."""
        p = self.closed_loop_poles
        if self.sample_time is None:
            return bool(np.all(p.real < 0))
        return bool(np.all(np.abs(p) < 1))

    def summary(self) -> dict[str, Any]:
        """JSON-able margins (units in the keys)."""
        mesh = self.info.get("mesh_frequency_rad_per_s")
        extra = {"sensitivity_at_mesh_frequency": self.sensitivity(mesh)} if mesh else {}
        gm_db = 20 * math.log10(self.gain_margin) if self.gain_margin > 0 else -math.inf
        return {
            "gain_margin_dB": gm_db, "phase_margin_deg": self.phase_margin,
            "delay_margin_s": self.delay_margin, "crossover_rad_per_s": self.crossover,
            "phase_crossover_rad_per_s": self.phase_crossover,
            "stability_margin": self.stability_margin,
            "closed_loop_stable": self.closed_loop_stable,
            "closed_loop_pole_max_real_per_s": (float(np.max(self.closed_loop_poles.real))
                                                if self.sample_time is None else None),
            "closed_loop_pole_max_abs": (float(np.max(np.abs(self.closed_loop_poles)))
                                         if self.sample_time is not None else None),
            "gain_crossovers_rad_per_s": [float(w) for w in self.all_crossovers],
            "phase_margins_deg": [float(p) for p in self.all_phase_margins],
            **extra, **self.info,
        }

    def frequency_response(self, omega: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(omega [rad/s], L(j omega) complex) of the loop gain (up to Nyquist when sampled)."""
        ct = _control()
        del ct
        if omega is None:
            omega = _default_grid(self.loop_gain)
        omega = np.asarray(omega, dtype=float)
        return omega, _freq_response(self.loop_gain, omega, self.exact_delay)

    def sensitivity(self, omega: float) -> float:
        """|S(j omega)| = 1/|1 + L(j omega)| at ``omega`` [rad/s] (NaN above Nyquist)."""
        if self.sample_time and omega >= math.pi / self.sample_time:
            return math.nan
        return float(1.0 / abs(1.0 + _freq_response(self.loop_gain, np.array([omega]),
                                                    self.exact_delay)[0]))

    def plot(self, kind: str = "bode", ax: Any = None) -> Any:
        """Bode (``kind='bode'``, two axes) or Nyquist figure; returns the figure."""
        from gearctl.drive.plot import plot_bode, plot_nyquist

        if kind == "bode":
            return plot_bode(self, ax)
        if kind == "nyquist":
            return plot_nyquist(self, ax)
        raise InputError(f"'kind' must be 'bode' or 'nyquist' (got {kind!r})")


def _freq_response(sys: Any, omega: np.ndarray, time_delay: float = 0.0) -> np.ndarray:
    """Exact L(j omega) (or L(e^{j omega Ts})) of a SISO StateSpace, batched solves; times
    e^{-j omega tau} with a ``time_delay`` tau [s]."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if time_delay:
        return _freq_response(sys, omega) * np.exp(-1j * omega * time_delay)
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    C, D = np.asarray(sys.C, dtype=float), np.asarray(sys.D, dtype=float)
    if A.size == 0:
        return np.full(omega.shape, complex(D[0, 0]))
    s = np.exp(1j * omega * sys.dt) if sys.isdtime(strict=True) else 1j * omega
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omega.size, n, 1)))
    return (C @ X)[:, 0, 0] + D[0, 0]


def _brent_roots(fun: Any, grid: np.ndarray, values: np.ndarray) -> list[float]:
    from scipy.optimize import brentq

    roots = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        roots.append(float(brentq(fun, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-13)))
    return roots


def _default_grid(sys: Any) -> np.ndarray:
    A = np.asarray(sys.A, dtype=float)
    if sys.isdtime(strict=True):
        hi = math.pi / sys.dt * (1.0 - 1e-9)
    else:
        ev = np.abs(np.linalg.eigvals(A)) if A.size else np.array([1.0])
        hi = 10.0 * max(float(ev.max()), 10.0)
    lo = 1e-3
    n = max(200, int(400 * math.log10(hi / lo)))
    return np.logspace(math.log10(lo), math.log10(hi), n)


def margins_of(loop_gain: Any, info: dict[str, Any] | None = None,
               omega: np.ndarray | None = None, time_delay: float = 0.0,
               delay_model: str = "exact", pade_order: int = 5) -> LoopMargins:
    """Gain, phase, delay and stability margins of a SISO loop gain (module docstring).

    Parameters
    ----------
    loop_gain : control.StateSpace or control.TransferFunction
        L (negative feedback ``u = -L e`` closes the loop), continuous or discrete.
    info : dict, optional
        Extra JSON-able entries for the summary.
    omega : ndarray, optional
        Search grid [rad/s] (default: 400 points per decade from 1e-3 rad/s up to ten times the
        fastest open-loop pole, or to the Nyquist frequency).
    time_delay : float
        A continuous time delay tau in the loop [s] (>= 0; continuous loops only).
    delay_model : str
        'exact' (e^{-j omega tau}) or 'pade' (``control.pade(tau, pade_order)``); module docstring.
    pade_order : int
        Order of the Pade approximant, in [1, 20].
    """
    from gearctl._validate import check_in

    ct = _control()
    L = ct.ss(loop_gain) if not isinstance(loop_gain, ct.StateSpace) else loop_gain
    if L.ninputs != 1 or L.noutputs != 1:
        raise InputError(f"'loop_gain' must be SISO (got {L.ninputs} inputs, {L.noutputs} outputs)")
    tau = check_positive("time_delay", time_delay, "s", allow_zero=True)
    check_in("delay_model", delay_model, DELAY_MODELS)
    pade_order = check_int("pade_order", pade_order, minimum=1, maximum=20)
    L_poles = L  # the model whose closed loop gives the poles
    if tau and L.isdtime(strict=True):
        raise InputError("'time_delay' is for continuous loops: a sampled loop takes its delay in "
                         "samples ('delay')")
    if tau and delay_model == "pade":
        L = ct.series(ct.ss(ct.tf(*ct.pade(tau, pade_order))), L)
        L_poles, tau = L, 0.0
    elif tau:
        L_poles = ct.series(ct.ss(ct.tf(*ct.pade(tau, POLES_PADE_ORDER))), L)
    if omega is None:
        grid = _default_grid(L)
        if tau:  # resolve the delay's phase: >= 40 points per radian of it up to the grid's end
            extra = np.linspace(grid[0], grid[-1], min(200_000, int(40 * grid[-1] * tau) + 2))
            grid = np.union1d(grid, extra)
    else:
        grid = np.asarray(omega, dtype=float)
    resp = _freq_response(L, grid, tau)

    def log_mag(w: float) -> float:
        return float(np.log(np.abs(_freq_response(L, np.array([w]), tau)[0])))

    def imag(w: float) -> float:
        return float(_freq_response(L, np.array([w]), tau)[0].imag)

    wc = np.array(_brent_roots(log_mag, grid, np.log(np.abs(resp))))
    w180 = np.array([w for w in _brent_roots(imag, grid, resp.imag)
                     if _freq_response(L, np.array([w]), tau)[0].real < 0])
    Lc = _freq_response(L, wc, tau) if wc.size else np.array([])
    L180 = _freq_response(L, w180, tau) if w180.size else np.array([])
    pm_all = np.remainder(np.degrees(np.angle(Lc)), 360.0) - 180.0
    gm_all = 1.0 / np.abs(L180) if L180.size else np.array([])
    if gm_all.size:
        i = int(np.argmin(np.abs(np.log(gm_all))))
        gm, wpc = float(gm_all[i]), float(w180[i])
    else:
        gm, wpc = math.inf, math.nan
    if pm_all.size:
        j = int(np.argmin(np.abs(pm_all)))
        pm, wgc = float(pm_all[j]), float(wc[j])
    else:
        pm, wgc = math.inf, math.nan
    cl = ct.feedback(L_poles, 1)
    Acl = np.asarray(cl.A)
    poles = np.sort_complex(np.linalg.eigvals(Acl)) if Acl.size else np.array([])
    discrete = L.isdtime(strict=True)
    stable = bool(np.all(np.abs(poles) < 1)) if discrete else bool(np.all(poles.real < 0))
    if not stable:
        dm = 0.0
    elif wc.size:
        dm = float(np.min(np.radians(np.remainder(pm_all, 360.0)) / wc))
    else:
        dm = math.inf
    sm = float(np.min(np.abs(1.0 + resp)))
    info = dict(info or {})
    info.setdefault("sample_time_s", float(L.dt) if discrete else None)
    if time_delay:
        info.update(time_delay_s=float(time_delay), delay_model=delay_model,
                    pade_order=pade_order if delay_model == "pade" else None)
    return LoopMargins(gm, pm, dm, wgc, wpc, sm, poles, L, info,
                       all_crossovers=wc, all_phase_margins=pm_all, exact_delay=tau)


def loop_margins(config: Any, speed: float | None = None, sample_time: float | None = None,
                 delay: int = 0, mesh_angle: Any = "averaged", n_angles: int = 32,
                 time_delay: float = 0.0, delay_model: str = "exact",
                 pade_order: int = 5) -> LoopMargins:
    """Margins of the law of ``config`` on its plant at a constant pinion speed.

    Parameters
    ----------
    config : SimulationConfig or ClosedLoop
        From :func:`gearctl.sim.cases.scenario` (or an assembled loop).
    speed : float, optional
        Pinion speed Omega1 [rad/s] (default ``gearctl.defaults.REFERENCE_SPEED``).
    sample_time : float, optional
        Controller sample time Ts [s] (None: continuous law).
    delay : int
        Computation delay [samples] (0 or 1; needs ``sample_time``).
    mesh_angle : 'averaged' or float
        Module docstring.
    n_angles : int
        Angles per mesh period for 'averaged'.
    time_delay, delay_model, pade_order :
        A continuous time delay in a continuous loop (:func:`margins_of`).

    Returns
    -------
    LoopMargins
    """
    from gearctl import defaults

    speed = defaults.REFERENCE_SPEED if speed is None else speed
    if sample_time is not None:
        sample_time = check_positive("sample_time", sample_time, "s")
    delay = check_int("delay", delay, minimum=0, maximum=1)
    if delay and sample_time is None:
        raise InputError("'delay' [samples] needs a 'sample_time'")
    if hasattr(getattr(config, "plant", None), "dynamics"):  # an assembled loop
        loop, law = config, config.controller.kind
    else:
        from gearctl.sim.cases import build_loop

        loop, law = build_loop(config), config.controller
    lin = linear_loop(loop, speed, mesh_angle, n_angles)
    L = lin.loop_gain(sample_time, delay)
    info = {"controller": law, "speed_rad_per_s": float(speed),
            "mesh_angle": lin.mesh_angle if isinstance(lin.mesh_angle, str) else None,
            "mesh_angle_rad": None if isinstance(lin.mesh_angle, str) else lin.mesh_angle,
            "sample_time_s": sample_time, "delay_samples": delay,
            "load_torque_N_m": float(loop.load.nominal), "broken_at": "pinion torque T1",
            "mesh_frequency_rad_per_s": abs(float(speed)) * loop.plant.pair.pinion.teeth}
    return margins_of(L, info, time_delay=time_delay, delay_model=delay_model, pade_order=pade_order)
