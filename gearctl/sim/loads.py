"""Load torques T2(t) on the gear (resisting), as numpy functions and CasADi expressions of time.

The thesis' three cases (chapter 7.2):

* case 1 -- constant 20 N*m (:func:`constant_load`);
* case 2 -- 20 + sin(2*pi*1Hz*t) N*m, i.e. 19-21 N*m (:func:`sinusoidal_load`);
* case 3 -- uniform random 19-21 N*m, held 10 ms, seeded (:func:`random_load`).

A random or tabulated load is stored as a table; inside compiled code it is a CasADi ``'linear'``
interpolant (O(1) lookup on a uniform grid). A held (zero-order-hold) table is read at the integer
index ``floor((t - t0)/hold)``, where a linear interpolant on integer knots returns the stored
values exactly. Before the first and after the last sample the table holds its end values.
A Python callable is sampled once on a uniform grid (default every 0.1 ms) and interpolated
linearly -- the closed loop is compiled, it cannot call back into Python at every step.

What the controller knows about the load is a separate setting (``load_knowledge`` in
:mod:`gearctl.sim.closed_loop`): ``"known"`` (the true T2(t)), ``"nominal"`` (a constant, the
load's :attr:`Load.nominal`, 20 N*m for the thesis' cases) or ``"estimated"`` (a disturbance
observer on the gear's equation of motion).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gearctl._validate import check_finite, check_finite_array, check_int, check_positive
from gearctl.errors import InputError

__all__ = [
    "Load",
    "callable_load",
    "case_load",
    "constant_load",
    "csv_load",
    "random_load",
    "sinusoidal_load",
    "table_load",
]


@dataclass(frozen=True)
class Load:
    """A load torque history T2(t) [N*m] resisting the gear's rotation.

    Use the constructors (:func:`constant_load`, :func:`sinusoidal_load`, :func:`random_load`,
    :func:`table_load`, :func:`csv_load`, :func:`callable_load`) rather than this class directly.

    Attributes
    ----------
    kind : str
        'constant', 'sinusoid', 'table' (linear between samples) or 'held' (zero-order hold).
    mean : float
        Constant part [N*m].
    amplitude, frequency, phase : float
        Sinusoidal part ``amplitude*sin(2*pi*frequency*t + phase)`` [N*m, Hz, rad].
    times, values : tuple of float
        Table samples [s], [N*m] ('table': any increasing times; 'held': uniform spacing ``hold``).
    hold : float
        Hold time of a 'held' table [s].
    nominal : float
        The value a controller that "assumes the nominal load" uses [N*m].
    label : str
        Short description for plots and tables.
    """

    kind: str
    mean: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()
    hold: float = 0.0
    nominal: float = 20.0
    label: str = ""

    # --------------------------------------------------------------- numpy
    def evaluate(self, t: Any) -> np.ndarray:
        """T2 at times ``t`` [N*m]."""
        tt = np.asarray(t, dtype=float)
        if self.kind == "constant":
            return np.full_like(tt, self.mean)
        if self.kind == "sinusoid":
            return self.mean + self.amplitude * np.sin(2 * math.pi * self.frequency * tt + self.phase)
        tab_t = np.asarray(self.times)
        tab_v = np.asarray(self.values)
        if self.kind == "table":
            return np.interp(tt, tab_t, tab_v)
        idx = np.clip(np.floor((tt - tab_t[0]) / self.hold), 0, tab_v.size - 1).astype(int)
        return tab_v[idx]

    # --------------------------------------------------------------- casadi
    def casadi(self, t: Any) -> Any:
        """CasADi expression of T2 at (symbolic) time ``t`` [N*m]."""
        import casadi as ca

        if self.kind == "constant":
            return self.mean + 0.0 * t
        if self.kind == "sinusoid":
            return self.mean + self.amplitude * ca.sin(2 * math.pi * self.frequency * t + self.phase)
        tab_t = np.asarray(self.times, dtype=float)
        tab_v = np.asarray(self.values, dtype=float)
        if tab_v.size == 1:
            return float(tab_v[0]) + 0.0 * t
        if self.kind == "table":
            f = ca.interpolant("load_table", "linear", [tab_t], tab_v)
            return f(ca.fmin(ca.fmax(t, tab_t[0]), tab_t[-1]))
        grid = np.arange(tab_v.size, dtype=float)
        f = ca.interpolant("load_held", "linear", [grid], tab_v, {"lookup_mode": ["exact"]})
        idx = ca.floor((t - tab_t[0]) / self.hold)
        return f(ca.fmin(ca.fmax(idx, 0.0), float(tab_v.size - 1)))

    def key(self) -> dict[str, Any]:
        """Everything that determines the load (for cache keys)."""
        return {"kind": self.kind, "mean": self.mean, "amplitude": self.amplitude,
                "frequency": self.frequency, "phase": self.phase, "times": list(self.times),
                "values": list(self.values), "hold": self.hold}

    def summary(self) -> dict[str, Any]:
        """JSON-able description (tables summarised by their range)."""
        out: dict[str, Any] = {"kind": self.kind, "label": self.label, "nominal_N_m": self.nominal}
        if self.kind in ("constant", "sinusoid"):
            out.update(mean_N_m=self.mean, amplitude_N_m=self.amplitude, frequency_Hz=self.frequency)
        else:
            out.update(n_samples=len(self.values), min_N_m=float(min(self.values)),
                       max_N_m=float(max(self.values)), hold_s=self.hold)
        return out


def constant_load(torque: float = 20.0) -> Load:
    """Case 1: constant load torque [N*m]."""
    torque = check_finite("torque", torque, "N*m")
    return Load("constant", mean=torque, nominal=torque, label=f"constant {torque:g} N*m")


def sinusoidal_load(mean: float = 20.0, amplitude: float = 1.0, frequency: float = 1.0,
                    phase: float = 0.0) -> Load:
    """Case 2: ``mean + amplitude*sin(2*pi*frequency*t + phase)`` [N*m, N*m, Hz, rad]."""
    mean = check_finite("mean", mean, "N*m")
    amplitude = check_finite("amplitude", amplitude, "N*m")
    frequency = check_positive("frequency", frequency, "Hz", allow_zero=True)
    phase = check_finite("phase", phase, "rad")
    return Load("sinusoid", mean=mean, amplitude=amplitude, frequency=frequency, phase=phase,
                nominal=mean, label=f"{mean:g} + {amplitude:g} sin(2 pi {frequency:g} Hz t) N*m")


def random_load(low: float = 19.0, high: float = 21.0, hold: float = 0.01, duration: float = 20.0,
                seed: int = 0) -> Load:
    """Case 3: uniform random torque in [low, high] N*m held for ``hold`` s, seeded.

    The table covers ``[0, duration]``; past the end the last value holds. The nominal value a
    controller assumes is the mid-range (low + high)/2.
    """
    low = check_finite("low", low, "N*m")
    high = check_finite("high", high, "N*m")
    if high < low:
        raise InputError(f"'high' must be >= 'low' = {low:g} N*m (got {high!r})")
    hold = check_positive("hold", hold, "s")
    duration = check_positive("duration", duration, "s")
    seed = check_int("seed", seed, minimum=0)
    n = math.ceil(duration / hold) + 1
    values = np.random.default_rng(seed).uniform(low, high, n)
    times = np.arange(n) * hold
    return Load("held", times=tuple(times.tolist()), values=tuple(values.tolist()), hold=hold,
                nominal=0.5 * (low + high),
                label=f"random {low:g}-{high:g} N*m held {hold * 1e3:g} ms (seed {seed})")


def table_load(times: Any, values: Any, nominal: float | None = None, label: str = "table") -> Load:
    """Load interpolated linearly between samples ``(times [s], values [N*m])``."""
    t = check_finite_array("times", times, "s", ndim=1)
    v = check_finite_array("values", values, "N*m", ndim=1)
    if t.size < 1 or t.size != v.size:
        raise InputError(f"'times' and 'values' must have the same length >= 1 (got {t.size}, {v.size})")
    if np.any(np.diff(t) <= 0):
        raise InputError("'times' must be strictly increasing [s]")
    nom = float(np.mean(v)) if nominal is None else check_finite("nominal", nominal, "N*m")
    return Load("table", times=tuple(t.tolist()), values=tuple(v.tolist()), nominal=nom, label=label)


def csv_load(path: str | Path, nominal: float | None = None) -> Load:
    """Load from a CSV file with two columns: time [s], torque [N*m] (a header line is skipped)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"'path' must be an existing CSV file (got {str(path)!r})")
    rows: list[tuple[float, float]] = []
    with p.open(newline="", encoding="utf-8") as fh:
        for i, row in enumerate(csv.reader(fh)):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                rows.append((float(row[0]), float(row[1])))
            except (ValueError, IndexError):
                if i == 0:
                    continue  # header
                raise InputError(f"{p.name}: line {i + 1} must be 'time_s, torque_N_m' "
                                 f"(got {row!r})") from None
    if not rows:
        raise InputError(f"{p.name}: no data rows")
    arr = np.asarray(rows)
    return table_load(arr[:, 0], arr[:, 1], nominal=nominal, label=p.name)


def callable_load(func: Callable[[np.ndarray], Any], duration: float, resolution: float = 1e-4,
                  nominal: float | None = None, label: str = "callable") -> Load:
    """Sample a Python callable ``func(t) -> T2 [N*m]`` on a uniform grid and interpolate linearly.

    Parameters
    ----------
    func : callable
        Vectorised or scalar function of time [s] returning torque [N*m].
    duration : float
        Sampled horizon [s] (the value at ``duration`` holds afterwards).
    resolution : float
        Sampling step [s].
    """
    if not callable(func):
        raise InputError(f"'func' must be callable (got {type(func).__name__})")
    duration = check_positive("duration", duration, "s")
    resolution = check_positive("resolution", resolution, "s")
    t = np.linspace(0.0, duration, math.ceil(duration / resolution) + 1)
    try:
        v = np.broadcast_to(np.asarray(func(t), dtype=float), t.shape).copy()
    except Exception:
        v = np.array([float(func(float(x))) for x in t])
    return table_load(t, v, nominal=nominal, label=label)


def case_load(case: int, duration: float = 20.0, seed: int = 0) -> Load:
    """The load of the thesis' case study ``case`` (1, 2 or 3)."""
    if case == 1:
        return constant_load(20.0)
    if case == 2:
        return sinusoidal_load(20.0, 1.0, 1.0)
    if case == 3:
        return random_load(19.0, 21.0, 0.01, duration, seed)
    raise InputError(f"'case' must be one of 1, 2, 3 (got {case!r})")


def registry_case(duration: float = 20.0, seed: int = 0, *, case: int) -> Load:
    """Factory of :data:`gearctl.registry.LOAD_CASES` entries: :func:`case_load` with the
    horizon ``duration`` [s] (> 0) and ``seed`` (in [0, 2**32 - 1]) validated."""
    duration = check_positive("duration", duration, "s")
    seed = check_int("seed", seed, minimum=0, maximum=2**32 - 1)
    return case_load(case, duration=duration, seed=seed)
