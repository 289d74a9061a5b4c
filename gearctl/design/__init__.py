"""Design of the tracking-error dynamics: pole placement, responses, gain surfaces, reports.

- :mod:`gearctl.design.pi`: :class:`ErrorDynamics` (any relative degree r), pole placement
  (:func:`gains_from_poles`, :func:`gains_from_damping`, :func:`gains_from_spec`,
  :func:`augment_gains` for an integral action), metrics.
- :mod:`gearctl.design.surfaces`: closed-form gain surfaces over Kp x Ki, impulse/Bode sweeps.
- :mod:`gearctl.design.report`: the verdict on the thesis' gains, :func:`recommend_gains`, and the
  ``gearctl tune`` report.
"""

from __future__ import annotations

# The submodules are imported on first use (PEP 562): importing gearctl.design.pi from the
# closed loop's gain set-up must not pull in the report and surface modules (scipy.optimize,
# python-control) in every process.
_LAZY = {
    "STATUS_MARGINAL": "pi",
    "STATUS_NAMES": "pi",
    "STATUS_STABLE": "pi",
    "STATUS_UNSTABLE": "pi",
    "ErrorDynamics": "pi",
    "ResponseMetrics": "pi",
    "augment_gains": "pi",
    "classify_poles": "pi",
    "gains_from_damping": "pi",
    "gains_from_poles": "pi",
    "gains_from_spec": "pi",
    "mesh_frequency": "pi",
    "THESIS_KI": "report",
    "THESIS_KP": "report",
    "GainRecommendation": "report",
    "TuneReport": "report",
    "recommend_gains": "report",
    "thesis_design": "report",
    "write_tune_report": "report",
    "FrequencySweep": "surfaces",
    "GainSurface": "surfaces",
    "ResponseSweep": "surfaces",
    "bode_sweep": "surfaces",
    "gain_grid": "surfaces",
    "gain_surface": "surfaces",
    "impulse_sweep": "surfaces",
}

__all__ = [
    "STATUS_MARGINAL",
    "STATUS_NAMES",
    "STATUS_STABLE",
    "STATUS_UNSTABLE",
    "THESIS_KI",
    "THESIS_KP",
    "ErrorDynamics",
    "FrequencySweep",
    "GainRecommendation",
    "GainSurface",
    "ResponseMetrics",
    "ResponseSweep",
    "TuneReport",
    "augment_gains",
    "bode_sweep",
    "classify_poles",
    "gain_grid",
    "gain_surface",
    "gains_from_damping",
    "gains_from_poles",
    "gains_from_spec",
    "impulse_sweep",
    "mesh_frequency",
    "recommend_gains",
    "thesis_design",
    "write_tune_report",
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gearctl.design' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"gearctl.design.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
