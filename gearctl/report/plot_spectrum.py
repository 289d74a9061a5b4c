"""Spectra in mesh orders and the run-up order map (Campbell diagram). Plots take ``ax=``, never
compute: the spectra come from :meth:`gearctl.sim.result.SimulationResult.spectrum` and
:meth:`~gearctl.sim.result.SimulationResult.order_map`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["envelope", "plot_order_map", "plot_order_spectrum"]


def _axes(ax: Any, figsize: tuple[float, float]) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
        return fig, ax
    return ax.figure, ax


#: Points per line above which :func:`envelope` thins a line for drawing.
ENVELOPE_BINS = 2000


def envelope(x: Any, y: Any, bins: int = ENVELOPE_BINS) -> tuple[Any, Any]:
    """A long line thinned for drawing without changing what is drawn: ``x`` (increasing) cut
    into ``bins`` runs of equal length, each run's lowest and highest point kept in their order
    (every peak and every trough of the line survive; a figure a few thousand pixels wide
    cannot show more). Lines of at most ``2 * bins`` points come back unchanged. A 20 s run's
    steady-window spectrum has ~130,000 bins per law; drawing them took ~2.5 s of the report."""
    import numpy as np

    x, y = np.asarray(x), np.asarray(y)
    n = x.size
    if n <= 2 * bins:
        return x, y
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    starts = edges[:-1]
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    idx = np.arange(n)
    i_lo = np.empty(bins, dtype=np.int64)
    i_hi = np.empty(bins, dtype=np.int64)
    seg = np.repeat(np.arange(bins), np.diff(edges))
    # first index of each run's minimum and maximum
    big = np.int64(n)
    i_lo[:] = np.minimum.reduceat(np.where(y == lo[seg], idx, big), starts)
    i_hi[:] = np.minimum.reduceat(np.where(y == hi[seg], idx, big), starts)
    pick = np.sort(np.concatenate([i_lo, i_hi]))
    pick = pick[pick < n]  # a run of NaNs has neither
    pick = pick[np.concatenate([[True], np.diff(pick) > 0])] if pick.size else pick
    return x[pick], y[pick]


def plot_order_spectrum(spectrum: Any, ax: Any = None, max_order: float = 6.0,
                        label: str | None = None, color: str | None = None) -> Any:
    """Amplitude against mesh order, log scale, integer orders marked; returns the figure.

    Parameters
    ----------
    spectrum : gearctl.sim.result.Spectrum
    ax : matplotlib Axes, optional
    max_order : float
        Right end of the order axis [-] (clipped to the Nyquist order).
    label, color : str, optional
        Line label (default: the signal) and colour.
    """
    import numpy as np

    fig, ax = _axes(ax, (6.4, 3.4))
    order, amp = np.asarray(spectrum.order), np.asarray(spectrum.amplitude)
    keep = (order > 0) & (order <= max_order)
    x, y = envelope(order[keep], np.maximum(amp[keep], 1e-300))
    ax.semilogy(x, y, lw=0.8, color=color, label=label or spectrum.signal)
    top = float(np.nanmax(order)) if order.size else max_order
    for k in range(1, int(min(max_order, top)) + 1):
        ax.axvline(k, color="0.6", lw=0.6, ls=":")
    ax.set_xlim(0, min(max_order, top))
    ax.set_xlabel(f"mesh order [-] (order 1 = {spectrum.mesh_frequency_Hz:.5g} Hz at "
                  f"{spectrum.pinion_speed_rad_per_s:.4g} rad/s)")
    ax.set_ylabel(f"amplitude [{spectrum.unit}]")
    t0, t1 = spectrum.window_s
    ax.set_title(f"Spectrum of {spectrum.signal}, {t0:.3g}-{t1:.3g} s", fontsize="medium")
    ax.grid(True, which="both", alpha=0.25)
    return fig


def plot_order_map(order_map: Any, ax: Any = None, orders: Sequence[float] = (1, 2, 3, 4, 5),
                   max_frequency: float | None = None, db_range: float = 80.0) -> Any:
    """Campbell diagram: frequency against pinion speed, amplitude in dB (re the map's maximum),
    the mesh orders as lines through the origin and the natural frequencies (if the map has
    them) as horizontal lines; returns the figure.

    Parameters
    ----------
    order_map : gearctl.sim.result.OrderMap
    ax : matplotlib Axes, optional
    orders : sequence of float
        Mesh orders drawn (``f = k z1 omega / (2 pi)``).
    max_frequency : float, optional
        Top of the frequency axis [Hz] (default: the map's Nyquist frequency).
    db_range : float
        Colour range below the maximum [dB].
    """
    import numpy as np

    fig, ax = _axes(ax, (6.4, 4.2))
    amp = np.asarray(order_map.amplitude)
    f = np.asarray(order_map.frequency)
    speed = np.asarray(order_map.speed)
    ref = float(np.nanmax(amp)) if amp.size and np.nanmax(amp) > 0 else 1.0
    db = 20.0 * np.log10(np.maximum(amp / ref, 10 ** (-db_range / 20.0)))
    order = np.argsort(speed, kind="stable")
    mesh = ax.pcolormesh(speed[order], f, db[order].T, shading="nearest", cmap="viridis",
                         vmin=-db_range, vmax=0.0)
    fig.colorbar(mesh, ax=ax, label=f"amplitude of {order_map.signal} [dB re max]")
    top = max_frequency if max_frequency is not None else float(f[-1]) if f.size else 1.0
    w = np.linspace(0.0, float(np.nanmax(speed)) if speed.size else 1.0, 50)
    for k in orders:
        line = k * order_map.pinion_teeth * w / (2.0 * np.pi)
        ax.plot(w, line, color="w", lw=0.8, ls="--")
        inside = np.flatnonzero(line <= top)
        if inside.size:
            i = inside[-1]
            ax.annotate(f"{k:g}", (w[i], line[i]), color="w", fontsize="small",
                        xytext=(2, 2), textcoords="offset points")
    for fn in order_map.natural_frequencies_Hz:
        if fn <= top:
            ax.axhline(fn, color="C1", lw=0.9, ls="-.")
            ax.annotate(f"{fn:.4g} Hz", (w[0], fn), color="C1", fontsize="small",
                        xytext=(2, 2), textcoords="offset points")
    ax.set_ylim(0.0, top)
    ax.set_xlabel("pinion speed [rad/s]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"Order map of {order_map.signal} (segments of {order_map.segment_s * 1e3:.3g} ms; "
                 "dashed: mesh orders)", fontsize="medium")
    return fig
