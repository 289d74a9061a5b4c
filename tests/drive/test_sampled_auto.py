"""The sampled-data loop on the adaptive integrator (sample instants and stiffness jumps as events)."""

from __future__ import annotations

import numpy as np
import pytest

import gearctl.drive.sampled as sampled_mod
from gearctl.drive.options import DriveOptions
from gearctl.drive.sampled import simulate_sampled
from gearctl.errors import InputError, Interrupted
from tests.drive.conftest import smooth_start_config
from tests.drive.test_sampled import rigid_loop


@pytest.fixture
def vm(monkeypatch):
    """Run the chunk in CasADi's VM (the same Function, no compile): for the small rigid loop."""
    import gearctl.sim.integrate as integ

    monkeypatch.setattr(integ, "compile_casadi", lambda f: f)


@pytest.mark.parametrize("delay", [0, 1])
def test_auto_keeps_the_discrete_closed_loop_poles(default_pair, delay, vm):
    """DOPRI5 is exact on a double integrator with a held torque (the segment end is an event, so
    no step straddles a jump of the torque): the sampled error obeys the recurrence of the
    characteristic polynomial z^N (z-1)^2 + a (z-1) + b of the ZOH + delay loop to round-off."""
    kp, ki, ts = 4000.0, 4e6, 1e-4
    loop = rigid_loop(default_pair, kp, ki)
    r = simulate_sampled(loop, DriveOptions(ts, delay), t_end=60 * ts, output_rate=1 / ts, method="auto")
    assert r.result.info["method"] == "auto+zoh"
    e = -r.result.signals["theta1"]
    c = np.polymul(np.r_[1.0, np.zeros(delay)], [1.0, -2.0, 1.0])
    c = np.polyadd(c, [ki * ts**2 / 2 + kp * ts, -(ki * ts**2 / 2 + kp * ts) + ki * ts**2])
    n = c.size
    resid = np.array([sum(c[j] * e[k + n - 1 - j] for j in range(n)) for k in range(e.size - n + 1)])
    assert np.max(np.abs(resid)) < 1e-12 * np.max(np.abs(e))
    assert np.max(np.abs(e[-5:])) < 0.2 * np.max(np.abs(e))


def test_auto_agrees_with_the_rk4_sampled_loop():
    """Pinion law on the FE plant at 10 kHz, one sample of delay, a 2 kHz current loop and
    saturation, inside one smooth stiffness piece: RK4 at 1 us (error 1e-14 rad against RK4 at
    0.25 us) and DOPRI5 at rtol 1e-10 (measured 1.4e-12 rad, 1.9e-9 rad/s) agree at the sample
    instants and in the full-rate statistics, with ~20x fewer steps."""
    cfg = smooth_start_config("pinion", 0.006, output_rate=10000, load_knowledge="nominal")
    o = DriveOptions(1e-4, 1, torque_limit=30.0, current_bandwidth=2000.0)
    a = simulate_sampled(cfg, o, dt=1e-6, method="rk4")
    b = simulate_sampled(cfg, o, method="auto", rtol=1e-10)
    ra, rb = a.result, b.result
    assert ra.t.size == rb.t.size and np.allclose(ra.t, rb.t, rtol=0, atol=1e-12)
    for k, tol in (("theta1", 2e-11), ("omega1", 2e-8), ("omega2", 2e-8), ("te", 1e-12)):
        err = np.max(np.abs(ra.signals[k] - rb.signals[k]))
        assert err < tol, (k, err)
    assert np.allclose(a.command, b.command, rtol=1e-8, atol=1e-10)
    # RK4's extremes are over the step starts of [t_k, t_k+1) (the end belongs to the next
    # interval), DOPRI5's include t_k+1: they may differ by the change over one 1 us step
    for k in ("torque", "omega2", "te"):
        one_step = np.max(np.abs(np.diff(ra.signals[k]))) * 1e-6 / 1e-4
        assert np.max(np.abs(ra.extremes[k] - rb.extremes[k])) < 2 * one_step + 1e-12, k
    # integrals: RK4's rectangle rule per 1 us step (first order) vs DOPRI5's quadrature states
    sa, sb = ra.summary(), rb.summary()
    assert sb["gear_speed_ripple_rms_rad_per_s"] == pytest.approx(sa["gear_speed_ripple_rms_rad_per_s"],
                                                                   rel=1e-3)
    assert rb.info["steps"] < 0.1 * ra.info["steps"]  # it did adapt (RK4: 6000 steps)


def test_auto_ctrl_c_is_interrupted_with_the_finished_part(default_pair, monkeypatch, vm):
    loop = rigid_loop(default_pair, 4000.0, 4e6)

    def first_then_ctrl_c(it, **kwargs):
        it = iter(it)
        yield next(it)
        raise KeyboardInterrupt

    monkeypatch.setattr(sampled_mod, "progress", first_then_ctrl_c)
    with pytest.raises(Interrupted) as info:
        simulate_sampled(loop, DriveOptions(1e-4, 0), t_end=0.03, output_rate=1e4, method="auto")
    part = info.value.partial
    assert part.result.t[-1] == pytest.approx(0.01)  # the first chunk (10 ms) kept, not the horizon


def test_auto_refuses_a_bad_method_and_rtol(loops):
    with pytest.raises(InputError, match="'method' must be one of"):
        simulate_sampled(loops["baseline"], DriveOptions(1e-4), t_end=1e-3, method="rk45")
    with pytest.raises(InputError, match="'rtol'"):
        simulate_sampled(loops["baseline"], DriveOptions(1e-4), t_end=1e-3, method="auto", rtol=1.0)
