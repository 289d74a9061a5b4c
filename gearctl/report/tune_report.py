"""The ``gearctl tune`` report: Bode/impulse studies of a design, gain surfaces, the verdict.

Lives in the report layer (it writes HTML and figures); :func:`gearctl.design.report.write_tune_report`
delegates here. The designs' comparison figures (impulse, Bode, poles) are
:func:`gearctl.report.design_figures.design_comparison_figures`, the same the ``gearctl run``
report shows.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gearctl._validate import check_int
from gearctl.design.pi import ErrorDynamics, mesh_frequency
from gearctl.design.report import (
    FIG_5_8_KI,
    FIG_5_8_KP,
    FIG_5_9_KI,
    FIG_5_9_KP,
    THESIS_KI,
    THESIS_KP,
    TuneReport,
    recommend_gains,
    thesis_design,
)
from gearctl.design.surfaces import bode_sweep, gain_surface, impulse_sweep
from gearctl.errors import InputError

__all__ = ["write_tune_report"]


def _label(ed: ErrorDynamics) -> str:
    if ed.order == 2:
        return f"Kp = {ed.kp:.4g}, Ki = {ed.ki:.4g}"
    return "gains " + ", ".join(f"{g:.4g}" for g in ed.gains)


#: The short simulated window of the report's "gains from the nonlinear objective" section
#: (gearctl.optimal.GainWindow.from_scenario keywords): steady at speed 2 ms, a 10 % unknown load
#: step at 6 ms, end at 12 ms, RK4 at 10 us, the law's stiffness as 5 Fourier harmonics.
NONLINEAR_WINDOW = {"t_settle": 0.002, "t_step": 0.006, "t_end": 0.012, "dt": 1e-5,
                    "controller_stiffness": "harmonics:5"}


def nonlinear_gains(design: ErrorDynamics, recommended: ErrorDynamics, *, speed: float | None = None,
                    window: dict[str, Any] | None = None, max_iter: int = 40,
                    quiet: bool | None = True) -> dict[str, Any]:
    """The pinion law's gains tuned on the nonlinear objective, beside the ideal-polynomial ones.

    :func:`gearctl.optimal.tune_gains` on a simulated window of the thesis' (pinion) law on the
    true piecewise plant (:data:`NONLINEAR_WINDOW`; J = ripple + tracking ISE + feedback torque,
    each normalised at Kp = 40, Ki = 4, so J = 3 there); the design, the thesis' and the
    ideal-polynomial recommendation are evaluated on the same window. Only for r = 2 designs.

    Returns
    -------
    dict
        ``rows`` (label, Kp, Ki, J, stable on the window), the optimiser's stats and the window.
    """
    from gearctl.optimal import GainWindow, tune_gains

    win = GainWindow.from_scenario("pinion", speed=speed, **{**NONLINEAR_WINDOW, **(window or {})})
    res = tune_gains(win, grid=0, max_iter=max_iter, allow_failure=True, quiet=quiet)
    rows = []
    cands = [("thesis (Kp = 40, Ki = 4)", (4.0, 40.0)),
             (f"ideal-polynomial recommendation ({_label(recommended)})", (recommended.ki, recommended.kp))]
    if design.order == 2 and design.gains not in (thesis_design().gains, recommended.gains):
        cands.append((f"this design ({_label(design)})", (design.ki, design.kp)))
    w = np.ones(3)
    for label, K in cands:
        try:
            J = win.objective(np.asarray(K, dtype=float), w)
        except Exception as exc:  # a design that diverges on the window
            J = float("nan")
            label = f"{label} [window: {type(exc).__name__}]"
        rows.append({"label": label, "kp": float(K[1]), "ki": float(K[0]), "objective": J})
    rows.append({"label": "nonlinear optimum (IPOPT)", "kp": float(res.gains[1]),
                 "ki": float(res.gains[0]), "objective": float(res.objective)})
    return {"rows": rows, "solver_status": res.stats.status, "success": res.stats.success,
            "iterations": res.stats.iterations, "n_simulations": res.n_simulations,
            "wall_time_s": res.stats.wall_time_s, "window": win.info,
            "poles_rad_per_s": [[float(p.real), float(p.imag)] for p in res.poles]}


def write_tune_report(design: ErrorDynamics, directory: str | os.PathLike, *, speed: float | None = None,
                      teeth: int = 23, grid: int = 60, threshold: float = 0.02, pdf: bool = True,
                      formats: tuple[str, ...] = ("png", "svg"), nonlinear: bool = False,
                      nonlinear_window: dict[str, Any] | None = None) -> TuneReport:
    """Write the Bode/impulse design report for ``design`` into ``directory``.

    Figures (PNG and SVG): the thesis' Figs. 5.8-5.11 reproduced (impulse responses over Kp and Ki
    sweeps, Bode diagrams over the same sweeps, the max-impulse-error surface over the thesis'
    window, the selected design), gain surfaces over a wide log window with the trade-offs
    (settling time, max error, ISE, mesh-frequency effort), the pole map and the verdict; plus
    ``index.html`` (self-contained), ``report.pdf`` (all figures), ``summary.json`` and the
    surfaces as ``.npz``.

    Parameters
    ----------
    design : ErrorDynamics
        The design under study (e.g. from ``gearctl tune`` flags).
    directory : path-like
        Output directory (created).
    speed : float, optional
        Pinion speed omega1 [rad/s] for the mesh-frequency metrics.
    teeth : int, optional
        Pinion tooth count z1.
    grid : int, optional
        Points per axis of the gain surfaces (>= 5).
    threshold : float, optional
        Settling band fraction [-].
    pdf : bool, optional
        Also write ``report.pdf``.
    formats : tuple of str
        Image formats of the figure files ("png", "svg", "pdf").
    nonlinear : bool, optional
        Add the section "gains from the nonlinear objective" (:func:`nonlinear_gains`: an IPOPT
        gain tuning on a simulated window of the nonlinear loop, ~10-60 s; opt-in for that).
    nonlinear_window : dict, optional
        Overrides of :data:`NONLINEAR_WINDOW`.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from gearctl._io import atomic_open, atomic_write_json, to_jsonable
    from gearctl.report.design_figures import design_comparison_figures
    from gearctl.report.html import HtmlReport
    from gearctl.report.tables import format_roots

    grid = check_int("grid", grid, minimum=5, maximum=1000)
    teeth = check_int("teeth", teeth, minimum=1)
    for f in formats:
        if f not in ("png", "svg", "pdf"):
            raise InputError(f"'formats' entries must be 'png', 'svg' or 'pdf' (got {f!r})")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    figures: list[tuple[str, Any, str]] = []

    def save(name: str, fig, caption: str) -> None:
        for ext in formats:
            path = out / f"{name}.{ext}"
            with atomic_open(path, "wb") as fh:
                fig.savefig(fh, format=ext, dpi=100)
            files.append(path)
        figures.append((name, fig, caption))

    thesis = thesis_design()
    rec = recommend_gains(speed, teeth, threshold=threshold)
    recommended = rec.design
    designs = [("thesis (Kp = 40, Ki = 4)", thesis), (f"recommended ({_label(recommended)})", recommended)]
    if design.gains not in (thesis.gains, recommended.gains):
        designs.append((f"this design ({_label(design)})", design))
    wm = mesh_frequency(speed, teeth) if speed is not None else None
    marks_w = None if wm is None else wm * np.arange(1, 4)

    # Figs. 5.8 / 5.9: impulse sweeps; Bode over the same sweeps
    t = np.linspace(0.0, 10.0, 2001)
    s_kp = impulse_sweep("kp", np.array(FIG_5_8_KP), FIG_5_8_KI, t)
    save("fig5_8_impulse_effect_of_kp", s_kp.plot(),
         f"Unit-impulse response of the error dynamics for Kp in {FIG_5_8_KP} at Ki = {FIG_5_8_KI:g} "
         "(thesis Fig. 5.8): Kp damps the oscillation and lowers the peak.")
    s_ki = impulse_sweep("ki", np.array(FIG_5_9_KI), FIG_5_9_KP, t)
    save("fig5_9_impulse_effect_of_ki", s_ki.plot(),
         f"Unit-impulse response for Ki in {FIG_5_9_KI} at Kp = {FIG_5_9_KP:g} (thesis Fig. 5.9): Ki "
         "raises the frequency of the oscillation.")
    w = np.geomspace(1e-3, max(1e5, 10 * (wm or 0)), 600)
    save("bode_effect_of_kp", bode_sweep("kp", np.array(FIG_5_8_KP), FIG_5_8_KI, w).plot(mark_omega=marks_w),
         "Bode diagram of E/D = 1/(s^2 + Kp s + Ki) over the Kp sweep of Fig. 5.8"
         + (" (red: mesh frequency and harmonics)" if wm else "") + ".")
    save("bode_effect_of_ki", bode_sweep("ki", np.array(FIG_5_9_KI), FIG_5_9_KP, w).plot(mark_omega=marks_w),
         "Bode diagram over the Ki sweep of Fig. 5.9: Ki lifts the low-frequency rejection, the "
         "high-frequency roll-off (1/w^2) does not depend on the gains.")

    # Fig. 5.10: max impulse error over the thesis' window
    marks = {"thesis": (THESIS_KP, THESIS_KI)}
    s_thesis = gain_surface((1.0, 50.0, grid), (0.1, 10.0, grid), speed=speed, teeth=teeth,
                            threshold=threshold).with_marks(**marks)
    save("fig5_10_surface_max_impulse_error", s_thesis.plot("max_impulse_error"),
         "Max |e| of the unit-impulse response over the thesis' window Kp in [1, 50], Ki in [0.1, 10] "
         "(thesis Fig. 5.10): flat for Kp > 30, Ki < 5, which is where the thesis' rule comes from.")
    save("surface_thesis_window_settling_time", s_thesis.plot("settling_time", kind="contour"),
         "2 % settling time over the same window: the flat corner of Fig. 5.10 is where the error "
         "takes tens of seconds to die out (slow pole -Ki/Kp).")

    # wide window: the trade-offs, with both designs marked
    wide_marks = {"thesis": (THESIS_KP, THESIS_KI)}
    if recommended.order == 2:
        wide_marks["recommended"] = (recommended.kp, recommended.ki)
    if design.order == 2 and design.gains not in (thesis.gains, recommended.gains):
        wide_marks["this design"] = (design.kp, design.ki)
    s_wide = gain_surface((1.0, 1000.0, grid, "log"), (0.1, 1e5, grid, "log"), speed=speed, teeth=teeth,
                          threshold=threshold).with_marks(**wide_marks)
    wide_metrics = ["settling_time", "max_impulse_error", "ise"] + (["mesh_effort_gain"] if wm else [])
    for m in wide_metrics:
        save(f"surface_wide_{m}", s_wide.plot(m, kind="contour", log=True),
             f"{m.replace('_', ' ')} over Kp in [1, 1000], Ki in [0.1, 1e5] (log axes, log colour); "
             "dashed: zeta = 1.")
    s_wide_3d = s_wide.plot("settling_time", kind="surface", log=True)
    save("surface_wide_settling_time_3d", s_wide_3d, "The settling-time surface in 3-D (log10 axes).")

    # Fig. 5.11 and the verdict: the designs side by side (the figures the run report shows too)
    for name, fig, caption in design_comparison_figures(designs, mesh_omega=wm):
        save(name, fig, caption)

    # data files and summary
    for name, surf in (("surface_thesis_window", s_thesis), ("surface_wide", s_wide)):
        files.append(surf.to_npz(out / f"{name}.npz"))
    summary = {
        "design": design.summary(speed, teeth, threshold),
        "thesis": rec.comparison["thesis"],
        "recommended": rec.comparison["recommended"],
        "criterion": rec.criterion,
        "rationale": rec.rationale,
    }
    if nonlinear:
        summary["nonlinear"] = nonlinear_gains(design, recommended, speed=speed, window=nonlinear_window)
    files.append(atomic_write_json(out / "summary.json", to_jsonable(summary)))

    # HTML page
    page = HtmlReport("gearctl tune: design of the tracking-error dynamics")
    page.heading("Design under study", 2)
    page.math("\\begin{aligned}\n"
              r"e^{(r)} + K_{r-1} \, e^{(r-1)} + \cdots + K_{0} \, e &= d(t) \\" "\n"
              r"\frac{E(s)}{D(s)} &= \frac{1}{s^{r} + K_{r-1} \, s^{r-1} + \cdots + K_{0}} \\" "\n"
              r"\frac{E(s)}{D(s)}\,\Big|_{r = 2} &= \frac{1}{s^{2} + K_{p} \, s + K_{i}}" "\n"
              "\\end{aligned}")
    page.paragraph("r = 2 is the thesis' PI case (Eqs. 5.107-5.110): K1 = Kp, K0 = Ki.")
    rows = []
    keys = [("poles [rad/s]", "poles"), ("zeta [-]", "zeta"), ("omega_n [rad/s]", "omega_n_rad_per_s"),
            ("slowest time constant [s]", "slowest_time_constant_s"), ("impulse peak |e|", "impulse_peak"),
            ("impulse peak time [s]", "impulse_peak_time_s"), ("2 % settling time, impulse [s]",
                                                               "settling_time_s"),
            ("2 % settling time, step [s]", "step_settling_time_s"), ("ISE of impulse", "ise_impulse_s")]
    if speed is not None:
        keys += [("mesh frequency [rad/s]", "mesh_frequency_rad_per_s"),
                 ("error gain at mesh frequency [s^2]", "mesh_frequency_error_gain"),
                 ("same / bare inertia 1/w_m^2 [-]", "mesh_frequency_error_gain_vs_open_loop"),
                 ("feedback effort at mesh frequency [-]", "mesh_frequency_effort_gain")]
    cols = [summary["design"], summary["thesis"], summary["recommended"]]

    def cell(v):
        if isinstance(v, list) and v and isinstance(v[0], list):
            return ", ".join(format_roots([complex(a, b) for a, b in v]))
        return v

    for label, key in keys:
        rows.append([label] + [cell(c.get(key)) if c.get(key) is not None else "n/a" for c in cols])
    page.table(rows, header=["quantity", f"this design ({_label(design)})", "thesis (40, 4)",
                             f"recommended ({_label(recommended)})"])
    page.heading("Verdict on the thesis' gains", 2)
    page.paragraph(rec.rationale)
    if nonlinear:
        nl = summary["nonlinear"]
        info = nl["window"]
        page.heading("Gains from the nonlinear objective", 2)
        page.paragraph(
            "The recommendation above comes from the ideal error polynomial. Here the thesis' (pinion) "
            "law runs on a simulated window of the nonlinear loop on the true piecewise plant "
            f"({info.get('plant_model')} stiffness; steady at speed, then an unknown load step of "
            f"{info.get('load_step_N_m', float('nan')):g} N*m at {info.get('t_step_s', float('nan')):g} s, "
            f"window {info.get('t_end_s', float('nan')):g} s at dt {info.get('dt_s', float('nan')):g} s, the "
            "law's stiffness as 5 Fourier harmonics). J = ripple + tracking ISE + feedback torque, "
            "each normalised at Kp = 40, Ki = 4 (J = 3 there); IPOPT with exact gradients through the "
            f"window under the Hurwitz constraints: {nl['solver_status']} after {nl['iterations']} "
            f"iterations, {nl['n_simulations']} simulated windows. An assumption: the window is short, so "
            "the slow poles (the thesis' -0.1 1/s) are judged only on their first milliseconds.")
        page.table([[r["label"], f"{r['kp']:.5g}", f"{r['ki']:.5g}", f"{r['objective']:.5g}"]
                    for r in nl["rows"]], header=["gains", "Kp [1/s]", "Ki [1/s^2]", "J on the window [-]"])
    page.heading("Figures", 2)
    for name, fig, caption in figures:
        png = out / f"{name}.png"
        page.figure(png if "png" in formats else fig, caption)
    page.heading("Summary (JSON)", 2)
    import json

    page.code(json.dumps(to_jsonable(summary["design"]), indent=2))
    files.append(page.write(out / "index.html"))
    if pdf:
        from matplotlib.backends.backend_pdf import PdfPages

        with atomic_open(out / "report.pdf", "wb") as fh, PdfPages(fh) as pp:
            for _, fig, _ in figures:
                pp.savefig(fig)
        files.append(out / "report.pdf")
    for _, fig, _ in figures:
        plt.close(fig)
    return TuneReport(out, files, summary)
