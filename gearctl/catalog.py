"""Named built-in designs: the default pair and the thesis' Table 4.2 comparison cases.

Table 4.2 was lost from the thesis text (it was an image); the values used here are the ones the
project adopted (issue "Time-varying mesh stiffness"): pressure angle 20 deg, steel, face width
B = 10 m, bore = pitch diameter / 3 for each gear.
"""

from __future__ import annotations

import math
from typing import Any

from gearctl.errors import InputError
from gearctl.geometry import GearPair, HelicalGear, HelicalPair, SpurGear
from gearctl.materials import STEEL, Material

#: (override attribute, SpurGear field) shared by pinion and gear.
_COMMON_OVERRIDES = (("module", "module"), ("face_width", "face_width"),
                     ("pressure_angle", "pressure_angle"), ("addendum", "addendum_coefficient"),
                     ("dedendum", "dedendum_coefficient"))

__all__ = ["TABLE_4_2", "case_names", "default_pair", "gear_overrides", "get_case",
           "pair_with_overrides"]

#: Table 4.2 of the thesis: (module [mm], z1, z2).
TABLE_4_2: tuple[tuple[float, int, int], ...] = (
    (1, 20, 40), (1, 25, 30), (2, 18, 63), (2, 30, 45), (3, 20, 50),
    (3, 24, 36), (5, 18, 36), (5, 22, 55), (6, 19, 57), (6, 26, 39),
)


def default_pair(material: Material = STEEL) -> GearPair:
    """The thesis' example pair (Figure 3.4, ratio 1:2) used throughout gearctl.

    Pinion 23 teeth, gear 46 teeth, module 4 mm, pressure angle 20 deg, face width 20 mm,
    bore 20 mm, steel (Table 4.1).
    """
    common = dict(module=4e-3, face_width=20e-3, pressure_angle=math.radians(20.0),
                  bore_diameter=20e-3, material=material)
    return GearPair(SpurGear(teeth=23, name="pinion", **common),
                    SpurGear(teeth=46, name="gear", **common))


def _table_case(index: int, material: Material = STEEL) -> GearPair:
    m_mm, z1, z2 = TABLE_4_2[index - 1]
    m = m_mm * 1e-3
    gears = []
    for z, label in ((z1, "pinion"), (z2, "gear")):
        gears.append(SpurGear(module=m, teeth=z, face_width=10 * m,
                              pressure_angle=math.radians(20.0), bore_diameter=m * z / 3.0,
                              material=material, name=label))
    return GearPair(*gears)


def case_names() -> list[str]:
    """Names accepted by :func:`get_case` (``default``, ``table-4.2-case-1`` ... ``-10``)."""
    return ["default"] + [f"table-4.2-case-{i}" for i in range(1, len(TABLE_4_2) + 1)]


def get_case(name: str, material: Material = STEEL) -> GearPair:
    """Return the built-in pair called ``name`` (see :func:`case_names`)."""
    if name == "default":
        return default_pair(material)
    prefix = "table-4.2-case-"
    if isinstance(name, str) and name.startswith(prefix):
        tail = name[len(prefix):]
        if tail.isdigit() and 1 <= int(tail) <= len(TABLE_4_2):
            return _table_case(int(tail), material)
    raise InputError(f"'design' must be one of {', '.join(case_names())} (got {name!r})")


def gear_overrides(spec: Any, mate: bool) -> dict[str, Any]:
    """SpurGear field changes for the pinion (``mate=False``) or the gear from ``spec``.

    ``spec`` is any object with the attributes of the command line's pair flags and of the
    config's ``[pair]`` table: ``module, face_width, pressure_angle, addendum, dedendum, teeth,
    mate_teeth, profile_shift, mate_profile_shift, bore, mate_bore, support, mate_support,
    allow_undercut`` (None, or missing, means "keep the base design's value"). ``bore`` (and
    ``support``, the diameter where the body is held) applies to both gears unless ``mate_bore``
    (``mate_support``) is given for the gear.
    """
    changes: dict[str, Any] = {}
    for key, attr in _COMMON_OVERRIDES:
        value = getattr(spec, key, None)
        if value is not None:
            changes[attr] = value
    for key, attr in (("mate_teeth" if mate else "teeth", "teeth"),
                      ("mate_profile_shift" if mate else "profile_shift", "profile_shift")):
        value = getattr(spec, key, None)
        if value is not None:
            changes[attr] = value
    for own, attr in (("bore", "bore_diameter"), ("support", "support_diameter")):
        mate_value = getattr(spec, f"mate_{own}", None) if mate else None
        value = mate_value if mate_value is not None else getattr(spec, own, None)
        if value is not None:
            changes[attr] = value
    if getattr(spec, "allow_undercut", False):
        changes["allow_undercut"] = True
    return changes


def pair_with_overrides(base: GearPair, spec: Any, center_distance: float | None = None, *,
                        helical: bool = False) -> GearPair | HelicalPair:
    """``base`` with the overrides of ``spec`` (see :func:`gear_overrides`) and the operating
    ``center_distance`` [m] (None: zero backlash); ``base`` itself when nothing changes.

    A non-zero ``spec.helix_angle`` [rad] makes a :class:`~gearctl.geometry.HelicalPair` (pinion
    hand from its sign, the gear of the opposite hand; ``module`` and ``pressure_angle`` are then
    the *normal* values, as in ISO 21771 and gear catalogues) when the caller accepts one
    (``helical=True``); otherwise it is an :class:`InputError`, since the dynamic models take spur
    pairs.
    """
    pin = gear_overrides(spec, mate=False)
    gear = gear_overrides(spec, mate=True)
    helix = getattr(spec, "helix_angle", None)
    if helix is not None and helix != 0.0:
        if not helical:
            raise InputError(f"'helix_angle' = {math.degrees(helix):g} deg: helical gears are "
                             f"supported by gearctl geometry, stiffness, derive, simulate and "
                             f"stability (and in train files); this command takes spur pairs")
        p_fields = {**_spur_fields(base.pinion), **pin}
        g_fields = {**_spur_fields(base.gear), **gear}
        return HelicalPair(HelicalGear(helix_angle=helix, **p_fields),
                           HelicalGear(helix_angle=-helix, **g_fields),
                           center_distance=center_distance)
    if not pin and not gear and center_distance is None:
        return base
    return GearPair(base.pinion.evolve(**pin) if pin else base.pinion,
                    base.gear.evolve(**gear) if gear else base.gear,
                    center_distance=center_distance)


def _spur_fields(gear: SpurGear) -> dict[str, Any]:
    import dataclasses

    return {f.name: getattr(gear, f.name) for f in dataclasses.fields(gear)}
