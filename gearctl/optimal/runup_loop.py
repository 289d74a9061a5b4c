"""Optimal run-up with a law in the loop through the nonlinear plant (issue 16.2, closed loop).

The reference acceleration from rest to ``speed`` in ``duration`` is piecewise linear on
``n_intervals`` equal intervals (an :class:`~gearctl.sim.reference.AccelerationProfile` with
gain 1), zero at both ends; its interior node values are ``speed/h * softmax(z)`` so every
candidate is positive and reaches exactly ``speed`` (the trapezoid integral of the nodes). With
6 intervals the thesis ramp (200 rad/s^3 for 1 s, 200 rad/s^2 for 1 s, down in 1 s) is one
point of the family (nodes 0, 100, 200, 200, 200, 100, 0 rad/s^2) and the start.

Each candidate is simulated by :func:`gearctl.sim.cases.simulate` (the law of ``controller`` in
the loop, the true piecewise plant, load case ``case``) over [0, duration + settle] and scored:

* ``"ripple"``: the RMS of the gear-speed ripple (the 100 Hz high-pass of the gear speed error,
  the laws' definition) over the whole run, the run-up included [rad/s];
* ``"dynamic-factor"``: the largest mesh force over the whole run divided by the static mesh
  force T2_nominal / rb2 [-].

Limits |T1_rigid| <= torque_limit (T1_rigid = J alpha + T2/i at the nodes) and |jerk| <=
jerk_limit enter as a quadratic penalty (reported: the result says whether they hold). The
optimiser is derivative-free (Nelder-Mead on z, ``max_evaluations`` simulations): every
evaluation is a full compiled simulation, and exact derivatives through 10^5-10^6 steps of
``simulate`` are not available through its API. Nelder-Mead never returns a point worse than its
start, so the result is at least as good as the thesis ramp *on this objective at this step*;
:func:`compare_runups` re-simulates both at a finer step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearctl._validate import check_in, check_int, check_positive
from gearctl.errors import InputError
from gearctl.optimal.gains import SolverStats

__all__ = ["LOOP_OBJECTIVES", "LoopRunUpResult", "compare_runups", "optimal_runup_in_loop",
           "thesis_nodes"]

LOOP_OBJECTIVES = ("ripple", "dynamic-factor")


def thesis_nodes(speed: float, duration: float, n_intervals: int) -> np.ndarray:
    """Node accelerations of the thesis-shaped ramp (thirds: up, hold, down) on the grid [rad/s^2]."""
    t = np.linspace(0.0, duration, n_intervals + 1)
    a_max = speed / (2.0 * duration / 3.0)
    tr = duration / 3.0
    return a_max * np.clip(np.minimum(t / tr, (duration - t) / tr), 0.0, 1.0)


def _profile(nodes: np.ndarray, duration: float) -> Any:
    from gearctl.sim.reference import AccelerationProfile

    t = np.linspace(0.0, duration, nodes.size)
    return AccelerationProfile(tuple(t.tolist()), tuple(float(v) for v in nodes), 1.0)


def _nodes_from_z(z: np.ndarray, speed: float, h: float) -> np.ndarray:
    e = np.exp(z - np.max(z))
    interior = speed / h * e / np.sum(e)
    return np.concatenate([[0.0], interior, [0.0]])


@dataclass
class LoopRunUpResult:
    """An optimised run-up reference beside the thesis ramp on the same objective."""

    nodes_t: np.ndarray
    nodes_alpha: np.ndarray
    objective_name: str
    objective: float
    objective_thesis: float
    n_simulations: int
    stats: SolverStats
    limits_respected: bool
    info: dict[str, Any] = field(default_factory=dict)

    def profile(self) -> Any:
        """The optimised reference as an AccelerationProfile (gain 1)."""
        return _profile(self.nodes_alpha, float(self.nodes_t[-1]))

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (units in the keys)."""
        return {"objective": self.objective_name, "objective_value": self.objective,
                "objective_thesis_ramp": self.objective_thesis,
                "improvement_relative": 1.0 - self.objective / self.objective_thesis,
                "nodes_t_s": self.nodes_t.tolist(), "nodes_alpha_rad_per_s2": self.nodes_alpha.tolist(),
                "n_simulations": self.n_simulations, "limits_respected": self.limits_respected,
                "solver_status": self.stats.status, "solver": self.stats.summary(), **self.info}

    def to_csv(self, path: Any) -> Any:
        """Write t_s, alpha_rad_per_s2 (the AccelerationProfile breakpoints, gain 1) atomically."""
        from gearctl._io import atomic_write_text

        rows = ["t_s,alpha_rad_per_s2"] + [f"{t!r},{a!r}" for t, a in
                                           zip(self.nodes_t.tolist(), self.nodes_alpha.tolist())]
        return atomic_write_text(path, "\n".join(rows) + "\n")

    def plot(self, ax: Any = None) -> Any:
        """The optimised and the thesis acceleration."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3.5))
        T = float(self.nodes_t[-1])
        ax.plot(self.nodes_t, thesis_nodes(float(self.info["speed_rad_per_s"]), T,
                                           self.nodes_t.size - 1), "--", label="thesis ramp")
        ax.plot(self.nodes_t, self.nodes_alpha, label=f"optimised ({self.objective_name})")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("alpha1_ref [rad/s^2]")
        ax.legend()
        return ax


def _score(result: Any, objective: str, static_force: float) -> float:
    if objective == "ripple":
        return float(result.window_rms("ripple", steady=False))
    return float(result.window_extremes("mesh_force", steady=False)[1]) / static_force


def optimal_runup_in_loop(speed: float = 400.0, duration: float = 3.0, *,
                          objective: str = "ripple", controller: str = "gear", case: int = 1,
                          n_intervals: int = 6, settle: float = 0.5, dt: float = 1e-5,
                          torque_limit: float | None = None, jerk_limit: float | None = None,
                          max_evaluations: int = 40, controller_stiffness: str = "harmonics:10",
                          quiet: bool | None = None, **scenario_kwargs: Any) -> LoopRunUpResult:
    """Optimise the run-up shape on ``objective`` with ``controller`` in the loop (module docstring).

    Parameters
    ----------
    speed : float
        Target pinion speed [rad/s] (> 0).
    duration : float
        Run-up time [s] (> 0).
    objective : str
        'ripple' or 'dynamic-factor'.
    controller : str
        The law in the loop ('baseline', 'pinion', 'gear').
    n_intervals : int
        Intervals of the piecewise-linear acceleration (3..24; 6 contains the thesis ramp).
    settle : float
        Simulated time after the run-up [s] (>= 0).
    dt : float
        RK4 step of the simulations [s].
    torque_limit, jerk_limit : float, optional
        |T1_rigid| [N*m] and |jerk| [rad/s^3] limits (penalised).
    max_evaluations : int
        Simulations allowed (>= 2).

    Raises
    ------
    InputError
        Bad values; limits the target cannot meet in ``duration`` (the closed-form minimum time
        is in the message).
    """
    from scipy.optimize import minimize

    from gearctl._progress import say
    from gearctl.optimal.runup import minimum_time
    from gearctl.sim.cases import scenario, simulate

    speed = check_positive("speed", speed, "rad/s")
    duration = check_positive("duration", duration, "s")
    kind = check_in("objective", objective, LOOP_OBJECTIVES)
    n = check_int("n_intervals", n_intervals, 3, 24)
    settle = check_positive("settle", settle, "s", allow_zero=True)
    max_ev = check_int("max_evaluations", max_evaluations, 2, 10_000)
    cfg0 = scenario(case=case, controller=controller, controller_stiffness=controller_stiffness,
                    t_end=duration + settle, dt=dt, **scenario_kwargs)
    pair = cfg0.pair
    ratio = float(pair.gear_ratio)
    J = pair.pinion.polar_moment_of_inertia + pair.gear.polar_moment_of_inertia / ratio**2
    T2 = float(cfg0.load.nominal)
    if torque_limit is not None:
        torque_limit = check_positive("torque_limit", torque_limit, "N*m")
        if torque_limit <= T2 / ratio:
            raise InputError(f"'torque_limit' = {torque_limit:g} N*m cannot even hold the load "
                             f"({T2 / ratio:.4g} N*m at the pinion)")
        t_min = minimum_time(speed, (torque_limit - T2 / ratio) / J, jerk_limit)
        if t_min > duration:
            raise InputError(f"infeasible: {speed:g} rad/s needs at least {t_min:.4g} s under the "
                             f"limits (got 'duration' = {duration:g} s)")
    if jerk_limit is not None:
        jerk_limit = check_positive("jerk_limit", jerk_limit, "rad/s^3")
        t_min = minimum_time(speed, math.inf, jerk_limit)
        if t_min > duration:
            raise InputError(f"infeasible: {speed:g} rad/s needs at least {t_min:.4g} s under the "
                             f"jerk limit (got 'duration' = {duration:g} s)")
    h = duration / n
    static_force = T2 / pair.gear.base_radius
    start = thesis_nodes(speed, duration, n)[1:-1]
    z0 = np.log(np.maximum(start, 1e-3 * np.max(start)))
    history: list[float] = []

    def violation(nodes: np.ndarray) -> float:
        v = 0.0
        if torque_limit is not None:
            v += float(np.sum(np.maximum(np.abs(J * nodes + T2 / ratio) - torque_limit, 0.0) ** 2))
        if jerk_limit is not None:
            v += float(np.sum(np.maximum(np.abs(np.diff(nodes)) / h - jerk_limit, 0.0) ** 2))
        return v

    def f(z: np.ndarray) -> float:
        nodes = _nodes_from_z(np.asarray(z, dtype=float), speed, h)
        res = simulate(cfg0.evolve(profile=_profile(nodes, duration)))
        val = _score(res, kind, static_force)
        history.append(val)
        say(f"run-up ({kind}) simulation {len(history)}/{max_ev}: {val:.6g}", quiet=quiet)
        return val * (1.0 + 1e3 * violation(nodes))

    t0 = time.perf_counter()
    J_thesis = f(z0)
    opt = minimize(f, z0, method="Nelder-Mead",
                   options={"maxfev": max_ev - 1, "xatol": 1e-3, "fatol": 1e-6 * J_thesis,
                            "initial_simplex": np.vstack([z0] + [z0 + 0.3 * np.eye(z0.size)[i]
                                                                 for i in range(z0.size)])})
    wall = time.perf_counter() - t0
    nodes = _nodes_from_z(opt.x, speed, h)
    best = float(opt.fun)
    if best > J_thesis:  # never worse than the start
        nodes, best = _nodes_from_z(z0, speed, h), J_thesis
    status = "converged" if opt.success else f"stopped: {opt.message}"
    stats = SolverStats("nelder-mead", status, bool(opt.success), int(opt.nit), wall)
    return LoopRunUpResult(
        nodes_t=np.linspace(0.0, duration, n + 1), nodes_alpha=nodes, objective_name=kind,
        objective=best, objective_thesis=J_thesis, n_simulations=len(history), stats=stats,
        limits_respected=violation(nodes) == 0.0,
        info={"controller": controller, "case": case, "speed_rad_per_s": speed,
              "duration_s": duration, "settle_s": settle, "dt_s": dt,
              "controller_stiffness": controller_stiffness,
              "peak_torque_rigid_N_m": float(np.max(np.abs(J * nodes + T2 / ratio))),
              "peak_jerk_rad_per_s3": float(np.max(np.abs(np.diff(nodes))) / h)})


def compare_runups(result: LoopRunUpResult, *, dt: float = 1e-6, **scenario_kwargs: Any) -> dict[str, Any]:
    """Re-simulate the optimised reference and the thesis ramp at step ``dt``; both scores.

    The headline must not rest on the optimiser's step: this is the check at a finer one.
    """
    from gearctl.sim.cases import scenario, simulate

    info = result.info
    T = float(info["duration_s"])
    n = result.nodes_t.size - 1
    out: dict[str, Any] = {"dt_s": dt}
    for name, nodes in (("optimised", result.nodes_alpha),
                        ("thesis_ramp", thesis_nodes(float(info["speed_rad_per_s"]), T, n))):
        cfg = scenario(case=info["case"], controller=info["controller"],
                       controller_stiffness=info["controller_stiffness"], t_end=T + info["settle_s"],
                       dt=dt, profile=_profile(np.asarray(nodes), T), **scenario_kwargs)
        res = simulate(cfg)
        static_force = float(cfg.load.nominal) / cfg.pair.gear.base_radius
        out[name] = {"ripple_rms_run_rad_per_s": _score(res, "ripple", static_force),
                     "dynamic_factor_run": _score(res, "dynamic-factor", static_force),
                     "peak_input_torque_N_m": float(res.summary()["peak_input_torque_N_m"])}
    return out
