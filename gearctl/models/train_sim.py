"""Closed-loop simulation of a train under an exact input-output linearising law (issue 14.3).

A first, deliberately small closed loop for trains: the law of a chosen shaft is the normal
form's tracking law (thesis Eq. 5.17, ``NormalForm.tracking_law``) with the model, the load and
the stiffness known exactly, error dynamics ``(s + pole)^r``; the plant is the same
:class:`~gearctl.models.drivetrain.Drivetrain` system; the integrator is fixed-step RK4 compiled
as one CasADi fold. The reference is a motor profile (e.g. the thesis' run-up,
:func:`gearctl.sim.reference.default_profile`) mapped to the controlled shaft by the rigid
kinematic ratio. It answers "which shaft should the law control so that the output shaft runs
smoothly" for an ideal model; the robust laws, observers, load knowledge and the verdict matrix
of the pair (``gearctl.sim``) are not available here: the robust train laws (mismatched model,
nominal load, integral action), their case studies and verdict are in
:mod:`gearctl.run.train_loop` and :mod:`gearctl.run.train` (``gearctl run two_stage``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gearctl._progress import say
from gearctl._validate import check_int, check_positive, check_range
from gearctl.errors import DivergenceError, InputError
from gearctl.models.drivetrain import Drivetrain

__all__ = ["TrainSimulation", "simulate_train"]


@dataclass(frozen=True)
class TrainSimulation:
    """Result of :func:`simulate_train` (SI).

    Attributes
    ----------
    t : ndarray (k,)
        Sample times [s].
    x : ndarray (k, n)
        States [theta_<body>..., dtheta_<body>...] at the samples.
    u : ndarray (k,)
        Motor torque [N*m].
    te : dict of str -> ndarray (k,)
        Transmission error per stage, angle of the driven body [rad]: -delta_j / r_b.
    output_speed_error : ndarray (k,)
        Output-shaft speed minus its kinematic reference [rad/s].
    state_names : list of str
    controlled : str
        The body whose angle the law controls.
    relative_degree : int
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    te: dict[str, np.ndarray]
    output_speed_error: np.ndarray
    state_names: list[str]
    controlled: str
    relative_degree: int

    def summary(self, steady_from: float | None = None) -> dict[str, Any]:
        """Ripple of the output shaft's speed error and TE per stage after ``steady_from`` [s]
        (default: the last third of the horizon)."""
        t0 = self.t[-1] * 2.0 / 3.0 if steady_from is None else float(steady_from)
        w = self.t >= t0
        if w.sum() < 2:
            raise InputError(f"'steady_from' = {t0!r} s leaves fewer than 2 samples")
        e = self.output_speed_error[w]
        return {
            "controlled": self.controlled, "relative_degree": self.relative_degree,
            "steady_from_s": t0,
            "output_speed_error_p2p_rad_per_s": float(e.max() - e.min()),
            "output_speed_error_rms_rad_per_s": float(np.sqrt(np.mean((e - e.mean())**2))),
            "output_speed_error_mean_rad_per_s": float(e.mean()),
            "te_p2p_rad": {k: float(v[w].max() - v[w].min()) for k, v in self.te.items()},
            "te_mean_rad": {k: float(v[w].mean()) for k, v in self.te.items()},
            "motor_torque_max_N_m": float(np.abs(self.u).max()),
        }


def simulate_train(train: Drivetrain, controlled: str = "output-shaft", *, profile: Any,
                   pole: float = 40.0, t_end: float = 4.0, dt: float = 2e-6,
                   sample_time: float = 1e-4, x0: Any = None) -> TrainSimulation:
    """Simulate ``train`` under the exact linearising law of one shaft.

    Parameters
    ----------
    train : Drivetrain
    controlled : str
        The shaft the law controls: ``"output-shaft"``, ``"input-shaft"`` or a body name.
    pole : float
        Error dynamics (s + pole)^r [1/s], > 0 (default 40, the thesis' Kp).
    t_end, dt, sample_time : float
        Horizon, RK4 step and storage interval [s] (sample_time a multiple of dt).
    profile : AccelerationProfile
        The motor's reference (``evaluate(t, order)`` and ``casadi(t, order)``, orders 0-4),
        e.g. :func:`gearctl.sim.reference.default_profile` (the thesis' run-up, 400 rad/s at
        3 s); it is mapped to the controlled shaft by the kinematic ratio.
    x0 : array_like, optional
        Initial state (default: the static operating point at rest).

    Returns
    -------
    TrainSimulation

    Raises
    ------
    DivergenceError
        A non-finite state (``.time``: the first stored sample where it was seen).
    """
    if not isinstance(train, Drivetrain):
        raise InputError(f"'train' must be a Drivetrain (got {type(train).__name__})")
    pole = check_positive("pole", pole, "1/s")
    t_end = check_range("t_end", t_end, 0.0, 1e3, "s", low_inclusive=False)
    dt = check_range("dt", dt, 1e-9, 1e-3, "s")
    sample_time = check_range("sample_time", sample_time, dt, max(dt, t_end), "s")
    n_inner = round(sample_time / dt)
    if not math.isclose(n_inner * dt, sample_time, rel_tol=1e-9):
        raise InputError(f"'sample_time' = {sample_time!r} s must be a multiple of dt = {dt!r} s")
    n_outer = check_int("t_end / sample_time", round(t_end / sample_time), 1, 10_000_000)
    system = train.system(controlled)
    nf = system.normal_form()
    r = int(nf.relative_degree)
    body = train._resolve_output(controlled)[1]
    ratio = system.metadata["speed_ratios"][body]
    if not (callable(getattr(profile, "evaluate", None)) and callable(getattr(profile, "casadi", None))):
        raise InputError(f"'profile' must be an AccelerationProfile (got {type(profile).__name__})")
    # (s + pole)^r = s^r + sum_i K_i s^i
    coeffs = np.poly(-pole * np.ones(r))  # [1, c_{r-1}, ..., c_0]
    gains = ca.DM(coeffs[::-1][:-1])
    t = ca.SX.sym("t")
    yd = ca.vertcat(*[ratio * (profile.casadi(t, k) if k <= 4 else 0.0) for k in range(r + 1)])
    p = ca.DM(system.param_values)
    x = system.x
    u = nf.tracking_law(x, yd, gains, p)
    xdot = ca.Function("cl", [x, t], [system.dynamics(x, u, p)])

    def rk4(xk, tk):
        k1 = xdot(xk, tk)
        k2 = xdot(xk + dt / 2 * k1, tk + dt / 2)
        k3 = xdot(xk + dt / 2 * k2, tk + dt / 2)
        k4 = xdot(xk + dt * k3, tk + dt)
        return xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    z = ca.SX.sym("z", system.n + 1)
    step = ca.Function("step", [z], [ca.vertcat(rk4(z[:system.n], z[system.n]), z[system.n] + dt)])
    run = step.fold(n_inner).mapaccum("run", n_outer)
    if x0 is None:
        x_init, _, _ = train.operating_point(system, 0.0)
    else:
        x_init = np.asarray(x0, dtype=float).reshape(-1)
        if x_init.size != system.n or not np.all(np.isfinite(x_init)):
            raise InputError(f"'x0' must be {system.n} finite numbers {system.state_names}")
    say(f"train {train.name!r}: law on {body!r} (r = {r}), {n_outer * n_inner} RK4 steps")
    out = np.array(run(np.r_[x_init, 0.0]), dtype=float)
    ts = np.r_[0.0, out[-1]]
    xs = np.vstack([x_init, out[:-1].T])
    bad = ~np.all(np.isfinite(xs), axis=1)
    if bad.any():
        t_bad = float(ts[np.argmax(bad)])
        raise DivergenceError(f"the closed loop diverged (non-finite state by t = {t_bad:.6g} s) "
                              f"with dt = {dt!r} s: reduce dt, or the law's internal dynamics is "
                              f"unstable", time=t_bad)
    uf = ca.Function("u", [x, t], [u]).map(ts.size)
    us = np.array(uf(xs.T, ts), dtype=float).reshape(-1)
    idx = {b.name: i for i, b in enumerate(train.bodies)}
    te = {}
    for m in train.meshes:
        a, b = idx[m.driver], idx[m.driven]
        delta = m.section.pinion.base_radius * xs[:, a] - m.section.gear.base_radius * xs[:, b]
        te[m.name] = -delta / m.section.gear.base_radius
    nb = len(train.bodies)
    w_out = xs[:, nb + idx[train.load]]
    w_ref = profile.evaluate(ts, 1) * system.metadata["speed_ratios"][train.load]
    return TrainSimulation(ts, xs, us, te, w_out - w_ref, system.state_names, body, r)
