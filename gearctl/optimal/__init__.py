"""Optimal control of the gear pair with CasADi (issue 16).

``gearctl.optimal.gains``
    Gain tuning through the nonlinear simulation: a compiled simulated window on the true
    piecewise plant, exact reverse-mode gradients through the folded RK4 steps, IPOPT on the
    logarithms of the gains under Hurwitz constraints, and a grid search over the same box.
``gearctl.optimal.mpc``
    Receding-horizon MPC with its own zero-order hold: a generic multiple-shooting core (IPOPT
    to convergence or one warm-started SQP step per sample) and the 2-DOF pair's NMPC with a
    Fourier stiffness model against the true piecewise plant.
``gearctl.optimal.nmpc``
    The NMPC in the loop of a ``simulate`` scenario (``gearctl simulate --controller nmpc``):
    reference, load case and true plant of the scenario, computation time ignored or as a delay.
``gearctl.optimal.runup``
    Optimal run-up reference: piecewise-constant jerk by multiple shooting on the rigid-body
    model (jerk or torque-squared objective, torque and jerk limits).
``gearctl.optimal.hurwitz``
    Smooth pole-region constraints on a monic polynomial (Routh-Hurwitz minors of the shifted
    polynomial).

See docs/optimal.md.
"""

from __future__ import annotations

from gearctl.optimal.gains import (
    GainTuningResult,
    GainWindow,
    SolverStats,
    ideal_error_window,
    tune_gains,
)
from gearctl.optimal.hurwitz import hurwitz_minors, pole_region_constraints
from gearctl.optimal.mpc import MPC, MPCRun, compare_with_gear_law, gear_nmpc, simulate_mpc
from gearctl.optimal.nmpc import NMPCResult, build_nmpc, simulate_nmpc
from gearctl.optimal.runup import RunUpResult, minimum_time, optimal_runup

__all__ = [
    "MPC",
    "GainTuningResult",
    "GainWindow",
    "MPCRun",
    "NMPCResult",
    "RunUpResult",
    "SolverStats",
    "build_nmpc",
    "compare_with_gear_law",
    "gear_nmpc",
    "hurwitz_minors",
    "ideal_error_window",
    "minimum_time",
    "optimal_runup",
    "pole_region_constraints",
    "simulate_mpc",
    "simulate_nmpc",
    "tune_gains",
]
