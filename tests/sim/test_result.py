"""SimulationResult: metrics at the full integration rate (independent of the storage rate),
short horizons, and the exact array round trip used by the result cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gearctl import defaults
from gearctl.sim.cases import scenario, simulate
from gearctl.sim.reference import AccelerationProfile
from gearctl.sim.result import METRIC_KEYS, SimulationResult

#: The default run-up ten times faster (400 rad/s at 0.3 s): 0.6 s holds a 0.2 s steady window.
FAST = AccelerationProfile((0.0, 0.1, 0.2, 0.3), (0.0, 1.0, 1.0, 0.0), 2000.0)


def _fast(method: str, rate: float, **kw):
    return simulate(scenario(case=2, controller="gear", t_end=0.6, method=method, output_rate=rate,
                             profile=FAST, settling=0.1, **kw))


@pytest.fixture(scope="module", params=["rk4", "auto"])
def pair_of_rates(request):
    return request.param, _fast(request.param, 1e3), _fast(request.param, 5e4)


def test_every_metric_is_independent_of_the_storage_rate(pair_of_rates):
    method, slow, fast = pair_of_rates
    assert slow.t.size == 601 and fast.t.size == 30001
    assert slow.steady_start == fast.steady_start == pytest.approx(0.4)
    a, b = slow.metrics(), fast.metrics()
    assert tuple(a) == METRIC_KEYS
    for key in METRIC_KEYS:
        if key.startswith("te_at_1") and math.isnan(b[key]):
            assert math.isnan(a[key])  # beyond the 0.6 s horizon
            continue
        assert math.isfinite(b[key]), key
        assert a[key] == pytest.approx(b[key], rel=1e-3, abs=1e-15), (method, key)
    # the full-rate range brackets the stored samples' range
    m = slow.t >= slow.steady_start
    assert np.ptp(slow.signals["ripple"][m]) <= a["gear_speed_ripple_p2p_rad_per_s"] + 1e-12


def test_full_rate_metrics_agree_between_the_integrators(pair_of_rates):
    method, slow, _ = pair_of_rates
    other = _fast("auto" if method == "rk4" else "rk4", 1e3)
    a, b = slow.metrics(), other.metrics()
    for key in ("te_steady_mean_rad", "te_steady_rms_rad", "gear_speed_ripple_rms_rad_per_s",
                "gear_speed_error_steady_mean_rad_per_s", "gear_tracking_error_steady_mean_rad",
                "rms_input_torque_N_m", "mean_mesh_force_steady_N"):
        assert a[key] == pytest.approx(b[key], rel=2e-3), key
    # peaks: RK4 samples every 1 us step, auto its step ends and the midpoint of every step
    for key in ("te_steady_p2p_rad", "gear_speed_ripple_p2p_rad_per_s", "max_mesh_force_steady_N"):
        assert a[key] == pytest.approx(b[key], rel=2e-2), key


def test_means_and_rms_from_the_integrals_match_the_samples_at_full_rate():
    """Storing every step, the trapezoid of the samples is the integrator's own sum."""
    r = simulate(scenario(case=1, controller="gear", t_end=0.02, method="rk4", dt=2e-6, output_rate=5e5))
    m = r.t[:-1] >= r.steady_start
    dt = np.diff(r.t)
    for name, sig in (("te", r.te), ("torque", r.torque), ("gear_speed_error", r.gear_speed_error)):
        trap = 0.5 * (sig[1:] + sig[:-1]) * dt
        assert r.window_mean(name) == pytest.approx(trap[m].sum() / dt[m].sum(), rel=1e-9)
        assert np.allclose(r.integrals[name], trap, rtol=1e-9, atol=1e-18)


def test_a_horizon_shorter_than_any_window_gives_numbers_or_nan():
    r = simulate(scenario(case=1, controller="gear", t_end=0.001))
    # the default storage rate cuts even a 1 ms horizon into enough intervals for its window
    assert r.t.size - 1 >= defaults.MIN_STORED_INTERVALS
    s = r.summary()
    assert s["t_end_s"] == pytest.approx(0.001)
    assert s["steady_window_truncated"] is True
    assert math.isfinite(s["gear_speed_ripple_p2p_rad_per_s"])
    assert math.isnan(s["te_at_1s_rad"])


@pytest.mark.parametrize("method", ["rk4", "auto"])  # auto: dt_s is NaN, null in the JSON
def test_to_arrays_and_from_arrays_round_trip_exactly(method):
    r = simulate(scenario(case=3, controller="baseline", t_end=0.01, method=method))
    arrays, meta = r.to_arrays()
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    import json
    meta = json.loads(json.dumps(meta))  # JSON-able
    back = SimulationResult.from_arrays(arrays, meta)
    np.testing.assert_array_equal(back.t, r.t)
    assert set(back.signals) == set(r.signals)
    for k in r.signals:
        np.testing.assert_array_equal(back.signals[k], r.signals[k])
    for k in r.extremes:
        np.testing.assert_array_equal(back.extremes[k], r.extremes[k])
    for k in r.integrals:
        np.testing.assert_array_equal(back.integrals[k], r.integrals[k])
    assert json.dumps(back.summary(), default=str) == json.dumps(r.summary(), default=str)
    with pytest.raises(Exception, match="unknown array"):
        SimulationResult.from_arrays({**arrays, "bogus": np.zeros(1)}, meta)
