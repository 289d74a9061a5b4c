"""``gearctl margins`` on the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gearctl.cli import main


def test_margins_json_keys(capsys):
    assert main(["margins", "--controller", "baseline", "--speed", "400rad/s", "--sample-time",
                 "100us", "--delay", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("gain_margin_dB", "phase_margin_deg", "delay_margin_s", "crossover_rad_per_s"):
        assert isinstance(out[key], float)
    # the baseline crosses over near its rigid-servo 40 rad/s and keeps ~90 deg
    assert 39.0 < out["crossover_rad_per_s"] < 41.0 and out["phase_margin_deg"] > 85.0
    assert out["sample_time_s"] == pytest.approx(1e-4) and out["delay_samples"] == 1


def test_margins_text_and_plot(tmp_path, capsys):
    fig = tmp_path / "m.png"
    assert main(["margins", "--controller", "baseline", "--mesh-angle", "3deg", "--plot", str(fig)]) == 0
    text = capsys.readouterr().out
    assert "frozen at 0.05236" in text.replace("0.0523599", "0.05236") and "phase margin" in text
    assert fig.stat().st_size > 10_000


@pytest.mark.parametrize("argv, message", [
    (["--delay", "1"], "needs --sample-time"),
    (["--sample-time", "-1us"], "'--sample-time' must be > 0 s"),
    (["--sample-time", "100us", "--delay", "2"], "'--delay' must be <= 1"),
    (["--mesh-angle", "sideways"], "'--mesh-angle'"),
    (["--time-delay", "-1us"], "'--time-delay' must be >= 0 s"),
    (["--time-delay", "10us", "--sample-time", "100us"], "'--time-delay' is for the continuous loop"),
    (["--time-delay", "10us", "--pade-order", "0"], "'--pade-order' must be >= 1"),
])
def test_margins_bad_input(argv, message, capsys):
    assert main(["margins", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and "\n" not in err


def test_margins_time_delay_lowers_the_phase_margin_by_wc_tau(capsys):
    """An all-pass delay keeps |L| (the same crossover) and lowers the phase by w_c tau there;
    the Pade-5 model agrees with the exact one to well below a degree at this w_c tau."""
    base = ["margins", "--controller", "baseline", "--json"]
    assert main(base) == 0
    ref = json.loads(capsys.readouterr().out)
    assert main([*base, "--time-delay", "2ms"]) == 0
    ex = json.loads(capsys.readouterr().out)
    assert main([*base, "--time-delay", "2ms", "--delay-model", "pade"]) == 0
    pa = json.loads(capsys.readouterr().out)
    wc = ref["crossover_rad_per_s"]
    assert ex["crossover_rad_per_s"] == pytest.approx(wc, rel=1e-9)
    assert ex["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"] - np.degrees(wc * 2e-3),
                                                   abs=1e-6)
    assert ex["delay_margin_s"] == pytest.approx(ref["delay_margin_s"] - 2e-3, rel=1e-6)
    assert pa["phase_margin_deg"] == pytest.approx(ex["phase_margin_deg"], abs=0.1)
    assert ex["delay_model"] == "exact" and pa["pade_order"] == 5
