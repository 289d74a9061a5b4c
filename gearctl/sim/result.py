"""Signals and metrics of one closed-loop run (thesis Figures 7.9-7.16 and the quoted TE values).

Conventions
-----------
* Transmission error (thesis Eq. 1.1) ``te = theta2 - (z1/z2) theta1`` [rad]: negative when the
  loaded gear lags the rigid-body kinematics.
* Along the line of action ``te_loa = rb2 theta2 - rb1 theta1`` [m] = -(mesh deflection delta),
  the same sign as ``te`` (``te_loa = rb2 * te`` because rb1/rb2 = z1/z2).
* Pinion tracking error ``tracking_error = theta1_ref - theta1`` [rad]; gear tracking error
  ``gear_tracking_error = theta2 - (z1/z2) theta1_ref`` [rad] and gear speed error
  ``gear_speed_error = omega2 - (z1/z2) omega1_ref`` [rad/s], both against the *kinematic*
  reference (so a law that tracks the statically deflected gear shows the static TE here).
* Steady state: ``t >= steady_start`` (end of the run-up, 3 s for the default profile, plus a
  settling time, default 1 s). When the run is shorter the second half of the run is used and
  ``steady_window_truncated`` is True in the summary.
* **Every metric is computed at the full integration rate** from the per-interval statistics the
  integrator keeps (full-rate min/max and integrals, :mod:`gearctl.sim.integrate`), so it does
  not depend on the storage rate: peaks and peak-to-peak values from the min/max, means as
  integral / duration, RMS values as sqrt(integral of the square / duration). The only
  exceptions are point values (``te_at_*``, ``final_*``), which are states at those times.
* Output-shaft speed ripple: the gear speed error through a 2nd-order Butterworth high-pass at
  ``ripple_cutoff_Hz`` (100 Hz), integrated with the loop. Slow deviations from the reference
  speed are a tracking error, not a ripple: ``gear_speed_error_max_rad_per_s`` and
  ``gear_speed_error_steady_mean_rad_per_s`` report them.
* Dynamic mesh-force factor: maximum mesh force in the steady window over the static mesh force
  ``T2_nominal / rb2``.
"""

from __future__ import annotations

import json
import math
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gearctl._io import atomic_open
from gearctl.sim.closed_loop import EXTREME_NAMES, INTEGRAL_NAMES

__all__ = ["EXTREME_NAMES", "INTEGRAL_NAMES", "MESH_ORDERS", "METRIC_KEYS", "SIGNALS", "OrderMap",
           "SimulationResult", "Spectrum"]

#: Suffixes of numeric keys (SI unit in the key), e.g. ``dt_s`` (NaN for the adaptive integrator).
_UNIT_SUFFIXES = ("_s", "_Hz", "_N", "_m", "_rad", "_N_m", "_rad_per_s", "_kg", "_Pa")
#: Mesh orders whose amplitudes the summary carries.
MESH_ORDERS = (1, 2, 3, 4, 5)
#: Signals whose order amplitudes the summary carries: name -> summary key suffix.
ORDER_SIGNALS = {"omega2": "omega2_rad_per_s", "te": "te_rad", "torque": "torque_N_m"}

#: Signals stored per sample: name -> (unit, description).
SIGNALS: dict[str, tuple[str, str]] = {
    "theta1": ("rad", "pinion angle"),
    "theta2": ("rad", "gear angle"),
    "omega1": ("rad/s", "pinion speed"),
    "omega2": ("rad/s", "gear speed"),
    "alpha1": ("rad/s^2", "pinion acceleration"),
    "alpha2": ("rad/s^2", "gear acceleration"),
    "torque": ("N*m", "input torque T1"),
    "mesh_force": ("N", "dynamic mesh force"),
    "load": ("N*m", "load torque T2"),
    "load_estimate": ("N*m", "load torque used by the controller"),
    "theta1_ref": ("rad", "pinion reference angle"),
    "omega1_ref": ("rad/s", "pinion reference speed"),
    "alpha1_ref": ("rad/s^2", "pinion reference acceleration"),
    "omega2_ref": ("rad/s", "gear reference speed omega1_ref / (z2/z1)"),
    "te": ("rad", "transmission error theta2 - (z1/z2) theta1"),
    "te_loa": ("m", "transmission error along the line of action rb2 theta2 - rb1 theta1"),
    "tracking_error": ("rad", "pinion tracking error theta1_ref - theta1"),
    "gear_tracking_error": ("rad", "gear tracking error theta2 - (z1/z2) theta1_ref"),
    "gear_speed_error": ("rad/s", "gear speed error omega2 - (z1/z2) omega1_ref"),
    "ripple": ("rad/s", "gear speed error through the 100 Hz high-pass ripple filter"),
}

#: Keys of :meth:`SimulationResult.metrics` (all SI, unit in the key).
METRIC_KEYS = (
    "final_pinion_speed_rad_per_s", "final_gear_speed_rad_per_s", "te_at_1s_rad", "te_at_10s_rad",
    "te_at_15s_rad", "te_steady_mean_rad", "te_steady_rms_rad", "te_steady_p2p_rad",
    "te_steady_p2p_m", "gear_speed_ripple_p2p_rad_per_s", "gear_speed_ripple_rms_rad_per_s",
    "gear_speed_error_max_rad_per_s", "gear_speed_error_steady_mean_rad_per_s",
    "gear_speed_error_steady_rms_rad_per_s", "pinion_tracking_error_max_rad",
    "pinion_tracking_error_final_rad", "pinion_tracking_error_steady_mean_rad",
    "gear_tracking_error_max_rad", "gear_tracking_error_steady_mean_rad",
    "gear_tracking_error_final_rad", "peak_input_torque_N_m", "rms_input_torque_N_m",
    "rms_input_torque_steady_N_m", "mean_mesh_force_steady_N", "max_mesh_force_steady_N",
    "dynamic_factor",
)

def _detrend(y: np.ndarray) -> np.ndarray:
    """``y`` minus its least-squares line along the last axis (uniform samples)."""
    n = y.shape[-1]
    tc = np.arange(n) - (n - 1) / 2.0
    mean = y.mean(axis=-1, keepdims=True)
    slope = np.sum(tc * (y - mean), axis=-1, keepdims=True) / np.sum(tc**2)
    return y - mean - slope * tc


@dataclass(frozen=True, eq=False)
class Spectrum:
    """Amplitude spectrum of one signal over a window at (nearly) constant speed.

    Attributes
    ----------
    signal, unit : str
        Signal name and unit.
    frequency : ndarray, shape (m,)
        Frequencies [Hz] (0 to the storage Nyquist frequency).
    order : ndarray, shape (m,)
        The same as mesh orders ``frequency / mesh_frequency_Hz`` [-].
    amplitude : ndarray, shape (m,)
        Peak amplitude of a sinusoid at that frequency [unit] (Hann window, mean and linear trend
        removed; a sinusoid centred on a bin reads its amplitude).
    mesh_frequency_Hz : float
        ``z1 * omega1 / (2 pi)`` with the window's mean pinion speed [Hz].
    pinion_speed_rad_per_s : float
        Mean pinion speed over the window [rad/s].
    window_s : tuple of float
        Start and end of the window [s].
    """

    signal: str
    unit: str
    frequency: np.ndarray
    order: np.ndarray
    amplitude: np.ndarray
    mesh_frequency_Hz: float
    pinion_speed_rad_per_s: float
    window_s: tuple[float, float]

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Amplitude against mesh order (:func:`gearctl.report.plot_spectrum.plot_order_spectrum`)."""
        from gearctl.report.plot_spectrum import plot_order_spectrum

        return plot_order_spectrum(self, ax=ax, **kwargs)


@dataclass(frozen=True, eq=False)
class OrderMap:
    """Short-time amplitude spectra over a run-up: frequency against pinion speed (Campbell).

    Attributes
    ----------
    signal, unit : str
    time : ndarray, shape (k,)
        Centre of each segment [s].
    speed : ndarray, shape (k,)
        Mean pinion speed of each segment [rad/s].
    frequency : ndarray, shape (m,)
        Frequencies [Hz].
    amplitude : ndarray, shape (k, m)
        Peak-amplitude spectrum of each segment [unit].
    pinion_teeth : int
        z1 (mesh order k is the line ``f = k z1 omega / (2 pi)``).
    natural_frequencies_Hz : tuple of float
        The plant's natural frequencies, if given (drawn as horizontal lines) [Hz].
    segment_s : float
        Segment length [s].
    """

    signal: str
    unit: str
    time: np.ndarray
    speed: np.ndarray
    frequency: np.ndarray
    amplitude: np.ndarray
    pinion_teeth: int
    natural_frequencies_Hz: tuple[float, ...]
    segment_s: float

    def mesh_frequency(self, order: float = 1.0) -> np.ndarray:
        """Frequency of mesh ``order`` at each segment's speed [Hz]."""
        return order * self.pinion_teeth * self.speed / (2.0 * math.pi)

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Campbell diagram (:func:`gearctl.report.plot_spectrum.plot_order_map`)."""
        from gearctl.report.plot_spectrum import plot_order_map

        return plot_order_map(self, ax=ax, **kwargs)



@dataclass(eq=False)
class SimulationResult:
    """Stored signals of one run, the full-rate statistics per storage interval, and metadata.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    signals : dict of str to ndarray, shape (n,)
        The rows of :data:`SIGNALS`.
    extremes : dict of str to ndarray, shape (2, n-1)
        Full-rate [min; max] of :data:`EXTREME_NAMES` over each storage interval.
    info : dict
        JSON-able metadata: configuration, pair, integrator, steps, timings.
    integrals : dict of str to ndarray, shape (n-1,)
        Full-rate integrals of :data:`INTEGRAL_NAMES` over each storage interval [unit * s].
        Empty for results built without them (then means/RMS fall back to the samples).
    ripple_states, integration : optional
        From :meth:`IntegrationOutput.result_extras`: the ripple filter's states at ``t`` (the
        ``ripple`` signal is computed from them) and integration metadata merged into ``info``.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    extremes: dict[str, np.ndarray]
    info: dict[str, Any] = field(default_factory=dict)
    integrals: dict[str, np.ndarray] = field(default_factory=dict)
    ripple_states: InitVar[Any] = None
    integration: InitVar[Any] = None

    def __post_init__(self, ripple_states: Any, integration: Any) -> None:
        if integration:
            self.info.update(integration)
        sig = self.signals
        rb1, rb2 = self.info.get("rb1_m"), self.info.get("rb2_m")
        if rb1 and rb2 and "theta2" in sig and "theta1_ref" in sig:
            sig.setdefault("gear_tracking_error", sig["theta2"] - sig["theta1_ref"] * (rb1 / rb2))
        if "omega2" in sig and "omega2_ref" in sig:
            sig.setdefault("gear_speed_error", sig["omega2"] - sig["omega2_ref"])
        if ripple_states is not None and "gear_speed_error" in sig:
            a = np.asarray(ripple_states, dtype=float)
            if a.shape == (2, self.t.size):
                zeta = float(self.info.get("ripple_zeta", 1 / math.sqrt(2)))
                sig.setdefault("ripple", sig["gear_speed_error"] - a[0] - 2 * zeta * a[1])

    def __getattr__(self, name: str) -> Any:
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(f"'SimulationResult' has no attribute {name!r}")

    # ------------------------------------------------------------------ windows
    @property
    def steady_start(self) -> float:
        """Start of the steady-state window [s] (see the module docstring)."""
        start = float(self.info.get("steady_start_s", 4.0))
        if self.t.size < 2 or self.t[-1] <= start:
            return float(self.t[-1] / 2.0) if self.t.size else 0.0
        return start

    @property
    def steady_window_truncated(self) -> bool:
        """True when the run ended before the nominal steady window began."""
        return bool(self.t.size and self.t[-1] <= float(self.info.get("steady_start_s", 4.0)))

    def _steady_mask(self) -> np.ndarray:
        return self.t >= self.steady_start

    def _steady_interval_mask(self) -> np.ndarray:
        """Storage intervals inside the steady window (those starting at or after its start)."""
        if self.t.size < 2:
            return np.zeros(0, dtype=bool)
        return self.t[:-1] >= self.steady_start - 1e-12

    # ------------------------------------------------------------------ full-rate statistics
    def _interval_integral(self, name: str) -> np.ndarray:
        """Per-interval integral of ``name`` (an INTEGRAL_NAMES entry); from the samples by the
        trapezoid rule when the integrator's were not kept."""
        if name in self.integrals:
            return np.asarray(self.integrals[name], dtype=float)
        base, sq = (name[:-3], True) if name.endswith("_sq") else (name, False)
        sig_name = {"pinion_tracking_error": "tracking_error"}.get(base, base)
        if sig_name not in self.signals or self.t.size < 2:
            return np.full(max(self.t.size - 1, 0), math.nan)
        y = np.asarray(self.signals[sig_name], dtype=float)
        y = y**2 if sq else y
        return 0.5 * (y[1:] + y[:-1]) * np.diff(self.t)

    def _window(self, steady: bool) -> np.ndarray:
        if self.t.size < 2:
            return np.zeros(0, dtype=bool)
        return self._steady_interval_mask() if steady else np.ones(self.t.size - 1, dtype=bool)

    def window_mean(self, name: str, steady: bool = True) -> float:
        """Full-rate time average of integrand ``name`` over the steady window (or the whole run)."""
        m = self._window(steady)
        if not np.any(m):
            return math.nan
        dur = float(np.sum(np.diff(self.t)[m]))
        return float(np.sum(self._interval_integral(name)[m]) / dur) if dur > 0 else math.nan

    def window_rms(self, name: str, steady: bool = True) -> float:
        """Full-rate RMS of signal ``name`` (sqrt of the mean of its square)."""
        v = self.window_mean(f"{name}_sq", steady)
        return float(math.sqrt(max(v, 0.0))) if math.isfinite(v) else math.nan

    def window_extremes(self, name: str, steady: bool = True) -> tuple[float, float]:
        """Full-rate (min, max) of ``name`` (an EXTREME_NAMES entry) over the window."""
        m = self._window(steady)
        ext = self.extremes.get(name)
        if ext is None:
            if name in self.signals and self.t.size:
                y = self.signals[name][self._steady_mask()] if steady else self.signals[name]
                if y.size:
                    return float(np.min(y)), float(np.max(y))
            return math.nan, math.nan
        if not np.any(m):
            return math.nan, math.nan  # no storage interval inside the window
        ext = np.asarray(ext)
        return float(np.nanmin(ext[0, m])), float(np.nanmax(ext[1, m]))

    def _abs_max(self, name: str, steady: bool) -> float:
        lo, hi = self.window_extremes(name, steady)
        return max(abs(lo), abs(hi)) if math.isfinite(lo) and math.isfinite(hi) else math.nan

    # ------------------------------------------------------------------ metrics
    def value_at(self, name: str, time: float) -> float:
        """Signal ``name`` linearly interpolated at ``time`` [s]; NaN outside the run."""
        if self.t.size == 0 or time < self.t[0] or time > self.t[-1] + 1e-12:
            return math.nan
        return float(np.interp(time, self.t, self.signals[name]))

    def te_at(self, time: float) -> float:
        """Transmission error at ``time`` [rad] (NaN beyond the horizon)."""
        return self.value_at("te", time)

    def gear_speed_mean(self, window: float | None = None) -> np.ndarray:
        """Moving mean of the stored gear speed over ``window`` [s] (default 10 ms), centred, same
        length as ``t`` (for plots; the metrics use the full-rate ripple filter instead)."""
        w2 = self.signals["omega2"]
        if self.t.size < 3:
            return w2.copy()
        win = float(window if window is not None else self.info.get("ripple_window_s", 0.01))
        n = max(1, round(win / (self.t[1] - self.t[0])))
        kernel = np.ones(n)
        num = np.convolve(w2, kernel, mode="same")
        den = np.convolve(np.ones_like(w2), kernel, mode="same")
        return num / den

    def metrics(self) -> dict[str, float]:
        """The headline numbers (SI, unit in each key), all at the full integration rate.

        See docs/simulation.md for the definition of every key.
        """
        nan = math.nan
        sig = self.signals

        def last(name: str) -> float:
            return float(sig[name][-1]) if name in sig and sig[name].size else nan

        te_lo, te_hi = self.window_extremes("te")
        r_lo, r_hi = self.window_extremes("ripple")
        _, f_hi = self.window_extremes("mesh_force")
        f_static = float(self.info.get("static_mesh_force_N", nan))
        rb2 = float(self.info.get("rb2_m", nan))
        ep_final = last("tracking_error")
        out = {
            "final_pinion_speed_rad_per_s": last("omega1"),
            "final_gear_speed_rad_per_s": last("omega2"),
            "te_at_1s_rad": self.te_at(1.0),
            "te_at_10s_rad": self.te_at(10.0),
            "te_at_15s_rad": self.te_at(15.0),
            "te_steady_mean_rad": self.window_mean("te"),
            "te_steady_rms_rad": self.window_rms("te"),
            "te_steady_p2p_rad": te_hi - te_lo,
            "te_steady_p2p_m": (te_hi - te_lo) * rb2,
            "gear_speed_ripple_p2p_rad_per_s": r_hi - r_lo,
            "gear_speed_ripple_rms_rad_per_s": self.window_rms("ripple"),
            "gear_speed_error_max_rad_per_s": self._abs_max("gear_speed_error", True),
            "gear_speed_error_steady_mean_rad_per_s": self.window_mean("gear_speed_error"),
            "gear_speed_error_steady_rms_rad_per_s": self.window_rms("gear_speed_error"),
            "pinion_tracking_error_max_rad": self._abs_max("pinion_tracking_error", False),
            "pinion_tracking_error_final_rad": ep_final,
            "pinion_tracking_error_steady_mean_rad": self.window_mean("pinion_tracking_error"),
            "gear_tracking_error_max_rad": self._abs_max("gear_tracking_error", False),
            "gear_tracking_error_steady_mean_rad": self.window_mean("gear_tracking_error"),
            "gear_tracking_error_final_rad": last("gear_tracking_error"),
            "peak_input_torque_N_m": self._abs_max("torque", False),
            "rms_input_torque_N_m": self.window_rms("torque", steady=False),
            "rms_input_torque_steady_N_m": self.window_rms("torque"),
            "mean_mesh_force_steady_N": self.window_mean("mesh_force"),
            "max_mesh_force_steady_N": f_hi,
            "dynamic_factor": f_hi / f_static if f_static else nan,
        }
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-able summary: metrics plus steps, timings and the configuration."""
        out: dict[str, Any] = dict(self.metrics())
        keys = ("steps", "rejected_steps", "wall_time_s", "compile_time_s", "steps_per_s", "method",
                "dt_s", "t_end_s", "output_rate_Hz", "interrupted", "steady_start_s",
                "ripple_cutoff_Hz", "decimation", "pinion_teeth")
        for k in keys:
            if k in self.info:
                out[k] = self.info[k]
        out["steady_window_start_s"] = self.steady_start
        out["steady_window_truncated"] = self.steady_window_truncated
        out["mesh_order_amplitudes"] = self.mesh_order_amplitudes()
        if "config" in self.info:
            out["config"] = self.info["config"]
        return out

    # ------------------------------------------------------------------ spectra
    def _uniform_window(self, window: Any) -> tuple[np.ndarray, float]:
        """Indices of the uniformly spaced samples inside ``window`` and their spacing [s]."""
        from gearctl.errors import InputError

        t = self.t
        if t.size < 2:
            return np.zeros(0, dtype=int), math.nan
        if isinstance(window, str):
            if window == "steady":
                t0, t1 = self.steady_start, float(t[-1])
            elif window == "all":
                t0, t1 = float(t[0]), float(t[-1])
            else:
                raise InputError(f"'window' must be 'steady', 'all' or (start, end) in s (got {window!r})")
        else:
            try:
                t0, t1 = (float(v) for v in window)
            except (TypeError, ValueError):
                raise InputError(f"'window' must be 'steady', 'all' or (start, end) in s "
                                 f"(got {window!r})") from None
            if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
                raise InputError(f"'window' must be (start, end) with end > start [s] (got {window!r})")
        h = float(t[1] - t[0])
        # the storage grid is uniform except possibly its last (shorter) interval
        uniform = np.abs(np.diff(t) - h) <= 1e-9 * h
        last = t.size if np.all(uniform) else int(np.argmin(uniform)) + 1
        idx = np.flatnonzero((t >= t0 - 1e-12) & (t <= t1 + 1e-12))
        return idx[idx < last], h

    def _teeth(self) -> int:
        from gearctl.errors import InputError

        z1 = int(self.info.get("pinion_teeth", 0) or 0)
        if z1 <= 0:
            raise InputError("this result does not know the pinion's teeth ('pinion_teeth' in info), "
                             "so it has no mesh orders")
        return z1

    def _signal(self, signal: str) -> np.ndarray:
        from gearctl.errors import InputError

        if signal not in self.signals:
            raise InputError(f"'signal' must be one of {', '.join(sorted(self.signals))} (got {signal!r})")
        return np.asarray(self.signals[signal], dtype=float)

    def spectrum(self, signal: str = "omega2", window: Any = "steady") -> Spectrum:
        """Amplitude spectrum of ``signal`` against mesh order (order 1 = z1 * omega1).

        Parameters
        ----------
        signal : str
            A stored signal (default the gear speed ``omega2``).
        window : 'steady', 'all' or (start, end)
            Time window [s] (default the steady window, where the speed is constant).

        Returns
        -------
        Spectrum
            Frequencies up to the storage Nyquist frequency; content above it is aliased in the
            stored samples (the storage rate follows the mesh frequency by default).
        """
        y = self._signal(signal)
        idx, h = self._uniform_window(window)
        z1 = self._teeth()
        if idx.size < 8:
            from gearctl.errors import InputError

            raise InputError(f"the window holds {idx.size} uniformly spaced samples; a spectrum needs "
                             "at least 8 (a longer run or a higher storage rate)")
        x = _detrend(y[idx])
        w = np.hanning(idx.size)
        amp = 2.0 * np.abs(np.fft.rfft(x * w)) / np.sum(w)
        freq = np.fft.rfftfreq(idx.size, h)
        w1 = float(np.mean(self.signals["omega1"][idx]))
        f_mesh = z1 * abs(w1) / (2.0 * math.pi)
        order = freq / f_mesh if f_mesh > 0 else np.full_like(freq, math.nan)
        return Spectrum(signal, SIGNALS.get(signal, ("", ""))[0], freq, order, amp, f_mesh, w1,
                        (float(self.t[idx[0]]), float(self.t[idx[-1]])))

    def order_amplitudes(self, signal: str = "omega2", orders: Any = MESH_ORDERS,
                         window: Any = "steady") -> np.ndarray:
        """Amplitudes of ``signal`` at mesh ``orders`` over ``window`` [signal unit].

        Each is the Hann-windowed discrete Fourier transform evaluated at exactly ``k * f_mesh``
        (no bin-centring error), mean and linear trend removed; NaN for an order at or above the
        storage Nyquist frequency (or when the window is too short to hold 8 samples).
        """
        orders = np.atleast_1d(np.asarray(orders, dtype=float))
        y = self._signal(signal)
        idx, h = self._uniform_window(window)
        out = np.full(orders.size, math.nan)
        if idx.size < 8:
            return out
        z1 = self._teeth()
        x = _detrend(y[idx])
        w = np.hanning(idx.size)
        tt = self.t[idx] - self.t[idx[0]]
        w1 = float(np.mean(self.signals["omega1"][idx]))
        f_mesh = z1 * abs(w1) / (2.0 * math.pi)
        nyquist = 0.5 / h
        for i, k in enumerate(orders):
            f = k * f_mesh
            if f <= 0 or f >= nyquist:
                continue
            out[i] = 2.0 * abs(np.sum(w * x * np.exp(-2j * math.pi * f * tt))) / np.sum(w)
        return out

    def order_map(self, signal: str = "omega2", segment: float = 0.05, overlap: float = 0.5,
                  natural_frequencies: Any = ()) -> OrderMap:
        """Short-time spectra of ``signal`` over the whole run (a run-up order map / Campbell).

        Parameters
        ----------
        signal : str
            A stored signal (default the gear speed).
        segment : float
            Segment length [s] (Hann window, linear trend removed per segment), at least 8 samples.
        overlap : float
            Overlap of consecutive segments [-], in [0, 0.95].
        natural_frequencies : sequence of float
            The plant's natural frequencies [Hz] to draw (e.g. the mesh mode
            ``sqrt(k (rb1^2/J1 + rb2^2/J2)) / (2 pi)``).
        """
        from gearctl._validate import check_finite_array, check_positive, check_range
        from gearctl.errors import InputError

        segment = check_positive("segment", segment, "s")
        overlap = check_range("overlap", overlap, 0.0, 0.95)
        nat = tuple(float(v) for v in check_finite_array("natural_frequencies",
                                                         np.atleast_1d(natural_frequencies), "Hz").ravel())
        y = self._signal(signal)
        idx, h = self._uniform_window("all")
        n = round(segment / h) if math.isfinite(h) else 0
        if n < 8 or n > idx.size:
            raise InputError(f"'segment' must hold 8 to {idx.size} samples of {h:g} s (got {segment:g} s)")
        hop = max(1, round(n * (1.0 - overlap)))
        starts = np.arange(0, idx.size - n + 1, hop)
        w = np.hanning(n)
        segs = np.stack([y[idx[s:s + n]] for s in starts])
        amp = 2.0 * np.abs(np.fft.rfft(_detrend(segs) * w, axis=1)) / np.sum(w)
        speed = np.array([np.mean(self.signals["omega1"][idx[s:s + n]]) for s in starts])
        times = np.array([0.5 * (self.t[idx[s]] + self.t[idx[s + n - 1]]) for s in starts])
        return OrderMap(signal, SIGNALS.get(signal, ("", ""))[0], times, speed,
                        np.fft.rfftfreq(n, h), amp, self._teeth(), nat, n * h)

    def mesh_order_amplitudes(self) -> dict[str, Any]:
        """Steady-window amplitudes of gear speed, TE and input torque at mesh orders 1-5
        (``summary()['mesh_order_amplitudes']``; NaN above the storage Nyquist frequency)."""
        out: dict[str, Any] = {"orders": list(MESH_ORDERS)}
        for name, key in ORDER_SIGNALS.items():
            try:
                vals = self.order_amplitudes(name, MESH_ORDERS).tolist()
            except Exception:  # no teeth known or no such signal: NaN, not a failure
                vals = [math.nan] * len(MESH_ORDERS)
            out[key] = vals
        return out

    # ------------------------------------------------------------------ exchange
    def to_time_response(self) -> Any:
        """The stored signals as a ``control.TimeResponseData`` with named signals.

        States: theta1, theta2, omega1, omega2; inputs: torque (T1) and load (T2); outputs: every
        other stored signal. Units are those of :data:`SIGNALS`.
        """
        import control

        sig = self.signals
        states = [k for k in ("theta1", "theta2", "omega1", "omega2") if k in sig]
        inputs = [k for k in ("torque", "load") if k in sig]
        outputs = [k for k in sig if k not in states and k not in inputs]
        return control.TimeResponseData(
            np.asarray(self.t), np.vstack([sig[k] for k in outputs]),
            states=np.vstack([sig[k] for k in states]), inputs=np.vstack([sig[k] for k in inputs]),
            output_labels=outputs, state_labels=states, input_labels=inputs,
            title=str(self.info.get("label", "")) or None, sysname="gearctl_closed_loop")

    def to_dataframe(self) -> Any:
        """The stored signals as a ``pandas.DataFrame`` indexed by time ``t_s`` (units in
        ``df.attrs['units']``). Raises MissingDependencyError without pandas."""
        try:
            import pandas as pd
        except ImportError:
            from gearctl.errors import MissingDependencyError

            raise MissingDependencyError("to_dataframe() needs pandas (pip install pandas, or the "
                                         "'dataframe' extra of gearctl)") from None
        df = pd.DataFrame({k: np.asarray(v) for k, v in self.signals.items()},
                          index=pd.Index(np.asarray(self.t), name="t_s"))
        df.attrs["units"] = {k: SIGNALS.get(k, ("", ""))[0] for k in self.signals}
        return df

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Plain arrays and JSON-able metadata that :meth:`from_arrays` turns back into an equal
        result (data only: safe to cache with ``np.savez(allow_pickle=False)`` + JSON).

        Returns
        -------
        arrays : dict of str to ndarray
            ``t``, ``signal/<name>``, ``extremes/<name>`` (2, n-1), ``integrals/<name>`` (n-1,).
        meta : dict
            ``{"info": info}`` (JSON-able).
        """
        from gearctl._io import to_jsonable

        arrays: dict[str, np.ndarray] = {"t": np.asarray(self.t, dtype=float)}
        for k, v in self.signals.items():
            arrays[f"signal/{k}"] = np.asarray(v)
        for k, v in self.extremes.items():
            arrays[f"extremes/{k}"] = np.asarray(v)
        for k, v in self.integrals.items():
            arrays[f"integrals/{k}"] = np.asarray(v)
        meta = {"info": json.loads(json.dumps(to_jsonable(self.info)))}
        return arrays, meta

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> SimulationResult:
        """The result :meth:`to_arrays` described (raises InputError on a malformed input)."""
        from gearctl.errors import InputError

        if "t" not in arrays:
            raise InputError("'arrays' must hold 't' (a SimulationResult.to_arrays() dict)")
        groups: dict[str, dict[str, np.ndarray]] = {"signal": {}, "extremes": {}, "integrals": {}}
        for k, v in arrays.items():
            if k == "t":
                continue
            head, _, name = k.partition("/")
            if head not in groups or not name:
                raise InputError(f"unknown array {k!r} in a SimulationResult (expected signal/, "
                                 "extremes/ or integrals/ entries)")
            groups[head][name] = np.asarray(v)
        info = dict(meta.get("info", {})) if isinstance(meta, dict) else {}
        # to_arrays' JSON turned NaN numbers into null: keys with a unit suffix are numbers
        for k, v in info.items():
            if v is None and k.endswith(_UNIT_SUFFIXES):
                info[k] = math.nan
        return cls(np.asarray(arrays["t"]), groups["signal"], groups["extremes"], info,
                   groups["integrals"])

    # ------------------------------------------------------------------ output
    def to_npz(self, path: str | Path) -> Path:
        """Write every signal, the extremes and the summary (JSON string) atomically to ``path``."""
        from gearctl._io import to_jsonable

        arrays: dict[str, Any] = {"t": self.t}
        arrays.update({k: v for k, v in self.signals.items()})
        for k, v in self.extremes.items():
            arrays[f"{k}_min"] = v[0]
            arrays[f"{k}_max"] = v[1]
        for k, v in self.integrals.items():
            arrays[f"{k}_integral"] = v
        arrays["summary_json"] = np.array(json.dumps(to_jsonable(self.summary())))
        with atomic_open(path, "wb") as fh:  # straight into the temporary file: no in-memory copy
            _write_npz(fh, arrays)
        return Path(path)

    def to_csv(self, path: str | Path) -> Path:
        """Write the decimated signals as CSV (one column per signal, units in the header)."""
        names = list(self.signals)
        header = "t_s," + ",".join(f"{n}_{SIGNALS.get(n, ('', ''))[0].replace('/', '_per_')}"
                                    for n in names)
        data = np.column_stack([self.t] + [self.signals[n] for n in names])
        with atomic_open(path, "w", encoding="utf-8") as fh:
            np.savetxt(fh, data, delimiter=",", header=header, comments="")
        return Path(path)

    def plot(self, which: str = "all", ax: Any = None) -> Any:
        """Thesis Figures 7.9-7.16: ``which`` = 'all' (one figure, eight panels) or one of
        'te', 'torque', 'acceleration', 'pinion_speed', 'pinion_position', 'gear_speed',
        'gear_speed_closeup', 'gear_position'. Returns the matplotlib figure."""
        from gearctl.report.plot_sim import plot_simulation

        return plot_simulation(self, which=which, ax=ax)

    def save_figures(self, directory: str | Path, fmt: str = "png") -> list[Path]:
        """Save the eight thesis figures (and the overview) under ``directory``."""
        from gearctl.report.plot_sim import save_simulation_figures

        return save_simulation_figures(self, directory, fmt=fmt)


def _deflates(value: np.ndarray) -> bool:
    """Whether deflating ``value`` is worth its CPU: a 64 KiB sample from its middle shrinks to
    under 60 %. A smooth or piecewise-constant signal does (the time, the reference, a held
    load: 3-50x); a vibrating float64 signal does not (its mantissas are noise: 1.05-1.4x)."""
    import zlib

    a = np.ascontiguousarray(value).reshape(-1)
    if a.nbytes <= 65536:
        return True
    n = max(1, 65536 // max(a.itemsize, 1))
    mid = a[max(0, a.size // 2 - n // 2):][:n]
    b = mid.tobytes()
    return len(zlib.compress(b, 1)) < 0.6 * len(b)


def _write_npz(fh: Any, arrays: dict[str, Any]) -> None:
    """An ``.npz`` (``numpy.load`` reads it) whose members are deflated at level 1 where that pays
    (:func:`_deflates`) and stored otherwise. Measured on a 20 s row of ``gearctl run`` (49
    arrays, 117.6 MB raw): deflating every member took ~2.5 s of CPU for 75 MB (11 rows: ~28 s,
    the largest single cost of a warm run); deflating only the members that shrink below 60 %
    keeps most of the saving on the compressible ones at a small fraction of the CPU. (Before
    that: level 1 against ``numpy.savez_compressed``'s level 6, 0.38 s against 1.09 s of CPU on a
    4 s gear-law run, for 12.5 against 12.3 MB.)"""
    import zipfile

    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, value in arrays.items():
            arr = np.asanyarray(value)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED if _deflates(arr) else zipfile.ZIP_STORED
            try:  # a ZipInfo carries its own level (default 6): 'compress_level' from Python 3.13
                info.compress_level = 1
            except AttributeError:
                info._compresslevel = 1
            info.external_attr = 0o600 << 16
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arr, allow_pickle=False)
