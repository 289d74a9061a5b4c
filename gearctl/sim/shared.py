"""Closed loops whose varying numbers are runtime inputs: one compiled library per structure.

:func:`gearctl.sim.cases.build_loop` bakes every number into the CasADi graph, so the compiled
code of a loop (keyed by the graph's serialization, :mod:`gearctl.symbolic.codegen`) changes
with the gains, the mesh damping and the controller's stiffness scale, and a verdict matrix of
27 such variants per law and plant model compiles 27 libraries. :func:`build_shared_loop` builds
the same loop with those numbers as *runtime* values instead
(:class:`~gearctl.sim.closed_loop.RuntimeParams`, carried as constant states):

* the error-dynamics gains ``K0 ... K_{r-1}`` (and the gear law's integral gain);
* the plant's mesh damping c_m [N*s/m] (from the damping ratio);
* the controller model's mesh damping c_m and its stiffness scale ``s`` (``scale:F``);
* the gear law's reference offset (the static lag its own model predicts) [rad];
* the mean (and amplitude) of a constant or sinusoidal load and the nominal load the controller
  assumes [N*m] (a random or tabulated load stays in the graph).

What stays in the graph -- the *structure* -- is the law, the plant and controller stiffness
curves (their model and content), ``harmonics:N`` and ``phase:PHI`` knowledge, the load's time
dependence (constant, a sinusoid of its frequency and phase, or its table), its knowledge, the
reference profile, the pair and the initial-state rule. Every loop of one structure has the same
right-hand side, hence the same compiled library; within one process the graph itself is built
once per structure (and thread) and reused (``ClosedLoop.compiled`` is shared, so the compiled
functions are loaded once), only the numbers change.

The numbers equal :func:`build_loop`'s to round-off (the same operations on the same values;
tests/sim/test_closed_loop_shared.py compares the two for every law). Supported: the 2-DOF plant
with a 2-DOF law (:func:`shared_unsupported` says why not otherwise; :func:`loop_for` then falls
back to :func:`build_loop`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from gearctl.sim.closed_loop import ClosedLoop, Controller, RuntimeParams, build_closed_loop, initial_state

__all__ = ["build_shared_loop", "clear_memo", "loop_for", "shared_unsupported", "structure_key"]

#: Loops (structures) kept per process for reuse.
MEMO_SIZE = 24
_MEMO: OrderedDict[str, tuple[ClosedLoop, Any]] = OrderedDict()
_LOCK = threading.Lock()


def clear_memo() -> None:
    """Forget the loops built in this process."""
    with _LOCK:
        _MEMO.clear()


def shared_unsupported(cfg: Any) -> str | None:
    """Why ``cfg`` cannot be built by :func:`build_shared_loop` (None when it can)."""
    if cfg.plant != "2dof":
        return f"plant {cfg.plant!r} (only the 2-DOF plant)"
    if cfg.controller_dof != "2dof":
        return f"controller_dof {cfg.controller_dof!r} (only 2-DOF laws)"
    for curve in (cfg.plant_stiffness, cfg.controller_stiffness_curve):
        if curve is not None and _curve_digest(curve) is None:
            return f"a stiffness curve of type {type(curve).__name__} (no content key)"
    return None


def _curve_digest(curve: Any) -> str | None:
    """Content hash of a MeshStiffness (angles, values, breaks, model) or a FourierSeries."""
    h = hashlib.sha256()
    if hasattr(curve, "theta") and hasattr(curve, "k"):
        parts = (curve.theta, curve.k, np.asarray(getattr(curve, "breaks", ()) or (), dtype=float))
        h.update(str(getattr(curve, "model", "")).encode())
    elif hasattr(curve, "cos") and hasattr(curve, "sin") and hasattr(curve, "mean"):
        parts = (np.atleast_1d(curve.mean), curve.cos, curve.sin)
        h.update(b"fourier")
    else:
        return None
    h.update(repr(float(curve.period)).encode())
    for a in parts:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
        h.update(b"|")
    return h.hexdigest()


def structure_key(cfg: Any) -> str:
    """SHA-256 of everything in ``cfg`` that is part of the graph (module docstring): two configs
    with the same key differ only in runtime numbers."""
    from gearctl.sim.controllers import parse_stiffness_spec

    spec = parse_stiffness_spec(cfg.controller_stiffness)
    desc = {
        "controller": cfg.controller, "harmonics": spec.harmonics, "phase": spec.phase,
        "plant": cfg.plant, "controller_dof": cfg.controller_dof,
        "plant_curve": _curve_digest(cfg.plant_stiffness) if cfg.plant_stiffness is not None
        else ["model", cfg.plant_model],
        "controller_curve": _curve_digest(cfg.controller_stiffness_curve)
        if cfg.controller_stiffness_curve is not None else ["model", cfg.controller_model],
        "load": _load_structure(cfg.load), "load_knowledge": cfg.load_knowledge,
        "observer_bandwidth": cfg.observer_bandwidth, "initial": cfg.initial, "x0": cfg.x0,
        "profile": cfg.profile.summary(), "pair": repr(cfg.pair), "n_gains": len(cfg._gains()),
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True, default=repr).encode()).hexdigest()


#: Load kinds whose mean (and amplitude) are runtime numbers.
RUNTIME_LOADS = ("constant", "sinusoid")


def _load_structure(load: Any) -> Any:
    """The load's part of the structure: without mean, amplitude and nominal for
    :data:`RUNTIME_LOADS` (the time-dependence stays)."""
    key = dict(load.key())
    if load.kind in RUNTIME_LOADS:
        for k in ("mean", "amplitude", "nominal", "label"):
            key.pop(k, None)
        key["amplitude_is_zero"] = load.kind == "sinusoid" and float(load.amplitude) == 0.0
    return key


def _controller_curve(cfg: Any) -> Any:
    from gearctl.sim.cases import _curve

    if cfg.controller_stiffness_curve is not None:
        return cfg.controller_stiffness_curve
    if cfg.controller_model:
        return _curve(None, cfg.pair, cfg.controller_model)
    return _curve(cfg.plant_stiffness, cfg.pair, cfg.plant_model)


def _damping(system: Any, damping_ratio: float, k_mean: float) -> float:
    """c_m of a 2-DOF model exactly as :func:`gearctl.models.pair2dof` computes it [N*s/m]."""
    from gearctl.models._common import mesh_damping

    return mesh_damping(None, damping_ratio, k_mean, system.metadata["constants"].equivalent_mass)


def _build_controller(cfg: Any, curve: Any) -> tuple[Controller, Any]:
    """The law of ``cfg`` on a 2-DOF model whose J1, J2, r1, r2, c_m and ``s`` are parameters
    (the model is built with stiffness scale 1; ``s`` carries ``scale:F``). Mirrors
    :func:`gearctl.sim.controllers.make_controller`."""
    from gearctl.errors import InputError
    from gearctl.models import pair2dof
    from gearctl.sim.controllers import (
        StiffnessSpec,
        _load_index,
        integral_tracking_law,
        make_controller,
        parse_stiffness_spec,
        stiffness_model,
    )

    kind = cfg.controller
    gains = cfg._gains()
    if kind == "baseline":
        return make_controller("baseline", cfg.pair, gains=gains), None
    spec = parse_stiffness_spec(cfg.controller_stiffness)
    unit = StiffnessSpec(spec.harmonics, 1.0, spec.phase)
    model = stiffness_model(curve, unit, needs_derivative=(kind == "gear"))
    system = pair2dof(cfg.pair, model, damping_ratio=cfg.damping_ratio, output=kind,
                      symbolic_constants=True)
    nf = system.normal_form()
    r = int(nf.relative_degree)
    integral = kind == "gear"
    if integral and r != 3:
        raise InputError(f"the gear law needs a damped mesh model: theta2 has relative degree {r} "
                         "here, give a damping ratio > 0")
    if len(gains) != r + integral:
        raise InputError(f"'gains' of the {kind} law (relative degree {r}) must have "
                         f"{r + integral} entries (got {len(gains)})")
    p_values = np.asarray(system.param_values, dtype=float)
    load_index = _load_index(list(system.param_names))
    key = {"kind": kind, "spec": unit.label, "stiffness": model.key(), "runtime": True,
           "model_dof": "2dof", "integral_action": integral}
    if not integral:
        return Controller(kind, nf.tracking_law, kind, r, gains, p_values, load_index,
                          system.dynamics, key), system
    law, state_rhs = integral_tracking_law(nf, p_values)
    return Controller(kind, law, kind, r, gains, p_values, load_index, system.dynamics, key,
                      n_states=1, state_rhs=state_rhs), system


def _runtime(cfg: Any, plant_system: Any, ctrl_system: Any, curve: Any, k_mean_plant: float,
             n_gains: int) -> RuntimeParams:
    """The runtime numbers of ``cfg`` (gains, dampings, scale, gear offset)."""
    from gearctl.sim.cases import static_gear_lag
    from gearctl.sim.controllers import parse_stiffness_spec

    gains = cfg._gains()
    names = [f"gain{i}" for i in range(n_gains)]
    values = [float(g) for g in gains]
    pnames = list(plant_system.param_names)
    names.append("plant_damping")
    values.append(_damping(plant_system, cfg.damping_ratio, k_mean_plant))
    plant_slots = {pnames.index("c_m"): "plant_damping"}
    ctrl_slots: dict[int, str] = {}
    gear_offset = ""
    if ctrl_system is not None:
        spec = parse_stiffness_spec(cfg.controller_stiffness)
        cnames = list(ctrl_system.param_names)
        # the baked model's mean stiffness is curve.mean * scale (PiecewiseStiffness/Fourier)
        k_mean = float(ctrl_system.metadata["k_mean"]) * spec.scale
        names += ["controller_scale", "controller_damping"]
        values += [float(spec.scale), _damping(ctrl_system, cfg.damping_ratio, k_mean)]
        ctrl_slots = {cnames.index("s"): "controller_scale", cnames.index("c_m"): "controller_damping"}
        if cfg.controller == "gear":
            names.append("gear_offset")
            values.append(static_gear_lag(curve, cfg.pair, float(cfg.load.nominal), spec.scale))
            gear_offset = "gear_offset"
    load = cfg.load
    loads = {"load_mean": "", "load_amplitude": "", "load_nominal": ""}
    if load.kind in RUNTIME_LOADS:
        names += ["load_mean", "load_nominal"]
        values += [float(load.mean), float(load.nominal)]
        loads.update(load_mean="load_mean", load_nominal="load_nominal")
        if load.kind == "sinusoid":
            names.append("load_amplitude")
            values.append(float(load.amplitude))
            loads["load_amplitude"] = "load_amplitude"
    return RuntimeParams(tuple(names), tuple(values), plant_slots, ctrl_slots,
                         tuple(f"gain{i}" for i in range(n_gains)), gear_offset, **loads)


def build_shared_loop(cfg: Any) -> ClosedLoop:
    """The closed loop of ``cfg`` (a :class:`~gearctl.sim.cases.SimulationConfig`) with its gains,
    dampings, controller stiffness scale and gear offset as runtime numbers (module docstring).

    Its plant states, outputs and integration equal :func:`gearctl.sim.cases.build_loop`'s to
    round-off; it has ``len(loop.runtime.names)`` extra constant states at the end.

    Raises
    ------
    InputError
        When :func:`shared_unsupported` gives a reason.
    """
    from gearctl.errors import InputError
    from gearctl.sim.cases import _plant_and_system
    from gearctl.sim.reference import Reference

    why = shared_unsupported(cfg)
    if why is not None:
        raise InputError(f"build_shared_loop: not supported for {why}; use build_loop")
    # per thread: the compiled functions call through shared buffers (one loop per thread)
    key = f"{structure_key(cfg)}:{threading.get_ident()}"
    with _LOCK:
        hit = _MEMO.get(key)
        if hit is not None:
            _MEMO.move_to_end(key)
    if hit is None:
        plant, plant_system = _plant_and_system(cfg, symbolic_constants=True)
        curve = _controller_curve(cfg)
        controller, ctrl_system = _build_controller(cfg, curve)
        runtime = _runtime(cfg, plant_system, ctrl_system, curve, float(plant_system.metadata["k_mean"]),
                           len(controller.gains))
        x0 = _initial(cfg, plant_system)
        reference = Reference(cfg.profile, cfg.pair.gear_ratio,
                              runtime.values[runtime.names.index("gear_offset")]
                              if runtime.gear_offset else 0.0)
        loop = build_closed_loop(plant, controller, reference, cfg.load, cfg.load_knowledge,
                                 cfg.observer_bandwidth, x0, runtime)
        with _LOCK:
            _MEMO[key] = (loop, (plant_system, ctrl_system, curve))
            while len(_MEMO) > MEMO_SIZE:
                _MEMO.popitem(last=False)
        return loop
    loop, (plant_system, ctrl_system, curve) = hit
    runtime = _runtime(cfg, plant_system, ctrl_system, curve, float(plant_system.metadata["k_mean"]),
                       len(loop.controller.gains))
    n_p = loop.plant.n_states
    n_obs = 1 if loop.load_knowledge == "estimated" else 0
    x_init = initial_state(n_p, n_obs + int(loop.controller.n_states), _initial(cfg, plant_system),
                           loop.plant.index, n_obs, float(cfg.load.nominal),
                           loop.observer_bandwidth * cfg.pair.gear.polar_moment_of_inertia, runtime)
    offset = runtime.values[runtime.names.index("gear_offset")] if runtime.gear_offset else 0.0
    controller = dataclasses.replace(loop.controller, gains=tuple(runtime.values[:len(runtime.gains)]))
    return dataclasses.replace(loop, x0=x_init, runtime=runtime, controller=controller, load=cfg.load,
                               reference=dataclasses.replace(loop.reference, gear_offset=offset))


def loop_for(cfg: Any) -> ClosedLoop:
    """:func:`build_shared_loop` when it supports ``cfg``, else :func:`gearctl.sim.cases.build_loop`
    (for ``gearctl.sim.cases.simulate(cfg, builder=loop_for)``)."""
    if shared_unsupported(cfg) is not None:
        from gearctl.sim.cases import build_loop

        return build_loop(cfg)
    return build_shared_loop(cfg)


def _initial(cfg: Any, plant_system: Any) -> tuple[float, ...] | None:
    """The initial plant state as :func:`gearctl.sim.cases.build_loop` chooses it."""
    if cfg.x0 is not None:
        return cfg.x0
    if cfg.initial == "static":
        from gearctl.models import operating_point

        return tuple(operating_point(plant_system, pinion_speed=0.0,
                                     load_torque=float(cfg.load.evaluate(0.0)))[0].tolist())
    return None
