"""The speed measures of the compiled integrators change no number (issue 17).

* the per-step running min/max are branch-free selects, not libm ``fmin``/``fmax`` calls: the
  same values, also for +-inf and NaN;
* the simulation code is compiled with ``-O3 -std=gnu89`` (+ ``-msse4.1`` where the CPU has it):
  a closed loop with a piecewise (floor-reduced, if_else-selected) stiffness gives the plain
  ``-O3`` numbers bit for bit, for both integrators;
* flags come only from what the CPU reports, can be replaced by ``$GEARCTL_SIM_CFLAGS``, and flags
  the compiler rejects fall back to ``-O3`` (compiled code, not the slow VM).
"""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

import gearctl.sim.integrate as integ


@pytest.fixture
def fresh_flags(monkeypatch):
    """compiler_flags() re-read under the test's environment (and again afterwards)."""
    integ.compiler_flags.cache_clear()
    yield monkeypatch
    integ.compiler_flags.cache_clear()


def test_running_min_and_max_equal_fmin_and_fmax_including_inf_and_nan():
    lo, hi, y = ca.SX.sym("lo", 6), ca.SX.sym("hi", 6), ca.SX.sym("y", 6)
    f = ca.Function("f", [lo, hi, y], [integ._running_min(lo, y), integ._running_max(hi, y)])
    lo_v = np.array([np.inf, 1.0, -2.0, 3.0, 5.0, np.inf])
    hi_v = np.array([-np.inf, 1.0, -2.0, 3.0, 5.0, -np.inf])
    y_v = np.array([0.5, 2.0, -3.0, 3.0, np.nan, -np.inf])
    mn, mx = (np.asarray(v).ravel() for v in f(lo_v, hi_v, y_v))
    np.testing.assert_array_equal(mn, np.fmin(lo_v, y_v))
    np.testing.assert_array_equal(mx, np.fmax(hi_v, y_v))


def test_flags_are_only_what_the_cpu_reports(fresh_flags):
    fresh_flags.delenv(integ.CFLAGS_ENV, raising=False)
    fresh_flags.setattr(integ.platform, "machine", lambda: "x86_64")
    fresh_flags.setattr(integ, "_cpu_features", lambda: frozenset({"sse2", "sse4_1"}))
    assert integ.compiler_flags() == ("-O3", "-std=gnu89", "-msse4.1")
    integ.compiler_flags.cache_clear()
    fresh_flags.setattr(integ, "_cpu_features", lambda: frozenset({"sse2"}))
    assert integ.compiler_flags() == ("-O3", "-std=gnu89")
    integ.compiler_flags.cache_clear()
    fresh_flags.setattr(integ.platform, "machine", lambda: "arm64")
    fresh_flags.setattr(integ, "_cpu_features", lambda: frozenset({"sse4_1"}))
    assert integ.compiler_flags() == ("-O3", "-std=gnu89")
    integ.compiler_flags.cache_clear()
    fresh_flags.setenv(integ.CFLAGS_ENV, "-O2  -g")
    assert integ.compiler_flags() == ("-O2", "-g")


def test_flags_the_compiler_rejects_fall_back_to_plain_O3_compiled_code(fresh_flags):
    from gearctl.symbolic.codegen import find_compiler

    if find_compiler() is None:
        pytest.skip("needs a C compiler")
    fresh_flags.setenv(integ.CFLAGS_ENV, "-O3 -fno-such-gearctl-flag")
    x = ca.SX.sym("x", 2)
    f = ca.Function("gearctl_test_flag_fallback", [x], [ca.fmin(x[0], x[1]) * ca.floor(x[0] + 0.5)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "virtual machine" warning
        g = integ.compile_casadi(f)
    assert g is not f and g.class_name() == "External"
    assert float(g([2.4, 3.0])) == pytest.approx(2.4 * 2.0)  # fmin(2.4, 3) * floor(2.9)


def _square_wave_loop():
    """A small closed loop with what the flags touch: a floor-reduced, if_else-selected stiffness
    (single/double contact as a square wave), the reference's fmax, the statistics' selects."""
    import sys
    from pathlib import Path

    from gearctl.catalog import default_pair
    from gearctl.sim.closed_loop import build_closed_loop
    from gearctl.sim.loads import constant_load
    from gearctl.sim.reference import Reference, default_profile

    sys.path.insert(0, str(Path(__file__).parent))
    from _hand_models import damping_for, hand_pinion_law, hand_plant

    pair = default_pair()
    P = pair.mesh_period

    def k(th):
        phase = th - P * ca.floor(th / P)
        return ca.if_else(phase < 0.6 * P, 2.4e8, 1.6e8)

    c = damping_for(pair, 2e8)
    return build_closed_loop(hand_plant(pair, k, c), hand_pinion_law(pair, k, c),
                             Reference(default_profile(), pair.gear_ratio), constant_load(20.0),
                             x0=[0.0, 0.0, 100.0, 100.0 / pair.gear_ratio])  # crosses ~15 jumps in 20 ms


@pytest.mark.parametrize("method", ["rk4", "auto"])
def test_the_fast_flags_give_the_plain_O3_numbers_bit_for_bit(fresh_flags, method):
    loop = _square_wave_loop()
    outs = {}
    for flags in ("-O3", None):
        integ.compiler_flags.cache_clear()
        if flags is None:
            fresh_flags.delenv(integ.CFLAGS_ENV, raising=False)
        else:
            fresh_flags.setenv(integ.CFLAGS_ENV, flags)
        loop.compiled.clear()
        outs[flags] = integ.integrate(loop, t_end=0.02, method=method, dt=1e-6, output_rate=5e3,
                                      chunk_steps=1000)
    base, fast = outs["-O3"], outs[None]
    assert base.steps == fast.steps > 0 and base.rejected == fast.rejected
    from gearctl.catalog import default_pair

    assert base.x[0, -1] > 5 * default_pair().mesh_period  # more than 10 stiffness jumps crossed
    for name in ("t", "x", "extremes", "integrals", "aux"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(base, name), err_msg=name)
