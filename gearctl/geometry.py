"""Spur-gear geometry (thesis chapter 3): gears, pairs, the path of contact and the mesh cycle.

All lengths are in metres and all angles in radians. The involute construction follows thesis
Eqs. (3.2)-(3.4); standard relations (ISO 21771, ISO 53 basic rack) fill in what the thesis'
SolidWorks equations (Figure 3.4) leave implicit, in particular profile shift and the form circle.

Conventions
-----------
* Positions along the line of action are measured from N1, the point where the line of action
  touches the pinion's base circle, towards N2 (the gear's tangent point). A contact point at
  distance ``s`` from N1 has pinion roll angle ``s / rb1`` and gear roll angle ``(N1N2 - s) / rb2``.
* The mesh period is one pinion tooth, ``2*pi/z1``. Pinion angle 0 of the mesh cycle is the
  instant a new tooth pair enters contact at A (start of the active path, on the gear's tip
  circle): double contact then lasts ``(eps_alpha - 1)`` of the period, single contact the rest.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gearctl._validate import check_finite, check_int, check_positive, check_range
from gearctl.errors import InputError
from gearctl.materials import STEEL, Material

if TYPE_CHECKING:
    from gearctl.outline import Outline

__all__ = [
    "GearPair",
    "HelicalGear",
    "HelicalPair",
    "MeshCycle",
    "SpurGear",
    "inverse_involute",
    "involute",
]


#: Plausible module range [m]: micro gears (0.05 mm) to heavy mill gearing (100 mm).
MODULE_RANGE = (0.05e-3, 0.1)
#: Largest tooth count accepted (the config schema's cap, gearctl/config.py ``teeth``): beyond it
#: outlines, FE meshes and mass properties would take minutes for no real design.
MAX_TEETH = 1000
#: Plausible face width / module range [-] (ISO practice is ~6-20; wider bounds catch unit slips).
FACE_WIDTH_RATIO = (0.05, 200.0)


def involute(angle: float | np.ndarray) -> float | np.ndarray:
    """Involute function inv(a) = tan(a) - a [rad]."""
    return np.tan(angle) - angle


def inverse_involute(value: float, tol: float = 1e-15) -> float:
    """Return the angle a in [0, pi/2) with inv(a) = ``value`` [rad] (Newton iteration)."""
    value = check_positive("involute value", value, "rad", allow_zero=True)
    if value == 0.0:
        return 0.0
    # Cheng's starting value, then Newton on tan(a) - a - value = 0 (derivative tan^2 a)
    a = (3.0 * value) ** (1.0 / 3.0) if value < 1 else math.atan(value)
    for _ in range(60):
        t = math.tan(a)
        step = (t - a - value) / (t * t)
        a -= step
        if abs(step) < tol:
            break
    return a


def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


@dataclass(frozen=True)
class SpurGear:
    """An external involute spur gear cut by a standard rack.

    Parameters
    ----------
    module : float
        Module m [m].
    teeth : int
        Number of teeth z [-].
    face_width : float
        Face width B [m].
    pressure_angle : float
        Pressure angle phi of the basic rack [rad], in (0, 45) deg. Default 20 deg.
    addendum_coefficient : float
        Addendum h_a / m [-]. Default 1.0.
    dedendum_coefficient : float
        Dedendum h_f / m [-]. Default 1.25.
    profile_shift : float
        Profile shift coefficient x [-]. Default 0.
    bore_diameter : float
        Diameter of the shaft bore [m]; 0 for a solid disc. Default 0.
    support_diameter : float, optional
        Diameter of the circle where the gear body is held by its shaft or hub [m], in
        [bore_diameter, root diameter). Default None: the shaft fills the bore (support = bore);
        a solid gear (bore 0) then has no stated support. Used by the fillet-foundation model
        (Sainsot's r_int, :mod:`gearctl.stiffness.foundation`) and as the held circle of the FE
        model; a hub stiffer than the web (e.g. a keyed hub or a shaft shoulder) is a larger
        support than the bore.
    material : Material
        Elastic material. Default :data:`gearctl.materials.STEEL`.
    root_fillet_coefficient : float
        Tip radius of the generating rack rho_fP / m [-] (ISO 53 profile A: 0.38). It fixes the
        root fillet (a trochoid) and the form circle where the involute starts. Values above the
        full round that fits the rack's tip (:attr:`max_root_fillet_coefficient`, 0.318 at
        25 deg) are capped to it (:attr:`effective_root_fillet_coefficient`).
    allow_undercut : bool
        Accept a tooth count below the undercut limit for the given profile shift.
    name : str
        Label used in reports.
    """

    module: float
    teeth: int
    face_width: float
    pressure_angle: float = math.radians(20.0)
    addendum_coefficient: float = 1.0
    dedendum_coefficient: float = 1.25
    profile_shift: float = 0.0
    bore_diameter: float = 0.0
    material: Material = STEEL
    root_fillet_coefficient: float = 0.38
    allow_undercut: bool = False
    name: str = "gear"
    support_diameter: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "module", check_positive("module", self.module, "m"))
        if not MODULE_RANGE[0] <= self.module <= MODULE_RANGE[1]:
            raise InputError(
                f"'module' must be in [{MODULE_RANGE[0] * 1e3:g}, {MODULE_RANGE[1] * 1e3:g}] mm (got "
                f"{self.module * 1e3:.6g} mm; on the command line and in config files a bare "
                f"number is in mm)"
            )
        set_(self, "teeth", check_int("teeth", self.teeth, minimum=4, maximum=MAX_TEETH))
        set_(self, "face_width", check_positive("face_width", self.face_width, "m"))
        low, high = (f * self.module for f in FACE_WIDTH_RATIO)
        if not low <= self.face_width <= high:
            raise InputError(
                f"'face_width' must be in [{FACE_WIDTH_RATIO[0]:g}, {FACE_WIDTH_RATIO[1]:g}] x module "
                f"= [{low * 1e3:.4g}, {high * 1e3:.4g}] mm (got {self.face_width * 1e3:.6g} mm; on the "
                f"command line and in config files a bare number is in mm)"
            )
        phi = check_finite("pressure_angle", self.pressure_angle, "rad")
        if not (0.0 < phi < math.radians(45.0)):
            raise InputError(
                f"'pressure_angle' must be in (0, 45) deg (got {math.degrees(phi):.6g} deg)"
            )
        set_(self, "pressure_angle", phi)
        set_(self, "addendum_coefficient",
             check_range("addendum_coefficient", self.addendum_coefficient, 0.0, 2.0, "",
                         low_inclusive=False))
        set_(self, "dedendum_coefficient",
             check_range("dedendum_coefficient", self.dedendum_coefficient, 0.0, 2.5, "",
                         low_inclusive=False))
        set_(self, "profile_shift", check_range("profile_shift", self.profile_shift, -1.0, 1.5))
        set_(self, "bore_diameter",
             check_positive("bore_diameter", self.bore_diameter, "m", allow_zero=True))
        if self.support_diameter is not None:
            set_(self, "support_diameter",
                 check_positive("support_diameter", self.support_diameter, "m"))
        set_(self, "root_fillet_coefficient",
             check_range("root_fillet_coefficient", self.root_fillet_coefficient, 0.0, 0.6))
        h_max = math.pi / (4.0 * math.tan(phi))
        if self.dedendum_coefficient >= h_max:
            raise InputError(
                f"'dedendum_coefficient' must be < pi / (4 tan phi) = {h_max:.4g} at pressure angle "
                f"{math.degrees(phi):g} deg (got {self.dedendum_coefficient:g}): the generating "
                f"rack's tooth would be pointed"
            )
        if not isinstance(self.material, Material):
            raise InputError(f"'material' must be a gearctl Material (got {self.material!r})")
        self._check_design()

    # -- validation -----------------------------------------------------------------------
    def _check_design(self) -> None:
        m, z, x = self.module, self.teeth, self.profile_shift
        if self.root_radius <= 0:
            raise InputError(
                f"'teeth' = {z} with dedendum {self.dedendum_coefficient:g}m and shift {x:g} "
                f"gives a root radius <= 0 ({self.root_radius:g} m)"
            )
        if self.bore_diameter / 2.0 >= self.root_radius:
            raise InputError(
                f"'bore_diameter' must be < root diameter {2 * self.root_radius * 1e3:.6g} mm "
                f"(got {self.bore_diameter * 1e3:.6g} mm): no rim left"
            )
        if self.support_diameter is not None:
            d_s, d_b, d_f = self.support_diameter, self.bore_diameter, 2.0 * self.root_radius
            if not d_b <= d_s < d_f:
                raise InputError(
                    f"'support_diameter' must be in [bore {d_b * 1e3:.6g} mm, root diameter "
                    f"{d_f * 1e3:.6g} mm) (got {d_s * 1e3:.6g} mm; on the command line a bare "
                    f"number is in mm)"
                )
        z_min = self.undercut_limit_teeth
        if z < z_min and not self.allow_undercut:
            x_min = self._rack_straight_depth - z * math.sin(self.pressure_angle) ** 2 / 2.0
            raise InputError(
                f"'teeth' = {z} is below the undercut limit {z_min:.4g} for profile shift "
                f"x = {x:g} (pressure angle {math.degrees(self.pressure_angle):g} deg): use "
                f"profile_shift >= {x_min:.4g} or pass allow_undercut=True"
            )
        s_tip = self.tip_tooth_thickness
        if s_tip <= 0:
            raise InputError(
                f"teeth are pointed: tooth thickness at the tip circle is {s_tip * 1e3:.4g} mm "
                f"(module {m * 1e3:g} mm, teeth {z}, profile shift {x:g}); reduce "
                f"'profile_shift' or 'addendum_coefficient'"
            )
        if self.form_radius >= self.tip_radius:
            raise InputError(
                f"no involute flank: the form radius {self.form_radius * 1e3:.6g} mm (where the "
                f"root fillet ends) is >= the tip radius {self.tip_radius * 1e3:.6g} mm; increase "
                f"'addendum_coefficient' or reduce 'dedendum_coefficient'"
            )

    # -- basic circles --------------------------------------------------------------------
    @property
    def pitch_radius(self) -> float:
        """Reference (pitch) radius r = m z / 2 [m]."""
        return self.module * self.teeth / 2.0

    @property
    def pitch_diameter(self) -> float:
        """Reference (pitch) diameter d = m z [m]."""
        return self.module * self.teeth

    @property
    def base_radius(self) -> float:
        """Base radius r_b = r cos(phi) [m] (thesis Eq. 3.2)."""
        return self.pitch_radius * math.cos(self.pressure_angle)

    @property
    def tip_radius(self) -> float:
        """Tip (addendum) radius r_a = r + m (h_a + x) [m]."""
        return self.pitch_radius + self.module * (self.addendum_coefficient + self.profile_shift)

    @property
    def root_radius(self) -> float:
        """Root (dedendum) radius r_f = r - m (h_f - x) [m]."""
        return self.pitch_radius - self.module * (self.dedendum_coefficient - self.profile_shift)

    @property
    def bore_radius(self) -> float:
        """Bore radius [m]."""
        return self.bore_diameter / 2.0

    @property
    def support_radius(self) -> float | None:
        """Radius where the body is held [m]: the stated support, else the bore; None for a
        solid gear without a stated support."""
        if self.support_diameter is not None:
            return self.support_diameter / 2.0
        return self.bore_radius if self.bore_radius > 0 else None

    @property
    def base_pitch(self) -> float:
        """Base pitch p_b = pi m cos(phi) [m]."""
        return math.pi * self.module * math.cos(self.pressure_angle)

    @property
    def circular_pitch(self) -> float:
        """Circular pitch at the reference circle p = pi m [m]."""
        return math.pi * self.module

    @property
    def tooth_thickness(self) -> float:
        """Arc tooth thickness at the reference circle s = m (pi/2 + 2 x tan phi) [m]."""
        return self.module * (math.pi / 2.0 + 2.0 * self.profile_shift * math.tan(self.pressure_angle))

    @property
    def half_base_tooth_angle(self) -> float:
        """Half base-tooth angle alpha2 = s / (2 r) + inv(phi) [rad].

        For zero profile shift this is the thesis' pi/(2z) + inv(phi) used by the stiffness
        integrals (Eqs. 4.13-4.17); with shift x it grows by 2 x tan(phi) / z.
        """
        return self.tooth_thickness / (2.0 * self.pitch_radius) + float(involute(self.pressure_angle))

    @property
    def max_root_fillet_coefficient(self) -> float:
        """Largest rack tip radius / m that fits the rack's tip (a full round) [-].

        (pi/4 - h_fP tan phi) cos phi / (1 - sin phi): 0.472 at 20 deg, 0.318 at 25 deg for
        h_fP = 1.25.
        """
        phi = self.pressure_angle
        return ((math.pi / 4.0 - self.dedendum_coefficient * math.tan(phi)) * math.cos(phi)
                / (1.0 - math.sin(phi)))

    @property
    def effective_root_fillet_coefficient(self) -> float:
        """Rack tip radius / m actually used: ``root_fillet_coefficient`` capped at the full
        round :attr:`max_root_fillet_coefficient` (e.g. the 0.38 default at 25 deg) [-]."""
        return min(self.root_fillet_coefficient, self.max_root_fillet_coefficient)

    @property
    def _rack_straight_depth(self) -> float:
        """Depth of the end of the rack's straight flank below its datum line, / m [-].

        h_fP - rho_fP (1 - sin phi): 1.0 for the ISO 53 rack (1.25, 0.38) at 20 deg.
        """
        phi = self.pressure_angle
        return self.dedendum_coefficient - self.effective_root_fillet_coefficient * (1.0 - math.sin(phi))

    @property
    def undercut_limit_teeth(self) -> float:
        """Smallest tooth count the rack cuts without undercut [-].

        2 (h_fP - rho_fP (1 - sin phi) - x) / sin^2(phi): the end of the cutter's straight flank
        must not pass the interference point N (for the ISO 53 rack this is the textbook
        2 (1 - x) / sin^2 phi, 17.1 teeth at 20 deg).
        """
        return 2.0 * (self._rack_straight_depth - self.profile_shift) / math.sin(self.pressure_angle) ** 2

    @property
    def is_undercut(self) -> bool:
        """True when the rack cutter undercuts the involute near the base circle."""
        return self.teeth < self.undercut_limit_teeth

    @functools.cached_property
    def form_radius(self) -> float:
        """Radius where the generated involute meets the root fillet [m].

        The straight flank of the basic rack ends ``m (h_f - x) - rho (1 - sin phi)`` below the
        rack's pitch line (in the gear's reference frame); the involute point it generates has
        roll length ``r sin(phi) - that / sin(phi)`` (clipped at the base circle).
        """
        m, phi = self.module, self.pressure_angle
        rho = self.effective_root_fillet_coefficient * m
        h_straight = m * (self.dedendum_coefficient - self.profile_shift) - rho * (1.0 - math.sin(phi))
        roll = self.pitch_radius * math.sin(phi) - h_straight / math.sin(phi)
        if roll <= 1e-12 * self.pitch_radius:
            # undercut: the trochoid fillet cuts the involute; the flank starts at the crossing
            from gearctl.outline import form_radius_exact

            return form_radius_exact(self)
        return math.hypot(self.base_radius, roll)

    def thickness_half_angle(self, radius: float | np.ndarray) -> float | np.ndarray:
        """Half the angular tooth thickness psi(r) at ``radius`` >= r_b [rad].

        psi(r) = s / (2 r_p) + inv(phi) - inv(alpha_r), cos(alpha_r) = r_b / r.
        """
        r = np.asarray(radius, dtype=float)
        if np.any(r < self.base_radius * (1 - 1e-12)):
            raise InputError(
                f"'radius' must be >= base radius {self.base_radius:g} m (got min {r.min():g} m)"
            )
        alpha_r = np.arccos(np.clip(self.base_radius / r, -1.0, 1.0))
        out = self.half_base_tooth_angle - involute(alpha_r)
        return float(out) if np.ndim(out) == 0 else out

    def tooth_thickness_at(self, radius: float | np.ndarray) -> float | np.ndarray:
        """Arc tooth thickness 2 r psi(r) at ``radius`` >= r_b [m]."""
        return 2.0 * np.asarray(radius) * self.thickness_half_angle(radius)

    @property
    def tip_tooth_thickness(self) -> float:
        """Arc tooth thickness at the tip circle [m] (<= 0 means pointed teeth)."""
        return float(self.tooth_thickness_at(self.tip_radius))

    # -- mass properties ------------------------------------------------------------------
    def _tooth_radial_integrals(self, n: int = 64) -> tuple[float, float]:
        """Return (area, polar second moment about the axis) of the z teeth per unit width.

        Approximation: between the base and tip circles the tooth follows the involute exactly;
        between the root and the base circle its flanks are taken radial (constant half angle
        alpha2) and, when the root circle lies above the base circle, the involute is extended
        down to the root. Both ignore the material of the root fillet, so they underestimate the
        real section (:attr:`_section`) by 0.3-1.2 % in area and 0.4-1.6 % in J for the built-in
        pairs (measured in tests/test_geometry.py).
        """
        x, w = _gauss_legendre(n)
        r0, rb, ra = self.root_radius, self.base_radius, self.tip_radius
        area = 0.0
        polar = 0.0
        lo = r0  # the ring pi r0^2 already holds everything below the root circle
        if rb > r0:
            # radial-flank segment root..base
            psi = self.half_base_tooth_angle
            area += psi * (rb**2 - r0**2)
            polar += psi * (rb**4 - r0**4) / 2.0
            lo = rb
        r = 0.5 * (ra - lo) * x + 0.5 * (ra + lo)
        psi = np.asarray(self.thickness_half_angle(r))
        jac = 0.5 * (ra - lo)
        area += float(np.sum(w * 2.0 * psi * r) * jac)
        polar += float(np.sum(w * 2.0 * psi * r**3) * jac)
        return self.teeth * area, self.teeth * polar

    @functools.cached_property
    def _section(self) -> tuple[float, float]:
        """(area [m^2], polar second moment [m^4]) of the real cross-section minus the bore.

        Shoelace sums over the dense polygon of the real outline (involute, trochoid fillet, root
        and tip arcs; :func:`gearctl.outline.section_properties`); the polygon's discretisation
        error is about 1e-6 relative (Richardson estimate in the tests).
        """
        from gearctl.outline import section_properties

        return section_properties(self)

    def _approximate_section(self) -> tuple[float, float]:
        """(area, polar moment) with radial flanks below the base circle (no fillet) [m^2, m^4]."""
        rb_, r0 = self.bore_radius, self.root_radius
        teeth_area, teeth_polar = self._tooth_radial_integrals()
        return (math.pi * (r0**2 - rb_**2) + teeth_area,
                math.pi * (r0**4 - rb_**4) / 2.0 + teeth_polar)

    @property
    def mass(self) -> float:
        """Mass of the gear [kg]: density x face width x real cross-section (minus bore)."""
        return self.material.density * self.face_width * self._section[0]

    @property
    def polar_moment_of_inertia(self) -> float:
        """Polar mass moment of inertia J about the gear axis [kg*m^2] (real outline, minus bore)."""
        return self.material.density * self.face_width * self._section[1]

    # -- outlines -------------------------------------------------------------------------
    def tooth_outline(self, **n: int) -> Outline:
        """Outline of tooth 0 and its body sector; see :func:`gearctl.outline.tooth_outline`."""
        from gearctl.outline import tooth_outline

        return tooth_outline(self, **n)

    def outline(self, teeth: object = None, **n: int) -> Outline:
        """Outline of the gear (or of some teeth); see :func:`gearctl.outline.gear_outline`."""
        from gearctl.outline import gear_outline

        return gear_outline(self, teeth, **n)

    # -- convenience ----------------------------------------------------------------------
    def evolve(self, **changes: object) -> SpurGear:
        """Return a validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, object]:
        """JSON-able description, SI with the unit in each key."""
        return {
            "name": self.name,
            "module_m": self.module,
            "teeth": self.teeth,
            "face_width_m": self.face_width,
            "pressure_angle_rad": self.pressure_angle,
            "profile_shift": self.profile_shift,
            "addendum_coefficient": self.addendum_coefficient,
            "dedendum_coefficient": self.dedendum_coefficient,
            "pitch_diameter_m": self.pitch_diameter,
            "base_diameter_m": 2.0 * self.base_radius,
            "root_diameter_m": 2.0 * self.root_radius,
            "tip_diameter_m": 2.0 * self.tip_radius,
            "form_diameter_m": 2.0 * self.form_radius,
            "bore_diameter_m": self.bore_diameter,
            "support_diameter_m": (None if self.support_radius is None else 2.0 * self.support_radius),
            "support_stated": self.support_diameter is not None,
            "base_pitch_m": self.base_pitch,
            "tooth_thickness_m": self.tooth_thickness,
            "tip_tooth_thickness_m": self.tip_tooth_thickness,
            "half_base_tooth_angle_rad": self.half_base_tooth_angle,
            "involute_pressure_angle_rad": float(involute(self.pressure_angle)),
            "undercut_limit_teeth": self.undercut_limit_teeth,
            "is_undercut": self.is_undercut,
            "root_fillet_coefficient": self.root_fillet_coefficient,
            "effective_root_fillet_coefficient": self.effective_root_fillet_coefficient,
            "mass_kg": self.mass,
            "polar_moment_of_inertia_kg_m2": self.polar_moment_of_inertia,
            "material": self.material.summary(),
        }


@dataclass(frozen=True)
class MeshCycle:
    """Single/double contact decomposition of one mesh period.

    Attributes
    ----------
    period : float
        Mesh period in pinion rotation, 2 pi / z1 [rad].
    contact_ratio : float
        Transverse contact ratio eps_alpha [-], in (1, 2).
    double_contact : tuple of float
        Pinion-angle interval [start, end) with two tooth pairs in contact [rad].
    single_contact : tuple of float
        Pinion-angle interval [start, end) with one tooth pair in contact [rad].
    """

    period: float
    contact_ratio: float
    double_contact: tuple[float, float]
    single_contact: tuple[float, float]

    def reduce(self, theta: float | np.ndarray) -> np.ndarray:
        """Pinion angle(s) reduced to [0, period) [rad] (floor-based, valid for negatives)."""
        t = np.asarray(theta, dtype=float)
        return t - self.period * np.floor(t / self.period)

    def pairs_in_contact(self, theta: float | np.ndarray) -> np.ndarray:
        """Number of tooth pairs in contact (1 or 2) at pinion angle(s) ``theta`` [rad]."""
        t = self.reduce(theta)
        return np.where(t < self.double_contact[1], 2, 1)

    def summary(self) -> dict[str, object]:
        """JSON-able description."""
        return {
            "mesh_period_rad": self.period,
            "contact_ratio": self.contact_ratio,
            "double_contact_rad": list(self.double_contact),
            "single_contact_rad": list(self.single_contact),
            "double_contact_fraction": (self.double_contact[1] - self.double_contact[0]) / self.period,
        }


@dataclass(frozen=True)
class GearPair:
    """An external spur gear pair: pinion (driver, 1) and gear (driven, 2).

    Parameters
    ----------
    pinion, gear : SpurGear
        The two gears; module and pressure angle must match.
    center_distance : float, optional
        Operating centre distance a [m]. Default: the zero-backlash distance for the profile
        shifts, from inv(alpha_w) = 2 tan(phi) (x1 + x2) / (z1 + z2) + inv(phi).

    Raises
    ------
    InputError
        Mismatched module or pressure angle, a centre distance the teeth cannot work at,
        involute or fillet interference, contact ratio <= 1 (no continuous drive) or >= 2
        (high-contact-ratio gearing, which gearctl's one/two-pair mesh models do not support).
    """

    pinion: SpurGear
    gear: SpurGear
    center_distance: float | None = field(default=None)

    def __post_init__(self) -> None:
        p, g = self.pinion, self.gear
        if not isinstance(p, SpurGear) or not isinstance(g, SpurGear):
            raise InputError("'pinion' and 'gear' must be SpurGear instances")
        if not math.isclose(p.module, g.module, rel_tol=1e-9):
            raise InputError(
                f"'gear.module' must equal the pinion's {p.module * 1e3:g} mm "
                f"(got {g.module * 1e3:g} mm)"
            )
        if not math.isclose(p.pressure_angle, g.pressure_angle, rel_tol=1e-9):
            raise InputError(
                f"'gear.pressure_angle' must equal the pinion's "
                f"{math.degrees(p.pressure_angle):g} deg (got {math.degrees(g.pressure_angle):g} deg)"
            )
        if self.center_distance is None:
            phi = p.pressure_angle
            inv_w = 2.0 * math.tan(phi) * (p.profile_shift + g.profile_shift) / (
                p.teeth + g.teeth) + float(involute(phi))
            alpha_w = inverse_involute(inv_w)
            a = (p.pitch_radius + g.pitch_radius) * math.cos(phi) / math.cos(alpha_w)
            object.__setattr__(self, "center_distance", a)
        else:
            a = check_positive("center_distance", self.center_distance, "m")
            object.__setattr__(self, "center_distance", a)
        a = self.center_distance
        if a <= p.base_radius + g.base_radius:
            raise InputError(
                f"'center_distance' must be > rb1 + rb2 = {(p.base_radius + g.base_radius) * 1e3:.6g}"
                f" mm (got {a * 1e3:.6g} mm)"
            )
        clearance_1 = a - p.tip_radius - g.root_radius
        clearance_2 = a - g.tip_radius - p.root_radius
        if min(clearance_1, clearance_2) <= 0:
            raise InputError(
                f"'center_distance' = {a * 1e3:.6g} mm is too small: a tip would hit the mate's "
                f"root (tip clearances {clearance_1 * 1e3:.4g} mm, {clearance_2 * 1e3:.4g} mm)"
            )
        s_a, s_e = self.path_of_contact
        n1n2 = self.line_of_action_length
        if s_a < 0:
            raise InputError(
                f"involute interference: the gear's tip reaches {-s_a * 1e3:.4g} mm past the "
                f"pinion's base-circle tangent point N1 (pinion teeth {p.teeth}, gear teeth "
                f"{g.teeth}); increase the pinion's profile shift or reduce the gear's addendum"
            )
        if s_e > n1n2:
            raise InputError(
                f"involute interference: the pinion's tip reaches {(s_e - n1n2) * 1e3:.4g} mm past "
                f"the gear's base-circle tangent point N2; reduce the pinion's addendum"
            )
        r_start_1 = math.hypot(p.base_radius, s_a)
        r_start_2 = math.hypot(g.base_radius, n1n2 - s_e)
        for gear_, r_start, label in ((p, r_start_1, "pinion"), (g, r_start_2, "gear")):
            if r_start < gear_.form_radius * (1.0 - 1e-9):
                raise InputError(
                    f"fillet interference on the {label}: contact starts at radius "
                    f"{r_start * 1e3:.6g} mm, below its form radius {gear_.form_radius * 1e3:.6g} mm "
                    f"where the involute begins"
                )
        eps = self.contact_ratio
        if eps <= 1.0:
            raise InputError(
                f"contact ratio {eps:.4f} must be > 1 for continuous drive (pinion {p.teeth}, gear "
                f"{g.teeth} teeth, addendum {p.addendum_coefficient:g}m)"
            )
        if eps >= 2.0:
            raise InputError(
                f"contact ratio {eps:.4f} >= 2 (high-contact-ratio gearing) is not supported: "
                f"gearctl's mesh-stiffness models assume one or two tooth pairs in contact"
            )

    # -- kinematics -----------------------------------------------------------------------
    @property
    def gear_ratio(self) -> float:
        """Gear ratio i = z2 / z1 [-] (pinion speed over gear speed)."""
        return self.gear.teeth / self.pinion.teeth

    @property
    def operating_pressure_angle(self) -> float:
        """Operating (working) pressure angle alpha_w = acos((rb1 + rb2) / a) [rad]."""
        return math.acos((self.pinion.base_radius + self.gear.base_radius) / self.center_distance)

    @property
    def line_of_action_length(self) -> float:
        """Distance N1N2 between the base-circle tangent points, a sin(alpha_w) [m]."""
        return self.center_distance * math.sin(self.operating_pressure_angle)

    @property
    def base_pitch(self) -> float:
        """Base pitch p_b [m] (same for both gears)."""
        return self.pinion.base_pitch

    @property
    def path_of_contact(self) -> tuple[float, float]:
        """Start A and end E of the active line of action, as distances from N1 [m].

        A is where the gear's tip circle cuts the line of action (contact begins, pinion root);
        E is where the pinion's tip circle cuts it (contact ends, pinion tip).
        """
        p, g = self.pinion, self.gear
        s_a = self.line_of_action_length - math.sqrt(g.tip_radius**2 - g.base_radius**2)
        s_e = math.sqrt(p.tip_radius**2 - p.base_radius**2)
        return s_a, s_e

    @property
    def length_of_contact(self) -> float:
        """Length of the active path of contact g_alpha = AE [m]."""
        s_a, s_e = self.path_of_contact
        return s_e - s_a

    @property
    def contact_ratio(self) -> float:
        """Transverse contact ratio eps_alpha = g_alpha / p_b [-]."""
        return self.length_of_contact / self.base_pitch

    @property
    def active_profile(self) -> dict[str, tuple[float, float]]:
        """Radii (start, end) of the active profile of each gear [m]."""
        p, g = self.pinion, self.gear
        s_a, s_e = self.path_of_contact
        n1n2 = self.line_of_action_length
        return {
            "pinion": (math.hypot(p.base_radius, s_a), p.tip_radius),
            "gear": (math.hypot(g.base_radius, n1n2 - s_e), g.tip_radius),
        }

    @property
    def mesh_period(self) -> float:
        """One mesh period in pinion rotation, 2 pi / z1 [rad]."""
        return 2.0 * math.pi / self.pinion.teeth

    @property
    def mesh_cycle(self) -> MeshCycle:
        """The single/double contact decomposition of one mesh period."""
        period = self.mesh_period
        eps = self.contact_ratio
        theta_d = (eps - 1.0) * period
        return MeshCycle(period=period, contact_ratio=eps, double_contact=(0.0, theta_d),
                         single_contact=(theta_d, period))

    def contact_positions(self, theta: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions of the (up to two) tooth pairs on the line of action.

        Parameters
        ----------
        theta : float or ndarray, shape (n,)
            Pinion angle(s) in the mesh cycle convention [rad] (any value; reduced modulo the
            period).

        Returns
        -------
        s : ndarray, shape (n, 2)
            Distance of each pair's contact point from N1 [m]. Pair 0 entered contact at A most
            recently; pair 1 is one base pitch ahead.
        active : ndarray of bool, shape (n, 2)
            Whether the pair is in contact (its point lies on the active path A..E).
        """
        t = self.mesh_cycle.reduce(np.atleast_1d(np.asarray(theta, dtype=float)))
        s_a, s_e = self.path_of_contact
        s0 = s_a + self.pinion.base_radius * t
        s = np.stack([s0, s0 + self.base_pitch], axis=-1)
        active = s <= s_e * (1.0 + 1e-12)
        return s, active

    def roll_angles(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll angles (pinion, gear) of contact points at distances ``s`` from N1 [rad].

        The roll angle of the contact point equals tan(alpha_r) of its pressure angle and, in
        the thesis' notation, alpha1 + alpha2 (Eqs. 4.13-4.14).
        """
        s_arr = np.asarray(s, dtype=float)
        return (s_arr / self.pinion.base_radius,
                (self.line_of_action_length - s_arr) / self.gear.base_radius)

    def evolve(self, **changes: object) -> GearPair:
        """Return a validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, object]:
        """JSON-able description, SI with the unit in each key."""
        s_a, s_e = self.path_of_contact
        active = self.active_profile
        return {
            "pinion": self.pinion.summary(),
            "gear": self.gear.summary(),
            "center_distance_m": self.center_distance,
            "gear_ratio": self.gear_ratio,
            "operating_pressure_angle_rad": self.operating_pressure_angle,
            "line_of_action_length_m": self.line_of_action_length,
            "path_of_contact_start_m": s_a,
            "path_of_contact_end_m": s_e,
            "length_of_contact_m": self.length_of_contact,
            "contact_ratio": self.contact_ratio,
            "base_pitch_m": self.base_pitch,
            "pinion_active_profile_m": list(active["pinion"]),
            "gear_active_profile_m": list(active["gear"]),
            "mesh_cycle": self.mesh_cycle.summary(),
        }


# -- helical gears (ISO 21771) -------------------------------------------------------------------
#: Largest helix angle accepted [rad] (45 deg; industrial helical gears use 8-30 deg).
MAX_HELIX_ANGLE = math.radians(45.0)


@dataclass(frozen=True)
class HelicalGear:
    """An external involute helical gear, described in the normal section as in ISO 21771.

    The transverse section (the plane perpendicular to the axis) is an involute spur gear with
    the transverse module m_t = m_n / cos(beta) and the transverse pressure angle
    tan(alpha_t) = tan(alpha_n) / cos(beta); :attr:`transverse` returns it as a
    :class:`SpurGear`, so every transverse quantity (radii, base pitch, contact path, outlines,
    the spur stiffness models of a thin slice) comes from the spur code.

    Parameters
    ----------
    module : float
        Normal module m_n [m] (the catalogue module of a helical gear).
    teeth : int
        Number of teeth z [-].
    face_width : float
        Face width b [m].
    helix_angle : float
        Helix angle at the reference cylinder beta [rad], signed as in ISO 21771: > 0 right
        hand, < 0 left hand; |beta| < 45 deg. 0 is a spur gear.
    pressure_angle : float
        Normal pressure angle alpha_n of the basic rack [rad]. Default 20 deg.
    addendum_coefficient, dedendum_coefficient : float
        h_aP / m_n and h_fP / m_n of the basic rack (normal section) [-]. Defaults 1.0, 1.25.
    profile_shift : float
        Normal profile shift coefficient x_n [-] (shift x_n m_n). Default 0.
    bore_diameter, support_diameter, material, root_fillet_coefficient, allow_undercut, name
        As for :class:`SpurGear`; the rack tip radius rho_fP m_n is kept in absolute size in the
        transverse section (an approximation: the true transverse fillet is the section of a
        cylinder cut obliquely).
    """

    module: float
    teeth: int
    face_width: float
    helix_angle: float
    pressure_angle: float = math.radians(20.0)
    addendum_coefficient: float = 1.0
    dedendum_coefficient: float = 1.25
    profile_shift: float = 0.0
    bore_diameter: float = 0.0
    material: Material = STEEL
    root_fillet_coefficient: float = 0.38
    allow_undercut: bool = False
    name: str = "gear"
    support_diameter: float | None = None

    def __post_init__(self) -> None:
        beta = check_finite("helix_angle", self.helix_angle, "rad")
        if not abs(beta) < MAX_HELIX_ANGLE:
            raise InputError(f"'helix_angle' must be in (-45, 45) deg (got {math.degrees(beta):.6g} "
                             f"deg; > 0 right hand, < 0 left hand)")
        object.__setattr__(self, "helix_angle", beta)
        phi = check_finite("pressure_angle", self.pressure_angle, "rad")
        if not (0.0 < phi < math.radians(45.0)):
            raise InputError(f"'pressure_angle' (normal) must be in (0, 45) deg (got "
                             f"{math.degrees(phi):.6g} deg)")
        m_n = check_positive("module", self.module, "m")
        if not MODULE_RANGE[0] <= m_n <= MODULE_RANGE[1]:
            raise InputError(
                f"'module' (normal) must be in [{MODULE_RANGE[0] * 1e3:g}, {MODULE_RANGE[1] * 1e3:g}] "
                f"mm (got {m_n * 1e3:.6g} mm; on the command line and in config files a bare number "
                f"is in mm)")
        _ = self.transverse  # validates the transverse section

    @property
    def hand(self) -> str:
        """``"right"``, ``"left"`` or ``"spur"`` (helix angle 0)."""
        return "spur" if self.helix_angle == 0 else ("right" if self.helix_angle > 0 else "left")

    @property
    def normal_module(self) -> float:
        """m_n [m]."""
        return self.module

    @property
    def normal_pressure_angle(self) -> float:
        """alpha_n [rad]."""
        return self.pressure_angle

    @property
    def transverse_module(self) -> float:
        """m_t = m_n / cos(beta) [m]."""
        return self.module / math.cos(self.helix_angle)

    @property
    def transverse_pressure_angle(self) -> float:
        """alpha_t = atan(tan(alpha_n) / cos(beta)) [rad]."""
        return math.atan(math.tan(self.pressure_angle) / math.cos(self.helix_angle))

    @property
    def base_helix_angle(self) -> float:
        """|beta_b| = atan(tan|beta| cos(alpha_t)) [rad] (unsigned)."""
        return math.atan(math.tan(abs(self.helix_angle)) * math.cos(self.transverse_pressure_angle))

    @property
    def virtual_teeth(self) -> float:
        """Virtual number of teeth z_n = z / (cos^2(beta_b) cos(beta)) [-] (ISO 6336-1)."""
        return self.teeth / (math.cos(self.base_helix_angle) ** 2 * math.cos(self.helix_angle))

    @functools.cached_property
    def transverse(self) -> SpurGear:
        """The transverse section as a :class:`SpurGear` (m_t, alpha_t; coefficients x cos(beta))."""
        c = math.cos(self.helix_angle)
        return SpurGear(module=self.transverse_module, teeth=self.teeth, face_width=self.face_width,
                        pressure_angle=self.transverse_pressure_angle,
                        addendum_coefficient=self.addendum_coefficient * c,
                        dedendum_coefficient=self.dedendum_coefficient * c,
                        profile_shift=self.profile_shift * c, bore_diameter=self.bore_diameter,
                        material=self.material,
                        root_fillet_coefficient=self.root_fillet_coefficient * c,
                        allow_undercut=self.allow_undercut, name=self.name,
                        support_diameter=self.support_diameter)

    @classmethod
    def from_spur(cls, gear: SpurGear, helix_angle: float) -> HelicalGear:
        """A helical gear whose *normal* section has ``gear``'s module, rack and shift."""
        return cls(module=gear.module, teeth=gear.teeth, face_width=gear.face_width,
                   helix_angle=helix_angle, pressure_angle=gear.pressure_angle,
                   addendum_coefficient=gear.addendum_coefficient,
                   dedendum_coefficient=gear.dedendum_coefficient, profile_shift=gear.profile_shift,
                   bore_diameter=gear.bore_diameter, material=gear.material,
                   root_fillet_coefficient=gear.root_fillet_coefficient,
                   allow_undercut=gear.allow_undercut, name=gear.name,
                   support_diameter=gear.support_diameter)

    def evolve(self, **changes: object) -> HelicalGear:
        """Return a validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, object]:
        """The transverse summary plus the normal-section and helix values (units in keys)."""
        out = self.transverse.summary()
        out.update({
            "module_m": self.module, "normal_module_m": self.module,
            "transverse_module_m": self.transverse_module,
            "pressure_angle_rad": self.pressure_angle, "normal_pressure_angle_rad": self.pressure_angle,
            "transverse_pressure_angle_rad": self.transverse_pressure_angle,
            "profile_shift": self.profile_shift, "normal_profile_shift": self.profile_shift,
            "addendum_coefficient": self.addendum_coefficient,
            "dedendum_coefficient": self.dedendum_coefficient,
            "helix_angle_rad": self.helix_angle, "hand": self.hand,
            "base_helix_angle_rad": self.base_helix_angle,
            "virtual_teeth": self.virtual_teeth,
        })
        return out


@dataclass(frozen=True)
class HelicalPair:
    """An external parallel-axis helical pair: same normal module and pressure angle, the same
    helix angle of opposite hands.

    Parameters
    ----------
    pinion, gear : HelicalGear
        The two gears.
    center_distance : float, optional
        Operating centre distance a [m] (default: zero backlash,
        inv(alpha_wt) = 2 tan(alpha_n)(x1 + x2)/(z1 + z2) + inv(alpha_t)).

    Raises
    ------
    InputError
        Mismatched normal modules, normal pressure angles, helix angles or equal hands (one
        line each), and everything :class:`GearPair` refuses in the transverse section.
    """

    pinion: HelicalGear
    gear: HelicalGear
    center_distance: float | None = field(default=None)

    def __post_init__(self) -> None:
        p, g = self.pinion, self.gear
        if not isinstance(p, HelicalGear) or not isinstance(g, HelicalGear):
            raise InputError("'pinion' and 'gear' of a HelicalPair must be HelicalGear instances")
        if not math.isclose(p.module, g.module, rel_tol=1e-9):
            raise InputError(f"mismatched modules on one mesh: the gear's normal module "
                             f"{g.module * 1e3:g} mm must equal the pinion's {p.module * 1e3:g} mm")
        if not math.isclose(p.pressure_angle, g.pressure_angle, rel_tol=1e-9):
            raise InputError(f"mismatched pressure angles on one mesh: the gear's normal pressure "
                             f"angle {math.degrees(g.pressure_angle):g} deg must equal the pinion's "
                             f"{math.degrees(p.pressure_angle):g} deg")
        if not math.isclose(abs(p.helix_angle), abs(g.helix_angle), rel_tol=1e-9, abs_tol=1e-12):
            raise InputError(f"mismatched helix angles on one mesh: |beta| of the gear "
                             f"{math.degrees(abs(g.helix_angle)):g} deg must equal the pinion's "
                             f"{math.degrees(abs(p.helix_angle)):g} deg (crossed axes are not supported)")
        if p.helix_angle != 0 and p.hand == g.hand:
            raise InputError(f"mismatched helix hands on one mesh: an external parallel-axis pair "
                             f"needs opposite hands (pinion {p.hand}, gear {g.hand}); give the gear "
                             f"helix angle {math.degrees(-p.helix_angle):g} deg")
        object.__setattr__(self, "center_distance", self.transverse.center_distance)

    @functools.cached_property
    def transverse(self) -> GearPair:
        """The transverse section as a spur :class:`GearPair` (same centre distance)."""
        return GearPair(self.pinion.transverse, self.gear.transverse,
                        center_distance=self.center_distance)

    @classmethod
    def from_spur(cls, pair: GearPair, helix_angle: float,
                  center_distance: float | None = None) -> HelicalPair:
        """Helical pair whose normal sections are ``pair``'s gears; pinion hand from the sign of
        ``helix_angle``, gear of the opposite hand."""
        return cls(HelicalGear.from_spur(pair.pinion, helix_angle),
                   HelicalGear.from_spur(pair.gear, -helix_angle), center_distance=center_distance)

    @property
    def helix_angle(self) -> float:
        """|beta| [rad]."""
        return abs(self.pinion.helix_angle)

    @property
    def base_helix_angle(self) -> float:
        """beta_b [rad]."""
        return self.pinion.base_helix_angle

    @property
    def face_width(self) -> float:
        """Common face width b = min(b1, b2) [m]."""
        return min(self.pinion.face_width, self.gear.face_width)

    @property
    def transverse_contact_ratio(self) -> float:
        """eps_alpha of the transverse section [-]."""
        return self.transverse.contact_ratio

    contact_ratio = transverse_contact_ratio

    @property
    def overlap_ratio(self) -> float:
        """eps_beta = b sin|beta| / (pi m_n) = b tan(beta_b) / p_bt [-]."""
        return self.face_width * math.sin(self.helix_angle) / (math.pi * self.pinion.module)

    @property
    def total_contact_ratio(self) -> float:
        """eps_gamma = eps_alpha + eps_beta [-]."""
        return self.transverse_contact_ratio + self.overlap_ratio

    @property
    def mesh_period(self) -> float:
        """One mesh period in pinion rotation, 2 pi / z1 [rad]."""
        return self.transverse.mesh_period

    @property
    def gear_ratio(self) -> float:
        """z2 / z1 [-]."""
        return self.transverse.gear_ratio

    def evolve(self, **changes: object) -> HelicalPair:
        """Return a validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, object]:
        """The transverse pair's summary plus the helical values (units in keys)."""
        out = self.transverse.summary()
        out.update({"pinion": self.pinion.summary(), "gear": self.gear.summary(),
                    **self.helical_summary()})
        return out

    def helical_summary(self) -> dict[str, object]:
        """The helical values alone (units in keys): helix and base helix angles, hands, normal
        and transverse module and pressure angle, contact and overlap ratios, axial pitch."""
        t = self.transverse
        return {
            "helix_angle_rad": self.helix_angle, "base_helix_angle_rad": self.base_helix_angle,
            "pinion_hand": self.pinion.hand, "gear_hand": self.gear.hand,
            "normal_module_m": self.pinion.module,
            "transverse_module_m": self.pinion.transverse_module,
            "normal_pressure_angle_rad": self.pinion.pressure_angle,
            "transverse_pressure_angle_rad": self.pinion.transverse_pressure_angle,
            "operating_transverse_pressure_angle_rad": t.operating_pressure_angle,
            "transverse_base_pitch_m": t.base_pitch,
            "transverse_contact_ratio": self.transverse_contact_ratio,
            "overlap_ratio": self.overlap_ratio,
            "total_contact_ratio": self.total_contact_ratio,
            "axial_pitch_m": (math.pi * self.pinion.module / math.sin(self.helix_angle)
                              if self.helix_angle else None),
        }
