"""The sampled-data loop with the adaptive integrator: sample instants are events.

Between two sample instants the drive holds its command (ZOH), so the plant (with the ripple
filter and the current loop) is a smooth ODE on each segment ``[t_k, t_k + Ts]`` -- up to the
stiffness jumps of the mesh, which are events too. Each segment is integrated by the
Dormand-Prince 5(4) pair of :mod:`gearctl.sim.integrate` (same tableau, same PI step-size
controller, same per-state error scales, same event capping at the predicted crossing of the
next stiffness jump), with the segment end as a hard event: no step straddles a sample instant,
and the derivative is re-evaluated at each segment start (the held torque jumps there).

It is compiled like the RK4 path: one CasADi ``mapaccum`` over the samples of a chunk, and inside
each sample a ``fold`` of a fixed budget of step *attempts* (an attempt after the segment end is
a no-op). When a segment needs more attempts than the budget, the chunk is recomputed with twice
the budget (a new compiled function, reported in ``info['attempts_per_sample']``), so the result
never depends on the budget. The step size and the last error carry over from segment to segment.

Full-rate statistics are kept per sample (one stored interval per sample): extremes over every
accepted step end and the dense (cubic Hermite) points :data:`gearctl.sim.integrate.DENSE_POINTS`
of every step, integrals as quadrature states of the DOPRI5 scheme (excluded from the error test).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["DEFAULT_ATTEMPTS_STEP_S", "dopri_chunk_function", "error_scales", "initial_attempts"]

#: The attempt budget per sample starts at ceil(Ts / this) + 8 (a typical accepted step on the
#: default FE plant at rtol 1e-6 is ~10-20 us; attempts after the segment end are skipped by the
#: compiled code, and the budget doubles when a segment needs more).
DEFAULT_ATTEMPTS_STEP_S = 2e-6


def initial_attempts(sample_time: float) -> int:
    """The first attempt budget per sample for ``sample_time`` [s] (see the module docstring)."""
    return int(min(512, math.ceil(sample_time / DEFAULT_ATTEMPTS_STEP_S) + 8))


def error_scales(sl: Any) -> np.ndarray:
    """Absolute error scale of each continuous state of the sampled loop (times rtol).

    The plant's and the ripple filter's scales are those of the continuous adaptive integrator
    (``gearctl.sim.integrate._state_scales``); the current loop's torque is scaled by the static
    input torque (at least 1 N*m).
    """
    from gearctl.sim.integrate import _state_scales

    loop = sl.loop
    full = _state_scales(loop)
    n_p, n_l = loop.plant.n_states, loop.n_states
    parts = [full[:n_p], full[n_l:n_l + 2]]
    if sl.n_cont > n_p + 2:
        pair = loop.plant.pair
        t_in = abs(float(loop.load.nominal)) * pair.pinion.base_radius / pair.gear.base_radius
        parts.append([max(t_in, 1.0)])
    return np.concatenate(parts)


def _attempt_function(sl: Any, rhs: Any, n_ext: int, n_int: int) -> Any:
    """One DOPRI5 attempt on a segment: (s, p) -> s_next.

    s = [t; z (n_c + n_int); h; err_prev; f(t, z); lo (n_ext); hi (n_ext); accepted; rejected],
    p = [u (held command); t_seg_end; rtol; h_max].
    """
    import casadi as ca

    from gearctl.sim.integrate import (
        DENSE_POINTS,
        _hermite,
        dopri_attempt,
        pi_step_factors,
        stiffness_event_cap,
    )

    n_c = sl.n_cont
    nz = n_c + n_int
    s = ca.SX.sym("s", 1 + nz + 2 + nz + 2 * n_ext + 2)
    p = ca.SX.sym("p", 4)
    u, t_seg, rtol, h_max = p[0], p[1], p[2], p[3]
    t, z, h, err_prev = s[0], s[1:1 + nz], s[1 + nz], s[2 + nz]
    f0 = s[3 + nz:3 + 2 * nz]
    o = 3 + 2 * nz
    lo, hi = s[o:o + n_ext], s[o + n_ext:o + 2 * n_ext]
    n_ok, n_bad = s[o + 2 * n_ext], s[o + 2 * n_ext + 1]
    Ts = sl.options.sample_time
    rem = t_seg - t
    done = rem <= 1e-9 * Ts
    h_prop = h
    h = ca.if_else(done, 0.0, ca.fmin(h, rem))
    h = stiffness_event_cap(sl.loop.plant, z, h)  # the same event capping as gearctl.sim.integrate

    def F(tt: Any, zz: Any) -> tuple[Any, Any]:
        xd, ye, yi = rhs(tt, zz[:n_c], u)
        return ca.vertcat(xd, yi), ye

    ks, ye_end, z5, err_vec = dopri_attempt(F, t, z, f0, h, n_c)
    scale = ca.DM(error_scales(sl))
    err = ca.sqrt(ca.sumsqr(err_vec / (rtol * scale)) / n_c)
    ok = ca.logic_or(err <= 1.0, done)
    fac, fac_rej, err_c = pi_step_factors(err, err_prev)
    h_next = ca.if_else(ok, ca.fmax(h_prop, h) * fac, h * fac_rej)
    h_next = ca.if_else(done, h_prop, ca.fmax(ca.fmin(h_next, h_max), 1e-14))
    lo_new, hi_new = ca.fmin(lo, ye_end), ca.fmax(hi, ye_end)
    for th in DENSE_POINTS:
        za = _hermite(0.0, 1.0, z[:n_c], z5[:n_c], f0[:n_c] * h, ks[6][:n_c] * h, th)
        _, yd, _ = rhs(t + th * h, za, u)
        lo_new, hi_new = ca.fmin(lo_new, yd), ca.fmax(hi_new, yd)
    acc = ca.logic_and(ok, ca.logic_not(done))
    s_new = ca.vertcat(
        ca.if_else(acc, t + h, t), ca.if_else(acc, z5, z), h_next,
        ca.if_else(acc, err_c, err_prev), ca.if_else(acc, ks[6], f0),
        ca.if_else(acc, lo_new, lo), ca.if_else(acc, hi_new, hi),
        n_ok + ca.if_else(acc, 1.0, 0.0), n_bad + ca.if_else(ok, 0.0, 1.0))
    return ca.Function("drive_dopri_attempt", [s, p], [s_new])


def _skipping_attempt(sl: Any, attempt: Any) -> Any:
    """The attempt behind a switch: once the segment is done, the compiled code skips it (a
    conditional Function evaluates only the chosen branch), so a generous budget costs little."""
    import casadi as ca

    s = ca.MX.sym("s", attempt.size1_in(0))
    p = ca.MX.sym("p", attempt.size1_in(1))
    noop = ca.Function("drive_dopri_done", [s, p], [s])
    switch = ca.Function.conditional("drive_dopri_switch", [attempt], noop)
    done = p[1] - s[0] <= 1e-9 * sl.options.sample_time
    return ca.Function("drive_dopri_maybe", [s, p], [switch(done, s, p)])


def _segment_function(sl: Any, n_att: int, rtol: float, h_max: float) -> Any:
    """(acc, noise) -> (acc_next, stored (n_p+3, 1), stats (2 n_ext + n_int, 1), law, extra (3,)).

    acc = [t_k; continuous states; controller state; h; err_prev]; extra = [segment finished,
    accepted steps, rejected steps].
    """
    import casadi as ca

    from gearctl.drive import sampled as S

    n_ext, n_int = S.N_EXT, S.N_INT
    loop = sl.loop
    n_p, n_c = loop.plant.n_states, sl.n_cont
    nz = n_c + n_int
    Ts = sl.options.sample_time
    rhs = S._continuous_rhs(sl)
    attempt = _skipping_attempt(sl, _attempt_function(sl, rhs, n_ext, n_int)).fold(n_att)
    instant = S._instant_function(sl)
    n_acc = sl.n_acc
    accm = ca.MX.sym("acc", n_acc + 2)
    nm = ca.MX.sym("noise", 2)
    u_c, d_n, u_r, meas_m = instant(accm[:n_acc], nm)
    tk = accm[0]
    xc = accm[1:1 + n_c]
    xd0, ye0, yi0 = rhs(tk, xc, u_c)
    s0 = ca.vertcat(tk, xc, ca.DM.zeros(n_int), accm[n_acc], accm[n_acc + 1], xd0, yi0, ye0, ye0,
                    0.0, 0.0)
    p = ca.vertcat(u_c, tk + Ts, rtol, h_max)
    s_end = attempt(s0, ca.repmat(p, 1, n_att))
    t_end = s_end[0]
    z_end = s_end[1:1 + nz]
    o = 3 + 2 * nz
    finished = t_end >= tk + Ts - 1e-9 * Ts
    acc_next = ca.vertcat(tk + Ts, z_end[:n_c], d_n, s_end[1 + nz], s_end[2 + nz])
    stored = ca.vertcat(z_end[:n_p + S.N_AUX], ye0[2])
    stats = ca.vertcat(s_end[o:o + 2 * n_ext], z_end[n_c:])
    nd = len(S.DISCRETE_STATES)
    law_rec = ca.vertcat(u_r, u_c, meas_m)
    if sl.n_obs:
        law_rec = ca.vertcat(law_rec, d_n[nd + sl.n_z:nd + sl.n_z + sl.n_x_obs])
    extra = ca.vertcat(finished, s_end[o + 2 * n_ext], s_end[o + 2 * n_ext + 1])
    return ca.Function("drive_segment", [accm, nm], [acc_next, stored, stats, law_rec, extra])


def dopri_chunk_function(sl: Any, n_samples: int, n_att: int, rtol: float, h_max: float) -> Any:
    """The compiled chunk (acc, noise (2, n)) -> (acc_end, stored, extremes, law, extra) of
    ``n_samples`` adaptive segments with ``n_att`` attempts each (cached on the loop)."""
    import casadi as ca

    from gearctl.sim.integrate import compile_casadi

    o = sl.options
    key = ("sampled_auto", n_att, rtol, h_max, n_samples, tuple(sorted(o.summary().items())))
    cache = sl.loop.compiled
    if key in cache:
        return cache[key]
    seg = _segment_function(sl, n_att, rtol, h_max)
    many = seg.mapaccum("drive_segments", n_samples, 1, {})
    acc = ca.MX.sym("acc", sl.n_acc + 2)
    noise = ca.MX.sym("noise", 2, n_samples)
    accs, stored, ext, law, extra = many(acc, noise)
    chunk = ca.Function(f"gearctl_drive_auto_{n_att}x{n_samples}_d{o.delay}", [acc, noise],
                        [accs[:, -1], stored, ext, law, extra],
                        ["acc", "noise"], ["acc_end", "stored", "extremes", "law", "extra"])
    compiled = compile_casadi(chunk)
    cache[key] = compiled
    return compiled
