"""``gearctl optimize gains``: JSON keys, one-line errors with exit status 2."""

from __future__ import annotations

import json

import pytest

from gearctl.cli import main

SHORT = ["--t-settle", "2ms", "--t-step", "6ms", "--t-end", "12ms", "--dt", "10us",
         "--controller-stiffness", "harmonics:5"]


def test_optimize_gains_json_has_the_issue_keys(capsys):
    status = main(["optimize", "gains", "--controller", "pinion", "--json", "-q", "--grid", "2",
                   *SHORT])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    for key in ("gains", "objective", "objective_grid_best", "n_simulations",
                "n_simulations_grid", "solver_status"):
        assert key in out
    assert len(out["gains"]) == 2
    assert out["solver_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert out["objective"] <= out["objective_reference"]
    assert out["n_simulations_grid"] <= 4 and out["n_simulations"] >= 2


@pytest.mark.parametrize("flags,words", [
    (["--t-end", "0"], "--t-end"),
    (["--t-step", "6.0005ms"], "multiple of the step"),
    (["--weights", "1,-1,1"], "must be >= 0"),
    (["--weights", "1,1"], "3 values"),
    (["--box", "0.5"], "--box must be > 1"),
])
def test_optimize_gains_bad_input_is_one_line_exit_2(capsys, flags, words):
    args = list(SHORT)
    for i in range(0, len(flags), 2):
        if flags[i] in args:
            args[args.index(flags[i]) + 1] = flags[i + 1]
        else:
            args += flags[i:i + 2]
    status = main(["optimize", "gains", "--controller", "gear", "-q", *args])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert err.startswith("error: ") and "\n" not in err
    assert words in err


def test_optimize_gains_solver_failure_is_reported_not_ok(capsys):
    status = main(["optimize", "gains", "--controller", "pinion", "--json", "-q", "--grid", "0",
                   "--max-iter", "1", *SHORT])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert status == 1
    assert out["solver_status"] == "Maximum_Iterations_Exceeded"
    assert out["solver"]["success"] is False
    assert "no optimum" in captured.err and "Maximum_Iterations_Exceeded" in captured.err


def test_optimize_reference_writes_a_profile_simulate_can_use(tmp_path, capsys):
    import numpy as np

    from gearctl.sim.reference import AccelerationProfile

    out = tmp_path / "ref.csv"
    status = main(["optimize", "reference", "--json", "-q", "--intervals", "30", "--out", str(out)])
    s = json.loads(capsys.readouterr().out)
    assert status == 0 and s["solver_status"] == "Solve_Succeeded"
    assert s["jerk_integral_rad2_per_s5"] < s["thesis_profile"]["jerk_integral_rad2_per_s5"]
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    prof = AccelerationProfile(tuple(data[:, 0]), tuple(data[:, 1]), 1.0)
    assert prof.evaluate(3.0, order=1) == pytest.approx(400.0, rel=1e-6)
    assert prof.evaluate(5.0, order=2) == pytest.approx(0.0, abs=1e-6)


def test_optimize_reference_unreachable_target_is_one_line_exit_2(capsys):
    status = main(["optimize", "reference", "-q", "--duration", "0.5", "--torque-limit", "10.9"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and "\n" not in err and "it takes at least" in err


def test_optimize_gains_robust_bad_set_is_one_line_exit_2(capsys):
    assert main(["optimize", "gains", "--robust", "--scales", "0.8,-1", "-q", *SHORT]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "--scales" in err
