"""The short HTML report of ``gearctl run`` on a train file (answer first).

Built from the train pipeline's ``summary.json`` content (:mod:`gearctl.run.train`) with the
shared page builder :class:`gearctl.report.html.HtmlReport`: the verdict sentence and its
assumptions, the verdict matrix, the load cases, the per-stage geometry, stiffness and TE, and the
normal form of every shaft.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gearctl.report.html import HtmlReport

__all__ = ["write_train_report"]


def _num(v: Any) -> Any:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return v
    return f if math.isfinite(f) else None


def _cell_metric(c: dict[str, Any], key: str) -> Any:
    return _num(c.get("metrics", {}).get(key)) if c.get("status") == "ok" else None


def _law_rows(cells: list[dict[str, Any]], with_conditions: bool) -> tuple[list[list[Any]], list[str]]:
    rows, classes = [], []
    for c in cells:
        tracks = bool(c.get("tracks"))
        head = ([c.get("plant_model", "file"), c.get("damping_ratio"), c.get("stiffness_scale")]
                if with_conditions else [c.get("case")])
        status = str(c.get("status"))
        if c.get("retried_rtol"):  # diverged at the verdict's tolerance, run again tighter
            status += f" (rtol {c['retried_rtol']:g}; diverged at the first)"
        rows.append([*head, c.get("law"), status,
                     _cell_metric(c, "gear_speed_ripple_p2p_rad_per_s"),
                     _cell_metric(c, "gear_tracking_error_steady_mean_rad"),
                     _cell_metric(c, "gear_speed_error_steady_mean_rad_per_s"),
                     _cell_metric(c, "rms_input_torque_steady_N_m"),
                     _cell_metric(c, "gear_tracking_error_max_rad"),
                     _cell_metric(c, "rms_input_torque_N_m"),
                     _cell_metric(c, "peak_input_torque_N_m"),
                     ("yes" if tracks else "no")
                     + ("; peak torque above the limit" if c.get("exceeds_torque_limit") else "")])
        ok = tracks and not c.get("exceeds_torque_limit")
        classes.append("fail" if c.get("status") != "ok" else ("" if ok else "notrack"))
    return rows, classes


_LAW_HEADER = ["law", "status", "output ripple p2p [rad/s]", "output tracking mean [rad]",
               "output speed error mean [rad/s]", "RMS motor torque, steady [N m]",
               "max output error, whole run [rad]", "RMS motor torque, whole run [N m]",
               "peak motor torque [N m]", "tracks"]


def write_train_report(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the train report of ``summary`` to ``path`` (atomically) and return the path."""
    page = HtmlReport(f"gearctl run: train {summary.get('train', '')}")
    a = summary.get("assumptions", {})
    page.heading("Answer", 2)
    warn = " warn" if summary.get("quick") or summary.get("interrupted") else ""
    headline = summary.get("headline", "The verdict did not run.")
    extra = ""
    if summary.get("interrupted"):
        extra = "<p class='caveat'>Interrupted: this report holds only what finished.</p>"
    import html as _html

    page.raw(f"<div class='verdict{warn}'><p class='answer'>{_html.escape(headline)}</p>{extra}"
             f"<p>Assumptions: mesh damping ratio {a.get('damping_ratios')} (plant and controller; "
             f"measured gear meshes lie in 0.02-0.2), controller stiffness = scale x the plant's "
             f"{a.get('stiffness_scales')}, plant stiffness per mesh: "
             f"{', '.join(a.get('stiffness_models', []))} in the load cases"
             + (f", every stage under each of {', '.join(a['verdict_plant_models'])} in the verdict"
                if a.get("verdict_plant_models") and a["verdict_plant_models"] != ["file"] else "")
             + f" (exact piecewise curve; the controller "
             f"knows a 10-harmonic Fourier series of it, the input-shaft law the exact curve), the "
             f"controller assumes the nominal load; {_html.escape(str(a.get('horizon', '')))}. "
             f"Ripple: the output-shaft speed error through the 100 Hz high-pass, full rate, "
             f"steady window. Peak motor torques of the model-based laws are impulses at the "
             f"stiffness jumps and change with the integrator tolerance: a limit, not a number "
             f"(the RMS is converged). The ranking uses the steady window, as the pair's; the "
             f"tables also give each law's largest output error and RMS torque over the whole "
             f"run, start-up included.</p></div>")
    v = summary.get("verdict")
    if v:
        page.heading("Verdict matrix (case 1)", 2)
        winners = {(w.get("plant_model", "file"), w["damping_ratio"], w["stiffness_scale"]): w["law"]
                   for w in v.get("winners", [])}
        rows, classes = _law_rows(v.get("cells", []), True)
        for i, c in enumerate(v.get("cells", [])):
            cond = (c.get("plant_model", "file"), c.get("damping_ratio"), c.get("stiffness_scale"))
            if winners.get(cond) == c.get("law"):
                classes[i] = "best"
        na = v.get("not_applicable") or {}
        if na:
            page.raw("<p class='caveat'>Plant models not applicable to every stage: "
                     + "; ".join(_html.escape(f"{m}: {why}") for m, why in sorted(na.items()))
                     + "</p>")
        page.table(rows, ["plant model", "damping ratio", "stiffness scale", *_LAW_HEADER],
                   caption="Green: the smoothest law that tracks in its condition; orange: does not "
                   "track (|output tracking mean| > 0.05 rad or |speed error mean| > 0.1 rad/s)"
                   + (f" or asks a peak motor torque above the motor's {v['torque_limit_N_m']:g} N m "
                      "(not ranked)" if v.get("torque_limit_N_m") else "") + ".",
                   row_classes=classes)
    sc = summary.get("step_check")
    if sc:
        page.heading("Integrator check", 2)
        page.table([[r["law"], r.get("plant_model", "file"), r["rtol"], r["ripple_p2p_rad_per_s"],
                     r["rtol_tight"],
                     r["ripple_p2p_tight_rad_per_s"], r["relative_change"],
                     _num(r.get("peak_input_torque_N_m")), _num(r.get("peak_input_torque_tight_N_m"))]
                    for r in sc],
                   ["law", "plant model", "rtol", "ripple [rad/s]", "rtol (tight)",
                    "ripple, tight [rad/s]",
                    "relative change", "peak motor torque [N m]", "peak, tight [N m]"],
                   caption="The two smoothest laws of the nominal condition (zeta 0.07, scale 1) "
                   "again at a tolerance ten times tighter.")
    cases = summary.get("cases")
    if cases:
        page.heading("Load cases", 2)
        rows, classes = _law_rows(cases, False)
        page.table(rows, ["case", *_LAW_HEADER], row_classes=classes,
                   caption="Cases 1-3 of the thesis scaled to the train's load (constant; + 5 % "
                   "sine at 1 Hz; uniform random +/- 5 % held 10 ms); the train's damping ratio, "
                   "scale 1.")
        te_rows = []
        for c in cases:
            for stage, t in (c.get("metrics", {}).get("te_per_stage") or {}).items():
                te_rows.append([c.get("case"), c.get("law"), stage, _num(t.get("te_steady_mean_rad")),
                                _num(t.get("te_steady_p2p_rad")), _num(t.get("te_steady_p2p_m"))])
        if te_rows:
            page.table(te_rows, ["case", "law", "stage", "TE mean [rad]", "TE p2p [rad]",
                                 "TE p2p [m]"],
                       caption="Transmission error per stage (driven body's lag -delta/r_b), "
                       "steady window, from the stored samples (>= 20 per period of the fastest "
                       "mesh).")
    g = summary.get("geometry")
    if g:
        page.heading("Stages", 2)
        page.table([[s["name"], f"{s['driver']} -> {s['driven']}", f"{s['teeth'][0]}/{s['teeth'][1]}",
                     s["ratio"], s["module_m"] * 1e3,
                     math.degrees(s.get("helix_angle_rad", 0.0)), s["center_distance_m"] * 1e3,
                     s["contact_ratio"], s.get("overlap_ratio", 0.0), s.get("static_axial_force_N"),
                     s["mesh_period_rad"]] for s in g.get("stages", [])],
                   ["stage", "bodies", "teeth", "ratio", "module (normal) [mm]",
                    "helix angle [deg]", "centre distance [mm]", "transverse contact ratio",
                    "overlap ratio", "static axial force [N]", "mesh period [rad]"],
                   caption=f"Total ratio {g.get('total_ratio', float('nan')):.6g}, load "
                   f"{g.get('load_torque_N_m')} N m.")
    st = summary.get("stiffness")
    if st:
        page.table([[r["stage"], r["model"], r["k_mean_N_per_m"], r["k_min_N_per_m"],
                     r["k_max_N_per_m"], r["damping_ratio"]] for r in st],
                   ["stage", "model", "k mean [N/m]", "k min [N/m]", "k max [N/m]",
                    "damping ratio"], caption="Mesh stiffness per stage (each its own period).")
    nfs = summary.get("normal_form")
    if nfs:
        page.heading("Normal form per shaft", 2)
        rows = []
        for r in nfs:
            eig = r.get("internal_eigenvalues_mean_stiffness_1_per_s")
            rows.append([r["output"], r["relative_degree"], _num(r["alpha_at_operating_point"]),
                         _num(r["beta_at_operating_point"]), r.get("internal_dynamics_mean_stiffness"),
                         ", ".join(f"{x:.4g}" for x in eig) if eig else ""])
        page.table(rows, ["output", "relative degree", "alpha", "beta", "internal dynamics",
                          "internal eigenvalues, real parts [1/s]"],
                   caption="At 400 rad/s on the motor and the train's load; the eigenvalues at "
                   "each mesh's mean stiffness (frozen-angle values of the varying stiffness are "
                   "not a stability statement).")
    return page.write(path)
