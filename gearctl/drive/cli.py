"""The drive's command-line flags, shared by ``gearctl simulate`` (and anything that simulates).

``add_drive_arguments(parser)`` adds the group; ``drive_options_from_args(args)`` returns a
:class:`~gearctl.drive.options.DriveOptions` (``None`` when ``--sample-time`` is not given: the
ideal continuous loop) or raises an InputError whose message names the flag::

    gearctl simulate --sample-time 100us --delay 1 --torque-limit 30N*m --current-bandwidth 2kHz \\
        --encoder-counts 131072 --measure pinion --observer ekf
"""

from __future__ import annotations

import argparse
import re
from typing import Any

from gearctl.drive.options import MEASUREMENTS, OBSERVERS, DriveOptions, samples_per_step
from gearctl.errors import InputError

__all__ = ["FLAGS", "add_drive_arguments", "drive_options_from_args"]

#: DriveOptions field -> CLI flag (messages name the flag on the command line).
FLAGS = {
    "sample_time": "--sample-time", "delay": "--delay", "torque_limit": "--torque-limit",
    "torque_rate_limit": "--torque-rate-limit", "current_bandwidth": "--current-bandwidth",
    "encoder_counts": "--encoder-counts", "encoder_noise_counts": "--encoder-noise",
    "speed_filter_bandwidth": "--speed-filter", "measure": "--measure", "observer": "--observer",
    "seed": "--drive-seed", "estimate_load": "--estimate-load",
}
_DEST = {flag: "drive_" + field if field in ("delay", "seed") else field for field, flag in FLAGS.items()}


class Quantity:
    """argparse ``type=`` parsing a quantity with units into SI (the drive layer's own copy of
    ``gearctl.cli._common.Quantity``: this module sits below the CLI layer)."""

    def __init__(self, kind: str, flag: str):
        self.kind, self.flag = kind, flag
        self.__name__ = kind

    def __call__(self, text: str) -> float:
        from gearctl.units import parse_quantity

        try:
            return parse_quantity(text, self.kind, self.flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None


def unit_help(kind: str, text: str) -> str:
    """Help text stating the unit of a bare number."""
    from gearctl.units import DEFAULT_UNITS

    return f"{text} [bare number: {DEFAULT_UNITS[kind]}]"


def add_drive_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the 'digital drive' flag group to ``parser`` (all default to the ideal loop)."""
    g = parser.add_argument_group("digital drive (default: the ideal continuous controller; "
                                  "docs/drive.md)")
    g.add_argument("--sample-time", type=Quantity("time", "--sample-time"), default=None,
                   help=unit_help("time", "controller sample time Ts (zero-order hold), a whole "
                                  "multiple of --dt, e.g. 100us"))
    g.add_argument("--delay", dest="drive_delay", type=int, default=0,
                   help="computation delay [samples]: 0 or 1 (default 0)")
    g.add_argument("--torque-limit", type=Quantity("torque", "--torque-limit"), default=None,
                   help=unit_help("torque", "saturation of the pinion torque (default none)"))
    g.add_argument("--torque-rate-limit", type=float, default=None,
                   help="limit of the torque's rate of change [N*m/s] (default none)")
    g.add_argument("--current-bandwidth", type=Quantity("frequency", "--current-bandwidth"),
                   default=None, help=unit_help("frequency", "bandwidth of the current loop, a "
                                                "first-order lag (default ideal)"))
    g.add_argument("--encoder-counts", type=int, default=None,
                   help="encoder resolution [counts/rev] on the measured shafts (default exact)")
    g.add_argument("--encoder-noise", dest="encoder_noise_counts", type=float, default=0.0,
                   help="white noise on each encoder reading [counts RMS] (default 0)")
    g.add_argument("--speed-filter", dest="speed_filter_bandwidth",
                   type=Quantity("frequency", "--speed-filter"), default=None,
                   help=unit_help("frequency", "low-pass on the differentiated encoder speed "
                                  "(default none)"))
    g.add_argument("--measure", choices=MEASUREMENTS, default="both",
                   help="measured shafts: pinion (motor encoder only) or both (default both)")
    g.add_argument("--observer", choices=OBSERVERS, default="none",
                   help="state estimator for the model-based laws (default none)")
    g.add_argument("--drive-seed", dest="drive_seed", type=int, default=0,
                   help="seed of the encoder noise (default 0)")
    g.add_argument("--estimate-load", action="store_true",
                   help="the observer also estimates the load torque (a random-walk state) and "
                        "the law uses that estimate (needs --observer)")


def _flagged(exc: InputError) -> InputError:
    text = str(exc)
    for field, flag in FLAGS.items():
        text = re.sub(rf"'{field}'", f"'{flag}'", text)
    return InputError(text)


def drive_options_from_args(args: argparse.Namespace, law: str | None = None,
                            dt: float | None = None) -> DriveOptions | None:
    """The DriveOptions the flags describe, or None without ``--sample-time``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed with :func:`add_drive_arguments` (missing attributes take the defaults).
    law : str, optional
        The law to check the options against (default ``args.controller`` if present).
    dt : float, optional
        Integration step [s] that Ts must be a multiple of (default ``args.dt`` if present).
    """
    get: Any = lambda name, default=None: getattr(args, name, default)  # noqa: E731
    values = {
        "sample_time": get("sample_time"), "delay": get("drive_delay", 0),
        "torque_limit": get("torque_limit"), "torque_rate_limit": get("torque_rate_limit"),
        "current_bandwidth": get("current_bandwidth"), "encoder_counts": get("encoder_counts"),
        "encoder_noise_counts": get("encoder_noise_counts", 0.0),
        "speed_filter_bandwidth": get("speed_filter_bandwidth"),
        "measure": get("measure", "both"), "observer": get("observer", "none"),
        "seed": get("drive_seed", 0), "estimate_load": bool(get("estimate_load", False)),
    }
    if values["sample_time"] is None:
        given = [FLAGS[k] for k, v in values.items()
                 if k != "sample_time" and v not in (None, 0, 0.0, "both", "none", False)]
        if given:
            raise InputError(f"{', '.join(given)} need(s) --sample-time (the digital drive)")
        return None
    try:
        opts = DriveOptions(**values)
        dt = get("dt") if dt is None else dt
        if dt is not None:
            samples_per_step(opts.sample_time, dt)
        law = get("controller") if law is None else law
        if law is not None:
            opts.check_law(law)
    except InputError as exc:
        raise _flagged(exc) from None
    return opts
