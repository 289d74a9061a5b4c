"""Floquet stability of the mesh-periodic dynamics at constant pinion speed (issue 11).

* :func:`stability_chart` -> :class:`StabilityChart`: growth rates over speed x damping ratio x
  stiffness scale for a law's internal dynamics or the whole closed loop; ``.unstable_bands()``,
  ``.summary()``, ``.plot()``.
* :func:`floquet` on any :class:`PeriodicSystem` (monodromy by RK4 of the variational equations,
  one CasADi fold per smooth piece of the stiffness, saltation at its jumps, mapped over speeds).
* :mod:`gearctl.stability.mathieu`: the damped Mathieu/Hill equation and its closed forms.
* :mod:`gearctl.stability.train`: a train's closed loop at constant motor speed --
  :func:`train_floquet` (exact, on the common mesh period) and :func:`train_lyapunov`
  (Lyapunov exponents along a trajectory, the quasi-periodic view).

See docs/stability.md.
"""

from gearctl.stability.chart import StabilityChart, band_order, stability_chart
from gearctl.stability.floquet import FloquetResult, PeriodicSystem, floquet
from gearctl.stability.train import common_period, train_floquet, train_loop, train_lyapunov
from gearctl.stability.views import closed_loop_system, internal_system, loop_config

__all__ = [
    "FloquetResult",
    "PeriodicSystem",
    "StabilityChart",
    "band_order",
    "closed_loop_system",
    "common_period",
    "floquet",
    "internal_system",
    "loop_config",
    "stability_chart",
    "train_floquet",
    "train_loop",
    "train_lyapunov",
]
