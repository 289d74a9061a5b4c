"""Robust closed loops of a train (gearctl.run.train_loop) against independent references.

* The one-stage train built from the default pair runs through the train loop and through the
  pair's own ``gearctl.sim.simulate``: the collocated law agrees to 1e-9 and the
  output-shaft law (same 10-harmonic model, same gains) to 1 % (only the reference offsets are
  computed differently: the static angle at theta = 0 here, the mean compliance there).
* The error-dynamics gains: the roots of the polynomial they define, by numpy, are the designed
  poles; for r = 3 they are the pair's gear-law gains.
* The scaled load cases and the view of a train from its ends, by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from gearctl.errors import InputError
from gearctl.models.drivetrain import drivetrain_from_pair
from gearctl.models.train_config import load_train
from gearctl.run.train_loop import (
    EXTRA_POLE,
    TrainEnds,
    TrainScenario,
    law_names,
    resolve_law,
    scaled_case_load,
    simulate_train_case,
    stable_step,
    train_law_gains,
)


@pytest.fixture(scope="module")
def two_stage():
    return load_train("two_stage")


def test_law_names_and_aliases(two_stage):
    assert law_names(two_stage) == ["baseline", "input-shaft", "intermediate", "output-shaft"]
    assert resolve_law(two_stage, "gear") == "output-shaft"
    assert resolve_law(two_stage, "pinion") == "input-shaft"
    assert resolve_law(two_stage, "output") == "output-shaft"  # the load body's name
    with pytest.raises(InputError, match="must be one of"):
        resolve_law(two_stage, "gearbox")


@pytest.mark.parametrize("r", [3, 4, 5])
def test_gains_place_the_designed_poles(r):
    g = train_law_gains("output-shaft", r)
    assert len(g) == r + 1
    roots = np.sort(np.roots([1.0, *g[::-1]]).real)
    thesis = np.sort(np.roots([1.0, 40.0, 4.0]))
    want = np.sort(np.r_[thesis, [EXTRA_POLE] * (r - 1)])
    # repeated roots are ill-conditioned for np.roots: compare the polynomials instead
    assert np.allclose(np.poly(roots), np.poly(want), rtol=1e-6)
    if r == 3:
        from gearctl.sim.controllers import default_gains

        assert np.allclose(g, default_gains("gear"), rtol=1e-12)
    assert train_law_gains("input-shaft", 2) == (4.0, 40.0)


def test_scaled_load_cases():
    c2 = scaled_case_load(2, 100.0, 1.0)
    assert (c2.mean, c2.amplitude, c2.nominal) == (100.0, 5.0, 100.0)
    c3 = scaled_case_load(3, 100.0, 1.0)
    assert min(c3.values) >= 95.0 and max(c3.values) <= 105.0 and c3.nominal == 100.0
    assert scaled_case_load(1, 20.0, 1.0).key() == scaled_case_load(1, 20.0, 1.0).key()


def test_train_ends(two_stage):
    e = TrainEnds.of(two_stage)
    assert e.gear_ratio == pytest.approx(7.875, rel=1e-12)
    assert e.pinion.base_radius / e.gear.base_radius == pytest.approx(1 / 7.875, rel=1e-12)
    assert e.gear.base_radius == two_stage.meshes[1].pair.gear.base_radius
    assert e.pinion.teeth == 20  # stage 1 (20 teeth at the motor speed) meshes fastest
    assert stable_step(3e5) == pytest.approx(5e-6) and stable_step(1e6) == pytest.approx(1.5e-6)


def test_scenario_validates(two_stage):
    with pytest.raises(InputError, match="load_knowledge"):
        TrainScenario(two_stage, load_knowledge="estimated")
    with pytest.raises(InputError, match="damping_ratio"):
        TrainScenario(two_stage, damping_ratio=1.5)
    with pytest.raises(InputError, match="case"):
        TrainScenario(two_stage, case=4)


@pytest.mark.parametrize("train_law, pair_law, rel", [("input-shaft", "pinion", 1e-9),
                                                      ("output-shaft", "gear", 1e-2)])
def test_one_stage_train_loop_equals_the_pair_loop(train_law, pair_law, rel):
    from gearctl.catalog import default_pair
    from gearctl.sim.cases import scenario, simulate
    from gearctl.stiffness import mesh_stiffness

    pair = default_pair()
    curve = mesh_stiffness(pair, model="iso6336")
    train = drivetrain_from_pair(pair, curve, load=20.0)
    t_end, dt = 0.04, 5e-6
    sc = TrainScenario(train, train_law, case=1, load_knowledge="nominal", t_end=t_end, dt=dt,
                       settling=0.0, output_rate=20e3, method="rk4")
    mt = simulate_train_case(sc)
    spec = "harmonics:10" if pair_law == "gear" else "full"
    res = simulate(scenario(1, pair_law, spec, plant_stiffness=curve, load_knowledge="nominal",
                            t_end=t_end, dt=dt, damping_ratio=0.07, output_rate=20e3,
                            settling=0.0, method="rk4"))
    res.info["steady_start_s"] = mt["steady_start_s"]
    mp = res.metrics()
    for key in ("te_steady_mean_rad", "peak_input_torque_N_m", "rms_input_torque_N_m",
                "gear_speed_error_max_rad_per_s", "final_gear_speed_rad_per_s"):
        assert mt[key] == pytest.approx(mp[key], rel=rel, abs=1e-12), key
    assert mt["relative_degree"] == (3 if pair_law == "gear" else 2)
    assert mt["te_per_stage"]["1"]["te_steady_mean_rad"] == pytest.approx(
        mp["te_steady_mean_rad"], rel=2e-2)
