"""The compiled integrators against independent references (hand-written equations, SciPy)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gearctl.sim.integrate as integ
from gearctl.catalog import default_pair
from gearctl.errors import DivergenceError, InputError, Interrupted
from gearctl.sim.closed_loop import EXTREME_NAMES, INTEGRAL_NAMES, N_EXTREMES, build_closed_loop
from gearctl.sim.integrate import integrate
from gearctl.sim.loads import constant_load
from gearctl.sim.reference import Reference, default_profile

sys.path.insert(0, str(Path(__file__).parent))
from _hand_models import damping_for, hand_pinion_law, hand_plant

PAIR = default_pair()
K0, K1 = 2.0e8, 4.0e7
P = PAIR.mesh_period
R1, R2 = PAIR.pinion.base_radius, PAIR.gear.base_radius
J1, J2 = PAIR.pinion.polar_moment_of_inertia, PAIR.gear.polar_moment_of_inertia
C = damping_for(PAIR, K0)
PROFILE = default_profile()


def k_casadi(th):
    return K0 + K1 * ca.cos(2 * math.pi * th / P)


def k_numpy(th):
    return K0 + K1 * np.cos(2 * math.pi * th / P)


def numpy_rhs(t, x, T2=20.0, gains=(4.0, 40.0)):
    """Thesis Eqs. 5.60-5.61 with the collocated law (5.86 + 5.95), written in plain numpy."""
    th1, th2, w1, w2 = x
    F = k_numpy(th1) * (R1 * th1 - R2 * th2) + C * (R1 * w1 - R2 * w2)
    yd, dyd, ddyd = (PROFILE.evaluate(t, k) for k in range(3))
    u = J1 * (ddyd + gains[1] * (dyd - w1) + gains[0] * (yd - th1)) + R1 * F
    return np.array([w1, w2, (u - R1 * F) / J1, (R2 * F - T2) / J2])


@pytest.fixture(scope="module")
def hand_loop():
    plant = hand_plant(PAIR, k_casadi, C)
    ctrl = hand_pinion_law(PAIR, k_casadi, C)
    return build_closed_loop(plant, ctrl, Reference(PROFILE, PAIR.gear_ratio), constant_load(20.0))


def test_rk4_matches_scipy_reference(hand_loop):
    # from rest with zero deflection: the load excites the mesh mode (~3.3 kHz) hard
    out = integrate(hand_loop, method="rk4", t_end=0.02, dt=1e-6, output_rate=1e4)
    ref = solve_ivp(numpy_rhs, (0, 0.02), np.zeros(4), method="DOP853", rtol=1e-12, atol=1e-16,
                    t_eval=out.t)
    te_ref = ref.y[1] - ref.y[0] / PAIR.gear_ratio
    te = out.x[1] - out.x[0] / PAIR.gear_ratio
    assert np.max(np.abs(te - te_ref)) < 1e-6 * np.max(np.abs(te_ref))
    np.testing.assert_allclose(out.x[3], ref.y[3], rtol=0, atol=1e-7 * np.max(np.abs(ref.y[3])))
    assert out.steps == 20000


def test_rk4_converges_with_fourth_order(hand_loop):
    finals = []
    for dt in (8e-6, 4e-6, 2e-6):
        out = integrate(hand_loop, method="rk4", t_end=0.01, dt=dt, output_rate=12500.0)
        finals.append(out.x[:, -1])
    te = [f[1] - f[0] / PAIR.gear_ratio for f in finals]
    w2 = [f[3] for f in finals]
    for q in (te, w2):
        ratio = (q[0] - q[1]) / (q[1] - q[2])
        assert 14.0 < ratio < 18.0, ratio


def test_full_rate_extremes_bracket_the_samples(hand_loop):
    out = integrate(hand_loop, method="rk4", t_end=0.01, dt=1e-6, output_rate=1e4)
    te = out.x[1] - out.x[0] / PAIR.gear_ratio
    lo, hi = out.extremes[0], out.extremes[N_EXTREMES]
    assert np.all(lo <= te[:-1] + 1e-18) and np.all(hi >= te[:-1] - 1e-18)
    # the intervals resolve the mesh oscillation: the extremes spread wider than the samples
    assert np.max(hi - lo) > 0.1 * np.ptp(te)
    # decimation does not change the trajectory
    fine = integrate(hand_loop, method="rk4", t_end=0.01, dt=1e-6, output_rate=1e5)
    np.testing.assert_allclose(fine.x[:, ::10], out.x, rtol=1e-12, atol=1e-14)


def test_auto_integrator_matches_rk4(hand_loop):
    rk = integrate(hand_loop, method="rk4", t_end=0.05, dt=1e-6, output_rate=1e4)
    au = integrate(hand_loop, t_end=0.05, method="auto", rtol=1e-6, output_rate=1e4)
    te_rk = rk.x[1] - rk.x[0] / 2
    te_au = au.x[1] - au.x[0] / 2
    assert au.t.size == rk.t.size
    assert np.max(np.abs(te_rk - te_au)) < 1e-3 * np.ptp(te_rk)
    assert au.steps < rk.steps / 5


def test_divergence_is_reported_with_time_and_partial_result(hand_loop):
    # the law pins the pinion, leaving the gear on the mesh spring: omega = rb2 sqrt(k/J2) ~ 9.2e3
    # rad/s, and omega dt ~ 3.7 > 2.83 is outside RK4's stability interval on the imaginary axis
    with pytest.raises(DivergenceError, match=r"diverged at t = [0-9.e-]+ s") as info:
        integrate(hand_loop, method="rk4", t_end=0.5, dt=4e-4)
    err = info.value
    assert 0 < err.time < 0.5
    assert err.partial is not None and err.partial.t[-1] < err.time
    assert np.all(np.isfinite(err.partial.x))
    # a low storage rate neither moves the divergence nor hides it (located within 1 ms)
    with pytest.raises(DivergenceError) as slow:
        integrate(hand_loop, method="rk4", t_end=0.5, dt=4e-4, output_rate=0.5)
    assert abs(slow.value.time - err.time) <= 1e-3


def test_ctrl_c_raises_interrupted_with_the_partial_output(hand_loop, monkeypatch):
    def interrupted_progress(iterable, total=None, desc=""):
        for i, item in enumerate(iterable):
            if i == 2:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(integ, "progress", interrupted_progress)
    for method in ("rk4", "auto"):
        with pytest.raises(Interrupted) as info:
            integrate(hand_loop, t_end=0.05 if method == "rk4" else 2.0, method=method, dt=1e-6,
                      output_rate=1e4, chunk_steps=5000)
        part = info.value.partial
        assert isinstance(info.value, KeyboardInterrupt)
        assert 0 < part.t[-1] < (0.05 if method == "rk4" else 2.0)
        assert part.extremes.shape[1] == part.integrals.shape[1] == part.t.size - 1
        if method == "rk4":
            assert part.t[-1] == pytest.approx(0.01)
            assert part.steps == 10000


# ------------------------------------------------------------------ full-rate statistics
def test_rk4_trapezoid_integrals_agree_with_the_dopri_quadratures(hand_loop):
    """Two independent quadratures of the same integrands: RK4 + trapezoid per step and the
    DOPRI5 quadrature states (5th order), over 10 ms of a strongly excited mesh."""
    rk = integrate(hand_loop, method="rk4", t_end=0.01, dt=5e-7, output_rate=2e3)
    au = integrate(hand_loop, t_end=0.01, method="auto", rtol=1e-8, output_rate=2e3)
    assert rk.integrals.shape == au.integrals.shape == (len(INTEGRAL_NAMES), 20)
    for i, name in enumerate(INTEGRAL_NAMES):
        a, b = rk.integrals[i].sum(), au.integrals[i].sum()
        scale = np.abs(rk.integrals[i]).sum()
        assert abs(a - b) <= 2e-6 * scale + 1e-18, (name, a, b)  # pinion error: ~1e-20 here
    # and the extremes of the two (every RK4 step vs step ends + dense points)
    for i, name in enumerate(EXTREME_NAMES):
        if name == "pinion_tracking_error":
            continue  # the law pins the pinion: round-off (~1e-17 rad) in both
        lo_r, hi_r = rk.extremes[i].min(), rk.extremes[N_EXTREMES + i].max()
        lo_a, hi_a = au.extremes[i].min(), au.extremes[N_EXTREMES + i].max()
        span = max(hi_r - lo_r, 1e-30)
        assert abs(lo_r - lo_a) < 2e-3 * span and abs(hi_r - hi_a) < 2e-3 * span, name


def test_ripple_filter_matches_an_independent_high_pass(hand_loop):
    """The ripple is the speed error through s^2/(s^2 + sqrt(2) w s + w^2), w = 2 pi 100 rad/s:
    filter the stored (every step) speed error with SciPy and compare."""
    from scipy import signal

    out = integrate(hand_loop, method="rk4", t_end=0.03, dt=1e-6, output_rate=1e6)
    y = hand_loop.outputs(out.t, out.x)
    e = y[11]  # gear_speed_error
    w = 2 * math.pi * integ.RIPPLE_CUTOFF_HZ
    hp = signal.lti([1.0, 0.0, 0.0], [1.0, 2 * integ.RIPPLE_ZETA * w, w**2])
    _, r_ref, _ = signal.lsim(hp, e, out.t)
    r = e - out.aux[0] - 2 * integ.RIPPLE_ZETA * out.aux[1]
    assert np.max(np.abs(r - r_ref)) < 1e-3 * np.max(np.abs(r_ref))
    # and the full-rate extremes of the ripple bracket it
    ir = EXTREME_NAMES.index("ripple")
    assert np.all(out.extremes[ir] <= r[:-1] + 1e-12)
    assert np.all(out.extremes[N_EXTREMES + ir] >= r[:-1] - 1e-12)


@pytest.mark.parametrize("method", ["rk4", "auto"])
def test_storage_halving_keeps_the_statistics_exact(hand_loop, method):
    """The safety net of the memory bound: beyond the budget the storage is halved and the
    statistics of merged intervals combined (min of minima, max of maxima, sums)."""
    full = integrate(hand_loop, t_end=0.02, method=method, dt=1e-6, output_rate=1e5)
    if method == "rk4":
        small = integ._integrate_rk4(hand_loop, 0.02, 1e-6, 1e5, 10_000, 0.1, 1e5, "", 300, True)
    else:
        small = integ._integrate_auto(hand_loop, 0.02, 1e-6, 1e5, 0.1, 1e5, "", 300)
    assert full.decimation == 1 and small.decimation == 8
    assert small.t.size - 1 <= 300 and small.t[-1] == full.t[-1]
    np.testing.assert_array_equal(small.t, full.t[::8])
    np.testing.assert_array_equal(small.x, full.x[:, ::8])
    scale = np.abs(full.integrals).sum(axis=1)
    assert np.all(np.abs(small.integrals.sum(axis=1) - full.integrals.sum(axis=1)) <= 1e-12 * scale)
    lo8 = full.extremes[:N_EXTREMES].reshape(N_EXTREMES, -1, 8).min(axis=2)
    hi8 = full.extremes[N_EXTREMES:].reshape(N_EXTREMES, -1, 8).max(axis=2)
    np.testing.assert_array_equal(small.extremes, np.vstack([lo8, hi8]))


def test_memory_is_bounded_in_the_horizon():
    """Peak memory (tracemalloc: NumPy's arrays) of a 60 s run within 1.3x of a 20 s run
    (coarse step, small budget, so the test is quick); without the bound it would be ~3x."""
    import tracemalloc
    import warnings

    from gearctl.sim.cases import build_loop, result_from_output, scenario

    loop = build_loop(scenario(case=1, controller="baseline", t_end=60.0))  # stable at 100 us

    def peak(t_end, budget):
        tracemalloc.start()
        out = integrate(loop, method="rk4", t_end=t_end, dt=1e-4, output_rate=2e3, max_samples=budget)
        result_from_output(loop, out).metrics()
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top, out

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p20, o20 = peak(20.0, 5_000)
        p60, o60 = peak(60.0, 5_000)
        p60_free, _ = peak(60.0, 10**7)
    assert o20.t.size <= 5_001 and o60.t.size <= 5_001
    assert p60 <= 1.3 * p20, (p20, p60)
    assert p60_free > 2.0 * p20  # the bound is what keeps it flat


def test_a_given_rate_beyond_the_budget_is_lowered_with_a_warning(hand_loop):
    with pytest.warns(RuntimeWarning, match=r"storage rate lowered from 100000 Hz to 25000 Hz"):
        out = integrate(hand_loop, method="rk4", t_end=0.02, dt=1e-6, output_rate=1e5, max_samples=500)
    assert out.t.size == 501
    # the merge factor keeps whole seconds on the grid: 3 would be enough here, 4 divides 20 kHz
    assert integ._whole_second_factor(2e4, 3) == 4 and integ._whole_second_factor(2e4, 12) == 16
    assert integ._whole_second_factor(1234.5, 3) == 3


# ------------------------------------------------------------------ horizon and bad settings
@pytest.mark.parametrize("method", ["rk4", "auto"])
def test_a_low_storage_rate_never_lengthens_the_horizon(hand_loop, method):
    out = integrate(hand_loop, t_end=0.2, method=method, dt=1e-5, output_rate=1.0)
    np.testing.assert_array_equal(out.t, [0.0, 0.2])
    if method == "rk4":
        assert out.steps == 20000
    out = integrate(hand_loop, t_end=0.2, method=method, dt=1e-5, output_rate=1e-6)
    assert out.t[-1] == 0.2 and out.t.size == 2
    # a storage interval that does not divide the horizon: the last interval is shorter
    out = integrate(hand_loop, t_end=0.0105, method=method, dt=1e-6, output_rate=1e3)
    assert out.t[-1] == pytest.approx(0.0105, abs=1e-15) and out.t.size == 12
    assert np.diff(out.t)[-1] == pytest.approx(5e-4)


@pytest.mark.parametrize("kwargs, match", [
    ({"dt": 1e-300}, r"'dt' must be in \[1e-09, 0.2\] s \(got 1e-300\)"),
    ({"dt": 0.5}, r"'dt' must be in \[1e-09, 0.2\] s"),
    ({"output_rate": 0.0}, r"'output_rate' must be in \(0, 1e\+09\] Hz"),
    ({"output_rate": float("inf")}, r"'output_rate' must be finite Hz"),
    ({"method": "auto", "rtol": 10}, r"'rtol' must be in \[1e-10, 0.01\] \(got 10"),
    ({"method": "auto", "rtol": 1e-300}, r"'rtol' must be in \[1e-10, 0.01\]"),
    ({"t_end": -1.0}, r"'t_end' must be in \(0, 100000\] s"),
    ({"t_end": 1e9}, r"'t_end' must be in \(0, 100000\] s"),
    ({"t_end": 1e5, "dt": 1e-9}, r"'t_end' / 'dt' must be <= 1e\+11 steps"),
    ({"method": "euler"}, r"'method' must be one of 'rk4', 'auto'"),
    ({"max_samples": 3}, r"'max_samples' must be >= 16"),
])
def test_absurd_settings_are_one_line_input_errors(hand_loop, kwargs, match):
    args = {"t_end": 0.2, "dt": 1e-5, "method": "rk4", **kwargs}
    with pytest.raises(InputError, match=match) as info:
        integrate(hand_loop, **args)
    assert "\n" not in str(info.value)


def test_without_a_compiler_the_vm_gives_the_same_numbers_and_says_what_it_costs(hand_loop, monkeypatch):
    import gearctl.symbolic.codegen as codegen

    compiled = integrate(hand_loop, method="rk4", t_end=5e-4, dt=1e-6, output_rate=1e4)
    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    monkeypatch.setattr(integ, "_VM_WARNED", False)
    hand_loop.compiled.clear()
    try:
        with pytest.warns(RuntimeWarning,
                          match=r"virtual machine, about 15x slower per RK4 step.*'--integrator auto'"):
            vm = integrate(hand_loop, method="rk4", t_end=5e-4, dt=1e-6, output_rate=1e4)
    finally:
        hand_loop.compiled.clear()
    np.testing.assert_allclose(vm.x, compiled.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(vm.integrals, compiled.integrals, rtol=1e-9, atol=1e-18)
