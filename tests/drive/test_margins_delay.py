"""A continuous time delay in the margins: exact (e^{-j w tau}) and Pade, against closed forms."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from gearctl.drive.margins import margins_of
from gearctl.errors import InputError

K, TAU = 2.0, 0.25  # L(s) = K e^{-s tau} / s: crossover K, phase -90 deg - K tau


def closed_form():
    """|L| = 1 at w_c = K, PM = 90 deg - K tau; phase -180 deg at w = pi/(2 tau), GM there =
    pi/(2 K tau); the delay margin left = pi/(2K) - tau."""
    return {"wc": K, "pm": 90.0 - math.degrees(K * TAU), "w180": math.pi / (2 * TAU),
            "gm": math.pi / (2 * K * TAU), "dm": math.pi / (2 * K) - TAU}


def test_exact_delay_matches_the_closed_form():
    m = margins_of(ct.tf([K], [1, 0]), time_delay=TAU, delay_model="exact")
    c = closed_form()
    assert m.crossover == pytest.approx(c["wc"], rel=1e-10)
    assert m.phase_margin == pytest.approx(c["pm"], rel=1e-9)
    assert m.phase_crossover == pytest.approx(c["w180"], rel=1e-9)
    assert m.gain_margin == pytest.approx(c["gm"], rel=1e-9)
    assert m.delay_margin == pytest.approx(c["dm"], rel=1e-9)
    assert m.closed_loop_stable  # K tau = 0.5 < pi/2 (Pade-10 poles)
    s = m.summary()
    assert s["time_delay_s"] == TAU and s["delay_model"] == "exact"
    # the frequency response carries the delay
    w, L = m.frequency_response(np.array([1.0, 3.0]))
    assert np.allclose(L, K / (1j * w) * np.exp(-1j * w * TAU), rtol=1e-12)


def test_pade_converges_to_the_exact_delay():
    c = closed_form()
    errs = []
    for order in (1, 3, 6):
        m = margins_of(ct.tf([K], [1, 0]), time_delay=TAU, delay_model="pade", pade_order=order)
        errs.append(abs(m.gain_margin - c["gm"]) / c["gm"])
        # all-pass: the crossover and hence the phase margin at it are nearly exact already
        assert m.crossover == pytest.approx(c["wc"], rel=1e-9)
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-6


def test_an_exact_delay_beyond_the_margin_destabilises():
    tau = 0.9 * math.pi / (2 * K) + 0.2  # beyond pi/(2K)
    m = margins_of(ct.tf([K], [1, 0]), time_delay=tau)
    assert not m.closed_loop_stable and m.delay_margin == 0.0 and m.phase_margin < 0


def test_time_delay_refused_on_a_sampled_loop_and_bad_values():
    with pytest.raises(InputError, match="continuous loops"):
        margins_of(ct.c2d(ct.tf([K], [1, 0]), 0.01), time_delay=0.01)
    with pytest.raises(InputError, match="'time_delay' must be >= 0 s"):
        margins_of(ct.tf([K], [1, 0]), time_delay=-1.0)
    with pytest.raises(InputError, match="'delay_model' must be one of"):
        margins_of(ct.tf([K], [1, 0]), time_delay=0.1, delay_model="smith")
