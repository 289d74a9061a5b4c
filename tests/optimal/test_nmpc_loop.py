"""``--controller nmpc``: the NMPC in the loop of a scenario (gearctl.optimal.nmpc)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gearctl.cli import main
from gearctl.errors import InputError
from gearctl.optimal.nmpc import simulate_nmpc
from gearctl.sim.cases import scenario

#: A 4 ms window at steady speed (after the thesis run-up), 40 samples of 0.1 ms.
T0, T1 = 4.0, 4.004


@pytest.fixture(scope="module")
def cfg():
    return scenario(case=1, controller="gear", t_end=T1, dt=2e-6)


def test_fixed_delay_shifts_the_torque_by_whole_samples_and_the_limit_holds(cfg):
    d = 3
    res = simulate_nmpc(cfg, Ts=1e-4, horizon=6, harmonics=3, delay=d, t_start=T0, quiet=True,
                        torque_limit=10.6)
    assert res.u.size == 40 and res.commands.size == 40 and np.all(res.delays == d)
    # the torque acting at sample i is the command solved d samples earlier
    np.testing.assert_array_equal(res.u[d:], res.commands[:-d])
    assert np.all(np.abs(res.commands) <= 10.6 + 1e-9)
    s = res.summary()
    assert s["n_failed_solves"] == 0 and s["delay"] == d
    for key in ("gear_speed_ripple_p2p_rad_per_s", "gear_speed_ripple_rms_rad_per_s",
                "gear_tracking_error_steady_mean_rad", "peak_input_torque_N_m",
                "rms_input_torque_N_m", "solve_time_mean_s", "solve_time_p99_s"):
        assert np.isfinite(s[key]), key


def test_delay_compensation_keeps_a_two_sample_delay_tracking(cfg):
    res = simulate_nmpc(cfg, Ts=1e-4, horizon=6, harmonics=3, delay=2, t_start=T0, quiet=True)
    s = res.summary()
    assert s["delay_compensation"] and s["n_failed_solves"] == 0
    assert abs(s["gear_tracking_error_steady_mean_rad"]) <= 0.05
    assert abs(s["gear_speed_error_steady_mean_rad_per_s"]) <= 0.1
    assert s["peak_input_torque_N_m"] < 0.5 * 60.0  # far from the limit: no saturation


def test_measured_delay_keeps_the_controller_busy_for_its_solve_time(cfg):
    res = simulate_nmpc(cfg, Ts=1e-4, horizon=6, harmonics=3, delay="measured", t_start=T0,
                        quiet=True)
    # every solve's delay is its measured time rounded up to samples (at least one) ...
    np.testing.assert_array_equal(res.delays, np.maximum(1, np.ceil(res.solve_times_s / 1e-4 - 1e-12)))
    # ... and the next solve starts when the previous one is done
    assert int(np.sum(res.delays[:-1])) < res.u.size <= int(np.sum(res.delays))
    assert res.summary()["delay"] == "measured"


def test_nmpc_tracks_and_its_metrics_do_not_depend_on_the_step(cfg):
    """Against the laws' 'tracks' thresholds; the plant step halved changes the headline little."""
    a = simulate_nmpc(cfg, Ts=1e-4, horizon=6, harmonics=3, t_start=T0, quiet=True).summary()
    b = simulate_nmpc(cfg.evolve(dt=1e-6), Ts=1e-4, horizon=6, harmonics=3, t_start=T0,
                      quiet=True).summary()
    assert abs(a["gear_tracking_error_steady_mean_rad"]) <= 0.05
    assert abs(a["gear_speed_error_steady_mean_rad_per_s"]) <= 0.1
    for key in ("gear_speed_ripple_rms_rad_per_s", "rms_input_torque_N_m", "dynamic_factor"):
        assert a[key] == pytest.approx(b[key], rel=2e-3), key


def test_bad_settings_are_input_errors(cfg):
    with pytest.raises(InputError, match="multiple"):
        simulate_nmpc(cfg, Ts=3e-6 * 33.3, t_start=T0, quiet=True)
    with pytest.raises(InputError, match="t_start"):
        simulate_nmpc(cfg, Ts=1e-4, t_start=T1, quiet=True)


def test_simulate_controller_nmpc_json(capsys):
    status = main(["simulate", "--controller", "nmpc", "--sample-time", "100us", "--t-start", "4s",
                   "--t-end", "4.002s", "--dt", "2us", "--horizon", "4", "--harmonics", "2",
                   "--solver", "hpipm", "--json", "-q"])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    assert out["controller"] == "nmpc" and out["solver"] == "sqpmethod+hpipm (RTI)"
    assert out["n_samples"] == 20 and out["Ts_s"] == pytest.approx(1e-4)
    for key in ("gear_speed_ripple_p2p_rad_per_s", "peak_input_torque_N_m", "solve_time_p99_s",
                "real_time_at_this_Ts", "delay"):
        assert key in out


@pytest.mark.parametrize("flags,words", [
    (["--horizon", "0"], "'--horizon' must be >= 1"),
    (["--sample-time", "3us"], "multiple"),
    (["--nmpc-weights", "1,1,-1,1,1"], "must be finite and >= 0"),
    (["--torque-limit", "5"], "infeasible"),
    (["--solver", "fatrop"], "one SQP step"),
    (["--computation-delay", "soon"], "--computation-delay"),
])
def test_simulate_nmpc_bad_input_is_one_line_exit_2(capsys, flags, words):
    args = ["simulate", "--controller", "nmpc", "--sample-time", "100us", "--t-start", "4s",
            "--t-end", "4.001s", "--dt", "2us", "-q"]
    for i in range(0, len(flags), 2):
        if flags[i] in args:
            args[args.index(flags[i]) + 1] = flags[i + 1]
        else:
            args += flags[i:i + 2]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and words in err, err


def test_t_start_is_refused_for_a_law(capsys):
    assert main(["simulate", "--controller", "gear", "--t-start", "1s", "--t-end", "0.01", "-q"]) == 2
    assert "--t-start" in capsys.readouterr().err


def test_ctrl_c_keeps_the_computed_samples(monkeypatch, capsys):
    from gearctl.errors import Interrupted
    from gearctl.optimal import mpc as mpc_mod
    from gearctl.optimal.nmpc import RTI_INIT_ITERATIONS

    real = mpc_mod.MPC.solve
    calls = {"n": 0}

    def solve(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > RTI_INIT_ITERATIONS + 4:  # four samples, then Ctrl-C
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(mpc_mod.MPC, "solve", solve)
    args = ["simulate", "--controller", "nmpc", "--sample-time", "100us", "--t-start", "4s",
            "--t-end", "4.002s", "--dt", "2us", "--horizon", "4", "--harmonics", "2", "-q"]
    assert main(args) == 130
    err = capsys.readouterr().err
    assert "interrupted at t = 4.0004 s after 4 samples" in err
    partial = json.loads(err[err.index("{"):err.rindex("}") + 1])
    assert partial["interrupted"] is True and partial["n_samples"] == 4
    calls["n"] = 0
    cfg = scenario(case=1, controller="gear", t_end=T1, dt=2e-6)
    with pytest.raises(Interrupted) as info:
        simulate_nmpc(cfg, Ts=1e-4, horizon=4, harmonics=2, t_start=T0, quiet=True)
    assert info.value.partial.u.size == 4 and info.value.partial.interrupted


def test_six_dof_nmpc_measures_all_twelve_states_and_tracks():
    cfg6 = scenario(case=1, controller="gear", plant="6dof", controller_dof="6dof", t_end=4.001,
                    dt=2e-6)
    res = simulate_nmpc(cfg6, Ts=1e-4, horizon=4, harmonics=2, t_start=T0, quiet=True)
    s = res.summary()
    assert res.x.shape == (11, 12) and s["model"] == "6dof" and s["n_failed_solves"] == 0
    assert abs(s["gear_tracking_error_steady_mean_rad"]) <= 0.05
    assert abs(s["final_gear_speed_rad_per_s"] - 400.0 * 23 / 46) < 0.5
