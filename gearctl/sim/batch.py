"""Many scenarios of one structure integrated in one compiled call per chunk (RK4).

Scenarios whose closed loops share their structure (:mod:`gearctl.sim.shared`: they differ in
gains, dampings, controller stiffness scale or load level only) have the same compiled RK4 chunk
function; :func:`integrate_batch` maps that one library over the scenarios,
``chunk.map(n, "thread", threads)``, the per-scenario numbers being the columns of the state
input, so one call advances every scenario by one chunk (about 10,000 steps) on ``threads``
threads. Each column runs the very code of the per-scenario path
(:func:`gearctl.sim.integrate.integrate`), so the results are identical to it
(tests/sim/test_batch.py).

Divergence is detected per scenario after every call (a non-finite or exploding state, the
same test as the per-scenario path): that scenario's output stops there and it is reported as
a :class:`~gearctl.errors.DivergenceError` with its partial output, while its batch-mates run
on -- a failing scenario never sinks the others. Ctrl-C interrupts the whole batch: a batch is
finished or not (:class:`~gearctl.errors.Interrupted`, no partial results), so a caller that keeps
finished work keeps whole batches.

When it pays: the batch saves the per-process start-up, graph building and library loading of
a process pool, and runs its threads inside one compiled call; it does not make a step cheaper.
``benchmarks/bench_sweep.py`` measures it beside serial, processes and Dask (docs/running.md).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from typing import Any

import numpy as np

from gearctl._progress import progress
from gearctl._validate import check_int, check_positive, check_range
from gearctl.errors import DivergenceError, InputError, Interrupted

__all__ = ["integrate_batch", "simulate_batch"]


def _same_structure(loops: Sequence[Any]) -> None:
    first = loops[0]
    for lp in loops[1:]:
        if lp.rhs is not first.rhs or lp.n_states != first.n_states:
            raise InputError("integrate_batch: every loop must share one structure (build them with "
                             "gearctl.sim.shared.build_shared_loop; they may differ only in their "
                             "runtime numbers)")


def _batched_chunk(loop: Any, n_sub: int, n_out: int, n: int, threads: int) -> Any:
    """The compiled per-scenario chunk of ``loop`` mapped over ``n`` scenarios (cached on the loop)."""
    from gearctl.sim.integrate import rk4_chunk_casadi

    key = ("batch", n_sub, n_out, n, threads)
    if key in loop.compiled:
        return loop.compiled[key]
    chunk = rk4_chunk_casadi(loop, n_sub, n_out)  # the per-scenario path's own library
    mapped = chunk.map(n, "thread", threads) if n > 1 else chunk
    loop.compiled[key] = mapped
    return mapped


def integrate_batch(loops: Sequence[Any], t_end: float, dt: float, output_rate: float | None = None,
                    chunk_steps: int = 10_000, max_te: float = 0.1, max_speed: float = 1e5,
                    threads: int = 2, desc: str = "batch") -> list[Any]:
    """Integrate ``loops`` (one structure) with RK4 over ``[0, t_end]`` in one compiled call per chunk.

    Parameters
    ----------
    loops : sequence of ClosedLoop
        Loops of one structure (:func:`gearctl.sim.shared.build_shared_loop`), >= 1.
    t_end : float
        Horizon [s], in (0, 1e5].
    dt : float
        RK4 step [s], in [1e-9, min(t_end, 1e-3)].
    output_rate : float, optional
        Storage rate [Hz], >= 1 kHz, at most 1/dt (default: the per-scenario default of the first
        loop); rounded to whole steps as :func:`gearctl.sim.integrate.integrate` does.
    chunk_steps : int
        Steps per compiled call, in [1, 1e7].
    max_te, max_speed : float
        Divergence thresholds on |TE| [rad] and on the pinion/gear speed [rad/s].
    threads : int
        Threads of the mapped call, in [1, 64].

    Returns
    -------
    list
        Per loop, in order: an :class:`~gearctl.sim.integrate.IntegrationOutput`, or the
        :class:`~gearctl.errors.DivergenceError` of that scenario (``.time``, ``.partial``).

    Raises
    ------
    Interrupted
        On Ctrl-C (the whole batch; no partial results).
    """
    from gearctl import defaults
    from gearctl.sim.integrate import (
        DT_RANGE,
        MIN_INNER_RATE,
        N_AUX,
        T_END_MAX,
        _check_state,
        _divergence,
        _fast,
        _Store,
        _top_speed,
    )

    loops = list(loops)
    if not loops:
        raise InputError("'loops' must hold at least one closed loop")
    _same_structure(loops)
    t_end = check_range("t_end", t_end, 0.0, T_END_MAX, "s", low_inclusive=False)
    dt = check_range("dt", dt, DT_RANGE[0], min(t_end, 1e-3), "s")
    chunk_steps = check_int("chunk_steps", chunk_steps, 1, 10_000_000)
    threads = check_int("threads", threads, 1, 64)
    max_te = check_positive("max_te", max_te, "rad")
    max_speed = check_positive("max_speed", max_speed, "rad/s")
    if output_rate is None:
        output_rate = defaults.default_output_rate(loops[0].plant.pair.pinion.teeth,
                                                  _top_speed(loops[0], t_end), t_end)
    output_rate = min(check_range("output_rate", output_rate, MIN_INNER_RATE, 1e9, "Hz"), 1.0 / dt)
    n_steps = max(1, round(t_end / dt))
    n_sub = max(1, min(n_steps, round(1.0 / (output_rate * dt))))
    n_int = math.ceil(n_steps / n_sub)
    n_out = max(1, min(n_int, round(chunk_steps / n_sub)))
    n_chunks = math.ceil(n_int / n_out)
    m_all = len(loops)
    t0c = _time.perf_counter()
    call = _fast(_batched_chunk(loops[0], n_sub, n_out, m_all, threads))
    compile_time = _time.perf_counter() - t0c

    n = loops[0].n_states
    stores = [_Store(lp.x0, np.zeros(N_AUX), 10**9) for lp in loops]
    state = np.vstack([np.zeros((1, m_all)), np.column_stack([lp.x0 for lp in loops]),
                       np.zeros((N_AUX, m_all))])
    done_steps = np.zeros(m_all, dtype=np.int64)
    failed: dict[int, DivergenceError] = {}
    dts = np.full((1, m_all), dt)
    t_start = _time.perf_counter()

    def finish(j: int) -> Any:
        return stores[j].output(steps=int(done_steps[j]), rejected=0,
                                wall_time=_time.perf_counter() - t_start, compile_time=compile_time,
                                method="rk4", dt=dt, pinion_teeth=int(loops[j].plant.pair.pinion.teeth))

    try:
        for c in progress(range(n_chunks), total=n_chunks, desc=desc):
            i0 = c * n_out
            ks = np.clip(n_steps - (i0 + np.arange(n_out)) * n_sub, 0, n_sub).astype(float)
            m = int(np.count_nonzero(ks))
            state[0] = i0 * n_sub * dt
            out_x, out_e, out_s = call(state, dts, np.tile(ks, m_all).reshape(1, -1))
            ts = np.minimum((i0 + np.arange(1, m + 1)) * n_sub, n_steps) * dt
            if i0 + m == n_int and abs(ts[-1] - t_end) <= 1e-9 * t_end:
                ts[-1] = t_end
            for j in range(m_all):
                if j in failed:
                    continue
                cols = slice(j * n_out, j * n_out + m)
                xj, ej, sj = out_x[:, cols], out_e[:, cols], out_s[:, cols]
                xs = xj[1:1 + n]
                bad = _check_state(loops[j], ts, xs, max_te, max_speed)
                if bad is not None:
                    stores[j].add(ts[:bad], xs[:, :bad], xj[1 + n:, :bad], ej[:, :bad], sj[:, :bad])
                    done_steps[j] = int(min((i0 + bad) * n_sub, n_steps))
                    err = _divergence(ts[bad], max_te, max_speed,
                                      f"try a smaller step than dt = {dt:g} s or check the gains")
                    err.partial = finish(j)
                    failed[j] = err
                    continue
                stores[j].add(ts, xs, xj[1 + n:], ej, sj)
                done_steps[j] = int(min((i0 + m) * n_sub, n_steps))
            # next chunk: every live column from its end state; a diverged one is frozen at its
            # initial state (its columns are computed and ignored)
            nxt = out_x[:, [j * n_out + m - 1 for j in range(m_all)]].copy()
            for j in failed:
                nxt[:, j] = np.concatenate([[nxt[0, j]], loops[j].x0, np.zeros(N_AUX)])
            state = nxt
            if len(failed) == m_all:
                break
    except KeyboardInterrupt as exc:
        if isinstance(exc, Interrupted):
            raise
        raise Interrupted(f"batch of {m_all} scenarios interrupted at t = {float(state[0, 0]):.6g} s "
                          f"of {t_end:g} s (a batch is finished or not: nothing of it is kept)") from None
    return [failed[j] if j in failed else finish(j) for j in range(m_all)]


def simulate_batch(configs: Sequence[Any], threads: int = 2, desc: str = "batch") -> list[Any]:
    """Simulate scenarios (:class:`~gearctl.sim.cases.SimulationConfig`, RK4) in batches of one
    structure; return per config a SimulationResult or its DivergenceError (``.partial`` a
    SimulationResult up to the divergence).

    Configs are grouped by structure (:func:`gearctl.sim.shared.structure_key`) and by their
    integrator settings (``dt``, ``t_end``, ``output_rate``); each group is one
    :func:`integrate_batch`. A config the shared loops do not support runs on its own through
    :func:`gearctl.sim.cases.simulate`.
    """
    from gearctl.sim.cases import result_from_output, simulate
    from gearctl.sim.shared import build_shared_loop, shared_unsupported, structure_key

    configs = list(configs)
    out: list[Any] = [None] * len(configs)
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, cfg in enumerate(configs):
        if cfg.method != "rk4" or shared_unsupported(cfg) is not None:
            try:
                out[i] = simulate(cfg)
            except DivergenceError as exc:
                out[i] = exc
            continue
        groups.setdefault((structure_key(cfg), cfg.dt, cfg.t_end, cfg.output_rate), []).append(i)
    for (_, dt, t_end, rate), idx in groups.items():
        loops = [build_shared_loop(configs[i]) for i in idx]
        res = integrate_batch(loops, t_end, dt, rate, threads=threads, desc=desc)
        for i, loop, r in zip(idx, loops, res):
            if isinstance(r, DivergenceError):
                if r.partial is not None and r.partial.t.size > 1:
                    r.partial = result_from_output(loop, r.partial, configs[i])
                out[i] = r
            else:
                out[i] = result_from_output(loop, r, configs[i])
    return out
