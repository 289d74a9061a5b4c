"""Thinning a long line for drawing (gearctl.report.plot_spectrum.envelope): every run's extremes
survive, in order; short lines are untouched."""

from __future__ import annotations

import itertools

import numpy as np

from gearctl.report.plot_spectrum import envelope


def test_envelope_keeps_every_runs_extremes_in_order():
    rng = np.random.default_rng(3)
    n, bins = 130_001, 500
    x = np.linspace(0.0, 6.0, n)
    y = np.exp(rng.normal(size=n)) * (1 + 100 * (np.abs(x - np.round(x)) < 1e-3))  # peaks at orders
    xs, ys = envelope(x, y, bins)
    assert xs.size <= 2 * bins and np.all(np.diff(xs) > 0)
    assert ys.max() == y.max() and ys.min() == y.min()
    edges = np.linspace(0, n, bins + 1).astype(int)
    for a, b in itertools.pairwise(edges):  # each run's min and max are among the kept points
        inside = (xs >= x[a]) & (xs <= x[b - 1])
        assert ys[inside].max() == y[a:b].max() and ys[inside].min() == y[a:b].min()
    # every kept point is a point of the line
    assert np.all(np.isin(xs, x))
    short_x, short_y = x[:900], y[:900]
    sx, sy = envelope(short_x, short_y, bins)
    assert sx is short_x or np.array_equal(sx, short_x)
    assert np.array_equal(sy, short_y)
