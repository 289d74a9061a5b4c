"""Batched scenarios (gearctl.sim.batch) against the per-scenario path: identical outputs, and a
diverging scenario reported on its own while its batch-mates finish."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gearctl.errors import DivergenceError, InputError
from gearctl.sim.batch import integrate_batch, simulate_batch
from gearctl.sim.cases import scenario, simulate
from gearctl.sim.integrate import integrate
from gearctl.sim.shared import build_shared_loop, loop_for


def _cfg(**kw):
    base = {"case": 1, "controller": "gear", "plant_model": "energy", "t_end": 0.1, "dt": 1e-5,
            "output_rate": 2000.0, "method": "rk4"}
    return scenario(**{**base, **kw})


def test_batch_equals_the_per_scenario_path_and_isolates_a_divergence():
    """Gear law, dt = 10 us: at zeta 0.07 its -k/c mode is beyond RK4's stability limit (the
    per-scenario run diverges, test_run_verdict), at zeta 0.12 and 0.10 it is not. In one batch the
    two stable scenarios give exactly the per-scenario outputs and the unstable one diverges at the
    same time as alone."""
    cfgs = [_cfg(damping_ratio=0.12), _cfg(damping_ratio=0.07), _cfg(damping_ratio=0.10, kp=30.0, load=22.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loops = [build_shared_loop(c) for c in cfgs]
        res = integrate_batch(loops, 0.1, 1e-5, 2000.0)
        alone = []
        for lp in (build_shared_loop(c) for c in cfgs):
            try:
                alone.append(integrate(lp, t_end=0.1, dt=1e-5, method="rk4", output_rate=2000.0))
            except DivergenceError as exc:
                alone.append(exc)
    assert isinstance(res[1], DivergenceError) and isinstance(alone[1], DivergenceError)
    assert res[1].time == alone[1].time and 0.0 < res[1].time < 0.1
    assert np.array_equal(res[1].partial.x, alone[1].partial.x)
    for j in (0, 2):
        a, b = alone[j], res[j]
        assert np.array_equal(a.t, b.t) and b.t[-1] == pytest.approx(0.1)
        for name in ("x", "extremes", "integrals", "aux"):
            assert np.allclose(getattr(b, name), getattr(a, name), rtol=1e-12, atol=0.0), name
        assert b.steps == a.steps == 10_000
    assert not np.allclose(res[0].x, res[2].x)  # different numbers, different runs


def test_simulate_batch_results_equal_simulate():
    """simulate_batch against simulate on the same (shared) loops: the same metrics and signals."""
    cfgs = [_cfg(controller="pinion", damping_ratio=z, t_end=0.02) for z in (0.05, 0.09)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        batch = simulate_batch(cfgs)
        single = [simulate(c, builder=loop_for) for c in cfgs]
    for a, b in zip(single, batch):
        assert a.metrics()["gear_speed_error_max_rad_per_s"] == b.metrics()["gear_speed_error_max_rad_per_s"]
        assert np.array_equal(a.signals["omega2"], b.signals["omega2"])


def test_loops_of_different_structures_are_refused():
    a = build_shared_loop(_cfg(controller="pinion", t_end=0.01))
    b = build_shared_loop(_cfg(controller="baseline", t_end=0.01))
    with pytest.raises(InputError, match="one structure"):
        integrate_batch([a, b], 0.01, 1e-5)
