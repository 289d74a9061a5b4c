"""The stages of ``gearctl run``, each ``stage_x(run, <inputs>) -> <typed result>``.

A stage computes and writes its data files; it draws nothing (the report renders the typed
results) and catches nothing of its own failure (the runner in :mod:`gearctl.run.pipeline`
records an exception once per stage, with its type). Per-item outcomes that are data -- a
stiffness model outside its domain, a diverged simulation row -- are recorded in the result.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import TYPE_CHECKING, Any

import numpy as np

from gearctl.errors import GearctlError, ModelNotApplicable
from gearctl.run.results import (
    TIE_MARGIN,
    DesignEntry,
    DesignResult,
    DriveRow,
    DriveStageResult,
    GeometryResult,
    HarmonicsResult,
    HarmonicsRow,
    NormalFormOutput,
    NormalFormResult,
    SimulationRow,
    SimulationStageResult,
    StabilityStageResult,
    StiffnessResult,
    within_tie,
)
from gearctl.run.simulation import SimTask, TaskOutcome, replace_integrator, run_task, stiffness_spec

if TYPE_CHECKING:
    from gearctl.run.pipeline import Run

__all__ = ["FE_AUTO_RULE", "fe_decision", "fe_is_shipped", "stage_design", "stage_drive",
           "stage_geometry",
           "stage_harmonics", "stage_normal_form", "stage_simulation", "stage_stability",
           "stage_stiffness"]


# =============================================================================================
# geometry
# =============================================================================================
def stage_geometry(run: Run) -> GeometryResult:
    """The pair of ``[pair]``/``[material]``; writes ``geometry.json``."""
    pair = run.config.gear_pair()
    result = GeometryResult(pair, pair.summary())
    run.write_json("geometry.json", result.summary())
    return result


# =============================================================================================
# stiffness
# =============================================================================================
#: How ``stiffness.fe = "auto"`` decides (a property of the installed package, never of the cache).
FE_AUTO_RULE = ("FE is included with stiffness.fe = 'auto' exactly when FE data shipped with "
                "gearctl cover this design (then it costs no mesh and no solve)")


def fe_is_shipped(pair: Any) -> bool:
    """Whether FE data shipped with gearctl cover ``pair`` (``gearctl.stiffness.fe_data``)."""
    try:
        from gearctl.stiffness.fe_data import is_shipped
    except ImportError:  # a gearctl without shipped FE data
        return False
    return bool(is_shipped(pair))


def fe_decision(setting: str, pair: Any) -> tuple[bool, str]:
    """Whether the stiffness stage computes the FE model, and why.

    ``"yes"`` / ``"no"`` decide; ``"auto"`` includes FE exactly when FE data shipped with the
    package cover ``pair`` (:func:`fe_is_shipped`), so the same command and configuration give
    the same report whatever the cache holds.
    """
    if setting == "yes":
        return True, "stiffness.fe = 'yes'"
    if setting == "no":
        return False, "stiffness.fe = 'no'"
    if fe_is_shipped(pair):
        return True, "stiffness.fe = 'auto' and FE data shipped with gearctl cover this design"
    return False, ("stiffness.fe = 'auto' and no FE data shipped with gearctl cover this design "
                   "(set stiffness.fe = 'yes' to mesh and solve it)")


def stage_stiffness(run: Run, geometry: GeometryResult) -> StiffnessResult:
    """k(theta) of every model in ``stiffness.models`` (+ the plant's and controller's, + FE).

    Writes ``stiffness.json`` and ``stiffness_<model>.csv``. A model outside its domain is
    recorded as not applicable, another failing model as failed; the stage fails only when no
    model succeeded.
    """
    from gearctl.stiffness import mesh_stiffness

    cfg = run.config
    pair = geometry.pair
    models = list(dict.fromkeys(cfg.stiffness.models))
    for needed in (cfg.stiffness.plant, cfg.controller_model):
        if needed not in models:
            models.append(needed)
    want_fe, reason = fe_decision(cfg.stiffness.fe, pair)
    if want_fe and "fe" not in models:
        models.append("fe")
    if not want_fe and "fe" in models:
        models.remove("fe")
    curves: dict[str, Any] = {}
    failures: dict[str, str] = {}
    not_applicable: dict[str, str] = {}
    for model in models:
        kwargs = {} if model == "fe" else {"n_points": cfg.stiffness.n_points}
        try:
            curves[model] = mesh_stiffness(pair, model=model, **kwargs)
        except KeyboardInterrupt:  # Ctrl-C (errors.Interrupted too): never a model failure
            raise
        except ModelNotApplicable as exc:
            not_applicable[model] = str(exc)
        except (GearctlError, ImportError, ValueError, RuntimeError) as exc:
            failures[model] = f"{type(exc).__name__}: {exc}"
    if not curves:
        listed = "; ".join(f"{m}: {e}" for m, e in {**failures, **not_applicable}.items())
        raise GearctlError(f"no stiffness model succeeded: {listed}")
    result = StiffnessResult(curves, {m: r.summary() for m, r in curves.items()}, failures,
                             not_applicable, cfg.stiffness.plant, cfg.controller_model,
                             "fe" in curves, reason)
    run.write_json("stiffness.json", result.summary())
    for m, r in curves.items():
        run.track(r.to_csv(run.out_dir / f"stiffness_{m}.csv"))
    return result


def needed_curve(stiffness: StiffnessResult, model: str, purpose: str) -> Any:
    """The curve of ``model`` from the stiffness stage, or an error naming why it is missing."""
    if model in stiffness.curves:
        return stiffness.curves[model]
    if model in stiffness.not_applicable:
        raise ModelNotApplicable(f"the {purpose} stiffness model {model!r} is not applicable to "
                                 f"this design: {stiffness.not_applicable[model]}")
    reason = stiffness.failures.get(model, "not computed")
    raise GearctlError(f"the {purpose} stiffness model {model!r} is not available ({reason}); "
                       f"choose another in [stiffness]")


# =============================================================================================
# harmonics
# =============================================================================================
def stage_harmonics(run: Run, stiffness: StiffnessResult) -> HarmonicsResult:
    """Fourier series of every curve and its reconstruction error; ``harmonics.json``/``.csv``."""
    n = run.config.stiffness.harmonics
    rows: dict[str, HarmonicsRow] = {}
    series: dict[str, Any] = {}
    for model, ms in stiffness.curves.items():
        s = ms.fourier(n)
        series[model] = s
        t = np.linspace(0, ms.period, 2048, endpoint=False)
        exact = ms.evaluate(t)
        errors = {}
        for m in sorted({1, 3, 5, n}):
            if m <= n:
                approx = ms.fourier(m).evaluate(t)
                errors[m] = float(np.sqrt(np.mean((approx - exact) ** 2)) / np.mean(exact))
        rows[model] = HarmonicsRow(model, float(s.mean), np.asarray(s.amplitudes).tolist(),
                                   np.asarray(s.phases).tolist(), errors)
    result = HarmonicsResult(n, rows, series)
    run.write_json("harmonics.json", result.summary())
    cols: dict[str, Any] = {"harmonic": np.arange(1, n + 1)}
    for model, row in rows.items():
        cols[f"{model}_amplitude_N_per_m"] = row.amplitudes
        cols[f"{model}_phase_rad"] = row.phases
    run.write_csv("harmonics.csv", cols)
    return result


# =============================================================================================
# normal form
# =============================================================================================
def final_speed(cfg: Any) -> float:
    """Pinion speed at the end of the reference profile [rad/s] (exact integral)."""
    t, v = np.asarray(cfg.reference.times), np.asarray(cfg.reference.values)
    return float(cfg.reference.gain * np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))


def stage_normal_form(run: Run, geometry: GeometryResult, stiffness: StiffnessResult) -> NormalFormResult:
    """pair2dof's normal form for the pinion and the gear output; internal stability at the
    final reference speed. Writes ``normal_form.json`` and ``normal_form.txt``."""
    from gearctl.models import operating_point, pair2dof

    cfg = run.config
    pair = geometry.pair
    ms = needed_curve(stiffness, cfg.controller_model, "controller")
    speed = final_speed(cfg)
    outputs: dict[str, NormalFormOutput] = {}
    for output in ("pinion", "gear"):
        system = pair2dof(pair, ms, damping_ratio=cfg.controller.damping_ratio, output=output,
                          n_harmonics=cfg.stiffness.harmonics, load=cfg.load.torque)
        nf = system.normal_form()
        entry = NormalFormOutput(output, int(nf.relative_degree), nf, str(nf))
        try:  # a failed analysis of one output is data of the result, not a failed stage
            x_op, _, p_op = operating_point(system, pinion_speed=speed, load_torque=cfg.load.torque)
            stab = nf.internal_stability(x_op, p_op)
            entry.eigenvalues = [complex(z) for z in np.asarray(stab.eigenvalues).ravel()]
            entry.classification = "none" if nf.n_eta == 0 else str(stab.classification)
            entry.operating_point = [float(v) for v in np.asarray(x_op).ravel()]
        except KeyboardInterrupt:
            raise
        except (GearctlError, ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            entry.stability_error = f"{type(exc).__name__}: {exc}"
        outputs[output] = entry
    result = NormalFormResult(outputs, cfg.controller_model, cfg.controller.damping_ratio, speed)
    run.write_json("normal_form.json", result.summary())
    run.write_text("normal_form.txt", "\n".join(
        f"== output: {o} (relative degree {e.relative_degree}) ==\n{e.text}\n" for o, e in outputs.items()))
    return result


# =============================================================================================
# design
# =============================================================================================
def stage_design(run: Run, geometry: GeometryResult) -> DesignResult:
    """The configured gains beside the recommended designs (r = 2 and the gear law's); the Kp
    sweep and the gain surfaces. Writes ``design.json``, ``gain_surface.npz``,
    ``gain_surface_wide.npz``."""
    from gearctl.design import ErrorDynamics, surfaces
    from gearctl.design.report import recommend_gains

    cfg = run.config
    d = cfg.design
    teeth = geometry.pair.pinion.teeth
    speed = d.speed
    configured = ErrorDynamics.from_pi(cfg.controller.kp, cfg.controller.ki)
    entries = [DesignEntry(f"configured (Kp = {cfg.controller.kp:g}, Ki = {cfg.controller.ki:g})",
                           "configured", configured, {})]
    rec = recommend_gains(speed, teeth)
    better = rec.design
    entries.append(DesignEntry(f"better design (Kp = {better.kp:.4g}, Ki = {better.ki:.4g})", "better",
                               better, {}))
    gear_order = _gear_order()
    rec_g = recommend_gains(speed, teeth, order=gear_order)
    gains_g = ", ".join(f"{g:.4g}" for g in rec_g.design.gains)
    entries.append(DesignEntry(f"better design, gear law r = {gear_order} (K = {gains_g})", "better-gear",
                               rec_g.design, {}))
    for e in entries:
        e.summary_data = _jsonable(e.design.summary(speed, teeth))
    sweep = surfaces.impulse_sweep("kp", np.array([1.0, 2.0, 5.0, 10.0, 20.0, 40.0]), cfg.controller.ki,
                                   np.linspace(0.0, 10.0, 501 if run.quick else 2001))
    n = d.grid
    marks = {"configured": (cfg.controller.kp, cfg.controller.ki), "better": (better.kp, better.ki)}
    surf = surfaces.gain_surface((d.kp_min, d.kp_max, n), (d.ki_min, d.ki_max, n), speed=speed, teeth=teeth)
    inside = {k: v for k, v in marks.items() if d.kp_min <= v[0] <= d.kp_max and d.ki_min <= v[1] <= d.ki_max}
    surf = surf.with_marks(**inside)
    kps = [v[0] for v in marks.values()]
    kis = [v[1] for v in marks.values()]
    kp_lo, kp_hi = min(d.kp_min, min(kps) / 3), max(10 * d.kp_max, 3 * max(kps))
    ki_lo, ki_hi = min(d.ki_min, min(kis) / 3), max(1e4 * d.ki_max, 3 * max(kis))
    wide = surfaces.gain_surface((kp_lo, kp_hi, n, "log"), (ki_lo, ki_hi, n, "log"), speed=speed,
                                 teeth=teeth).with_marks(**marks)
    result = DesignResult(entries, speed, teeth, rec.rationale, sweep, surf, wide)
    run.write_json("design.json", result.summary())
    for name, sf in (("gain_surface", surf), ("gain_surface_wide", wide)):
        run.track(sf.to_npz(run.out_dir / f"{name}.npz"))
    return result


def _gear_order() -> int:
    from gearctl.run.simulation import _gain_count

    return _gain_count("gear")


def _jsonable(obj: Any) -> Any:
    from gearctl._io import to_jsonable

    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (complex, np.complexfloating)):
        return [float(obj.real), float(obj.imag)]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return to_jsonable(obj)


# =============================================================================================
# simulation
# =============================================================================================
#: RK4 is stable for |lambda| dt up to ~2.8 on the real axis; keep a margin for k(theta) > mean.
RK4_STEP_FACTOR = 1.5


def step_for_mode(lam: float, max_dt: float, factor: float = RK4_STEP_FACTOR) -> float:
    """RK4 step [s] for a loop whose fastest mode is ``lam`` [1/s]: min(max_dt, factor / lam),
    rounded down to two significant digits (the verdict's cells and the train loops)."""
    dt = min(max_dt, factor / max(lam, 1e-12))
    digits = 10.0 ** (math.floor(math.log10(dt)) - 1)
    return float(f"{math.floor(dt / digits * (1 + 1e-12)) * digits:.2g}")


def stable_step(dt: float, fastest: float, quick: bool) -> tuple[float, str]:
    """Check the RK4 step ``dt`` [s] against the fastest internal-dynamics mode [1/s].

    Returns the step to use and a note (``""`` when the step is fine): with ``quick`` a too large
    step is reduced below ``RK4_STEP_FACTOR / fastest``; with full settings it is kept and the
    note warns.
    """
    if not fastest > 0:
        return dt, ""
    dt_max = RK4_STEP_FACTOR / fastest
    if dt <= dt_max:
        return dt, ""
    if quick:
        digits = 10.0 ** math.floor(math.log10(dt_max))
        new_dt = math.floor(dt_max / digits) * digits
        return new_dt, (f"--quick: RK4 step reduced from {dt:g} s to {new_dt:g} s, below "
                        f"{RK4_STEP_FACTOR:g}/|lambda| for the fastest internal-dynamics mode "
                        f"|lambda| = {fastest:.4g} 1/s found by the normal-form stage.")
    return dt, (f"integrator.dt = {dt:g} s exceeds {RK4_STEP_FACTOR:g}/|lambda| = {dt_max:.3g} s for "
                f"the fastest internal-dynamics mode (|lambda| = {fastest:.4g} 1/s): RK4 may diverge; "
                "a smaller step is advisable.")


def storage_rate(cfg: Any, pair: Any) -> float:
    """The storage rate of the run [Hz]: ``integrator.output_rate`` when set, else
    ``gearctl.defaults.default_output_rate`` for the pinion's teeth and the top reference speed
    (the metrics are computed at the full integration rate either way)."""
    rate = cfg.integrator.output_rate
    if rate:
        return float(rate)
    from gearctl import defaults

    return defaults.default_output_rate(pair.pinion.teeth, final_speed(cfg))


def _tasks(run: Run, cfg: Any, curves: dict[str, Any], design: DesignResult | None) -> list[SimTask]:
    """(case x law) with the configured gains, then the model-based laws with the recommended
    gains on the first case."""
    plant, ctrl = cfg.stiffness.plant, cfg.controller_model
    common = {"plant_curve": curves[plant], "controller_curve": curves[ctrl], "plant_model": plant,
              "controller_model": ctrl, "cache": cfg.simulation.cache}
    tasks = [SimTask(cfg, case, law, law, **common) for case in cfg.simulation.cases
             for law in cfg.controller.laws]
    if cfg.simulation.better_design and design is not None:
        better = design.entry("better")
        better_g = design.entry("better-gear")
        for law in cfg.controller.laws:
            if law == "baseline" or better is None:
                continue
            kp, ki = better.design.kp, better.design.ki
            ctrl_cfg = dataclasses.replace(cfg.controller, kp=float(kp), ki=float(ki), gains=())
            label = f"{law}, Kp {kp:.4g} Ki {ki:.4g}"
            if law == "gear" and better_g is not None:
                ctrl_cfg = dataclasses.replace(ctrl_cfg, gains=better_g.gains)
                label = "gear, K " + " ".join(f"{g:.4g}" for g in better_g.gains)
            tasks.append(SimTask(dataclasses.replace(cfg, controller=ctrl_cfg), cfg.simulation.cases[0],
                                 law, label, **common))
    return tasks


def row_from_outcome(task: SimTask, out: TaskOutcome) -> SimulationRow:
    """The typed row of one finished task."""
    c = task.config.controller
    return SimulationRow(task.case, task.label, task.law, tuple(c.gains), c.kp, c.ki, out.status,
                         out.diagnosis, out.error_type, out.metrics, out.result, out.from_cache,
                         out.divergence_time)


def outcome_line(label: str, out: Any) -> str:
    """The stderr line of one finished row (with its reason when not ok)."""
    if isinstance(out, TaskOutcome):
        cached = " (cached)" if out.from_cache else ""
        if out.status == "ok":
            return f"      {label}: ok{cached}"
        why = out.diagnosis.splitlines()[0][:160] if out.diagnosis else ""
        return f"      {label}: {out.status}{cached}: {why}"
    return f"      {label}: failed: {type(out).__name__}: {out}"


class StageInterrupted(KeyboardInterrupt):
    """Ctrl-C inside a stage that kept what had finished: ``result`` is the partial result."""

    def __init__(self, result: Any):
        super().__init__("interrupted")
        self.result = result


def run_task_list(run: Run, tasks: list[SimTask], workers: int, desc: str,
                  on_outcome: Any = None) -> tuple[dict[int, TaskOutcome], bool]:
    """Run ``tasks`` in ``workers`` processes; return (index -> outcome, interrupted).

    A worker that died or raised is a ``failed`` outcome with the exception's type. Ctrl-C stops
    the pool; the outcomes that finished are returned with ``interrupted = True``.
    ``on_outcome(i, outcome)``, if given, is called as each outcome arrives (cache hits first).
    """
    from gearctl._pool import run_tasks
    from gearctl.run.simulation import cached_outcome

    def label(i: int) -> str:
        return _cell_label(tasks[i]) if desc.startswith("verdict") else tasks[i].label

    outcomes: dict[int, TaskOutcome] = {}
    try:
        # cache hits are read here: no worker is started for them and no result crosses a pipe
        for i, task in enumerate(tasks):
            hit = cached_outcome(task) if task.cache else None
            if hit is not None:
                outcomes[i] = hit
                run.say(outcome_line(label(i), hit))
                if on_outcome is not None:
                    on_outcome(i, hit)
        todo = [i for i in range(len(tasks)) if i not in outcomes]
        n_workers = max(1, min(workers, len(todo)))
        for j, ok, value in run_tasks(run_task, [tasks[i] for i in todo], n_workers, desc=desc):
            i = todo[j]
            if not ok and isinstance(value, KeyboardInterrupt):  # Ctrl-C (errors.Interrupted too)
                return outcomes, True
            if not ok:
                value = TaskOutcome("failed", f"{type(value).__name__}: {value}", type(value).__name__)
            outcomes[i] = value
            run.say(outcome_line(label(i), value))
            if on_outcome is not None:
                on_outcome(i, value)
    except KeyboardInterrupt:
        return outcomes, True
    return outcomes, False


def _cell_label(task: SimTask) -> str:
    return (f"{task.plant_model}, zeta {task.damping_ratio:g}, scale {task.stiffness_scale:g}, "
            f"{task.law}")


def stage_simulation(run: Run, geometry: GeometryResult, stiffness: StiffnessResult,
                     normal_form: NormalFormResult | None = None,
                     design: DesignResult | None = None) -> SimulationStageResult:
    """``simulation.cases`` x ``controller.laws`` (+ the recommended gains on the first case).

    Writes ``simulation.json``, ``headline.csv`` and ``simulation/case<N>_<label>.npz``. Ctrl-C
    keeps the rows that finished (raised as :class:`StageInterrupted` with the partial result).
    """
    cfg = run.config
    plant, ctrl = cfg.stiffness.plant, cfg.controller_model
    curves = {plant: needed_curve(stiffness, plant, "plant"),
              ctrl: needed_curve(stiffness, ctrl, "controller")}
    fastest = max((o.fastest_mode for o in normal_form.outputs.values()), default=0.0) if normal_form else 0.0
    dt, note = stable_step(cfg.integrator.dt, fastest, run.quick)
    if note:
        run.note(note)
    cfg = replace_integrator(cfg, dt=dt, output_rate=storage_rate(cfg, geometry.pair))
    tasks = _tasks(run, cfg, curves, design)
    workers = 1 if run.quick else min(len(tasks), cfg.simulation.workers)
    writer = _RowWriter(run)
    try:
        outcomes, interrupted = run_task_list(run, tasks, workers, "simulation",
                                              on_outcome=lambda i, o: writer.submit(tasks[i], o))
    finally:
        written = writer.finish()  # every submitted file complete (each is written atomically)
    rows = [row_from_outcome(tasks[i], outcomes[i]) for i in range(len(tasks)) if i in outcomes]
    for r in rows:
        r.file = written.get((r.case, r.label), "")
    best, verdict = headline(rows, cfg.simulation.cases)
    result = SimulationStageResult(rows, plant, ctrl, cfg.integrator.method, dt, cfg.integrator.t_end,
                                   cfg.integrator.output_rate, cfg.controller.damping_ratio, best, verdict,
                                   interrupted, run.quick)
    if run.quick:
        result.verdict.insert(0, "Quick mode: a layout check on short horizons (the run-up is not "
                              "finished); these numbers are not results.")
    _write_simulation(run, result)
    if interrupted:
        raise StageInterrupted(result)
    if rows and all(r.status in ("failed",) for r in rows):
        raise GearctlError("every simulation failed: " + "; ".join(r.diagnosis for r in rows))
    return result


HEADLINE_KEY = "gear_speed_ripple_p2p_rad_per_s"


def headline(rows: list[SimulationRow], cases: Any) -> tuple[dict[int, str], list[str]]:
    """Per case: the smoothest row among those that track, and a sentence saying so."""
    best: dict[int, str] = {}
    verdict: list[str] = []
    for case in cases:
        mine = [r for r in rows if r.case == case]
        if not mine:
            continue
        ranked = sorted((r for r in mine
                         if r.tracks and math.isfinite(r.metrics.get(HEADLINE_KEY, math.nan))),
                        key=lambda r: r.metrics[HEADLINE_KEY])
        others = [r for r in mine if r not in ranked]
        not_ranked = "; ".join(f"{r.label}: " + (r.status if r.status != "ok" else
                                                 "does not track" if r.tracks is False else
                                                 "tracking not measured") for r in others)
        if not ranked:
            verdict.append(f"Case {case}: no law tracks its reference, so none is ranked"
                           + (f" ({not_ranked})." if not_ranked else "."))
            continue
        w = ranked[0]
        best[case] = w.label
        ratio = ", ".join(f"{o.label} {o.metrics[HEADLINE_KEY] / w.metrics[HEADLINE_KEY]:.3g}x"
                          for o in ranked[1:] if w.metrics[HEADLINE_KEY] > 0)
        tied = [f"'{o.label}'" for o in ranked[1:]
                if within_tie(o.metrics[HEADLINE_KEY], w.metrics[HEADLINE_KEY])]
        verdict.append(f"Case {case}: among the laws that track, the smoothest output shaft comes from "
                       f"'{w.label}': gear-speed ripple {w.metrics[HEADLINE_KEY]:.3g} rad/s peak-to-peak"
                       + (f" (others: {ratio} of it)" if ratio else "")
                       + (f"; {', '.join(tied)} within {TIE_MARGIN:.0%} of it: a tie at the "
                          "verdict's resolution (docs/running.md, Ties)" if tied else "")
                       + f", peak input torque {w.metrics.get('peak_input_torque_N_m', math.nan):.3g} N m"
                       + (f". Not ranked: {not_ranked}." if not_ranked else "."))
    return best, verdict


def _slug(label: str) -> str:
    # keep '+' so that "K 2.439e+04" does not read as 2.439e-04 in the file name
    return re.sub(r"[^A-Za-z0-9.+]+", "-", label).strip("-")


def _row_file(case: int, label: str) -> str:
    return f"simulation/case{case}_{_slug(label)}.npz"


class _RowWriter:
    """Writes each finished row's ``simulation/case<N>_<label>.npz`` in a background thread as
    its outcome arrives, so that the compression (zlib releases the GIL) overlaps the rows still
    running instead of following them: measured on the default run (quiet 2-core machine), the
    parent spent ~30 s compressing 11 rows one after the other after the last simulation."""

    def __init__(self, run: Run):
        from concurrent.futures import ThreadPoolExecutor

        self.run = run
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gearctl-npz")
        self.futures: dict[tuple[int, str], Any] = {}

    def submit(self, task: SimTask, out: TaskOutcome) -> None:
        if out.result is None:
            return
        rel = _row_file(task.case, task.label)
        path = self.run.out_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        self.futures[(task.case, task.label)] = self.pool.submit(out.result.to_npz, path)

    def finish(self) -> dict[tuple[int, str], str]:
        """Wait for every write; (case, label) -> the relative path of each file written. A
        failed write raises (as a write in the stage itself would)."""
        self.pool.shutdown(wait=True)
        written: dict[tuple[int, str], str] = {}
        for (case, label), fut in self.futures.items():
            self.run.track(fut.result())
            written[(case, label)] = _row_file(case, label)
        return written


def _write_simulation(run: Run, result: SimulationStageResult) -> None:
    """``simulation.json`` and ``headline.csv`` (the rows' npz files are the _RowWriter's)."""
    run.write_json("simulation.json",
                   {**result.summary(), "controller_stiffness": stiffness_spec(run.config)})
    rows = [r.summary() for r in result.rows]
    fixed = ["case", "controller", "law", "status", "tracks", "diagnosis"]
    cols = sorted({k for row in rows for k in row if k not in fixed and not isinstance(row[k], list)})
    table: dict[str, Any] = {k: [row.get(k, "") for row in rows] for k in fixed}
    for k in cols:
        table[k] = [row.get(k, "") for row in rows]
    table["gains"] = [" ".join(f"{g!r}" for g in row["gains"]) for row in rows]
    run.write_csv("headline.csv", table)


# =============================================================================================
# stability
# =============================================================================================
#: Laws whose Floquet chart the run computes (the thesis' collocated law diverges physically).
STABILITY_LAWS = ("pinion",)


def stage_stability(run: Run, geometry: GeometryResult,
                    stiffness: StiffnessResult) -> StabilityStageResult:
    """Floquet stability chart of the pinion law's internal dynamics on the run's plant
    (``gearctl.stability.stability_chart``): pinion speeds from 100 rad/s to 1.1 x the final
    reference speed x the verdict matrix's damping ratios (``--quick``: 41 speeds, the configured
    damping ratio), with the crossings of the run's reference run-up. Writes ``stability.json``."""
    from gearctl.run.simulation import _profile
    from gearctl.run.verdict import DAMPING_RATIOS
    from gearctl.stability import stability_chart

    cfg = run.config
    plant = cfg.stiffness.plant
    curve = needed_curve(stiffness, plant, "plant")
    top = final_speed(cfg)
    speeds = np.linspace(100.0, 1.1 * top, 41 if run.quick else 221)
    zetas = (cfg.controller.damping_ratio,) if run.quick else tuple(
        sorted({*DAMPING_RATIOS, cfg.controller.damping_ratio}))
    law = STABILITY_LAWS[0]
    chart = stability_chart(law, speeds, damping_ratios=zetas, view="internal", pair=geometry.pair,
                            plant_stiffness=curve, controller_stiffness=stiffness_spec(cfg),
                            load=cfg.load.torque, load_knowledge=cfg.load.knowledge,
                            kp=cfg.controller.kp, ki=cfg.controller.ki)
    profile = _profile(cfg, 1.0)
    summary = dict(chart.summary(damping_ratio=cfg.controller.damping_ratio))
    summary["run_up"] = chart.run_up(profile, damping_ratio=cfg.controller.damping_ratio)
    summary["unstable_bands_by_damping_ratio"] = {f"{z:g}": chart.unstable_bands(damping_ratio=z)
                                                  for z in zetas}
    result = StabilityStageResult(law, chart, [float(w) for w in speeds], list(zetas), [1.0], plant,
                                  summary)
    run.write_json("stability.json", result.summary())
    return result


# =============================================================================================
# drive
# =============================================================================================
#: The load case the drive stage simulates.
DRIVE_CASE = 1


def _drive_scenario(cfg: Any, law: str, curves: dict[str, Any]) -> Any:
    """The scenario of load case 1 with ``law`` under ``cfg``: the settings of
    :func:`gearctl.run.simulation.simulate_case`, RK4 at ``integrator.dt``."""
    from gearctl.run.simulation import scenario_for

    return scenario_for(cfg, DRIVE_CASE, law, stiffness=curves, method="rk4")


def _drive_row(law: str, observer: str, exc: Exception) -> DriveRow:
    from gearctl.errors import DivergenceError

    name = type(exc).__name__
    if isinstance(exc, ModelNotApplicable):
        return DriveRow(law, "not applicable", str(exc), name, observer)
    if isinstance(exc, DivergenceError):
        return DriveRow(law, "diverged", str(exc), name, observer,
                        divergence_time=float(getattr(exc, "time", math.nan)))
    return DriveRow(law, "failed", f"{name}: {exc}", name, observer)


def _drive_study(run: Run, study_cfg: Any) -> dict[str, Any]:
    """``[drive_study]``: the lowest rates of every law on the default plant (gearctl.drive.study),
    cached per point; ``--quick``: 0.5 s horizon, the first two rates, no bisection (a layout
    check). Writes ``drive_study.json`` and ``drive_study.png``; Ctrl-C returns what is known."""
    from gearctl.drive.plot import study_figure
    from gearctl.drive.study import StudySettings, format_table, lowest_rates

    sc = study_cfg
    quick = run.quick
    st = StudySettings(0.5 if quick else sc.t_end, 0.1 if quick else 0.5, sc.method)
    rates = tuple(sc.rates[:2]) if quick else tuple(sc.rates)
    laws = tuple(run.config.controller.laws)
    if "baseline" not in laws:
        laws = ("baseline", *laws)  # the comparison needs it
    run.say(f"      drive study: {len(laws)} laws x {len(rates)} rates x {len(sc.delays)} delays"
            + (" (quick: a layout check)" if quick else ""))
    try:
        res = lowest_rates(laws, tuple(sc.delays), rates, sc.encoder_counts, sc.current_bandwidth, st,
                           sc.workers, refine=sc.refine and not quick)
    except KeyboardInterrupt:
        run.note("drive study interrupted: its finished points are cached; rerun to complete it")
        return {"interrupted": True, "table": [], "grid": [], "refine": [], "settings": {}}
    res.update(interrupted=False, quick=quick, plant="default pair and plant (gearctl.drive.study)",
               text=format_table(res["table"]))
    run.note("the drive study runs the default pair and plant, case 1, motor encoder only, EKF for "
             "the model-based laws, no torque limit (gearctl.drive.study), whatever [pair] says")
    run.write_json("drive_study.json", res)
    try:
        run.track(study_figure(res, run.out_dir / "drive_study.png"))
    except (OSError, ValueError, RuntimeError) as exc:  # a figure is not worth the stage
        run.note(f"drive study figure not drawn: {type(exc).__name__}: {exc}")
    return res


def stage_drive(run: Run, geometry: GeometryResult, stiffness: StiffnessResult) -> DriveStageResult:
    """Load case 1 of every law in ``controller.laws`` through the sampled-data drive of
    ``[drive]`` (:func:`gearctl.drive.sampled.simulate_sampled`), RK4 at ``integrator.dt`` over
    ``integrator.t_end`` (``--quick``: the quick horizon and step).

    The baseline law needs no observer and runs with ``observer = 'none'`` (a note says so).
    Writes ``drive.json``. Ctrl-C keeps the rows that finished (:class:`StageInterrupted`).
    """
    from gearctl.drive.sampled import simulate_sampled
    from gearctl.run.simulation import _finite_metrics

    cfg = run.config
    if cfg.drive is None:
        raise GearctlError("no [drive] table in the configuration")
    options = cfg.drive.options()
    plant, ctrl = cfg.stiffness.plant, cfg.controller_model
    curves = {plant: needed_curve(stiffness, plant, "plant"),
              ctrl: needed_curve(stiffness, ctrl, "controller")}
    cfg = replace_integrator(cfg, output_rate=storage_rate(cfg, geometry.pair))
    rows: list[DriveRow] = []
    interrupted = False
    for law in cfg.controller.laws:
        opts = options
        if law == "baseline" and options.observer != "none":
            opts = options.evolve(observer="none")
            run.note(f"the baseline law needs no observer: it runs with observer 'none' (drive.observer "
                     f"= {options.observer!r} is used by the model-based laws)")
        try:
            opts.check_law(law)
            sampled = simulate_sampled(_drive_scenario(cfg, law, curves), opts,
                                       desc=f"drive: {law}")
            metrics = _finite_metrics({k: v for k, v in sampled.summary().items() if k != "drive"})
            row = DriveRow(law, "ok", "", "", opts.observer, metrics)
        except KeyboardInterrupt:  # Ctrl-C (errors.Interrupted too): keep the finished rows
            interrupted = True
            break
        except (GearctlError, ValueError, RuntimeError, ArithmeticError) as exc:
            row = _drive_row(law, opts.observer, exc)
        rows.append(row)
        flag = " (asks for more than the torque limit)" if row.exceeds_torque_limit else ""
        why = f": {row.diagnosis.splitlines()[0][:160]}" if row.diagnosis else ""
        run.say(f"      {law}: {row.status}{flag}{why}")
    result = DriveStageResult(rows, options.summary(), DRIVE_CASE, cfg.integrator.dt,
                              cfg.integrator.t_end, interrupted, run.quick)
    if not interrupted and getattr(cfg, "drive_study", None) is not None:
        result.study = _drive_study(run, cfg.drive_study)
        result.interrupted = bool(result.study.get("interrupted"))
        interrupted = result.interrupted
    run.write_json("drive.json", result.summary())
    if interrupted:
        raise StageInterrupted(result)
    if rows and all(r.status == "failed" for r in rows):
        raise GearctlError("every drive simulation failed: " + "; ".join(r.diagnosis for r in rows))
    return result
