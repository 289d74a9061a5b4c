"""``gearctl run`` on a train file: geometry, stiffness, normal forms, cases, verdict, report.

The pair's pipeline (:mod:`gearctl.run.pipeline`) for a :class:`~gearctl.models.drivetrain.Drivetrain`
read from a ``[train]`` TOML file. Stages:

``geometry``
    Every stage's teeth, module, ratio, centre distance, contact ratio and mesh period.
``stiffness``
    Every mesh's stiffness curve (its own model, period and phase): mean, min, max [N/m].
``normal_form``
    The normal form of every body as the output (``gearctl.models.drivetrain.derive_train``):
    relative degree, alpha and beta at 400 rad/s and the train's load, and the internal
    dynamics' eigenvalues at the mean stiffness.
``cases``
    Load cases 1-3 (scaled to the train's load, :func:`gearctl.run.train_loop.scaled_case_load`)
    for every law, the controller at the nominal load, mesh damping ratio the train's,
    controller stiffness scale 1, on the verdict's compressed horizon.
``verdict``
    Case 1 for every law over plant stiffness model x mesh damping ratio :data:`DAMPING_RATIOS`
    x controller stiffness scale :data:`STIFFNESS_SCALES` (the pair's matrix,
    :mod:`gearctl.run.verdict`: every registered stiffness model that applies to every stage,
    :func:`plant_models`, each stage's curve computed under it; ``--quick``: the file's models
    only), ranking in every condition only the
    laws that track (:func:`gearctl.run.results.tracks`) and, when the train file gives the
    motor's ``torque_limit``, ask no larger peak motor torque over the whole run
    (:func:`flag_torque_limit`; the pair's ``[drive] torque_limit`` rule). Horizon as the pair's verdict: the
    run-up :data:`gearctl.run.verdict.SPEEDUP` times faster, :data:`SETTLING_S` of settling and a
    :data:`STEADY_S` steady window. Integrator: the compiled adaptive Dormand-Prince 5(4) at
    :data:`VERDICT_RTOL`, not RK4 at a stable step. Measured on ``two_stage`` (zeta 0.07, scale 1):
    RK4 at the step its fastest mode allows (|lambda| = 2.2e5 1/s, the -k/c internal mode; 5 us)
    gives the output-shaft law a ripple of 0.362 rad/s, then 0.170, 0.087, 0.052, 0.033 at 2.5,
    1.25, 0.625, 0.3125 us -- first-order error from every stiffness jump exciting that 5 us
    mode -- while the adaptive integrator gives 0.01148 (rtol 1e-5) and 0.01137 (1e-6); the
    baseline is 0.0716 (RK4 5 us), 0.0712 (2.5 us), 0.0709 (adaptive). A stable RK4 step would
    have ranked the output-shaft law behind the baseline by the step's error alone.
``step_check``
    The winner and the runner-up of the nominal condition again at a tolerance ten times
    tighter: the verdict's ripple must not be an artefact of the integrator. Likewise every
    cell of ``cases`` and ``verdict`` that diverged is run again at a tenth of the tolerance
    before it is called diverged (:func:`_retry_diverged`).

The cells run in parallel (:func:`gearctl._pool.run_tasks`) and are cached
(:class:`gearctl._cache.ResultCache`, namespace ``run-train``); Ctrl-C keeps the finished cells,
writes the report of what finished and re-raises. ``quick`` runs a reduced matrix (the train's
damping ratio, scale 1) and only case 1 on a 1.25 s horizon: a layout check, not a result.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from gearctl._io import atomic_write_json, to_jsonable
from gearctl._progress import say
from gearctl.errors import DivergenceError, GearctlError
from gearctl.models.drivetrain import Drivetrain, derive_train
from gearctl.run.simulation import tenth_tolerance
from gearctl.run.verdict import SPEEDUP, exceeds_limit

__all__ = ["DAMPING_RATIOS", "SETTLING_S", "STEADY_S", "STIFFNESS_SCALES", "cell_outcome",
           "flag_torque_limit", "is_train_file", "run_train_pipeline", "torque_limit_note",
           "torque_note", "train_headline", "train_winners"]

#: Mesh damping ratios of the verdict [-] (the pair's).
DAMPING_RATIOS = (0.03, 0.07, 0.12)
#: Controller stiffness scales (controller's k = scale x plant's k) [-] (the pair's).
STIFFNESS_SCALES = (0.9, 1.0, 1.1)
#: Settling after the run-up and steady window [s] (the pair's verdict).
SETTLING_S, STEADY_S = 0.5, 1.0
#: --quick: settling and steady window [s].
QUICK_SETTLING_S, QUICK_STEADY_S = 0.25, 0.25
#: Tolerance of the verdict's adaptive integrator [-] (the step check runs at a tenth of it).
VERDICT_RTOL = 1e-5
_CACHE_NAMESPACE = "run-train"
_TRAINS: dict[str, Drivetrain] = {}
#: Warnings (a fit used outside its domain, ...) of a plant model's stage curves, per model.
_CAVEATS: dict[str, list[str]] = {}
#: A verdict condition: (plant stiffness model, mesh damping ratio, controller stiffness scale).
Condition = tuple[str, float, float]


def default_workers() -> int:
    """Worker processes of the train pipeline: the CPU count, at most 4."""
    import os

    return max(1, min(4, os.cpu_count() or 1))


def is_train_file(path: str | Path | None) -> bool:
    """True when ``path`` (a TOML file or a shipped example name) holds a ``[train]`` table."""
    import tomllib

    if path is None:
        return False
    from gearctl.models.train_config import _example_path

    p = _example_path(str(path))
    if not p.is_file():
        p2 = Path(__file__).resolve().parents[1] / "examples" / f"{Path(str(path)).stem}.toml"
        if not p2.is_file():
            return False
        p = p2
    try:
        return "train" in tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


def _train(source: str, plant_model: str | None = None) -> Drivetrain:
    """The train of ``source``; with ``plant_model``, every stage's stiffness replaced by that
    model's curve of the stage (ModelNotApplicable propagates, naming the stage)."""
    from gearctl.models.train_config import load_train

    if source not in _TRAINS:
        _TRAINS[source] = load_train(source)
    train = _TRAINS[source]
    if plant_model is None:
        return train
    key = f"{source}\0{plant_model}"
    if key not in _TRAINS:
        import dataclasses
        import warnings

        from gearctl.errors import ModelNotApplicable
        from gearctl.stiffness import mesh_stiffness

        meshes = []
        for m in train.meshes:
            if getattr(m.stiffness, "model", None) == plant_model:
                meshes.append(m)
                continue
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")  # a fit's domain warning: a caveat, below
                    kw = {"quiet": True} if plant_model == "fe" else {}
                    k = mesh_stiffness(m.pair, model=plant_model, **kw)
            except ModelNotApplicable as exc:
                raise ModelNotApplicable(f"stage {m.name!r}: {exc}") from None
            for w in caught:
                text = f"stage {m.name!r}: {w.message}"
                if text not in _CAVEATS.setdefault(plant_model, []):
                    _CAVEATS[plant_model].append(text)
            meshes.append(dataclasses.replace(m, stiffness=k))
        _TRAINS[key] = dataclasses.replace(train, meshes=tuple(meshes))
    return _TRAINS[key]


def plant_models(source: str) -> tuple[list[str], dict[str, str]]:
    """The verdict's plant-model axis for the train of ``source``: every registered stiffness
    model (the pair verdict's :data:`gearctl.run.verdict.PLANT_MODELS`) that applies to every
    stage, and model -> reason for those that do not (:class:`ModelNotApplicable`). Computes
    (and caches on disk) the curves, FE included, so that workers find them. A model that
    applies with a warning (a fit extrapolated) is on the axis; :func:`model_caveats` says so."""
    from gearctl.errors import ModelNotApplicable
    from gearctl.run.verdict import PLANT_MODELS

    ok, not_applicable = [], {}
    for model in PLANT_MODELS:
        try:
            _train(source, model)
            ok.append(model)
        except ModelNotApplicable as exc:
            not_applicable[model] = str(exc)
    return ok, not_applicable


def model_caveats(models: Any) -> dict[str, list[str]]:
    """model -> the warnings its stage curves raised (:func:`_train`), for ``models``."""
    return {m: list(_CAVEATS[m]) for m in models if m and _CAVEATS.get(m)}


def _caveat_note(caveats: dict[str, list[str]]) -> str:
    if not caveats:
        return ""
    return " Caveat: " + "; ".join(f"{m} -- {', '.join(t.splitlines()[0][:200] for t in ts)}"
                                   for m, ts in sorted(caveats.items())) + "."


def _model_of(cell: dict[str, Any]) -> str:
    return str(cell.get("plant_model") or "file")


#: Scenario fields of a cell -> their summary.json keys (units in the keys).
_UNIT_KEYS = {"t_end": "t_end_s", "dt": "dt_s", "settling": "settling_s",
              "output_rate": "output_rate_Hz", "kp": "kp_1_per_s", "ki": "ki_1_per_s2"}


def _with_units(cell: dict[str, Any]) -> dict[str, Any]:
    return {_UNIT_KEYS.get(k, k): v for k, v in cell.items()}


def cell_outcome(task: dict[str, Any]) -> dict[str, Any]:
    """Run one cell (a picklable dict: ``source`` train file and :class:`TrainScenario` fields).

    Returns a JSON-able dict: the task's fields, ``status`` ('ok', 'diverged', 'failed'),
    ``diagnosis``, ``metrics`` (``simulate_train_case``) and ``tracks``; quantities with their
    unit in the key (``t_end_s``, ``settling_s``, ...).
    """
    from gearctl.run.train_loop import TrainScenario, simulate_train_case

    fields = {k: v for k, v in task.items() if k not in ("source", "cache", "plant_model")}
    out: dict[str, Any] = {**fields, "status": "ok", "diagnosis": "", "metrics": {}, "tracks": False,
                           "from_cache": False}
    if task.get("plant_model"):
        out["plant_model"] = task["plant_model"]
    sc = TrainScenario(_train(task["source"], task.get("plant_model")), **fields)
    cache = None
    if task.get("cache", True):
        from gearctl._cache import ResultCache

        cache = ResultCache(_CACHE_NAMESPACE)
        hit = cache.get(sc.key())
        if hit is not None:
            # the entry may have been stored by another task of the same run (a case-1 cell with
            # the train's own damping ratio is the verdict's nominal cell): this task's fields
            meta = {**hit[1], **fields, "from_cache": True}
            if task.get("plant_model"):
                meta["plant_model"] = task["plant_model"]
            return _with_units(meta)
    t0 = time.perf_counter()
    try:
        m = simulate_train_case(sc, desc="")
        out["metrics"] = m
        out["tracks"] = bool(m["tracks"])
    except DivergenceError as exc:
        out.update(status="diverged", diagnosis=str(exc).split(";")[0],
                   divergence_time_s=float(getattr(exc, "time", math.nan) or math.nan))
    except GearctlError as exc:
        out.update(status="failed", diagnosis=f"{type(exc).__name__}: {exc}")
    out["wall_time_s"] = time.perf_counter() - t0
    out = to_jsonable(out)
    if cache is not None and out["status"] != "failed":
        cache.put(sc.key(), {}, out)
    return _with_units(out)


def _run_cells(tasks: list[dict[str, Any]], workers: int, desc: str
               ) -> tuple[dict[int, dict[str, Any]], bool]:
    from gearctl._pool import run_tasks

    done: dict[int, dict[str, Any]] = {}
    try:
        for i, ok, value in run_tasks(cell_outcome, tasks, max(1, min(workers, len(tasks))),
                                      desc=desc):
            if not ok and isinstance(value, KeyboardInterrupt):
                return done, True
            if not ok:
                value = _with_units({**{k: v for k, v in tasks[i].items()
                                        if k not in ("source", "cache")},
                                     "status": "failed",
                                     "diagnosis": f"{type(value).__name__}: {value}",
                                     "metrics": {}, "tracks": False})
            done[i] = value
            m = value.get("metrics", {})
            say(f"  {desc}: {value.get('law')}, case {value.get('case')}"
                + (f", {value['plant_model']}" if value.get("plant_model") else "") + ", zeta "
                f"{value.get('damping_ratio')}, scale {value.get('stiffness_scale')}: "
                f"{value['status']}" + (f", ripple {m.get('gear_speed_ripple_p2p_rad_per_s', math.nan):.4g}"
                                        f" rad/s, tracks {value.get('tracks')}" if m else ""))
    except KeyboardInterrupt:
        return done, True
    return done, False


def _not_applicable_note(not_applicable: dict[str, str]) -> str:
    if not not_applicable:
        return ""
    return " Not applicable: " + "; ".join(f"{m} ({why.splitlines()[0][:160]})"
                                           for m, why in sorted(not_applicable.items())) + "."


def _retry_diverged(tasks: list[dict[str, Any]], done: dict[int, dict[str, Any]], workers: int,
                    desc: str) -> bool:
    """Run every diverged cell of ``done`` again at a tenth of its tolerance (in place).

    A divergence of the adaptive integrator at a loose tolerance can be the integrator's, not
    the loop's: measured on ``two_stage``, the output-shaft law at zeta 0.03, scale 1 diverges at
    0.084 s at rtol 1e-5 and runs to the end at 1e-6 (ripple 0.00955 rad/s). A retry that
    finishes replaces the cell (``retried_rtol`` says at which tolerance; the first outcome is
    kept in ``first_attempt``); one that diverges again leaves the cell diverged, now at both
    tolerances (``retried_rtol`` set, status still 'diverged'). Returns True on Ctrl-C."""
    idx = [i for i in sorted(done) if done[i].get("status") == "diverged"]
    if not idx:
        return False
    retry = [{**tasks[i], "rtol": tenth_tolerance(tasks[i]["rtol"])} for i in idx]
    again, interrupted = _run_cells(retry, workers, desc + " (diverged: tighter tolerance)")
    for j, i in enumerate(idx):
        if j not in again:
            continue
        first = {k: done[i].get(k) for k in ("status", "diagnosis", "divergence_time_s")}
        cell = again[j] if again[j].get("status") in ("ok", "diverged") else done[i]
        done[i] = {**cell, "retried_rtol": retry[j]["rtol"], "first_attempt": first}
    return interrupted


def _peak(cell: dict[str, Any]) -> float:
    return float(cell.get("metrics", {}).get("peak_input_torque_N_m", math.nan))


def _ripple(cell: dict[str, Any]) -> float:
    return float(cell.get("metrics", {}).get("gear_speed_ripple_p2p_rad_per_s", math.nan))


def flag_torque_limit(cells: list[dict[str, Any]], limit: float | None) -> int:
    """Set ``exceeds_torque_limit`` on every cell (in place): an ok cell whose requested peak
    motor torque |u| over the whole run (``peak_input_torque_N_m``) exceeds ``limit`` [N*m]
    (the train's ``torque_limit``; None: no cell is flagged). Returns the number flagged.

    The flag is applied to the finished cells, not inside the simulation: the loop has no torque
    saturation, and a law that needs more than the motor has is not ranked (the pair's
    ``[drive] torque_limit`` rule, :func:`gearctl.run.verdict.exceeds_limit`)."""
    n = 0
    for c in cells:
        flag = exceeds_limit(str(c.get("status", "")), c.get("metrics", {}) or {}, limit)
        c["exceeds_torque_limit"] = flag
        n += flag
    return n


def _cond(c: dict[str, Any]) -> Condition:
    return (_model_of(c), c["damping_ratio"], c["stiffness_scale"])


def train_winners(cells: list[dict[str, Any]]) -> dict[Condition, str | None]:
    """(plant model, damping ratio, scale) -> the law with the smallest output-shaft ripple among
    those that track and stay within the motor's torque limit (``exceeds_torque_limit`` not set;
    None: no such law); conditions with no finished cell, or only ``not applicable`` cells, are
    left out. A cell without ``plant_model`` is the file's own model ("file")."""
    groups: dict[Condition, list[dict[str, Any]]] = {}
    for c in cells:
        if c.get("status") == "not applicable":
            continue
        groups.setdefault(_cond(c), []).append(c)
    out: dict[Condition, str | None] = {}
    for cond, cs in groups.items():
        ranked = sorted((c for c in cs if c.get("status") == "ok" and c.get("tracks")
                         and not c.get("exceeds_torque_limit")
                         and math.isfinite(_ripple(c))), key=_ripple)
        out[cond] = ranked[0]["law"] if ranked else None
    return out


def train_headline(winners: dict[Condition, str | None], zetas: Any, scales: Any,
                   horizon: str, quick: bool = False, torque_limit: float | None = None,
                   models: Any = None) -> str:
    """The answer sentence: which law makes the output shaft smoothest, in how many conditions
    (among the laws that track and, with ``torque_limit`` [N*m], stay within it). ``models``:
    the plant stiffness models of the matrix (named in the conditions; default: those of
    ``winners``)."""
    track = ("the laws that track" if torque_limit is None else
             f"the laws that track within the motor's {torque_limit:g} N·m")
    models = list(models) if models is not None else sorted({k[0] for k in winners})
    counts: dict[str, int] = {}
    for w in winners.values():
        counts[w or "none"] = counts.get(w or "none", 0) + 1
    n = sum(counts.values())
    plant = (f"plant stiffness {', '.join(models)}, " if models and models != ["file"] else "")
    cond = (f"case 1, {plant}mesh damping ratio {', '.join(f'{z:g}' for z in zetas)}, controller "
            f"stiffness scale {', '.join(f'{s:g}' for s in scales)}; {horizon}")
    prefix = "Quick mode (a layout check, not a result): " if quick else ""
    if n == 0:
        return f"{prefix}No condition of the train verdict finished ({cond})."
    laws = sorted((k for k in counts if k != "none"), key=lambda k: -counts[k])
    none = counts.get("none", 0)
    if len(laws) == 1 and not none:
        return (f"{prefix}The {laws[0]} law makes the output shaft smoothest (the smallest "
                f"output-shaft speed ripple among {track}) in all {n} conditions "
                f"({cond}).")
    if not laws:
        return (f"{prefix}No law tracks{'' if torque_limit is None else ' within the torque limit'} "
                f"in any of the {n} conditions ({cond}).")
    several = len({k[0] for k in winners}) > 1

    def name(k: Condition) -> str:
        return (f"{k[0]}/" if several else "") + f"{k[1]:g}/{k[2]:g}"

    where = {w: ", ".join(name(k) for k, v in sorted(winners.items()) if v == w) for w in laws}
    label = "model/zeta/scale" if several else "zeta/scale"
    split = ", ".join(f"the {k} law in {counts[k]} ({label} {where[k]})" for k in laws)
    tail = (f"; in {none} no law tracks" + ("" if torque_limit is None else " within the limit")
            if none else "")
    return (f"{prefix}No single law is smoothest: among {track}, the smoothest in the "
            f"{n} conditions is {split}{tail} ({cond}).")


def torque_note(cells: list[dict[str, Any]], winners: dict[Condition, str | None]) -> str:
    """The input torque the winning laws ask over the whole run, beside the baseline's in the same
    conditions: a smoother output shaft bought with a torque no drive delivers has not won (the
    verdict itself ranks by ripple among the laws that track; this sentence puts the price beside
    it). Empty when no cell carries the torque metrics."""
    def worst(law: str, key: str, conds: set) -> float:
        vals = [float(c.get("metrics", {}).get(key, math.nan)) for c in cells
                if c.get("law") == law and _cond(c) in conds
                and c.get("status") == "ok"]
        vals = [v for v in vals if math.isfinite(v)]
        return max(vals) if vals else math.nan

    parts = []
    for law in sorted({w for w in winners.values() if w}):
        conds = {k for k, w in winners.items() if w == law}
        rms, peak = worst(law, "rms_input_torque_N_m", conds), worst(law, "peak_input_torque_N_m", conds)
        if not math.isfinite(rms):
            continue
        text = f"{law} up to {rms:.3g} N·m RMS (peak {peak:.3g} N·m)"
        base = worst("baseline", "rms_input_torque_N_m", conds) if law != "baseline" else math.nan
        if math.isfinite(base):
            text += f" where the baseline asks {base:.3g} N·m RMS"
        parts.append(text)
    if not parts:
        return ""
    return ("Input torque over the whole run in the conditions each law wins: " + "; ".join(parts)
            + ".")


def torque_limit_range(cells: list[dict[str, Any]]) -> tuple[float, float]:
    """The motor torque limits [N*m] under which the verdict of ``cells`` (flagged by
    :func:`flag_torque_limit`) stays what it is: from the largest peak |u| a winning cell asks
    (a lower limit would flag a winner) to the smallest peak of a flagged cell that tracks and
    is smoother than its condition's winner (a limit at or above it would let that law win;
    inf when no such cell). NaN, NaN when no condition has a winner."""
    winners = train_winners(cells)
    lo, hi = math.nan, math.inf
    for cond, w in winners.items():
        if w is None:
            continue
        here = [c for c in cells if c.get("status") == "ok" and _cond(c) == cond]
        best = next(c for c in here if c.get("law") == w)
        lo = abs(_peak(best)) if not math.isfinite(lo) else max(lo, abs(_peak(best)))
        for c in here:
            if c.get("exceeds_torque_limit") and c.get("tracks") and _ripple(c) < _ripple(best):
                hi = min(hi, abs(_peak(c)))
    return lo, hi


def torque_limit_note(cells: list[dict[str, Any]], limit: float | None) -> str:
    """One sentence on the laws the motor's torque limit removed from the ranking ('' if none
    or no limit): which law, in how many conditions, the smallest peak it asked for, and the
    range of limits over which the answer holds (:func:`torque_limit_range`)."""
    if limit is None:
        return ""
    laws: dict[str, list[float]] = {}
    for c in cells:
        if c.get("exceeds_torque_limit"):
            laws.setdefault(str(c.get("law")), []).append(_peak(c))
    if not laws:
        return f"Every law stays within the motor's torque limit of {limit:g} N·m."
    parts = [f"{law} in {len(p)} (peak {min(map(abs, p)):.3g} N·m or more)"
             for law, p in sorted(laws.items())]
    lo, hi = torque_limit_range(cells)
    holds = ""
    if math.isfinite(lo):
        holds = (f" The answer holds for a torque limit from {lo:.3g} N·m up to {hi:.3g} N·m "
                 f"(at {hi:.3g} N·m a law the limit removed would win a condition)"
                 if math.isfinite(hi) else f" The answer holds for any torque limit above "
                 f"{lo:.3g} N·m")
        holds += "."
    return (f"Not ranked, since they ask more than the motor's torque limit of {limit:g} N·m over "
            f"the whole run: " + ", ".join(parts) + "." + holds)


def _geometry(train: Drivetrain) -> dict[str, Any]:
    return train.summary()


def _stiffness(train: Drivetrain) -> list[dict[str, Any]]:
    import numpy as np

    rows = []
    for m in train.meshes:
        k = m.stiffness
        vals = np.asarray(getattr(k, "k", [getattr(k, "mean", math.nan)]), dtype=float)
        rows.append({"stage": m.name, "model": getattr(k, "model", type(k).__name__),
                     "k_mean_N_per_m": float(getattr(k, "mean", math.nan)),
                     "k_min_N_per_m": float(vals.min()), "k_max_N_per_m": float(vals.max()),
                     "mesh_period_rad": 2.0 * math.pi / m.pair.pinion.teeth,
                     "phase_rad": m.phase, "damping_ratio": m.damping_ratio})
    return rows


def _normal_forms(train: Drivetrain) -> list[dict[str, Any]]:
    rows = []
    for b in train.bodies:
        d = derive_train(train, b.name)
        mean = d.get("internal_stability_mean_stiffness", {})
        rows.append({"output": b.name, "relative_degree": d.get("relative_degree"),
                     "alpha_at_operating_point": d.get("alpha_at_operating_point"),
                     "beta_at_operating_point": d.get("beta_at_operating_point"),
                     "internal_dynamics_mean_stiffness": mean.get("classification",
                                                                  mean.get("stability")),
                     "internal_eigenvalues_mean_stiffness_1_per_s": mean.get("eigenvalues_real_per_s")})
    return rows


def run_train_pipeline(source: str | Path, out: str | Path, *, quick: bool = False,
                       workers: int | None = None, cache: bool = True,
                       laws: Any = None) -> dict[str, Any]:
    """Run the train pipeline (module docstring) on ``source`` and write ``out``.

    Writes ``summary.json`` (units in the keys), ``cells.json`` and ``report.html`` in ``out``,
    atomically, also after Ctrl-C (with what finished; then KeyboardInterrupt is re-raised).

    ``laws`` limits the laws (default: every law of the train, ``law_names``).

    Returns
    -------
    dict
        The summary (``headline``, ``geometry``, ``stiffness``, ``normal_form``, ``cases``,
        ``verdict``, ``step_check``, ``interrupted``).
    """
    from gearctl.run.train_loop import law_names, resolve_law

    source = str(source)
    train = _train(source)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or default_workers()
    laws = law_names(train) if laws is None else [resolve_law(train, w) for w in laws]
    zeta0 = train.meshes[0].damping_ratio
    settling, steady = (QUICK_SETTLING_S, QUICK_STEADY_S) if quick else (SETTLING_S, STEADY_S)
    run_up = 3.0 / SPEEDUP
    t_end = run_up + settling + steady
    horizon = (f"run-up {SPEEDUP:g}x faster (400 rad/s at the motor at {run_up:g} s), then "
               f"{settling:g} s settling and a {steady:g} s steady window; controller at the "
               f"nominal load")
    summary: dict[str, Any] = {"train": train.name, "source": source, "quick": quick,
                               "laws": laws, "interrupted": False,
                               "assumptions": {
                                   "load_knowledge": "nominal",
                                   "damping_ratios": list(DAMPING_RATIOS if not quick else (zeta0,)),
                                   "stiffness_scales": list(STIFFNESS_SCALES if not quick else (1.0,)),
                                   "stiffness_models": sorted({getattr(m.stiffness, "model", "?")
                                                               for m in train.meshes}),
                                   "torque_limit_N_m": train.torque_limit,
                                   "horizon": horizon}}
    base = {"source": source, "speedup": SPEEDUP, "settling": settling, "t_end": t_end,
            "load_knowledge": "nominal", "cache": cache, "method": "auto", "rtol": VERDICT_RTOL}

    def write(interrupted: bool = False) -> None:
        summary["interrupted"] = interrupted
        atomic_write_json(out / "summary.json", to_jsonable(summary))
        from gearctl.report.train_report import write_train_report

        write_train_report(summary, out / "report.html")

    try:
        say(f"train {train.name!r}: geometry, stiffness, normal forms")
        summary["geometry"] = _geometry(train)
        summary["stiffness"] = _stiffness(train)
        summary["normal_form"] = _normal_forms(train)
        cases = (1,) if quick else (1, 2, 3)
        case_tasks = [{**base, "law": law, "case": c, "damping_ratio": None,
                       "stiffness_scale": 1.0} for c in cases for law in laws]
        done, interrupted = _run_cells(case_tasks, workers, "train cases")
        interrupted = interrupted or _retry_diverged(case_tasks, done, workers, "train cases")
        summary["cases"] = [done[i] for i in sorted(done)]
        flag_torque_limit(summary["cases"], train.torque_limit)
        if interrupted:
            raise KeyboardInterrupt
        zetas = (zeta0,) if quick else DAMPING_RATIOS
        scales = (1.0,) if quick else STIFFNESS_SCALES
        if quick:
            models, not_applicable = [None], {}
        else:
            say(f"train {train.name!r}: the stiffness of every stage under every plant model")
            models, not_applicable = plant_models(source)
        v_tasks = [{**base, "law": law, "case": 1, "damping_ratio": z, "stiffness_scale": s,
                    **({"plant_model": m} if m else {})}
                   for m in models for z in zetas for s in scales for law in laws]
        done, interrupted = _run_cells(v_tasks, workers, "train verdict")
        interrupted = interrupted or _retry_diverged(v_tasks, done, workers, "train verdict")
        cells = [done[i] for i in sorted(done)]
        flag_torque_limit(cells, train.torque_limit)
        winners = train_winners(cells)
        names = [m or "file" for m in models]
        summary["assumptions"]["verdict_plant_models"] = names
        caveats = model_caveats(models)
        summary["verdict"] = {
            "cells": cells, "damping_ratios": list(zetas), "stiffness_scales": list(scales),
            "plant_models": names, "not_applicable": not_applicable, "model_caveats": caveats,
            "torque_limit_N_m": train.torque_limit,
            "winners": [{"plant_model": m, "damping_ratio": z, "stiffness_scale": s, "law": w}
                        for (m, z, s), w in sorted(winners.items())],
            "headline": train_headline(winners, zetas, scales, horizon, quick, train.torque_limit,
                                       names) + _not_applicable_note(not_applicable)
                        + _caveat_note(caveats),
            "torque_limit_note": torque_limit_note(cells, train.torque_limit),
            "torque_note": torque_note(cells, winners)}
        summary["headline"] = " ".join(t for t in (summary["verdict"]["headline"],
                                                   summary["verdict"]["torque_limit_note"],
                                                   summary["verdict"]["torque_note"]) if t)
        if interrupted:
            raise KeyboardInterrupt
        if not quick:
            summary["step_check"] = _step_check(cells, base, workers)
    except KeyboardInterrupt:
        summary.setdefault("headline", "Interrupted before the verdict finished.")
        write(True)
        raise
    write(False)
    return summary


def _step_check(cells: list[dict[str, Any]], base: dict[str, Any], workers: int
                ) -> list[dict[str, Any]]:
    """The two smoothest tracking laws of the nominal condition again at a tenth of the tolerance."""
    file_models = {getattr(m.stiffness, "model", None) for m in _train(base["source"]).meshes}
    own = next(iter(file_models)) if len(file_models) == 1 else None  # the file's model's cells

    def nominal_model(c: dict[str, Any]) -> bool:
        return c.get("plant_model") in (None, own)

    nominal = [c for c in cells if c["damping_ratio"] == 0.07 and c["stiffness_scale"] == 1.0
               and nominal_model(c) and c.get("status") == "ok" and c.get("tracks")]
    ranked = sorted(nominal, key=_ripple)[:2]
    tasks = [{**base, "law": c["law"], "case": 1, "damping_ratio": 0.07, "stiffness_scale": 1.0,
              "rtol": tenth_tolerance(base["rtol"]),
              **({"plant_model": c["plant_model"]} if c.get("plant_model") else {})}
             for c in ranked]
    done, interrupted = _run_cells(tasks, workers, "train step check")
    rows = []
    for i, c in enumerate(ranked):
        if i not in done:
            continue
        r_half = _ripple(done[i])
        rows.append({"law": c["law"], "plant_model": c.get("plant_model", "file"), "rtol": base["rtol"],
                     "ripple_p2p_rad_per_s": _ripple(c), "rtol_tight": tenth_tolerance(base["rtol"]),
                     "ripple_p2p_tight_rad_per_s": r_half,
                     "relative_change": (r_half - _ripple(c)) / _ripple(c),
                     # the peak torque of a model-based law is not converged in the tolerance:
                     # shown so that a torque-limit flag can be seen to hold at both
                     "peak_input_torque_N_m": _peak(c), "peak_input_torque_tight_N_m": _peak(done[i])})
    if interrupted:
        raise KeyboardInterrupt
    return rows


def check_source(source: str | Path) -> Drivetrain:
    """Load the train of ``source``; an invalid file raises InputError naming the stage."""
    return _train(str(source))
