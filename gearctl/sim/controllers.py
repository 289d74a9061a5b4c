"""The three controllers compared in the case studies, each with its *own* stiffness model.

``baseline``
    A plain servo on the pinion speed that knows nothing of the mesh: PI on the speed error
    (Kp on e', Ki on its integral e = theta1_ref - theta1) scaled by the rigid-body inertia
    ``J = J1 + J2/i^2`` seen at the pinion, plus the rigid-body feedforward
    ``J theta1_ref'' + T2_hat/i``. With rigid teeth its error dynamics are exactly those of the
    thesis' law, ``e'' + Kp e' + Ki e = 0``, so any difference between the two comes from the
    mesh (no cancellation of the stiffness forces). Without the feedforward, Ki = 4 1/s^2 would
    leave a 450 rad lag under 20 N*m: that is not a baseline anyone would run.
``pinion``
    The thesis' collocated computed-torque law (Eqs. 5.86 + 5.95): the normal form of the 2-DOF
    model with output theta1 (relative degree 2) from :mod:`gearctl.symbolic`, its
    ``tracking_law`` with gains (Ki, Kp) = (4, 40).
``gear``
    The output-shaft law: the same derivation with output theta2 (relative degree 3 when the mesh
    is damped: u reaches theta2''' through the damper) and *integral action*: the law has one
    state z = int (theta2_ref - theta2) dt and sets

        v = theta2_ref''' + K3 e'' + K2 e' + K1 e + K0 z,      e = theta2_ref - theta2,

    so the error obeys e''' + K3 e'' + K2 e' + K1 e + K0 int e = d, i.e. Z'''' + K3 Z''' + K2 Z''
    + K1 Z' + K0 Z = d for Z = z: order r + 1 = 4, 4 gains (:func:`gain_count`). A constant d --
    the part of theta2''' no finite model cancels (the Dirac part of dk/dtheta at each contact
    change, a model mismatch, an unknown constant load) -- now leaves Z = d/K0 and e = e' = 0
    instead of e = d/K0. Default poles (:func:`default_gains`): the thesis' two (-0.1003 and
    -39.9 rad/s), a third at :data:`GEAR_THIRD_POLE` = -400 rad/s (ten times faster than the
    fast one) and the integrator's :data:`GEAR_INTEGRAL_POLE` = -400 rad/s; a 3-gain design
    (K0, K1, K2) is augmented with that pole (its polynomial times (s + 400), :func:`law_gains`).
    The gear reference is the rigid image of the pinion's, lowered by the static lag of the
    loaded mesh T2 <1/k> / rb2^2 (gearctl.sim.cases.static_gear_lag).

The controller's stiffness (``spec``): ``"full"`` the whole curve (pinion law: the exact
piecewise curve as a lookup -- r = 2 needs no derivative of k; gear law: :data:`FULL_HARMONICS`
Fourier harmonics, because r = 3 differentiates k once), ``"harmonics:N"``, ``"scale:f"``
(k multiplied by f = 1 +/- eps), ``"phase:phi"`` (angle error phi1; a bare number is in rad,
``"phase:0.5deg"`` works too), combinable with commas
(``"harmonics:5,scale:0.95"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gearctl._validate import check_finite, check_in, check_int, check_positive
from gearctl.errors import InputError
from gearctl.registry import LAWS
from gearctl.sim.closed_loop import Controller

__all__ = [
    "CONTROLLERS",
    "FULL_HARMONICS",
    "LookupStiffness",
    "PiecewiseStiffness",
    "RecurrenceFourier",
    "StiffnessSpec",
    "baseline_controller",
    "default_gains",
    "gain_count",
    "integral_tracking_law",
    "law_gains",
    "make_controller",
    "parse_stiffness_spec",
]

#: Law names: a live view of :data:`gearctl.registry.LAWS` (the registry is the single source).
CONTROLLERS = LAWS.live_names()
#: Harmonics of the "full" stiffness for laws that differentiate k (the gear law).
FULL_HARMONICS = 40
#: Third pole of the gear law's error dynamics [rad/s].
GEAR_THIRD_POLE = -400.0
#: Pole added by the gear law's integral action [rad/s] (also the one a 3-gain design gets).
GEAR_INTEGRAL_POLE = -400.0
#: Number of error-dynamics gains [K0, ..., K_{n-1}] each law takes: the relative degree r = 2
#: of the baseline and the pinion law; r + 1 = 4 for the gear law (r = 3 plus its integrator).
GAIN_COUNTS = {"baseline": 2, "pinion": 2, "gear": 4}
#: Fastest error-dynamics pole accepted [rad/s]: faster error dynamics would have to act within
#: a microsecond (the thesis' RK4 step) and ask for unbounded torques; such gains are a typo.
MAX_POLE_MAGNITUDE = 1e6


# ================================================================== stiffness representations
class LookupStiffness:
    """The piecewise curve of a MeshStiffness as a CasADi lookup (for the plant and the pinion law).

    ``casadi(theta, phase)`` reduces ``theta + phase + offset`` to [0, P) with ``floor`` and
    interpolates linearly between ``n_grid`` uniform samples of the curve (O(1) index by floored
    division in the compiled code). A jump of the curve (a contact-number change) is thus spread
    over one knot interval P/n_grid (6.7e-5 rad for the default pair and 4,096 knots: 0.17 us at
    400 rad/s, below the 1 us step). A linear interpolant has no useful derivatives, which the
    plant does not need; laws that differentiate k use a Fourier series instead.

    Parameters
    ----------
    stiffness : MeshStiffness
        The curve.
    scale : float
        Factor on k [-].
    offset : float
        Extra angle added to theta (a phase error phi1) [rad].
    n_grid : int
        Uniform knots per mesh period.
    """

    def __init__(self, stiffness: Any, scale: float = 1.0, offset: float = 0.0, n_grid: int = 4096):
        self.stiffness = stiffness
        self.scale = check_positive("scale", scale)
        self.offset = check_finite("offset", offset, "rad")
        self.period = float(stiffness.period)
        n = check_int("n_grid", n_grid, minimum=8)
        P = self.period
        # uniform knots: O(1) 'exact' lookup in compiled code; MeshStiffness.evaluate never
        # interpolates across a break, so each knot carries the value of its own contact state
        knots = np.arange(n + 1) * (P / n)
        vals = np.asarray(stiffness.evaluate(knots[:-1]), dtype=float)
        vals = np.concatenate([vals, vals[:1]])
        self.knots, self.values = knots, vals * self.scale
        self.mean = float(stiffness.mean) * self.scale
        self.model = getattr(stiffness, "model", "mesh")
        self._fn = None

    def _function(self) -> Any:
        import casadi as ca

        if self._fn is None:
            self._fn = ca.interpolant("k_lookup", "linear", [self.knots], self.values,
                                      {"lookup_mode": ["exact"]})
        return self._fn

    def evaluate(self, theta: Any, phase: float = 0.0) -> np.ndarray:
        """k [N/m] at ``theta + phase`` (numpy, same interpolation as the CasADi lookup)."""
        t = np.asarray(theta, dtype=float) + phase + self.offset
        red = t - self.period * np.floor(t / self.period)
        return np.interp(red, self.knots, self.values)

    def casadi(self, theta: Any, phase: Any = 0.0) -> Any:
        """CasADi expression of k(theta + phase) [N/m] (periodic, floor-reduced)."""
        import casadi as ca

        t = theta + phase + self.offset
        red = t - self.period * ca.floor(t / self.period)
        return self._function()(red)

    def key(self) -> dict[str, Any]:
        """Cache-key description."""
        return {"lookup": self.model, "scale": self.scale, "offset": self.offset,
                "n_knots": int(self.knots.size), "checksum": float(np.sum(self.values * np.arange(
                    self.values.size) % 7.0))}


class PiecewiseStiffness:
    """The piecewise-smooth curve of a MeshStiffness as Chebyshev polynomials between its jumps.

    Between two breaks (contact-number changes, ``MeshStiffness.breaks``) the curve is smooth;
    each piece is fitted by a Chebyshev series of degree ``degree`` (least squares on 400
    Chebyshev nodes; the fit error is about that of the tabulated curve itself, < 1e-6 of the
    mean for the energy models) and evaluated with Clenshaw's recurrence. ``casadi`` selects the
    piece with ``if_else`` on the floor-reduced angle, so the jumps are exact (no smearing) and
    cost nothing; inside a piece the expression is smooth and CasADi differentiates it (the gear
    law needs dk/dtheta). The Dirac part of dk/dtheta at a jump is not represented -- no finite
    model can cancel it. A curve without breaks is one piece over [0, P) -- except a helical
    pair's sliced curve (``info["method"] == "slicing"``), the spur section's curve averaged over
    a window of eps_beta mesh periods: continuous in the limit of many slices, with kinks where a
    window end crosses a spur break (b and b - eps_beta P); the pieces end there (one degree-10
    piece missed the curve by 3.5 % of its mean for the default pair at 15 deg; with the kinks
    the fit error, 0.4 %, is the 64 slices' own step size).

    Parameters
    ----------
    stiffness : MeshStiffness
        The curve.
    scale : float
        Factor on k [-].
    offset : float
        Extra angle added to theta (a phase error phi1) [rad].
    degree : int
        Chebyshev degree per piece.
    """

    def __init__(self, stiffness: Any, scale: float = 1.0, offset: float = 0.0, degree: int = 10):
        self.stiffness = stiffness
        self.scale = check_positive("scale", scale)
        self.offset = check_finite("offset", offset, "rad")
        self.degree = check_int("degree", degree, minimum=0, maximum=40)
        P = self.period = float(stiffness.period)
        breaks = sorted(float(b) % P for b in (getattr(stiffness, "breaks", ()) or ()))
        if not breaks:  # a helical (sliced) curve: piece ends at the kinks of its window average
            breaks = _slicing_kinks(stiffness) or [0.0]
        self.breaks = tuple(breaks)
        self.pieces: list[tuple[float, float, np.ndarray]] = []
        ends = [*breaks[1:], breaks[0] + P]
        for lo, hi in zip(breaks, ends):
            w = hi - lo
            nodes = lo + w * (0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, 400)))
            nodes = np.clip(nodes, lo + 1e-9 * w, hi - 1e-9 * w)
            vals = np.asarray(stiffness.evaluate(nodes), dtype=float)
            cheb = np.polynomial.Chebyshev.fit(nodes, vals, self.degree, domain=[lo, hi])
            self.pieces.append((lo, hi, np.asarray(cheb.coef, dtype=float)))
        self.mean = float(stiffness.mean) * self.scale
        self.model = getattr(stiffness, "model", "mesh")

    def _piece_value(self, j: int, t: Any, lib: Any) -> Any:
        lo, hi, c = self.pieces[j]
        x = (2.0 * t - (lo + hi)) / (hi - lo)
        b1 = b2 = 0.0 * t
        for ck in c[:0:-1]:
            b1, b2 = 2.0 * x * b1 - b2 + float(ck), b1
        return x * b1 - b2 + float(c[0])

    def _reduced(self, theta: Any, floor: Any) -> Any:
        P = self.period
        t = theta - self.breaks[0]
        return t - P * floor(t / P) + self.breaks[0]  # in [b0, b0 + P)

    def evaluate(self, theta: Any, phase: float = 0.0) -> np.ndarray:
        """k [N/m] at ``theta + phase`` (numpy, the same polynomials as the CasADi form)."""
        t = self._reduced(np.asarray(theta, dtype=float) + phase + self.offset, np.floor)
        out = np.empty_like(t)
        for j, (lo, hi, _) in enumerate(self.pieces):
            m = (t >= lo) & (t < hi) if j < len(self.pieces) - 1 else (t >= lo)
            out[m] = self._piece_value(j, t[m], np)
        return self.scale * out

    def casadi(self, theta: Any, phase: Any = 0.0) -> Any:
        """CasADi expression of k(theta + phase) [N/m]: exact jumps, smooth between them."""
        import casadi as ca

        t = self._reduced(theta + phase + self.offset, ca.floor)
        expr = self._piece_value(len(self.pieces) - 1, t, ca)
        for j in range(len(self.pieces) - 2, -1, -1):
            expr = ca.if_else(t < self.pieces[j][1], self._piece_value(j, t, ca), expr)
        return self.scale * expr

    def key(self) -> dict[str, Any]:
        """Cache-key description."""
        return {"piecewise": self.model, "scale": self.scale, "offset": self.offset,
                "breaks": list(self.breaks), "coef": [p[2].tolist() for p in self.pieces]}


def _slicing_kinks(stiffness: Any) -> list[float]:
    """Kinks [rad] in [0, P) of a sliced helical curve (see :class:`PiecewiseStiffness`)."""
    info = getattr(stiffness, "info", None) or {}
    if info.get("method") != "slicing" or not info.get("overlap_ratio"):
        return []
    from gearctl.stiffness import mesh_stiffness

    spur = mesh_stiffness(stiffness.pair, "iso6336", n_points=64)  # the section's contact changes
    P, w = float(stiffness.period), float(info["overlap_ratio"]) * float(stiffness.period)
    return sorted({(float(b) - o) % P for b in spur.breaks for o in (0.0, w)})


class RecurrenceFourier:
    """A truncated Fourier series of k whose CasADi form uses the angle-addition recurrence.

    ``cos((n+1)x) = cos(nx) cos(x) - sin(nx) sin(x)`` (and the same for sine) needs one
    ``cos``/``sin`` pair per evaluation instead of one per harmonic, so 40 harmonics cost about
    as much as 3 evaluated directly; the expression is smooth and CasADi differentiates it exactly.

    Parameters
    ----------
    series : FourierSeries
        Coefficients (``mean``, ``cos``, ``sin``, ``period``).
    scale : float
        Factor on k [-].
    offset : float
        Extra angle added to theta [rad].
    """

    def __init__(self, series: Any, scale: float = 1.0, offset: float = 0.0):
        self.series = series
        self.scale = check_positive("scale", scale)
        self.offset = check_finite("offset", offset, "rad")
        self.period = float(series.period)
        self.mean = float(series.mean) * self.scale
        self.n_harmonics = int(series.n_harmonics)

    def evaluate(self, theta: Any, phase: float = 0.0) -> np.ndarray:
        """k [N/m] at ``theta + phase`` (numpy)."""
        return self.scale * np.asarray(self.series.evaluate(np.asarray(theta, dtype=float)
                                                            + self.offset, phase))

    def casadi(self, theta: Any, phase: Any = 0.0) -> Any:
        """Smooth CasADi expression of k(theta + phase) [N/m]."""
        import casadi as ca

        x = 2.0 * math.pi / self.period * (theta + phase + self.offset)
        c1, s1 = ca.cos(x), ca.sin(x)
        cn, sn = c1, s1
        expr: Any = float(self.series.mean)
        for i in range(self.n_harmonics):
            if i > 0:
                cn, sn = cn * c1 - sn * s1, sn * c1 + cn * s1
            expr = expr + float(self.series.cos[i]) * cn + float(self.series.sin[i]) * sn
        return self.scale * expr

    def key(self) -> dict[str, Any]:
        """Cache-key description."""
        return {"fourier": self.n_harmonics, "scale": self.scale, "offset": self.offset,
                "mean": self.mean}


# ================================================================== specification strings
@dataclass(frozen=True)
class StiffnessSpec:
    """The controller's knowledge of the stiffness: harmonics (None = full), scale, phase error."""

    harmonics: int | None = None
    scale: float = 1.0
    phase: float = 0.0

    @property
    def label(self) -> str:
        """Short text: 'full', 'harmonics:5,scale:0.95', ..."""
        parts = [] if self.harmonics is None else [f"harmonics:{self.harmonics}"]
        if self.scale != 1.0:
            parts.append(f"scale:{self.scale:g}")
        if self.phase != 0.0:
            parts.append(f"phase:{self.phase:g}")
        return ",".join(parts) or "full"


def parse_stiffness_spec(spec: str | StiffnessSpec | None) -> StiffnessSpec:
    """Parse ``"full"``, ``"harmonics:5"``, ``"scale:0.95"``, ``"phase:0.01"`` or a comma list."""
    if spec is None:
        return StiffnessSpec()
    if isinstance(spec, StiffnessSpec):
        return spec
    if not isinstance(spec, str):
        raise InputError(f"'controller_stiffness' must be a string like 'full', 'harmonics:5', "
                         f"'scale:0.95' or 'phase:0.01' (got {spec!r})")
    harmonics, scale, phase = None, 1.0, 0.0
    for part in (p.strip() for p in spec.split(",") if p.strip()):
        name, _, value = part.partition(":")
        name = name.strip().lower()
        if name == "full" and not value:
            continue
        if not value:
            raise InputError(f"'controller_stiffness' item {part!r} needs a value, e.g. 'harmonics:5'")
        if name in ("harmonics", "h"):
            # 0 harmonics would be the mean alone; 'full' is the exact curve (config: harmonics = 0)
            harmonics = check_int("controller_stiffness harmonics", value, minimum=1, maximum=500)
        elif name in ("scale", "s"):
            scale = check_positive("controller_stiffness scale", value)
        elif name in ("phase", "p"):
            try:
                phase = check_finite("controller_stiffness phase", float(value), "rad")  # bare: rad
            except ValueError:
                from gearctl.units import parse_quantity

                phase = parse_quantity(value, "angle", "controller_stiffness phase")
        else:
            raise InputError(f"'controller_stiffness' item must be full, harmonics:N, scale:F or "
                             f"phase:PHI (got {part!r})")
    return StiffnessSpec(harmonics, scale, phase)


def stiffness_model(stiffness: Any, spec: StiffnessSpec, needs_derivative: bool) -> Any:
    """The CasADi-ready stiffness object a controller uses under ``spec``."""
    if not hasattr(stiffness, "fourier") and not hasattr(stiffness, "cos") and hasattr(stiffness, "casadi"):
        if spec != StiffnessSpec():
            raise InputError(f"controller stiffness {spec.label!r} needs a MeshStiffness or a "
                             f"FourierSeries (got {type(stiffness).__name__})")
        return stiffness  # any object with casadi(theta, phase) and mean, used as it is
    if hasattr(stiffness, "truncated") and hasattr(stiffness, "cos"):  # a FourierSeries
        n = stiffness.n_harmonics if spec.harmonics is None else min(spec.harmonics, stiffness.n_harmonics)
        return RecurrenceFourier(stiffness.truncated(n), spec.scale, spec.phase)
    if spec.harmonics is None:
        return PiecewiseStiffness(stiffness, spec.scale, spec.phase)
    return RecurrenceFourier(stiffness.fourier(spec.harmonics), spec.scale, spec.phase)


# ================================================================== gains
def gain_count(law: str) -> int:
    """Number of error-dynamics gains law ``law`` takes (2 for 'baseline' and 'pinion', 4 for 'gear').

    Parameters
    ----------
    law : str
        'baseline', 'pinion' or 'gear'.

    Returns
    -------
    int
        The order of the law's error dynamics: its relative degree r, plus one for the gear law's
        integral action (r = 3 -> 4). A 3-gain design is also accepted for the gear law
        (:func:`law_gains` augments it).
    """
    check_in("controller", law, CONTROLLERS)
    return GAIN_COUNTS[law]


def default_gains(law: str, kp: float = 40.0, ki: float = 4.0) -> tuple[float, ...]:
    """Default error-dynamics gains [K0, ..., K_{n-1}] of law ``law`` (n = :func:`gain_count`).

    'baseline' and 'pinion': (Ki, Kp), a(s) = s^2 + Kp s + Ki. 'gear': the roots of
    s^2 + Kp s + Ki plus :data:`GEAR_THIRD_POLE` and :data:`GEAR_INTEGRAL_POLE`, placed with
    :func:`gearctl.design.pi.gains_from_poles` (for Kp = 40, Ki = 4: poles -0.1003, -39.9, -400,
    -400 rad/s).

    Parameters
    ----------
    law : str
        'baseline', 'pinion' or 'gear'.
    kp : float
        Kp of the thesis' error dynamics [1/s] (> 0).
    ki : float
        Ki [1/s^2] (> 0).

    Returns
    -------
    tuple of float
        Gains in ascending order (K0 first).
    """
    from gearctl.design.pi import ErrorDynamics, gains_from_poles

    check_in("controller", law, CONTROLLERS)
    kp = check_positive("kp", kp, "1/s")
    ki = check_positive("ki", ki, "1/s^2")
    roots = ErrorDynamics((ki, kp)).poles()
    fastest = float(np.max(np.abs(roots)))
    if not fastest <= MAX_POLE_MAGNITUDE:
        raise InputError(f"'kp' = {kp!r} 1/s with 'ki' = {ki!r} 1/s^2 puts an error-dynamics pole "
                         f"at {fastest:.3g} rad/s; the poles must stay within "
                         f"{MAX_POLE_MAGNITUDE:g} rad/s")
    if law != "gear":
        return (ki, kp)
    return law_gains(law, gains_from_poles([*roots.tolist(), GEAR_THIRD_POLE, GEAR_INTEGRAL_POLE]))


def law_gains(law: str, gains: Any) -> tuple[float, ...]:
    """Validated gains of law ``law``: :func:`gain_count` entries (a 3-gain gear design augmented).

    Parameters
    ----------
    law : str
        'baseline', 'pinion' or 'gear'.
    gains : sequence of float
        [K0, ..., K_{n-1}]; for the gear law also a 3-gain design (K0, K1, K2) of its r = 3 error
        dynamics, which is multiplied by (s - :data:`GEAR_INTEGRAL_POLE`).

    Returns
    -------
    tuple of float
        The gains the law uses (ascending).

    Raises
    ------
    InputError
        Wrong number of gains, non-finite gains, error dynamics that are not asymptotically stable
        or have a pole faster than :data:`MAX_POLE_MAGNITUDE`.
    """
    from gearctl._validate import check_finite_array
    from gearctl.design.pi import ErrorDynamics, augment_gains

    n = gain_count(law)
    g = tuple(float(v) for v in check_finite_array("gains", gains, ndim=1))
    if law == "gear" and len(g) == n - 1:
        g = augment_gains(g, GEAR_INTEGRAL_POLE)
    if len(g) != n:
        alt = " (or 3: an r = 3 design, augmented with the integrator's pole)" if law == "gear" else ""
        raise InputError(f"'gains' of the {law} law must have {n} entries [K0..K{n - 1}]{alt} "
                         f"(got {len(g)})")
    ed = ErrorDynamics(g)
    poles = ed.poles()
    if not ed.is_stable:
        raise InputError(f"'gains' {list(g)} of the {law} law give {ed.stability} error dynamics "
                         f"(poles {', '.join(f'{p:.4g}' for p in poles)} rad/s); every pole "
                         "needs a negative real part")
    fastest = float(np.max(np.abs(poles)))
    if not fastest <= MAX_POLE_MAGNITUDE:
        raise InputError(f"'gains' {list(g)} of the {law} law put an error-dynamics pole at "
                         f"{fastest:.3g} rad/s; the poles must stay within "
                         f"{MAX_POLE_MAGNITUDE:g} rad/s")
    return g


# ================================================================== controllers
def baseline_controller(pair: Any, gains: tuple[float, float] = (4.0, 40.0)) -> Controller:
    """Rigid-body PI speed servo (module docstring); law ``(x, yd, gains, p=[T2]) -> T1``."""
    import casadi as ca

    from gearctl.models._common import spur_section

    pair = spur_section(pair)  # a helical pair's transverse section (same inertias)
    J1 = pair.pinion.polar_moment_of_inertia
    J2 = pair.gear.polar_moment_of_inertia
    i = pair.gear_ratio
    J = J1 + J2 / i**2
    x = ca.SX.sym("x", 4)
    yd = ca.SX.sym("yd", 3)
    K = ca.SX.sym("K", 2)
    p = ca.SX.sym("p", 1)
    e, de = yd[0] - x[0], yd[1] - x[2]
    u = J * (yd[2] + K[1] * de + K[0] * e) + p[0] / i
    law = ca.Function("baseline_law", [x, yd, K, p], [u], ["x", "yd", "gains", "p"], ["u"])
    gains = tuple(float(g) for g in gains)
    return Controller("baseline", law, "pinion", 2, gains, np.array([20.0]), 0, None,
                      {"kind": "baseline", "J_rigid": J, "gains": list(gains)})


def make_controller(kind: str, pair: Any, stiffness: Any = None, spec: str | StiffnessSpec | None = "full",
                    gains: tuple[float, ...] | None = None, damping: float | None = None,
                    damping_ratio: float = 0.07, model_dof: str = "2dof") -> Controller:
    """Build controller ``kind`` ('baseline', 'pinion', 'gear') with its own stiffness model.

    Parameters
    ----------
    kind : str
        Controller name.
    pair : GearPair
        The pair the controller believes it drives (radii and inertias).
    stiffness : MeshStiffness
        The stiffness curve the controller knows (before ``spec`` is applied).
    spec : str or StiffnessSpec
        Controller's stiffness knowledge (module docstring).
    gains : tuple of float, optional
        [K0, ..., K_{n-1}], n = :func:`gain_count` (default :func:`default_gains`; a 3-gain
        design of the gear law is augmented, :func:`law_gains`).
    damping, damping_ratio : float
        Mesh damping of the controller's model [N*s/m] (or the ratio of its mean-stiffness mode).
    model_dof : str
        The controller's model: '2dof' (the thesis' law, measuring theta1, theta2 and their
        speeds) or '6dof' (derived on pair6dof, measuring all 12 states of a 6-DOF plant).
    """
    check_in("controller", kind, CONTROLLERS)
    if kind == "baseline":
        return baseline_controller(pair, law_gains(kind, gains) if gains is not None else default_gains(kind))
    if stiffness is None:
        raise InputError(f"controller {kind!r} needs a stiffness model (a MeshStiffness)")
    sp = parse_stiffness_spec(spec)
    output = kind
    model = stiffness_model(stiffness, sp, needs_derivative=(kind == "gear"))
    check_in("model_dof", model_dof, ("2dof", "6dof"))
    if model_dof == "6dof":
        from gearctl.models import pair6dof as build
    else:
        from gearctl.models import pair2dof as build

    system = build(pair, model, damping=damping, damping_ratio=damping_ratio, output=output)
    nf = system.normal_form()
    r = int(nf.relative_degree) if np.isscalar(nf.relative_degree) else int(np.sum(nf.relative_degree))
    g = law_gains(kind, gains) if gains is not None else default_gains(kind)
    integral = kind == "gear"
    if integral and r != 3:
        raise InputError(f"the gear law needs a damped mesh model: theta2 has relative degree {r} "
                         "here (3 with damping; the input reaches theta2^(3) only through the mesh "
                         "damper), give a damping ratio > 0")
    if len(g) != r + integral:
        raise InputError(f"'gains' of the {kind} law on this model (relative degree r = {r}"
                         f"{', plus its integrator' if integral else ''}) must have {r + integral} "
                         f"entries (got {len(g)})")
    names = list(system.param_names)
    load_index = _load_index(names)
    p_values = np.asarray(system.param_values, dtype=float)
    key = {"kind": kind, "spec": sp.label,
           "stiffness": model.key() if hasattr(model, "key") else repr(model), "gains": list(g),
           "damping": damping, "damping_ratio": damping_ratio, "model_dof": model_dof,
           "integral_action": integral}
    if not integral:
        return Controller(kind, nf.tracking_law, output, r, g, p_values, load_index, system.dynamics,
                          key, full_state=(model_dof == "6dof"))
    law, state_rhs = integral_tracking_law(nf, p_values)
    return Controller(kind, law, output, r, g, p_values, load_index, system.dynamics, key,
                      full_state=(model_dof == "6dof"), n_states=1, state_rhs=state_rhs)


def integral_tracking_law(nf: Any, p_values: np.ndarray) -> tuple[Any, Any]:
    """The tracking law of ``nf`` with integral action, and the integrator's right-hand side.

    With z = int (y_d - y) dt the law sets v = y_d^(r) + sum_{i<r} K_{i+1} (y_d^(i) - y^(i))
    + K_0 z: the existing ``nf.tracking_law`` with gains (K_1..K_r) and y_d^(r) + K_0 z in place
    of y_d^(r), so the error dynamics have the characteristic polynomial
    s^(r+1) + K_r s^r + ... + K_1 s + K_0 (module docstring).

    Parameters
    ----------
    nf : NormalForm
        Normal form of the controller's model (one output, relative degree r).
    p_values : ndarray
        The model's parameter values (the output y = h(x) is evaluated with them).

    Returns
    -------
    law : casadi.Function
        ``(x, yd, gains, p, z) -> u``; ``yd`` = [y_d, ..., y_d^(r)], ``gains`` = [K_0..K_r].
    state_rhs : casadi.Function
        ``(x, yd, z) -> z' = y_d - y``.
    """
    import casadi as ca

    r = int(nf.relative_degree)
    n = int(nf.system.n)
    x = ca.SX.sym("x", n)
    yd = ca.SX.sym("yd", r + 1)
    K = ca.SX.sym("K", r + 1)
    p = ca.SX.sym("p", int(nf.system.n_p))
    z = ca.SX.sym("z", 1)
    yd_aug = ca.vertcat(yd[:r], yd[r] + K[0] * z)
    u = nf.tracking_law(x, yd_aug, K[1:], p)
    law = ca.Function("integral_tracking_law", [x, yd, K, p, z], [u],
                      ["x", "yd", "gains", "p", "z"], ["u"])
    y = nf.output_derivatives(x, ca.DM(np.asarray(p_values, dtype=float)))[0]
    state_rhs = ca.Function("tracking_error_integral", [x, yd, z], [yd[0] - y],
                            ["x", "yd", "z"], ["z_dot"])
    return law, state_rhs


def _load_index(names: list[str]) -> int:
    for cand in ("T2", "T_2", "load", "T2_load"):
        if cand in names:
            return names.index(cand)
    raise InputError(f"the model has no load-torque parameter named 'T2' (parameters: {names})")


def registry_law(pair: Any, stiffness: Any = None, *, kind: str, **kwargs: Any) -> Controller:
    """Factory of :data:`gearctl.registry.LAWS` entries: :func:`make_controller` of ``kind``."""
    return make_controller(kind, pair, stiffness, **kwargs)
