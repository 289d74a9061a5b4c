"""The thesis' case studies (chapter 7), robustness studies and the controller comparison.

>>> cfg = scenario(case=1, controller="pinion", controller_stiffness="harmonics:5", t_end=0.1)
>>> result = simulate(cfg)                                   # doctest: +SKIP
>>> table = compare_controllers(cases=(1, 2, 3), t_end=20.0)  # doctest: +SKIP

Every default comes from :mod:`gearctl.defaults`, the one set the CLI, the config and
``gearctl run`` read too (tests/test_defaults.py): the default pair (m 4 mm, 23/46 teeth), the
output-shaft law (``CONTROLLER``), the controller knowing the nominal load (``LOAD_KNOWLEDGE``),
the plant's true stiffness from ``PLANT_MODEL`` (the exact piecewise curve), the 2-DOF plant,
``T_END`` = 20 s from rest, the adaptive integrator (``METHOD`` = 'auto') at ``RTOL`` = 1e-6
(RK4 at ``DT`` = 1e-6 s with ``method='rk4'``), mesh damping ratio ``DAMPING_RATIO`` = 0.07,
PI gains Kp = 40, Ki = 4, and a storage rate that resolves the mesh frequency
(``output_rate=None``: :func:`gearctl.defaults.default_output_rate` of the pinion's teeth and
the top reference speed, chosen by the integrator). The controller knows the plant's stiffness
model unless ``controller_model`` says otherwise.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gearctl import defaults
from gearctl._io import atomic_write_text
from gearctl._validate import check_in, check_int, check_positive, check_range
from gearctl.errors import DivergenceError, InputError
from gearctl.models._common import spur_section  # a helical pair's transverse section
from gearctl.registry import PLANTS as _PLANT_REGISTRY
from gearctl.sim.closed_loop import LOAD_KNOWLEDGE, OUTPUT_NAMES, ClosedLoop, Plant, build_closed_loop
from gearctl.sim.controllers import (
    CONTROLLERS,
    PiecewiseStiffness,
    RecurrenceFourier,
    StiffnessSpec,
    default_gains,
    law_gains,
    make_controller,
    parse_stiffness_spec,
)
from gearctl.sim.integrate import INTEGRATORS, IntegrationOutput, integrate
from gearctl.sim.loads import Load, case_load, constant_load
from gearctl.sim.reference import AccelerationProfile, Reference, default_profile
from gearctl.sim.result import EXTREME_NAMES, SimulationResult

__all__ = [
    "PLANTS",
    "ComparisonTable",
    "SimulationConfig",
    "build_loop",
    "build_plant",
    "compare_controllers",
    "robustness_study",
    "scenario",
    "simulate",
    "static_gear_lag",
]

#: The registry's plants, a live view (a new plant also needs its branch in _plant_and_system).
PLANTS = _PLANT_REGISTRY.live_names()
#: Limits of the integrator settings a scenario accepts (beyond them a run is meaningless or
#: would not end): RK4 step [s], horizon [s], relative tolerance of the adaptive integrator [-].
DT_RANGE = (1e-9, 1e-3)
T_END_MAX = 1e4
RTOL_RANGE = (1e-12, 1e-3)
#: Initial states: at rest, statically preloaded or with zero mesh deflection.
INITIAL_STATES = ("static", "unloaded")
#: The thesis' quoted transmission errors of case 1-3 at 1, 10 and 15 s [rad] (chapter 7.3).
THESIS_TE = {1: (0.4e-4, 0.005e-4, 0.001e-4), 2: (0.3e-4, 0.01e-4, 0.002e-4),
             3: (0.3e-4, 0.015e-4, 0.0025e-4)}


@dataclass(frozen=True)
class SimulationConfig:
    """Everything that defines one closed-loop run (build with :func:`scenario`).

    Attributes
    ----------
    case : int or None
        Thesis load case 1, 2 or 3 (None when ``load`` is given).
    controller : str
        'baseline', 'pinion' or 'gear'.
    controller_stiffness : str
        The controller's stiffness knowledge: 'full', 'harmonics:N', 'scale:F', 'phase:PHI'
        (combinable with commas).
    plant : str
        '2dof' or '6dof'.
    plant_model, controller_model : str
        Stiffness models of the true plant and of the controller (``mesh_stiffness`` names);
        ``controller_model=None`` means the plant's.
    load : Load
        The true load torque T2(t).
    load_knowledge : str
        'known', 'nominal' or 'estimated'.
    gains : tuple of float or None
        Error-dynamics gains [K0..K_{r-1}] (None: from ``kp``, ``ki``; see ``default_gains``).
    kp, ki : float
        PI gains of the thesis' error dynamics [1/s], [1/s^2].
    damping_ratio : float
        Mesh damping ratio of the plant and controller models [-].
    method, dt, t_end, output_rate, rtol : integrator settings [-, s, s, Hz, -];
        ``output_rate=None`` is the storage rate :func:`gearctl.defaults.default_output_rate`
        (at least 10 samples per mesh period at the top reference speed; the integrator picks it).
    settling : float
        Settling time after the run-up before the steady window starts [s].
    pair : GearPair
    profile : AccelerationProfile
    plant_stiffness, controller_stiffness_curve : MeshStiffness or None
        Explicit curves (override ``plant_model``/``controller_model``).
    x0 : tuple of float or None
        Initial plant state (overrides ``initial``).
    controller_dof : str
        Model the laws are derived on: '2dof' (the thesis') or '6dof' (only with the 6-DOF
        plant; the law then measures all 12 states).
    initial : str
        'static' (default): at rest with the mesh statically deflected by the initial load, so
        nothing accelerates at t = 0; 'unloaded': at rest with zero deflection, so the load
        jerks the gear backwards at t = 0 (for the gear law this is an initial error
        e'' = T2/J2 that its slow pole -0.1 1/s then carries for tens of seconds).
    label : str
    """

    case: int | None = 1
    controller: str = defaults.CONTROLLER
    controller_stiffness: str = "full"
    plant: str = defaults.PLANT
    plant_model: str = defaults.PLANT_MODEL
    controller_model: str | None = None
    load: Load | None = None
    load_knowledge: str = defaults.LOAD_KNOWLEDGE
    gains: tuple[float, ...] | None = None
    kp: float = 40.0
    ki: float = 4.0
    damping_ratio: float = defaults.DAMPING_RATIO
    method: str = defaults.METHOD
    dt: float = defaults.DT
    t_end: float = defaults.T_END
    output_rate: float | None = None
    rtol: float = defaults.RTOL
    settling: float = 1.0
    pair: Any = None
    profile: AccelerationProfile | None = None
    plant_stiffness: Any = field(default=None, repr=False)
    controller_stiffness_curve: Any = field(default=None, repr=False)
    x0: tuple[float, ...] | None = None
    initial: str = "static"
    controller_dof: str = "2dof"
    observer_bandwidth: float = 200.0
    label: str = ""

    def evolve(self, **changes: Any) -> SimulationConfig:
        """A copy with ``changes`` applied (validated again)."""
        base = _config_kwargs(self)
        if "label" not in changes:
            base["label"] = ""  # regenerated from the new settings
        return scenario(**{**base, **changes})

    def summary(self) -> dict[str, Any]:
        """JSON-able description."""
        return {
            "case": self.case, "controller": self.controller,
            "controller_stiffness": self.controller_stiffness, "plant": self.plant,
            "plant_model": getattr(self.plant_stiffness, "model", self.plant_model),
            "controller_model": getattr(self.controller_stiffness_curve, "model",
                                        self.controller_model or self.plant_model),
            "load": self.load.summary() if self.load is not None else None,
            "load_knowledge": self.load_knowledge,
            "gains": list(self._gains()), "damping_ratio": self.damping_ratio,
            "method": self.method, "dt_s": self.dt, "t_end_s": self.t_end,
            "output_rate_Hz": self.output_rate, "rtol": self.rtol, "settling_s": self.settling,
            "initial": self.initial, "controller_dof": self.controller_dof,
            "label": self.label,
        }

    def _gains(self) -> tuple[float, ...]:
        if self.gains is not None:
            return law_gains(self.controller, self.gains)
        return default_gains(self.controller, self.kp, self.ki)


def _config_kwargs(cfg: SimulationConfig) -> dict[str, Any]:
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}


def scenario(case: int | None = 1, controller: str = defaults.CONTROLLER,
             controller_stiffness: Any = "full", plant: str = defaults.PLANT,
             **kwargs: Any) -> SimulationConfig:
    """A named scenario: thesis load ``case``, ``controller``, its stiffness knowledge, ``plant``.

    Parameters
    ----------
    case : int or None
        1 constant 20 N*m, 2 sinusoidal 19-21 N*m at 1 Hz, 3 random 19-21 N*m held 10 ms.
    controller : str
        'baseline', 'pinion' (the thesis' law) or 'gear' (output-shaft law).
    controller_stiffness : str or MeshStiffness
        'full' | 'harmonics:N' | 'scale:F' | 'phase:PHI' (comma-combinable), or the curve the
        controller knows (then 'full').
    plant : str
        '2dof' or '6dof'.
    **kwargs
        Any other :class:`SimulationConfig` field (``t_end``, ``dt``, ``method``, ``load``,
        ``load_knowledge``, ``plant_model``, ``controller_model``, ``pair``, ``plant_stiffness``
        (a MeshStiffness or a model name) ...). ``integrator`` is accepted for ``method``.
    """
    check_in("controller", controller, CONTROLLERS)
    check_in("plant", plant, PLANTS)
    if "integrator" in kwargs:
        kwargs["method"] = kwargs.pop("integrator")
    if not isinstance(controller_stiffness, str) and controller_stiffness is not None and not isinstance(
            controller_stiffness, StiffnessSpec):
        kwargs["controller_stiffness_curve"] = controller_stiffness
        controller_stiffness = "full"
    spec = parse_stiffness_spec(controller_stiffness)
    ps = kwargs.get("plant_stiffness")
    if isinstance(ps, str):
        kwargs["plant_model"] = kwargs.pop("plant_stiffness")
    load = kwargs.get("load")
    t_end = check_range("t_end", kwargs.get("t_end", defaults.T_END), 0.0, T_END_MAX, "s",
                        low_inclusive=False)
    kwargs["t_end"] = t_end
    if load is None:
        if case is None:
            raise InputError("give a load case (1, 2, 3) or a 'load'")
        kwargs["load"] = case_load(check_int("case", case, 1, 3), duration=max(t_end, 0.01),
                                   seed=int(kwargs.pop("seed", 0)))
    elif isinstance(load, (int, float)) and not isinstance(load, bool):
        kwargs["load"] = constant_load(float(load))
        case = None
    elif not isinstance(load, Load):
        raise InputError(f"'load' must be a gearctl.sim.loads.Load or a number [N*m] "
                         f"(got {type(load).__name__})")
    kwargs.pop("seed", None)
    lk = kwargs.get("load_knowledge", defaults.LOAD_KNOWLEDGE)
    lk = "known" if lk == "exact" else lk
    check_in("load_knowledge", lk, LOAD_KNOWLEDGE)
    kwargs["load_knowledge"] = lk
    check_in("method", kwargs.get("method", defaults.METHOD), INTEGRATORS)
    dt = kwargs["dt"] = check_range("dt", kwargs.get("dt", defaults.DT), *DT_RANGE, "s")
    if dt > t_end and kwargs.get("method", defaults.METHOD) == "rk4":
        raise InputError(f"'dt' = {dt!r} s must not exceed 't_end' = {t_end!r} s")
    if kwargs.get("output_rate") is not None:
        kwargs["output_rate"] = check_positive("output_rate", kwargs["output_rate"], "Hz")
    kwargs["rtol"] = check_range("rtol", kwargs.get("rtol", defaults.RTOL), *RTOL_RANGE)
    if "damping_ratio" in kwargs:
        kwargs["damping_ratio"] = check_range("damping_ratio", kwargs["damping_ratio"], 0.0, 1.0,
                                              high_inclusive=False)
    check_in("initial", kwargs.get("initial", "static"), INITIAL_STATES)
    if kwargs.get("pair") is None:
        from gearctl.catalog import default_pair

        kwargs["pair"] = default_pair()
    if kwargs.get("profile") is None:
        kwargs["profile"] = default_profile()
    if kwargs.get("gains") is not None:
        kwargs["gains"] = law_gains(controller, kwargs["gains"])
    if kwargs.get("x0") is not None:
        kwargs["x0"] = tuple(float(v) for v in kwargs["x0"])
    names = {f.name for f in dataclasses.fields(SimulationConfig)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise InputError(f"unknown scenario setting(s) {', '.join(unknown)} "
                         f"(valid: {', '.join(sorted(names))})")
    cfg = SimulationConfig(case=case, controller=controller, controller_stiffness=spec.label,
                           plant=plant, **kwargs)
    if not cfg.label:
        cfg = dataclasses.replace(cfg, label=_label(cfg))
    return cfg


def _label(cfg: SimulationConfig) -> str:
    case = f"case {cfg.case}" if cfg.case is not None else (cfg.load.label if cfg.load else "load")
    return (f"{case}, {cfg.controller} law, controller stiffness {cfg.controller_stiffness}, "
            f"{cfg.plant} plant")


# ------------------------------------------------------------------------------ building
@functools.lru_cache(maxsize=32)
def _stiffness(pair: Any, model: str) -> Any:
    import warnings

    from gearctl.stiffness import mesh_stiffness

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mesh_stiffness(pair, model=model)


def _curve(explicit: Any, pair: Any, model: str) -> Any:
    if explicit is not None:
        return explicit
    return _stiffness(pair, model)


def plant_stiffness_model(curve: Any) -> Any:
    """The plant's CasADi stiffness: a MeshStiffness as a lookup, a FourierSeries through the
    recurrence form, anything with ``casadi(theta, phase)`` and ``mean`` as it is."""
    if hasattr(curve, "fourier") and hasattr(curve, "breaks"):
        return PiecewiseStiffness(curve)
    if hasattr(curve, "truncated") and hasattr(curve, "cos"):
        return RecurrenceFourier(curve)
    if hasattr(curve, "casadi") and hasattr(curve, "mean"):
        return curve
    raise InputError(f"'plant_stiffness' must be a MeshStiffness, a FourierSeries or a model name "
                     f"(got {type(curve).__name__})")


def build_plant(cfg: SimulationConfig) -> Plant:
    """The true plant of ``cfg``: pair2dof (or pair6dof) with the exact piecewise stiffness."""
    return _plant_and_system(cfg)[0]


def _plant_and_system(cfg: SimulationConfig, symbolic_constants: bool = False) -> tuple[Plant, Any]:
    # symbolic_constants (2-DOF only): J1, J2, r1, r2, c_m are parameters (gearctl.sim.shared)
    curve = _curve(cfg.plant_stiffness, cfg.pair, cfg.plant_model)
    look = plant_stiffness_model(curve)
    if cfg.plant == "2dof":
        from gearctl.models import pair2dof

        system = pair2dof(cfg.pair, look, damping_ratio=cfg.damping_ratio, output="pinion",
                          symbolic_constants=symbolic_constants)
        index = {"theta1": 0, "theta2": 1, "omega1": 2, "omega2": 3}
    else:
        try:
            from gearctl.models import pair6dof
        except ImportError as exc:
            raise InputError("plant '6dof' needs gearctl.models.pair6dof, which is not available "
                             f"({exc})") from None
        system = pair6dof(cfg.pair, look, damping_ratio=cfg.damping_ratio, output="pinion")
        names = list(system.state_names) if hasattr(system, "state_names") else []
        index = _index_6dof(system, names)
    names = list(system.param_names)
    load_index = names.index("T2")
    mesh_force = system.metadata["mesh_force"]
    key = {"plant": cfg.plant, "stiffness": look.key() if hasattr(look, "key") else repr(look),
           "damping_ratio": cfg.damping_ratio}
    breaks = tuple(getattr(look, "breaks", ()) or ()) if isinstance(look, PiecewiseStiffness) else ()
    plant = Plant(system.dynamics, np.asarray(system.param_values, dtype=float), load_index, index,
                  mesh_force, spur_section(cfg.pair), cfg.plant, key, breaks,
                  float(getattr(look, "period", 0.0)))
    return plant, system


def _index_6dof(system: Any, names: list[str]) -> dict[str, int]:
    meta = getattr(system, "metadata", {})
    if "state_index" in meta:
        return dict(meta["state_index"])
    f = system.f
    qn = list(system.names)
    out = {}
    for key, cands in (("theta1", ("theta1",)), ("theta2", ("theta2",))):
        for c in cands:
            if c in qn:
                out[key] = qn.index(c)
    if len(out) != 2:
        raise InputError(f"cannot find theta1/theta2 among the 6-DOF coordinates {qn}")
    out["omega1"] = f + out["theta1"]
    out["omega2"] = f + out["theta2"]
    return out


def build_loop(cfg: SimulationConfig) -> ClosedLoop:
    """Plant + controller + reference + load of ``cfg`` as one closed loop."""
    plant, system = _plant_and_system(cfg)
    ctrl_curve = cfg.controller_stiffness_curve
    if ctrl_curve is None:
        ctrl_curve = _curve(None, cfg.pair, cfg.controller_model or cfg.plant_model) \
            if cfg.controller_model else _curve(cfg.plant_stiffness, cfg.pair, cfg.plant_model)
    if cfg.controller_dof == "6dof" and cfg.plant != "6dof":
        raise InputError("'controller_dof' = '6dof' needs plant='6dof' (the law measures all 12 states)")
    controller = make_controller(cfg.controller, cfg.pair, ctrl_curve, cfg.controller_stiffness,
                                 gains=cfg._gains(), damping_ratio=cfg.damping_ratio,
                                 model_dof=cfg.controller_dof)
    T2_0 = float(cfg.load.evaluate(0.0))
    gear_offset = 0.0
    if cfg.controller == "gear":
        # the gear law tracks theta2: refer it to the statically deflected mesh (module docstring
        # of gearctl.sim.reference), with the lag the controller's own model predicts
        scale = parse_stiffness_spec(cfg.controller_stiffness).scale
        gear_offset = static_gear_lag(ctrl_curve, cfg.pair, float(cfg.load.nominal), scale)
    reference = Reference(cfg.profile, cfg.pair.gear_ratio, gear_offset)
    if cfg.x0 is not None:
        x0 = cfg.x0
    elif cfg.initial == "static":
        from gearctl.models import operating_point

        x0 = tuple(operating_point(system, pinion_speed=0.0, load_torque=T2_0)[0].tolist())
    else:
        x0 = None
    return build_closed_loop(plant, controller, reference, cfg.load, cfg.load_knowledge,
                             cfg.observer_bandwidth, x0)


def static_gear_lag(curve: Any, pair: Any, load_torque: float, scale: float = 1.0,
                    n_samples: int = 8192) -> float:
    """Mean lag of the gear behind its rigid kinematic image under a constant load [rad].

    At constant speed the mesh force is F = T2/rb2 and the mesh deflects by F/k(theta) along
    the line of action, so the gear lags by T2/(rb2^2 k(theta)) rad; its mean is
    T2 <1/k> / rb2^2 with <1/k> the mean compliance (harmonic mean of k), not T2/(rb2^2 <k>):
    9 % more for the default pair's energy-foundation curve (docs/design.md). The static
    transmission error te = theta2 - theta1/i is minus this lag.

    Parameters
    ----------
    curve : MeshStiffness or FourierSeries
        Stiffness curve (anything with ``evaluate(theta)`` and ``period``) [N/m].
    pair : GearPair
        The pair (gear base radius rb2).
    load_torque : float
        Load torque T2 on the gear [N*m].
    scale : float
        Factor on k [-] (a controller's ``scale:F`` knowledge).
    n_samples : int
        Uniform samples of the curve over one mesh period.
    """
    P = float(curve.period)
    theta = (np.arange(n_samples) + 0.5) * (P / n_samples)  # midpoints: no sample on a break
    k = scale * np.asarray(curve.evaluate(theta), dtype=float)
    if not np.all(np.isfinite(k)) or np.any(k <= 0):
        raise InputError("the stiffness curve must be finite and > 0 N/m over its period")
    return float(load_torque * np.mean(1.0 / k) / spur_section(pair).gear.base_radius**2)


# ------------------------------------------------------------------------------ running
def result_from_output(loop: ClosedLoop, out: IntegrationOutput, cfg: SimulationConfig | None = None,
                       label: str = "") -> SimulationResult:
    """Turn the integrator's raw output into a :class:`SimulationResult`."""
    idx = loop.plant.index
    pair = loop.plant.pair
    x = out.x
    y = loop.outputs(out.t, x) if out.t.size else np.zeros((len(OUTPUT_NAMES), 0))
    row = {name: y[i] for i, name in enumerate(OUTPUT_NAMES)}
    th1, th2 = x[idx["theta1"]], x[idx["theta2"]]
    signals = {
        "theta1": th1, "theta2": th2, "omega1": x[idx["omega1"]], "omega2": x[idx["omega2"]],
        "alpha1": row["alpha1"], "alpha2": row["alpha2"], "torque": row["torque"],
        "mesh_force": row["mesh_force"], "load": row["load"], "load_estimate": row["load_estimate"],
        "theta1_ref": row["theta1_ref"], "omega1_ref": row["omega1_ref"],
        "alpha1_ref": row["alpha1_ref"], "omega2_ref": row["omega1_ref"] / pair.gear_ratio,
        "te": th2 - th1 / pair.gear_ratio,
        "te_loa": pair.gear.base_radius * th2 - pair.pinion.base_radius * th1,
        "tracking_error": row["theta1_ref"] - th1,
    }
    n_e = len(EXTREME_NAMES)
    extremes = {name: np.vstack([out.extremes[i], out.extremes[n_e + i]])
                for i, name in enumerate(EXTREME_NAMES)}
    run_up = float(loop.reference.profile.end_of_motion_change)
    settling = cfg.settling if cfg is not None else 1.0
    info = {
        "label": label or (cfg.label if cfg is not None else ""),
        "steps": int(out.steps), "rejected_steps": int(out.rejected),
        "wall_time_s": float(out.wall_time), "compile_time_s": float(out.compile_time),
        "steps_per_s": float(out.steps / out.wall_time) if out.wall_time > 0 else math.nan,
        "method": out.method, "dt_s": float(out.dt), "t_end_s": float(out.t[-1]) if out.t.size else 0.0,
        "output_rate_Hz": float(1.0 / (out.t[1] - out.t[0])) if out.t.size > 1 else math.nan,
        "interrupted": bool(out.interrupted), "steady_start_s": run_up + settling,
        "ripple_window_s": 0.01,
        "static_mesh_force_N": float(loop.load.nominal) / pair.gear.base_radius,
        "rb1_m": pair.pinion.base_radius, "rb2_m": pair.gear.base_radius,
    }
    if cfg is not None:
        info["config"] = cfg.summary()
    return SimulationResult(out.t, signals, extremes, info, **out.result_extras())


def simulate(config: SimulationConfig | None = None, *,
             builder: Callable[[SimulationConfig], ClosedLoop] | None = None,
             **kwargs: Any) -> SimulationResult:
    """Run one closed-loop simulation.

    Parameters
    ----------
    config : SimulationConfig, optional
        From :func:`scenario`; or pass :func:`scenario`'s keyword arguments directly
        (``simulate(case=2, controller="gear", t_end=1.0)``). The keywords ``plant_stiffness`` and
        ``controller_stiffness`` also accept MeshStiffness curves.
    builder : callable, optional
        ``cfg -> ClosedLoop`` instead of :func:`build_loop`, e.g. :func:`gearctl.sim.shared.loop_for`
        (gains, damping and controller stiffness scale as runtime numbers: one compiled library
        for every such variant; the same numbers to round-off).

    Returns
    -------
    SimulationResult
        With ``info["interrupted"] = True`` if Ctrl-C stopped the run (partial result).

    Raises
    ------
    DivergenceError
        With ``.time`` and ``.partial`` (a SimulationResult up to the divergence).
    """
    if config is None:
        config = scenario(**kwargs)
    elif kwargs:
        config = config.evolve(**kwargs)
    t0 = _time.perf_counter()
    loop = (builder or build_loop)(config)
    build_time = _time.perf_counter() - t0
    rate = {} if config.output_rate is None else {"output_rate": config.output_rate}
    try:
        out = integrate(loop, t_end=config.t_end, method=config.method, dt=config.dt,
                        rtol=config.rtol, desc=f"simulate {config.controller}", **rate)
    except DivergenceError as exc:
        if isinstance(exc.partial, IntegrationOutput) and exc.partial.t.size > 1:
            exc.partial = result_from_output(loop, exc.partial, config)
        raise
    result = result_from_output(loop, out, config)
    result.info["build_time_s"] = build_time
    return result


# ------------------------------------------------------------------------------ studies
#: Columns of the comparison and robustness tables: (summary key, header, format).
TABLE_COLUMNS = (
    ("gear_speed_ripple_p2p_rad_per_s", "gear speed ripple p2p [rad/s]", "{:.3g}"),
    ("gear_speed_ripple_rms_rad_per_s", "ripple RMS [rad/s]", "{:.3g}"),
    ("gear_speed_error_max_rad_per_s", "max gear speed error [rad/s]", "{:.3g}"),
    ("te_steady_p2p_rad", "TE p2p [rad]", "{:.3g}"),
    ("te_steady_mean_rad", "TE mean [rad]", "{:.3g}"),
    ("peak_input_torque_N_m", "peak T1 [N m]", "{:.3g}"),
    ("rms_input_torque_N_m", "RMS T1 [N m]", "{:.3g}"),
    ("dynamic_factor", "dyn. factor [-]", "{:.3f}"),
    ("pinion_tracking_error_max_rad", "max pinion error [rad]", "{:.3g}"),
)


@dataclass
class ComparisonTable:
    """Rows of metrics, one per run (case x controller, or robustness variant).

    Attributes
    ----------
    rows : list of dict
        ``case``, ``controller``, ``variant`` and the summary metrics of each run (NaN entries and
        an ``error`` text for a run that diverged).
    results : dict
        The SimulationResult of each row, keyed by (case, controller, variant).
    """

    rows: list[dict[str, Any]]
    results: dict[tuple[Any, ...], SimulationResult] = field(default_factory=dict, repr=False)
    title: str = ""

    def best(self, case: int | None = None, key: str = "gear_speed_ripple_p2p_rad_per_s") -> dict[str, Any]:
        """The row with the smallest ``key`` (among ``case`` if given)."""
        rows = [r for r in self.rows if (case is None or r["case"] == case)
                and r.get(key) is not None and math.isfinite(r.get(key, math.nan))]
        if not rows:
            raise InputError(f"no finite {key!r} in the table")
        return min(rows, key=lambda r: r[key])

    def to_markdown(self, columns: Sequence[tuple[str, str, str]] = TABLE_COLUMNS) -> str:
        """A Markdown table."""
        head = ["case", "controller", "variant"] + [c[1] for c in columns]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in self.rows:
            cells = [str(r.get("case", "")), str(r.get("controller", "")), str(r.get("variant", ""))]
            for k, _, fmt in columns:
                v = r.get(k)
                cells.append("diverged" if r.get("error") else
                             (fmt.format(v) if isinstance(v, (int, float)) and math.isfinite(v) else "-"))
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def to_csv(self, path: str | Path) -> Path:
        """Write the rows as CSV (atomic)."""
        import csv
        import io

        keys: list[str] = []
        for r in self.rows:
            keys += [k for k in r if k not in keys and not isinstance(r[k], (dict, list))]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in self.rows:
            w.writerow(r)
        return atomic_write_text(path, buf.getvalue())

    def summary(self) -> dict[str, Any]:
        """JSON-able rows."""
        return {"title": self.title, "rows": [{k: v for k, v in r.items() if not isinstance(v, dict)}
                                              for r in self.rows]}

    def plot(self, ax: Any = None) -> Any:
        """Gear-speed ripple and RMS input torque per row."""
        from gearctl.report.plot_sim import plot_controller_comparison

        return plot_controller_comparison(self, ax=ax)


def _row(case: Any, controller: str, variant: str, cfg: SimulationConfig) -> tuple[dict[str, Any], Any]:
    row: dict[str, Any] = {"case": case, "controller": controller, "variant": variant}
    try:
        res = simulate(cfg)
    except DivergenceError as exc:
        row.update(error=str(exc), diverged_at_s=exc.time)
        return row, exc.partial
    s = res.summary()
    row.update({k: v for k, v in s.items() if not isinstance(v, (dict, list))})
    return row, res


def compare_controllers(cases: Sequence[int] = (1, 2, 3), controllers: Sequence[str] = CONTROLLERS,
                        keep_results: bool = False, **common: Any) -> ComparisonTable:
    """The three controllers side by side on each load case (the headline table).

    Parameters
    ----------
    cases : sequence of int
        Thesis load cases.
    controllers : sequence of str
        Controllers to compare.
    keep_results : bool
        Keep every SimulationResult in ``table.results`` (memory: ~25 MB per 20 s run).
    **common
        Settings passed to :func:`scenario` for every run (``t_end``, ``dt``, ``method``, ...);
        ``gains`` may be a dict controller -> gains (the laws have different relative degrees).

    Returns
    -------
    ComparisonTable
        One row per (case, controller); a diverged run has an ``error`` entry.
    """
    rows, results = [], {}
    per_gains = common.pop("gains", None)
    for case in cases:
        for ctrl in controllers:
            g = per_gains.get(ctrl) if isinstance(per_gains, dict) else per_gains
            cfg = scenario(case=case, controller=ctrl, gains=g, **common)
            row, res = _row(case, ctrl, cfg.controller_stiffness, cfg)
            rows.append(row)
            if keep_results and res is not None:
                results[(case, ctrl, row["variant"])] = res
    return ComparisonTable(rows, results, "controller comparison")


#: Robustness variants: (name, scenario changes).
ROBUSTNESS_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("full", {"controller_stiffness": "full"}),
    ("harmonics:3", {"controller_stiffness": "harmonics:3"}),
    ("harmonics:5", {"controller_stiffness": "harmonics:5"}),
    ("scale:0.95", {"controller_stiffness": "scale:0.95"}),
    ("scale:1.05", {"controller_stiffness": "scale:1.05"}),
    ("phase:0.01", {"controller_stiffness": "phase:0.01"}),
    ("unexpected load 25 N*m", {"load": 25.0, "load_knowledge": "nominal"}),
    ("unexpected load, observer", {"load": 25.0, "load_knowledge": "estimated"}),
)


def robustness_study(case: int = 1, controllers: Sequence[str] = ("pinion", "gear"),
                     variants: Sequence[tuple[str, dict[str, Any]]] = ROBUSTNESS_VARIANTS,
                     keep_results: bool = False, **common: Any) -> ComparisonTable:
    """Robustness of the model-based laws to the controller's knowledge (thesis chapter 7).

    Variants: full model, 3 and 5 Fourier harmonics, stiffness scaled by 1 -/+ 5 %, a phase error
    phi1 = 0.01 rad, and an unexpected load (true 25 N*m, the controller assumes the nominal
    20 N*m; then the same with the disturbance observer). The unexpected-load rows keep the load
    of ``case`` for its nominal value only.
    """
    rows, results = [], {}
    per_gains = common.pop("gains", None)
    for ctrl in controllers:
        for name, changes in variants:
            g = per_gains.get(ctrl) if isinstance(per_gains, dict) else per_gains
            kw = {**common, "gains": g, **changes}
            if "load" in changes:
                load = constant_load(float(changes["load"]))
                load = dataclasses.replace(load, nominal=20.0, label=f"constant {changes['load']:g} N*m")
                kw["load"] = load
                cfg = scenario(case=None, controller=ctrl, **kw)
            else:
                cfg = scenario(case=case, controller=ctrl, **kw)
            row, res = _row(case, ctrl, name, cfg)
            rows.append(row)
            if keep_results and res is not None:
                results[(case, ctrl, name)] = res
    return ComparisonTable(rows, results, f"robustness, case {case}")


def thesis_te_table(results: dict[int, SimulationResult]) -> str:
    """Markdown: TE at 1, 10, 15 s per case next to the thesis' quoted values."""
    lines = ["| case | t [s] | thesis |TE| [rad] | gearctl TE [rad] |", "|---|---|---|---|"]
    for case, res in sorted(results.items()):
        for t, ref in zip((1.0, 10.0, 15.0), THESIS_TE.get(case, (math.nan,) * 3)):
            lines.append(f"| {case} | {t:g} | {ref:.3g} | {res.te_at(t):.3g} |")
    return "\n".join(lines) + "\n"
