"""python-control systems of the loop's blocks, wired by name, against the compiled loop."""

from __future__ import annotations

import numpy as np
import pytest

from gearctl.drive.iosys import closed_loop_iosys, linearize_plant, loop_iosys, to_iosys
from gearctl.errors import InputError
from gearctl.sim.cases import build_loop
from gearctl.sim.integrate import integrate
from tests.drive.conftest import smooth_start_config


@pytest.mark.parametrize("law", ["baseline", "pinion", "gear"])
def test_interconnect_reproduces_the_compiled_loop(law):
    """control.interconnect of plant, law, reference and load (by signal name), integrated by
    SciPy's DOP853 at rtol 1e-9, against gearctl's compiled RK4 at 1 us, case 2 (sinusoidal
    load), 3 ms of the run-up. No stiffness jump is crossed (smooth start), so both are far more
    accurate than the tolerance: RK4 at 1 us vs 0.5 us differs by < 1e-10 rad/s (measured);
    angles to 1e-11 rad (1e-6 of the static transmission error), speeds to 1e-8 rad/s."""
    import control as ct

    t_end = 0.002
    loop = build_loop(smooth_start_config(law, t_end))
    ref = integrate(loop, t_end=t_end, dt=1e-6, output_rate=2000, method="rk4")
    sys = closed_loop_iosys(loop)
    assert sys.ninputs == 0 and sys.nstates == loop.n_states  # plant (+ the law's integrator)
    resp = ct.input_output_response(sys, ref.t, 0, X0=loop.x0, solve_ivp_method="DOP853",
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-13})
    x = np.asarray(resp.states)
    idx = loop.plant.index
    for name, tol in (("theta1", 1e-11), ("theta2", 1e-11), ("omega1", 1e-8), ("omega2", 1e-8)):
        i = idx[name]
        assert np.max(np.abs(x[i] - ref.x[i])) < tol, name
    # the run-up actually moved the pair (not a trivial comparison of rest states)
    assert np.ptp(ref.x[idx["omega1"]]) > 1e-4
    # the law's output is the torque the compiled loop applied
    y = np.asarray(resp.outputs)
    T1 = loop.outputs(ref.t, ref.x)[2]
    assert np.allclose(y[sys.output_labels.index("T1")], T1, rtol=1e-6, atol=1e-6)


def test_signal_names_and_dispatch(loops):
    blocks = loop_iosys(loops["gear"])
    assert blocks["plant"].input_labels == ["T1", "T2"]
    assert blocks["plant"].state_labels == ["theta1", "theta2", "omega1", "omega2"]
    assert blocks["law"].input_labels[-1] == "T2_hat"
    assert blocks["law"].input_labels[4:8] == ["yd0", "yd1", "yd2", "yd3"]  # r = 3
    assert blocks["reference"].output_labels == ["yd0", "yd1", "yd2", "yd3"]
    assert to_iosys(loops["gear"].plant).name == "plant"
    with pytest.raises(InputError, match="expected a Plant"):
        to_iosys(42)


def test_linearized_plant_is_named_and_matches_finite_differences(loops):
    plant = loops["pinion"].plant
    x0 = np.array([0.05, 0.025 - 1e-5, 400.0, 200.0])
    lin = linearize_plant(plant, x0, 10.0, 20.0)
    assert lin.input_labels == ["T1", "T2"] and lin.state_labels[0] == "theta1"
    nl = to_iosys(plant)
    A = np.asarray(lin.A)
    for j, h in enumerate((1e-9, 1e-9, 1e-3, 1e-3)):  # central differences, step per state
        e = np.zeros(4)
        e[j] = h
        col = (nl._rhs(0.0, x0 + e, [10.0, 20.0]) - nl._rhs(0.0, x0 - e, [10.0, 20.0])) / (2 * h)
        assert np.allclose(A[:, j], col, rtol=1e-5, atol=1e-6 * np.abs(A).max())
    pair = plant.pair
    J1, J2 = pair.pinion.polar_moment_of_inertia, pair.gear.polar_moment_of_inertia
    assert np.allclose(np.asarray(lin.B)[2:], [[1 / J1, 0.0], [0.0, -1 / J2]], rtol=1e-12)
