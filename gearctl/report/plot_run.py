"""Figures of the ``gearctl run`` report, drawn from the run's typed results.

Every function takes result objects (:mod:`gearctl.run.results` rows, a ``SimulationResult``, a
``MeshStiffness``, a ``VerdictMatrixResult``) and an ``ax``/``axes`` (or makes its figure), draws,
and returns the figure. None computes a result: envelopes are the full-rate minima/maxima the
integrator kept (``SimulationResult.extremes``), only thinned for drawing (the min of minima and the
max of maxima over blocks, which keeps every extreme). One colour per law everywhere
(:mod:`gearctl.report.style`); linear axes (the differences between laws are small).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gearctl.report.style import is_variant, law_color, law_label, model_color

__all__ = [
    "plot_case_envelopes",
    "plot_comparison",
    "plot_fe_details",
    "plot_mesh_zoom",
    "plot_stiffness_models",
    "plot_verdict_matrix",
]

#: Panels of :func:`plot_case_envelopes`: (signal, title, unit, scale).
ENVELOPE_PANELS: tuple[tuple[str, str, str, float], ...] = (
    ("gear_speed_error", "gear speed error ω2 − ω2,ref", "rad/s", 1.0),
    ("gear_tracking_error", "gear tracking error θ2 − (z1/z2) θ1,ref", "mrad", 1e3),
    ("te", "transmission error TE", "µrad", 1e6),
    ("torque", "input torque T1", "N·m", 1.0),
)


def _figure(axes: Any, nrows: int, ncols: int, figsize: tuple[float, float]) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(nrows, ncols, figsize=figsize, squeeze=False)
        return fig, axes
    arr = np.atleast_2d(np.asarray(axes, dtype=object))
    return arr.flat[0].figure, arr


def _thin(t: np.ndarray, lo: np.ndarray, hi: np.ndarray, n: int = 1500) -> tuple[np.ndarray, ...]:
    """Keep every extreme while reducing to about ``n`` blocks (min of minima, max of maxima)."""
    m = lo.size
    if m <= n:
        return t[:m], lo, hi
    k = math.ceil(m / n)
    cut = (m // k) * k
    tt = t[:cut:k]
    lo_b = lo[:cut].reshape(-1, k).min(axis=1)
    hi_b = hi[:cut].reshape(-1, k).max(axis=1)
    return tt, lo_b, hi_b


def _signal_and_band(result: Any, name: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(stored signal, extremes (2, n-1)) of ``name``; the speed error from omega2 - omega2_ref."""
    sig = result.signals
    ext = getattr(result, "extremes", {}) or {}
    band = ext.get(name)
    if band is not None and np.size(band) == 0:
        band = None
    if name in sig:
        return np.asarray(sig[name]), band
    if name == "gear_tracking_error" and "tracking_error" in sig:
        # results without the gear error: the pinion's theta1_ref - theta1 (panel title says so)
        return np.asarray(sig["tracking_error"]), ext.get("tracking_error")
    if name == "gear_speed_error" and "omega2" in sig and "omega2_ref" in sig:
        return np.asarray(sig["omega2"]) - np.asarray(sig["omega2_ref"]), band
    return None, band


def _legend_handles(rows: Sequence[Any]) -> list[Any]:
    from matplotlib.patches import Patch

    seen, handles = set(), []
    for r in rows:
        if r.label in seen:
            continue
        seen.add(r.label)
        handles.append(
            Patch(
                facecolor=law_color(r.label),
                alpha=0.45,
                edgecolor=law_color(r.label),
                hatch="//" if is_variant(r.label) else None,
                label=law_label(r.label),
            )
        )
    return handles


def plot_case_envelopes(rows: Sequence[Any], axes: Any = None, title: str | None = None) -> Any:
    """The laws of one load case side by side: speed error, gear tracking error, TE, input torque.

    Each law is a band between the full-rate minimum and maximum of every storage interval
    (no dense trace hides another); a signal without extremes is drawn as its stored samples.

    Parameters
    ----------
    rows : sequence of SimulationRow
        Rows of one case with ``result`` set (others are skipped).
    axes : 2x2 array of Axes, optional
    title : str, optional
    """
    fig, ax = _figure(axes, 2, 2, (11.5, 6.8))
    rows = [r for r in rows if getattr(r, "result", None) is not None]
    for a, (name, label, unit, scale) in zip(ax.flat, ENVELOPE_PANELS, strict=False):
        drawn = False
        for r in rows:
            res = r.result
            t = np.asarray(res.t)
            y, band = _signal_and_band(res, name)
            color = law_color(r.label)
            if band is not None:
                tt, lo, hi = _thin(t, np.asarray(band[0]), np.asarray(band[1]))
                a.step(tt, lo * scale, where="post", color=color, lw=0.7)
                a.step(tt, hi * scale, where="post", color=color, lw=0.7)
                a.fill_between(
                    tt,
                    lo * scale,
                    hi * scale,
                    step="post",
                    color=color,
                    alpha=0.2 if is_variant(r.label) else 0.3,
                    lw=0.6,
                    edgecolor=color,
                    hatch="//" if is_variant(r.label) else None,
                )
                drawn = True
            elif y is not None:
                a.plot(t, y * scale, color=color, lw=0.8, ls="--" if is_variant(r.label) else "-")
                drawn = True
        if name in ("gear_speed_error", "gear_tracking_error"):
            a.axhline(0.0, color="k", lw=0.6)
        if rows:
            t0 = rows[0].result.steady_start
            a.axvline(t0, color="0.3", lw=0.8, ls=":")
        if name == "gear_tracking_error" and rows and "gear_tracking_error" not in rows[0].result.signals:
            label = "pinion tracking error θ1,ref − θ1 (no gear error stored by this run)"
        a.set_title(label + ("" if drawn else " (not stored by this run)"), fontsize=9)
        a.set_ylabel(f"[{unit}]")
        a.set_xlabel("time t [s]")
        a.grid(alpha=0.3)
    from matplotlib.lines import Line2D

    steady = Line2D([], [], color="0.3", ls=":", label="start of the steady window")
    handles = [*_legend_handles(rows), steady]
    fig.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    return fig


def plot_mesh_zoom(rows: Sequence[Any], mesh_period_s: float, ax: Any = None, periods: float = 4.0) -> Any:
    """Gear speed error over a few mesh periods at the start of the steady window.

    Stored samples (dots) and the full-rate min/max band per storage interval, one colour per law.

    Parameters
    ----------
    rows : sequence of SimulationRow
    mesh_period_s : float
        Mesh period at the top reference speed, 2 pi / (z1 omega1) [s].
    periods : float
        Number of mesh periods shown.
    """
    fig, ax2 = _figure(ax, 1, 1, (9.0, 3.8))
    a = ax2.flat[0]
    rows = [r for r in rows if getattr(r, "result", None) is not None]
    for r in rows:
        res = r.result
        t = np.asarray(res.t)
        t0 = res.steady_start
        t1 = t0 + periods * mesh_period_s
        y, band = _signal_and_band(res, "gear_speed_error")
        color = law_color(r.label)
        m = (t >= t0) & (t <= t1)
        if band is not None:
            mb = m[:-1]
            a.fill_between(
                (t[:-1][mb] - t0) * 1e3,
                np.asarray(band[0])[mb],
                np.asarray(band[1])[mb],
                step="post",
                color=color,
                alpha=0.3,
                lw=0,
            )
        if y is not None:
            a.plot((t[m] - t0) * 1e3, y[m], ".-", color=color, lw=0.8, ms=3, label=law_label(r.label))
    for k in range(int(periods) + 1):
        a.axvline(
            k * mesh_period_s * 1e3, color="0.6", lw=0.5, ls="--", label="mesh period" if k == 0 else None
        )
    a.set_xlabel("time after the start of the steady window [ms]")
    a.set_ylabel("gear speed error [rad/s]")
    a.set_title("Meshing zone close-up: dots = stored samples, bands = full-rate min/max", fontsize=9)
    a.grid(alpha=0.3)
    a.legend(fontsize=8, loc="upper right")
    return fig


def plot_comparison(rows: Sequence[Any], axes: Any = None) -> Any:
    """The headline table as a chart: ripple p2p and steady RMS input torque per case and law.

    Linear axes from zero; bar heights are exactly the table's values
    (``gear_speed_ripple_p2p_rad_per_s``, ``rms_input_torque_steady_N_m``); hatched = ok but
    does not track; a cross at zero = diverged/failed (no number).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, ax = _figure(axes, 1, 2, (12.0, 4.2))
    cases = sorted({r.case for r in rows})
    labels = list(dict.fromkeys(r.label for r in rows))
    width = 0.8 / max(1, len(labels))
    for panel, (key, ylabel) in zip(
        ax.flat,
        (
            ("gear_speed_ripple_p2p_rad_per_s", "gear speed ripple p2p [rad/s]"),
            ("rms_input_torque_steady_N_m", "RMS input torque, steady [N·m]"),
        ),
        strict=True,
    ):
        for j, label in enumerate(labels):
            for ci, case in enumerate(cases):
                row = next((r for r in rows if r.case == case and r.label == label), None)
                if row is None:
                    continue
                x = ci + (j - (len(labels) - 1) / 2) * width
                v = row.metrics.get(key) if row.status == "ok" else None
                color = law_color(label)
                if v is None or not math.isfinite(float(v)):
                    panel.plot(x, 0, "x", color=color, ms=9, mew=2, clip_on=False, zorder=5)
                    continue
                panel.bar(
                    x,
                    float(v),
                    width=width * 0.95,
                    color=color,
                    edgecolor="k",
                    lw=0.5,
                    hatch="//" if row.tracks is False else None,
                    alpha=0.9,
                )
        panel.set_xticks(range(len(cases)), [f"case {c}" for c in cases])
        panel.set_ylim(bottom=0)
        panel.set_ylabel(ylabel)
        panel.grid(axis="y", alpha=0.3)
    handles = [Patch(facecolor=law_color(lb), edgecolor="k", label=law_label(lb)) for lb in labels]
    handles += [
        Patch(facecolor="white", edgecolor="k", hatch="//", label="ok but does not track"),
        Line2D([], [], marker="x", color="k", ls="", mew=2, label="diverged / failed (no value)"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=min(3, len(handles)), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.16 if len(handles) > 3 else 0.1, 1, 1))
    return fig


def plot_verdict_matrix(verdict: Any, fig: Any = None) -> Any:
    """Heat map of the verdict matrix: one panel per law, rows = plant model x damping ratio,
    columns = controller stiffness scale, colour = gear-speed ripple p2p (a shared linear scale).

    Cells are annotated with the ripple [rad/s]; ``no track``, ``div.``, ``fail``, ``n/a`` where
    there is none; a thick black frame marks the smoothest law that tracks in that condition.
    """
    import matplotlib.pyplot as plt

    laws = list(verdict.controllers)
    plants, zetas, scales = (
        list(verdict.plant_models),
        list(verdict.damping_ratios),
        list(verdict.stiffness_scales),
    )
    row_keys = [(p, z) for p in plants for z in zetas]
    vals = [c.ripple for c in verdict.cells if c.status == "ok" and c.tracks and math.isfinite(c.ripple)]
    from matplotlib.colors import LogNorm, Normalize

    positive = [v for v in vals if v > 0]
    # one colour scale for every panel; logarithmic when the ripples span more than a decade (an
    # outlier must not flatten every other cell into one colour)
    log = bool(positive) and max(positive) / min(positive) > 10.0
    norm = (LogNorm(vmin=min(positive), vmax=max(positive)) if log
            else Normalize(vmin=0.0, vmax=max(vals) if vals else 1.0))
    if fig is None:
        fig = plt.figure(figsize=(3.4 * len(laws) + 2.6, 0.45 * len(row_keys) + 2.2), layout="constrained")
    axes = fig.subplots(1, len(laws), squeeze=False, sharey=True)[0]
    cmap = plt.get_cmap("viridis")
    im = None
    for a, law in zip(axes, laws, strict=True):
        grid = np.full((len(row_keys), len(scales)), np.nan)
        for i, (p, z) in enumerate(row_keys):
            for j, s in enumerate(scales):
                c = verdict.cell(p, z, s, law)
                if c is None:
                    text = "–"
                elif c.status == "ok" and c.tracks:
                    grid[i, j] = c.ripple
                    text = f"{c.ripple:.3g}"
                elif c.status == "ok":
                    text = "no track"
                else:
                    text = {"diverged": "div.", "failed": "fail", "not applicable": "n/a"}.get(
                        c.status, c.status
                    )
                dark = bool(math.isfinite(grid[i, j]) and norm(grid[i, j]) < 0.6)
                a.text(j, i, text, ha="center", va="center", fontsize=10, color="w" if dark else "k")
                tied = getattr(verdict, "ties", {}).get((p, z, s), [])
                if law in tied:  # inset, so that a neighbour's frame does not hide the dashes
                    a.add_patch(plt.Rectangle((j - 0.4, i - 0.4), 0.8, 0.8, fill=False, lw=1.8,
                                              ec="w" if dark else "k", ls=(0, (3, 2))))
                elif verdict.winners.get((p, z, s)) == law:
                    a.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.2, ec="k"))
        im = a.imshow(np.ma.masked_invalid(grid), cmap=cmap, norm=norm, aspect="auto")
        a.set_facecolor("#eeeeee")
        a.set_xticks(range(len(scales)), [f"{s:g}" for s in scales])
        a.set_xlabel("controller stiffness scale [-]")
        a.set_title(law_label(law), fontsize=11, color=law_color(law), fontweight="bold")
    axes[0].set_yticks(range(len(row_keys)), [f"{p}, ζ = {z:g}" for p, z in row_keys], fontsize=10)
    if im is not None:
        label = "ripple p2p [rad/s]" + (" (log colour)" if log else "")
        fig.colorbar(im, ax=list(axes), label=label, shrink=0.9)
    tie = getattr(verdict, "tie_margin", 0.0)
    fig.suptitle("Verdict matrix (case 1): frame = smoothest law that tracks"
                 + (f"; dashed = a tie (within {tie:.0%})" if getattr(verdict, "ties", None) else "")
                 + "; grey = no value", fontsize=11)
    return fig


def plot_stiffness_models(
    curves: dict[str, Any], pair: Any, ax: Any = None, plant_model: str | None = None
) -> Any:
    """k(θ1) of every model over one mesh period (the FE curve when FE ran), double contact shaded."""
    fig, ax2 = _figure(ax, 1, 1, (8.0, 4.2))
    a = ax2.flat[0]
    cycle = pair.mesh_cycle
    lo, hi = cycle.double_contact
    a.axvspan(math.degrees(lo), math.degrees(hi), color="0.92", label="double contact")
    for model, ms in curves.items():
        lw = 2.2 if model == plant_model else 1.2
        tag = " (plant)" if model == plant_model else ""
        a.plot(
            np.degrees(ms.theta),
            np.asarray(ms.k) / 1e6,
            color=model_color(model),
            lw=lw,
            marker="o" if model == "fe" else None,
            ms=3,
            label=f"{model}{tag}: mean {ms.mean / 1e6:.0f} N/µm",
        )
    a.set_xlabel("pinion angle θ1 [deg]")
    a.set_ylabel("mesh stiffness k [N/µm]")
    a.set_xlim(0, math.degrees(pair.mesh_period))
    a.set_ylim(bottom=0)
    a.legend(fontsize=8, loc="lower right")
    a.grid(alpha=0.3)
    return fig


def plot_fe_details(fe: Any, axes: Any = None) -> Any:
    """The FE result: stiffness per tooth pair and in all, load sharing, static TE.

    Static TE along the line of action = F / k(θ1) with the FE load F = T1 / rb1 (the torque of the
    FE sweep, ``fe.info["torque_N_m"]``) -- the deflection the FE solve found, expressed in µm.
    """
    fig, ax = _figure(axes, 1, 3, (13.0, 3.8))
    th = np.degrees(np.asarray(fe.theta))
    terms = getattr(fe, "terms", {}) or {}
    a0, a1, a2 = ax.flat
    a0.plot(th, np.asarray(fe.k) / 1e6, "o-", color=model_color("fe"), lw=1.6, ms=3, label="mesh (sum)")
    kp = terms.get("k_pair")
    if kp is not None:
        kp = np.asarray(kp)
        for j in range(kp.shape[1]):
            a0.plot(
                th, kp[:, j] / 1e6, ".--", lw=0.9, color="0.4" if j else "0.1", label=f"tooth pair {j + 1}"
            )
    a0.set_ylabel("k [N/µm]")
    a0.set_title("FE mesh stiffness", fontsize=9)
    share = terms.get("load_share")
    if share is not None:
        share = np.asarray(share)
        for j in range(share.shape[1]):
            a1.plot(
                th,
                share[:, j],
                "o-",
                ms=3,
                lw=1,
                color="0.1" if j == 0 else "0.5",
                label=f"tooth pair {j + 1}",
            )
        a1.set_ylim(-0.05, 1.05)
        a1.legend(fontsize=7)
    a1.set_ylabel("load share [-]")
    a1.set_title("FE load sharing", fontsize=9)
    torque = float(fe.info.get("torque_N_m", math.nan))
    rb1 = float(fe.pair.pinion.base_radius)
    te = torque / rb1 / np.asarray(fe.k)
    a2.plot(
        th, te * 1e6, "o-", color=model_color("fe"), ms=3, lw=1.2, label=f"F = T1/rb1, T1 = {torque:.3g} N·m"
    )
    a2.set_ylabel("static TE along the line of action [µm]")
    a2.set_title("FE static transmission error", fontsize=9)
    a2.legend(fontsize=7)
    for a in (a0, a1, a2):
        a.set_xlabel("pinion angle θ1 [deg]")
        a.grid(alpha=0.3)
    a0.legend(fontsize=7)
    fig.tight_layout()
    return fig
