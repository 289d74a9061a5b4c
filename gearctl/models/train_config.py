"""Read a :class:`~gearctl.models.drivetrain.Drivetrain` from a TOML ``[train]`` table.

Format (quantities take units as strings, a bare number is in the unit given here)::

    [train]
    name = "two-stage reducer"
    motor = "input"              # body driven by the motor torque
    load = "output"              # body carrying the resisting load torque
    load_torque = "60N*m"
    total_ratio = 7.875          # optional: checked against the product of the stage ratios
    torque_limit = "50N*m"       # optional: the motor's peak torque (the verdict's flag)
    stiffness_model = "iso6336"  # default for every stage (a gearctl.stiffness model)
    damping_ratio = 0.07         # default for every stage

    [[train.bodies]]             # a rigid shaft with the gears the stages put on it
    name = "input"
    extra_inertia = "2e-4kg*m^2" # rotor, coupling, ... added to its gears' inertias

    [[train.stages]]             # a mesh: driver gear on `driver`, driven gear on `driven`
    name = "stage1"
    driver = "input"
    driven = "intermediate"
    module = "3mm"               # or [m_driver, m_driven] (must match)
    teeth = [20, 50]
    face_width = "20mm"
    bore = ["20mm", "30mm"]      # optional, default 0 (solid)
    ratio = 2.5                  # optional: checked against teeth[1] / teeth[0]
    center_distance = "105mm"    # optional: checked against the gears' own distance
    phase = "0rad"               # optional stiffness phase
    helix_angle = "15deg"        # optional: a helical stage (driver's hand; or [b, -b] signed);
                                 # module and pressure angle are then the normal values

    [[train.shafts]]             # optional torsional springs between two bodies
    name = "output-coupling"
    bodies = ["output", "load"]
    stiffness = "2e4N*m/rad"
    damping = 0.5                # [N*m*s/rad]

Every mistake raises :class:`~gearctl.errors.InputError` naming the stage, body or shaft.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gearctl.errors import InputError
from gearctl.models.drivetrain import Body, Drivetrain, Mesh, Shaft
from gearctl.units import parse_quantity

__all__ = ["CENTER_DISTANCE_TOL", "load_train", "train_from_dict"]

#: Largest difference between a stated centre distance and the gears' own [m] (1 micron).
CENTER_DISTANCE_TOL = 1e-6
_TRAIN_KEYS = {"name", "motor", "load", "load_torque", "torque_limit", "total_ratio", "stiffness_model",
               "damping_ratio", "n_harmonics", "bodies", "stages", "shafts"}
_STAGE_KEYS = {"name", "driver", "driven", "module", "teeth", "face_width", "bore", "ratio",
               "center_distance", "phase", "stiffness_model", "damping_ratio", "damping",
               "pressure_angle", "profile_shift", "helix_angle"}


def _table(where: str, value: Any, keys: set[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise InputError(f"{where} must be a table (got {type(value).__name__})")
    extra = sorted(set(value) - keys)
    if extra:
        raise InputError(f"{where}: unknown key(s) {extra}; known keys are {sorted(keys)}")
    return value


def _pair_value(where: str, key: str, value: Any) -> tuple[Any, Any]:
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise InputError(f"{where}: '{key}' must be one value or [driver, driven] (got {value!r})")
        return value[0], value[1]
    return value, value


def _check_helix(where: str, value: Any) -> float:
    """A stage's ``helix_angle``: one value (the driver's; the driven gear gets the opposite
    hand), or signed [driver, driven] (right hand > 0, ISO 21771). Returns the driver's signed
    helix angle [rad] (0: a spur stage).

    The two gears of an external helical mesh have equal helix angles of opposite hands; a pair
    of the same hand or of different angles is refused naming the stage.
    """
    import math as _m

    b1, b2 = (parse_quantity(v, "angle", f"{where}: helix_angle", default_unit="deg")
              for v in _pair_value(where, "helix_angle", value))
    if isinstance(value, (list, tuple)) and (b1 or b2):
        if b1 * b2 > 0:
            raise InputError(f"{where}: helix hands do not match -- both gears are "
                             f"{'right' if b1 > 0 else 'left'}-handed ({_m.degrees(b1):g} deg, "
                             f"{_m.degrees(b2):g} deg); an external helical mesh needs opposite "
                             f"hands (helix_angle = [b, -b])")
        if not _m.isclose(abs(b1), abs(b2), rel_tol=1e-9, abs_tol=1e-12):
            raise InputError(f"{where}: mismatched helix angles {_m.degrees(abs(b1)):g} deg "
                             f"(driver) and {_m.degrees(abs(b2)):g} deg (driven) -- the gears of "
                             f"one parallel-axis mesh need one helix angle")
    return float(b1)  # its range is HelicalGear's to check (the message names the stage)


def _stage_pair(where: str, st: Mapping[str, Any]) -> Any:
    from gearctl.geometry import GearPair, SpurGear

    for key in ("module", "teeth", "face_width"):
        if key not in st:
            raise InputError(f"{where}: missing '{key}'")
    beta = _check_helix(where, st["helix_angle"]) if "helix_angle" in st else 0.0
    m1, m2 = (parse_quantity(v, "length", f"{where}: module") for v in
              _pair_value(where, "module", st["module"]))
    if not math.isclose(m1, m2, rel_tol=1e-9):
        raise InputError(f"{where}: mismatched modules {m1 * 1e3:g} mm (driver) and "
                         f"{m2 * 1e3:g} mm (driven) -- the gears of one mesh need one module")
    teeth = st["teeth"]
    if (not isinstance(teeth, (list, tuple)) or len(teeth) != 2
            or not all(isinstance(z, int) and not isinstance(z, bool) for z in teeth)):
        raise InputError(f"{where}: 'teeth' must be two integers [z_driver, z_driven] (got {teeth!r})")
    b1, b2 = (parse_quantity(v, "length", f"{where}: face_width") for v in
              _pair_value(where, "face_width", st["face_width"]))
    d1, d2 = (parse_quantity(v, "length", f"{where}: bore") for v in
              _pair_value(where, "bore", st.get("bore", 0.0)))
    pa = parse_quantity(st.get("pressure_angle", "20deg"), "angle", f"{where}: pressure_angle",
                        default_unit="deg")
    x1, x2 = (float(v) for v in _pair_value(where, "profile_shift", st.get("profile_shift", 0.0)))
    try:
        pair = GearPair(
            SpurGear(module=m1, teeth=teeth[0], face_width=b1, pressure_angle=pa,
                     profile_shift=x1, bore_diameter=d1, name=f"{st.get('name')}-driver"),
            SpurGear(module=m2, teeth=teeth[1], face_width=b2, pressure_angle=pa,
                     profile_shift=x2, bore_diameter=d2, name=f"{st.get('name')}-driven"))
        if beta:  # the gears above are the normal sections (ISO 21771: module and pressure
            from gearctl.geometry import HelicalPair  # angle are the normal values)

            pair = HelicalPair.from_spur(pair, beta)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    if "center_distance" in st:
        a = parse_quantity(st["center_distance"], "length", f"{where}: center_distance")
        if abs(a - pair.center_distance) > CENTER_DISTANCE_TOL:
            helix = f", beta {math.degrees(abs(beta)):g} deg" if beta else ""
            raise InputError(f"{where}: center_distance {a * 1e3:.6g} mm does not match its gears "
                             f"(m {m1 * 1e3:g} mm, z {teeth[0]}/{teeth[1]}{helix}: "
                             f"{pair.center_distance * 1e3:.6g} mm)")
    if "ratio" in st:
        stated = float(st["ratio"])
        actual = teeth[1] / teeth[0]
        if not math.isclose(stated, actual, rel_tol=1e-3):
            raise InputError(f"{where}: stated ratio {stated:g} does not match its teeth "
                             f"{teeth[1]}/{teeth[0]} = {actual:.6g}")
    return pair


def train_from_dict(data: Mapping[str, Any], *, stiffness_cache: dict | None = None) -> Drivetrain:
    """Build the :class:`Drivetrain` of a parsed TOML document (its ``[train]`` table).

    Parameters
    ----------
    data : mapping
        The document; only ``data["train"]`` is read.
    stiffness_cache : dict, optional
        Reused MeshStiffness per (stage geometry, model) between calls.

    Returns
    -------
    Drivetrain
    """
    from gearctl.models._common import spur_section
    from gearctl.stiffness import MODELS, mesh_stiffness

    if "train" not in data:
        raise InputError("the file has no [train] table (see docs/trains.md)")
    tr = _table("[train]", data["train"], _TRAIN_KEYS)
    name = str(tr.get("name", "train"))
    default_model = str(tr.get("stiffness_model", "iso6336"))
    zeta_default = float(tr.get("damping_ratio", 0.07))
    n_harm = int(tr.get("n_harmonics", 10))
    bodies_t = tr.get("bodies", [])
    stages_t = tr.get("stages", [])
    if not isinstance(bodies_t, list) or not bodies_t:
        raise InputError(f"train {name!r}: [[train.bodies]] must list at least one body")
    if not isinstance(stages_t, list) or not stages_t:
        raise InputError(f"train {name!r}: [[train.stages]] must list at least one stage")
    pairs, meshes_kw = [], []
    for i, st in enumerate(stages_t):
        where = f"train {name!r}, stage {st.get('name', i + 1)!r}" if isinstance(st, Mapping) \
            else f"train {name!r}, stage {i + 1}"
        st = _table(where, st, _STAGE_KEYS)
        for key in ("driver", "driven"):
            if key not in st:
                raise InputError(f"{where}: missing '{key}' (a body name)")
        pair = _stage_pair(where, st)
        model = str(st.get("stiffness_model", default_model))
        if model not in MODELS:
            raise InputError(f"{where}: stiffness_model {model!r} must be one of {list(MODELS)}")
        key = (repr(pair), model)
        cache = stiffness_cache if stiffness_cache is not None else {}
        if key not in cache:
            try:
                cache[key] = mesh_stiffness(pair, model=model)
            except InputError as exc:
                raise InputError(f"{where}: {exc}") from None
        pairs.append(pair)
        meshes_kw.append(dict(
            name=str(st.get("name", f"stage{i + 1}")), pair=pair, driver=str(st["driver"]),
            driven=str(st["driven"]), stiffness=cache[key],
            damping=(float(st["damping"]) if "damping" in st else None),
            damping_ratio=float(st.get("damping_ratio", zeta_default)),
            phase=parse_quantity(st.get("phase", 0.0), "angle", f"{where}: phase",
                                 default_unit="rad"),
            n_harmonics=n_harm))
    gear_inertia: dict[str, float] = {}
    for kw in meshes_kw:
        section = spur_section(kw["pair"])  # a helical gear's inertia is its section's
        gear_inertia[kw["driver"]] = gear_inertia.get(kw["driver"], 0.0) + float(
            section.pinion.polar_moment_of_inertia)
        gear_inertia[kw["driven"]] = gear_inertia.get(kw["driven"], 0.0) + float(
            section.gear.polar_moment_of_inertia)
    bodies = []
    for i, bt in enumerate(bodies_t):
        bt = _table(f"train {name!r}, body {i + 1}", bt, {"name", "extra_inertia"})
        if "name" not in bt:
            raise InputError(f"train {name!r}, body {i + 1}: missing 'name'")
        bname = str(bt["name"])
        extra = parse_quantity(bt.get("extra_inertia", 0.0), "inertia",
                               f"train {name!r}, body {bname!r}: extra_inertia")
        inertia = gear_inertia.get(bname, 0.0) + extra
        if inertia <= 0:
            raise InputError(f"train {name!r}, body {bname!r}: carries no gear and no "
                             f"extra_inertia (its inertia would be {inertia:g} kg*m^2)")
        bodies.append(Body(bname, inertia))
    shafts = []
    for i, sh in enumerate(tr.get("shafts", [])):
        where = f"train {name!r}, shaft {i + 1}"
        sh = _table(where, sh, {"name", "bodies", "stiffness", "damping"})
        for key in ("bodies", "stiffness"):
            if key not in sh:
                raise InputError(f"{where}: missing '{key}'")
        shafts.append(Shaft(str(sh.get("name", f"shaft{i + 1}")), tuple(sh["bodies"]),
                            parse_quantity(sh["stiffness"], "torsional_stiffness",
                                           f"{where}: stiffness"),
                            float(sh.get("damping", 0.0))))
    known = {b.name for b in bodies}
    for kw in meshes_kw:
        for role in ("driver", "driven"):
            if kw[role] not in known:
                raise InputError(f"train {name!r}, stage {kw['name']!r}: {role} body "
                                 f"{kw[role]!r} is not in [[train.bodies]] {sorted(known)}")
    for key in ("motor", "load"):
        if key not in tr:
            raise InputError(f"train {name!r}: missing '{key}' (a body name)")
    return Drivetrain(
        tuple(bodies), tuple(Mesh(**kw) for kw in meshes_kw), motor=str(tr["motor"]),
        load=str(tr["load"]), shafts=tuple(shafts),
        load_torque=parse_quantity(tr.get("load_torque", 20.0), "torque",
                                   f"train {name!r}: load_torque"),
        total_ratio=(float(tr["total_ratio"]) if "total_ratio" in tr else None), name=name,
        torque_limit=(parse_quantity(tr["torque_limit"], "torque", f"train {name!r}: torque_limit")
                      if "torque_limit" in tr else None))


def _example_path(text: str) -> Path:
    """``text`` as a file path, or the shipped example of that name: a bare name with no such
    file (a directory of that name, e.g. an earlier ``--out two_stage``, is no train file and
    does not hide the example)."""
    p = Path(text)
    if p.is_file() or p.suffix:
        return p
    return Path(__file__).resolve().parents[1] / "examples" / f"{text}.toml"


def load_train(path: str | Path) -> Drivetrain:
    """Read a train from a TOML file, or a shipped example by name (``"two_stage"``)."""
    p = _example_path(str(path))
    if not p.exists():
        p2 = Path(__file__).resolve().parents[1] / "examples" / p.name
        if not p2.exists():
            raise InputError(f"train file {str(path)!r} does not exist (shipped examples: "
                             f"two_stage, three_stage)")
        p = p2
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: not valid TOML ({exc})") from None
    return train_from_dict(data)
