"""The digital servo drive around a gearctl law (issue 15).

:mod:`~gearctl.drive.options` (:class:`DriveOptions`: sample time, delay, actuator, sensors),
:mod:`~gearctl.drive.iosys` (plant, law, reference and load as python-control systems),
:mod:`~gearctl.drive.margins` (loop margins, continuous and sampled),
:mod:`~gearctl.drive.sampled` (the sampled-data closed loop, compiled; RK4 or, in
:mod:`~gearctl.drive.adaptive`, DOPRI5 with the sample instants as events),
:mod:`~gearctl.drive.observers` (EKF and constant-gain observers, optionally with the load torque),
:mod:`~gearctl.drive.study` (stability and ripple over the drive's parameters, lowest rates),
:mod:`~gearctl.drive.cli` (the flags ``gearctl simulate`` shares). Heavy imports are lazy.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "DriveOptions",
    "LoopMargins",
    "closed_loop_iosys",
    "linear_loop",
    "loop_margins",
    "simulate_sampled",
    "to_iosys",
]

_LAZY = {
    "DriveOptions": "gearctl.drive.options",
    "LoopMargins": "gearctl.drive.margins",
    "linear_loop": "gearctl.drive.margins",
    "loop_margins": "gearctl.drive.margins",
    "closed_loop_iosys": "gearctl.drive.iosys",
    "to_iosys": "gearctl.drive.iosys",
    "simulate_sampled": "gearctl.drive.sampled",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gearctl.drive' has no attribute {name!r}")
