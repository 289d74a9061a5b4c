"""Robust gain tuning over a set of plants (issue 16.3, robust variant).

Each plant of the set is one :class:`~gearctl.optimal.gains.GainWindow` (the same simulated
window: steady at speed, then an unknown load step) whose *true plant* differs from the nominal
one while the law's model stays the nominal one:

* ``stiffness_scale`` s: the plant's mesh stiffness curve multiplied by s;
* ``phase`` phi [rad]: the law's stiffness model runs phi ahead of the plant's mesh angle (the
  ``phase:`` controller-stiffness spec, a mesh-phase error of the law);
* ``damping_ratio`` zeta: the mesh damping of plant *and* law model (gearctl's scenario has one
  damping ratio for both; the law then knows it);
* ``model``: the plant's stiffness model ('fe', 'iso6336', ...), the law keeping the nominal one.

J_i(K) is the window's objective on plant i, normalised by plant i's own terms at the reference
gains (so J_i(K_ref) = sum of the weights on every plant). Two robust objectives:

* ``'worst'``: the epigraph form min t s.t. J_i(x) <= t for every plant i (x = log K);
* ``'mean'``: min (1/n) sum_i J_i(x);

both under the same pole-region (Hurwitz) constraints and box as :func:`tune_gains`, solved by
IPOPT with exact reverse-mode gradients of every J_i. :func:`tune_gains_robust` also tunes on the
nominal plant alone and evaluates that optimum on every plant, so the robust optimum is compared
with the nominal one on the same set.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_positive
from gearctl.errors import InputError, SolverError
from gearctl.optimal.gains import (
    IPOPT_OK,
    GainWindow,
    SolverStats,
    _check_weights,
    _CountedObjective,
    _feasible,
    pole_region_scaled,
    tune_gains,
)

__all__ = ["OBJECTIVES", "PlantVariant", "RobustTuningResult", "plant_set", "robust_windows",
           "tune_gains_robust"]

OBJECTIVES = ("worst", "mean")


@dataclass(frozen=True)
class PlantVariant:
    """One plant of the robust set (module docstring); None = the nominal value."""

    stiffness_scale: float = 1.0
    phase: float = 0.0
    damping_ratio: float | None = None
    model: str | None = None

    def label(self) -> str:
        """Short text naming the deviations from the nominal plant."""
        parts = []
        if self.stiffness_scale != 1.0:
            parts.append(f"k x{self.stiffness_scale:g}")
        if self.phase:
            parts.append(f"phase {self.phase:g} rad")
        if self.damping_ratio is not None:
            parts.append(f"zeta {self.damping_ratio:g}")
        if self.model is not None:
            parts.append(f"plant {self.model}")
        return ", ".join(parts) or "nominal"

    def summary(self) -> dict[str, Any]:
        """JSON-able form."""
        return {"stiffness_scale": self.stiffness_scale, "phase_rad": self.phase,
                "damping_ratio": self.damping_ratio, "model": self.model, "label": self.label()}


def plant_set(scales: Sequence[float] = (1.0,), phases: Sequence[float] = (0.0,),
              damping_ratios: Sequence[float | None] = (None,),
              models: Sequence[str | None] = (None,)) -> list[PlantVariant]:
    """Every combination of the given deviations (a full factorial set).

    Parameters
    ----------
    scales : floats > 0
        Stiffness scale factors [-].
    phases : floats
        Mesh-phase errors of the law's model [rad], |phi| <= pi.
    damping_ratios : floats in [0, 1) or None
        Mesh damping ratios [-] (None: the window's).
    models : str or None
        Plant stiffness models (None: the nominal one).
    """
    from gearctl.registry import STIFFNESS_MODELS

    out = []
    for s in scales:
        check_positive("stiffness_scale", s)
        if not 0.1 <= float(s) <= 10.0:
            raise InputError(f"'stiffness_scale' must be in [0.1, 10] [-] (got {s!r})")
    for p in phases:
        if not (math.isfinite(float(p)) and abs(float(p)) <= math.pi):
            raise InputError(f"'phase' must be in [-pi, pi] rad (got {p!r})")
    for z in damping_ratios:
        if z is not None and not 0.0 <= float(z) < 1.0:
            raise InputError(f"'damping_ratio' must be in [0, 1) [-] (got {z!r})")
    for m in models:
        if m is not None:
            check_in("model", m, STIFFNESS_MODELS.names())
    for s, p, z, m in itertools.product(scales, phases, damping_ratios, models):
        out.append(PlantVariant(float(s), float(p), None if z is None else float(z), m))
    if not out:
        raise InputError("the plant set is empty")
    if len(out) > 64:
        raise InputError(f"the plant set has {len(out)} plants; at most 64")
    return out


def robust_windows(controller: str, variants: Sequence[PlantVariant], *,
                   plant_model: str | None = None, controller_stiffness: str = "harmonics:10",
                   pair: Any = None, **window_kwargs: Any) -> list[GainWindow]:
    """One :class:`GainWindow` per plant variant; the law's model is the nominal one in all.

    ``window_kwargs`` go to :meth:`GainWindow.from_scenario` (``t_settle``, ``t_step``,
    ``t_end``, ``dt``, ``speed``, ``load_step``, ``damping_ratio``, ``load`` ...).
    """
    import warnings

    from gearctl import defaults
    from gearctl.stiffness import mesh_stiffness

    if pair is None:
        from gearctl.catalog import default_pair

        pair = default_pair()
    nominal_model = plant_model or defaults.PLANT_MODEL
    curves: dict[str, Any] = {}

    def curve(model: str) -> Any:
        if model not in curves:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                curves[model] = mesh_stiffness(pair, model=model)
        return curves[model]

    out = []
    for v in variants:
        kw = dict(window_kwargs)
        spec = controller_stiffness
        if v.phase:
            spec = f"{spec},phase:{v.phase!r}" if spec != "full" else f"phase:{v.phase!r}"
        if v.damping_ratio is not None:
            kw["damping_ratio"] = v.damping_ratio
        plant_curve = curve(v.model or nominal_model)
        if v.stiffness_scale != 1.0:
            plant_curve = plant_curve.scaled(v.stiffness_scale)
        win = GainWindow.from_scenario(controller, pair=pair, plant_stiffness=plant_curve,
                                       controller_stiffness_curve=curve(nominal_model),
                                       controller_stiffness=spec, **kw)
        win.info["plant_variant"] = v.summary()
        out.append(win)
    return out


@dataclass
class RobustTuningResult:
    """Robust gains beside the nominal optimum, both evaluated on every plant of the set.

    Attributes
    ----------
    law : str
    objective_kind : str
        'worst' or 'mean'.
    gains : ndarray
        The robust optimum [K0..K_{n-1}].
    gains_nominal : ndarray
        The optimum on the nominal plant (the first of the set).
    per_plant, per_plant_nominal : ndarray (n_plants,)
        J_i at the robust / nominal optimum (re-simulated) [-].
    objective, objective_nominal : float
        The robust objective (worst or mean of J_i) at the robust / nominal optimum [-].
    objective_reference : float
        J_i at the reference gains (the same on every plant: the sum of the weights) [-].
    variants : list of PlantVariant
    stats, stats_nominal : SolverStats
    n_simulations : int
        Simulated windows of the robust optimiser (all plants together).
    n_simulations_nominal : int
    poles : ndarray
        Error poles at the robust optimum [rad/s].
    """

    law: str
    objective_kind: str
    gains: np.ndarray
    gains_nominal: np.ndarray
    per_plant: np.ndarray
    per_plant_nominal: np.ndarray
    objective: float
    objective_nominal: float
    objective_reference: float
    variants: list[PlantVariant]
    stats: SolverStats
    stats_nominal: SolverStats
    n_simulations: int
    n_simulations_nominal: int
    poles: np.ndarray
    weights: np.ndarray
    wall_time_s: float
    window: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (units in the keys)."""
        return {
            "controller": self.law, "robust_objective": self.objective_kind,
            "gains": self.gains.tolist(), "objective": self.objective,
            "gains_nominal": self.gains_nominal.tolist(),
            "objective_of_nominal_gains": self.objective_nominal,
            "objective_reference": self.objective_reference,
            "per_plant": [{**v.summary(), "objective_robust": float(a), "objective_nominal_gains": float(b)}
                          for v, a, b in zip(self.variants, self.per_plant, self.per_plant_nominal)],
            "n_plants": len(self.variants), "n_simulations": self.n_simulations,
            "n_simulations_nominal": self.n_simulations_nominal,
            "solver_status": self.stats.status, "solver": self.stats.summary(),
            "solver_nominal": self.stats_nominal.summary(),
            "poles_rad_per_s": [[float(p.real), float(p.imag)] for p in self.poles],
            "weights": self.weights.tolist(), "wall_time_s": self.wall_time_s,
            "window": self.window,
        }

    def plot(self, ax: Any = None) -> Any:
        """J_i per plant at the reference gains, the nominal optimum and the robust optimum."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7, 3.5))
        x = np.arange(len(self.variants))
        ax.bar(x - 0.27, np.full(x.size, self.objective_reference), 0.27, label="reference gains")
        ax.bar(x, self.per_plant_nominal, 0.27, label="nominal optimum")
        ax.bar(x + 0.27, self.per_plant, 0.27, label=f"robust ({self.objective_kind})")
        ax.set_xticks(x, [v.label() for v in self.variants], rotation=30, ha="right")
        ax.set_ylabel("J on the plant [-]")
        ax.set_title(f"{self.law} law: robust gains ({self.stats.status})")
        ax.legend()
        return ax


def _aggregate(values: np.ndarray, kind: str) -> float:
    return float(np.max(values)) if kind == "worst" else float(np.mean(values))


def tune_gains_robust(windows: Sequence[GainWindow], weights: Sequence[float] | None = None, *,
                      objective: str = "worst", margin: float = 0.05, fastest: float | None = None,
                      box: float = 10.0, max_iter: int = 60, tol: float = 1e-4,
                      allow_failure: bool = False, variants: Sequence[PlantVariant] | None = None,
                      quiet: bool | None = None) -> RobustTuningResult:
    """Robust gains over ``windows`` (module docstring); ``windows[0]`` is the nominal plant.

    Parameters
    ----------
    windows : sequence of GainWindow
        From :func:`robust_windows` (same law and gains count).
    objective : str
        'worst' (epigraph) or 'mean'.
    margin, fastest, box, max_iter, tol, allow_failure
        As :func:`~gearctl.optimal.gains.tune_gains`.

    Raises
    ------
    SolverError
        IPOPT reported no optimum (status in the message) unless ``allow_failure``.
    """
    import casadi as ca

    from gearctl._progress import say

    if not windows:
        raise InputError("'windows' must hold at least one plant")
    kind = check_in("objective", objective, OBJECTIVES)
    law = windows[0].law
    n = windows[0].n_gains
    for win in windows:
        if win.law != law or win.n_gains != n:
            raise InputError("every window of the robust set must be of the same law")
    names = windows[0].term_names
    w = _check_weights(np.ones(len(names)) if weights is None else weights, names)
    box = check_positive("box", box)
    if box <= 1:
        raise InputError(f"'box' must be > 1 [-] (got {box!r})")
    if fastest is None and "dt_s" in windows[0].info:
        fastest = 0.5 / float(windows[0].info["dt_s"])
    margin = check_positive("margin", margin, "rad/s", allow_zero=True)
    t_wall = time.perf_counter()
    say(f"nominal optimum of the {law} law, then the robust one over {len(windows)} plants",
        quiet=quiet)
    nominal = tune_gains(windows[0], w, margin=margin, fastest=fastest, box=box, grid=0,
                         max_iter=max_iter, tol=tol, allow_failure=True, quiet=True)
    K_ref = windows[0].reference_gains
    x_ref = np.log(K_ref)
    lo, hi = x_ref - math.log(box), x_ref + math.log(box)
    x = ca.MX.sym("x", n)
    counted = [_CountedObjective(win, w) for win in windows]
    Js = [c.callback(x) for c in counted]
    cons = pole_region_scaled(ca.exp(x), K_ref, margin, fastest)
    J_ref = float(np.sum(w))
    # start from the better (by the robust objective) of the reference gains and the nominal
    # optimum: the nominal optimum can be far worse than the defaults on another plant
    x0 = x_ref.copy()
    xn = np.clip(np.log(nominal.gains), lo, hi)
    if _feasible(np.exp(xn), margin, fastest):
        Jn = _aggregate(np.array([float(c.evaluate(xn)[0]) for c in counted]), kind)
        if Jn < J_ref:
            x0 = xn
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": int(max_iter), "ipopt.tol": float(tol),
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.acceptable_tol": 10 * float(tol), "ipopt.acceptable_iter": 5}
    if kind == "worst":
        tvar = ca.MX.sym("t")
        z = ca.vertcat(x, tvar)
        g = ca.vertcat(cons, *[tvar - J for J in Js])  # J_i <= t  <=>  t - J_i >= 0
        J0 = [float(c.evaluate(x0)[0]) for c in counted]
        z0 = np.concatenate([x0, [1.001 * max(J0)]])
        lbz = np.concatenate([lo, [0.0]])
        ubz = np.concatenate([hi, [np.inf]])
        nlp = {"x": z, "f": tvar, "g": g}
    else:
        z = x
        z0, lbz, ubz = x0, lo, hi
        nlp = {"x": z, "f": sum(Js) / len(Js), "g": cons}
    solver = ca.nlpsol("robust_gain_tuning", "ipopt", nlp, opts)
    t0 = time.perf_counter()
    sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=0.0, ubg=ca.inf)
    wall = time.perf_counter() - t0
    st = solver.stats()
    status = str(st.get("return_status", "unknown"))
    stats = SolverStats("ipopt", status, status in IPOPT_OK, int(st.get("iter_count", -1)), wall)
    n_sim = sum(len(c.history) for c in counted)
    if not stats.success and not allow_failure:
        raise SolverError(f"IPOPT did not converge on the robust problem: status {status} after "
                          f"{stats.iterations} iterations ({n_sim} simulated windows)")
    K = np.exp(np.asarray(sol["x"]).ravel()[:n])
    per = np.array([win.objective(K, w) for win in windows])
    K0 = np.exp(x0)
    per0 = np.array([win.objective(K0, w) for win in windows])
    if not stats.success and _aggregate(per0, kind) < _aggregate(per, kind):
        # a failed solve that ended worse than it started: keep the start (said in the status)
        K, per = K0, per0
        stats = SolverStats("ipopt", f"{status} (ended above its start; the start is returned)",
                            False, stats.iterations, stats.wall_time_s)
    per_nom = np.array([win.objective(nominal.gains, w) for win in windows])
    if variants is None:
        variants = [PlantVariant(**{k: v for k, v in win.info.get("plant_variant", {}).items()
                                    if k in ("stiffness_scale", "damping_ratio", "model")},
                                 phase=win.info.get("plant_variant", {}).get("phase_rad", 0.0))
                    for win in windows]
    return RobustTuningResult(
        law=law, objective_kind=kind, gains=K, gains_nominal=nominal.gains, per_plant=per,
        per_plant_nominal=per_nom, objective=_aggregate(per, kind),
        objective_nominal=_aggregate(per_nom, kind), objective_reference=J_ref,
        variants=list(variants), stats=stats, stats_nominal=nominal.stats, n_simulations=n_sim,
        n_simulations_nominal=nominal.n_simulations, poles=np.roots([1.0, *K[::-1]]), weights=w,
        wall_time_s=time.perf_counter() - t_wall, window=windows[0].info)
