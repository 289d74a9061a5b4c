"""Time integration of a :class:`~gearctl.sim.closed_loop.ClosedLoop` as compiled code.

``rk4``
    The thesis' ode4: classical fixed-step Runge-Kutta, default step 1e-6 s. One RK4 step of the
    whole loop (plant + controller + reference + load, all SX) is folded over the steps of one
    storage interval, mapped-and-accumulated over a chunk of intervals (about 10,000 steps),
    JIT-compiled once through :func:`gearctl.symbolic.codegen.compile_function` (cached on disk)
    and called from Python once per chunk.
``auto``
    Dormand-Prince 5(4) with an embedded error estimate and a PI step-size controller, also
    compiled (each call makes a fixed number of step *attempts*; ``if_else`` accepts or rejects).
    It is event-aware: when the plant's stiffness has known jump angles (``Plant.stiffness_breaks``)
    every step is capped to end at the predicted crossing of the next jump (linear prediction
    from theta1 and omega1), so no step straddles a jump -- RK4 at a fixed step does, which makes
    it first order there.

Full-rate statistics (issue 11)
-------------------------------
Both integrators keep, for every storage interval ``[t_i, t_i+1]``, the full-rate minimum and
maximum of the signals :data:`~gearctl.sim.closed_loop.EXTREME_NAMES` and the full-rate integral
of the integrands :data:`~gearctl.sim.closed_loop.INTEGRAL_NAMES` (a signal and its square), so
every metric of :meth:`SimulationResult.metrics` is computed from every integration step and
does not depend on the storage rate:

* ``rk4``: extremes over every step point (both interval ends included), integrals by the
  trapezoid rule over every step;
* ``auto``: extremes over every accepted step end and :data:`DENSE_POINTS` points of the dense
  (cubic Hermite) output inside every step; integrals as extra quadrature states of the DOPRI5
  scheme (5th order, excluded from the error test), differenced at the storage points.

The **ripple** is the gear speed error ``e = omega2 - omega1_ref/(z2/z1)`` through a
second-order Butterworth high-pass filter with corner :data:`RIPPLE_CUTOFF_HZ` (100 Hz),
``r = s^2/(s^2 + 2 zeta w s + w^2) e`` with ``w = 2 pi 100`` rad/s and ``zeta = 1/sqrt(2)``,
integrated with the loop (two extra states, from rest). It removes offsets and ramps of the speed
error (slow tracking errors) exactly and passes the mesh frequency (1.46 kHz at 400 rad/s for
the default pair) with a gain of 1 - 1e-5. Being a state of the integration, its extremes and
RMS are full rate like every other statistic; the filter never feeds back into the loop.

Horizon and storage
-------------------
The run always ends at ``t_end`` (``rk4``: the whole number of steps nearest to it); a storage
interval longer than the horizon stores only the end points. Beyond ``max_samples`` stored
intervals the storage is halved (every second sample kept, the statistics of neighbouring
intervals merged exactly: min of minima, max of maxima, sum of integrals), so memory is bounded
in the horizon and nothing a metric needs is lost.

Both stop on divergence (a non-finite state, |TE| above ``max_te`` or a speed above ``max_speed``,
checked after every compiled call) with :class:`~gearctl.errors.DivergenceError` naming the time
and carrying the partial output; Ctrl-C raises :class:`~gearctl.errors.Interrupted` with the
truncated output as ``.partial`` (a truncated run is never returned as a result).
"""

from __future__ import annotations

import functools
import math
import os
import platform
import time as _time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._progress import progress
from gearctl._validate import check_in, check_int, check_positive, check_range
from gearctl.errors import DivergenceError, InputError, Interrupted, SolverError
from gearctl.sim.closed_loop import (
    EXTREME_NAMES,
    INTEGRAL_NAMES,
    N_EXTREMES,
    N_INTEGRALS,
    OUTPUT_NAMES,
    ClosedLoop,
)

__all__ = ["DENSE_POINTS", "INTEGRATORS", "RIPPLE_CUTOFF_HZ", "IntegrationOutput", "compile_casadi",
           "compiler_flags", "evaluate_mapped", "integrate"]

INTEGRATORS = ("rk4", "auto")
#: Corner frequency of the ripple high-pass filter [Hz] and its damping ratio (Butterworth).
RIPPLE_CUTOFF_HZ = 100.0
RIPPLE_ZETA = 1.0 / math.sqrt(2.0)
#: Number of extra states of the integration (the ripple filter).
N_AUX = 2
#: Fractions of an adaptive step where the dense output is sampled for the extremes.
DENSE_POINTS = (0.5,)  # increasing, in (0, 1)
#: Stored intervals kept before the storage is halved (memory bound).
DEFAULT_MAX_SAMPLES = 500_000
#: Valid ranges of the integrator settings (validated by :func:`integrate`).
DT_RANGE = (1e-9, 1.0)           # s
RTOL_RANGE = (1e-10, 1e-2)       # -
T_END_MAX = 1e5                  # s
MAX_STEPS = 1e11                 # RK4 steps of one run
OUTPUT_RATE_MAX = 1e9            # Hz
#: Lowest rate at which the compiled loop reports back (storage intervals longer than 1 ms are
#: merged from these), so that a divergence is located to within 1 ms at any storage rate.
MIN_INNER_RATE = 1000.0          # Hz


#: Environment variable that replaces :func:`compiler_flags` (space-separated compiler flags).
CFLAGS_ENV = "GEARCTL_SIM_CFLAGS"
#: Flags every simulation library is compiled with when nothing faster is known to work.
BASE_FLAGS = ("-O3",)


def _cpu_features() -> frozenset[str]:
    """Instruction-set flags of this CPU from /proc/cpuinfo (empty where that is not readable)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


@functools.lru_cache(maxsize=1)
def compiler_flags() -> tuple[str, ...]:
    """C compiler flags of the simulation's generated code (cached per process).

    ``-O3 -std=gnu89``: in C89 mode CasADi's generated ``casadi_fmin``/``casadi_fmax`` are the
    ternaries ``x<y ? x : y`` instead of calls into libm's ``fmin``/``fmax`` (the reference,
    the loads and the integrators' statistics use them every stage). On x86-64 CPUs that report
    SSE4.1 (Linux ``/proc/cpuinfo``; every x86-64 CPU since about 2008), ``-msse4.1`` makes
    ``floor`` (the periodic stiffness, every stage) one instruction instead of a libm call.
    Neither changes a result: both give the plain ``-O3`` numbers bit for bit
    (tests/sim/test_integrate_speed.py). ``-mfma`` would save about 10 % more per step but
    changes round-off, which the adaptive integrator's step sequence amplifies to ~1e-3 of the
    TE peak-to-peak: not used. Only flags this CPU has are used (and the flags are part of the
    compile-cache key), so a library never holds instructions its machine lacks.
    ``$GEARCTL_SIM_CFLAGS`` replaces the whole list; if the compiler rejects the flags,
    :func:`compile_casadi` falls back to ``-O3``.
    """
    env = os.environ.get(CFLAGS_ENV)
    if env is not None and env.strip():
        return tuple(env.split())
    flags = [*BASE_FLAGS, "-std=gnu89"]
    if platform.machine().lower() in ("x86_64", "amd64") and "sse4_1" in _cpu_features():
        flags.append("-msse4.1")
    return tuple(flags)


#: Measured cost of CasADi's virtual machine against the compiled loop, per RK4 step (CPU time
#: over the first 0.2-1 s of case 1, benchmarks/bench_sim.py on the 2-core development machine:
#: 10.8-20.4x, e.g. 4.15 vs 0.24 s for the first second on a quiet machine), and for the adaptive
#: integrator (fewer, costlier steps: 6.0-9.2x).
VM_SLOWDOWN = 15.0
VM_SLOWDOWN_AUTO = 8.0
_VM_WARNED = False


def compile_casadi(f: Any) -> Any:
    """JIT-compile a CasADi Function through the project's cached code generator.

    Without a C compiler it warns once (saying what it costs) and returns ``f``, which then runs
    in CasADi's virtual machine.
    """
    global _VM_WARNED
    try:
        from gearctl.symbolic.codegen import compile_function, find_compiler
    except ImportError:  # pragma: no cover - the symbolic package is part of gearctl
        return _jit_fallback(f)
    if find_compiler() is None:
        if not _VM_WARNED:
            _VM_WARNED = True
            warnings.warn(f"no C compiler found (install gcc, or set $GEARCTL_CC or $CC): the simulation "
                          f"runs in CasADi's virtual machine, about {VM_SLOWDOWN:g}x slower per RK4 "
                          f"step (a 20 s RK4 run at 1 us then takes minutes instead of seconds); the "
                          f"adaptive integrator ('--integrator auto') loses about {VM_SLOWDOWN_AUTO:g}x "
                          "and takes ~15x fewer steps, so it is the faster choice without a compiler "
                          "(benchmarks/bench_sim.py measures both)", RuntimeWarning, stacklevel=3)
        return f
    flags = compiler_flags()
    if flags != BASE_FLAGS:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            g = compile_function(f, flags=flags)
        if g is not f:
            for w in caught:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            return g
        # the compiler rejected the flags (compile_function fell back to the VM): plain -O3
    return compile_function(f, flags=BASE_FLAGS)


def _jit_fallback(f: Any) -> Any:
    """CasADi's own JIT (not cached on disk); VM with a warning if that fails too."""
    import casadi as ca

    ins = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    opts = {"jit": True, "compiler": "shell", "jit_cleanup": True,
            "jit_options": {"compiler": "gcc", "flags": ["-O3"], "verbose": False}}
    try:
        return ca.Function(f.name(), ins, f(*ins) if f.n_out() > 1 else [f(*ins)], opts)
    except Exception:
        warnings.warn("JIT compilation failed; running in CasADi's VM (slow)", RuntimeWarning,
                      stacklevel=3)
        return f


class _FastCall:
    """Call a CasADi Function through its zero-copy buffer (``casadi.Function.buffer``).

    Inputs and outputs live in NumPy arrays (a column-major n x m matrix is the transpose of a
    C-ordered m x n array), so a call costs no DM conversion: ~0.5 ms instead of ~20 ms for the
    adaptive integrator's 2000-attempt history. Returned arrays are views, overwritten by the next
    call (copy what you keep). Not safe to call from several threads at once (one buffer per
    wrapper; every :class:`ClosedLoop` gets its own wrappers in ``loop.compiled``).
    """

    def __init__(self, f: Any):
        self.f = f
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ValueError("sparse input")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError("sparse output")
        self.buf, self.trigger = f.buffer()
        self.ins = [np.zeros((f.size2_in(i), f.size1_in(i))) for i in range(f.n_in())]
        self.outs = [np.zeros((f.size2_out(i), f.size1_out(i))) for i in range(f.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a.reshape(-1)))

    def __call__(self, *args: Any) -> list[np.ndarray]:
        for a, v in zip(self.ins, args):
            v = np.asarray(v, dtype=float)
            a.T[...] = v.reshape(a.shape[1], -1) if v.ndim == 1 else v
        self.trigger()
        if self.buf.ret() != 0:
            raise SolverError(f"compiled function {self.f.name()} failed (return code {self.buf.ret()})")
        return [o.T for o in self.outs]


def _fast(f: Any) -> Any:
    """:class:`_FastCall` of ``f``, or ``f`` itself (returning NumPy arrays) if that fails."""
    try:
        return _FastCall(f)
    except Exception:  # pragma: no cover - older CasADi without Function.buffer
        def call(*args: Any) -> list[np.ndarray]:
            res = f(*args)
            return [np.asarray(r) for r in (res if isinstance(res, tuple) else (res,))]

        return call


#: Arrays shorter than this are evaluated in CasADi's VM; longer ones by a compiled map.
_MAP_CHUNK = 4096


def evaluate_mapped(loop: ClosedLoop, key: str, f: Any, args: list[np.ndarray], out_index: int) -> np.ndarray:
    """Evaluate output ``out_index`` of ``f`` column by column over ``args`` (each (n_i, m)).

    Short inputs use CasADi's VM (``f.map``); long ones one compiled ``f.map(_MAP_CHUNK)``,
    built once per loop (``loop.compiled``) and reused over padded chunks.
    """
    m = int(args[0].shape[1])
    if m == 0:
        return np.zeros((int(f.size1_out(out_index)), 0))
    if m < _MAP_CHUNK:
        res = f.map(m)(*args)
        res = res[out_index] if isinstance(res, tuple) else res
        return np.asarray(res)
    ck = ("map", key, _MAP_CHUNK)
    if ck not in loop.compiled:
        loop.compiled[ck] = _fast(compile_casadi(f.map(f"gearctl_{key}_map{_MAP_CHUNK}", "serial",
                                                       _MAP_CHUNK, [], [])))
    fm = loop.compiled[ck]
    n_out = int(f.size1_out(out_index))
    out = np.empty((n_out, m))
    for s in range(0, m, _MAP_CHUNK):
        e = min(m, s + _MAP_CHUNK)
        chunk = [a[:, s:e] for a in args]
        if e - s < _MAP_CHUNK:
            chunk = [np.pad(a, ((0, 0), (0, _MAP_CHUNK - (e - s))), mode="edge") for a in chunk]
        out[:, s:e] = fm(*chunk)[out_index][:, :e - s]
    return out


@dataclass
class IntegrationOutput:
    """Raw output of :func:`integrate` (stored states and full-rate statistics per interval).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Storage times [s] (t[0] = 0, t[-1] = the horizon reached).
    x : ndarray, shape (n_states, n)
        Closed-loop states at ``t``.
    extremes : ndarray, shape (2*N_EXTREMES, n-1)
        Full-rate minima (first rows) and maxima of :data:`EXTREME_NAMES` over each storage
        interval [t[i], t[i+1]].
    integrals : ndarray, shape (N_INTEGRALS, n-1)
        Full-rate integrals of :data:`INTEGRAL_NAMES` over each storage interval [unit * s].
    aux : ndarray, shape (2, n)
        States of the ripple filter at ``t`` (``ripple = e - aux[0] - 2 zeta aux[1]``) [rad/s].
    steps : int
        Integration steps taken (accepted steps for ``auto``).
    rejected : int
        Rejected step attempts (``auto`` only).
    wall_time : float
        Wall-clock time of the integration, compile time excluded [s].
    compile_time : float
        Time spent building/compiling the code [s] (near 0 when cached).
    interrupted : bool
        Always False (kept for old callers): Ctrl-C raises :class:`~gearctl.errors.Interrupted`.
    method : str
    dt : float
        RK4 step [s] (NaN for ``auto``).
    decimation : int
        Integration intervals merged into one stored interval by the memory bound (1 = none).
    """

    t: np.ndarray
    x: np.ndarray
    extremes: np.ndarray
    steps: int
    rejected: int
    wall_time: float
    compile_time: float
    interrupted: bool = False
    method: str = "rk4"
    dt: float = math.nan
    integrals: np.ndarray = field(default_factory=lambda: np.zeros((N_INTEGRALS, 0)))
    aux: np.ndarray = field(default_factory=lambda: np.zeros((N_AUX, 0)))
    decimation: int = 1
    pinion_teeth: int = 0

    def integral_dict(self) -> dict[str, np.ndarray]:
        """The per-interval integrals by name (:data:`INTEGRAL_NAMES`)."""
        return {name: self.integrals[i] for i, name in enumerate(INTEGRAL_NAMES)}

    def extreme_dict(self) -> dict[str, np.ndarray]:
        """The per-interval [min; max] of each of :data:`EXTREME_NAMES`, shape (2, n-1)."""
        return {name: np.vstack([self.extremes[i], self.extremes[N_EXTREMES + i]])
                for i, name in enumerate(EXTREME_NAMES)}

    def result_extras(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~gearctl.sim.result.SimulationResult` beyond the signals."""
        return {"integrals": self.integral_dict(), "ripple_states": self.aux,
                "integration": {"ripple_cutoff_Hz": RIPPLE_CUTOFF_HZ, "ripple_zeta": RIPPLE_ZETA,
                                "decimation": int(self.decimation),
                                "pinion_teeth": int(self.pinion_teeth),
                                "dense_points": list(DENSE_POINTS) if self.method == "auto" else []}}


# ------------------------------------------------------------------------------ shared pieces
def _stat_functions(loop: ClosedLoop) -> tuple[Any, Any]:
    """SX Functions of the augmented state xa = [x; ripple filter (2)].

    ``aug(t, xa) -> xa'`` and ``stat(t, xa) -> (xa', extremes signals (N_EXTREMES), integrands
    (N_INTEGRALS))``.
    """
    key = ("stat_functions",)
    if key in loop.compiled:
        return loop.compiled[key]
    import casadi as ca

    n = loop.n_states
    t = ca.SX.sym("t")
    xa = ca.SX.sym("xa", n + N_AUX)
    xdot, y = loop.rhs_outputs(t, xa[:n])
    row = {name: y[i] for i, name in enumerate(OUTPUT_NAMES)}
    e = row["gear_speed_error"]
    a, b = xa[n], xa[n + 1]
    w = 2.0 * math.pi * RIPPLE_CUTOFF_HZ
    r = e - a - 2.0 * RIPPLE_ZETA * b
    xa_dot = ca.vertcat(xdot, w * b, w * r)
    te, T1, F = row["te"], row["torque"], row["mesh_force"]
    ep, eg = row["pinion_tracking_error"], row["gear_tracking_error"]
    ext = ca.vertcat(te, row["omega2"], T1, F, e, ep, eg, r)
    integ = ca.vertcat(te, te**2, T1, T1**2, F, F**2, e, e**2, r, r**2, ep, eg)
    assert ext.shape[0] == N_EXTREMES and integ.shape[0] == N_INTEGRALS
    aug = ca.Function("gearctl_aug_rhs", [t, xa], [xa_dot], ["t", "xa"], ["xa_dot"])
    stat = ca.Function("gearctl_aug_stat", [t, xa], [xa_dot, ext, integ], ["t", "xa"],
                       ["xa_dot", "extremes", "integrands"])
    loop.compiled[key] = (aug, stat)
    return aug, stat


def _check_state(loop: ClosedLoop, t: np.ndarray, x: np.ndarray, max_te: float,
                 max_speed: float) -> int | None:
    """Index of the first bad sample (non-finite or exploding), or None."""
    idx = loop.plant.index
    ratio = loop.plant.pair.gear_ratio
    te = x[idx["theta2"]] - x[idx["theta1"]] / ratio
    bad = ~np.all(np.isfinite(x), axis=0)
    bad |= np.abs(te) > max_te
    bad |= (np.abs(x[idx["omega1"]]) > max_speed) | (np.abs(x[idx["omega2"]]) > max_speed)
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


def _divergence(t: float, max_te: float, max_speed: float, hint: str) -> DivergenceError:
    return DivergenceError(
        f"simulation diverged at t = {t:.6g} s (non-finite or exploding state: |TE| > {max_te:g} rad "
        f"or |speed| > {max_speed:g} rad/s); {hint}; if a smaller step diverges at the same time, "
        "the closed loop itself is unstable (docs/simulation.md shows such a case)", time=float(t))


class _Store:
    """Stored samples and per-interval statistics, halved beyond a budget (see module docstring).

    Raw intervals arrive in time order through :meth:`add`; with a decimation factor ``f`` every
    ``f`` raw intervals are merged into one stored interval (the last one may hold fewer).
    """

    def __init__(self, x0: np.ndarray, aux0: np.ndarray, budget: int, factor: int = 1):
        self.budget = int(budget)
        self.f = int(factor)
        self.t: list[np.ndarray] = [np.array([0.0])]
        self.x: list[np.ndarray] = [x0.reshape(-1, 1)]
        self.a: list[np.ndarray] = [aux0.reshape(-1, 1)]
        self.e: list[np.ndarray] = []
        self.s: list[np.ndarray] = []
        self.n = 0
        self.part: list[Any] | None = None  # [t, x, aux, lo, hi, S, count]

    def _emit(self, t: np.ndarray, x: np.ndarray, a: np.ndarray, e: np.ndarray, s: np.ndarray) -> None:
        self.t.append(t)
        self.x.append(x)
        self.a.append(a)
        self.e.append(e)
        self.s.append(s)
        self.n += t.size

    @staticmethod
    def _merge(part: list[Any] | None, t: np.ndarray, x: np.ndarray, a: np.ndarray, e: np.ndarray,
               s: np.ndarray) -> list[Any]:
        """Merge raw intervals (columns, in order) into the partial group ``part``."""
        ne = N_EXTREMES
        lo, hi, S = e[:ne].min(axis=1), e[ne:].max(axis=1), s.sum(axis=1)
        if part is not None:
            lo, hi, S = np.minimum(part[3], lo), np.maximum(part[4], hi), part[5] + S
        count = (part[6] if part is not None else 0) + t.size
        return [t[-1:].copy(), x[:, -1:].copy(), a[:, -1:].copy(), lo, hi, S, count]

    def _emit_part(self) -> None:
        p = self.part
        self._emit(p[0], p[1], p[2], np.concatenate([p[3], p[4]])[:, None], p[5][:, None])
        self.part = None

    def add(self, t: np.ndarray, x: np.ndarray, a: np.ndarray, e: np.ndarray, s: np.ndarray) -> None:
        """Append raw intervals ending at ``t`` (m,) with end states ``x``, ``a`` and stats ``e``, ``s``."""
        m = t.size
        if m == 0:
            return
        f = self.f
        i = 0
        if self.part is not None:
            take = min(f - self.part[6], m)
            self.part = self._merge(self.part, t[:take], x[:, :take], a[:, :take], e[:, :take],
                                    s[:, :take])
            i = take
            if self.part[6] == f:
                self._emit_part()
        g = (m - i) // f
        if g:
            sl = slice(i, i + g * f)
            if f == 1:
                self._emit(t[sl].copy(), x[:, sl].copy(), a[:, sl].copy(), e[:, sl].copy(),
                           s[:, sl].copy())
            else:
                ne = N_EXTREMES
                ends = slice(i + f - 1, i + g * f, f)
                lo = e[:ne, sl].reshape(ne, g, f).min(axis=2)
                hi = e[ne:, sl].reshape(ne, g, f).max(axis=2)
                S = s[:, sl].reshape(s.shape[0], g, f).sum(axis=2)
                self._emit(t[ends].copy(), x[:, ends].copy(), a[:, ends].copy(),
                           np.concatenate([lo, hi]), S)
            i += g * f
        if i < m:
            self.part = self._merge(None, t[i:], x[:, i:], a[:, i:], e[:, i:], s[:, i:])
        while self.n > self.budget:
            self._halve()

    def _halve(self) -> None:
        t = np.concatenate(self.t)
        x = np.concatenate(self.x, axis=1)
        a = np.concatenate(self.a, axis=1)
        e = np.concatenate(self.e, axis=1)
        s = np.concatenate(self.s, axis=1)
        n = e.shape[1]
        old_part = self.part
        if n % 2:
            # the last stored interval (f raw ones) becomes the head of the partial group
            head = [t[-1:], x[:, -1:], a[:, -1:], e[:N_EXTREMES, -1], e[N_EXTREMES:, -1], s[:, -1],
                    self.f]
            if old_part is not None:
                head = [old_part[0], old_part[1], old_part[2], np.minimum(head[3], old_part[3]),
                        np.maximum(head[4], old_part[4]), head[5] + old_part[5],
                        self.f + old_part[6]]
            self.part = head
            t, x, a, e, s = t[:-1], x[:, :-1], a[:, :-1], e[:, :-1], s[:, :-1]
            n -= 1
        elif old_part is not None:
            self.part = old_part
        ne = N_EXTREMES
        lo = np.minimum(e[:ne, 0::2], e[:ne, 1::2])
        hi = np.maximum(e[ne:, 0::2], e[ne:, 1::2])
        S = s[:, 0::2] + s[:, 1::2]
        self.t = [np.concatenate([t[:1], t[2::2]])]
        self.x = [np.concatenate([x[:, :1], x[:, 2::2]], axis=1)]
        self.a = [np.concatenate([a[:, :1], a[:, 2::2]], axis=1)]
        self.e = [np.concatenate([lo, hi])]
        self.s = [S]
        self.n = n // 2
        self.f *= 2

    def output(self, **kw: Any) -> IntegrationOutput:
        """The stored data (the partial group, if any, as a last shorter interval)."""
        saved = (list(self.t), list(self.x), list(self.a), list(self.e), list(self.s), self.n, self.part)
        if self.part is not None:
            self._emit_part()
        t = np.concatenate(self.t)
        x = np.concatenate(self.x, axis=1)
        a = np.concatenate(self.a, axis=1)
        e = np.concatenate(self.e, axis=1) if self.e else np.zeros((2 * N_EXTREMES, 0))
        s = np.concatenate(self.s, axis=1) if self.s else np.zeros((N_INTEGRALS, 0))
        self.t, self.x, self.a, self.e, self.s, self.n, self.part = saved
        return IntegrationOutput(t=t, x=x, extremes=e, integrals=s, aux=a, decimation=self.f, **kw)


# ------------------------------------------------------------------------------ RK4
def _running_min(lo: Any, y: Any) -> Any:
    """Element-wise min of SX vectors as a branch-free select (``if_else``): the same value as
    ``fmin`` (also for +-inf; a NaN ``y`` keeps ``lo``) but no call into libm per element."""
    import casadi as ca

    return ca.vertcat(*[ca.if_else(y[i] < lo[i], y[i], lo[i]) for i in range(lo.shape[0])])


def _running_max(hi: Any, y: Any) -> Any:
    """Element-wise max as a select (see :func:`_running_min`)."""
    import casadi as ca

    return ca.vertcat(*[ca.if_else(y[i] > hi[i], y[i], hi[i]) for i in range(hi.shape[0])])


def _rk4_interval_function(loop: ClosedLoop, n_sub: int) -> Any:
    """Function (tx, dt, k) -> (tx_end, [lo; hi], integrals) over ``n_sub`` RK4 steps of which
    the first ``k`` are taken (the others have zero length: the last, shorter interval)."""
    import casadi as ca

    aug, stat = _stat_functions(loop)
    na = loop.n_states + N_AUX
    ne, ni = N_EXTREMES, N_INTEGRALS
    acc = ca.SX.sym("acc", 1 + na + 2 * ne + ni + 1)
    dt = ca.SX.sym("dt")
    k_act = ca.SX.sym("k")
    t, x = acc[0], acc[1:1 + na]
    lo = acc[1 + na:1 + na + ne]
    hi = acc[1 + na + ne:1 + na + 2 * ne]
    S = acc[1 + na + 2 * ne:1 + na + 2 * ne + ni]
    c = acc[-1]
    h = ca.if_else(c < k_act - 0.5, dt, 0.0)
    k1, ye, yi = stat(t, x)
    k2 = aug(t + h / 2, x + h / 2 * k1)
    k3 = aug(t + h / 2, x + h / 2 * k2)
    k4 = aug(t + h, x + h * k3)
    x_new = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # cse: one evaluation of subexpressions built twice (e.g. the plant's and the law's stiffness)
    step = ca.Function("rk4_step", [acc, dt, k_act],
                       [ca.vertcat(t + h, x_new, _running_min(lo, ye), _running_max(hi, ye), S + h * yi,
                                  c + 1)], {"cse": True})
    folded = step.fold(n_sub)
    tx = ca.MX.sym("tx", 1 + na)
    dtm = ca.MX.sym("dt")
    km = ca.MX.sym("k")
    _, _, yi0 = stat(tx[0], tx[1:])
    init = ca.vertcat(tx, ca.DM.inf(ne), -ca.DM.inf(ne), ca.DM.zeros(ni), 0.0)
    out = folded(init, dtm, km)
    t1, x1 = out[0], out[1:1 + na]
    _, ye1, yi1 = stat(t1, x1)
    lo1 = ca.fmin(out[1 + na:1 + na + ne], ye1)
    hi1 = ca.fmax(out[1 + na + ne:1 + na + 2 * ne], ye1)
    h0 = ca.if_else(km > 0.5, dtm, 0.0)
    # trapezoid: sum h y_k over the steps, plus h/2 (y_end - y_0)
    S1 = out[1 + na + 2 * ne:1 + na + 2 * ne + ni] + h0 / 2 * (yi1 - yi0)
    return ca.Function("rk4_interval", [tx, dtm, km], [out[:1 + na], ca.vertcat(lo1, hi1), S1])


def rk4_chunk_casadi(loop: ClosedLoop, n_sub: int, n_out: int) -> Any:
    """The compiled CasADi Function of ``n_out`` storage intervals of ``n_sub`` RK4 steps each
    (cached on the loop): what :func:`_rk4_chunk_function` calls through its zero-copy buffers
    and what :mod:`gearctl.sim.batch` maps over scenarios -- one library for both."""
    import casadi as ca

    key = ("rk4-casadi", n_sub, n_out)
    if key in loop.compiled:
        return loop.compiled[key]
    interval = _rk4_interval_function(loop, n_sub)
    na = loop.n_states + N_AUX
    acc = interval.mapaccum("rk4_chunk_map", n_out, 1, {})
    tx = ca.MX.sym("tx", 1 + na)
    dt = ca.MX.sym("dt")
    ks = ca.MX.sym("k", 1, n_out)
    xs, ext, integ = acc(tx, ca.repmat(dt, 1, n_out), ks)
    chunk = ca.Function(f"gearctl_rk4s_chunk_{n_sub}x{n_out}", [tx, dt, ks], [xs, ext, integ],
                        ["tx", "dt", "k"], ["xs", "extremes", "integrals"])
    loop.compiled[key] = compile_casadi(chunk)
    return loop.compiled[key]


def _rk4_chunk_function(loop: ClosedLoop, n_sub: int, n_out: int) -> Any:
    key = ("rk4", n_sub, n_out)
    if key in loop.compiled:
        return loop.compiled[key]
    compiled = _fast(rk4_chunk_casadi(loop, n_sub, n_out))
    loop.compiled[key] = compiled
    return compiled


def _integrate_rk4(loop: ClosedLoop, t_end: float, dt: float, output_rate: float, chunk_steps: int,
                   max_te: float, max_speed: float, desc: str, max_samples: int,
                   rate_given: bool, store_factor: int = 1) -> IntegrationOutput:
    n_steps = max(1, round(t_end / dt))
    n_sub = max(1, min(n_steps, round(1.0 / (output_rate * dt))))
    if rate_given and n_sub < n_steps and abs(n_sub * dt * output_rate - 1.0) > 1e-6:
        warnings.warn(f"output interval {1 / output_rate:g} s is not a multiple of dt = {dt:g} s; "
                      f"using {n_sub} steps per output sample ({1 / (n_sub * dt):g} Hz)",
                      RuntimeWarning, stacklevel=3)
    n_int = math.ceil(n_steps / n_sub)
    n_out = max(1, min(n_int, round(chunk_steps / n_sub)))
    n_chunks = math.ceil(n_int / n_out)
    t0c = _time.perf_counter()
    chunk = _rk4_chunk_function(loop, n_sub, n_out)
    compile_time = _time.perf_counter() - t0c

    n = loop.n_states
    store = _Store(loop.x0, np.zeros(N_AUX), max_samples, store_factor)
    state = np.concatenate([[0.0], loop.x0, np.zeros(N_AUX)])
    done_steps = 0
    t_start = _time.perf_counter()

    def finish(**kw: Any) -> IntegrationOutput:
        return store.output(steps=done_steps, rejected=0, wall_time=_time.perf_counter() - t_start,
                            compile_time=compile_time, method="rk4", dt=dt,
                            pinion_teeth=int(loop.plant.pair.pinion.teeth), **kw)

    try:
        for c in progress(range(n_chunks), total=n_chunks, desc=desc):
            i0 = c * n_out
            ks = np.clip(n_steps - (i0 + np.arange(n_out)) * n_sub, 0, n_sub).astype(float)
            m = int(np.count_nonzero(ks))
            state[0] = i0 * n_sub * dt  # exact chunk start time (no drift over millions of steps)
            out_x, out_e, out_s = (a[:, :m] for a in chunk(state, dt, ks.reshape(1, -1)))
            ts = np.minimum((i0 + np.arange(1, m + 1)) * n_sub, n_steps) * dt
            if i0 + m == n_int and abs(ts[-1] - t_end) <= 1e-9 * t_end:
                ts[-1] = t_end  # the horizon as given (n_steps * dt differs by round-off)
            xs = out_x[1:1 + n]
            bad = _check_state(loop, ts, xs, max_te, max_speed)
            if bad is not None:
                store.add(ts[:bad], xs[:, :bad], out_x[1 + n:, :bad], out_e[:, :bad], out_s[:, :bad])
                done_steps = int(min((i0 + bad) * n_sub, n_steps))
                err = _divergence(ts[bad], max_te, max_speed, f"try a smaller step than dt = {dt:g} s "
                                  "or check the gains")
                err.partial = finish()
                raise err
            store.add(ts, xs, out_x[1 + n:], out_e, out_s)
            done_steps = int(min((i0 + m) * n_sub, n_steps))
            state = out_x[:, m - 1].copy()
    except KeyboardInterrupt as exc:
        if isinstance(exc, Interrupted):
            raise
        raise Interrupted(f"simulation interrupted at t = {done_steps * dt:.6g} s of {t_end:g} s",
                          partial=finish()) from None
    return finish()


# ------------------------------------------------------------------------------ auto (DOPRI5)
_DP_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_DP_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_DP_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_DP_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


def dopri_attempt(F: Any, t: Any, z: Any, f0: Any, h: Any, n_err: int,
                  F_last: Any = None) -> tuple[list, Any, Any, Any]:
    """One Dormand-Prince 5(4) attempt of step ``h`` from ``(t, z)`` (symbolic, CasADi).

    ``F(t, z) -> (dz/dt, y)`` is the right-hand side with an output ``y``; ``f0`` is ``dz/dt`` at
    ``(t, z)`` (FSAL). ``F_last`` (default ``F``) evaluates the seventh stage, the FSAL stage
    at ``t + h`` that the 5th-order solution does not use: a step that lands just past a jump in
    time evaluates its stages on the jump's left side and this one on its right, so the next step
    starts from the right-hand derivative. Returns the seven stage derivatives, ``y`` of the last
    stage, the 5th-order solution and the embedded error estimate of the first ``n_err``
    components (the quadrature states after them are not error-controlled). Shared by the
    continuous integrator and the sampled loop (:mod:`gearctl.drive.adaptive`).
    """
    ks = [f0]
    ye_end = None
    for i in range(1, 7):
        zi = z
        for j, a in enumerate(_DP_A[i]):
            if a != 0.0:
                zi = zi + h * a * ks[j]
        ki, ye = (F if i < 6 or F_last is None else F_last)(t + _DP_C[i] * h, zi)
        ks.append(ki)
        ye_end = ye
    z5 = z
    for b, k in zip(_DP_B, ks):
        if b != 0.0:
            z5 = z5 + h * b * k
    err_vec = 0.0
    for e, k in zip(_DP_E, ks):
        if e != 0.0:
            err_vec = err_vec + h * e * k[:n_err]
    return ks, ye_end, z5, err_vec


def pi_step_factors(err: Any, err_prev: Any) -> tuple[Any, Any, Any]:
    """Step-size factors after an accepted and after a rejected attempt: the PI controller of
    Hairer, Norsett & Wanner II.4, fac = 0.9 err^(-0.7/5) err_prev^(0.4/5) within [0.2, 5], and
    0.9 err^(-1/5) within [0.2, 1] (symbolic, CasADi); third, the error clipped at 1e-10 that an
    accepted attempt hands on as the next ``err_prev``."""
    import casadi as ca

    err_c = ca.fmax(err, 1e-10)
    fac = 0.9 * err_c ** (-0.7 / 5) * ca.fmax(err_prev, 1e-4) ** (0.4 / 5)
    fac = ca.fmin(5.0, ca.fmax(0.2, fac))
    fac_rej = ca.fmin(1.0, ca.fmax(0.2, 0.9 * err_c ** (-1 / 5)))
    return fac, fac_rej, err_c


def stiffness_event_cap(plant: Any, z: Any, h: Any) -> Any:
    """The step ``h`` capped so that it ends just past the next jump of the mesh stiffness in the
    pinion's direction of motion (``Plant.stiffness_breaks``, angles modulo the stiffness period;
    symbolic, CasADi). Both directions count: a pinion that runs backwards -- a weak speed loop
    under a rising load does, case 2 from rest -- crosses the jumps backwards, and a step that
    straddled them there collapsed the adaptive step size. Shared by the continuous integrator
    and the sampled loop (:mod:`gearctl.drive.adaptive`)."""
    import casadi as ca

    breaks = tuple(getattr(plant, "stiffness_breaks", ()) or ())
    P = float(getattr(plant, "stiffness_period", 0.0) or 0.0)
    if not breaks or P <= 0:
        return h
    th1 = z[plant.index["theta1"]]
    w1 = z[plant.index["omega1"]]
    fwd = bwd = None
    for b in breaks:
        d = b - th1
        d = d - P * ca.floor(d / P)                       # distance ahead, in [0, P)
        ahead = ca.if_else(d < 1e-12 * P, d + P, d)       # just crossed forwards: the next
        behind = P - d                                    # distance behind, in (0, P]
        behind = ca.if_else(behind < 1e-12 * P, behind + P, behind)
        fwd = ahead if fwd is None else ca.fmin(fwd, ahead)
        bwd = behind if bwd is None else ca.fmin(bwd, behind)
    speed = ca.fabs(w1)
    dist = ca.if_else(w1 > 0, fwd, bwd)
    h_event = ca.if_else(speed > 1e-6, dist / ca.fmax(speed, 1e-6) * (1 + 1e-9) + 1e-13, h)
    return ca.fmin(h, h_event)


#: Time breaks listed one by one (a reference's breakpoints, a non-uniform load table) up to this
#: many; beyond it a table's knots are not events (its steps are then error-controlled only).
MAX_LISTED_BREAKS = 64


def time_breaks(loop: ClosedLoop) -> tuple[tuple[float, ...], tuple[float, float, int] | None]:
    """The closed loop's known jumps in time: a listed tuple (the reference's breakpoints, a short
    load table's knots) and a uniform series ``(t0, spacing, n)`` of times ``t0 + k*spacing``,
    ``k = 1 .. n - 1`` (a held load's value changes, a uniform table's knots) or None."""
    listed: list[float] = []
    series = None
    load = _compiled_table_load(loop)
    if load is not None:
        tt = np.asarray(load.times, dtype=float)
        if load.kind == "held":
            series = (float(tt[0]), float(load.hold), int(tt.size))
        else:
            dts = np.diff(tt)
            if np.allclose(dts, dts[0], rtol=1e-9, atol=0.0):
                series = (float(tt[0]), float(dts[0]), int(tt.size))
                listed.append(float(tt[0]))
            elif tt.size <= MAX_LISTED_BREAKS:
                listed.extend(float(x) for x in tt)
    prof = getattr(loop.reference, "profile", None)
    knots = tuple(float(x) for x in getattr(prof, "times", ()) or ())
    if 0 < len(knots) <= MAX_LISTED_BREAKS:
        listed.extend(knots)
    listed = sorted({x for x in listed if x > 0.0})
    return tuple(listed), series


def _compiled_table_load(loop: ClosedLoop) -> Any:
    """The loop's load when it is a held or tabulated load of two or more samples compiled into
    the graph (a runtime load mean is a constant or a sinusoid, no table), else None."""
    if loop.runtime is not None and getattr(loop.runtime, "load_mean", None):
        return None
    load = loop.load
    return load if load.kind in ("held", "table") and len(load.values) > 1 else None


def held_load_jumps(loop: ClosedLoop) -> bool:
    """Whether the right-hand side jumps at :func:`time_breaks` often enough to integrate each
    side separately: a held (zero-order-hold) load compiled into the loop. A table's knots and
    the default reference's breakpoints are kinks (the right-hand side is continuous there; the
    gear law's jerk feed-forward jumps at the reference's three breakpoints, once each per run)."""
    load = _compiled_table_load(loop)
    return load is not None and load.kind == "held"


def next_time_break(loop: ClosedLoop, t: Any) -> Any:
    """The first of :func:`time_breaks` later than ``t`` by more than a relative 1e-12 (symbolic,
    CasADi), or a time beyond any horizon when none is left; None when the loop has none."""
    import casadi as ca

    listed, series = time_breaks(loop)
    if not listed and series is None:
        return None
    far = 1e30
    out = None
    eps = 1e-12 * ca.fmax(1.0, ca.fabs(t))
    for b in listed:
        cand = ca.if_else(b - t > eps, b, far)
        out = cand if out is None else ca.fmin(out, cand)
    if series is not None:
        t0, dt, n = series
        k = ca.fmax(ca.floor((t + eps - t0) / dt) + 1, 1.0)
        cand = ca.if_else(k <= n - 1, t0 + k * dt, far)
        out = cand if out is None else ca.fmin(out, cand)
    return out


def _hermite(t0, t1, x0, x1, f0, f1, tq):
    """Cubic Hermite interpolation of each state column between (t0, x0, f0) and (t1, x1, f1)."""
    h = t1 - t0
    s = (tq - t0) / h
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * x0 + h10 * h * f0 + h01 * x1 + h11 * h * f1


def _dopri_attempts_function(loop: ClosedLoop, n_attempts: int) -> Any:
    """Function (s, opts) -> (s_end, history) making ``n_attempts`` DOPRI5 attempts.

    The integrated state is z = [x; ripple filter (2); quadratures (N_INTEGRALS)];
    s = [t; z; h; err_prev; accepted_flag; f(t, z)] (the last stage of an accepted step is the
    first of the next: "first same as last", 6 evaluations per attempt);
    opts = [t_end, rtol, h_max, scale...]; history rows per attempt:
    [t; z; f(t, z); accepted; extremes at the step end; extremes at each dense point].
    """
    import casadi as ca

    _, stat = _stat_functions(loop)
    n = loop.n_states
    na = n + N_AUX
    nz = na + N_INTEGRALS
    s = ca.SX.sym("s", 1 + nz + 3 + nz)
    scale = ca.SX.sym("scale", na)  # absolute error scale per (non-quadrature) state
    t_end = ca.SX.sym("t_end")
    rtol = ca.SX.sym("rtol")
    h_max = ca.SX.sym("h_max")
    t, z, h, err_prev = s[0], s[1:1 + nz], s[1 + nz], s[2 + nz]
    h_prop = h  # the step the controller proposed (before the end/event caps)
    f0 = s[4 + nz:]
    h = ca.fmin(h, ca.fmax(t_end - t, 0.0))
    h = stiffness_event_cap(loop.plant, z, h)
    t_next = next_time_break(loop, t)
    sides = t_next is not None and held_load_jumps(loop)
    if t_next is not None:
        # land just past the next break in time (a held load's step, a reference breakpoint, a
        # table's knot); where the right-hand side jumps there (a held load), stages 2-6 see the
        # left side and the FSAL stage the right side (dopri_attempt's F_last). Only there: the
        # clamped time costs a second evaluation of the reference at c = 1 (the FSAL stage's time
        # differs from stage 6's), 4-5 % of the integration (20 s, case 1, best of three:
        # pinion law, energy plant 2.32 vs 2.42 s CPU; gear law, FE plant 2.97 vs 3.09 s)
        eps = 1e-12 * ca.fmax(1.0, ca.fabs(t_next))
        h = ca.fmin(h, t_next + eps - t)
        t_left = t_next - eps

    def F(tt: Any, zz: Any) -> tuple[Any, Any]:
        xa_dot, ye, yi = stat(ca.fmin(tt, t_left) if sides else tt, zz[:na])
        return ca.vertcat(xa_dot, yi), ye

    def F_last(tt: Any, zz: Any) -> tuple[Any, Any]:
        xa_dot, ye, yi = stat(tt, zz[:na])
        return ca.vertcat(xa_dot, yi), ye

    ks, ye_end, z5, err_vec = dopri_attempt(F, t, z, f0, h, na, F_last if sides else None)
    tol = rtol * scale
    err = ca.sqrt(ca.sumsqr(err_vec / tol) / na)
    ok = err <= 1.0
    fac, fac_rej, err_c = pi_step_factors(err, err_prev)
    h_next = ca.if_else(ok, ca.fmax(h_prop, h) * fac, h * fac_rej)
    h_next = ca.fmax(ca.fmin(h_next, h_max), 1e-14)
    # dense output inside the step (cubic Hermite of the state) for the extremes
    dense = []
    for th in DENSE_POINTS:
        za = _hermite(0.0, 1.0, z[:na], z5[:na], f0[:na] * h, ks[6][:na] * h, th)
        dense.append(stat(t + th * h, za)[1])
    done = h <= 0.0
    t_new = ca.if_else(ok, t + h, t)
    z_new = ca.if_else(ok, z5, z)
    f_new = ca.if_else(ok, ks[6], ks[0])
    err_new = ca.if_else(ok, err_c, err_prev)
    acc_flag = ca.if_else(ok, ca.if_else(done, 0.0, 1.0), 0.0)
    s_new = ca.vertcat(t_new, z_new, ca.if_else(done, h_max, h_next), err_new, acc_flag, f_new)
    hist = ca.vertcat(t_new, z_new, f_new, acc_flag, ye_end, *dense)
    opts = ca.vertcat(t_end, rtol, h_max, scale)
    step = ca.Function("dopri_attempt", [s, opts], [s_new, hist], {"cse": True})
    many = step.mapaccum("dopri_attempts", n_attempts, 1, {})
    sm = ca.MX.sym("s", s.shape[0])
    om = ca.MX.sym("opts", opts.shape[0])
    s_end, h_all = many(sm, ca.repmat(om, 1, n_attempts))
    return ca.Function(f"gearctl_dopri_stats_{n_attempts}", [sm, om], [s_end, h_all], ["s", "opts"],
                       ["s_end", "history"])


class _AutoBinner:
    """Turns batches of accepted DOPRI steps into storage samples and per-interval statistics.

    The storage grid is ``t_i = i / output_rate`` for ``t_i < t_end``, then ``t_end``. Samples for
    the extremes (step ends and dense points) are binned by time; an interval is complete when
    the integration has passed its end; its states come from cubic Hermite interpolation of the
    accepted points (NumPy, vectorised), its integrals from differences of the quadrature states.
    """

    def __init__(self, loop: ClosedLoop, t_end: float, output_rate: float, store: _Store,
                 z0: np.ndarray, f0: np.ndarray, ye0: np.ndarray):
        self.loop = loop
        self.na = loop.n_states + N_AUX
        self.h_out = 1.0 / output_rate
        self.n_int = max(1, math.ceil(t_end / self.h_out - 1e-9))
        self.t_end = t_end
        self.store = store
        self.last = (0.0, z0.copy(), f0.copy())   # last accepted point
        self.next_grid = 1                         # index of the next grid point to emit
        self.z_grid = z0.copy()                    # state at the last emitted grid point
        self.open_lo = ye0.copy()                  # statistics of interval next_grid - 1
        self.open_hi = ye0.copy()

    def grid(self, i: np.ndarray) -> np.ndarray:
        return np.where(i >= self.n_int, self.t_end, i * self.h_out)

    def index(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.floor(t / self.h_out + 1e-9).astype(np.int64), 0, self.n_int - 1)

    def add(self, ta: np.ndarray, za: np.ndarray, fa: np.ndarray, ye: np.ndarray,
            dense: list[np.ndarray], final: bool) -> None:
        """Accepted points ``ta`` (m,), states ``za``, derivatives ``fa``, extremes signals at the
        step ends ``ye`` and at the dense points; ``final``: the run ends at ``ta[-1]``."""
        if ta.size == 0:
            return
        tp, zp, fp = self.last
        t_prev = np.concatenate([[tp], ta[:-1]])
        # samples in time order: the dense points of each step, then its end
        ts = np.stack([t_prev + th * (ta - t_prev) for th in DENSE_POINTS] + [ta], axis=1).ravel()
        ys = np.stack([*dense, ye], axis=2).reshape(N_EXTREMES, -1)
        i_lo = self.next_grid - 1
        t_last = float(ta[-1])
        j = self.n_int if final else min(self.n_int - 1, math.floor(t_last / self.h_out + 1e-9))
        i_hi = int(self.index(np.array([t_last]))[0])
        L = max(i_hi, j - 1) - i_lo + 1
        lo = np.full((L, N_EXTREMES), np.inf)
        hi = np.full((L, N_EXTREMES), -np.inf)
        lo[0], hi[0] = self.open_lo, self.open_hi
        b = self.index(ts) - i_lo  # non-decreasing: reduce over runs of equal bins
        starts = np.concatenate([[0], np.flatnonzero(np.diff(b)) + 1])
        ub = b[starts]
        lo[ub] = np.minimum(lo[ub], np.minimum.reduceat(ys, starts, axis=1).T)
        hi[ub] = np.maximum(hi[ub], np.maximum.reduceat(ys, starts, axis=1).T)
        self.last = (t_last, za[:, -1].copy(), fa[:, -1].copy())
        if j < self.next_grid:
            self.open_lo, self.open_hi = lo[0], hi[0]
            return
        ig = np.arange(self.next_grid, j + 1)
        tq = np.minimum(self.grid(ig), t_last)
        Tall = np.concatenate([[tp], ta])
        Zall = np.concatenate([zp[:, None], za], axis=1)
        Fall = np.concatenate([fp[:, None], fa], axis=1)
        k = np.clip(np.searchsorted(Tall, tq, side="right") - 1, 0, Tall.size - 2)
        zq = _hermite(Tall[k], Tall[k + 1], Zall[:, k], Zall[:, k + 1], Fall[:, k], Fall[:, k + 1], tq)
        exact = tq >= Tall[k + 1]
        zq[:, exact] = Zall[:, k[exact] + 1]
        nf = ig.size  # intervals completed: next_grid-1 .. j-1
        zs = np.concatenate([self.z_grid[:, None], zq], axis=1)
        S = np.diff(zs[self.na:], axis=1)
        ext = np.concatenate([lo[:nf].T, hi[:nf].T])
        empty = ~np.isfinite(ext[0])
        if np.any(empty):
            ext[:, empty] = self._from_ends(np.concatenate([[self.grid(np.array([ig[0] - 1]))[0]],
                                                            tq])[:-1][empty], tq[empty],
                                            zs[:, :-1][:, empty], zq[:, empty])
        n = self.loop.n_states
        self.store.add(tq, zq[:n], zq[n:self.na], ext, S)
        self.z_grid = zq[:, -1].copy()
        self.next_grid = j + 1
        if nf < L:
            self.open_lo, self.open_hi = lo[nf], hi[nf]
        else:
            self.open_lo = np.full(N_EXTREMES, np.inf)
            self.open_hi = np.full(N_EXTREMES, -np.inf)

    def _from_ends(self, t0: np.ndarray, t1: np.ndarray, z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
        """Extremes of intervals holding no step point (storage finer than the steps): from
        their two end points, both on the dense output of one step."""
        _, stat = _stat_functions(self.loop)
        m = t0.size
        y0 = np.asarray(stat.map(m)(t0.reshape(1, -1), z0[:self.na])[1])
        y1 = np.asarray(stat.map(m)(t1.reshape(1, -1), z1[:self.na])[1])
        return np.concatenate([np.minimum(y0, y1), np.maximum(y0, y1)])


def _integrate_auto(loop: ClosedLoop, t_end: float, rtol: float, output_rate: float,
                    max_te: float, max_speed: float, desc: str, max_samples: int,
                    store_factor: int = 1, n_attempts: int = 2000,
                    h_max: float = 1e-4) -> IntegrationOutput:
    key = ("dopri_stats", n_attempts)
    t0c = _time.perf_counter()
    if key not in loop.compiled:
        loop.compiled[key] = _fast(compile_casadi(_dopri_attempts_function(loop, n_attempts)))
    fn = loop.compiled[key]
    compile_time = _time.perf_counter() - t0c
    n = loop.n_states
    na = n + N_AUX
    nz = na + N_INTEGRALS
    scale = _state_scales(loop)
    opts = np.concatenate([[t_end, rtol, h_max], scale])
    _, stat = _stat_functions(loop)
    z0 = np.concatenate([loop.x0, np.zeros(N_AUX + N_INTEGRALS)])
    xa_dot0, ye0, yi0 = (np.asarray(v).ravel() for v in stat(0.0, z0[:na]))
    f0 = np.concatenate([xa_dot0, yi0])
    s = np.concatenate([[0.0], z0, [1e-6, 1e-4, 0.0], f0])
    store = _Store(loop.x0, np.zeros(N_AUX), max_samples, store_factor)
    binner = _AutoBinner(loop, t_end, output_rate, store, z0, f0, ye0)
    steps = rejected = 0
    t_start = _time.perf_counter()
    err: DivergenceError | None = None
    n_est = max(1, int(t_end / 2e-5 / n_attempts))
    bar = progress(iter(int, 1), total=n_est, desc=desc)
    ne = N_EXTREMES
    r_f = 1 + nz      # first row of f in the history
    r_acc = 1 + 2 * nz
    r_ye = r_acc + 1

    def finish() -> IntegrationOutput:
        return store.output(steps=steps, rejected=rejected, wall_time=_time.perf_counter() - t_start,
                            compile_time=compile_time, method="auto", dt=math.nan,
                            pinion_teeth=int(loop.plant.pair.pinion.teeth))

    try:
        for _ in bar:
            t_before = float(s[0])
            s_end, hist = fn(s, opts)
            acc = hist[r_acc] > 0.5
            steps += int(acc.sum())
            rejected += int(np.count_nonzero(~acc & (hist[0] < t_end)))
            s = s_end[:, -1].copy()
            final = bool(s[0] >= t_end * (1 - 1e-15))
            if acc.any():
                ta, za, fa = hist[0, acc], hist[1:1 + nz, acc], hist[r_f:r_f + nz, acc]
                ye = hist[r_ye:r_ye + ne, acc]
                dense = [hist[r_ye + ne * (q + 1):r_ye + ne * (q + 2), acc]
                         for q in range(len(DENSE_POINTS))]
                bad = _check_state(loop, ta, za[:n], max_te, max_speed)
                if bad is not None:
                    err = _divergence(ta[bad], max_te, max_speed, f"try a tighter rtol than {rtol:g}")
                    binner.add(ta[:bad], za[:, :bad], fa[:, :bad], ye[:, :bad],
                               [d[:, :bad] for d in dense], False)
                    break
                binner.add(ta, za, fa, ye, dense, final)
            if not np.all(np.isfinite(s)):
                err = _divergence(binner.last[0], max_te, max_speed, f"try a tighter rtol than {rtol:g}")
                break
            if final:
                break
            if float(s[0]) - t_before < n_attempts * 1e-13:
                raise SolverError(f"the adaptive integrator stalled at t = {s[0]:.6g} s (steps below "
                                  f"1e-13 s); rtol = {rtol:g} cannot be met there: use a looser "
                                  f"'rtol' (>= {RTOL_RANGE[0]:g}) or --integrator rk4")
    except KeyboardInterrupt as exc:
        if isinstance(exc, Interrupted):
            raise
        raise Interrupted(f"simulation interrupted at t = {binner.last[0]:.6g} s of {t_end:g} s",
                          partial=finish()) from None
    finally:
        close = getattr(bar, "close", None)
        if close is not None:
            close()
    if err is not None:
        err.partial = finish()
        raise err
    return finish()


def _state_scales(loop: ClosedLoop) -> np.ndarray:
    """Absolute error scale of each state: angles/speeds of the run, deflection-sized for TE.

    The error test is absolute per state with these scales times rtol; angles are scaled by the
    static mesh deflection angle so that the transmission error (a difference of two large
    angles) is resolved, speeds (and the ripple filter's states, which are speed errors) by that
    angle times the mesh natural frequency.
    """
    pair = loop.plant.pair
    k_guess = 1e9 * pair.pinion.face_width  # ~ N/m (order of magnitude of a steel spur mesh)
    te_static = max(abs(loop.load.nominal), 1.0) / (pair.gear.base_radius**2 * k_guess)
    m1 = pair.pinion.polar_moment_of_inertia / pair.pinion.base_radius**2
    m2 = pair.gear.polar_moment_of_inertia / pair.gear.base_radius**2
    omega_n = math.sqrt(k_guess * (1 / m1 + 1 / m2))
    scale = np.full(loop.n_states + N_AUX, te_static)
    idx = loop.plant.index
    for name in ("omega1", "omega2"):
        scale[idx[name]] = te_static * omega_n
    if loop.n_states > loop.plant.n_states:
        scale[loop.plant.n_states:loop.n_states] = max(abs(loop.load.nominal), 1.0)
    scale[loop.n_states:] = te_static * omega_n
    return scale


# ------------------------------------------------------------------------------ public entry
def _top_speed(loop: ClosedLoop, t_end: float) -> float:
    """Highest |pinion reference speed| over [0, t_end] [rad/s]."""
    ts = np.linspace(0.0, t_end, 2001)
    knots = np.asarray(getattr(loop.reference.profile, "times", ()), dtype=float)
    ts = np.concatenate([ts, knots[(knots >= 0) & (knots <= t_end)]])
    return float(np.max(np.abs(loop.reference.pinion(ts, 1))))


def _whole_second_factor(rate: float, least: int) -> int:
    """The smallest merge factor >= ``least`` that keeps every whole second a storage time
    (a divisor of ``rate`` when that is a whole number of Hz; else ``least``), so that point
    values (TE at 1, 10, 15 s) and the steady window's start stay on the grid."""
    r = round(rate)
    if abs(rate - r) > 1e-9 * rate or r < 1:
        return least
    for d in range(least, min(r, 2 * least, least + 100_000) + 1):
        if r % d == 0:
            return d
    return least


def integrate(
    loop: ClosedLoop,
    t_end: float | None = None,
    method: str | None = None,
    dt: float | None = None,
    output_rate: float | None = None,
    rtol: float | None = None,
    chunk_steps: int = 10_000,
    max_te: float = 0.1,
    max_speed: float = 1e5,
    desc: str = "simulate",
    max_samples: int = DEFAULT_MAX_SAMPLES,
) -> IntegrationOutput:
    """Integrate ``loop`` from its initial state over ``[0, t_end]``.

    Parameters
    ----------
    loop : ClosedLoop
        The assembled closed loop.
    t_end : float, optional
        Horizon [s], in (0, 1e5] (default :data:`gearctl.defaults.T_END`).
    method : str, optional
        'rk4' (fixed step ``dt``) or 'auto' (compiled adaptive Dormand-Prince 5(4), ``rtol``)
        (default :data:`gearctl.defaults.METHOD`).
    dt : float, optional
        RK4 step [s], in [1e-9, t_end] (default :data:`gearctl.defaults.DT`, the thesis' 1e-6 s).
        The horizon is the whole number of steps nearest to ``t_end``.
    output_rate : float, optional
        Rate of the stored samples [Hz], in (0, 1e9]; for 'rk4' the interval is rounded to whole
        steps (at most one per step). Default: :func:`gearctl.defaults.default_output_rate` of
        the pinion's teeth, the top reference speed and the horizon (>= 100 intervals). The
        metrics do not depend on it.
    rtol : float, optional
        Tolerance of 'auto' relative to the per-state scales (static-deflection angle for angles)
        [-], in [1e-10, 1e-2] (default :data:`gearctl.defaults.RTOL`).
    chunk_steps : int
        Steps per compiled call for 'rk4' (memory/Python-overhead trade-off), in [1, 1e7].
    max_te, max_speed : float
        Divergence thresholds on |TE| [rad] and on pinion/gear speed [rad/s].
    max_samples : int
        Stored intervals kept before the storage is halved (memory bound), >= 16.

    Returns
    -------
    IntegrationOutput

    Raises
    ------
    InputError
        A setting outside its range (the message names it, its value, the range and the unit).
    DivergenceError
        With ``.time`` and ``.partial`` (the output up to the divergence).
    Interrupted
        On Ctrl-C, with ``.partial`` (the output up to the interrupt).
    """
    from gearctl import defaults

    method = defaults.METHOD if method is None else method
    check_in("method", method, INTEGRATORS)
    t_end = check_range("t_end", defaults.T_END if t_end is None else t_end, 0.0, T_END_MAX, "s",
                        low_inclusive=False)
    max_te = check_positive("max_te", max_te, "rad")
    max_speed = check_positive("max_speed", max_speed, "rad/s")
    max_samples = check_int("max_samples", max_samples, 16)
    chunk_steps = check_int("chunk_steps", chunk_steps, 1, 10_000_000)
    if method == "rk4":
        dt = check_range("dt", defaults.DT if dt is None else dt, DT_RANGE[0], min(t_end, DT_RANGE[1]),
                         "s")
        if t_end / dt > MAX_STEPS:
            raise InputError(f"'t_end' / 'dt' must be <= {MAX_STEPS:g} steps (got {t_end:g} s / "
                             f"{dt:g} s = {t_end / dt:.3g} steps)")
    else:
        rtol = check_range("rtol", defaults.RTOL if rtol is None else rtol, *RTOL_RANGE)
    rate_given = output_rate is not None
    if output_rate is None:
        output_rate = defaults.default_output_rate(loop.plant.pair.pinion.teeth, _top_speed(loop, t_end),
                                                  t_end)
    output_rate = check_range("output_rate", output_rate, 0.0, OUTPUT_RATE_MAX, "Hz",
                              low_inclusive=False)
    if method == "rk4":
        output_rate = min(output_rate, 1.0 / dt)
    # the compiled loop always reports at >= MIN_INNER_RATE (divergence is located to within
    # 1 ms whatever the storage rate); every `factor` inner intervals make one stored interval
    inner = output_rate if output_rate >= MIN_INNER_RATE else MIN_INNER_RATE
    if method == "rk4":
        inner = min(inner, 1.0 / dt)
    factor = max(1, round(inner / output_rate))
    n_stored = t_end * inner / factor
    if n_stored > max_samples:
        # memory bound: merge more intervals from the start, so about max_samples are kept (the
        # statistics are full rate whatever the storage rate); _Store halves as a safety net
        factor = _whole_second_factor(inner, math.ceil(t_end * inner / max_samples))
        if rate_given:
            warnings.warn(f"storing {n_stored:.3g} samples would exceed max_samples = {max_samples:,}: "
                          f"storage rate lowered from {output_rate:g} Hz to {inner / factor:g} Hz "
                          "(metrics are computed at the full integration rate and do not change)",
                          RuntimeWarning, stacklevel=2)
    if method == "rk4":
        warn_rate = rate_given and factor == 1 and inner == output_rate
        return _integrate_rk4(loop, t_end, dt, inner, chunk_steps, max_te, max_speed, desc,
                              max_samples, warn_rate, factor)
    return _integrate_auto(loop, t_end, rtol, inner, max_te, max_speed, desc, max_samples, factor)
