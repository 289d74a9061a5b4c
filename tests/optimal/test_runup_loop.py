"""Run-up with a law in the loop (gearctl.optimal.runup_loop)."""

from __future__ import annotations

import numpy as np
import pytest

from gearctl.errors import InputError
from gearctl.optimal.runup_loop import _nodes_from_z, optimal_runup_in_loop, thesis_nodes


def test_parametrisation_reaches_the_speed_and_contains_the_thesis_ramp():
    # 400 rad/s in 3 s on 6 intervals: the thesis' 200 rad/s^3 ramp is exactly a member
    nodes = thesis_nodes(400.0, 3.0, 6)
    np.testing.assert_allclose(nodes, [0, 100, 200, 200, 200, 100, 0], atol=1e-12)
    z = np.random.default_rng(1).normal(size=5)
    a = _nodes_from_z(z, 400.0, 0.5)
    assert np.all(a[1:-1] > 0) and a[0] == a[-1] == 0.0
    assert np.trapezoid(a, dx=0.5) == pytest.approx(400.0, rel=1e-12)


def test_optimiser_never_returns_worse_than_the_thesis_ramp():
    res = optimal_runup_in_loop(20.0, 0.03, objective="dynamic-factor", controller="pinion",
                                n_intervals=3, settle=0.01, dt=2e-5, max_evaluations=4, quiet=True)
    assert res.n_simulations <= 4
    assert res.objective <= res.objective_thesis
    assert res.profile().evaluate(0.03, order=1) == pytest.approx(20.0, rel=1e-9)
    assert res.summary()["objective_thesis_ramp"] == res.objective_thesis


def test_infeasible_limits_are_refused_with_the_minimum_time():
    with pytest.raises(InputError, match="needs at least"):
        optimal_runup_in_loop(400.0, 0.5, torque_limit=12.0, quiet=True)
    with pytest.raises(InputError, match="cannot even hold the load"):
        optimal_runup_in_loop(400.0, 3.0, torque_limit=1.0, quiet=True)
