"""`gearctl simulate` with the digital-drive flags runs the sampled loop (issue 15.8)."""

from __future__ import annotations

import json

import pytest

from gearctl.cli import main


def test_simulate_with_a_sample_time_runs_the_sampled_loop(capsys):
    status = main(["-q", "simulate", "--controller", "baseline", "--integrator", "rk4", "--t-end", "0.02s",
                   "--sample-time", "100us", "--delay", "1", "--torque-limit", "30N*m", "--json"])
    assert status == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sample_rate_Hz"] == 10000.0
    assert out["drive"]["delay_samples"] == 1 and out["drive"]["torque_limit_N_m"] == 30.0
    assert out["peak_input_torque_N_m"] <= 30.0 + 1e-12


def test_simulate_refuses_a_bad_sample_time_in_one_line(capsys):
    assert main(["simulate", "--t-end", "0.02s", "--sample-time", "-1us"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: '--sample-time' must be > 0 s")


@pytest.mark.parametrize("argv, message", [
    (["--sample-time", "1.5us"], "'--sample-time' must be a whole multiple of the integration step"),
    (["--sample-time", "0s"], "'--sample-time' must be > 0 s"),
    (["--sample-time", "100us", "--delay", "-1"], "'--delay' must be >= 0"),
    (["--sample-time", "100us", "--encoder-counts", "3"], "'--encoder-counts' must be >= 4"),
    (["--sample-time", "100us", "--torque-limit", "-3N*m"], "'--torque-limit' must be > 0 N*m"),
    (["--sample-time", "100us", "--torque-rate-limit", "-1"], "'--torque-rate-limit' must be > 0"),
    (["--sample-time", "100us", "--current-bandwidth", "-2kHz"], "'--current-bandwidth' must be > 0 Hz"),
    (["--sample-time", "100us", "--speed-filter", "-1kHz"], "'--speed-filter' must be > 0 Hz"),
    (["--sample-time", "100us", "--controller", "baseline", "--observer", "ekf"],
     "not used by the baseline law"),
    (["--sample-time", "100us", "--controller", "gear", "--estimate-load"], "needs an observer"),
])
def test_simulate_bad_drive_input_is_one_line_exit_2(argv, message, capsys):
    """Issue 15's bad inputs through the whole command: one line `error: ...`, exit 2."""
    assert main(["simulate", "--integrator", "rk4", "--dt", "1us", "--t-end", "0.01s", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
