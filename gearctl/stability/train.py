"""Stability of a train's closed loop at constant motor speed: Floquet and Lyapunov (issue 14.3).

The closed loop is the one of :func:`gearctl.models.train_sim.simulate_train`: the exact
input-output linearising law of one shaft (``NormalForm.tracking_law`` of
:meth:`Drivetrain.system <gearctl.models.drivetrain.Drivetrain.system>`, error dynamics
``(s + pole)^r``, model, load and stiffness known exactly), here with the constant-speed
reference ``y_d(t) = y_op + n_c w t`` (``n_c`` the controlled shaft's kinematic ratio, ``w`` the
motor speed, ``y_op`` its angle at the static operating point). :func:`train_loop` builds it
from those public pieces; a test checks it against ``simulate_train``'s trajectory.

Each mesh's stiffness is periodic in its own driver's angle, so at constant speed mesh j is
periodic in time with ``T_j = 2 pi / (z_j n_j w)`` (z_j the driver's teeth, n_j its ratio). The
mesh frequencies ``z_j n_j`` (per motor radian) are rational numbers fixed by the tooth counts,
so the train is *exactly* periodic with the common period of all meshes; it may be very long
(two co-prime stage ratios make it the product of tooth counts), in which case the motion is
quasi-periodic for every practical purpose. Two views:

(a) :func:`train_floquet` -- exact Floquet theory on the common period when it spans at most
    ``max_mesh_periods`` periods of the fastest mesh: Newton shooting for the periodic orbit
    ``x(T) = x(0) + S`` (S the kinematic advance of every angle), RK4 of the variational
    equations, multipliers of the monodromy matrix, exponents ``ln|mu| / T``.
(b) :func:`train_lyapunov` -- the Lyapunov exponents along a simulated trajectory (no period
    needed): the variational equation ``Phi' = A(t) Phi`` integrated with the state by RK4, its
    columns re-orthonormalised by QR every ``qr_interval``, the exponents the time averages of
    ``ln|R_ii|`` after a discarded transient. The largest exponent is the quasi-periodic
    stability measure (< 0: the closed loop is asymptotically stable along that trajectory). On
    a periodic orbit the exponents equal the Floquet exponents, which the tests check.

What the numbers rest on (stated where they are shown): the exact linearising law with exact
knowledge (its error coordinates are the linear ``(s + pole)^r`` chain, whose exponent is
``-pole``, r-fold and defective -- a Lyapunov estimate of a defective exponent converges only
like ``ln t / t``, so the comparison case lets another exponent lead); the stiffness is each
mesh's Fourier series (the train model's, ``Mesh.n_harmonics``), smooth, so no event location
is needed; constant load ``T_L``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from gearctl._validate import check_int, check_positive, check_range
from gearctl.errors import InputError, SolverError

__all__ = ["TrainFloquet", "TrainLoop", "TrainLyapunov", "common_period", "train_floquet",
           "train_loop", "train_lyapunov"]

#: Largest common period (in periods of the fastest mesh) the exact Floquet view accepts.
MAX_MESH_PERIODS = 400
#: Target |lambda|_max * h of the RK4 steps [-] (RK4 is stable to 2.78; 0.5 keeps the
#: multipliers of the fast internal modes accurate to ~1e-3 in their (tiny) modulus).
TARGET_LAMBDA_H = 0.5
#: Fewest RK4 steps per period of the fastest mesh.
MIN_STEPS_PER_MESH = 128
#: RK4 steps x expression size above which the step is compiled to C (~5-10 s once, cached).
COMPILE_ABOVE = 5e8
#: ln of the largest growth ratio between two re-orthonormalisations of the Lyapunov frame
#: (round-off of 1e-16 may grow to 1e-8 relative before it is projected away).
QR_GROWTH = math.log(1e8)
#: Largest |upper-right block| / |M| of the monodromy in normal coordinates for which the
#: internal multipliers count as resolved (the block is exactly zero in exact arithmetic).
COUPLING_TOL = 1e-6


def _controlled_body(train: Any, controlled: str) -> str:
    names = [b.name for b in train.bodies]
    body = {"output-shaft": train.load, "input-shaft": train.motor}.get(controlled, controlled)
    if body not in names:
        raise InputError(f"'controlled' = {controlled!r} is not a shaft of train {train.name!r}: "
                         f"choose input-shaft, output-shaft or a body {names}")
    return body


def _rational_ratios(train: Any) -> dict[str, Fraction]:
    """Exact speed ratios (body speed / motor speed) from the tooth counts."""
    ratio = {train.motor: Fraction(1)}
    links = [(m.driver, m.driven, Fraction(m.pair.pinion.teeth, m.pair.gear.teeth))
             for m in train.meshes] + [(s.bodies[0], s.bodies[1], Fraction(1)) for s in train.shafts]
    for _ in range(len(train.bodies)):
        for a, b, f in links:
            if a in ratio and b not in ratio:
                ratio[b] = ratio[a] * f
            elif b in ratio and a not in ratio:
                ratio[a] = ratio[b] / f
    return ratio


def common_period(train: Any) -> tuple[Fraction, dict[str, Fraction]]:
    """The common period of all meshes in motor angle, exactly.

    Returns
    -------
    theta : Fraction
        Theta / (2 pi): the motor angle [rad] after which every mesh has completed a whole number
        of its periods, divided by 2 pi (lcm of the rationals 1 / (z_j n_j)).
    cycles : dict of str -> Fraction
        Mesh periods of each stage in that common period (integers as Fractions).
    """
    ratio = _rational_ratios(train)
    freqs = {m.name: m.pair.pinion.teeth * ratio[m.driver] for m in train.meshes}
    num = math.lcm(*[f.denominator for f in freqs.values()])
    den = math.gcd(*[f.numerator for f in freqs.values()])
    theta = Fraction(num, den)  # lcm(b_j / a_j) of the periods 1 / (a_j / b_j)
    return theta, {k: theta * f for k, f in freqs.items()}


@dataclass(frozen=True, eq=False)
class TrainLoop:
    """A train's closed loop at constant motor speed (module docstring).

    Attributes
    ----------
    f : casadi.Function
        ``(x, t) -> xdot`` of the closed loop.
    jac : casadi.Function
        ``(x, t) -> df/dx`` (n, n).
    x_op : ndarray (n,)
        Start of every trajectory: the static operating point at the motor speed, moved onto
        the zero-error manifold (output and its r - 1 derivatives on the reference).
    speed : float
        Motor speed w [rad/s].
    controlled : str
        The body whose angle the law controls.
    relative_degree : int
    pole : float
        Error dynamics (s + pole)^r [1/s].
    state_names : list of str
    speed_ratios : dict of str -> float
    """

    f: Any
    jac: Any
    x_op: np.ndarray
    speed: float
    controlled: str
    relative_degree: int
    pole: float
    state_names: list[str]
    speed_ratios: dict[str, float]
    train: Any = field(repr=False)
    normal_jac: Any = field(default=None, repr=False)

    def to_normal_jacobian(self, x: np.ndarray) -> np.ndarray:
        """d z / d x (n, n) of the normal coordinates z = [xi (r); eta (n - r)] at ``x``."""
        return np.array(self.normal_jac(x), dtype=float)

    @property
    def n(self) -> int:
        return int(self.x_op.size)

    def lambda_max(self, samples: int = 97) -> float:
        """Largest |eigenvalue| of the Jacobian [1/s] along the kinematic motion over one common
        period (the operating point advanced rigidly; sets the RK4 step). The frozen-angle
        eigenvalues of a non-collocated law swing widely with the mesh angles, so one point is
        not enough."""
        theta, _ = common_period(self.train)
        T = min(float(theta) * 2 * math.pi / self.speed, 50 * _fastest_mesh_period(self))
        nb = len(self.train.bodies)
        rate = np.zeros(self.n)
        rate[:nb] = [self.speed_ratios[b.name] * self.speed for b in self.train.bodies]
        best = 0.0
        for t in np.linspace(0.0, T, samples):
            A = np.array(self.jac(self.x_op + rate * t, t), dtype=float)
            best = max(best, float(np.max(np.abs(np.linalg.eigvals(A)))))
        return best


def train_loop(train: Any, controlled: str = "output-shaft", speed: float = 400.0, *,
               pole: float = 40.0, reference: Any = None) -> TrainLoop:
    """The closed loop of ``simulate_train``'s law at constant motor speed ``speed`` [rad/s].

    Parameters
    ----------
    train : Drivetrain
    controlled : str
        ``"output-shaft"``, ``"input-shaft"`` or a body name.
    speed : float
        Motor speed w [rad/s], > 0.
    pole : float
        Error dynamics (s + pole)^r [1/s], > 0 (``simulate_train``'s default 40).
    reference : AccelerationProfile, optional
        Use this motor profile (as ``simulate_train`` does) instead of the constant speed; for
        checks against ``simulate_train``.

    Returns
    -------
    TrainLoop
    """
    import casadi as ca

    from gearctl.models.drivetrain import Drivetrain

    if not isinstance(train, Drivetrain):
        raise InputError(f"'train' must be a Drivetrain (got {type(train).__name__})")
    body = _controlled_body(train, controlled)
    w = check_range("speed", speed, 0.0, 1e5, "rad/s", low_inclusive=False)
    pole = check_positive("pole", pole, "1/s")
    system = train.system(body)
    nf = system.normal_form()
    r = int(nf.relative_degree)
    ratios = dict(system.metadata["speed_ratios"])
    n_c = ratios[body]
    x_op, _, _ = train.operating_point(system, 0.0 if reference is not None else w)
    idx = [b.name for b in train.bodies].index(body)
    t = ca.SX.sym("t")
    if reference is None:
        y0 = float(x_op[idx])
        # start on the zero-error manifold: y = y_d, y' = y_d', y'' = ... = y^(r-1) = 0 with the
        # operating point's internal coordinates (the static point's third derivative alone
        # would start a large, slow (s + pole)^r transient)
        z = np.array(nf.to_normal(x_op, system.param_values), dtype=float).reshape(-1)
        z[:r] = [y0, n_c * w] + [0.0] * (r - 2)
        x_op = np.array(nf.from_normal(z, system.param_values), dtype=float).reshape(-1)
        yd = ca.vertcat(y0 + n_c * w * t, n_c * w, *([0.0] * (r - 1)))
    else:
        yd = ca.vertcat(*[n_c * (reference.casadi(t, k) if k <= 4 else 0.0) for k in range(r + 1)])
    coeffs = np.poly(-pole * np.ones(r))  # as simulate_train: (s + pole)^r
    gains = ca.DM(coeffs[::-1][:-1])
    p = ca.DM(system.param_values)
    x = system.x
    u = nf.tracking_law(x, yd, gains, p)
    xdot = system.dynamics(x, u, p)
    f = ca.Function("train_loop", [x, t], [xdot], ["x", "t"], ["xdot"])
    jac = ca.Function("train_loop_jac", [x, t], [ca.jacobian(xdot, x)], ["x", "t"], ["A"])
    nj = ca.Function("normal_jac", [x], [ca.jacobian(nf.to_normal(x, p), x)], ["x"], ["Jz"])
    return TrainLoop(f, jac, np.asarray(x_op, dtype=float), w, body, r, pole,
                     list(system.state_names), ratios, train, nj)


def _step_function(loop: TrainLoop, dt: float, n_inner: int, n_cols: int,
                   compiled: bool = False) -> Any:
    """One fold of ``n_inner`` RK4 steps of [x; Phi (n x n_cols); t]."""
    import casadi as ca

    n = loop.n
    z = ca.SX.sym("z", n + n * n_cols + 1)
    xk, Pk, tk = z[:n], ca.reshape(z[n:n + n * n_cols], n, n_cols), z[-1]

    def rhs(xv: Any, Pv: Any, tv: Any) -> tuple[Any, Any]:
        return loop.f(xv, tv), ca.mtimes(loop.jac(xv, tv), Pv)

    k1x, k1P = rhs(xk, Pk, tk)
    k2x, k2P = rhs(xk + dt / 2 * k1x, Pk + dt / 2 * k1P, tk + dt / 2)
    k3x, k3P = rhs(xk + dt / 2 * k2x, Pk + dt / 2 * k2P, tk + dt / 2)
    k4x, k4P = rhs(xk + dt * k3x, Pk + dt * k3P, tk + dt)
    xn = xk + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
    Pn = Pk + dt / 6 * (k1P + 2 * k2P + 2 * k3P + k4P)
    step = ca.Function("rk4_var", [z], [ca.vertcat(xn, ca.reshape(Pn, n * n_cols, 1), tk + dt)])
    if compiled:  # one RK4 step as C (cached on disk by gearctl's code generator), folded
        from gearctl.symbolic.codegen import compile_function

        step = compile_function(step)
    return step.fold(n_inner)


def _steps(loop: TrainLoop, mesh_period: float, steps_per_mesh: int | None) -> int:
    if steps_per_mesh is not None:
        return check_int("steps_per_mesh", steps_per_mesh, minimum=8, maximum=200_000)
    need = math.ceil(loop.lambda_max() * mesh_period / TARGET_LAMBDA_H)
    return max(MIN_STEPS_PER_MESH, need)


def _compile(loop: TrainLoop, total_steps: int) -> bool:
    return total_steps * int(loop.f.n_nodes()) > COMPILE_ABOVE


def _fastest_mesh_period(loop: TrainLoop) -> float:
    train = loop.train
    return min(2 * math.pi / (m.pair.pinion.teeth * loop.speed_ratios[m.driver] * loop.speed)
               for m in train.meshes)


@dataclass
class TrainFloquet:
    """Floquet multipliers of a train's closed loop on the common mesh period (SI).

    Attributes
    ----------
    period_s : float
        Common period T [s].
    mesh_periods : dict of str -> int
        Periods of each stage in T.
    multipliers : ndarray (n,) complex
        Eigenvalues of the monodromy matrix, by decreasing modulus.
    exponents_per_s : ndarray (n,)
        ln|mu| / T [1/s], decreasing (includes the error block's r-fold -pole, numerically split).
    internal_multipliers, internal_exponents_per_s : ndarray (n - r,)
        Those of the internal block of the monodromy matrix in normal coordinates (the law's
        internal dynamics along the orbit).
    error_block_coupling : float
        |upper-right block| / |M| in normal coordinates (0 up to round-off: a self-check of the
        block-triangular structure).
    monodromy : ndarray (n, n)
    orbit : ndarray (n,)
        x(0) of the periodic orbit.
    residual : float
        Periodicity residual max |x(T) - S - x(0)| / scale (scale 1e-6 rad for angles, 1e-3 w
        for speeds).
    steps : int
        RK4 steps over T.
    """

    speed: float
    controlled: str
    relative_degree: int
    pole: float
    period_s: float
    mesh_periods: dict[str, int]
    multipliers: np.ndarray
    exponents_per_s: np.ndarray
    monodromy: np.ndarray
    orbit: np.ndarray
    residual: float
    steps: int
    wall_time_s: float
    internal_multipliers: np.ndarray
    internal_exponents_per_s: np.ndarray
    error_block_coupling: float

    @property
    def resolution_floor_per_s(self) -> float:
        """Exponents below (ln|mu|_max + ln 1e-8) / T [1/s] are not resolved: a multiplier 1e-8
        times the largest is at the round-off level of a monodromy matrix whose entries span the
        angle and speed scales (shown as null in the summary; the Lyapunov view resolves them)."""
        return float((math.log(abs(self.multipliers[0])) + math.log(1e-8)) / self.period_s)

    @property
    def internal_resolved(self) -> bool:
        """Whether the internal block is resolved: the upper-right block of the monodromy in
        normal coordinates (exactly zero) is below :data:`COUPLING_TOL`. Strongly contracting
        internal modes over a long common period (multipliers ~e^-30 and below, e.g. the
        output-shaft law's mesh-damper modes) are lost in round-off of the ill-conditioned
        transformation; the Lyapunov view (QR every mesh period) resolves them."""
        return bool(self.error_block_coupling <= COUPLING_TOL)

    @property
    def max_exponent_per_s(self) -> float:
        """max(-pole, largest internal exponent) [1/s]: the closed loop's largest Floquet
        exponent, with the error block's exactly known -pole (its r-fold defective multiplier
        e^{-pole T} is ill-conditioned in the monodromy matrix: perturbations of size eps split
        it by eps^(1/r), so the raw largest exponent is not shown as the headline). NaN when
        the internal block is not resolved (:attr:`internal_resolved`)."""
        if not self.internal_resolved:
            return float("nan")
        return max(-self.pole, float(self.internal_exponents_per_s[0]))

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers with units in the keys."""
        floor = self.resolution_floor_per_s
        return {
            "internal_floquet_exponents_per_s": [float(e) if e > floor else None
                                                 for e in self.internal_exponents_per_s],
            "resolution_floor_per_s": floor,
            "internal_multiplier_moduli": [float(abs(m)) for m in self.internal_multipliers],
            "error_block_coupling": self.error_block_coupling,
            "internal_resolved": self.internal_resolved,
            "method": "floquet", "motor_speed_rad_per_s": self.speed, "controlled": self.controlled,
            "relative_degree": self.relative_degree, "error_pole_per_s": self.pole,
            "common_period_s": self.period_s, "mesh_periods": dict(self.mesh_periods),
            "multiplier_moduli": [float(abs(m)) for m in self.multipliers],
            "floquet_exponents_per_s": [float(e) for e in self.exponents_per_s],
            "max_exponent_per_s": (self.max_exponent_per_s if self.internal_resolved else None),
            "stable": (bool(self.max_exponent_per_s < 0) if self.internal_resolved else None),
            "orbit_residual": self.residual, "rk4_steps": self.steps,
            "wall_time_s": self.wall_time_s,
            "assumes": "exact linearising law with exact model and load; constant motor speed "
                       "and load; each mesh's Fourier stiffness",
        }


def train_floquet(train_or_loop: Any, controlled: str = "output-shaft", speed: float = 400.0, *,
                  pole: float = 40.0, steps_per_mesh: int | None = None,
                  max_mesh_periods: int = MAX_MESH_PERIODS, newton_iterations: int = 8
                  ) -> TrainFloquet:
    """Exact Floquet view (a) on the common mesh period (module docstring).

    Parameters
    ----------
    train_or_loop : Drivetrain or TrainLoop
    controlled, speed, pole
        As for :func:`train_loop` (ignored when a TrainLoop is given).
    steps_per_mesh : int, optional
        RK4 steps per period of the fastest mesh (default: from the Jacobian's largest
        eigenvalue, |lambda| h <= 0.5, at least 128).
    max_mesh_periods : int
        Refuse (InputError) a common period longer than this many periods of the fastest mesh:
        use :func:`train_lyapunov` then.
    newton_iterations : int
        Most Newton shooting iterations for the periodic orbit.

    Raises
    ------
    InputError
        The common period is too long (the message gives it and points to the Lyapunov view).
    SolverError
        Newton shooting did not converge.
    """
    t0 = time.perf_counter()
    loop = train_or_loop if isinstance(train_or_loop, TrainLoop) else train_loop(
        train_or_loop, controlled, speed, pole=pole)
    max_mesh_periods = check_int("max_mesh_periods", max_mesh_periods, minimum=1, maximum=100_000)
    theta, cycles = common_period(loop.train)
    T = float(theta) * 2 * math.pi / loop.speed
    Tmin = _fastest_mesh_period(loop)
    n_fast = round(T / Tmin)
    if n_fast > max_mesh_periods:
        counts = ", ".join(f"{k} {int(v)}" for k, v in cycles.items())
        raise InputError(f"the common period of the meshes is {T:.6g} s ({counts} mesh periods), "
                         f"more than max_mesh_periods = {max_mesh_periods} periods of the fastest "
                         f"mesh: the motion is quasi-periodic here; use the Lyapunov view "
                         f"(gearctl stability --train ... --method lyapunov)")
    n_steps = _steps(loop, Tmin, steps_per_mesh) * n_fast
    n = loop.n
    run = _step_function(loop, T / n_steps, n_steps, n,
                         _compile(loop, n_steps * newton_iterations))
    nb = len(loop.train.bodies)
    S = np.zeros(n)
    for i, b in enumerate(loop.train.bodies):
        S[i] = loop.speed_ratios[b.name] * loop.speed * T
    scale = np.r_[np.full(nb, 1e-6), np.full(n - nb, 1e-3 * loop.speed)]
    x0 = loop.x_op.copy()
    eye = np.eye(n).reshape(-1, order="F")
    res = math.inf
    for _ in range(check_int("newton_iterations", newton_iterations, minimum=1, maximum=50)):
        out = np.array(run(np.r_[x0, eye, 0.0]), dtype=float).reshape(-1)
        xT, M = out[:n], out[n:n + n * n].reshape(n, n, order="F")
        r = xT - S - x0
        res = float(np.max(np.abs(r) / scale))
        if not np.all(np.isfinite(out)):
            raise SolverError("train Floquet: the one-period integration is not finite (too few "
                              "RK4 steps? give steps_per_mesh)")
        if res < 1e-6:  # 1e-12 rad, 1e-9 w rad/s: the round-off floor of angles ~100 rad
            break
        x0 = x0 - np.linalg.solve(M - np.eye(n), r)
    else:
        if res > 1e-1:  # 1e-7 rad: beyond that the orbit is not found (ill-conditioned law)
            raise SolverError(f"train Floquet: Newton shooting for the periodic orbit did not "
                              f"converge (residual {res:.3g})")
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    r = loop.relative_degree
    # in normal coordinates the monodromy is block triangular: error block e^{A_c T} (exactly
    # the (s + pole)^r chain), internal block M_eta; J(x(T)) = J(x(0) + S) = J(x(0))
    Mz = loop.to_normal_jacobian(xT) @ M @ np.linalg.inv(loop.to_normal_jacobian(x0))
    mu_eta = np.linalg.eigvals(Mz[r:, r:])
    mu_eta = mu_eta[np.argsort(-np.abs(mu_eta))]
    coupling = float(np.max(np.abs(Mz[:r, r:])) / max(np.max(np.abs(Mz)), 1e-300))
    with np.errstate(divide="ignore"):
        expo = np.log(np.abs(mu)) / T
        expo_eta = np.log(np.abs(mu_eta)) / T
    return TrainFloquet(loop.speed, loop.controlled, r, loop.pole, T,
                        {k: int(v) for k, v in cycles.items()}, mu, expo, M, x0, res, n_steps,
                        time.perf_counter() - t0, mu_eta, expo_eta, coupling)


@dataclass
class TrainLyapunov:
    """Lyapunov exponents of a train's closed loop along a simulated trajectory (SI).

    Attributes
    ----------
    exponents_per_s : ndarray (n - r,)
        Lyapunov exponents of the internal dynamics [1/s], decreasing (time averages of
        ln|R_ii| after the transient, the tangent frame kept in the invariant subspace
        d xi = 0 of the normal coordinates); the closed loop's other r exponents are -pole.
    half_horizon_max_per_s : float
        The largest internal exponent from the second half of the averaging window only: its
        distance to the full-window value is the convergence indicator shown beside it.
    horizon_s, transient_s, qr_interval_s : float
    steps : int
        RK4 steps in all.
    """

    speed: float
    controlled: str
    relative_degree: int
    pole: float
    exponents_per_s: np.ndarray
    half_horizon_max_per_s: float
    horizon_s: float
    transient_s: float
    qr_interval_s: float
    steps: int
    wall_time_s: float

    @property
    def max_exponent_per_s(self) -> float:
        """max(-pole, largest internal exponent) [1/s]: the closed loop's largest exponent (the
        error chain's -pole is exact; estimating a defective exponent from a trajectory would
        converge only like ln t / t)."""
        return max(-self.pole, float(self.exponents_per_s[0]))

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers with units in the keys."""
        return {
            "internal_lyapunov_exponents_per_s": [float(e) for e in self.exponents_per_s],
            "method": "lyapunov", "motor_speed_rad_per_s": self.speed,
            "controlled": self.controlled, "relative_degree": self.relative_degree,
            "error_pole_per_s": self.pole,
            "max_exponent_per_s": self.max_exponent_per_s,
            "max_exponent_second_half_per_s": self.half_horizon_max_per_s,
            "stable": bool(self.max_exponent_per_s < 0),
            "horizon_s": self.horizon_s, "transient_s": self.transient_s,
            "qr_interval_s": self.qr_interval_s, "rk4_steps": self.steps,
            "wall_time_s": self.wall_time_s,
            "assumes": "exact linearising law with exact model and load; constant motor speed "
                       "and load; each mesh's Fourier stiffness; a finite-time estimate along "
                       "one trajectory; the error chain's r exponents are -pole exactly",
        }


def _real_modal_basis(A: np.ndarray) -> np.ndarray:
    """Real basis of eigenvectors of A (a complex pair a +- ib as the columns a, b), columns of
    unit norm; the identity when A is defective or the basis is singular."""
    lam, V = np.linalg.eig(A)
    cols, done = [], set()
    for i, li in enumerate(lam):
        if i in done:
            continue
        v = V[:, i]
        if abs(li.imag) > 1e-12 * max(abs(li), 1.0):
            j = min((k for k in range(len(lam)) if k not in done and k != i),
                    key=lambda k: abs(lam[k] - np.conj(li)), default=None)
            done.update({i} if j is None else {i, j})
            cols += [v.real, v.imag]
        else:
            done.add(i)
            cols.append(v.real)
    T = np.array(cols[:A.shape[0]]).T
    T = T / np.maximum(np.linalg.norm(T, axis=0), 1e-300)
    if T.shape != A.shape or not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e12:
        return np.eye(A.shape[0])
    return T


def _internal_frame(Jz: np.ndarray, r: int) -> np.ndarray:
    """Columns of inv(Jz) spanning {d xi = 0} (d eta = identity), computed with the rows of Jz
    equilibrated (the output derivatives' rows are ~1e10 times the angles')."""
    rows = np.linalg.norm(Jz, axis=1)
    rows[rows == 0] = 1.0
    return np.linalg.inv(Jz / rows[:, None])[:, r:] / rows[None, r:]


def train_lyapunov(train_or_loop: Any, controlled: str = "output-shaft", speed: float = 400.0, *,
                   pole: float = 40.0, horizon_mesh_periods: int = 200,
                   transient_mesh_periods: int = 20, qr_mesh_periods: int = 1,
                   steps_per_mesh: int | None = None) -> TrainLyapunov:
    """Quasi-periodic view (b): Lyapunov exponents by the variational equation and QR.

    Parameters
    ----------
    train_or_loop : Drivetrain or TrainLoop
    controlled, speed, pole
        As for :func:`train_loop` (ignored when a TrainLoop is given).
    horizon_mesh_periods : int
        Averaging window, in periods of the fastest mesh.
    transient_mesh_periods : int
        Discarded start (periods of the fastest mesh): the trajectory starts at the static
        operating point (on the zero-error manifold), the tangent frame orthonormal.
    qr_mesh_periods : int
        Longest re-orthonormalisation interval (periods of the fastest mesh); shorter where the
        fastest rate |lambda|_max needs it (growth ratio <= 1e8 between two QR steps).
    steps_per_mesh : int, optional
        RK4 steps per period of the fastest mesh (default as :func:`train_floquet`).
    """
    t0 = time.perf_counter()
    loop = train_or_loop if isinstance(train_or_loop, TrainLoop) else train_loop(
        train_or_loop, controlled, speed, pole=pole)
    H = check_int("horizon_mesh_periods", horizon_mesh_periods, minimum=2, maximum=1_000_000)
    Tr = check_int("transient_mesh_periods", transient_mesh_periods, minimum=0, maximum=1_000_000)
    q = check_int("qr_mesh_periods", qr_mesh_periods, minimum=1, maximum=H)
    Tmin = _fastest_mesh_period(loop)
    per_mesh = _steps(loop, Tmin, steps_per_mesh)
    n, r = loop.n, loop.relative_degree
    m = n - r
    h = Tmin / per_mesh
    # re-orthonormalise (and project back onto the invariant subspace) before the round-off
    # leaking into the error directions can outgrow the internal directions: a growth ratio of
    # at most e^QR_GROWTH at the fastest rate, and at most every qr_mesh_periods
    chunk = max(1, min(per_mesh * q, int(QR_GROWTH / (loop.lambda_max() * h))))
    tau = chunk * h
    run = _step_function(loop, h, chunk, m, _compile(loop, per_mesh * (H + Tr)))
    n_trans, n_avg = math.ceil(Tr * per_mesh / chunk), max(2, math.ceil(H * per_mesh / chunk))
    x = loop.x_op
    # tangent frame in the invariant internal subspace {d xi = 0} (normal coordinates), measured
    # in the real modal basis T of the internal Jacobian at the start: in it a frozen damped
    # oscillation is a scaled rotation (a normal matrix), so the finite-time estimate is not
    # biased by ln(cond) / t of non-normal coordinates (any fixed T gives the same exponents)
    Jz0 = loop.to_normal_jacobian(x)
    F0 = _internal_frame(Jz0, r)
    A_eta = (Jz0 @ np.array(loop.jac(x, 0.0), dtype=float) @ F0)[r:, :]
    T_modal = _real_modal_basis(A_eta)
    T_inv = np.linalg.inv(T_modal)
    frame = F0 @ T_modal
    logs = np.zeros((n_avg, m))
    t = 0.0
    for k in range(n_trans + n_avg):
        out = np.array(run(np.r_[x, frame.reshape(-1, order="F"), t]), dtype=float).reshape(-1)
        if not np.all(np.isfinite(out)):
            raise SolverError(f"train Lyapunov: the trajectory is not finite by t = "
                              f"{(k + 1) * tau:.6g} s (the loop diverges, or too few RK4 steps)")
        x, t = out[:n], float(out[-1])
        Jz = loop.to_normal_jacobian(x)
        W = (Jz @ out[n:n + n * m].reshape(n, m, order="F"))[r:, :]  # eta part; xi part is
        Q, R = np.linalg.qr(T_inv @ W)  # round-off only, dropped here (projection)
        d = np.diag(R)
        Q = Q * np.where(d < 0, -1.0, 1.0)
        if k >= n_trans:
            logs[k - n_trans] = np.log(np.maximum(np.abs(d), 1e-300))
        frame = _internal_frame(Jz, r) @ (T_modal @ Q)
    expo = np.sort(logs.sum(axis=0) / (n_avg * tau))[::-1]
    half = logs[n_avg // 2:].sum(axis=0) / ((n_avg - n_avg // 2) * tau)
    return TrainLyapunov(loop.speed, loop.controlled, r, loop.pole, expo,
                         float(half.max()), n_avg * tau, n_trans * tau, tau,
                         (n_trans + n_avg) * chunk, time.perf_counter() - t0)
