"""Closed loops with runtime numbers (gearctl.sim.shared) against the baked-constant loop of
build_loop: the same right-hand side, outputs and RK4 integration, and one compiled library for
every variant of one structure."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gearctl.sim.cases import build_loop, result_from_output, scenario
from gearctl.sim.integrate import integrate
from gearctl.sim.shared import build_shared_loop, shared_unsupported, structure_key

LAWS = ("baseline", "pinion", "gear")


def _cfg(law, **kw):
    base = {"case": 1, "controller": law, "t_end": 2e-3, "plant_model": "energy", "dt": 2e-6,
            "output_rate": 5000.0}
    return scenario(**{**base, **kw})


def _rel(a, b):
    """Largest difference relative to each row's scale."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.maximum(np.max(np.abs(a), axis=-1, keepdims=True), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def _same_statistics(oa, ob, loop):
    """Full-rate extremes and integrals equal to 1e-12 of their scale; the tracking/speed errors
    and the ripple (small differences of large angles and speeds) to 1e-12 of the angle or speed
    they are computed from (their round-off)."""
    from gearctl.sim.closed_loop import EXTREME_NAMES, INTEGRAL_NAMES

    idx = loop.plant.index
    speed = float(np.max(np.abs(oa.x[idx["omega1"]])))
    angle = float(np.max(np.abs(oa.x[idx["theta1"]])))
    horizon = float(oa.t[-1])
    small = {"gear_speed_error": speed, "ripple": speed, "pinion_tracking_error": angle,
             "gear_tracking_error": angle}
    rows = [(n, oa.extremes[i], ob.extremes[i], 1.0) for i, n in enumerate(2 * EXTREME_NAMES)]
    rows += [(n, oa.integrals[i], ob.integrals[i], horizon) for i, n in enumerate(INTEGRAL_NAMES)]
    for name, a, b, weight in rows:
        base = name[:-3] if name.endswith("_sq") else name
        atol = 1e-12 * small.get(base, 0.0) ** (2 if name.endswith("_sq") else 1) * weight
        scale = float(np.max(np.abs(a)))
        assert np.max(np.abs(a - b)) <= 1e-12 * scale + atol, name


#: (law, scenario changes, also integrate): the integration compiles two loops, so the load
#: variants check the right-hand side and outputs only.
VARIANTS = [("baseline", {}, True), ("pinion", {}, True), ("gear", {}, True),
            ("gear", {"case": 2, "load_knowledge": "estimated"}, False), ("pinion", {"load": 23.0}, False)]


@pytest.mark.parametrize("law,extra,run", VARIANTS)
def test_runtime_numbers_give_the_baked_loop(law, extra, run):
    """Right-hand side and outputs at random states equal to 1e-12, and a 1000-step RK4 run
    (states, full-rate extremes and integrals) to 1e-12 -- for a damping ratio and a controller
    stiffness mismatch other than the defaults, every law; the right-hand side also for a
    sinusoidal load with the observer and for another constant load."""
    cfg = _cfg(law, damping_ratio=0.03, controller_stiffness="scale:0.9", **extra)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = build_loop(cfg), build_shared_loop(cfg)
    n = a.n_states
    assert b.n_states == n + len(b.runtime.names)
    assert np.array_equal(a.x0, b.x0[:n])
    rng = np.random.default_rng(1)
    for _ in range(20):
        t = rng.uniform(0.0, 3.0)
        x = a.x0 + rng.normal(size=n) * np.r_[1e-4, 1e-4, 1.0, 0.5, 1e-3, 1e-3][:n]
        fa, ya = (np.asarray(v).ravel() for v in a.rhs_outputs(t, x))
        fb, yb = (np.asarray(v).ravel() for v in b.rhs_outputs(t, np.r_[x, b.x0[n:]]))
        assert np.allclose(fb[:n], fa, rtol=1e-12, atol=0.0)
        assert np.all(fb[n:] == 0.0)  # the runtime numbers stay constant
        assert np.allclose(yb, ya, rtol=1e-12, atol=1e-300)
    if not run:
        return
    oa = integrate(a, t_end=cfg.t_end, dt=cfg.dt, method="rk4", output_rate=cfg.output_rate)
    ob = integrate(b, t_end=cfg.t_end, dt=cfg.dt, method="rk4", output_rate=cfg.output_rate)
    assert np.array_equal(oa.t, ob.t)
    assert _rel(oa.x, ob.x[:n]) < 1e-12
    assert np.all(ob.x[n:] == b.x0[n:, None])
    _same_statistics(oa, ob, a)
    ra, rb = result_from_output(a, oa, cfg), result_from_output(b, ob, cfg)
    for k in ("te", "omega2", "torque", "mesh_force"):
        assert _rel(ra.signals[k], rb.signals[k]) < 1e-12, k


def test_one_structure_one_compiled_library(tmp_path, monkeypatch):
    """Gains, damping ratio and controller stiffness scale change the numbers, not the loop:
    the second variant reuses the first's graph (same structure key, same compiled functions);
    another law or plant model is another structure."""
    monkeypatch.setenv("GEARCTL_CACHE_DIR", str(tmp_path))
    from gearctl.sim import shared

    shared.clear_memo()
    c1 = _cfg("pinion", damping_ratio=0.07)
    c2 = _cfg("pinion", damping_ratio=0.12, controller_stiffness="scale:1.1", kp=30.0, ki=2.0, load=24.0)
    assert structure_key(c1) == structure_key(c2)
    assert structure_key(c1) != structure_key(_cfg("gear"))
    assert structure_key(c1) != structure_key(_cfg("pinion", plant_model="iso6336"))
    assert structure_key(c1) != structure_key(_cfg("pinion", controller_stiffness="harmonics:5"))
    assert structure_key(c1) != structure_key(_cfg("pinion", case=2))
    a, b = build_shared_loop(c1), build_shared_loop(c2)
    assert a.rhs is b.rhs and a.compiled is b.compiled
    assert a.runtime.names == b.runtime.names and a.runtime.values != b.runtime.values
    integrate(a, t_end=c1.t_end, dt=c1.dt, method="rk4", output_rate=c1.output_rate)
    libs = sorted(p.name for p in (tmp_path / "codegen").rglob("*.so"))
    ob = integrate(b, t_end=c2.t_end, dt=c2.dt, method="rk4", output_rate=c2.output_rate)
    assert sorted(p.name for p in (tmp_path / "codegen").rglob("*.so")) == libs  # nothing compiled
    # and b's numbers are b's: equal to its own baked loop
    bb = build_loop(c2)
    ref = integrate(bb, t_end=c2.t_end, dt=c2.dt, method="rk4", output_rate=c2.output_rate)
    assert _rel(ref.x, ob.x[:bb.n_states]) < 1e-12
    _same_statistics(ref, ob, bb)


def test_unsupported_configurations_say_why():
    assert "6dof" in shared_unsupported(scenario(case=1, controller="pinion", plant="6dof", t_end=0.01))
    assert shared_unsupported(_cfg("gear")) is None
