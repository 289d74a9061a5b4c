"""One closed-loop run of ``gearctl run`` as a task: build, simulate, classify, cache.

A :class:`SimTask` describes a run completely (the configuration, the load case, the law, the
stiffness curves and the overrides of the verdict matrix); :func:`run_task` runs it in this process
or in a worker of :func:`gearctl._pool.run_tasks` and returns a :class:`TaskOutcome` whose
``status`` is one of ``ok``, ``diverged``, ``failed``, ``not applicable``. Ctrl-C is never turned
into an outcome: it propagates, so a truncated run is never kept as a result.

With ``simulation.cache`` an outcome is stored in :class:`gearctl._cache.ResultCache`
(``run-simulation``: arrays in npz + JSON meta, verified on load; no pickle) under a key of
everything that determines it -- the whole configuration, the overrides, the stiffness curves and
gearctl's own source -- so a warm re-run loads it and a changed setting or code never reuses it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gearctl.config import RunConfig, config_to_dict
from gearctl.errors import DivergenceError, InputError, ModelNotApplicable

__all__ = ["SimTask", "TaskOutcome", "make_load", "run_task", "simulate_case", "stiffness_spec",
           "tenth_tolerance"]


def make_load(cfg: RunConfig, case: int, duration: float) -> Any:
    """The load of thesis case ``case`` (1, 2, 3) with the torque/amplitude/... of ``cfg``.

    Parameters
    ----------
    cfg : RunConfig
    case : int
        1 constant, 2 sinusoidal, 3 random (held values).
    duration : float
        Horizon the random load must cover [s].
    """
    from gearctl.sim import loads

    ld = cfg.load
    if case == 1:
        return loads.constant_load(ld.torque)
    if case == 2:
        return loads.sinusoidal_load(ld.torque, ld.amplitude, ld.frequency)
    if case == 3:
        return loads.random_load(ld.torque - ld.amplitude, ld.torque + ld.amplitude, ld.hold,
                                 max(duration, ld.hold), ld.seed)
    raise InputError(f"'simulation.cases' entries must be 1, 2 or 3 (got {case!r})")


def stiffness_spec(cfg: RunConfig, scale: float | None = None) -> str:
    """The controller's stiffness knowledge as the simulator's spec (``'harmonics:5,scale:0.9'``).

    ``scale`` (the verdict matrix's mismatch) multiplies ``controller.stiffness_scale``.
    """
    c = cfg.controller
    s = c.stiffness_scale * (1.0 if scale is None else scale)
    parts = []
    if c.stiffness_harmonics:
        parts.append(f"harmonics:{c.stiffness_harmonics}")
    if s != 1.0:
        parts.append(f"scale:{s!r}")
    if c.stiffness_phase != 0.0:
        parts.append(f"phase:{c.stiffness_phase!r}")
    return ",".join(parts) or "full"


def _gain_count(law: str) -> int:
    from gearctl.sim.controllers import gain_count

    return int(gain_count(law))


@dataclass(frozen=True)
class SimTask:
    """Everything that determines one run.

    Attributes
    ----------
    config : RunConfig
        Pair, load, reference, gains, integrator (``dt``, ``t_end``, ``output_rate``).
    case : int
        Load case 1, 2 or 3.
    law : str
        ``"baseline"``, ``"pinion"`` or ``"gear"``.
    label : str
        Row label.
    plant_curve, controller_curve : MeshStiffness or None
        Stiffness curves of the plant and of the controller's model (None: the simulator
        computes ``plant_model`` / ``controller_model`` itself).
    plant_model, controller_model : str
        Their names.
    damping_ratio : float or None
        Overrides ``controller.damping_ratio`` (verdict matrix).
    stiffness_scale : float or None
        Extra controller-stiffness mismatch factor (verdict matrix).
    speedup : float
        The reference profile runs this many times faster (same final speed) [-].
    settling : float or None
        Settling time after the run-up before the steady window [s] (None: the simulator's).
    keep_result : bool
        Return the SimulationResult (signals) in the outcome; False returns metrics only.
    cache : bool
        Use the result cache.
    """

    config: RunConfig
    case: int
    law: str
    label: str = ""
    plant_curve: Any = field(default=None, repr=False, compare=False)
    controller_curve: Any = field(default=None, repr=False, compare=False)
    plant_model: str = ""
    controller_model: str = ""
    damping_ratio: float | None = None
    stiffness_scale: float | None = None
    speedup: float = 1.0
    settling: float | None = None
    keep_result: bool = True
    cache: bool = True


@dataclass
class TaskOutcome:
    """What one task produced.

    Attributes
    ----------
    status : str
        ``"ok"``, ``"diverged"``, ``"failed"`` or ``"not applicable"``.
    diagnosis : str
        Why it is not ok (``""`` when ok).
    error_type : str
        Exception class name (``""`` when ok).
    metrics : dict
        ``SimulationResult.metrics()`` when ok.
    result : SimulationResult or None
        The signals when ok and ``keep_result``.
    divergence_time : float
        [s], NaN unless diverged.
    from_cache : bool
    wall_time : float
        Wall time of the task [s].
    """

    status: str
    diagnosis: str = ""
    error_type: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    result: Any = None
    divergence_time: float = math.nan
    from_cache: bool = False
    wall_time: float = 0.0


def _profile(cfg: RunConfig, speedup: float) -> Any:
    from gearctl.sim.reference import AccelerationProfile

    r = cfg.reference
    times = tuple(float(t) / speedup for t in r.times)
    return AccelerationProfile(times, tuple(r.values), r.gain * speedup)


def simulate_case(cfg: RunConfig, case: int, law: str, *, stiffness: dict[str, Any] | None = None,
                  **overrides: Any) -> Any:
    """Simulate load case ``case`` with controller ``law`` under ``cfg``; return a SimulationResult.

    The scenario is :func:`scenario_for` ``(cfg, case, law, stiffness=stiffness, **overrides)``;
    raises as :func:`gearctl.sim.cases.simulate` (DivergenceError, ModelNotApplicable, InputError).
    """
    from gearctl.sim.cases import simulate
    from gearctl.sim.shared import loop_for

    # gains, dampings and stiffness scale are runtime numbers of the compiled loop, so the runs
    # of one law and plant share one library (gearctl.sim.shared; the same numbers)
    return simulate(scenario_for(cfg, case, law, stiffness=stiffness, **overrides), builder=loop_for)


def scenario_for(cfg: RunConfig, case: int, law: str, *, stiffness: dict[str, Any] | None = None,
                 **overrides: Any) -> Any:
    """The :func:`gearctl.sim.cases.scenario` of load case ``case`` with controller ``law`` under ``cfg``.

    Parameters
    ----------
    cfg : RunConfig
    case : int
        1, 2 or 3.
    law : str
        ``"baseline"``, ``"pinion"`` or ``"gear"``.
    stiffness : dict of str to MeshStiffness, optional
        Already computed curves by model name; the plant's and the controller's models are taken
        from it when present (otherwise the simulator computes them).
    **overrides
        :func:`gearctl.sim.cases.scenario` settings that replace the config's (``profile``,
        ``settling``, ``damping_ratio``, ``controller_stiffness``, ``plant_stiffness`` ...).

    Returns
    -------
    SimulationConfig
    """
    from gearctl.sim.cases import scenario

    integ = cfg.integrator
    stiffness = stiffness or {}
    plant_model = cfg.stiffness.plant
    ctrl_model = cfg.controller_model
    kwargs: dict[str, Any] = {
        "pair": cfg.gear_pair(), "load": make_load(cfg, case, integ.t_end),
        "load_knowledge": cfg.load.knowledge,
        "kp": cfg.controller.kp, "ki": cfg.controller.ki, "damping_ratio": cfg.controller.damping_ratio,
        "method": integ.method, "dt": integ.dt, "t_end": integ.t_end, "output_rate": integ.output_rate,
        "profile": _profile(cfg, 1.0), "plant_model": plant_model, "controller_model": ctrl_model,
        "controller_stiffness": stiffness_spec(cfg),
    }
    if plant_model in stiffness:
        kwargs["plant_stiffness"] = stiffness[plant_model]
    if ctrl_model in stiffness:
        kwargs["controller_stiffness_curve"] = stiffness[ctrl_model]
    if cfg.controller.gains and len(cfg.controller.gains) == _gain_count(law):
        kwargs["gains"] = tuple(cfg.controller.gains)
    kwargs.update(overrides)
    return scenario(case=case, controller=law, plant=cfg.simulation.plant, **kwargs)


# =============================================================================================
# the task
# =============================================================================================
_CODE_HASH: str | None = None


def code_hash() -> str:
    """SHA-256 of gearctl's own source: part of every result-cache key (new code never reuses)."""
    global _CODE_HASH
    if _CODE_HASH is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent.parent
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
        _CODE_HASH = h.hexdigest()
    return _CODE_HASH


def _curve_key(ms: Any) -> Any:
    if ms is None:
        return None
    h = hashlib.sha256()
    for a in (ms.theta, ms.k):
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return [str(getattr(ms, "model", "")), float(ms.period), h.hexdigest()]


def task_key(task: SimTask) -> dict[str, Any]:
    """The cache key of ``task``: everything that determines its outcome."""
    config = config_to_dict(task.config)
    config.pop("name", None)
    return {"config": config, "case": task.case, "law": task.law,
            "plant": [task.plant_model, _curve_key(task.plant_curve)],
            "controller": [task.controller_model, _curve_key(task.controller_curve)],
            "damping_ratio": task.damping_ratio, "stiffness_scale": task.stiffness_scale,
            "speedup": task.speedup, "settling": task.settling, "keep_result": task.keep_result,
            "code": code_hash()}


def _overrides(task: SimTask) -> dict[str, Any]:
    cfg = task.config
    out: dict[str, Any] = {}
    if task.plant_curve is not None:
        out["plant_stiffness"] = task.plant_curve
    elif task.plant_model:
        out["plant_model"] = task.plant_model
    if task.controller_curve is not None:
        out["controller_stiffness_curve"] = task.controller_curve
    elif task.controller_model:
        out["controller_model"] = task.controller_model
    if task.damping_ratio is not None:
        out["damping_ratio"] = float(task.damping_ratio)
    if task.stiffness_scale is not None:
        out["controller_stiffness"] = stiffness_spec(cfg, task.stiffness_scale)
    if task.speedup != 1.0:
        out["profile"] = _profile(cfg, task.speedup)
    if task.settling is not None:
        out["settling"] = float(task.settling)
    return out


def _classify(exc: Exception) -> TaskOutcome:
    name = type(exc).__name__
    if isinstance(exc, ModelNotApplicable):
        return TaskOutcome("not applicable", str(exc), name)
    if isinstance(exc, DivergenceError):
        t = float(getattr(exc, "time", math.nan))
        return TaskOutcome("diverged", str(exc), name, divergence_time=t)
    return TaskOutcome("failed", f"{name}: {exc}", name)


def _finite_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """The metrics of ``SimulationResult.summary()``: scalars and JSON-able nested values (the
    mesh-order amplitudes ...), without the configuration echo."""
    from gearctl._io import to_jsonable

    return {k: v if isinstance(v, (bool, int, float, str)) or v is None else to_jsonable(v)
            for k, v in summary.items() if k != "config"}


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def _float(v: Any) -> float:
    return math.nan if v is None else float(v)


def _from_cache(task: SimTask) -> TaskOutcome | None:
    from gearctl._cache import ResultCache

    hit = ResultCache("run-simulation").get(task_key(task))
    if hit is None:
        return None
    arrays, meta = hit
    try:  # a verified entry of another layout (older gearctl) is recomputed, not trusted
        metrics = json.loads(meta["metrics"])  # a JSON text: NaN metrics come back as NaN
        out = TaskOutcome(meta["status"], meta.get("diagnosis", ""), meta.get("error_type", ""),
                          metrics, None, _float(meta.get("divergence_time")), True)
        if out.status == "ok" and task.keep_result:
            from gearctl.sim.result import SimulationResult

            out.result = SimulationResult.from_arrays(arrays, meta["result"])
            out.result.info["from_cache"] = True
    except (KeyError, TypeError, ValueError):
        return None
    return out


def _to_cache(task: SimTask, out: TaskOutcome) -> None:
    if out.status not in ("ok", "diverged", "not applicable"):
        return  # a failure may be transient (memory, compiler): computed again next time
    from gearctl._cache import ResultCache

    meta: dict[str, Any] = {"status": out.status, "diagnosis": out.diagnosis,
                            "error_type": out.error_type,
                            "metrics": json.dumps(out.metrics, allow_nan=True, default=_json_default),
                            "divergence_time": out.divergence_time}
    arrays: dict[str, np.ndarray] = {}
    if out.result is not None:
        arrays, meta["result"] = out.result.to_arrays()
    ResultCache("run-simulation").put(task_key(task), arrays, meta)


def tenth_tolerance(rtol: float) -> float:
    """A tenth of a tolerance, without the binary tail (1e-5 / 10 is 1.0000000000000002e-06):
    the finer integrator of a divergence check or a retry (run and train verdicts)."""
    return float(f"{rtol / 10.0:.12g}")


#: A divergence is "physical" when half the RK4 step diverges within this relative time of it.
SAME_TIME_RTOL = 0.05


def diagnose_divergence(task: SimTask, t_div: float, message: str) -> str:
    """Classify a divergence of ``task`` at ``t_div`` [s] by re-running it with half the RK4 step
    (the adaptive integrator: a tenth of its tolerance).

    Up to ``1.25 t_div + 50 ms``: a divergence at the same time (within
    :data:`SAME_TIME_RTOL`, or 10 ms) is *physical* -- the closed loop itself is unstable, not the
    integration; no divergence is *numerical* (the step was too large); another time is left
    *unclassified*. Returns the diagnosis text (the integrator's message follows it).
    """
    if not math.isfinite(t_div) or t_div <= 0:
        return message
    dt = task.config.integrator.dt
    adaptive = task.config.integrator.method == "auto"
    rtol = task.config.integrator.rtol
    horizon = min(task.config.integrator.t_end, 1.25 * t_div + 0.05)
    # the same check with the integrator twice as fine: half the RK4 step, a tenth of the
    # adaptive integrator's tolerance (halving its unused dt would re-run the same steps)
    from gearctl.sim.integrate import RTOL_RANGE

    finer = {"rtol": max(tenth_tolerance(rtol), RTOL_RANGE[0])} if adaptive else {"dt": dt / 2}
    what = (f"a tenth of the tolerance, rtol {finer['rtol']:g}" if adaptive
            else f"half the RK4 step, {dt / 2:g} s")
    check = dataclasses.replace(task, config=replace_integrator(task.config, t_end=horizon, **finer),
                                keep_result=False, cache=False)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = simulate_case(check.config, check.case, check.law, **_overrides(check))
        if res.info.get("interrupted"):
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        raise
    except DivergenceError as exc:
        t2 = float(getattr(exc, "time", math.nan))
        if abs(t2 - t_div) <= max(SAME_TIME_RTOL * t_div, 0.01):
            return (f"diverged (physical: with {what}, it diverges at "
                    f"t = {t2:.4g} s too) at t = {t_div:.4g} s. {message}")
        return (f"diverged at t = {t_div:.4g} s (unclassified: with {what} it diverges at "
                f"t = {t2:.4g} s). {message}")
    except Exception:  # the check itself failed: say nothing more than the integrator did
        return message
    return (f"diverged (numerical: with {what}, it runs to "
            f"t = {horizon:.4g} s) at t = {t_div:.4g} s. {message}")


def cached_outcome(task: SimTask) -> TaskOutcome | None:
    """The cached outcome of ``task`` (None when there is none or it cannot be read)."""
    t0 = time.perf_counter()
    out = _from_cache(task)
    if out is not None:
        out.wall_time = time.perf_counter() - t0
    return out


def run_task(task: SimTask) -> TaskOutcome:
    """Run ``task`` (top level: also runs in a worker process); see the module docstring.

    KeyboardInterrupt (and :class:`gearctl.errors.Interrupted`) propagate: a truncated run is
    never an outcome.
    """
    t0 = time.perf_counter()
    if task.cache:
        cached = _from_cache(task)
        if cached is not None:
            cached.wall_time = time.perf_counter() - t0
            return cached
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = simulate_case(task.config, task.case, task.law, **_overrides(task))
        if res.info.get("interrupted"):  # an integrator that still returns a partial result
            raise KeyboardInterrupt
        out = TaskOutcome("ok", metrics=_finite_metrics(res.summary()),
                          result=res if task.keep_result else None)
    except KeyboardInterrupt:  # Ctrl-C (errors.Interrupted too): a truncated run is no outcome
        raise
    except Exception as exc:
        out = _classify(exc)
        if out.status == "diverged":
            out.diagnosis = diagnose_divergence(task, out.divergence_time, out.diagnosis)
    out.wall_time = time.perf_counter() - t0
    if task.cache:
        _to_cache(task, out)
    return out


def quiet_worker() -> None:
    """Silence progress bars in a worker process."""
    os.environ["GEARCTL_QUIET"] = "1"


def replace_integrator(cfg: RunConfig, **changes: Any) -> RunConfig:
    """``cfg`` with ``[integrator]`` settings changed."""
    return dataclasses.replace(cfg, integrator=dataclasses.replace(cfg.integrator, **changes))
