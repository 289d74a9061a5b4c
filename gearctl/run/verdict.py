"""The verdict across what it depends on: case 1 for every law over a matrix of conditions.

The headline "which law makes the output shaft smoothest" rests on assumptions the thesis does
not fix: the plant's stiffness model, the mesh damping ratio (assumed 0.07) and how well the
controller knows the stiffness. :func:`stage_verdict` computes case 1 (constant load) for every
law in ``controller.laws`` over

* plant stiffness model: energy, energy-foundation, ISO 6336, and FE when the stiffness stage
  included it (the controller knows the same model, scaled);
* mesh damping ratio zeta: 0.03, 0.07, 0.12 (plant and controller);
* controller stiffness scale (controller-plant mismatch): 0.9, 1.0, 1.1;

and ranks, in every condition, only the laws that track (``gearctl.run.results.tracks``) and,
with a ``[drive] torque_limit``, do not ask for a larger peak |T1| (such cells are flagged
``exceeds_torque_limit`` and named in the headline; they never win their condition).

Horizon: the reference profile runs :data:`SPEEDUP` times faster (same final speed, 4x the
acceleration: 400 rad/s at 0.75 s instead of 3 s), then :data:`SETTLING_S` of settling and a
:data:`STEADY_S` steady window: 2.25 s per cell instead of 20 s. Each cell runs the run's
integrator (the adaptive one by default); with RK4 the step of each cell is the smallest of the
run's ``integrator.dt``, :data:`MAX_DT` and ``RK4_STEP_FACTOR / |lambda|`` for the cell's fastest
mode (the mesh mode at the stiffest angle, and the gear law's -k/c internal mode, which grows as the
damping ratio falls). A model outside its domain (``ModelNotApplicable``) is a ``not applicable``
cell. The cells run in parallel (:func:`gearctl._pool.run_tasks`) and are cached.

``--quick`` runs a reduced matrix (the configured damping ratio, scale 1) on a 1.25 s horizon: a
layout check, not a result. Every cell folds the same number of RK4 steps into a stored sample
(:func:`fold_length`), so it stores at the run's storage rate (``integrator.output_rate``, or
``gearctl.defaults.default_output_rate``) or faster; the metrics are full-rate either way. With
that, and the gains, dampings and stiffness scale as runtime numbers (:mod:`gearctl.sim.shared`),
all 27 cells of one law and plant model run one compiled library.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from gearctl.errors import GearctlError, ModelNotApplicable
from gearctl.registry import STIFFNESS_MODELS
from gearctl.run.results import (
    TIE_MARGIN,
    GeometryResult,
    StiffnessResult,
    VerdictCell,
    VerdictMatrixResult,
    within_tie,
)
from gearctl.run.simulation import SimTask, replace_integrator
from gearctl.run.stages import (
    RK4_STEP_FACTOR,  # noqa: F401 (the cell step's factor, in the docs above)
    StageInterrupted,
    run_task_list,
    step_for_mode,
    storage_rate,
)

if TYPE_CHECKING:
    from gearctl.run.pipeline import Run

__all__ = [
    "DAMPING_RATIOS",
    "MAX_DT",
    "PLANT_MODELS",
    "SETTLING_S",
    "SPEEDUP",
    "STEADY_S",
    "STIFFNESS_SCALES",
    "TIE_MARGIN",
    "cell_step",
    "cell_task",
    "exceeds_limit",
    "fold_length",
    "matrix_headline",
    "stage_verdict",
    "structures_first",
    "ties",
    "torque_limit",
]

#: Plant stiffness models of the matrix (FE only when the stiffness stage included it).
PLANT_MODELS = STIFFNESS_MODELS.live_names()  # every registered stiffness model (live view)
#: Mesh damping ratios [-].
DAMPING_RATIOS = (0.03, 0.07, 0.12)
#: Controller stiffness scales (controller's k = scale x plant's k) [-].
STIFFNESS_SCALES = (0.9, 1.0, 1.1)
#: The reference profile runs this many times faster (same final speed) [-].
SPEEDUP = 4.0
#: Settling time after the run-up before the steady window [s].
SETTLING_S = 0.5
#: Length of the steady window [s].
STEADY_S = 1.0
#: Largest RK4 step of a cell [s] (resolves the mesh period at 400 rad/s with ~140 steps).
MAX_DT = 5e-6
#: --quick: settling and steady window [s].
QUICK_SETTLING_S, QUICK_STEADY_S = 0.25, 0.25


def fastest_mode(pair: Any, curve: Any, damping_ratio: float, scale: float, law: str) -> float:
    """Estimate of the fastest eigenvalue magnitude of one cell's closed loop [1/s].

    The mesh mode at the stiffest angle, sqrt(k_max (rb1^2/J1 + rb2^2/J2)); for the gear law also
    its internal mode -k/c of the controller's model (k = scale k_max, c = 2 zeta sqrt(scale
    k_mean m_e)), which the normal-form stage finds at about -1.3e5 1/s for the default pair.
    """
    inv_m = (pair.pinion.base_radius ** 2 / pair.pinion.polar_moment_of_inertia
             + pair.gear.base_radius ** 2 / pair.gear.polar_moment_of_inertia)
    k_max, k_mean = float(max(curve.k)), float(curve.mean)
    lam = math.sqrt(k_max * inv_m)
    if law == "gear":
        c = 2.0 * damping_ratio * math.sqrt(scale * k_mean / inv_m)
        lam = max(lam, scale * k_max / c)
    return lam


def cell_step(pair: Any, curve: Any, damping_ratio: float, scale: float, law: str,
              max_dt: float = MAX_DT) -> float:
    """RK4 step of one cell [s]: min(max_dt, RK4_STEP_FACTOR / fastest mode), rounded down to
    two significant digits."""
    return step_for_mode(fastest_mode(pair, curve, damping_ratio, scale, law), max_dt)


def fold_length(dts: Any, rate: float) -> int:
    """RK4 steps per stored interval shared by every cell: the most that keeps each cell's storage
    rate ``1 / (n dt)`` at or above ``rate`` [Hz] for the largest step of ``dts`` [s].

    The compiled RK4 code of a loop folds a fixed number of steps per stored interval; one
    number for the whole matrix lets every cell of one law and plant model run the same compiled
    library (:mod:`gearctl.sim.shared`). A cell with a smaller step stores more densely; its
    metrics are full-rate either way.
    """
    dts = [float(d) for d in dts]
    if not dts:
        return 1
    return max(1, math.floor(1.0 / (rate * max(dts)) * (1 + 1e-12)))


def cell_task(cfg: Any, pair: Any, model: str, curve: Any, damping_ratio: float, scale: float,
              law: str, settling: float = SETTLING_S, max_dt: float = MAX_DT,
              keep_result: bool = False, fold: int | None = None) -> SimTask:
    """The task of one matrix cell: case 1 on the plant ``curve`` (the controller knows it scaled
    by ``scale``), the run-up :data:`SPEEDUP` times faster, the cell's own RK4 step; the horizon is
    ``cfg.integrator.t_end``. With ``fold`` (RK4 steps per stored interval, :func:`fold_length`)
    the cell stores at ``1 / (fold dt)``."""
    dt = cell_step(pair, curve, damping_ratio, scale, law, max_dt)
    changes: dict[str, Any] = {"dt": dt}
    if fold is not None and cfg.integrator.method == "rk4":
        changes["output_rate"] = 1.0 / (fold * dt)
    return SimTask(replace_integrator(cfg, **changes), 1, law, law, plant_curve=curve,
                   controller_curve=curve, plant_model=model, controller_model=model,
                   damping_ratio=damping_ratio, stiffness_scale=scale, speedup=SPEEDUP,
                   settling=settling, keep_result=keep_result, cache=cfg.simulation.cache)


def _matrix_curves(run: Run, geometry: GeometryResult, stiffness: StiffnessResult
                   ) -> tuple[list[str], dict[str, Any], dict[str, str]]:
    """(plant models, model -> curve, model -> not-applicable reason) of the matrix."""
    from gearctl.stiffness import mesh_stiffness

    models = [m for m in PLANT_MODELS if m != "fe" or stiffness.fe_included]
    curves: dict[str, Any] = {}
    not_applicable: dict[str, str] = dict(stiffness.not_applicable)
    for m in models:
        if m in stiffness.curves:
            curves[m] = stiffness.curves[m]
        elif m not in not_applicable:
            try:
                curves[m] = mesh_stiffness(geometry.pair, model=m, n_points=run.config.stiffness.n_points)
            except KeyboardInterrupt:
                raise
            except ModelNotApplicable as exc:
                not_applicable[m] = str(exc)
    missing = [m for m in models if m not in curves and m not in not_applicable]
    if missing:
        raise GearctlError(f"the verdict matrix needs the stiffness model(s) {', '.join(missing)}")
    return models, curves, not_applicable


def stage_verdict(run: Run, geometry: GeometryResult, stiffness: StiffnessResult) -> VerdictMatrixResult:
    """Case 1 for every law over plant model x damping ratio x stiffness scale (module docstring).

    Writes ``verdict_matrix.json`` and ``verdict_matrix.csv``. Ctrl-C keeps the finished cells
    (raised as ``StageInterrupted`` with the partial result).
    """
    cfg = run.config
    pair = geometry.pair
    models, curves, not_applicable = _matrix_curves(run, geometry, stiffness)
    zetas = (cfg.controller.damping_ratio,) if run.quick else DAMPING_RATIOS
    scales = (1.0,) if run.quick else STIFFNESS_SCALES
    laws = list(cfg.controller.laws)
    settling, steady = (QUICK_SETTLING_S, QUICK_STEADY_S) if run.quick else (SETTLING_S, STEADY_S)
    run_up = float(max(cfg.reference.times)) / SPEEDUP
    t_end = run_up + settling + steady
    # RK4: never coarser than the run's own step (the thesis' 1 us by default). At the cells'
    # stable steps alone (up to MAX_DT) the gear law's ripple p2p came out up to 3.8 % high on the
    # FE plant (0.02521 vs 0.02428 rad/s at zeta 0.12, scale 1.1, against the adaptive integrator,
    # itself within 1.4e-3 of a tight reference): more than the verdict's tie margin
    max_dt = max(MAX_DT, cfg.simulation.quick_dt) if run.quick else min(MAX_DT, cfg.integrator.dt)
    base = replace_integrator(cfg, t_end=t_end, output_rate=storage_rate(cfg, pair))
    cells: list[VerdictCell] = []
    tasks: list[SimTask] = []
    fold = fold_length([cell_step(pair, curves[m], z, s, law, max_dt) for m in models
                        if m not in not_applicable for z in zetas for s in scales for law in laws],
                       float(base.integrator.output_rate))
    for m in models:
        for z in zetas:
            for s in scales:
                for law in laws:
                    if m in not_applicable:
                        cells.append(VerdictCell(m, z, s, law, "not applicable", not_applicable[m],
                                                 "ModelNotApplicable"))
                        continue
                    tasks.append(cell_task(base, pair, m, curves[m], z, s, law, settling, max_dt,
                                           fold=fold))
    tasks = structures_first(tasks)
    workers = 1 if run.quick else max(1, min(len(tasks), cfg.simulation.workers))
    outcomes, interrupted = run_task_list(run, tasks, workers, "verdict matrix")
    for i, task in enumerate(tasks):
        if i in outcomes:
            o = outcomes[i]
            cells.append(VerdictCell(task.plant_model, float(task.damping_ratio), float(task.stiffness_scale),
                                     task.law, o.status, o.diagnosis, o.error_type, o.metrics, o.from_cache,
                                     exceeds_limit(o.status, o.metrics, torque_limit(cfg))))
    order = {(m, z, s, law): i for i, (m, z, s, law) in enumerate(
        (m, z, s, law) for m in models for z in zetas for s in scales for law in laws)}
    cells.sort(key=lambda c: order[(c.plant_model, c.damping_ratio, c.stiffness_scale, c.controller)])
    result = VerdictMatrixResult(cells, models, list(zetas), list(scales), laws, t_end,
                                 min((t.config.integrator.dt for t in tasks), default=math.nan),
                                 f"run-up {SPEEDUP:g}x faster: the final reference speed at "
                                 f"{run_up:g} s instead of {run_up * SPEEDUP:g} s, then {settling:g} s "
                                 f"settling and a {steady:g} s steady window",
                                 run_up + settling, interrupted=interrupted, quick=run.quick)
    dts = sorted({t.config.integrator.dt for t in tasks})
    if tasks and cfg.integrator.method == "auto":
        result.notes.append(f"Every cell by the adaptive Dormand-Prince 5(4) at rtol "
                            f"{cfg.integrator.rtol:g} (a diverged cell is run again at a tenth of it "
                            "to tell a physical divergence from a numerical one)")
    elif dts:  # RK4 (the only other method)
        result.notes.append(f"RK4 step per cell from its fastest mode: {dts[0]:g} s to {dts[-1]:g} s")
        result.notes.append(f"{fold} RK4 steps per stored sample in every cell (one compiled loop "
                            f"per law and plant model): storage {1 / (fold * dts[-1]):.4g} Hz to "
                            f"{1 / (fold * dts[0]):.4g} Hz; the metrics are full-rate")
    limit = torque_limit(cfg)
    flagged = sum(c.exceeds_torque_limit for c in cells)
    if limit is not None:
        result.notes.append(f"[drive] torque_limit {limit:g} N*m: {flagged} cell(s) ask for a larger "
                            "peak |T1| (flagged; such a law never wins its condition)")
    if run.quick:
        result.notes.insert(0, "Quick mode: a reduced matrix on a short horizon -- a layout check, "
                            "not a result.")
    result.winners = winners(result)
    result.tie_margin = TIE_MARGIN
    result.ties = ties(result)
    result.headline = matrix_headline(result, not_applicable)
    if flagged:
        result.headline += (f" {flagged} cell(s) ask for a peak |T1| above the drive's torque limit "
                            f"{limit:g} N*m (flagged, never declared the smoothest).")
    run.write_json("verdict_matrix.json", result.summary())
    rows = [c.summary() for c in cells]
    keys = list(rows[0]) if rows else []
    run.write_csv("verdict_matrix.csv", {k: [r[k] for r in rows] for k in keys})
    if interrupted:
        raise StageInterrupted(result)
    return result


def torque_limit(cfg: Any) -> float | None:
    """``[drive] torque_limit`` of the run configuration [N*m] (None: unlimited or no drive)."""
    drive = getattr(cfg, "drive", None)
    limit = getattr(drive, "torque_limit", None) if drive is not None else None
    return None if limit is None else float(limit)


def exceeds_limit(status: str, metrics: dict[str, Any], limit: float | None) -> bool:
    """Whether an ok cell's requested peak |T1| (``peak_input_torque_N_m``) exceeds ``limit``."""
    if limit is None or status != "ok":
        return False
    peak = metrics.get("peak_input_torque_N_m")
    return peak is not None and math.isfinite(float(peak)) and abs(float(peak)) > limit


def structures_first(tasks: list[SimTask]) -> list[SimTask]:
    """``tasks`` with the first cell of every (plant model, law) in front: parallel workers then
    compile different loops at the same time instead of one loop twice."""
    seen: set[tuple[str, str]] = set()
    first, rest = [], []
    for t in tasks:
        k = (t.plant_model, t.law)
        (rest if k in seen else first).append(t)
        seen.add(k)
    return first + rest


def _ranked(result: VerdictMatrixResult) -> dict[tuple[str, float, float], list[VerdictCell]]:
    """Condition -> its rankable cells, smoothest first: tracking, a finite ripple, within the
    torque limit. Conditions where every cell is not applicable, or none finished, are left out.
    The one ranking :func:`winners` and :func:`ties` read."""
    groups: dict[tuple[str, float, float], list[VerdictCell]] = {}
    for c in result.cells:
        groups.setdefault(c.conditions, []).append(c)
    return {cond: sorted((c for c in cells if c.tracks and math.isfinite(c.ripple)
                          and not c.exceeds_torque_limit), key=lambda c: c.ripple)
            for cond, cells in groups.items()
            if not all(c.status == "not applicable" for c in cells)}


def winners(result: VerdictMatrixResult) -> dict[tuple[str, float, float], str | None]:
    """Condition -> the smoothest law among those that track (None: none tracks). Conditions
    where every cell is not applicable, or none finished, are left out."""
    return {cond: ranked[0].controller if ranked else None
            for cond, ranked in _ranked(result).items()}


def _reason(model: str, message: str) -> str:
    """The reason clause of a ModelNotApplicable message ('model: reason: what to do')."""
    parts = message.split(";")[0].split(": ")
    if len(parts) > 1 and parts[0] == model:
        parts = parts[1:]
    return parts[0]


def _values(xs: Any) -> str:
    return ", ".join(f"{x:g}" for x in xs)


def ties(result: VerdictMatrixResult,
         margin: float = TIE_MARGIN) -> dict[tuple[str, float, float], list[str]]:
    """Conditions in which the smoothest law that tracks is within ``margin`` (relative, of its
    ripple) of the next -> the laws within it, smoothest first (the ranking of :func:`winners`)."""
    out: dict[tuple[str, float, float], list[str]] = {}
    for cond, ranked in _ranked(result).items():
        near = [c.controller for c in ranked if within_tie(c.ripple, ranked[0].ripple, margin)]
        if len(near) > 1:
            out[cond] = near
    return out


def _tie_text(result: VerdictMatrixResult) -> str:
    """'in N the smoothest laws are within 2 % (a tie: ...)' for the headline ('' without ties)."""
    if not result.ties:
        return ""
    order = {law: i for i, law in enumerate(result.controllers)}
    # the laws in the configured order, not by ripple: the sentence must not change with which
    # side of the gap the integrator happened to put them
    items = [f"{' = '.join(sorted(laws, key=lambda k: order.get(k, len(order))))} at {m}, "
             f"zeta {z:g}, scale {s:g}" for (m, z, s), laws in sorted(result.ties.items())]
    shown = "; ".join(items[:4]) + (f"; and {len(items) - 4} more" if len(items) > 4 else "")
    return (f"; in {len(items)} the smoothest laws tie, their ripples within "
            f"{result.tie_margin:.0%} of each other, below what the verdict can rank ({shown})")


def matrix_headline(result: VerdictMatrixResult, not_applicable: dict[str, str] | None = None) -> str:
    """The headline sentence: the smoothest law that tracks, its conditions, how the cells split."""
    not_applicable = not_applicable or {}
    counts = result.win_counts()
    n = sum(counts.values())
    models = [m for m in result.plant_models if m not in not_applicable]
    cond = (f"case 1, plant stiffness {', '.join(models) or 'none'}, mesh damping ratio "
            f"{_values(result.damping_ratios)}, controller stiffness scale "
            f"{_values(result.stiffness_scales)}; {result.run_up}")
    na = ""
    if not_applicable:
        na = " Not applicable: " + "; ".join(f"{m} ({_reason(m, r)})" for m, r in not_applicable.items()
                                              if m in result.plant_models) + "."
    prefix = "Quick mode (a layout check, not a result): " if result.quick else ""
    if n == 0:
        return f"{prefix}No condition of the verdict matrix finished ({cond}).{na}"
    laws = sorted((k for k in counts if k not in ("none", "tie")), key=lambda k: -counts[k])
    none = counts.get("none", 0)
    tied = counts.get("tie", 0)
    split = ", ".join(f"the {k} law in {counts[k]}" for k in laws)
    tail = (f"; in {none} no law tracks" if none else "") + _tie_text(result)
    if len(laws) == 1 and not none and not tied:
        text = (f"The {laws[0]} law is the smoothest law that tracks in all {n} conditions "
                f"({cond}).")
    elif not laws and not tied:
        text = f"No law tracks in any of the {n} conditions ({cond})."
    elif not laws:
        text = f"No law wins any of the {n} conditions{tail} ({cond})."
    else:
        text = (f"No single law is smoothest: among the laws that track, the smoothest in the {n} "
                f"conditions is {split}{tail} ({cond}).")
    return prefix + text + na
