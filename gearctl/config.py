"""TOML configuration of ``gearctl run`` and ``gearctl sweep``.

A configuration describes a gear pair, its material, the load case, the reference profile, the
controller, the PI design study and the integrator. Every table and key is optional; a missing
key takes the default of the built-in pair and the thesis' settings (``gearctl run
--config-template`` prints them all). Values with units are strings (``"4mm"``, ``"20deg"``,
``"20N*m"``); a bare number is in the key's documented default unit (see
:func:`reference_table`). Mistakes raise :class:`~gearctl.errors.InputError` naming the key and
the line of the file, e.g. ``case1.toml:7: 'pair.module' has unknown length unit 'mmm' ...``.

>>> cfg = load_config_text('[pair]\\nmodule = "5mm"\\n[load]\\ntorque = 18\\n')
>>> cfg.pair.module, cfg.load.torque
(0.005, 18.0)

The schema is a tree of frozen dataclasses (:class:`RunConfig` at the root); each field carries
its kind, unit, range and documentation in ``dataclasses.field(metadata=...)``, which drives the
parser, the template and the reference table in ``docs/running.md`` alike.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import itertools
import math
import os
import re
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gearctl import defaults
from gearctl.errors import InputError
from gearctl.registry import LAWS, PLANTS
from gearctl.registry import STIFFNESS_MODELS as _STIFFNESS_REGISTRY
from gearctl.units import DEFAULT_UNITS, UNITS, format_quantity, parse_quantity

__all__ = [
    "ControllerConfig",
    "DesignConfig",
    "DriveConfig",
    "IntegratorConfig",
    "LoadConfig",
    "MaterialConfig",
    "PairConfig",
    "ReferenceConfig",
    "RunConfig",
    "SimulationConfig",
    "StiffnessConfig",
    "apply_overrides",
    "config_from_dict",
    "config_template",
    "config_to_dict",
    "flatten_config",
    "load_config",
    "load_config_text",
    "reference_table",
    "toml_string",
]

CONTROLLERS = LAWS.names()
#: Largest configuration file read [bytes] (a link to /dev/zero must not read forever).
MAX_CONFIG_BYTES = 1 << 20
STIFFNESS_MODELS = _STIFFNESS_REGISTRY.names()
PLANT_MODELS = ("energy", "energy-foundation", "fe")


def _f(default: Any, kind: str, doc: str, *, low: float | None = None, high: float | None = None,
       low_inclusive: bool = True, high_inclusive: bool = True, choices: tuple | None = None,
       item: str | None = None, unit: str | None = None, min_len: int = 0) -> Any:
    """A schema field: ``kind`` is a quantity kind of :mod:`gearctl.units` or int/float/str/bool/list."""
    meta = dict(kind=kind, doc=doc, low=low, high=high, low_inclusive=low_inclusive,
                high_inclusive=high_inclusive, choices=choices, item=item, unit=unit,
                min_len=min_len)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PairConfig:
    """``[pair]``: the gear pair. ``case`` picks a built-in design; the other keys override it."""

    case: str = _f("default", "str", "built-in design the pair starts from: default, "
                   "table-4.2-case-1 ... table-4.2-case-10")
    module: float | None = _f(None, "length", "module m", low=0.0, low_inclusive=False)
    teeth: int | None = _f(None, "int", "pinion tooth count z1", low=3, high=1000)
    mate_teeth: int | None = _f(None, "int", "gear tooth count z2", low=3, high=1000)
    face_width: float | None = _f(None, "length", "face width B", low=0.0, low_inclusive=False)
    pressure_angle: float | None = _f(None, "angle", "pressure angle phi", low=0.0,
                                      high=math.radians(45.0), low_inclusive=False,
                                      high_inclusive=False)
    bore: float | None = _f(None, "length", "bore diameter of the pinion", low=0.0)
    mate_bore: float | None = _f(None, "length", "bore diameter of the gear", low=0.0)
    support: float | None = _f(None, "length", "diameter where the pinion body is held by its "
                               "shaft or hub (and the gear's unless mate_support; default: the "
                               "bore); Sainsot's r_int of energy-foundation", low=0.0,
                               low_inclusive=False)
    mate_support: float | None = _f(None, "length", "support diameter of the gear", low=0.0,
                                    low_inclusive=False)
    profile_shift: float | None = _f(None, "float", "pinion profile shift coefficient x1 [-]",
                                     low=-1.0, high=1.0)
    mate_profile_shift: float | None = _f(None, "float", "gear profile shift coefficient x2 [-]",
                                          low=-1.0, high=1.0)
    addendum: float | None = _f(None, "float", "addendum coefficient h_a/m [-]", low=0.0,
                                high=2.0, low_inclusive=False)
    dedendum: float | None = _f(None, "float", "dedendum coefficient h_f/m [-]", low=0.0,
                                high=2.5, low_inclusive=False)
    center_distance: float | None = _f(None, "length", "operating centre distance "
                                       "(default: zero backlash, the standard distance)",
                                       low=0.0, low_inclusive=False)
    allow_undercut: bool = _f(False, "bool", "accept tooth counts below the undercut limit")


@dataclass(frozen=True)
class MaterialConfig:
    """``[material]``: the (common) material of both gears (default: thesis Table 4.1 steel)."""

    name: str = _f("steel", "str", "label used in the report")
    youngs_modulus: float = _f(200e9, "pressure", "Young's modulus E", low=0.0,
                               low_inclusive=False)
    poisson_ratio: float = _f(0.3, "float", "Poisson's ratio nu [-]", low=-1.0, high=0.5,
                              low_inclusive=False, high_inclusive=False)
    density: float = _f(7850.0, "density", "density rho", low=0.0, low_inclusive=False)


@dataclass(frozen=True)
class StiffnessConfig:
    """``[stiffness]``: mesh-stiffness models, harmonics, and which model is the true plant."""

    models: tuple = _f(("energy", "energy-foundation", "iso6336"), "list",
                      "models computed and compared in the report", item="str",
                      choices=STIFFNESS_MODELS, min_len=1)
    fe: str = _f("auto", "str", "finite-element model: 'auto' (only when already cached), "
                 "'yes' or 'no'", choices=("auto", "yes", "no"))
    n_points: int = _f(360, "int", "pinion angles per mesh period", low=16, high=20000)
    harmonics: int = _f(10, "int", "Fourier harmonics shown and used by the symbolic models",
                        low=1, high=200)
    plant: str = _f(defaults.PLANT_MODEL, "str", "stiffness model of the simulated (true) plant",
                    choices=PLANT_MODELS)
    controller: str = _f("same", "str", "stiffness model the controller knows ('same': the plant's)",
                         choices=("same", *PLANT_MODELS))


@dataclass(frozen=True)
class LoadConfig:
    """``[load]``: the resisting load torque on the gear (thesis cases 1-3)."""

    torque: float = _f(20.0, "torque", "nominal load torque T2 on the gear", low=0.0, high=1e7)
    amplitude: float = _f(1.0, "torque", "amplitude of the sinusoidal (case 2) and half-range "
                          "of the random (case 3) load", low=0.0, high=1e7)
    frequency: float = _f(1.0, "frequency", "frequency of the sinusoidal load (case 2)",
                          low=0.0, low_inclusive=False, high=1e4)
    hold: float = _f(0.01, "time", "hold time of each random load value (case 3)", low=1e-6,
                     high=3600.0)
    seed: int = _f(0, "int", "seed of the random load (case 3)", low=0, high=2**32 - 1)
    knowledge: str = _f(defaults.LOAD_KNOWLEDGE, "str", "what the controller knows of the load: 'known', "
                        "'nominal' (assumes the nominal torque) or 'estimated' (disturbance observer)",
                        choices=("known", "nominal", "estimated"))


@dataclass(frozen=True)
class ReferenceConfig:
    """``[reference]``: the pinion acceleration profile (signal builder x gain)."""

    times: tuple = _f((0.0, 1.0, 2.0, 3.0), "list", "breakpoint times of the acceleration "
                     "profile", item="time", min_len=2)
    values: tuple = _f((0.0, 1.0, 1.0, 0.0), "list", "acceleration profile at the breakpoints "
                      "[-] (multiplied by gain; held at the last value afterwards)", item="float",
                      min_len=2)
    gain: float = _f(200.0, "angular_acceleration", "gain of the acceleration profile",
                     low=0.0, high=1e6)


@dataclass(frozen=True)
class ControllerConfig:
    """``[controller]``: the laws compared, PI gains and the controller's stiffness knowledge."""

    laws: tuple = _f(CONTROLLERS, "list", "controllers simulated side by side: baseline "
                    "(PI on pinion speed), pinion (thesis' collocated law), gear (output-shaft law)",
                    item="str", choices=CONTROLLERS, min_len=1)
    kp: float = _f(40.0, "float", "PI gain Kp of the error dynamics s^2 + Kp s + Ki [1/s]",
                   low=0.0, low_inclusive=False, high=1e6)
    ki: float = _f(4.0, "float", "PI gain Ki of the error dynamics [1/s^2]", low=0.0,
                   low_inclusive=False, high=1e12)
    gains: tuple = _f((), "list", "error-dynamics gains [K0, ..., K_(r-1)] used instead of kp, ki; "
                      "their number must be the gain count of every law in 'laws' "
                      "(gearctl.sim.controllers.gain_count); empty: from kp, ki", item="float",
                      low=0.0, low_inclusive=False, high=1e20)
    stiffness_harmonics: int = _f(0, "int", "harmonics of the controller's stiffness "
                                  "(0 = the full model)", low=0, high=200)
    stiffness_scale: float = _f(1.0, "float", "scale factor on the controller's stiffness "
                                "(1 +/- eps uncertainty) [-]", low=0.0, low_inclusive=False,
                                high=10.0)
    stiffness_phase: float = _f(0.0, "angle", "phase error phi1 of the controller's stiffness")
    damping_ratio: float = _f(defaults.DAMPING_RATIO, "float", "mesh damping ratio zeta of the "
                              "mean-stiffness mode [-] (an assumption: the thesis gives none)",
                              low=0.0, high=2.0)


@dataclass(frozen=True)
class DesignConfig:
    """``[design]``: the PI design study (gain surfaces, the better design)."""

    kp_min: float = _f(1.0, "float", "smallest Kp of the gain surfaces [1/s]", low=0.0,
                       low_inclusive=False)
    kp_max: float = _f(100.0, "float", "largest Kp of the gain surfaces [1/s]", low=0.0,
                       low_inclusive=False)
    ki_min: float = _f(0.1, "float", "smallest Ki of the gain surfaces [1/s^2]", low=0.0,
                       low_inclusive=False)
    ki_max: float = _f(10.0, "float", "largest Ki of the gain surfaces [1/s^2]", low=0.0,
                       low_inclusive=False)
    grid: int = _f(60, "int", "points per axis of the gain surfaces", low=2, high=1000)
    speed: float = _f(defaults.REFERENCE_SPEED, "angular_speed", "operating pinion speed for the "
                      "mesh-frequency error gain", low=0.0, low_inclusive=False, high=1e5)


@dataclass(frozen=True)
class IntegratorConfig:
    """``[integrator]``: time integration of the closed loop."""

    method: str = _f(defaults.METHOD, "str", "'auto' (compiled adaptive Dormand-Prince 5(4), more "
                     "accurate and faster, see docs/simulation.md) or 'rk4' (fixed step dt, the "
                     "thesis' ode4)", choices=("rk4", "auto"))
    dt: float = _f(defaults.DT, "time", "RK4 step (the thesis' 1 us; 2 us changes the headline "
                   "metrics by < 2 % and halves the run time, see docs/running.md); must be < t_end",
                   low=1e-9, high=1e-2)
    rtol: float = _f(defaults.RTOL, "float", "relative tolerance of the adaptive integrator "
                     "('auto') [-]", low=1e-12, high=1e-2)
    t_end: float = _f(defaults.T_END, "time", "simulated horizon of each case", low=0.0,
                      low_inclusive=False, high=3600.0)
    output_rate: float | None = _f(None, "frequency", "rate of the stored (decimated) output "
                                   "(default: gearctl.defaults.default_output_rate, >= 10 samples "
                                   "per mesh period at the top reference speed); the full-rate "
                                   "extremes and metrics do not depend on it", low=0.01,
                                   high=1e7)


@dataclass(frozen=True)
class SimulationConfig:
    """``[simulation]``: which cases run, the plant, and the settings of ``--quick``."""

    cases: tuple = _f((1, 2, 3), "list", "load cases: 1 constant, 2 sinusoidal, 3 random",
                     item="int", choices=(1, 2, 3), min_len=1)
    plant: str = _f(defaults.PLANT, "str", "plant model", choices=PLANTS.names())
    better_design: bool = _f(True, "bool", "also simulate the model-based laws with the design "
                             "stage's recommended PI gains, on the first case")
    cache: bool = _f(True, "bool", "keep each simulation result on disk (keyed by the whole "
                     "configuration, the stiffness curves and gearctl's source) and reuse it")
    workers: int = _f(2, "int", "processes that run the simulations of 'gearctl run' in parallel "
                      "(1: in this process; --quick always uses 1)", low=1, high=256)
    quick_t_end: float = _f(1.5, "time", "horizon with --quick", low=0.0, low_inclusive=False,
                            high=3600.0)
    quick_dt: float = _f(1e-5, "time", "RK4 step with --quick (method rk4)", low=1e-9, high=1e-2)


@dataclass(frozen=True)
class DriveConfig:
    """``[drive]``: the digital servo drive (absent: no drive section; ``gearctl.drive.DriveOptions``)."""

    sample_time: float = _f(1e-4, "time", "controller sample time Ts (a whole multiple of "
                            "integrator.dt and simulation.quick_dt)", low=0.0, low_inclusive=False,
                            high=1.0)
    delay: int = _f(0, "int", "computation delay in samples (0 or 1)", low=0, high=1)
    torque_limit: float | None = _f(None, "torque", "saturation limit of the applied torque "
                                    "magnitude (unset: unlimited)", low=0.0, low_inclusive=False)
    torque_rate_limit: float | None = _f(None, "float", "limit of the commanded torque's rate of "
                                         "change [N*m/s] (unset: unlimited)", low=0.0, low_inclusive=False)
    current_bandwidth: float | None = _f(None, "frequency", "current-loop bandwidth, a first-order "
                                         "lag (unset: ideal)", low=0.0, low_inclusive=False)
    encoder_counts: int | None = _f(None, "int", "encoder resolution [counts/rev] (unset: exact "
                                    "angles)", low=4, high=2**40)
    encoder_noise_counts: float = _f(0.0, "float", "standard deviation of the encoder noise "
                                     "[counts] (needs encoder_counts)", low=0.0)
    speed_filter_bandwidth: float | None = _f(None, "frequency", "low-pass of the differentiated "
                                              "encoder speeds (unset: raw difference)", low=0.0,
                                              low_inclusive=False)
    measure: str = _f("both", "str", "shafts measured: 'pinion' (motor encoder only) or 'both'",
                      choices=("pinion", "both"))
    observer: str = _f("none", "str", "state estimator of the model-based laws: 'none', 'linear' "
                       "or 'ekf' (the baseline law never uses one)", choices=("none", "linear", "ekf"))
    seed: int = _f(0, "int", "seed of the encoder noise", low=0, high=2**32 - 1)
    estimate_load: bool = _f(False, "bool", "the observer also estimates the load torque (a "
                             "random-walk state) and the laws use that estimate (needs observer)")

    def options(self) -> Any:
        """The validated :class:`gearctl.drive.options.DriveOptions` of this table."""
        from gearctl.drive.options import DriveOptions

        return DriveOptions(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})


@dataclass(frozen=True)
class DriveStudyConfig:
    """``[drive_study]``: the drive study of ``gearctl run`` (with ``[drive]``; gearctl.drive.study)."""

    rates: tuple = _f((5e3, 10e3, 20e3, 40e3, 50e3, 100e3, 200e3), "list", "coarse grid of sample "
                      "rates (each a whole number of microseconds), refined by bisection",
                      item="frequency", low=100.0, high=1e6, min_len=2)
    delays: tuple = _f((0, 1), "list", "computation delays [samples]", item="int", low=0, high=1,
                       min_len=1)
    encoder_counts: int = _f(131072, "int", "motor encoder resolution [counts/rev]", low=4, high=2**40)
    current_bandwidth: float | None = _f(None, "frequency", "current-loop bandwidth of every run "
                                         "(unset: ideal)", low=0.0, low_inclusive=False)
    t_end: float = _f(4.5, "time", "horizon of each run (the run-up ends at 3 s)", low=0.0,
                      low_inclusive=False, high=100.0)
    method: str = _f("auto", "str", "integrator of the sampled loop: 'auto' or 'rk4' (at 1 us)",
                     choices=("auto", "rk4"))
    workers: int = _f(1, "int", "worker processes", low=1, high=64)
    refine: bool = _f(True, "bool", "refine each lowest rate by bisection on the sample time")


@dataclass(frozen=True)
class RunConfig:
    """The whole configuration (root of the TOML file)."""

    pair: PairConfig = field(default_factory=PairConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    stiffness: StiffnessConfig = field(default_factory=StiffnessConfig)
    load: LoadConfig = field(default_factory=LoadConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    design: DesignConfig = field(default_factory=DesignConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    #: ``[drive]``; None (the table absent): no drive section in ``gearctl run``.
    drive: DriveConfig | None = None
    #: ``[drive_study]``; None: no drive study (it runs in the drive stage, so it needs [drive]).
    drive_study: DriveStudyConfig | None = None
    name: str = "built-in default pair"
    source: str | None = field(default=None, compare=False)
    #: True when ``integrator.output_rate`` was not given and follows the default rule.
    output_rate_auto: bool = field(default=False, init=False, compare=False)

    def __post_init__(self) -> None:
        if self.integrator.output_rate is None:
            rate = default_storage_rate(self)
            object.__setattr__(self, "integrator", dataclasses.replace(self.integrator, output_rate=rate))
            object.__setattr__(self, "output_rate_auto", True)

    # -- derived objects -------------------------------------------------------------------
    def material_object(self):
        """The :class:`~gearctl.materials.Material` described by ``[material]``."""
        from gearctl.materials import STEEL

        m = self.material
        if (m.youngs_modulus, m.poisson_ratio, m.density) == (
                STEEL.youngs_modulus, STEEL.poisson_ratio, STEEL.density):
            return STEEL
        return STEEL.evolve(name=m.name, youngs_modulus=m.youngs_modulus,
                            poisson_ratio=m.poisson_ratio, density=m.density)

    def gear_pair(self):
        """The :class:`~gearctl.geometry.GearPair` described by ``[pair]`` and ``[material]``.

        Raises
        ------
        InputError
            If the geometry is invalid; the message names the config file and the ``[pair]``
            table.
        """
        from gearctl.catalog import get_case, pair_with_overrides

        p = self.pair
        material = self.material_object()
        try:
            return pair_with_overrides(get_case(p.case, material), p, p.center_distance)
        except InputError as exc:
            where = f"{self.source}: " if self.source else ""
            raise InputError(f"{where}[pair] describes an invalid gear pair: {exc}") from None

    @property
    def controller_model(self) -> str:
        """The stiffness model the controller knows (``stiffness.controller``, 'same' resolved)."""
        s = self.stiffness
        return s.plant if s.controller == "same" else s.controller

    def quick(self) -> RunConfig:
        """The configuration with the short horizon, larger step and small grids of ``--quick``."""
        s = self.simulation
        integ = dataclasses.replace(self.integrator, t_end=min(self.integrator.t_end, s.quick_t_end),
                                    dt=max(self.integrator.dt, s.quick_dt),
                                    output_rate=min(self.integrator.output_rate, 2e3))
        design = dataclasses.replace(self.design, grid=min(self.design.grid, 15))
        stiff = dataclasses.replace(self.stiffness, n_points=min(self.stiffness.n_points, 120))
        return dataclasses.replace(self, integrator=integ, design=design, stiffness=stiff)

    def summary(self) -> dict[str, Any]:
        """JSON-able form (SI values, the same keys as the TOML file)."""
        return config_to_dict(self)


def top_reference_speed(cfg: RunConfig) -> float:
    """Highest pinion reference speed of the run over [0, t_end] [rad/s].

    The acceleration profile is linear between breakpoints (0 before, held after), so the speed
    is piecewise quadratic: its extremes are at the breakpoints, at t_end, or where the
    acceleration crosses zero. The speed is integrated exactly over those points.
    """
    r = cfg.reference
    t_end = cfg.integrator.t_end
    times = [float(t) for t in r.times]
    acc = [float(v) * r.gain for v in r.values]

    def a_of(t: float) -> float:
        if t >= times[-1]:  # (times[0] is 0: the profile starts with the run)
            return acc[-1]
        for (t0, a0), (t1, a1) in itertools.pairwise(zip(times, acc)):
            if t0 <= t <= t1:
                return a0 + (a1 - a0) * (t - t0) / (t1 - t0)
        return acc[-1]  # pragma: no cover - the loop covers [times[0], times[-1]]

    grid = {0.0, t_end, *(t for t in times if 0.0 < t < t_end)}
    for (t0, a0), (t1, a1) in itertools.pairwise(zip(times, acc)):
        if a0 * a1 < 0.0:  # the acceleration crosses zero inside this piece: a speed extremum
            tz = t0 + (t1 - t0) * a0 / (a0 - a1)
            if 0.0 < tz < t_end:
                grid.add(tz)
    pts = sorted(grid)
    speed, top = 0.0, 0.0
    for ta, tb in itertools.pairwise(pts):
        speed += 0.5 * (a_of(ta) + a_of(tb)) * (tb - ta)  # exact: a is linear on [ta, tb]
        top = max(top, abs(speed))
    return float(top)


def default_storage_rate(cfg: RunConfig) -> float:
    """The storage rate of a run that sets none: :func:`gearctl.defaults.default_output_rate` [Hz].

    From the pinion's tooth count (``pair.teeth`` or the built-in design's) and
    :func:`top_reference_speed`, at most one sample per RK4 step.
    """
    teeth = cfg.pair.teeth if cfg.pair.teeth is not None else _case_teeth(cfg.pair.case)
    rate = defaults.default_output_rate(int(teeth), top_reference_speed(cfg))
    return min(rate, 1.0 / cfg.integrator.dt)  # never more than one stored sample per step


@functools.lru_cache(maxsize=64)
def _case_teeth(case: str) -> int:
    from gearctl.catalog import get_case

    try:
        return int(get_case(case).pinion.teeth)
    except InputError:
        return 23  # an unknown case is refused by the [pair] check with a clear message


_SECTION_CLASSES: dict[str, type] = {
    "pair": PairConfig, "material": MaterialConfig, "stiffness": StiffnessConfig,
    "load": LoadConfig, "reference": ReferenceConfig, "controller": ControllerConfig,
    "design": DesignConfig, "integrator": IntegratorConfig, "simulation": SimulationConfig,
}
_ROOT_KEYS = ("name",)
#: Tables that are None unless given (their keys still have defaults inside the table).
_OPTIONAL_SECTIONS: dict[str, type] = {"drive": DriveConfig, "drive_study": DriveStudyConfig}
#: Every table of the schema.
_ALL_SECTIONS: dict[str, type] = {**_SECTION_CLASSES, **_OPTIONAL_SECTIONS}


# ---------------------------------------------------------------------------------------------
# locating keys in the text (tomllib reports no line numbers for valid documents)
# ---------------------------------------------------------------------------------------------
_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\" ]+?)\s*\]\s*(#.*)?$")
_KEYLINE = re.compile(r"^\s*([A-Za-z0-9_.\-\"]+(?:\s*\.\s*[A-Za-z0-9_\-\"]+)*)\s*=")


def _norm_key(text: str) -> str:
    return ".".join(part.strip().strip('"') for part in text.split("."))


def _find_line(text: str | None, section: str | None, key: str | None) -> int | None:
    """1-based line of ``key`` in table ``section`` (or of the table header when key is None)."""
    if not text:
        return None
    current = ""
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            current = _norm_key(header.group(1))
            if key is None and current == section:
                return number
            if section is None and key is not None and (current == key or current.startswith(key + ".")):
                return number
            continue
        m = _KEYLINE.match(line)
        if not m or key is None:
            continue
        full = _norm_key(m.group(1))
        scoped = f"{current}.{full}" if current else full
        wanted = f"{section}.{key}" if section else key
        if scoped == wanted:
            return number
        inline = re.match(rf"^\s*{re.escape(section or '')}\s*=\s*\{{", line) if section else None
        if inline and not current and re.search(rf"[{{,]\s*{re.escape(key)}\s*=", line):
            return number
    return None


class _Context:
    """Where an error points: the file name and its text."""

    def __init__(self, text: str | None, source: str | None):
        self.text, self.source = text, source

    def error(self, section: str | None, key: str | None, message: str) -> InputError:
        line = _find_line(self.text, section, key)
        if line is None and section is not None and key is not None:
            line = _find_line(self.text, section, None)
        where = self.source or "config"
        if line is not None:
            where = f"{where}:{line}"
        return InputError(f"{where}: {message}")


# ---------------------------------------------------------------------------------------------
# value conversion
# ---------------------------------------------------------------------------------------------
def _unit_of(meta: dict) -> str:
    kind = meta["kind"] if meta["kind"] != "list" else meta["item"]
    if meta.get("unit"):
        return meta["unit"]
    return DEFAULT_UNITS.get(kind, "")


def _convert_scalar(value: Any, kind: str, name: str) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            raise InputError(f"'{name}' must be a string (got {value!r})")
        return value
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "1", "0"):
            return value.lower() in ("true", "yes", "1")
        raise InputError(f"'{name}' must be true or false (got {value!r})")
    if kind == "int":
        if isinstance(value, bool):
            raise InputError(f"'{name}' must be an integer (got {value!r})")
        if isinstance(value, str):
            try:
                value = float(value.strip())
            except ValueError:
                raise InputError(f"'{name}' must be an integer (got {value!r})") from None
        if isinstance(value, float) and (not math.isfinite(value) or value != int(value)):
            raise InputError(f"'{name}' must be an integer (got {value!r})")
        if not isinstance(value, (int, float)):
            raise InputError(f"'{name}' must be an integer (got {value!r})")
        return int(value)
    if kind == "float":
        return parse_quantity(value, "dimensionless", name)
    return parse_quantity(value, kind, name)


def _check_bounds(x: Any, meta: dict, name: str) -> None:
    kind = meta["kind"] if meta["kind"] != "list" else meta["item"]
    if meta.get("choices") is not None and x not in meta["choices"]:
        listed = ", ".join(repr(c) for c in meta["choices"])
        raise InputError(f"'{name}' must be one of {listed} (got {x!r})")
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return
    low, high = meta.get("low"), meta.get("high")
    unit = _unit_of(meta)

    def show(v: float) -> str:
        if kind in UNITS and kind != "dimensionless":
            return format_quantity(v, kind, unit)
        return f"{v:g}"

    ok_low = low is None or (x >= low if meta["low_inclusive"] else x > low)
    ok_high = high is None or (x <= high if meta["high_inclusive"] else x < high)
    if ok_low and ok_high:
        return
    if low is not None and high is not None:
        lb = "[" if meta["low_inclusive"] else "("
        hb = "]" if meta["high_inclusive"] else ")"
        rng = f"in {lb}{show(low)}, {show(high)}{hb}"
    elif low is not None:
        rng = (">= " if meta["low_inclusive"] else "> ") + show(low)
    else:
        rng = ("<= " if meta["high_inclusive"] else "< ") + show(high)
    raise InputError(f"'{name}' must be {rng} (got {show(x)})")


def _convert(value: Any, meta: dict, name: str) -> Any:
    if meta["kind"] == "list":
        items = list(value) if isinstance(value, (list, tuple)) else (
            [v.strip() for v in re.split(r"[,;]", value) if v.strip()] if isinstance(value, str) else [value])
        out = []
        for i, item in enumerate(items):
            x = _convert_scalar(item, meta["item"], f"{name}[{i}]")
            _check_bounds(x, meta, f"{name}[{i}]")
            out.append(x)
        if len(out) < meta["min_len"]:
            raise InputError(f"'{name}' must have at least {meta['min_len']} entries (got {len(out)})")
        return tuple(out)
    if value is None:
        return None
    x = _convert_scalar(value, meta["kind"], name)
    _check_bounds(x, meta, name)
    return x


def _build_section(cls: type, table: Any, section: str, ctx: _Context) -> Any:
    if not isinstance(table, dict):
        raise ctx.error(None, section, f"'{section}' must be a table [{section}] (got {table!r})")
    known = {f.name: f for f in dataclasses.fields(cls)}
    values: dict[str, Any] = {}
    for key, raw in table.items():
        name = f"{section}.{key}"
        if key not in known:
            hint = _close_match(key, list(known))
            raise ctx.error(section, key, f"unknown key '{name}'{hint} (known in [{section}]: "
                            f"{', '.join(known)})")
        if isinstance(raw, dict):
            raise ctx.error(section, key, f"'{name}' must be a value, not a table")
        try:
            values[key] = _convert(raw, dict(known[key].metadata), name)
        except InputError as exc:
            raise ctx.error(section, key, str(exc)) from None
    obj = cls(**values)
    _check_section(obj, section, ctx)
    return obj


def _check_section(obj: Any, section: str, ctx: _Context) -> None:
    """Checks that involve several keys of one table."""
    if section == "reference":
        times, values = obj.times, obj.values
        if len(times) != len(values):
            raise ctx.error(section, "values", f"'reference.values' must have as many entries as "
                            f"'reference.times' ({len(times)}; got {len(values)})")
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ctx.error(section, "times", "'reference.times' must be strictly increasing "
                            f"(got {times})")
        if times[0] != 0.0:
            raise ctx.error(section, "times", f"'reference.times' must start at 0 s (got {times[0]:g} s)")
    if section == "design":
        if obj.kp_min >= obj.kp_max:
            raise ctx.error(section, "kp_max", f"'design.kp_max' must be > design.kp_min "
                            f"({obj.kp_min:g}; got {obj.kp_max:g})")
        if obj.ki_min >= obj.ki_max:
            raise ctx.error(section, "ki_max", f"'design.ki_max' must be > design.ki_min "
                            f"({obj.ki_min:g}; got {obj.ki_max:g})")
    if section == "drive":
        _check_drive(obj, ctx)
    if section == "pair":
        from gearctl.catalog import case_names

        if obj.case not in case_names():
            raise ctx.error(section, "case", f"'pair.case' must be one of {', '.join(case_names())} "
                            f"(got {obj.case!r})")


def _drive_error(exc: InputError, ctx: _Context) -> InputError:
    """A :class:`~gearctl.drive.options.DriveOptions` message with its keys named ``drive.<key>``."""
    message = str(exc)
    keys = [f.name for f in dataclasses.fields(DriveConfig)]
    named = sorted((k for k in keys if f"'{k}'" in message), key=lambda k: message.index(f"'{k}'"))
    for k in named:
        message = message.replace(f"'{k}'", f"'drive.{k}'")
    return ctx.error("drive", named[0] if named else None, message)


def _check_drive(obj: DriveConfig, ctx: _Context) -> None:
    """The ``[drive]`` table through DriveOptions' own validation (one source of the rules)."""
    try:
        obj.options()
    except InputError as exc:
        raise _drive_error(exc, ctx) from None


def _check_drive_whole(cfg: RunConfig, ctx: _Context) -> None:
    """``[drive]`` against the integrator steps and the configured laws."""
    from gearctl.drive.options import samples_per_step

    drive = cfg.drive
    if drive is None:
        return
    for section, key, dt in (("integrator", "dt", cfg.integrator.dt),
                             ("simulation", "quick_dt", cfg.simulation.quick_dt)):
        try:
            samples_per_step(drive.sample_time, dt)
        except InputError:
            raise ctx.error("drive", "sample_time", f"'drive.sample_time' must be a whole multiple "
                            f"of '{section}.{key}' = {dt:g} s (got {drive.sample_time:g} s = "
                            f"{drive.sample_time / dt:.6g} steps)") from None
    options = drive.options()
    if drive.observer != "none" and all(law == "baseline" for law in cfg.controller.laws):
        raise ctx.error("drive", "observer", f"'drive.observer' = {drive.observer!r} but the only "
                        f"law is the baseline, which needs no observer (valid: 'none', or add a "
                        f"model-based law to 'controller.laws')")
    for law in cfg.controller.laws:
        if law == "baseline":  # the drive stage runs the baseline without an observer
            continue
        try:
            options.check_law(law)
        except InputError as exc:
            raise ctx.error("drive", "measure", f"'drive.measure' = {drive.measure!r} with "
                            f"'drive.observer' = {drive.observer!r}: {exc}") from None


def _close_match(key: str, options: list[str]) -> str:
    import difflib

    best = difflib.get_close_matches(key, options, n=1)
    return f" (did you mean '{best[0]}'?)" if best else ""


def config_from_dict(data: dict, *, text: str | None = None, source: str | None = None) -> RunConfig:
    """Build and validate a :class:`RunConfig` from a TOML-like nested dict.

    Parameters
    ----------
    data : dict
        Tables (``{"pair": {"module": "4mm"}, ...}``); missing tables and keys take defaults.
    text, source : str, optional
        The file text and name, used to point errors at a line.
    """
    ctx = _Context(text, source)
    if not isinstance(data, dict):
        raise InputError(f"{source or 'config'}: the configuration must be a table")
    if isinstance(data.get("train"), dict):  # a gear-train file (gearctl.models.train_config)
        name = (Path(source).stem if source and example_path(source) is not None
                else source or "FILE")
        raise InputError(f"{source or 'config'} is a gear-train file, not a pair config: run it "
                         f"with `gearctl run {name}` (the train pipeline) or "
                         f"`gearctl train show|derive|simulate {name}`")
    sections: dict[str, Any] = {}
    root: dict[str, Any] = {}
    for key, value in data.items():
        if key in _ALL_SECTIONS:
            sections[key] = _build_section(_ALL_SECTIONS[key], value, key, ctx)
        elif key in _ROOT_KEYS:
            if not isinstance(value, str):
                raise ctx.error(None, key, f"'{key}' must be a string (got {value!r})")
            root[key] = value
        else:
            hint = _close_match(key, [*_ALL_SECTIONS, *_ROOT_KEYS])
            raise ctx.error(None, key, f"unknown table or key '{key}'{hint} (known: "
                            f"{', '.join([*_ALL_SECTIONS, *_ROOT_KEYS])})")
    cfg = RunConfig(**sections, **root, source=source)
    _check_whole(cfg, ctx)
    return cfg


#: Most samples a run may store per signal (t_end x output_rate) [-].
MAX_STORED_SAMPLES = 10_000_000
#: Most random load values of case 3 (t_end / hold) [-].
MAX_LOAD_VALUES = 10_000_000


def _gain_count(law: str) -> int:
    """Number of error-dynamics gains ``law`` takes (``gearctl.sim.controllers.gain_count``)."""
    try:
        from gearctl.sim.controllers import gain_count
    except ImportError:  # older controllers module: the relative degrees of gearctl 0.1
        return {"baseline": 2, "pinion": 2, "gear": 3}[law]
    return int(gain_count(law))


def _check_whole(cfg: RunConfig, ctx: _Context) -> None:
    """Checks across keys and tables, so that a config that loads also runs (issue 13.15, 13.16).

    Raises
    ------
    InputError
        Naming the key(s), the value and the valid range, with the file line when known.
    """
    integ, sim, load, ctrl, stiff = cfg.integrator, cfg.simulation, cfg.load, cfg.controller, cfg.stiffness
    _check_drive_whole(cfg, ctx)
    for section, dt_key, t_key, dt, t_end in (("integrator", "dt", "t_end", integ.dt, integ.t_end),
                                              ("simulation", "quick_dt", "quick_t_end", sim.quick_dt,
                                               sim.quick_t_end)):
        if not dt < t_end:
            raise ctx.error(section, dt_key, f"'{section}.{dt_key}' must be < {section}.{t_key} "
                            f"({t_end:g} s; got {dt:g} s)")
    top = top_reference_speed(cfg)
    if top > 1e5:
        raise ctx.error("reference", "gain", f"the reference profile reaches {top:.3g} rad/s; at most "
                        "1e5 rad/s (~955,000 rpm): check 'reference.gain' and 'reference.values'")
    rate = integ.output_rate
    if rate > 1.0 / integ.dt * (1 + 1e-9):
        raise ctx.error("integrator", "output_rate", f"'integrator.output_rate' must be <= 1/dt = "
                        f"{1.0 / integ.dt:g} Hz (one stored sample per step at most; got {rate:g} Hz)")
    if rate * integ.t_end < 1.0:
        raise ctx.error("integrator", "output_rate", f"'integrator.output_rate' must store at least "
                        f"one interval over t_end = {integ.t_end:g} s, i.e. be >= {1.0 / integ.t_end:g} Hz "
                        f"(got {rate:g} Hz)")
    if rate * integ.t_end > MAX_STORED_SAMPLES:
        raise ctx.error("integrator", "output_rate", f"'integrator.output_rate' x t_end stores "
                        f"{rate * integ.t_end:.3g} samples per signal; at most {MAX_STORED_SAMPLES:.0e} "
                        "(lower output_rate; the metrics are computed at full rate anyway)"
                        + (" - this is the default rate for this pair and reference speed"
                           if cfg.output_rate_auto else ""))
    if 3 in sim.cases and integ.t_end / load.hold > MAX_LOAD_VALUES:
        raise ctx.error("load", "hold", f"'load.hold' gives {integ.t_end / load.hold:.3g} random load "
                        f"values over t_end; at most {MAX_LOAD_VALUES:.0e} (got {load.hold:g} s)")
    if 2 in sim.cases and load.frequency * integ.dt > 0.05:
        raise ctx.error("load", "frequency", f"'load.frequency' must be <= 0.05/dt = "
                        f"{0.05 / integ.dt:g} Hz (20 RK4 steps per load period; got {load.frequency:g} Hz)")
    for key, values in (("cases", sim.cases), ("laws", ctrl.laws)):
        section = "simulation" if key == "cases" else "controller"
        dupes = sorted({v for v in values if values.count(v) > 1}, key=str)
        if dupes:
            raise ctx.error(section, key, f"'{section}.{key}' lists {', '.join(map(repr, dupes))} more "
                            f"than once (got {list(values)})")
    for key, model in (("plant", stiff.plant), ("controller", cfg.controller_model)):
        if model == "fe" and stiff.fe == "no":
            raise ctx.error("stiffness", key, f"'stiffness.{key}' is 'fe' but 'stiffness.fe' is 'no': "
                            "set fe = \"auto\" or \"yes\", or choose another model")
    if ctrl.gains:
        counts = {law: _gain_count(law) for law in ctrl.laws}
        wrong = {law: n for law, n in counts.items() if n != len(ctrl.gains)}
        if wrong:
            takes = ", ".join(f"'{law}' takes {n}" for law, n in counts.items())
            raise ctx.error("controller", "gains", f"'controller.gains' has {len(ctrl.gains)} entries "
                            f"but {takes} (gearctl.sim.controllers.gain_count): give gains only with "
                            "laws that take that many")


def load_config_text(text: str, source: str | None = None) -> RunConfig:
    """Parse and validate TOML ``text`` (``source`` names it in error messages)."""
    where = source or "config"
    if text.startswith("\ufeff"):  # a UTF-8 byte-order mark (Windows editors) is not content
        text = text[1:]
    if len(text) > MAX_CONFIG_BYTES:
        raise InputError(f"{where}: the configuration is {len(text)} characters long; at most "
                         f"{MAX_CONFIG_BYTES} are read")
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise InputError(f"{where}: malformed TOML: arrays or tables nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", message)
        if m:
            detail = message[:m.start()].strip()
            raise InputError(f"{where}:{m.group(1)}: malformed TOML: {detail} "
                             f"(line {m.group(1)}, column {m.group(2)})") from None
        raise InputError(f"{where}: malformed TOML: {message}") from None
    return config_from_dict(data, text=text, source=source)


def load_config(path: str | Path | None) -> RunConfig:
    """Read the TOML file at ``path`` (None: the defaults) or a shipped example by name.

    ``path`` may name a shipped example (``case1``, ``case2``, ``case3``, ``table-4.2``) when no
    such file exists.
    """
    if path is None:
        return RunConfig()
    if str(path).strip() == "":
        raise InputError("config file name must not be empty")
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError(f"config file '{path}' is a symbolic link loop") from None
        if os.path.lexists(p):
            raise InputError(f"config file '{path}' is a symbolic link to "
                             f"'{os.readlink(p)}', which does not exist") from None
        if exc.errno not in (errno.ENOENT, errno.ENOTDIR):
            raise InputError(f"cannot read config file '{path}': {exc.strerror or exc}") from None
        example = example_path(str(path))
        if example is None:
            raise InputError(f"config file '{path}' does not exist (shipped examples: "
                             f"{', '.join(example_names())})") from None
        p, st = example, os.stat(example)
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a named pipe (FIFO)" if
                stat.S_ISFIFO(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode) or
                stat.S_ISBLK(st.st_mode) else "not a regular file")
        raise InputError(f"config file '{path}' is {kind}; give a TOML file")
    if st.st_size > MAX_CONFIG_BYTES:
        raise InputError(f"config file '{path}' is {st.st_size} bytes; at most {MAX_CONFIG_BYTES} "
                         "are read")
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
        text = raw.decode("utf-8")
    except OSError as exc:
        raise InputError(f"cannot read config file '{path}': {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"config file '{path}' is not UTF-8 text (byte {exc.start})") from None
    return load_config_text(text, source=p.name)


def example_names() -> list[str]:
    """Names of the example configurations shipped in ``gearctl/examples``."""
    return sorted(p.stem for p in (Path(__file__).parent / "examples").glob("*.toml"))


def example_path(name: str) -> Path | None:
    """The shipped example called ``name`` (with or without ``.toml``), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    if "/" in stem or "\\" in stem:
        return None
    p = Path(__file__).parent / "examples" / f"{stem}.toml"
    return p if p.exists() else None


# ---------------------------------------------------------------------------------------------
# dict forms, overrides (sweeps), template and reference
# ---------------------------------------------------------------------------------------------
def config_to_dict(cfg: RunConfig) -> dict[str, Any]:
    """Nested dict of SI values (None for unset optional pair keys)."""
    out: dict[str, Any] = {"name": cfg.name}
    for section in _ALL_SECTIONS:
        obj = getattr(cfg, section)
        if obj is None:  # an optional table that was not given
            continue
        out[section] = {f.name: (list(v) if isinstance(v := getattr(obj, f.name), tuple) else v)
                        for f in dataclasses.fields(obj)}
    return out


def flatten_config(cfg: RunConfig) -> dict[str, Any]:
    """``{"pair.module": 0.004, ...}``: one column per key (lists joined by ';')."""
    flat: dict[str, Any] = {}
    for section, table in config_to_dict(cfg).items():
        if not isinstance(table, dict):
            flat[section] = table
            continue
        for key, value in table.items():
            flat[f"{section}.{key}"] = ";".join(str(v) for v in value) if isinstance(value, list) else value
    return flat


def _raw_dict(cfg: RunConfig) -> dict[str, Any]:
    """Nested dict that :func:`config_from_dict` maps back to ``cfg`` (unset keys dropped)."""
    data = config_to_dict(cfg)
    if cfg.output_rate_auto:  # follows the pair and the reference: recomputed after overrides
        data["integrator"].pop("output_rate", None)
    for section, table in data.items():
        if not isinstance(table, dict):
            continue
        fields = {f.name: dict(f.metadata) for f in dataclasses.fields(_ALL_SECTIONS[section])}
        for key in list(table):
            value, meta = table[key], fields[key]
            if value is None:
                del table[key]
                continue
            kind = meta["kind"] if meta["kind"] != "list" else meta["item"]
            if kind in UNITS and kind != "dimensionless":
                unit = _si_unit(kind)
                if isinstance(value, list):
                    table[key] = [f"{v!r}{unit}" for v in value]
                else:
                    table[key] = f"{value!r}{unit}"
    return data


def _si_unit(kind: str) -> str:
    return next(u for u, factor in UNITS[kind].items() if factor == 1.0)


def apply_overrides(cfg: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """Return ``cfg`` with dotted-key ``overrides`` applied and validated again.

    Keys are ``"section.key"`` (``"load.torque"``, ``"controller.kp"``); ``"pair"`` or
    ``"pair.case"`` selects a built-in design and drops the other ``[pair]`` keys of ``cfg``.
    Values may be strings with units or numbers in the default unit.
    """
    data = _raw_dict(cfg)
    for dotted, value in overrides.items():
        if dotted in ("pair", "pair.case"):
            data["pair"] = {"case": value}
            continue
        section, _, key = dotted.partition(".")
        if section in _ROOT_KEYS and not key:
            data[section] = value
            continue
        if section not in _ALL_SECTIONS or not key:
            raise InputError(f"unknown config key '{dotted}' (use section.key, sections: "
                             f"{', '.join(_ALL_SECTIONS)})")
        data.setdefault(section, {})[key] = value
    return config_from_dict(data, source=cfg.source)


_TOML_ESCAPES = {"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r", '"': '\\"',
                 "\\": "\\\\"}


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string: every quote, backslash and control character escaped.

    A value written this way always reads back as the same string (issue 13.12: a name with
    ``"`` or a crafted name injecting a table, and ``C:\\temp\\new`` round-trip exactly).

    Raises
    ------
    InputError
        If ``text`` holds a lone surrogate (not a Unicode scalar value; TOML cannot hold it).
    """
    out = []
    for ch in str(text):
        code = ord(ch)
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:
            raise InputError(f"string {text!r} holds a lone surrogate U+{code:04X}; it cannot be "
                             "written to TOML")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(value: Any, meta: dict) -> str:
    kind = meta["kind"]
    if kind == "list":
        return "[" + ", ".join(_toml_value(v, {**meta, "kind": meta["item"]}) for v in value) + "]"
    if kind == "str":
        return toml_string(value)
    if kind == "bool":
        return "true" if value else "false"
    if kind == "int":
        return str(int(value))
    if kind == "float":
        return repr(float(value))
    # in the key's unit when that reads back to exactly the same float, else in SI with every bit
    unit = _unit_of(meta)
    shown = float(value) / UNITS[kind][unit]
    if shown * UNITS[kind][unit] == float(value) and math.isfinite(shown):
        return toml_string(f"{_short_repr(shown)}{unit}")
    return toml_string(f"{float(value)!r}{_si_unit(kind)}")


def _short_repr(x: float) -> str:
    """Shortest text that reads back as ``x`` (``4.0`` -> ``4``)."""
    text = repr(x)
    return text[:-2] if text.endswith(".0") else text


def _resolved_pair_defaults(case: str = "default") -> dict[str, Any]:
    from gearctl.catalog import get_case

    pair = get_case(case)
    p, g = pair.pinion, pair.gear
    return {"module": p.module, "teeth": p.teeth, "mate_teeth": g.teeth,
            "face_width": p.face_width, "pressure_angle": p.pressure_angle,
            "bore": p.bore_diameter, "mate_bore": g.bore_diameter,
            "profile_shift": p.profile_shift, "mate_profile_shift": g.profile_shift,
            "addendum": p.addendum_coefficient, "dedendum": p.dedendum_coefficient}


def config_template(cfg: RunConfig | None = None) -> str:
    """A complete, commented TOML file with every key (the defaults unless ``cfg`` is given)."""
    cfg = cfg or RunConfig()
    lines = ["# gearctl run configuration: every key with its default.",
             "# Values with units are strings (\"4mm\", \"20deg\", \"20N*m\");",
             "# a bare number is in the unit given in [brackets].", "",
             f"name = {toml_string(cfg.name)}", ""]
    pair_defaults = _resolved_pair_defaults(cfg.pair.case)
    for section, cls in _ALL_SECTIONS.items():
        obj = getattr(cfg, section)
        absent = obj is None  # an optional table not given: shown commented out
        c = "# " if absent else ""
        obj = cls() if absent else obj
        lines.append(f"{c}[{section}]  # {cls.__doc__.splitlines()[0].split(': ', 1)[-1]}")
        for f in dataclasses.fields(cls):
            meta = dict(f.metadata)
            value = getattr(obj, f.name)
            if value is None and section == "pair":
                value = pair_defaults.get(f.name)
            unit = _unit_of(meta)
            doc = meta["doc"] + (f" [{unit}]" if unit and meta["kind"] not in ("int", "float") else "")
            if value is None:
                lines.append(f"# {f.name} = ...  # {doc}")
            elif section == "integrator" and f.name == "output_rate" and cfg.output_rate_auto:
                lines.append(f"# {f.name} = {_toml_value(value, meta)}  # {doc} (this is the "
                             "default for this pair and reference)")
            else:
                lines.append(f"{c}{f.name} = {_toml_value(value, meta)}  # {doc}")
        lines.append("")
    return "\n".join(lines)


def reference_table() -> str:
    """Markdown table of every key: table, key, kind, default unit, default, meaning."""
    rows = ["| key | kind | bare-number unit | default | meaning |", "|---|---|---|---|---|"]
    cfg = RunConfig()
    pair_defaults = _resolved_pair_defaults()
    for section, cls in _ALL_SECTIONS.items():
        obj = getattr(cfg, section)
        obj = cls() if obj is None else obj
        for f in dataclasses.fields(cls):
            meta = dict(f.metadata)
            value = getattr(obj, f.name)
            if value is None and section == "pair":
                value = pair_defaults.get(f.name)
            shown = ("(unset)" if section in _OPTIONAL_SECTIONS else "(standard)") if value is None \
                else _toml_value(value, meta)
            if section == "integrator" and f.name == "output_rate":
                shown = "(from the pair)"
            kind = meta["kind"] if meta["kind"] != "list" else f"list of {meta['item']}"
            rows.append(f"| `{section}.{f.name}` | {kind} | {_unit_of(meta) or '-'} | `{shown}` | "
                        f"{meta['doc']} |")
    return "\n".join(rows)
