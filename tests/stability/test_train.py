"""Floquet and Lyapunov views of a train's closed loop (gearctl.stability.train)."""

from __future__ import annotations

import json
import math
import tomllib
from fractions import Fraction

import numpy as np
import pytest

from gearctl.errors import InputError
from gearctl.models.drivetrain import drivetrain_from_pair
from gearctl.models.train_config import _example_path, train_from_dict
from gearctl.stability.train import common_period, train_floquet, train_loop, train_lyapunov


def _two_stage(model="energy", **changes):
    data = tomllib.loads(_example_path("two_stage").read_text(encoding="utf-8"))
    data["train"]["stiffness_model"] = model
    for i, st in enumerate(data["train"]["stages"]):
        if str(i) in changes:  # other teeth: drop the stated ratio and centre distance
            st.update(changes[str(i)])
            st.pop("ratio", None)
            st.pop("center_distance", None)
            data["train"].pop("total_ratio", None)
    return train_from_dict(data)


@pytest.fixture(scope="module")
def two_stage():
    return _two_stage()


@pytest.fixture(scope="module")
def smooth_pair(default_pair):
    """The default pair with a smooth (break-free) two-harmonic stiffness curve, so the pair's
    piecewise Floquet and the train's Fourier series describe the same stiffness."""
    from gearctl.stiffness.result import MeshStiffness

    P = default_pair.mesh_period
    th = np.arange(1000) * P / 1000
    k = 1.0e9 * (1 + 0.25 * np.cos(2 * np.pi * th / P) + 0.08 * np.sin(4 * np.pi * th / P))
    return default_pair, MeshStiffness(pair=default_pair, model="smooth", theta=th, k=k, period=P,
                                       breaks=(), info={})


def test_common_period_from_tooth_counts(two_stage):
    # mesh frequencies per motor radian: 20 and 20 * 20/50 = 8 -> common period 2 pi / gcd = 2 pi / 4
    theta, cycles = common_period(two_stage)
    assert theta == Fraction(1, 4) and cycles == {"stage1": 5, "stage2": 2}
    # stage 2 with 21/67 teeth: frequencies 20 and 21 * 20/50 = 42/5 -> lcm(1/20, 5/42) = 5/2
    odd = _two_stage(**{"1": {"teeth": [21, 67]}})
    theta, cycles = common_period(odd)
    assert theta == Fraction(5, 2) and cycles == {"stage1": 50, "stage2": 21}


def test_one_stage_train_matches_the_pair_floquet(smooth_pair):
    from gearctl.stability import floquet, internal_system, loop_config

    pair, curve = smooth_pair
    w = 388.0
    cfg = loop_config("pinion", pair=pair, plant_stiffness=curve, damping_ratio=0.07)
    ps = internal_system(cfg)
    ref = floquet(ps, [w], q=[ps.info["c_m_nominal_N_s_per_m"], 1.0])
    train = drivetrain_from_pair(pair, curve, damping_ratio=0.07, load=20.0, n_harmonics=10)
    tf = train_floquet(train, "input-shaft", w, pole=40.0, steps_per_mesh=128)
    assert tf.period_s == pytest.approx(pair.mesh_period / w, rel=1e-12)
    np.testing.assert_allclose(np.sort(np.abs(tf.internal_multipliers)),
                               np.sort(np.abs(ref.multipliers[0])), rtol=2e-4)
    # outside a resonance tongue the damped Hill equation decays at -c r2^2 / (2 J2)
    c = ps.info["c_m_nominal_N_s_per_m"]
    closed = -c * ps.info["rb2_m"] ** 2 / (2 * ps.info["J2_kg_m2"])
    assert tf.internal_exponents_per_s == pytest.approx([closed, closed], rel=2e-4)
    # the error block: (s + 40)^2, two multipliers e^{-40 T}, decoupled from the internal block
    err = sorted(set(range(4)) - set(np.argsort(np.abs(tf.multipliers - tf.internal_multipliers[0]))[:2]))
    assert tf.exponents_per_s[np.array(err)] == pytest.approx([-40.0, -40.0], abs=1e-3)
    assert tf.error_block_coupling < 1e-9 and tf.max_exponent_per_s == -40.0
    # (b) along a trajectory: the complex pair's two exponents average to the Floquet value
    ly = train_lyapunov(train, "input-shaft", w, pole=40.0, horizon_mesh_periods=300)
    assert np.mean(ly.exponents_per_s) == pytest.approx(closed, rel=2e-3)
    assert ly.exponents_per_s[0] == pytest.approx(closed, rel=2e-2)


def test_two_stage_lyapunov_matches_floquet_and_steps(two_stage):
    loop = train_loop(two_stage, "input-shaft", 400.0, pole=40.0)
    fa = train_floquet(loop)
    fb = train_floquet(loop, steps_per_mesh=2 * fa.steps // 5)
    assert fa.mesh_periods == {"stage1": 5, "stage2": 2}
    # the headline does not depend on the step
    assert fb.internal_exponents_per_s[0] == pytest.approx(fa.internal_exponents_per_s[0], rel=1e-5)
    ly = train_lyapunov(loop, horizon_mesh_periods=400)
    fl = fa.internal_exponents_per_s
    # two complex pairs: each pair's Lyapunov exponents average to its Floquet real part
    assert np.mean(ly.exponents_per_s[:2]) == pytest.approx(fl[0], rel=3e-3)
    assert np.mean(ly.exponents_per_s[2:]) == pytest.approx(fl[2], rel=3e-3)
    assert ly.exponents_per_s[0] == pytest.approx(fl[0], rel=3e-2)
    assert ly.max_exponent_per_s == fa.max_exponent_per_s == -40.0


def test_train_loop_is_simulate_trains_loop(two_stage):
    import casadi as ca

    from gearctl.models.train_sim import simulate_train
    from gearctl.sim.reference import default_profile

    prof = default_profile()
    sim = simulate_train(two_stage, "intermediate", profile=prof, pole=40.0, t_end=0.004, dt=2e-6,
                         sample_time=1e-3)
    loop = train_loop(two_stage, "intermediate", 400.0, pole=40.0, reference=prof)
    x = ca.SX.sym("x", loop.n + 1)
    k1 = loop.f(x[:-1], x[-1])
    dt = 2e-6
    k2 = loop.f(x[:-1] + dt / 2 * k1, x[-1] + dt / 2)
    k3 = loop.f(x[:-1] + dt / 2 * k2, x[-1] + dt / 2)
    k4 = loop.f(x[:-1] + dt * k3, x[-1] + dt)
    step = ca.Function("s", [x], [ca.vertcat(x[:-1] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4),
                                             x[-1] + dt)]).fold(2000)
    end = np.array(step(np.r_[sim.x[0], 0.0]), dtype=float).ravel()
    np.testing.assert_allclose(end[:-1], sim.x[-1], rtol=1e-9, atol=1e-12)


def test_long_common_period_is_refused_with_a_pointer(two_stage):
    with pytest.raises(InputError, match="lyapunov"):
        train_floquet(two_stage, "input-shaft", 400.0, max_mesh_periods=4)
    with pytest.raises(InputError, match="not a shaft"):
        train_loop(two_stage, "gearbox", 400.0)


def test_cli_stability_train_json(capsys):
    from gearctl.cli import main

    rc = main(["stability", "--train", "two_stage", "--controller", "input-shaft", "--speeds",
               "400rad/s", "--horizon", "20", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    row = out["speeds"][0]
    assert row["motor_speed_rad_per_s"] == 400.0 and row["relative_degree"] == 2
    assert row["floquet"]["common_period_s"] == pytest.approx(2 * math.pi / (4 * 400.0), rel=1e-12)
    assert row["floquet"]["stable"] and row["lyapunov"]["max_exponent_per_s"] == -40.0
    assert main(["stability", "--train", "two_stage", "--module", "3"]) == 2
    assert "apply to a gear pair" in capsys.readouterr().err


def test_constant_stiffness_train_matches_its_internal_eigenvalues():
    """Constant mesh stiffness: the closed loop is linear time-invariant, so its internal
    exponents are the real parts of the zero dynamics' eigenvalues (NormalForm.internal_stability,
    an independent route): the output-shaft law's mesh-damper modes (~-9e4, -2.3e5 1/s, beyond
    what a monodromy over the common period resolves) and the input-shaft law's two damped pairs."""
    import dataclasses

    from gearctl.models.train_config import load_train

    base = load_train("two_stage")
    train = dataclasses.replace(base, meshes=tuple(dataclasses.replace(m, stiffness=6e8)
                                                   for m in base.meshes))
    for shaft, rel in (("output-shaft", 2e-3), ("input-shaft", 2e-3)):
        loop = train_loop(train, shaft, 400.0)
        system = train.system(loop.controlled)
        x, _, p = train.operating_point(system, 400.0)
        eig = np.sort(np.real(system.normal_form().internal_stability(x, p).eigenvalues))[::-1]
        ly = train_lyapunov(loop, horizon_mesh_periods=20, transient_mesh_periods=2)
        if shaft == "output-shaft":  # two real modes
            assert ly.exponents_per_s == pytest.approx(eig, rel=rel)
            assert not train_floquet(loop).internal_resolved  # said, not shown as a number
        else:  # two complex pairs: each pair's mean is its real part
            got = [np.mean(ly.exponents_per_s[:2]), np.mean(ly.exponents_per_s[2:])]
            assert got == pytest.approx([eig[0], eig[2]], rel=rel)
            fl = train_floquet(loop)
            assert fl.internal_exponents_per_s == pytest.approx(eig, rel=1e-5)


def test_helical_pair_closes_the_spur_pairs_band(default_pair):
    """The pinion law's internal view on the energy plant at zeta 0.03: the spur pair's second
    instability region near 920 rad/s (docs/stability.md) closes for the 15 deg helical pair
    (eps_beta 0.41: the sliced stiffness ripples less)."""
    from gearctl.geometry import HelicalPair
    from gearctl.stability import stability_chart

    speeds = np.linspace(880.0, 960.0, 41)
    kw = {"plant_model": "energy", "damping_ratios": [0.03]}
    spur = stability_chart("pinion", speeds, pair=default_pair, **kw)
    hel = stability_chart("pinion", speeds, pair=HelicalPair.from_spur(default_pair, math.radians(15)),
                          **kw)
    assert spur.summary()["max_growth_rate_per_s"] > 100.0
    assert hel.summary()["max_growth_rate_per_s"] < 0.0 and not hel.summary()["bands"]
