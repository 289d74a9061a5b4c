"""Events of the adaptive integrator: the next jump in time (a held load's steps, the reference's
breakpoints) and the stiffness jumps in both directions of rotation."""

from __future__ import annotations

import types

import numpy as np
import pytest

import gearctl.sim.integrate as integ
from gearctl.sim.cases import build_loop, scenario, simulate


def test_next_time_break_lists_the_held_load_steps_then_the_reference_breakpoints():
    import casadi as ca

    loop = build_loop(scenario(3, "baseline", plant_model="energy", t_end=0.05))
    listed, series = integ.time_breaks(loop)
    assert series == (0.0, 0.01, 6) and listed == (1.0, 2.0, 3.0)  # 6 held values: steps at 10-50 ms
    t = ca.SX.sym("t")
    f = ca.Function("nb", [t], [integ.next_time_break(loop, t)])
    nxt = lambda x: float(f(x))  # noqa: E731
    assert nxt(0.0) == pytest.approx(0.01, abs=1e-15)
    assert nxt(0.0099999) == pytest.approx(0.01, abs=1e-15)
    assert nxt(0.01 + 1e-12) == pytest.approx(0.02, abs=1e-15)  # a step landed just past 10 ms
    assert nxt(0.0499) == pytest.approx(0.05, abs=1e-15)
    assert nxt(0.05 + 1e-12) == 1.0 and nxt(2.5) == 3.0  # then the reference's breakpoints
    assert nxt(3.0 + 1e-9) > 1e29  # none left
    smooth = build_loop(scenario(1, "baseline", plant_model="energy", t_end=0.05))
    assert integ.time_breaks(smooth) == ((1.0, 2.0, 3.0), None)


def test_held_load_steps_are_events_of_the_adaptive_integrator(monkeypatch):
    """Case 3 (load held 10 ms, then stepped), pinion law, energy plant, 0.3 s against DOPRI5 at
    rtol 1e-10: with the steps as events the adaptive integrator at 1e-6 is 10x more accurate in
    the TE than RK4 at 1 us (measured 6.5e-10 vs 6.5e-9 rad); straddling them (events off) it was
    less accurate than RK4 (1.0e-8 rad)."""
    kw = {"case": 3, "controller": "pinion", "plant_model": "energy", "t_end": 0.3, "output_rate": 1e4}
    ref = simulate(scenario(**kw, method="auto", rtol=1e-10))
    rk = simulate(scenario(**kw, method="rk4", dt=1e-6))
    au = simulate(scenario(**kw, method="auto", rtol=1e-6))
    e_rk, e_au = (float(np.max(np.abs(r.te - ref.te))) for r in (rk, au))
    assert e_au < e_rk / 3
    monkeypatch.setattr(integ, "next_time_break", lambda loop, t: None)
    off = simulate(scenario(**kw, method="auto", rtol=1e-6))
    assert float(np.max(np.abs(off.te - ref.te))) > 5 * e_au


def test_stiffness_event_cap_in_both_directions_of_rotation():
    import casadi as ca

    plant = types.SimpleNamespace(stiffness_breaks=(0.0, 0.18), stiffness_period=0.27,
                                  index={"theta1": 0, "omega1": 1})
    z = ca.SX.sym("z", 2)
    h = ca.SX.sym("h")
    cap = ca.Function("cap", [z, h], [integ.stiffness_event_cap(plant, z, h)])
    c = lambda th, w, hh=1.0: float(cap([th, w], hh))  # noqa: E731
    assert c(0.10, 10.0) == pytest.approx(0.008, rel=1e-6)     # forwards: to 0.18
    assert c(0.10, -10.0) == pytest.approx(0.010, rel=1e-6)    # backwards: to 0.0
    assert c(0.20, -10.0) == pytest.approx(0.002, rel=1e-6)    # backwards: to 0.18
    assert c(-0.01, -10.0) == pytest.approx(0.0080, rel=1e-6)  # -0.01 is 0.26: back to 0.18
    assert c(0.0, -10.0) == pytest.approx(0.009, rel=1e-6)     # on a jump: the one before it
    assert c(0.10, 0.0, 0.5) == 0.5                            # at rest: no cap
    assert c(0.10, -10.0, 1e-4) == 1e-4                        # a shorter step stays
