"""State observers for the digital drive, generated from the law's own CasADi model.

Both estimate the measured-law state ``x = [theta1, theta2, omega1, omega2]`` from encoder
readings ``y = C x`` (C picks theta1, or theta1 and theta2) at the sample instants:

``ekf``
    discrete extended Kalman filter. Prediction ``x- = Phi(x+, u_{k-1}, t_{k-1})`` = RK4 of the
    controller's model over one sample (``m`` substeps, h <= 20 us so that h times the mesh
    frequency stays <= 0.2) with the torque that was held; ``F = dPhi/dx`` by CasADi's exact
    Jacobian; ``P- = F P+ F' + Q``; update with ``K = P- C' (C P- C' + R)^-1``,
    ``x+ = x- + K (y - C x-)`` and the Joseph form ``P+ = (I - KC) P- (I - KC)' + K R K'``.
``linear``
    the same prediction with a constant gain: the steady-state Kalman gain of the model
    linearised about the statically loaded mesh, angle-averaged over a mesh period
    (``control.dlqe`` on the ZOH discretisation), i.e. a constant-gain observer on the
    deviation from the operating motion.

Noise model: process noise = white angular-acceleration disturbances of standard deviation
``accel_noise`` [rad/s^2] on each shaft (Q = G G' sigma^2 Ts, G = Ts [0; 0; 1; 1]/sqrt(Ts)
per shaft); measurement noise = the encoder's quantisation q^2/12 plus the reading noise
(sigma_counts q)^2 per angle.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gearctl.errors import InputError

__all__ = ["DEFAULT_ACCEL_NOISE", "augment_with_load", "discrete_ekf", "measurement_matrix", "model_step",
           "noise_matrices"]

#: Standard deviation of the acceleration disturbance the observers assume [rad/s^2].
DEFAULT_ACCEL_NOISE = 200.0
#: Largest RK4 substep of the observer's prediction [s].
MAX_SUBSTEP = 2e-5


def measurement_matrix(measure: str) -> np.ndarray:
    """C of ``y = C x`` for 'pinion' (theta1) or 'both' (theta1, theta2)."""
    if measure == "pinion":
        return np.array([[1.0, 0.0, 0.0, 0.0]])
    if measure == "both":
        return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    raise InputError(f"'measure' must be 'pinion' or 'both' (got {measure!r})")


def noise_matrices(sample_time: float, measure: str, encoder_step: float, noise_counts: float,
                   accel_noise: float = DEFAULT_ACCEL_NOISE) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the module docstring; ``encoder_step`` = 0 means exact angles (R = (1e-12 rad)^2)."""
    Ts = sample_time
    Q = np.zeros((4, 4))
    for i in (2, 3):
        # white acceleration w held over Ts: angle Ts^2/2 w, speed Ts w
        g = np.zeros(4)
        g[i - 2], g[i] = Ts**2 / 2, Ts
        Q += accel_noise**2 * np.outer(g, g)
    var = (encoder_step**2 / 12.0 + (noise_counts * encoder_step) ** 2) if encoder_step else 1e-24
    n_y = measurement_matrix(measure).shape[0]
    return Q, np.eye(n_y) * var


def model_step(dynamics: Any, p_values: np.ndarray, load_index: int, sample_time: float) -> Any:
    """CasADi Function (x, u, T2) -> x after one sample of RK4 on the model (u held) [SX]."""
    import casadi as ca

    from gearctl.symbolic.discrete import rk4_substeps

    m = max(1, math.ceil(sample_time / MAX_SUBSTEP - 1e-9))
    h = sample_time / m
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u")
    T2 = ca.SX.sym("T2")
    p = ca.SX(ca.DM(np.asarray(p_values, dtype=float)))
    p[load_index] = T2
    xs = rk4_substeps(dynamics, x, h, m, u, p)
    return ca.Function("observer_model_step", [x, u, T2], [xs], ["x", "u", "T2"], ["x_next"])


def augment_with_load(step: Any, C: np.ndarray, Q: np.ndarray, sample_time: float,
                      load_noise: float) -> tuple[Any, np.ndarray, np.ndarray]:
    """The model with the load torque as a fifth state (a random walk).

    ``x_a = [theta1, theta2, omega1, omega2, T2]``; ``x_a+ = [Phi(x, u, T2); T2]`` (the step's own
    T2 input is ignored), C gains a zero column, Q the variance ``load_noise^2 Ts`` [N^2 m^2] of
    the load's increment per sample.

    Returns
    -------
    (step_a, C_a, Q_a)
        ``step_a`` has the signature of ``step`` ((x_a, u, T2) -> x_a next).
    """
    import casadi as ca

    n = int(step.size1_in(0))
    xa = ca.SX.sym("xa", n + 1)
    u = ca.SX.sym("u")
    T2 = ca.SX.sym("T2")
    nxt = ca.vertcat(step(xa[:n], u, xa[n]), xa[n])
    step_a = ca.Function("observer_model_step_load", [xa, u, T2], [nxt], ["x", "u", "T2"], ["x_next"])
    C_a = np.hstack([np.asarray(C, dtype=float), np.zeros((C.shape[0], 1))])
    Q_a = np.zeros((n + 1, n + 1))
    Q_a[:n, :n] = Q
    Q_a[n, n] = load_noise**2 * sample_time
    return step_a, C_a, Q_a


def discrete_ekf(step: Any, C: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 gain: np.ndarray | None = None) -> Any:
    """One predict + update of an EKF (``gain=None``) or of a constant-gain observer.

    Parameters
    ----------
    step : casadi.Function
        ``(x, u, T2) -> x_next`` (see :func:`model_step`; any discrete model with that signature).
    C : ndarray, shape (n_y, n)
        Measurement matrix.
    Q, R : ndarray
        Process (n, n) and measurement (n_y, n_y) noise covariances.
    gain : ndarray, shape (n, n_y), optional
        Constant observer gain (then P is carried unchanged).

    Returns
    -------
    casadi.Function
        ``(x_post, P_post, u, T2, y) -> (x_post_next, P_post_next, x_prior, P_prior)`` with P
        column-major flattened (n*n,).
    """
    import casadi as ca

    n = int(step.size1_in(0))
    C = np.asarray(C, dtype=float)
    x = ca.SX.sym("x", n)
    Pv = ca.SX.sym("P", n * n)
    u = ca.SX.sym("u")
    T2 = ca.SX.sym("T2")
    y = ca.SX.sym("y", C.shape[0])
    P = ca.reshape(Pv, n, n)
    x_prior = step(x, u, T2)
    F = ca.jacobian(x_prior, x)
    P_prior = F @ P @ F.T + ca.DM(Q)
    P_prior = (P_prior + P_prior.T) / 2
    Cd = ca.DM(C)
    innov = y - Cd @ x_prior
    if gain is None:
        S = Cd @ P_prior @ Cd.T + ca.DM(R)
        K = ca.solve(S, Cd @ P_prior).T  # P C' S^-1 (S and P symmetric)
        IKC = ca.DM.eye(n) - K @ Cd
        P_post = IKC @ P_prior @ IKC.T + K @ ca.DM(R) @ K.T
    else:
        K = ca.DM(np.asarray(gain, dtype=float))
        P_post = P
    x_post = x_prior + K @ innov
    return ca.Function("observer_step", [x, Pv, u, T2, y],
                       [x_post, ca.reshape(P_post, n * n, 1), x_prior, ca.reshape(P_prior, n * n, 1)],
                       ["x", "P", "u", "T2", "y"], ["x_next", "P_next", "x_prior", "P_prior"])


def steady_gain(step: Any, x_op: np.ndarray, u_op: float, T2: float, C: np.ndarray, Q: np.ndarray,
                R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state Kalman gain (and prior covariance) of ``step`` linearised at ``x_op``.

    ``control.dlqe(F, I, C, Q, R)`` on ``F = dPhi/dx``; returns (L (n, n_y), P (n, n)).
    """
    import casadi as ca
    import control as ct

    x = ca.SX.sym("x", int(step.size1_in(0)))
    F = np.asarray(ca.Function("F", [x], [ca.jacobian(step(x, u_op, T2), x)])(x_op), dtype=float)
    n = F.shape[0]
    L, P, _ = ct.dlqe(F, np.eye(n), C, Q, R)
    # dlqe's L is the predictor-form gain F P C' (C P C' + R)^-1 with P the prior covariance;
    # the filter (update) gain is P C' (C P C' + R)^-1
    Kf = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    del L
    return Kf, P
