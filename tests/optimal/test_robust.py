"""Robust gain tuning (gearctl.optimal.robust) against a closed-form min-max / mean."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.optimize as so

from gearctl.errors import InputError
from gearctl.optimal import ideal_error_window
from gearctl.optimal.robust import plant_set, tune_gains_robust

#: Two "plants": ideal 2nd-order error dynamics with different state/input weights.
PLANTS = [([1.0, 0.0], 0.01), ([0.0, 1.0], 1.0)]
K_REF = np.array([1.0, 2.0])


def _closed_form(K, q, rho):
    """trace(P_K) of the infinite-horizon cost, P_K from the Lyapunov equation (no simulation)."""
    A = np.array([[0.0, 1.0], [-K[0], -K[1]]])
    Kr = np.asarray(K).reshape(1, 2)
    P = sl.solve_continuous_lyapunov(A.T, -(np.diag(q) + rho * Kr.T @ Kr))
    return float(np.trace(P))


def _normalised(K):
    return np.array([_closed_form(K, q, r) / _closed_form(K_REF, q, r) for q, r in PLANTS])


@pytest.fixture(scope="module")
def windows():
    return [ideal_error_window(2, q, r, t_end=15.0, dt=1e-2, reference_gains=K_REF) for q, r in PLANTS]


@pytest.mark.parametrize("kind", ["worst", "mean"])
def test_robust_optimum_matches_a_dense_closed_form_search(windows, kind):
    res = tune_gains_robust(windows, objective=kind, margin=0.0, box=30.0, quiet=True)
    assert res.stats.success, res.stats.status
    agg = np.max if kind == "worst" else np.mean
    # independent reference: the closed-form (Lyapunov) objective minimised by Nelder-Mead on
    # log K from a coarse grid's best point (no simulation, no gradient)
    pts = [np.exp([a, b]) for a in np.linspace(-3.0, 3.0, 13) for b in np.linspace(-2.5, 4.0, 13)]
    start = min(pts, key=lambda K: agg(_normalised(K)))
    nm = so.minimize(lambda z: agg(_normalised(np.exp(z))), np.log(start), method="Nelder-Mead",
                     options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 4000})
    best = float(nm.fun)
    # the windows are finite (15 s) and RK4: J agrees with the closed form to ~1e-3
    assert res.objective == pytest.approx(best, rel=5e-3)
    assert agg(_normalised(res.gains)) == pytest.approx(res.objective, rel=5e-3)
    # the robust optimum is no worse on the set than the nominal (plant 0) optimum
    assert res.objective <= res.objective_nominal + 1e-9
    if kind == "worst":  # the min-max sits where both plants are equally bad (an active epigraph)
        assert res.per_plant[0] == pytest.approx(res.per_plant[1], rel=5e-3)
    assert len(res.summary()["per_plant"]) == 2


def test_plant_set_validation():
    assert len(plant_set(scales=(0.8, 1.2), phases=(0.0, 0.01), models=(None, "iso6336"))) == 8
    with pytest.raises(InputError, match="stiffness_scale"):
        plant_set(scales=(0.0,))
    with pytest.raises(InputError, match="phase"):
        plant_set(phases=(4.0,))
    with pytest.raises(InputError, match="model"):
        plant_set(models=("nope",))
