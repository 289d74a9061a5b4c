"""The report of ``gearctl run``: one self-contained HTML page rendered from :class:`RunResults`.

Answer first. The page opens with the **summary**: the verdict sentence and the conditions it
holds under (plant stiffness model and why, the *assumed* mesh damping ratio, the horizon), the
numbers that matter per law (ripple, gear tracking error, peak torque, TE, tracks or not), the
caveats and links into the sections. Then the headline table (every case x law, failed rows read
as failures with their diagnosis, dashes in the number columns), the verdict matrix, the
stability chart, the simulation figures, and the derivation (geometry, stiffness, harmonics,
normal form typeset offline, design). Stage timings and versions come last.

The page is a function of the results only: no timing, cache state or wall-clock time appears
above the "Run details" section, so the same command and configuration give the same answer
whatever the cache holds. Figures are PNG ``data:`` URIs, equations inline SVG (no network).
"""

from __future__ import annotations

import html as _html
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gearctl.report.html import HtmlReport, Link
from gearctl.report.style import law_label
from gearctl.report.tables import format_roots, gain_label, iso_rows, number_cells, status_text

__all__ = ["KEY_COLUMNS", "write_run_report"]

#: The numbers that matter per law: (metric key, header, display scale).
KEY_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("gear_speed_ripple_p2p_rad_per_s", "gear speed ripple p2p [rad/s]", 1.0),
    ("gear_tracking_error_steady_mean_rad", "gear position error, steady mean [mrad]", 1e3),
    ("gear_tracking_error_max_rad", "gear position error, max [mrad]", 1e3),
    ("peak_input_torque_N_m", "peak input torque [N·m]", 1.0),
    ("te_steady_p2p_rad", "TE p2p, steady [µrad]", 1e6),
)

#: Headline table columns: (metric key, header, scale).
HEADLINE_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("gear_speed_ripple_p2p_rad_per_s", "ripple p2p [rad/s]", 1.0),
    ("gear_speed_ripple_rms_rad_per_s", "ripple RMS [rad/s]", 1.0),
    ("gear_tracking_error_steady_mean_rad", "gear pos. error, steady mean [mrad]", 1e3),
    ("gear_tracking_error_max_rad", "gear pos. error, max [mrad]", 1e3),
    ("gear_speed_error_steady_mean_rad_per_s", "gear speed error, steady mean [rad/s]", 1.0),
    ("peak_input_torque_N_m", "peak T1 [N·m]", 1.0),
    ("rms_input_torque_steady_N_m", "RMS T1, steady [N·m]", 1.0),
    ("te_steady_p2p_rad", "TE p2p [µrad]", 1e6),
)


class _Figures:
    """Renders figures into the page (PNG data URIs) and closes them."""

    def __init__(self, page: HtmlReport):
        self.page = page

    def add(self, fig: Any, caption: str) -> None:
        import matplotlib.pyplot as plt

        try:
            self.page.figure(fig, caption)
        finally:
            plt.close(fig)


def _fmt(x: Any, spec: str = ".4g") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return format(v, spec) if math.isfinite(v) else "–"


def _tracks_cell(row: Any) -> str:
    if row.status != "ok":
        return "–"
    return {True: "yes", False: "no"}.get(row.tracks, "–")


def _row_class(row: Any, best: str | None) -> str:
    if row.status != "ok":
        return "fail"
    if row.tracks is False:
        return "notrack"
    if best is not None and row.label == best:
        return "best"
    return ""


# =============================================================================================
# summary
# =============================================================================================
def _plant_reason(results: Any) -> str:
    from gearctl import defaults

    st = results.stiffness
    plant = (results.simulation.plant_model if results.simulation else "") or (st.plant_model if st else "")
    if not plant:
        return "unknown (the stiffness stage did not finish)"
    if plant == getattr(defaults, "PLANT_MODEL", None):
        why = "gearctl's default plant model (gearctl.defaults.PLANT_MODEL; docs/stiffness.md: why)"
    else:
        why = "set by [stiffness] plant in the configuration"
    return f"{plant} — {why}"


def _verdict_sentences(results: Any) -> tuple[list[str], bool]:
    """(sentences of the answer, whether it is a real verdict)."""
    vm, sim = results.verdict, results.simulation
    out: list[str] = []
    if vm is not None and vm.headline:
        out.append(vm.headline)
    if sim is not None and sim.verdict:
        out.extend(sim.verdict)
    if out:
        return out, True
    rec = results.stages.get("simulation")
    if rec is not None and rec.status != "ok":
        reason = f": {rec.error_type + ': ' if rec.error_type else ''}{rec.message}" if rec.message else ""
        return [f"No verdict: the simulation stage {rec.status}{reason}."], False
    return ["No verdict: no law tracks its reference in the simulated cases."], False


def _conditions(results: Any) -> list[list[Any]]:
    sim = results.simulation
    cfg = results.config
    st = results.stiffness
    zeta = sim.damping_ratio if sim is not None else getattr(cfg.controller, "damping_ratio", math.nan)
    rows: list[list[Any]] = [
        ["plant stiffness model", _plant_reason(results)],
        [
            "controllers' stiffness model",
            (sim.controller_model if sim else "") or (st.controller_model if st else "–"),
        ],
        [
            "mesh damping ratio ζ",
            f"{_fmt(zeta, 'g')} — ASSUMED (not measured); the verdict matrix and the "
            "stability chart show how the answer depends on it",
        ],
    ]
    if sim is not None:
        rows.append(
            [
                "horizon and integrator",
                f"{_fmt(sim.t_end, 'g')} s per run, {sim.method or '–'}, "
                f"dt = {_fmt(sim.dt, 'g')} s, signals stored at {_fmt(sim.output_rate, 'g')} Hz "
                "(metrics at the full integration rate)",
            ]
        )
        rows.append(["load cases", ", ".join(str(c) for c in sorted({r.case for r in sim.rows})) or "–"])
    rows.append(
        [
            "'tracks' means",
            "status ok, |mean gear position error| ≤ 0.05 rad and |mean gear speed "
            "error| ≤ 0.1 rad/s in the steady window; only laws that track are ranked",
        ]
    )
    if st is not None:
        rows.append(
            [
                "FE stiffness",
                ("included" if st.fe_included else "not included")
                + (f" — {st.fe_reason}" if st.fe_reason else ""),
            ]
        )
    return rows


def _caveats(results: Any) -> list[str]:
    out: list[str] = []
    if results.quick:
        out.append(
            "QUICK MODE (--quick): short horizons and small grids. The numbers check the layout "
            "of the report; they are not results."
        )
    if results.interrupted:
        out.append("The run was INTERRUPTED (Ctrl-C): only the stages and rows that finished are shown.")
    for _name, rec in results.stages.items():
        if rec.status in ("failed", "skipped", "interrupted"):
            why = f"{rec.error_type}: {rec.message}" if rec.error_type else rec.message
            out.append(f"Stage '{rec.title}' {rec.status}" + (f": {why}" if why else "") + ".")
    st = results.stiffness
    if st is not None:
        for model, reason in st.not_applicable.items():
            out.append(f"Stiffness model '{model}' is not applicable to this design: {reason}")
        for model, reason in st.failures.items():
            out.append(f"Stiffness model '{model}' failed: {reason}")
    sim = results.simulation
    if sim is not None:
        bad = [r for r in sim.rows if r.status != "ok"]
        for r in bad:
            out.append(
                f"Case {r.case}, {r.label}: "
                + status_text(r.status, r.diagnosis, r.error_type, r.divergence_time)
            )
        nt = [f"case {r.case} {r.label}" for r in sim.rows if r.status == "ok" and r.tracks is False]
        if nt:
            out.append("Does not track (not ranked): " + "; ".join(nt) + ".")
    stab = results.stability
    if stab is not None:
        bands = stab.summary_data.get("unstable_bands_rad_per_s") or []
        if bands:
            txt = ", ".join(f"{lo:.4g}–{hi:.4g}" for lo, hi in bands)
            out.append(
                f"Floquet analysis ({stab.controller} law, {stab.plant_model or 'plant'}): unstable "
                f"pinion-speed band(s) {txt} rad/s; a run-up through them can diverge physically."
            )
        else:
            out.append(
                f"Floquet analysis ({stab.controller} law): no unstable pinion-speed band in the "
                "scanned range."
            )
    return out


def _key_numbers(results: Any) -> tuple[list[list[Any]], list[str], list[str]]:
    sim = results.simulation
    rows, classes = [], []
    if sim is None or not sim.rows:
        return [], [], []
    case = min(r.case for r in sim.rows)
    best = sim.best_by_case.get(case)
    for r in sim.by_case(case):
        ok = r.status == "ok"
        label = law_label(r.label) + (" — smoothest that tracks" if r.label == best else "")
        rows.append(
            [
                label,
                status_text(r.status, r.diagnosis, r.error_type, r.divergence_time, r.tracks),
                *number_cells(r.metrics, [(k, s) for k, _, s in KEY_COLUMNS], ok),
                _tracks_cell(r),
            ]
        )
        classes.append(_row_class(r, best))
    header = ["law", "status", *(h for _, h, _ in KEY_COLUMNS), "tracks"]
    return rows, classes, [f"Case {case}: the numbers that matter, per law", *header]


def _summary(page: HtmlReport, results: Any) -> int:
    page.heading("Summary", 2)
    sentences, real = _verdict_sentences(results)
    cls = "verdict" if real and not results.quick else "verdict warn"
    body = "".join(
        f'<p class="answer">{_html.escape(s)}</p>' if i == 0 else f"<p>{_html.escape(s)}</p>"
        for i, s in enumerate(sentences)
    )
    if results.quick and "quick mode" not in body.lower():
        body += '<p class="caveat">Quick mode: a layout check, not a result.</p>'
    page.raw(f'<div class="{cls}">{body}</div>')
    page.table(_conditions(results), header=["condition", "value"], caption="Under these conditions")
    rows, classes, head = _key_numbers(results)
    if rows:
        page.table(rows, header=head[1:], caption=head[0], row_classes=classes, float_format=".4g")
    cav = _caveats(results)
    if cav:
        page.paragraph("Caveats:")
        page.bullets(cav)
    return page.placeholder()


# =============================================================================================
# sections
# =============================================================================================
def _headline(page: HtmlReport, results: Any, figs: _Figures) -> None:
    sim = results.simulation
    page.heading("Headline: every case and law", 2)
    if not _stage_ok(page, results, "simulation") and sim is None:
        return
    rows, classes = [], []
    for r in sim.rows:
        best = sim.best_by_case.get(r.case)
        rows.append(
            [
                r.case,
                r.label,
                status_text(r.status, r.diagnosis, r.error_type, r.divergence_time, r.tracks),
                *number_cells(r.metrics, [(k, s) for k, _, s in HEADLINE_COLUMNS], r.status == "ok"),
                _tracks_cell(r),
            ]
        )
        classes.append(_row_class(r, best))
    page.table(
        rows,
        header=["case", "controller", "status", *(h for _, h, _ in HEADLINE_COLUMNS), "tracks"],
        caption=f"Cases × controllers over {_fmt(sim.t_end, 'g')} s ({sim.method}, dt = "
        f"{_fmt(sim.dt, 'g')} s). Green: the smoothest law that tracks; orange: ok but does not "
        "track (not ranked); red: diverged or failed (no numbers). Ripple = the gear speed error "
        "through a 100 Hz high-pass (it keeps the mesh frequencies, removes offsets and ramps: "
        "docs/simulation.md), peak-to-peak in the steady window, at the full integration rate.",
        row_classes=classes,
    )
    from gearctl.report.plot_run import plot_comparison

    if any(r.status == "ok" for r in sim.rows):
        figs.add(
            plot_comparison(sim.rows),
            "The headline table as a chart (linear axes from zero; bar "
            "heights are the table's ripple p2p and steady RMS input torque). Hatched: does not "
            "track; a cross: diverged or failed.",
        )


def _stage_ok(page: HtmlReport, results: Any, name: str) -> bool:
    rec = results.stages.get(name)
    if rec is None:
        page.paragraph("This stage was not part of the run.")
        return False
    for note in rec.notes:
        page.paragraph(f"Note: {note}")
    if rec.status == "ok":
        return True
    why = f"{rec.error_type}: {rec.message}" if rec.error_type else rec.message
    page.paragraph(f"Stage '{rec.title}' {rec.status.upper()}" + (f": {why}" if why else "."))
    return rec.result is not None


def _verdict_matrix(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Verdict matrix: the answer across plant model, damping and mismatch", 2)
    vm = results.verdict
    if not _stage_ok(page, results, "verdict") or vm is None:
        return
    if vm.headline:
        page.raw(f'<div class="verdict"><p class="answer">{_html.escape(vm.headline)}</p></div>')
    page.paragraph(
        f"Case 1 on every plant stiffness model ({', '.join(vm.plant_models)}) × mesh damping ratio "
        f"({', '.join(f'{z:g}' for z in vm.damping_ratios)}) × controller stiffness scale "
        f"({', '.join(f'{s:g}' for s in vm.stiffness_scales)}); {_fmt(vm.t_end, 'g')} s per "
        f"cell{', ' + vm.run_up if vm.run_up else ''}; steady window from "
        f"{_fmt(vm.steady_start, 'g')} s."
    )
    counts = vm.win_counts()
    if counts:
        page.table(
            [[law_label(k) if k not in ("none", "tie") else
              ("no law tracks" if k == "none" else f"tie (within {vm.tie_margin:.0%})"), v]
             for k, v in sorted(counts.items())],
            header=["smoothest law that tracks", "conditions"],
            caption="Who wins how often",
        )
    for note in vm.notes:
        page.paragraph(f"Note: {note}")
    from gearctl.report.plot_run import plot_verdict_matrix

    if vm.cells:
        figs.add(
            plot_verdict_matrix(vm),
            "Verdict matrix as a heat map: ripple of every law that tracks; "
            "the frame marks the winner of each condition (a dashed frame: laws that tie, "
            f"within {vm.tie_margin:.0%}). Every cell is in summary.json "
            "(verdict_matrix).",
        )


def _stability(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Stability chart (Floquet)", 2)
    stab = results.stability
    if not _stage_ok(page, results, "stability") or stab is None:
        return
    s = stab.summary_data
    bands = s.get("unstable_bands_rad_per_s") or []
    page.table(
        [
            ["law", stab.controller],
            ["plant model", stab.plant_model or "–"],
            [
                "unstable pinion-speed bands [rad/s]",
                ", ".join(f"{lo:.4g}–{hi:.4g}" for lo, hi in bands) or "none in the scanned range",
            ],
            ["max growth rate [1/s]", s.get("max_growth_rate_per_s")],
            ["at pinion speed [rad/s]", s.get("speed_at_max_growth_rad_per_s")],
        ],
        header=["Floquet analysis", "value"],
    )
    if stab.chart is not None:
        top = _top_reference_speed(results)
        fig = stab.chart.plot(run_up=(0.0, top) if top else True)
        fig = getattr(fig, "figure", fig)
        path = f"{top:.4g} rad/s" if top else "the reference speed"
        zetas = ", ".join(f"{z:g}" for z in stab.damping_ratios) or "–"
        figs.add(fig, f"Floquet stability of the {stab.controller} law's periodic dynamics over pinion speed "
                 f"(growth rate; unstable bands shaded and labelled by their order), the run-up path to "
                 f"{path} marked. Damping ratio(s): {zetas}.")


#: Columns of the drive table: (summary key, header, format).
DRIVE_COLUMNS = (
    ("gear_speed_ripple_p2p_rad_per_s", "ripple p2p [rad/s]", ".4g"),
    ("gear_tracking_error_steady_mean_rad", "gear tracking error, steady mean [rad]", ".4g"),
    ("peak_input_torque_N_m", "peak applied torque [N m]", ".4g"),
    ("peak_requested_torque_N_m", "peak requested torque [N m]", ".4g"),
    ("saturation_time_s", "saturation time [s]", ".4g"),
)


def drive_table_html(drive: Any) -> str:
    """The drive stage's table (one row per law) as HTML; a law that asks for more than the
    torque limit is flagged in its row and below the table.

    Parameters
    ----------
    drive : gearctl.run.results.DriveStageResult
    """
    esc = _html.escape
    head = ["law", "status", "observer", *(h for _, h, _ in DRIVE_COLUMNS), "torque limit"]
    out = ['<table class="drive"><thead><tr>' + "".join(f"<th>{esc(h)}</th>" for h in head)
           + "</tr></thead><tbody>"]
    for r in drive.rows:
        status = r.status + (f": {r.diagnosis.splitlines()[0][:120]}" if r.diagnosis else "")
        cells = [law_label(r.law), status, r.observer]
        cells += [_fmt(r.metrics.get(k), f) if r.status == "ok" else "–" for k, _, f in DRIVE_COLUMNS]
        cells.append("EXCEEDS the torque limit" if r.exceeds_torque_limit else
                     ("within" if r.status == "ok" else "–"))
        cls = ' class="warn"' if r.exceeds_torque_limit or r.status != "ok" else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{esc(str(c))}</td>" for c in cells) + "</tr>")
    out.append("</tbody></table>")
    over = drive.over_limit
    if over:
        limit = drive.options.get("torque_limit_N_m")
        out.append(f'<p class="warn">{esc(", ".join(law_label(x) for x in over))} '
                   f"{'asks' if len(over) == 1 else 'ask'} for more than the torque limit "
                   f"({_fmt(limit, 'g')} N m): the law exceeds the torque limit and the drive "
                   "saturates; its ripple and tracking are those of the saturated loop.</p>")
    return "\n".join(out)


def _drive(page: HtmlReport, results: Any) -> None:
    rec = results.stages.get("drive")
    if rec is None or rec.status == "not requested":  # no [drive] table: no section
        return
    page.heading("Digital drive: sampled control, actuator and sensors", 2)
    if not _stage_ok(page, results, "drive") or rec.result is None:
        return
    d = rec.result
    o = d.options
    parts = [f"Ts = {_fmt(o.get('sample_time_s'), 'g')} s", f"delay {o.get('delay_samples')} sample(s)",
             f"torque limit {_fmt(o.get('torque_limit_N_m'), 'g')} N m" if o.get("torque_limit_N_m")
             else "no torque limit",
             f"current loop {_fmt(o.get('current_bandwidth_Hz'), 'g')} Hz" if o.get("current_bandwidth_Hz")
             else "ideal current loop",
             f"encoder {o.get('encoder_counts_per_rev')} counts/rev" if o.get("encoder_counts_per_rev")
             else "exact angles", f"measure {o.get('measure')}", f"observer {o.get('observer')}"]
    page.paragraph(f"Load case {d.case} of every law through the sampled-data loop of [drive] "
                   f"({'; '.join(parts)}); RK4 at {_fmt(d.dt, 'g')} s over {_fmt(d.t_end, 'g')} s"
                   + (" (--quick: a layout check, not results)" if d.quick else "")
                   + (" — interrupted: the finished rows only" if d.interrupted else "") + ".")
    page.raw(drive_table_html(d))
    if getattr(d, "study", None):
        _drive_study(page, d.study, results.out_dir)


def drive_study_html(study: dict[str, Any]) -> str:
    """The drive study's lowest-rate table (gearctl.drive.study.lowest_rates) as HTML."""
    esc = _html.escape

    def cell(e: dict[str, Any], name: str) -> str:
        if name != "stable" and e["law"] == "baseline":
            return "-"
        lo, fail = e.get(f"{name}_lowest_Hz"), e.get(f"{name}_fails_at_Hz")
        if lo is None:
            return f"never (up to {_fmt(fail / 1e3, 'g')} kHz)" if fail else "never"
        if fail is None:
            return f"&le; {_fmt(lo / 1e3, 'g')} kHz (lowest tried)"
        return f"({_fmt(fail / 1e3, '.4g')}, {_fmt(lo / 1e3, '.4g')}] kHz"

    head = ("law", "delay [samples]", "stable from", "beats the sampled baseline from")
    out = ['<table class="drive-study"><thead><tr>' + "".join(f"<th>{esc(h)}</th>" for h in head)
           + "</tr></thead><tbody>"]
    for e in study.get("table", []):
        out.append(f"<tr><td>{esc(str(e['law']))}</td><td>{e['delay_samples']}</td>"
                   f"<td>{cell(e, 'stable')}</td><td>{cell(e, 'beats_baseline')}</td></tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _drive_study(page: HtmlReport, study: dict[str, Any], out_dir: Any) -> None:
    page.heading("Drive study: the lowest sample rate of each law", 3)
    if study.get("interrupted"):
        page.paragraph("The drive study was interrupted (its finished points are cached).")
        return
    st = study.get("settings", {})
    page.paragraph(
        "Each law on the default pair and plant, case 1, the default run-up to 400 rad/s, motor "
        "encoder only (" + str(study.get("grid", [{}])[0].get("counts", "")) + " counts/rev; the "
        "baseline differentiates it through a 2 kHz low-pass, the model-based laws run on the EKF of "
        f"their own model), no torque limit, {st.get('method', '')} integrator, "
        f"{_fmt(st.get('t_end'), 'g')} s. "
        "Stable: no divergence, final speed within 1 % of the reference, ripple below "
        f"{_fmt(st.get('max_ripple'), 'g')} rad/s. Beats the baseline: stable and a lower gear-speed "
        "ripple p2p than the sampled baseline at the same rate and delay. (a, b] = fails at a, "
        "passes at b (bisection on whole microseconds between grid rates; monotonicity in the rate "
        "between them is assumed)."
        + (" --quick: a layout check, not results." if study.get("quick") else ""))
    page.raw(drive_study_html(study))
    png = Path(out_dir) / "drive_study.png" if out_dir is not None else None
    if png is not None and png.is_file():
        page.figure(png, "Gear-speed ripple p2p (steady window) against the sample rate; crosses: "
                    "unstable points.")


def _top_reference_speed(results: Any) -> float | None:
    """Highest pinion reference speed of the simulated rows [rad/s] (None without rows)."""
    sim = results.simulation
    speeds = [float(max(r.result.signals["omega1_ref"])) for r in (sim.rows if sim else [])
              if r.result is not None and "omega1_ref" in r.result.signals]
    return max(speeds) if speeds else None


def _simulation(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Closed-loop simulation: figures", 2)
    sim = results.simulation
    if not _stage_ok(page, results, "simulation") or sim is None:
        return
    from gearctl.report.plot_run import plot_case_envelopes, plot_mesh_zoom

    for case in sorted({r.case for r in sim.rows}):
        rows = [r for r in sim.by_case(case) if r.result is not None]
        if not rows:
            page.paragraph(f"Case {case}: no run finished (see the headline table).")
            continue
        missing = [f"{r.label} ({status_text(r.status, r.diagnosis, r.error_type, r.divergence_time)})"
                   for r in sim.by_case(case) if r.result is None]
        figs.add(
            plot_case_envelopes(rows, title=f"Case {case}"),
            f"Case {case}: gear speed and position errors against the kinematic reference, "
            "transmission error and input torque; each band spans the full-rate minimum and maximum "
            "of every storage interval, one colour per law."
            + (f" Not drawn (no signals): {'; '.join(missing)}." if missing else ""),
        )
    geo = results.geometry
    first = [r for r in sim.rows if r.result is not None and r.case == min(x.case for x in sim.rows)]
    speed = _top_reference_speed(results) or 0.0
    if first and geo is not None:
        if speed > 0:
            period = 2 * math.pi / (geo.pair.pinion.teeth * speed)
            figs.add(
                plot_mesh_zoom(first, period),
                f"Meshing zone, case {first[0].case}: four mesh periods ({period * 1e3:.3g} ms each at "
                f"{speed:.4g} rad/s) at the start of the steady window.",
            )
    _spectra(first, figs)


def _spectra(rows: Sequence[Any], figs: _Figures) -> None:
    """Gear-speed spectra in mesh orders (every law of the first case) and one run-up order map.

    The result objects compute their spectra (``SimulationResult.spectrum()``/``order_map()``);
    :mod:`gearctl.report.plot_spectrum` draws them. Results without these methods are skipped.
    """
    rows = [r for r in rows if hasattr(r.result, "spectrum")]
    if not rows:
        return
    import matplotlib.pyplot as plt

    from gearctl.report.plot_spectrum import plot_order_map, plot_order_spectrum
    from gearctl.report.style import law_color

    fig, ax = plt.subplots(figsize=(9.0, 3.8), layout="constrained")
    for r in rows:
        spectrum = r.result.spectrum("omega2")
        plot_order_spectrum(spectrum, ax=ax, label=law_label(r.label), color=law_color(r.label))
    ax.legend(fontsize=8)
    ax.set_title(f"Case {rows[0].case}: gear-speed spectrum in the steady window, every law", fontsize=9)
    figs.add(fig, "Amplitude spectrum of the gear speed against mesh order (order 1 = z1 ω1) in the steady "
             "window, one colour per law (log amplitude: the orders span decades).")
    ref = next((r for r in rows if r.law == "gear"), rows[0])
    if hasattr(ref.result, "order_map"):
        figs.add(plot_order_map(ref.result.order_map("omega2")),
                 f"Run-up order map (Campbell diagram) of the gear speed, case {ref.case}, {ref.label}: "
                 "frequency against pinion speed, the mesh orders as lines through the origin and the "
                 "plant's natural frequencies as horizontal lines.")


def _geometry(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Geometry", 2)
    geo = results.geometry
    if not _stage_ok(page, results, "geometry") or geo is None:
        return
    pair = geo.pair
    p, g = pair.pinion, pair.gear
    rows = [
        ["module m [mm]", p.module * 1e3, g.module * 1e3],
        ["teeth z", p.teeth, g.teeth],
        ["face width B [mm]", p.face_width * 1e3, g.face_width * 1e3],
        ["pitch diameter [mm]", 2e3 * p.pitch_radius, 2e3 * g.pitch_radius],
        ["base diameter [mm]", 2e3 * p.base_radius, 2e3 * g.base_radius],
        ["root diameter [mm]", 2e3 * p.root_radius, 2e3 * g.root_radius],
        ["tip diameter [mm]", 2e3 * p.tip_radius, 2e3 * g.tip_radius],
        ["bore diameter [mm]", 2e3 * p.bore_radius, 2e3 * g.bore_radius],
        ["mass [kg]", p.mass, g.mass],
        ["polar moment of inertia J [kg·m²]", p.polar_moment_of_inertia, g.polar_moment_of_inertia],
    ]
    page.table(rows, header=["quantity", "pinion", "gear"], caption="The two gears")
    page.table(
        [
            ["gear ratio z2/z1", pair.gear_ratio],
            ["contact ratio", pair.contact_ratio],
            ["centre distance [mm]", pair.center_distance * 1e3],
            ["mesh period [deg]", math.degrees(pair.mesh_period)],
        ],
        header=["pair", "value"],
    )
    import matplotlib.pyplot as plt

    from gearctl.report.plot_geometry import plot_pair

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), gridspec_kw={"width_ratios": [1.3, 1]})
    plot_pair(pair, ax=axes[0])
    plot_pair(pair, ax=axes[1], view="mesh")
    for a in axes:  # one legend under both panels, never over the teeth
        leg = a.get_legend()
        if leg is not None:
            leg.remove()
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.1, 1, 1))
    figs.add(
        fig,
        "The meshing pair (left) and the meshing zone (right): outlines, circles, the line of "
        "action and the contact points.",
    )


def _stiffness(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Mesh stiffness", 2)
    st = results.stiffness
    if not _stage_ok(page, results, "stiffness") or st is None:
        return
    rows = []
    for model, s in st.summaries.items():
        tag = " (plant)" if model == st.plant_model else ""
        tag += " (controllers)" if model == st.controller_model else ""
        rows.append(
            [
                model + tag,
                s.get("k_mean_N_per_m", math.nan) / 1e6,
                s.get("k_min_N_per_m", math.nan) / 1e6,
                s.get("k_max_N_per_m", math.nan) / 1e6,
                s.get("k_single_N_per_m", math.nan) / 1e6,
                s.get("k_double_N_per_m", math.nan) / 1e6,
            ]
        )
    for model, reason in st.not_applicable.items():
        rows.append([f"{model}: not applicable — {reason}", None, None, None, None, None])
    for model, reason in st.failures.items():
        rows.append([f"{model}: failed — {reason}", None, None, None, None, None])
    page.table(
        rows,
        header=[
            "model",
            "mean [N/µm]",
            "min [N/µm]",
            "max [N/µm]",
            "single contact [N/µm]",
            "double contact [N/µm]",
        ],
        caption="Mesh stiffness along the line of action (1 N/µm = 1e6 N/m)",
    )
    iso = st.summaries.get("iso6336")
    if iso:
        page.table(iso_rows(iso), header=["ISO 6336-1 quantity", "value", "unit"], caption="ISO 6336-1 check")
    from gearctl.report.plot_run import plot_fe_details, plot_stiffness_models

    geo = results.geometry
    if st.curves and geo is not None:
        figs.add(
            plot_stiffness_models(st.curves, geo.pair, plant_model=st.plant_model),
            "k(θ1) of every model over one mesh period; double-contact zone shaded; thick: the plant's.",
        )
    fe = st.curves.get("fe")
    if fe is not None:
        figs.add(
            plot_fe_details(fe),
            "FE: stiffness of each tooth pair and in all, load sharing between the "
            "pairs, and the static transmission error under the FE load.",
        )


def _harmonics(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Fourier harmonics of the stiffness", 2)
    h = results.harmonics
    if not _stage_ok(page, results, "harmonics") or h is None:
        return
    n = min(h.n_harmonics, 6)
    rows = [[m, r.mean / 1e6, *[a / 1e6 for a in r.amplitudes[:n]]] for m, r in h.rows.items()]
    page.table(
        rows,
        header=["model", "mean k0 [N/µm]", *[f"|k{i}| [N/µm]" for i in range(1, n + 1)]],
        caption="Harmonics of the mesh stiffness (multiples of the mesh frequency z1 ω1)",
    )
    counts = sorted({k for r in h.rows.values() for k in r.rms_error_rel})
    page.table(
        [
            [m, *[f"{100 * r.rms_error_rel[k]:.3g} %" if k in r.rms_error_rel else None for k in counts]]
            for m, r in h.rows.items()
        ],
        header=["model", *[f"{k} harmonics" for k in counts]],
        caption="RMS error of the truncated series, relative to the mean stiffness",
    )


def _readable_latex(results: Any, output: str, entry: Any) -> str:
    """LaTeX of the normal form in the user's symbols (J1, J2, rb1, rb2, c_m, k(θ1)).

    Uses ``entry.readable_latex`` when the run stored it; else derives the same normal form with
    the constants kept as symbols (``pair2dof(..., symbolic_constants=True)``, one harmonic: the
    form of the formulas, as the derivation notebook prints them).
    """
    from gearctl.report.math import user_symbols

    stored = getattr(entry, "readable_latex", None)
    if stored:
        return user_symbols(stored)
    nf = entry.normal_form
    try:
        if "J1" not in list(nf.system.param_names) and results.geometry and results.stiffness:
            from gearctl.models import pair2dof

            st = results.stiffness
            curve = st.curves.get(st.controller_model) or next(iter(st.curves.values()))
            zeta = results.normal_form.damping_ratio
            nf = pair2dof(
                results.geometry.pair,
                curve,
                damping_ratio=zeta if math.isfinite(zeta) else 0.07,
                output=output,
                n_harmonics=1,
                symbolic_constants=True,
            ).normal_form()
    except Exception:  # the numeric form is still correct, only less readable
        nf = entry.normal_form
    return user_symbols(nf.latex())


def _law_latex(output: str, r: int, n_gains: int) -> str:
    """The tracking law of an output of relative degree r with n_gains gains (integral action when n > r)."""
    idx = "1" if output == "pinion" else "2"
    integral = n_gains > r

    def deriv(k: int, base: str = "e") -> str:
        if k == 0:
            return base
        if k == 1:
            return r"\dot{" + base + "}"
        if k == 2:
            return r"\ddot{" + base + "}"
        return base + "^{(" + str(k) + ")}"

    terms = []
    for i in range(n_gains):
        e = (r"\int e\,dt" if i == 0 else deriv(i - 1)) if integral else deriv(i)
        terms.append(f"K_{{{i}}} \\, {e}")
    ref = r"\theta_{" + idx + r"}^{\mathrm{ref}}"
    if r in (1, 2):
        ref_r = (r"\dot{\theta}" if r == 1 else r"\ddot{\theta}") + "_{" + idx + r"}^{\mathrm{ref}}"
    else:
        ref_r = r"\theta_{" + idx + r"}^{\mathrm{ref}\,(" + str(r) + ")}"
    return (r"T_{1} = \frac{1}{\alpha} \left(" + ref_r + " - \\beta + " + " + ".join(reversed(terms))
            + r"\right), \quad e = " + ref + r" - \theta_{" + idx + "}")


def _normal_form(page: HtmlReport, results: Any) -> None:
    page.heading("Normal form: α, β, the internal dynamics and the laws", 2)
    nfr = results.normal_form
    if not _stage_ok(page, results, "normal_form") or nfr is None:
        return
    page.paragraph(
        "Derived automatically from the 2-DOF model J1 θ̈1 = T1 − rb1 F, J2 θ̈2 = rb2 F − T2 with the "
        "mesh force F = k(θ1 + φ1)(rb1 θ1 − rb2 θ2) + c_m (rb1 θ̇1 − rb2 θ̇2) (thesis Eqs. 5.60-5.62) "
        "by Lie derivatives: y^(r) = α(x) T1 + β(x); the remaining coordinates follow the internal "
        "dynamics. k is the controller's mesh stiffness (its Fourier series; numbers below are its "
        "first harmonic), s a stiffness scale, φ1 its phase, T2 the load. c_i are shared "
        "subexpressions."
    )
    try:
        from gearctl.sim.controllers import gain_count
    except ImportError:  # before the laws engineer's gain_count landed
        gain_count = None
    for output, entry in nfr.outputs.items():
        page.heading(f"Output: {output} angle (relative degree {entry.relative_degree})", 3)
        page.math(_readable_latex(results, output, entry))
        law = output
        n = entry.relative_degree
        if gain_count is not None:
            try:
                n = int(gain_count(law))
            except Exception:
                n = entry.relative_degree
        page.paragraph(
            f"The {law} law (computed torque on this normal form; "
            f"{'with integral action, ' if n > entry.relative_degree else ''}{n} gains):"
        )
        page.math(_law_latex(output, entry.relative_degree, n))
        if entry.eigenvalues:
            page.table(
                [[z] for z in format_roots(entry.eigenvalues)],
                header=["eigenvalue [1/s]"],
                caption=f"Internal (zero) dynamics linearised at {nfr.operating_speed:.4g} rad/s, nominal "
                f"load: {entry.classification or 'not classified'}",
            )
        elif entry.stability_error:
            page.paragraph(f"Internal stability could not be computed: {entry.stability_error}")
        elif entry.classification == "none":
            page.paragraph("No internal dynamics (relative degree = order).")


def _design(page: HtmlReport, results: Any, figs: _Figures) -> None:
    page.heading("Error-dynamics design", 2)
    d = results.design
    if not _stage_ok(page, results, "design") or d is None:
        return
    rows = []
    for e in d.designs:
        s = e.summary_data or {}
        poles = s.get("poles")
        if poles is None:
            from gearctl.report.design_figures import design_poles

            pz = list(design_poles(e.design))
        else:
            pz = [complex(a, b) for a, b in poles]
        gains = list(e.gains)
        integral = e.role == "better-gear" and len(gains) == 4
        rows.append(
            [
                e.label,
                "; ".join(
                    f"{gain_label(i, len(gains), integral).split(' (')[0]} = {g:.4g} (s^{i})"
                    for i, g in enumerate(gains)
                ),
                ", ".join(format_roots(pz)),
                s.get("zeta"),
                s.get("settling_time_s"),
                s.get("impulse_peak"),
            ]
        )
    page.table(
        rows,
        header=[
            "design",
            "gains (K_i multiplies s^i of the characteristic polynomial)",
            "poles [rad/s]",
            "ζ [-]",
            "2 % settling [s]",
            "impulse peak [rad]",
        ],
        caption=f"Designs at {d.speed:.4g} rad/s pinion speed, z1 = {d.teeth}",
    )
    page.math(r"e^{(r)} + K_{r-1} \, e^{(r-1)} + \cdots + K_{1} \, \dot{e} + K_{0} \, e = d(t)")
    if d.rationale:
        page.paragraph(d.rationale)
    for note in d.notes:
        page.paragraph(f"Note: {note}")
    from gearctl.report.design_figures import design_comparison_figures

    designs = [(e.label, e.design) for e in d.designs]
    wm = d.teeth * d.speed if d.speed and math.isfinite(d.speed) else None
    for _, fig, caption in design_comparison_figures(designs, mesh_omega=wm):
        figs.add(fig, caption)
    if d.surface is not None and hasattr(d.surface, "plot"):
        figs.add(
            d.surface.plot("max_impulse_error", kind="contour"),
            "Max |e| of the unit-impulse response over the gain window (thesis Fig. 5.10).",
        )


def _run_details(page: HtmlReport, results: Any) -> None:
    page.heading("Run details", 2)
    page.paragraph("Everything below depends on the machine and the moment of the run (not on the answer).")
    page.table(
        [
            [r.title, r.status, r.seconds, (f"{r.error_type}: " if r.error_type else "") + r.message[:200]]
            for r in results.stages.values()
            if r.name != "report"
        ],
        header=["stage", "status", "time [s]", "message"],
        float_format=".3g",
    )
    rows = [["config hash (SHA-256)", results.config_hash or "–"]]
    rows += [[f"{k} version", v] for k, v in sorted(results.versions.items())]
    page.table(rows, header=["", "value"])
    sim = results.simulation
    if sim is not None:
        cached = sum(1 for r in sim.rows if r.from_cache)
        page.paragraph(
            f"{cached} of {len(sim.rows)} simulation rows were loaded from the result cache "
            "(same numbers as a fresh run)."
        )


def _data_files(page: HtmlReport, results: Any, out_dir: Path) -> None:
    page.heading("Data files", 2)
    page.paragraph(
        "Links are relative to this page; summary.json holds the key numbers in SI units (unit in "
        "every key), the config hash and the versions."
    )
    files = []
    for p in results.files:
        p = Path(p)
        try:
            rel = p.resolve().relative_to(out_dir.resolve())
        except ValueError:
            continue
        if rel.name in ("report.html",):
            continue
        files.append(rel.as_posix())
    if "summary.json" not in files:
        files.append("summary.json")
    page.links([Link(f, f) for f in sorted(set(files))])


# =============================================================================================
# the page
# =============================================================================================
#: Section anchors linked from the summary: (anchor text, heading).
_LINKED = (
    "Headline: every case and law",
    "Verdict matrix: the answer across plant model, damping and mismatch",
    "Stability chart (Floquet)",
    "Closed-loop simulation: figures",
    "Geometry",
    "Mesh stiffness",
    "Fourier harmonics of the stiffness",
    "Normal form: α, β, the internal dynamics and the laws",
    "Error-dynamics design",
    "Run details",
    "Data files",
)


def write_run_report(results: Any, out_dir: str | os.PathLike | None = None) -> Path:
    """Write ``report.html`` for ``results`` into ``out_dir`` (default ``results.out_dir``).

    Parameters
    ----------
    results : gearctl.run.results.RunResults
        What the run computed (stages that failed or did not run are reported as such).
    out_dir : path-like, optional
        Directory of the page (data-file links are relative to it).

    Returns
    -------
    Path
        The written page.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    out = Path(out_dir if out_dir is not None else results.out_dir)
    cfg = results.config
    page = HtmlReport(f"gearctl run: {getattr(cfg, 'name', 'run')}", dpi=90, toc=False, timestamp=False)
    figs = _Figures(page)
    nav_slot = _summary(page, results)
    sections: Sequence[tuple[str, Any]] = (
        ("simulation", lambda: _headline(page, results, figs)),
        ("verdict", lambda: _verdict_matrix(page, results, figs)),
        ("stability", lambda: _stability(page, results, figs)),
        ("drive", lambda: _drive(page, results)),
        ("simulation", lambda: _simulation(page, results, figs)),
        ("geometry", lambda: _geometry(page, results, figs)),
        ("stiffness", lambda: _stiffness(page, results, figs)),
        ("harmonics", lambda: _harmonics(page, results, figs)),
        ("normal_form", lambda: _normal_form(page, results)),
        ("design", lambda: _design(page, results, figs)),
    )
    for name, build in sections:
        if name not in results.stages:
            continue
        try:
            build()
        except Exception as exc:  # a layout bug in one section must not lose the rest of the report
            page.paragraph(f"This section could not be laid out: {type(exc).__name__}: {exc}")
    _run_details(page, results)
    _data_files(page, results, out)
    links = [(a, t) for a, t in page.anchors() if t in _LINKED]
    page.fill(
        nav_slot,
        '<nav class="sections"><p>Sections:</p><ul>'
        + "".join(f'<li><a href="#{a}">{_html.escape(t)}</a></li>' for a, t in links)
        + "</ul></nav>",
    )
    return page.write(out / "report.html")
