"""``gearctl margins``: gain, phase and delay margins of a law on the flexible plant."""

from __future__ import annotations

import argparse
import math

from gearctl.cli._common import (
    Quantity,
    add_common_arguments,
    add_pair_arguments,
    pair_from_args,
    print_json,
    unit_help,
)


def register(sub: argparse._SubParsersAction) -> None:
    from gearctl import defaults
    from gearctl.catalog import case_names
    from gearctl.registry import LAWS, STIFFNESS_MODELS

    p = sub.add_parser(
        "margins", help="loop margins of a law at the pinion torque, continuous or sampled",
        description="Linearise the closed loop (law on the flexible gear pair) with the mesh angle "
        "frozen or averaged over a mesh period, optionally sample it (zero-order hold, "
        "computation delay of --delay samples) and print the gain, phase and delay margins and "
        "the crossover of the loop gain broken at the pinion torque (docs/drive.md).",
        conflict_handler="resolve")
    add_pair_arguments(p)
    p.add_argument("--design", dest="case", metavar="NAME", default=None,
                   help="built-in gear pair: " + ", ".join(case_names()))
    p.add_argument("--controller", choices=LAWS.names(), default=defaults.CONTROLLER,
                   help=f"law (default {defaults.CONTROLLER})")
    p.add_argument("--controller-stiffness", default="full", metavar="SPEC",
                   help="the law's stiffness knowledge: full, harmonics:N, scale:F, phase:PHI")
    p.add_argument("--plant-model", default=defaults.PLANT_MODEL,
                   choices=STIFFNESS_MODELS.names(),
                   help=f"stiffness model of the plant (default {defaults.PLANT_MODEL})")
    p.add_argument("--damping-ratio", type=float, default=defaults.DAMPING_RATIO,
                   help=f"mesh damping ratio [-] (default {defaults.DAMPING_RATIO})")
    p.add_argument("--speed", type=Quantity("angular_speed", "--speed"),
                   default=defaults.REFERENCE_SPEED,
                   help=unit_help("angular_speed", "pinion speed; sets the mesh frequency at which "
                                  f"the sensitivity is reported (default {defaults.REFERENCE_SPEED:g})"))
    p.add_argument("--load", type=Quantity("torque", "--load"), default=20.0,
                   help=unit_help("torque", "load torque T2 (default 20)"))
    p.add_argument("--sample-time", type=Quantity("time", "--sample-time"), default=None,
                   help=unit_help("time", "controller sample time Ts, e.g. 100us (default: "
                                  "continuous)"))
    p.add_argument("--delay", type=int, default=0,
                   help="computation delay [samples] (0 or 1; needs --sample-time)")
    p.add_argument("--time-delay", type=Quantity("time", "--time-delay"), default=0.0,
                   help=unit_help("time", "a continuous time delay in the continuous loop, e.g. "
                                  "20us (default 0; a sampled loop takes --delay in samples)"))
    p.add_argument("--delay-model", choices=("exact", "pade"), default="exact",
                   help="how --time-delay enters: 'exact' e^(-j w tau) (default) or a Pade "
                   "approximant (control.pade)")
    p.add_argument("--pade-order", type=int, default=5,
                   help="order of the Pade approximant (1..20, default 5)")
    p.add_argument("--mesh-angle", default="averaged", metavar="averaged|ANGLE",
                   help="'averaged' over a mesh period (default), or a pinion angle at which the "
                   "mesh is frozen [bare number: deg]")
    p.add_argument("--plot", metavar="FILE",
                   help="save the Bode and Nyquist figures (PNG/SVG/PDF by extension)")
    add_common_arguments(p)
    p.set_defaults(handler=run)


def _mesh_angle(text: str) -> float | str:
    if text.strip().lower() == "averaged":
        return "averaged"
    from gearctl.units import parse_quantity

    return parse_quantity(text, "angle", "--mesh-angle")


def run(args: argparse.Namespace) -> int:
    from gearctl._validate import check_int, check_positive
    from gearctl.drive.margins import loop_margins
    from gearctl.errors import InputError
    from gearctl.sim.cases import scenario

    delay = check_int("--delay", args.delay, minimum=0, maximum=1)
    if args.sample_time is not None:
        check_positive("--sample-time", args.sample_time, "s")
    elif delay:
        raise InputError("'--delay' [samples] needs --sample-time")
    mesh_angle = _mesh_angle(args.mesh_angle)
    check_positive("--time-delay", args.time_delay, "s", allow_zero=True)
    check_int("--pade-order", args.pade_order, minimum=1, maximum=20)
    if args.time_delay and args.sample_time is not None:
        raise InputError("'--time-delay' is for the continuous loop: with --sample-time give the "
                         "delay in samples (--delay)")
    check_positive("--damping-ratio", args.damping_ratio, allow_zero=True)
    cfg = scenario(case=None, controller=args.controller, load=float(args.load),
                   controller_stiffness=args.controller_stiffness, plant_model=args.plant_model,
                   damping_ratio=args.damping_ratio, load_knowledge="nominal",
                   pair=pair_from_args(args), t_end=1.0)
    m = loop_margins(cfg, args.speed, args.sample_time, delay, mesh_angle, time_delay=args.time_delay,
                     delay_model=args.delay_model, pade_order=args.pade_order)
    summary = m.summary()
    if args.plot:
        _plot(m, args.plot)
        summary["plot"] = args.plot
    if args.json:
        print_json(summary)
        return 0
    ts = "continuous" if args.sample_time is None else f"Ts = {args.sample_time:g} s, delay {delay}"
    if args.time_delay:
        ts += (f", time delay {args.time_delay:g} s ("
               + ("exact" if args.delay_model == "exact" else f"Pade order {args.pade_order}") + ")")
    angle = ("mesh angle averaged over a mesh period" if mesh_angle == "averaged"
             else f"mesh frozen at {mesh_angle:g} rad")
    lines = [
        f"{args.controller} law, loop broken at the pinion torque; {ts}; {angle}",
        f"gain margin {_fmt(summary['gain_margin_dB'])} dB at {_fmt(m.phase_crossover)} rad/s",
        f"phase margin {_fmt(m.phase_margin)} deg at crossover {_fmt(m.crossover)} rad/s "
        f"({len(m.all_crossovers)} gain crossover(s))",
        f"delay margin {_fmt(m.delay_margin)} s, stability margin {_fmt(m.stability_margin)}",
        f"closed loop {'stable' if m.closed_loop_stable else 'UNSTABLE'}; |S| at the mesh frequency "
        f"{summary['mesh_frequency_rad_per_s']:.4g} rad/s: "
        f"{_fmt(summary.get('sensitivity_at_mesh_frequency', math.nan))}",
    ]
    if not m.closed_loop_stable:
        lines.append("note: the closed loop is unstable; the margins above describe crossings of the "
                     "loop gain only (see docs/drive.md)")
    if args.plot:
        lines.append(f"figure written: {args.plot}")
    print("\n".join(lines))
    return 0


def _fmt(x: float) -> str:
    return f"{x:.4g}" if isinstance(x, (int, float)) and math.isfinite(x) else str(x)


def _plot(m, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gearctl._io import atomic_open
    from gearctl.drive.plot import plot_bode, plot_nyquist

    fig = plt.figure(figsize=(12, 5.5))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.4, 1.0))
    ax_mag = fig.add_subplot(gs[0, 0])
    ax_ph = fig.add_subplot(gs[1, 0], sharex=ax_mag)
    plot_bode(m, [ax_mag, ax_ph])
    plot_nyquist(m, fig.add_subplot(gs[:, 1]))
    fig.tight_layout()
    fmt = path.rsplit(".", 1)[-1].lower() if "." in path else "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=120, bbox_inches="tight")
    plt.close(fig)
