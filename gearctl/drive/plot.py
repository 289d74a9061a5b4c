"""Bode and Nyquist figures of a :class:`~gearctl.drive.margins.LoopMargins` (drawing only)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["plot_bode", "plot_nyquist", "plot_study", "study_figure"]


def plot_bode(margins: Any, ax: Any = None) -> Any:
    """Magnitude [dB] and phase [deg] of the loop gain; crossovers marked. ``ax``: two axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    fig = ax[0].figure
    w, L = margins.frequency_response()
    ax[0].semilogx(w, 20 * np.log10(np.abs(L)), color="#0072B2")
    ax[0].axhline(0.0, color="0.5", lw=0.8)
    ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(L))), color="#0072B2")
    ax[1].axhline(-180.0, color="0.5", lw=0.8)
    s = margins.summary()
    if math.isfinite(margins.crossover):
        for a in ax:
            a.axvline(margins.crossover, color="#D55E00", ls="--", lw=0.8,
                      label=f"crossover {margins.crossover:.4g} rad/s, PM {margins.phase_margin:.3g} deg")
    if math.isfinite(margins.phase_crossover):
        for a in ax:
            a.axvline(margins.phase_crossover, color="#009E73", ls=":", lw=0.8,
                      label=f"phase crossover, GM {s['gain_margin_dB']:.3g} dB")
    ax[0].set_ylabel("|L| [dB]")
    ax[1].set_ylabel("phase of L [deg]")
    ax[1].set_xlabel("frequency [rad/s]")
    ax[0].legend(fontsize=7, loc="best")
    ts = margins.sample_time
    ax[0].set_title(f"{s.get('controller', '')} law, loop gain at the pinion torque"
                    + (f", Ts = {ts:g} s, delay {s.get('delay_samples', 0)}" if ts else ", continuous"))
    return fig


def plot_nyquist(margins: Any, ax: Any = None) -> Any:
    """Nyquist curve of the loop gain near -1 (the curve is clipped to |L| <= 10)."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 5.5))
    fig = ax.figure
    _, L = margins.frequency_response()
    keep = np.abs(L) <= 10.0
    Lk = np.where(keep, L, np.nan)
    ax.plot(Lk.real, Lk.imag, color="#0072B2", label="L(j w), w > 0")
    ax.plot(Lk.real, -Lk.imag, color="#0072B2", ls="--", lw=0.8, label="w < 0")
    ax.plot([-1.0], [0.0], "x", color="#D55E00", ms=9, label="-1")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.set_title(f"Nyquist, stability margin {margins.stability_margin:.3g}")
    return fig


_LAW_COLORS = {"baseline": "#000000", "pinion": "#0072B2", "gear": "#D55E00"}


def plot_study(study: dict[str, Any], ax: Any = None) -> Any:
    """Gear-speed ripple p2p against the sample rate, per law and delay (a drive study's grid and
    bisection rows; an unstable point is drawn as a cross at the top of the axis)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.2))
    rows = list(study.get("grid", [])) + list(study.get("refine", []))
    top = max([r["gear_speed_ripple_p2p_rad_per_s"] for r in rows
               if r.get("stable") and math.isfinite(r["gear_speed_ripple_p2p_rad_per_s"])] + [0.1])
    for (law, delay), ls in ((k, "-" if k[1] == 0 else "--") for k in sorted(
            {(r["law"], r["delay"]) for r in rows})):
        sel = sorted((r for r in rows if r["law"] == law and r["delay"] == delay),
                     key=lambda r: r["sample_rate_Hz"])
        ok = [r for r in sel if r["stable"]]
        bad = [r for r in sel if not r["stable"]]
        col = _LAW_COLORS.get(law, "0.4")
        ax.loglog([r["sample_rate_Hz"] / 1e3 for r in ok], [r["gear_speed_ripple_p2p_rad_per_s"] for r in ok],
                  ls, marker="o", ms=3, color=col, label=f"{law}, delay {delay}")
        if bad:
            ax.plot([r["sample_rate_Hz"] / 1e3 for r in bad], [top * 2] * len(bad), "x", color=col)
    ax.set_xlabel("sample rate [kHz]")
    ax.set_ylabel("gear speed ripple p2p, steady [rad/s]")
    st = study.get("settings", {})
    ax.set_title(f"sampled drive, motor encoder only (x: unstable); {st.get('method', '')} integrator",
                 fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    return ax.figure


def study_figure(study: dict[str, Any], path: Any) -> Any:
    """Draw :func:`plot_study` and save it atomically to ``path`` (PNG or SVG by its suffix)."""
    import io
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from gearctl._io import atomic_write_bytes

    fig = plot_study(study)
    buf = io.BytesIO()
    path = Path(path)
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
