"""Pieces shared by the gear-pair models: stiffness input, damping, parameters, operating point."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gearctl._validate import check_finite, check_in, check_int, check_positive, check_range
from gearctl.errors import InputError

OUTPUTS = ("pinion", "gear", "mesh-deflection")
#: Mean mesh stiffness a model accepts [N/m]: real spur-gear meshes (steel to polymer, small to
#: wide) lie within 1e6-1e11 N/m; outside this range a value is a unit slip or a typo.
MESH_STIFFNESS_RANGE = (1e3, 1e13)
#: Largest static mesh deflection, T2/(rb2 k_mean), in modules [-]: the models are linear
#: elastic teeth, whose real deflections are microns (1e-3 module); a tenth of a module is far
#: beyond them (the load is then a typo).
MAX_DEFLECTION_MODULES = 0.1
#: Largest pinion speed of an operating point [rad/s] (~955,000 rpm).
MAX_PINION_SPEED = 1e5


@dataclass(frozen=True)
class PairConstants:
    """Numbers of a gear pair model (SI)."""

    r1: float  # pinion base radius [m]
    r2: float  # gear base radius [m]
    J1: float  # pinion polar moment of inertia [kg*m^2]
    J2: float  # gear polar moment of inertia [kg*m^2]
    k_mean: float  # mean mesh stiffness [N/m]
    c_m: float  # mesh damping [N*s/m]
    period: float  # mesh period in pinion angle [rad]

    @property
    def equivalent_mass(self) -> float:
        """m_e = J1 J2 / (J1 rb2^2 + J2 rb1^2) [kg] of the mesh mode."""
        return self.J1 * self.J2 / (self.J1 * self.r2**2 + self.J2 * self.r1**2)


def stiffness_expression(stiffness: Any, theta: ca.SX, phase: ca.SX, n_harmonics: int,
                         period: float) -> tuple[ca.SX, float, str]:
    """The mesh stiffness k(theta1, phi1) [N/m] as SX, its mean [N/m] and a description.

    Accepts a ``MeshStiffness`` (its ``fourier(n_harmonics)``), a ``FourierSeries``-like object
    with ``.casadi(theta, phase)`` and ``.mean``, a positive float (constant stiffness) or a
    callable SX -> SX (its mean is sampled over one mesh period).
    """
    if hasattr(stiffness, "fourier") and callable(stiffness.fourier):
        n = check_int("n_harmonics", n_harmonics, minimum=0, maximum=500)
        series = stiffness.fourier(n)
        return (ca.SX(series.casadi(theta, phase)), float(series.mean),
                f"{getattr(stiffness, 'model', 'mesh')} stiffness, {n} harmonics")
    if hasattr(stiffness, "casadi") and callable(stiffness.casadi):
        mean = check_range("stiffness.mean", getattr(stiffness, "mean", float("nan")),
                           *MESH_STIFFNESS_RANGE, "N/m")
        return ca.SX(stiffness.casadi(theta, phase)), mean, "Fourier series stiffness"
    if isinstance(stiffness, (int, float, np.floating, np.integer)) and not isinstance(stiffness, bool):
        k = check_range("stiffness", stiffness, *MESH_STIFFNESS_RANGE, "N/m")
        return ca.SX(k), k, f"constant stiffness {k:.4g} N/m"
    if callable(stiffness):
        t = ca.SX.sym("t")
        try:
            expr = ca.SX(stiffness(theta + phase))
            fun = ca.Function("k", [t], [ca.SX(stiffness(t))])
        except Exception as exc:
            raise InputError(f"'stiffness' callable must map a casadi.SX angle to an SX stiffness "
                             f"[N/m] ({exc})") from None
        grid = np.linspace(0.0, period, 256, endpoint=False)
        vals = np.array(fun.map(grid.size)(grid[None, :]), dtype=float).reshape(-1)
        if not np.all(np.isfinite(vals)) or np.any(vals <= 0):
            raise InputError("'stiffness' callable must return finite, positive stiffness [N/m] over a "
                             "mesh period")
        mean = check_range("stiffness (mean of the callable)", float(vals.mean()),
                           *MESH_STIFFNESS_RANGE, "N/m")
        return expr, mean, "user stiffness function"
    raise InputError(f"'stiffness' must be a MeshStiffness, a FourierSeries, a float [N/m] or a "
                     f"callable SX -> SX (got {type(stiffness).__name__})")


def mesh_damping(damping: float | None, damping_ratio: float, k_mean: float, m_e: float) -> float:
    """c_m given [N*s/m], or c_m = 2 zeta sqrt(k_mean m_e) (mesh mode of the mean stiffness).

    ``damping_ratio`` must be in [0, 1) (0: an undamped mesh; a critically damped or overdamped
    mesh, zeta >= 1, is no gear mesh -- measured ratios are 0.02-0.2), and a given ``damping``
    below the critical value 2 sqrt(k_mean m_e).
    """
    c_crit = 2.0 * math.sqrt(k_mean * m_e)
    if damping is not None:
        c = check_positive("damping", damping, "N*s/m", allow_zero=True)
        if c >= c_crit:
            raise InputError(f"'damping' = {c!r} N*s/m must be below the critical damping "
                             f"{c_crit:.4g} N*s/m of the mesh mode (a damping ratio < 1)")
        return c
    zeta = check_range("damping_ratio", damping_ratio, 0.0, 1.0, high_inclusive=False)
    return zeta * c_crit


def check_load(name: str, load: float, r2: float, k_mean: float, module: float) -> float:
    """``load`` [N*m] if its static deflection T2/(r2 k_mean) is at most
    :data:`MAX_DEFLECTION_MODULES` modules, else InputError naming the largest load."""
    T2 = check_finite(name, load, "N*m")
    limit = MAX_DEFLECTION_MODULES * module * r2 * k_mean
    if abs(T2) > limit:
        raise InputError(f"'{name}' = {T2!r} N*m would deflect the mesh by "
                         f"{abs(T2) / (r2 * k_mean):.3g} m, more than {MAX_DEFLECTION_MODULES:g} "
                         f"module ({MAX_DEFLECTION_MODULES * module:.3g} m) -- far beyond the "
                         f"linear elastic teeth of the model; |'{name}'| <= {limit:.4g} N*m here")
    return T2


def check_output(output: str) -> str:
    return check_in("output", output, OUTPUTS)


def load_default(load: Any) -> float:
    """``load="parameter"`` -> default T2 = 20 N*m in p; a number -> that default T2 [N*m]."""
    if isinstance(load, str):
        check_in("load", load, ("parameter",))
        return 20.0
    return check_finite("load", load, "N*m")


def numeric_stiffness(system: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """k_m(theta1) [N/m] of a built model at parameters p (vectorised over theta1)."""
    fun = system.metadata["stiffness_function"]

    def k(theta1: Any, p: Any = None) -> np.ndarray:
        th = np.atleast_1d(np.asarray(theta1, dtype=float))
        pv = system.param_vector(p)
        return np.array(fun.map(th.size)(th[None, :], pv), dtype=float).reshape(th.shape)

    return k


def spur_section(pair: Any) -> Any:
    """The spur pair a torsional model uses: a :class:`~gearctl.geometry.GearPair` as it is, the
    transverse section (:attr:`HelicalPair.transverse <gearctl.geometry.HelicalPair.transverse>`)
    of a helical pair.

    The transverse section carries everything the torsional equations need: the transverse base
    radii r_b1, r_b2 [m], the mesh period 2 pi / z1 [rad], and the masses and polar moments of
    inertia, which equal the helical gears' (a helical gear is the transverse section swept along
    the face width with a twist, so its volume and its mass distribution about the axis are the
    section's times b).
    """
    from gearctl.geometry import HelicalPair

    return pair.transverse if isinstance(pair, HelicalPair) else pair


def helix(pair: Any) -> tuple[bool, float, float]:
    """``(helical, beta_b, hand)`` of a pair: whether it is a HelicalPair, its base helix angle
    beta_b [rad] (0 for a spur pair) and the hand sign of the pinion (+1 right or spur, -1 left)."""
    from gearctl.geometry import HelicalPair

    if not isinstance(pair, HelicalPair):
        return False, 0.0, 1.0
    return True, float(pair.base_helix_angle), (-1.0 if pair.pinion.helix_angle < 0 else 1.0)
