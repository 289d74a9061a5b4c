"""One set of defaults, read by the Python API, the CLI, the TOML config and ``gearctl run``.

Every default that more than one entry point uses lives here, so ``scenario()``,
``gearctl simulate``, ``gearctl run`` and the config schema cannot disagree (issue 12). Change a
value here and every entry point follows; ``tests/test_defaults.py`` checks that they do.
"""

from __future__ import annotations

import math

__all__ = [
    "CONTROLLER", "DAMPING_RATIO", "DERIVE_STIFFNESS_MODEL", "DT", "LOAD_KNOWLEDGE", "METHOD",
    "MIN_SAMPLES_PER_MESH_PERIOD", "MIN_STORED_INTERVALS", "PLANT", "PLANT_MODEL", "REFERENCE_SPEED",
    "RTOL", "T_END", "default_output_rate",
]

#: Control law simulated when none is named: the output-shaft (gear) law.
CONTROLLER = "gear"
#: What the controller knows about the load torque.
LOAD_KNOWLEDGE = "nominal"
#: Plant model (degrees of freedom).
PLANT = "2dof"
#: Stiffness model of the simulated (true) plant.
PLANT_MODEL = "fe"
#: Stiffness model the symbolic laws (``gearctl derive``, the C export) are derived with: the
#: plant's, so the exported law is the simulated one.
DERIVE_STIFFNESS_MODEL = PLANT_MODEL
#: Mesh damping ratio of plant and controller models [-]. An *assumption*: the thesis gives none.
DAMPING_RATIO = 0.07
#: Integrator and its settings. The compiled adaptive Dormand-Prince 5(4) ('auto') is the
#: default, by evidence (docs/simulation.md, "Which integrator"): against a DOPRI5 reference at
#: rtol 1e-9/1e-10 it is the more accurate on the transmission error in every case x law x plant
#: measured and within 1.4e-3 on every headline metric where RK4 at 1 us is off by up to 1.1e-2,
#: at 0.3-0.5x the CPU; it steps exactly onto the mesh-stiffness jumps (both directions of
#: rotation) and onto a held load's steps. RK4 at the thesis' 1 us stays one flag away ('rk4').
METHOD = "auto"
DT = 1e-6          # RK4 step [s] (the thesis' Simulink step)
RTOL = 1e-6        # relative tolerance of the adaptive integrator [-]
T_END = 20.0       # horizon of the thesis' case studies [s]
#: Final reference speed of the thesis' run-up [rad/s] (pinion).
REFERENCE_SPEED = 400.0
#: The stored signals resolve the mesh frequency with at least this many samples per period.
MIN_SAMPLES_PER_MESH_PERIOD = 10
#: ... and a horizon is cut into at least this many storage intervals (so that even a very short
#: run has storage intervals inside its steady window, the second half of a short horizon).
MIN_STORED_INTERVALS = 100


def default_output_rate(pinion_teeth: int, top_speed: float = REFERENCE_SPEED,
                        t_end: float | None = None) -> float:
    """Storage rate that resolves the highest mesh frequency of a run [Hz].

    At least :data:`MIN_SAMPLES_PER_MESH_PERIOD` samples per mesh period at the top pinion speed
    and, given a horizon, at least :data:`MIN_STORED_INTERVALS` intervals over it; rounded up to a
    multiple of 1 kHz (whole seconds stay on the grid), and never below 1 kHz.

    Parameters
    ----------
    pinion_teeth : int
        Teeth of the driving pinion z1 [-].
    top_speed : float
        Highest pinion speed of the run [rad/s].
    t_end : float, optional
        Horizon of the run [s]; it raises the rate only for horizons shorter than 0.1 s.

    Returns
    -------
    float
        Storage rate [Hz] (20 kHz for the default pair at 400 rad/s).
    """
    mesh_hz = pinion_teeth * abs(float(top_speed)) / (2.0 * math.pi)
    rate = MIN_SAMPLES_PER_MESH_PERIOD * mesh_hz
    if t_end is not None and t_end > 0:
        rate = max(rate, MIN_STORED_INTERVALS / float(t_end))
    return float(max(1000.0, 1000.0 * math.ceil(rate / 1000.0)))
