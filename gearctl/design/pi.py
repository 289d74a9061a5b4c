"""Error dynamics of the linearizing tracking law, pole placement and response metrics.

Once the linearizing law has cancelled the mesh nonlinearity, the tracking error of an output of
relative degree r obeys (thesis Eqs. (5.107)-(5.110) for r = 2)

    e^(r) + K_{r-1} e^(r-1) + ... + K_1 e' + K_0 e = d(t),

so the error responds to a disturbance d entering at the r-th derivative through
E(s)/D(s) = 1/a(s), a(s) = s^r + K_{r-1} s^{r-1} + ... + K_0. For the thesis' PI law (r = 2)
K_1 = Kp multiplies e' and K_0 = Ki multiplies e: a(s) = s^2 + Kp s + Ki.

Gains are stored in ascending order ``(K_0, ..., K_{r-1})``, the order the symbolic tracking law
takes them (``tracking_law(x, yd, gains, p)``). For r = 2 use :meth:`ErrorDynamics.from_pi`.

Response metrics are computed from the exact solution (matrix exponential of the companion
matrix, sampled on a uniform grid by a blocked recurrence and refined by root finding), not from
a sampled simulation, so they are accurate to round-off; the tests check them against
python-control's ``impulse_response``, ``step_info`` and ``frequency_response``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

from gearctl._validate import check_finite, check_finite_array, check_int, check_range

# status codes used by single designs and by sweeps (``GainSurface.status``)
from gearctl.design.closed_forms import STATUS_MARGINAL, STATUS_NAMES, STATUS_STABLE, STATUS_UNSTABLE
from gearctl.errors import InputError


# scipy.linalg/optimize are imported on first use: the closed loop's gain set-up imports this module
# in every process, and these two cost ~0.65 s of start-up that most commands never need.
def expm(a: Any) -> Any:
    """scipy.linalg.expm, imported on first use."""
    from scipy.linalg import expm as _expm

    return _expm(a)


def solve_continuous_lyapunov(a: Any, q: Any) -> Any:
    """scipy.linalg.solve_continuous_lyapunov, imported on first use."""
    from scipy.linalg import solve_continuous_lyapunov as _solve

    return _solve(a, q)


def brentq(f: Any, a: float, b: float, **kwargs: Any) -> float:
    """scipy.optimize.brentq, imported on first use."""
    from scipy.optimize import brentq as _brentq

    return _brentq(f, a, b, **kwargs)

__all__ = [
    "STATUS_MARGINAL",
    "STATUS_NAMES",
    "STATUS_STABLE",
    "STATUS_UNSTABLE",
    "ErrorDynamics",
    "ResponseMetrics",
    "augment_gains",
    "check_pole_magnitudes",
    "classify_poles",
    "gains_from_damping",
    "gains_from_poles",
    "gains_from_spec",
    "mesh_frequency",
]

_MAX_GRID = 400_000
#: Magnitudes a non-zero error-dynamics pole may have [rad/s]: beyond them the time scales
#: (under a nanosecond, over thirty years) mean a typo, and the metrics would overflow.
POLE_MAGNITUDE_RANGE = (1e-9, 1e9)
#: Highest pinion speed the design functions accept [rad/s] (~955,000 rpm).
MAX_SPEED = 1e5
#: Most pinion teeth accepted (as the configs).
MAX_TEETH = 1000


def mesh_frequency(speed: float, teeth: int) -> float:
    """Mesh (tooth-passing) angular frequency w_m = z1 * omega1 [rad/s].

    Parameters
    ----------
    speed : float
        Pinion speed omega1 [rad/s] (> 0).
    teeth : int
        Pinion tooth count z1.
    """
    speed = check_range("speed", speed, 0.0, MAX_SPEED, "rad/s", low_inclusive=False)
    teeth = check_int("teeth", teeth, minimum=1, maximum=MAX_TEETH)
    return teeth * speed


def check_pole_magnitudes(poles: Any, what: str) -> np.ndarray:
    """Raise InputError unless every non-zero pole lies within :data:`POLE_MAGNITUDE_RANGE`.

    Parameters
    ----------
    poles : array_like of complex
        Poles [rad/s].
    what : str
        What produced them, for the message (e.g. "gains (K0=4, K1=40)").
    """
    p = np.asarray(poles, dtype=complex).ravel()
    lo, hi = POLE_MAGNITUDE_RANGE
    mag = np.abs(p)
    bad = ~np.isfinite(mag) | ((mag != 0) & ((mag < lo) | (mag > hi)))
    if np.any(bad):
        worst = p[bad][0]
        raise InputError(f"{what} put an error-dynamics pole at {worst:.3g} rad/s; non-zero poles "
                         f"must have |p| in [{lo:g}, {hi:g}] rad/s")
    return p


def classify_poles(poles: Sequence[complex], rtol: float = 1e-9) -> int:
    """Classify poles as stable (0), marginal (1: simple poles on the imaginary axis) or unstable (2).

    A pole counts as on the imaginary axis when ``|Re p| <= rtol * max(1, max|p|)``; repeated
    imaginary-axis poles (e.g. a double pole at 0) are unstable (the response grows like t).
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if p.size == 0:
        return STATUS_STABLE
    scale = max(1.0, float(np.max(np.abs(p))))
    tol = rtol * scale
    if np.any(p.real > tol):
        return STATUS_UNSTABLE
    axis = p[np.abs(p.real) <= tol]
    if axis.size == 0:
        return STATUS_STABLE
    # repeated poles on the axis -> unstable; root finders split a double root by ~sqrt(eps)
    close = np.abs(axis[:, None] - axis[None, :]) <= max(1e3 * tol, 1e-6 * scale)
    if np.any(close.sum(axis=1) > 1):
        return STATUS_UNSTABLE
    return STATUS_MARGINAL


def _check_gains(gains: Any) -> tuple[float, ...]:
    arr = check_finite_array("gains", gains, ndim=1)
    if arr.size < 1:
        raise InputError("'gains' must hold at least one gain K0 (got an empty sequence)")
    if arr.size > 10:
        raise InputError(f"'gains' must hold at most 10 gains (relative degree <= 10; got {arr.size})")
    return tuple(float(g) for g in arr)


def _check_poles(poles: Any) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(poles, dtype=complex)).ravel()
    except (TypeError, ValueError):
        raise InputError(f"'poles' must be a sequence of (complex) numbers in rad/s "
                         f"(got {poles!r})") from None
    if arr.size < 1:
        raise InputError("'poles' must hold at least one pole (got an empty sequence)")
    if arr.size > 10:
        raise InputError(f"'poles' must hold at most 10 poles (got {arr.size})")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"'poles' must be finite rad/s (got {arr.tolist()})")
    return arr


def gains_from_poles(poles: Sequence[complex], *, require_stable: bool = True) -> tuple[float, ...]:
    """Gains (K_0, ..., K_{r-1}) that place the error-dynamics poles at ``poles``.

    The characteristic polynomial is prod(s - p_i) (``numpy.poly``); r = len(poles). For r = 2
    this is Kp = -(p1 + p2), Ki = p1 * p2.

    Parameters
    ----------
    poles : sequence of complex
        Desired closed-loop poles [rad/s]; complex poles must come in conjugate pairs.
    require_stable : bool, optional
        Raise InputError unless every pole has a negative real part.

    Returns
    -------
    tuple of float
        Gains in ascending order (K_0 first).
    """
    p = _check_poles(poles)
    check_pole_magnitudes(p, "'poles'")
    coeffs = np.poly(p)
    scale = max(1.0, float(np.max(np.abs(coeffs))))
    if np.max(np.abs(coeffs.imag)) > 1e-9 * scale:
        raise InputError(f"'poles' must come in complex-conjugate pairs (got {p.tolist()})")
    if require_stable and np.any(p.real >= 0):
        raise InputError(f"'poles' must all have a negative real part rad/s for stable error "
                         f"dynamics (got {p.tolist()})")
    return tuple(float(c) for c in coeffs.real[1:][::-1])


def augment_gains(gains: Sequence[float], pole: float) -> tuple[float, ...]:
    """Gains of order r + 1 whose error dynamics are those of ``gains`` times (s - ``pole``).

    This is how an integral action enters a design made for r gains: a(s) becomes
    a(s) (s - p), so the r poles of the design are kept and one real pole p is added.

    Parameters
    ----------
    gains : sequence of float
        (K_0, ..., K_{r-1}) in ascending order.
    pole : float
        The added real pole p [rad/s] (< 0).

    Returns
    -------
    tuple of float
        (K_0, ..., K_r) in ascending order.
    """
    g = _check_gains(gains)
    p = check_finite("pole", pole, "rad/s")
    if p >= 0:
        raise InputError(f"'pole' must be < 0 rad/s for stable error dynamics (got {p!r})")
    coeffs = np.polymul(np.array((1.0, *g[::-1])), [1.0, -p])
    return tuple(float(c) for c in coeffs[1:][::-1])


def gains_from_damping(zeta: float, omega_n: float, order: int = 2,
                       extra_pole_multiple: float = 5.0) -> tuple[float, ...]:
    """Gains from a damping ratio and a natural frequency.

    r = 2: a(s) = s^2 + 2 zeta omega_n s + omega_n^2, i.e. Kp = 2 zeta omega_n, Ki = omega_n^2.
    r = 3: the same pair times (s + m omega_n), m = ``extra_pole_multiple``.
    r = 4 (the gear law with its integrator): the pair times (s + m omega_n)^2.

    Parameters
    ----------
    zeta : float
        Damping ratio [-] (> 0 for stable error dynamics).
    omega_n : float
        Natural frequency [rad/s] (> 0).
    order : int, optional
        Order r of the error dynamics (2, 3 or 4).
    extra_pole_multiple : float, optional
        For r = 3 and 4, the real pole(s) at -m * omega_n [-] (> 0).

    Returns
    -------
    tuple of float
        Gains in ascending order (K_0 first).
    """
    zeta = check_range("zeta", zeta, 0.0, 1e3, low_inclusive=False)
    omega_n = check_range("omega_n", omega_n, *POLE_MAGNITUDE_RANGE, "rad/s")
    order = check_int("order", order, minimum=2, maximum=4)
    pair = np.array([1.0, 2.0 * zeta * omega_n, omega_n**2])
    what = f"'zeta' = {zeta!r} with 'omega_n' = {omega_n!r} rad/s"
    if order >= 3:
        m = check_range("extra_pole_multiple", extra_pole_multiple, 0.0, 1e3, low_inclusive=False)
        for _ in range(order - 2):
            pair = np.polymul(pair, [1.0, m * omega_n])
        what += f" and 'extra_pole_multiple' = {m!r}"
    check_pole_magnitudes(np.roots(pair), what)
    return tuple(float(c) for c in pair[1:][::-1])


#: Settling times a specification may ask for [s].
SETTLING_TIME_RANGE = (1e-6, 1e6)


def _overshoot_to_zeta(overshoot: float) -> float:
    """Damping ratio of a 2nd-order step response with fractional overshoot ``overshoot``."""
    if overshoot == 0:
        return 1.0
    ln = math.log(overshoot)
    return -ln / math.sqrt(math.pi**2 + ln**2)


def gains_from_spec(settling_time: float, overshoot: float = 0.0, *, order: int = 2,
                    threshold: float = 0.02, response: str = "step",
                    extra_pole_multiple: float = 5.0) -> tuple[float, ...]:
    """Gains meeting a settling-time and overshoot specification exactly.

    The damping ratio follows from the step overshoot (zeta = 1 for no overshoot); omega_n then
    follows by exact scaling: the settling time of the normalised design (omega_n = 1) is computed
    from the exact response and divided by the requested one (no 4/(zeta omega_n) rule of thumb).

    Parameters
    ----------
    settling_time : float
        Required settling time [s] (> 0).
    overshoot : float, optional
        Step overshoot as a fraction in [0, 0.95] (0.05 = 5 %) [-].
    order : int, optional
        Order r (2, 3 or 4; r >= 3 adds r - 2 real poles at -extra_pole_multiple * omega_n).
    threshold : float, optional
        Settling band as a fraction (0.02 = 2 %) [-].
    response : {"step", "impulse"}
        Which response the settling time refers to.
    extra_pole_multiple : float, optional
        See :func:`gains_from_damping`.
    """
    ts = check_range("settling_time", settling_time, *SETTLING_TIME_RANGE, "s")
    os_ = check_range("overshoot", overshoot, 0.0, 0.95)
    thr = check_range("threshold", threshold, 0.0, 0.5, low_inclusive=False)
    if response not in ("step", "impulse"):
        raise InputError(f"'response' must be one of 'step', 'impulse' (got {response!r})")
    zeta = _overshoot_to_zeta(os_)
    unit = ErrorDynamics(gains_from_damping(zeta, 1.0, order, extra_pole_multiple))
    info = unit.step_info(thr) if response == "step" else unit.impulse_info(thr)
    omega_n = info.settling_time / ts
    return gains_from_damping(zeta, omega_n, order, extra_pole_multiple)


@dataclass(frozen=True)
class ResponseMetrics:
    """Metrics of a unit-impulse or unit-step response of the error dynamics.

    Attributes
    ----------
    kind : str
        "impulse" or "step".
    peak : float
        Impulse: max |e(t)|. Step: max |e(t)| (as ``control.step_info``'s ``Peak``).
    peak_time : float
        Time of ``peak`` [s]; NaN for a monotone step response (no finite-time peak).
    settling_time : float
        Time after which the response stays within ``threshold`` of its final value [s]; for an
        impulse response the band is ``threshold * peak`` around 0.
    overshoot : float
        Step: percent over the final value; impulse: percent of the peak by which the response
        swings to the opposite sign (the "undershoot" of the error).
    final_value : float
        Limit of the response (impulse: 0; step: 1/K_0).
    threshold : float
        Settling band as a fraction [-].
    rise_time : float
        Step: 10 %-90 % rise time [s]; impulse: time to the peak [s].
    """

    kind: str
    peak: float
    peak_time: float
    settling_time: float
    overshoot: float
    final_value: float
    threshold: float
    rise_time: float

    @classmethod
    def nan(cls, kind: str, threshold: float) -> ResponseMetrics:
        n = float("nan")
        return cls(kind, n, n, n, n, n, threshold, n)

    def summary(self) -> dict[str, float | str]:
        """JSON-able dict with units in the keys."""
        return {
            "kind": self.kind,
            "peak": self.peak,
            "peak_time_s": self.peak_time,
            "settling_time_s": self.settling_time,
            "overshoot_percent": self.overshoot,
            "final_value": self.final_value,
            "settling_threshold": self.threshold,
            "rise_time_s": self.rise_time,
        }


def _blocked_orbit(A: np.ndarray, x0: np.ndarray, dt: float, n: int) -> np.ndarray:
    """States x(k dt) = expm(A k dt) x0 for k < n, shape (n, dim), by a blocked recurrence.

    The first block of m ~ sqrt(n) samples comes from repeated multiplication with expm(A dt),
    later blocks from multiplying a whole block by expm(A m dt): O(sqrt(n)) Python steps.
    """
    m = max(1, math.isqrt(n - 1) + 1)
    phi = expm(A * dt)
    block = np.empty((m, x0.size))
    x = x0.astype(float)
    for i in range(m):
        block[i] = x
        x = phi @ x
    phi_m_t = expm(A * (dt * m)).T
    blocks = [block]
    for _ in range(1, -(-n // m)):
        blocks.append(blocks[-1] @ phi_m_t)
    return np.vstack(blocks)[:n]


def _expm_apply(A: np.ndarray, x0: np.ndarray, C: np.ndarray, t: np.ndarray) -> np.ndarray:
    """C expm(A t) x0 for every entry of ``t`` (batched matrix exponentials), shape of ``t``."""
    flat = t.ravel()
    if flat.size == 0:
        return np.zeros(t.shape)
    mats = expm(A[None, :, :] * flat[:, None, None])
    return np.einsum("i,nij,j->n", C, mats, x0).reshape(t.shape)


class _PolesAccessor(NDArrayOperatorsMixin):
    """``ErrorDynamics.poles``: callable (``ed.poles()``, the python-control convention); used as
    an array (the attribute of earlier versions) it still works, with a DeprecationWarning."""

    __slots__ = ("_p",)

    def __init__(self, p: np.ndarray):
        self._p = p

    def __call__(self) -> np.ndarray:
        return self._p.copy()

    def _legacy(self) -> np.ndarray:
        import warnings

        warnings.warn("ErrorDynamics.poles is a method (python-control's convention): call "
                      "ed.poles(); the attribute form is deprecated", DeprecationWarning, stacklevel=3)
        return self._p.copy()

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        p = self._legacy()
        return p if dtype is None else p.astype(dtype)

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        args = [i._legacy() if isinstance(i, _PolesAccessor) else i for i in inputs]
        return getattr(ufunc, method)(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._legacy(), name)

    def __iter__(self):
        return iter(self._legacy())

    def __len__(self) -> int:
        return int(self._p.size)

    def __getitem__(self, item: Any) -> Any:
        return self._legacy()[item]

    def __repr__(self) -> str:
        return f"<poles of the error dynamics: call it -> {self._p!r}>"


@dataclass(frozen=True)
class ErrorDynamics:
    """Closed-loop tracking-error dynamics a(s) E(s) = D(s) of relative degree r.

    Parameters
    ----------
    gains : sequence of float
        (K_0, ..., K_{r-1}) in ascending order [1/s^r, ..., 1/s]; a(s) = s^r + K_{r-1} s^{r-1}
        + ... + K_0. For the PI law of the thesis use ``ErrorDynamics.from_pi(kp, ki)``.
    require_stable : bool, optional
        Raise InputError unless the error dynamics are asymptotically stable.

    Examples
    --------
    >>> ed = ErrorDynamics.from_pi(kp=40, ki=4)
    >>> ed.poles().real.round(4)
    array([-39.8997,  -0.1003])
    """

    gains: tuple[float, ...]
    require_stable: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self):
        g = _check_gains(self.gains)
        object.__setattr__(self, "gains", g)
        # |K_i| <= C(r, i) |p|max^(r-i): a bound on the gains keeps np.roots away from overflow
        r, hi = len(g), POLE_MAGNITUDE_RANGE[1]
        for i, k in enumerate(g):
            if abs(k) > math.comb(r, i) * hi ** (r - i):
                raise InputError(f"gain K{i} = {k!r} of the error dynamics is out of range: its "
                                 f"poles would exceed {hi:g} rad/s (|K{i}| <= "
                                 f"{math.comb(r, i) * hi ** (r - i):.3g})")
        with np.errstate(all="ignore"):
            check_pole_magnitudes(np.roots(self.char_poly), f"gains {self._gain_text()}")
        if self.require_stable and self.status != STATUS_STABLE:
            raise InputError(
                f"error dynamics with gains {self._gain_text()} are {self.stability} "
                f"(poles {self._pole_text()} rad/s); every pole needs a negative real part "
                "(for r = 2: Kp > 0 and Ki > 0)")

    # -- constructors ---------------------------------------------------------------------------
    @classmethod
    def from_pi(cls, kp: float, ki: float, *, require_stable: bool = False) -> ErrorDynamics:
        """The thesis' PI error dynamics s^2 + Kp s + Ki (Kp multiplies e', Ki multiplies e)."""
        kp = check_finite("kp", kp, "1/s")
        ki = check_finite("ki", ki, "1/s^2")
        return cls((ki, kp), require_stable=require_stable)

    @classmethod
    def from_poles(cls, poles: Sequence[complex], *, require_stable: bool = True) -> ErrorDynamics:
        """Error dynamics with the given poles [rad/s] (see :func:`gains_from_poles`)."""
        return cls(gains_from_poles(poles, require_stable=require_stable), require_stable=require_stable)

    @classmethod
    def from_damping(cls, zeta: float, omega_n: float, order: int = 2,
                     extra_pole_multiple: float = 5.0) -> ErrorDynamics:
        """Error dynamics from (zeta, omega_n) (see :func:`gains_from_damping`)."""
        return cls(gains_from_damping(zeta, omega_n, order, extra_pole_multiple), require_stable=True)

    # -- structure ------------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """Relative degree r (number of gains)."""
        return len(self.gains)

    @property
    def kp(self) -> float:
        """Proportional gain Kp = K_1 [1/s] (r = 2 only)."""
        self._need_pi("kp")
        return self.gains[1]

    @property
    def ki(self) -> float:
        """Integral gain Ki = K_0 [1/s^2] (r = 2 only)."""
        self._need_pi("ki")
        return self.gains[0]

    def _need_pi(self, name: str) -> None:
        if self.order != 2:
            raise InputError(f"'{name}' is defined for r = 2 error dynamics only (this one has r = "
                             f"{self.order}; use .gains)")

    @property
    def char_poly(self) -> np.ndarray:
        """Coefficients of a(s), highest power first, shape (r+1,)."""
        return np.array((1.0, *self.gains[::-1]))

    @property
    def companion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State-space (A, B, C) with state [e, e', ..., e^(r-1)], input d, output e."""
        r = self.order
        A = np.zeros((r, r))
        A[:-1, 1:] = np.eye(r - 1)
        A[-1, :] = -np.asarray(self.gains)
        B = np.zeros(r)
        B[-1] = 1.0
        C = np.zeros(r)
        C[0] = 1.0
        return A, B, C

    @property
    def state_names(self) -> list[str]:
        """Names of the companion states: ``e``, ``e_d1`` (= e'), ..., ``e_d{r-1}``."""
        return ["e"] + [f"e_d{i}" for i in range(1, self.order)]

    @property
    def tf(self):
        """``control.TransferFunction`` E(s)/D(s) = 1/a(s) (thesis Eq. (5.110) for r = 2).

        Named: input ``d`` (the disturbance at the r-th derivative), output ``e``.
        """
        import control

        return control.tf([1.0], self.char_poly, inputs="d", outputs="e", name="error_dynamics")

    @property
    def disturbance_tf(self):
        """Transfer d -> e of a disturbance entering at the r-th derivative: 1/a(s).

        The residual mesh-stiffness ripple is such a disturbance: a torque that the linearizing
        law did not cancel, divided by the inertia, adds to e^(r).
        """
        return self.tf

    @property
    def sensitivity_tf(self):
        """Sensitivity S(s) = s^r / a(s): error per unit of an uncancelled r-th-derivative term.

        |S(j w)| -> 1 above the loop bandwidth: fast disturbances pass unattenuated by the gains.
        """
        import control

        num = np.zeros(self.order + 1)
        num[0] = 1.0
        return control.tf(num, self.char_poly, inputs="d", outputs="e", name="sensitivity")

    @property
    def effort_tf(self):
        """Feedback effort per unit disturbance: (K_{r-1} s^{r-1} + ... + K_0)/a(s).

        How much of the disturbance the feedback term of the law reacts to (= 1 - S).
        """
        import control

        return control.tf(list(self.gains[::-1]), self.char_poly, inputs="d", outputs="feedback",
                          name="effort")

    @property
    def ss(self):
        """``control.StateSpace`` of the companion realisation (see :attr:`companion`).

        Named: states :attr:`state_names`, input ``d``, output ``e``.
        """
        import control

        A, B, C = self.companion
        return control.ss(A, B[:, None], C[None, :], [[0.0]], states=self.state_names,
                          inputs="d", outputs="e", name="error_dynamics")

    # -- poles and stability --------------------------------------------------------------------
    @property
    def poles(self) -> _PolesAccessor:
        """Poles of the error dynamics: call ``ed.poles()`` (python-control's convention).

        ``ed.poles()`` returns the poles [rad/s] sorted by real part (fastest first), shape (r,).
        The attribute form of earlier versions (``ed.poles.real``, ``np.asarray(ed.poles)``)
        still works but emits a DeprecationWarning.
        """
        return _PolesAccessor(self._poles())

    def zeros(self) -> np.ndarray:
        """Zeros of E(s)/D(s) = 1/a(s) [rad/s]: none, an empty complex array of shape (0,)."""
        return np.zeros(0, dtype=complex)

    def _poles(self) -> np.ndarray:
        p = np.roots(self.char_poly).astype(complex)
        if self.order == 2:
            p = self._pi_poles()
        p = np.where(np.abs(p.imag) <= 1e-14 * np.maximum(1.0, np.abs(p)), p.real + 0j, p)
        return p[np.lexsort((-p.imag, p.real))]

    def _pi_poles(self) -> np.ndarray:
        # cancellation-free quadratic roots: the slow pole of Kp=40, Ki=4 to full precision
        ki, kp = self.gains
        sigma = kp / 2.0
        disc = sigma * sigma - ki
        if disc >= 0:
            q = math.sqrt(disc)
            big = -(sigma + q) if sigma >= 0 else -(sigma - q)
            small = ki / big if big != 0 else 0.0
            return np.array([big, small], dtype=complex)
        wd = math.sqrt(-disc)
        return np.array([-sigma + 1j * wd, -sigma - 1j * wd])

    @property
    def status(self) -> int:
        """STATUS_STABLE, STATUS_MARGINAL or STATUS_UNSTABLE."""
        if self.order == 2:
            ki, kp = self.gains
            if kp > 0 and ki > 0:
                return STATUS_STABLE
            if kp < 0 or ki < 0 or (kp == 0 and ki == 0):
                return STATUS_UNSTABLE
            return STATUS_MARGINAL
        if self.order == 1:
            k0 = self.gains[0]
            return STATUS_STABLE if k0 > 0 else (STATUS_MARGINAL if k0 == 0 else STATUS_UNSTABLE)
        return classify_poles(self._poles())

    @property
    def stability(self) -> str:
        """"stable", "marginal" or "unstable"."""
        return STATUS_NAMES[self.status]

    @property
    def is_stable(self) -> bool:
        """True when every pole has a negative real part."""
        return self.status == STATUS_STABLE

    @property
    def pole_damping(self) -> np.ndarray:
        """Damping ratio -Re(p)/|p| of each pole [-], shape (r,) (NaN for a pole at 0)."""
        p = self._poles()
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(np.abs(p) > 0, -p.real / np.abs(p), np.nan)

    @property
    def pole_frequency(self) -> np.ndarray:
        """Natural frequency |p| of each pole [rad/s], shape (r,)."""
        return np.abs(self._poles())

    @property
    def damping_ratio(self) -> float:
        """Damping ratio zeta [-].

        r = 2: Kp / (2 sqrt(Ki)) (> 1 overdamped, = 1 critical; NaN if Ki <= 0). Other r: the
        smallest pole damping ratio (<= 1), the one that governs the oscillation.
        """
        if self.order == 2:
            ki, kp = self.gains
            return kp / (2.0 * math.sqrt(ki)) if ki > 0 else float("nan")
        d = self.pole_damping
        return float(np.nanmin(d)) if np.any(np.isfinite(d)) else float("nan")

    @property
    def omega_n(self) -> float:
        """Natural frequency K_0^(1/r) [rad/s] (geometric mean of |p|; sqrt(Ki) for r = 2)."""
        k0 = self.gains[0]
        return k0 ** (1.0 / self.order) if k0 > 0 else float("nan")

    @property
    def slowest_time_constant(self) -> float:
        """1 / min(-Re p) [s]: the time constant of the slowest pole (inf if not stable)."""
        if not self.is_stable:
            return float("inf")
        return float(1.0 / np.min(-self._poles().real))

    # -- exact responses ------------------------------------------------------------------------
    def impulse(self, t: Any) -> np.ndarray:
        """Exact unit-impulse response e(t) = C expm(A t) B at times ``t`` [s] (any shape)."""
        t = np.asarray(t, dtype=float)
        if self.order == 2 and self.is_stable:
            from gearctl.design.closed_forms import impulse_pi

            return impulse_pi(self.kp, self.ki, t)
        modal = self._modal()
        if modal is not None:
            p, res = modal
            with np.errstate(over="ignore", invalid="ignore"):
                return np.real(np.exp(np.multiply.outer(t, p)) @ res)
        A, B, C = self.companion
        return _expm_apply(A, B, C, t)

    def _modal(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Poles and residues 1/a'(p) when the poles are distinct enough for partial fractions."""
        p = np.roots(self.char_poly).astype(complex)
        if p.size < 2:
            return (p, np.ones(1, complex)) if p.size == 1 else None
        scale = max(1.0, float(np.max(np.abs(p))))
        gap = np.min(np.abs(p[:, None] - p[None, :]) + np.eye(p.size) * 1e300)
        if gap < 1e-3 * scale:
            return None
        res = 1.0 / np.polyval(np.polyder(self.char_poly), p)
        return p, res

    def step(self, t: Any) -> np.ndarray:
        """Exact unit-step response at times ``t`` [s] (any shape)."""
        t = np.asarray(t, dtype=float)
        Aa, x0, Ca = self._step_augmented()
        return _expm_apply(Aa, x0, Ca, t)

    def _step_augmented(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A, B, C = self.companion
        r = self.order
        Aa = np.zeros((r + 1, r + 1))
        Aa[:r, :r] = A
        Aa[:r, r] = B
        x0 = np.zeros(r + 1)
        x0[r] = 1.0
        return Aa, x0, np.append(C, 0.0)

    def impulse_response(self, timepts: Any = None):
        """python-control ``TimeResponseData`` of the unit-impulse response (for plotting)."""
        import control

        if timepts is not None:
            timepts = check_finite_array("timepts", timepts, "s", ndim=1)
        return control.impulse_response(self.tf, timepts)

    def step_response(self, timepts: Any = None):
        """python-control ``TimeResponseData`` of the unit-step response."""
        import control

        if timepts is not None:
            timepts = check_finite_array("timepts", timepts, "s", ndim=1)
        return control.step_response(self.tf, timepts)

    def default_horizon(self, threshold: float = 0.02) -> float:
        """A time horizon [s] long enough to show the response settle into ``threshold``."""
        if not self.is_stable:
            p = self._poles()
            return 10.0 / max(1e-3, float(np.max(np.abs(p)))) if np.any(p) else 10.0
        sigma = float(np.min(-self._poles().real))
        return (math.log(1.0 / threshold) + 2.0 + 1.5 * self.order) / sigma

    def _grid(self, threshold: float, stretch: float) -> tuple[float, int]:
        horizon = self.default_horizon(threshold) * stretch
        fastest = float(np.max(np.abs(self._poles())))
        dt = min(horizon / 2000.0, 0.05 / fastest)
        n = int(min(_MAX_GRID, math.ceil(horizon / dt) + 1))
        return horizon / (n - 1), n

    def _metrics(self, kind: str, threshold: float) -> ResponseMetrics:
        A, B, C = self.companion
        if kind == "impulse":
            M, x0, Cm, final = A, B, C, 0.0
        else:
            M, x0, Cm = self._step_augmented()
            final = 1.0 / self.gains[0]

        def value(t: float) -> float:
            return float(Cm @ expm(M * t) @ x0)

        def slope(t: float) -> float:
            return float(Cm @ M @ expm(M * t) @ x0)

        for stretch in (1.0, 3.0, 9.0):
            dt, n = self._grid(threshold, stretch)
            t = np.arange(n) * dt
            y = _blocked_orbit(M, x0, dt, n) @ Cm
            dev = np.abs(y - final)
            band = threshold * (np.max(np.abs(y)) if kind == "impulse" else abs(final))
            outside = np.nonzero(dev > band)[0]
            if outside.size == 0 or outside[-1] < n - 2:
                break
        fastest = float(np.max(np.abs(self._poles())))
        if dt * fastest > 0.5:
            import warnings

            warnings.warn(f"{kind} metrics of {self._gain_text()}: the pole spread needs more than "
                          f"{_MAX_GRID} samples; peaks faster than {dt:.3g} s may be missed",
                          RuntimeWarning, stacklevel=3)
        # peak of |y|, refined where the slope changes sign
        i = int(np.argmax(np.abs(y)))
        monotone_step = kind == "step" and i >= n - 2
        if 0 < i < n - 1 and slope(t[i - 1]) * slope(t[i + 1]) < 0:
            tp = brentq(slope, t[i - 1], t[i + 1], xtol=1e-15 * max(1.0, t[i]), rtol=1e-15)
            peak = abs(value(tp))
        else:
            tp, peak = float(t[i]), float(abs(y[i]))
        if monotone_step:
            tp, peak = float("nan"), abs(final)
        band = threshold * (peak if kind == "impulse" else abs(final))
        outside = np.nonzero(dev > band)[0]
        if outside.size == 0:
            ts = 0.0
        else:
            k = int(outside[-1])
            if k >= n - 1:
                ts = float("nan")
            else:
                ts = brentq(lambda s: abs(value(s) - final) - band, t[k], t[k + 1],
                            xtol=1e-14 * max(1.0, t[k]), rtol=1e-15)
        if kind == "impulse":
            opposite = -np.min(np.sign(y[i]) * y)
            overshoot = 100.0 * max(0.0, float(opposite)) / peak if peak > 0 else 0.0
            rise = tp
        else:
            top = max(float(np.max(y)), peak if not monotone_step else final)
            overshoot = 100.0 * max(0.0, top - final) / abs(final)
            lo, hi = 0.1 * final, 0.9 * final
            i_lo = int(np.argmax(y >= lo))
            i_hi = int(np.argmax(y >= hi))

            def cross(level: float, j: int) -> float:
                if j == 0:
                    return 0.0
                return brentq(lambda s: value(s) - level, t[j - 1], t[j])

            rise = cross(hi, i_hi) - cross(lo, i_lo)
        return ResponseMetrics(kind, float(peak), float(tp), float(ts), float(overshoot), final,
                               threshold, float(rise))

    def impulse_info(self, threshold: float = 0.02) -> ResponseMetrics:
        """Metrics of the unit-impulse response e(t) (NaN fields if not stable).

        Parameters
        ----------
        threshold : float, optional
            Settling band as a fraction of the peak |e| (0.02 = 2 %) [-].
        """
        threshold = check_range("threshold", threshold, 0.0, 0.5, low_inclusive=False)
        if not self.is_stable:
            return ResponseMetrics.nan("impulse", threshold)
        if self.order == 2:
            return self._impulse_info_pi(threshold)
        return self._metrics("impulse", threshold)

    def _impulse_info_pi(self, threshold: float) -> ResponseMetrics:
        # closed forms (gearctl.design.closed_forms); the expm path (_metrics) is the tests' reference
        from gearctl.design.closed_forms import impulse_peak_pi, impulse_settling_time_pi

        ki, kp = self.gains
        peak, tp, _ = impulse_peak_pi(kp, ki)
        ts = impulse_settling_time_pi(kp, ki, threshold)
        disc = kp * kp / 4.0 - ki
        # underdamped: the opposite-sign lobe after the peak is exp(-sigma pi/omega_d) of it
        under = 100.0 * math.exp(-kp / 2.0 * math.pi / math.sqrt(-disc)) if disc < 0 else 0.0
        return ResponseMetrics("impulse", float(peak), float(tp), float(ts), under, 0.0, threshold,
                               float(tp))

    def step_info(self, threshold: float = 0.02) -> ResponseMetrics:
        """Metrics of the unit-step response, as ``control.step_info`` defines them.

        Parameters
        ----------
        threshold : float, optional
            Settling band as a fraction of the final value 1/K_0 (0.02 = 2 %) [-].
        """
        threshold = check_range("threshold", threshold, 0.0, 0.5, low_inclusive=False)
        if not self.is_stable:
            return ResponseMetrics.nan("step", threshold)
        return self._metrics("step", threshold)

    def step_info_dict(self, threshold: float = 0.02,
                       rise_time_limits: tuple[float, float] = (0.1, 0.9)) -> dict[str, float]:
        """Unit-step metrics with python-control's ``step_info`` keys and definitions.

        Keys: ``RiseTime``, ``SettlingTime``, ``SettlingMin``, ``SettlingMax``, ``Overshoot``,
        ``Undershoot`` [%], ``Peak``, ``PeakTime``, ``SteadyStateValue`` (= 1/K0), as
        ``control.step_info(ed.tf, SettlingTimeThreshold=threshold,
        RiseTimeLimits=rise_time_limits)`` returns them -- but from the exact response (crossing
        times by root finding), not from a sampled one. One difference: for a response without
        overshoot there is no peak; python-control then reports the end of its time grid as
        ``PeakTime`` (and the last sample as ``Peak``), here ``PeakTime`` is NaN and ``Peak`` the
        final value. NaN everywhere when the error dynamics are not stable.

        Parameters
        ----------
        threshold : float, optional
            Settling band as a fraction of the final value (0.02 = 2 %) [-].
        rise_time_limits : tuple of float, optional
            Lower and upper fraction of the final value for the rise time [-].
        """
        lo, hi = (check_range("rise_time_limits", v, 0.0, 1.0, low_inclusive=False,
                              high_inclusive=False) for v in rise_time_limits)
        if not lo < hi:
            raise InputError(f"'rise_time_limits' must be increasing (got {rise_time_limits!r})")
        keys = ("RiseTime", "SettlingTime", "SettlingMin", "SettlingMax", "Overshoot", "Undershoot",
                "Peak", "PeakTime", "SteadyStateValue")
        info = self.step_info(threshold)
        if not self.is_stable:
            return dict.fromkeys(keys, float("nan"))
        M, x0, Cm = self._step_augmented()
        final = info.final_value

        def value(t: float) -> float:
            return float(Cm @ expm(M * t) @ x0)

        for stretch in (1.0, 3.0, 9.0):
            dt, n = self._grid(threshold, stretch)
            t = np.arange(n) * dt
            y = _blocked_orbit(M, x0, dt, n) @ Cm
            if np.all(np.abs(y[-max(2, n // 20):] - final) <= threshold * abs(final)):
                break

        def cross(level: float) -> float:
            j = int(np.argmax(y >= level * final))
            return 0.0 if j == 0 else brentq(lambda u: value(u) - level * final, t[j - 1], t[j])

        t_lo, t_hi = cross(lo), cross(hi)
        after = y[t >= t_hi]
        smin = min(float(np.min(after)) if after.size else final, hi * final, final)
        smax = max(float(np.max(after)) if after.size else final, info.peak, final)
        if not np.isfinite(info.peak_time):  # no overshoot: the response never exceeds the final value
            smax = final
        under = -100.0 * float(np.min(y)) / final if np.min(y) < 0 else 0.0
        return {"RiseTime": float(t_hi - t_lo), "SettlingTime": float(info.settling_time),
                "SettlingMin": float(smin), "SettlingMax": float(smax),
                "Overshoot": float(info.overshoot), "Undershoot": under, "Peak": float(info.peak),
                "PeakTime": float(info.peak_time), "SteadyStateValue": float(final)}

    def ise(self) -> float:
        """Integral of e(t)^2 over the unit-impulse response [s] (Lyapunov equation; inf if not stable).

        For r = 2 this is 1 / (2 Kp Ki).
        """
        if not self.is_stable:
            return float("inf")
        A, B, C = self.companion
        X = solve_continuous_lyapunov(A.T, -np.outer(C, C))
        return float(B @ X @ B)

    # -- frequency domain -----------------------------------------------------------------------
    def _freq(self, omega: Any) -> np.ndarray:
        w = check_finite_array("omega", omega, "rad/s")
        if np.any(w < 0):
            raise InputError(f"'omega' must be >= 0 rad/s (got min {float(w.min())!r})")
        return w

    def error_gain(self, omega: Any) -> np.ndarray:
        """|E/D(j omega)| = 1/|a(j omega)| at ``omega`` [rad/s] (any shape) [s^r]."""
        w = self._freq(omega)
        return 1.0 / np.abs(np.polyval(self.char_poly, 1j * w))

    def effort_gain(self, omega: Any) -> np.ndarray:
        """|feedback / d| = |K(j omega)/a(j omega)| at ``omega`` [rad/s] [-]."""
        w = self._freq(omega)
        s = 1j * w
        return np.abs(np.polyval(list(self.gains[::-1]), s) / np.polyval(self.char_poly, s))

    def frequency_response(self, omega: Any = None):
        """python-control ``FrequencyResponseData`` of 1/a(s) at ``omega`` [rad/s]."""
        import control

        if omega is not None:
            omega = self._freq(omega)
        return control.frequency_response(self.tf, omega)

    def mesh_error_gains(self, speed: float, teeth: int, harmonics: int = 3) -> np.ndarray:
        """Error gain 1/|a(j h w_m)| at the mesh frequency and its harmonics h = 1..harmonics [s^r]."""
        harmonics = check_int("harmonics", harmonics, minimum=1, maximum=50)
        wm = mesh_frequency(speed, teeth)
        return self.error_gain(wm * np.arange(1, harmonics + 1))

    # -- reporting ------------------------------------------------------------------------------
    def _gain_text(self) -> str:
        if self.order == 2:
            return f"Kp={self.gains[1]:g}, Ki={self.gains[0]:g}"
        return "(" + ", ".join(f"K{i}={g:g}" for i, g in enumerate(self.gains)) + ")"

    def _pole_text(self) -> str:
        return ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if p.imag else f"{p.real:.4g}" for p in self._poles())

    def summary(self, speed: float | None = None, teeth: int = 23, threshold: float = 0.02,
                harmonics: int = 3) -> dict[str, Any]:
        """JSON-able description: poles as [re, im] pairs, zeta, omega_n, impulse/step metrics.

        Parameters
        ----------
        speed : float, optional
            Pinion speed omega1 [rad/s]; adds the error gain at the mesh frequency z1 * omega1.
        teeth : int, optional
            Pinion tooth count z1 (for the mesh frequency).
        threshold : float, optional
            Settling band fraction [-].
        harmonics : int, optional
            Number of mesh harmonics reported.
        """
        imp = self.impulse_info(threshold)
        stp = self.step_info(threshold)
        out: dict[str, Any] = {
            "order": self.order,
            "gains": list(self.gains),
            "characteristic_polynomial": self.char_poly.tolist(),
            "poles": [[float(p.real) + 0.0, float(p.imag) + 0.0] for p in self._poles()],
            "stable": self.is_stable,
            "stability": self.stability,
            "zeta": self.damping_ratio,
            "omega_n_rad_per_s": self.omega_n,
            "slowest_time_constant_s": self.slowest_time_constant,
            "impulse_peak": imp.peak,
            "impulse_peak_time_s": imp.peak_time,
            "settling_time_s": imp.settling_time,
            "settling_threshold": threshold,
            "impulse_undershoot_percent": imp.overshoot,
            "step_settling_time_s": stp.settling_time,
            "step_overshoot_percent": stp.overshoot,
            "ise_impulse_s": self.ise(),
        }
        if self.order == 2:
            out = {"kp": self.gains[1], "ki": self.gains[0], **out}
        if speed is not None:
            wm = mesh_frequency(speed, teeth)
            gains = self.mesh_error_gains(speed, teeth, harmonics) if self.is_stable else \
                np.full(harmonics, np.nan)
            out.update({
                "speed_rad_per_s": float(speed),
                "teeth": int(teeth),
                "mesh_frequency_rad_per_s": wm,
                "mesh_frequency_error_gain": float(gains[0]),
                "mesh_harmonic_error_gains": gains.tolist(),
                "mesh_frequency_error_gain_vs_open_loop": float(gains[0] * wm**self.order),
                "mesh_frequency_effort_gain": float(self.effort_gain(wm)) if self.is_stable
                else float("nan"),
            })
        return out

    def plot(self, ax=None, timepts: Any = None):
        """Plot the unit-impulse response; return the figure."""
        from gearctl.report.plot_design import plot_impulse

        if timepts is None:
            timepts = np.linspace(0.0, min(self.default_horizon(), 1e4), 2000)
        t = np.asarray(timepts, dtype=float)
        return plot_impulse([(self._gain_text(), t, self.impulse_response(t).outputs)], ax=ax)
