"""``gearctl tune``: design the tracking-error dynamics (PI gains) and write a Bode/impulse report."""

from __future__ import annotations

import argparse
import re
import sys

from gearctl.cli._common import Quantity, add_common_arguments, print_json, unit_help
from gearctl.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune", help="design the error dynamics (PI gains): poles, impulse/Bode metrics, report",
        description="Analyse the tracking-error dynamics e'' + Kp e' + Ki e = d (or any relative "
        "degree) for gains given directly, by poles, by (zeta, omega_n) or by a settling-time / "
        "overshoot specification; compare with the thesis' Kp = 40, Ki = 4 and a recommended "
        "design; optionally write a report (PNG/SVG figures, one self-contained HTML page, PDF). "
        "Without gain flags the thesis' gains are analysed.")
    g = p.add_argument_group("the design (pick one way)")
    g.add_argument("--kp", type=float, help="proportional gain Kp (multiplies e') [1/s]")
    g.add_argument("--ki", type=float, help="integral gain Ki (multiplies e) [1/s^2]")
    g.add_argument("--poles", metavar="LIST",
                   help="desired poles in rad/s, comma separated, e.g. --poles -5,-20 or "
                   "--poles=-3+4j,-3-4j")
    g.add_argument("--gains", metavar="LIST",
                   help="gains K0,K1,...,K_{r-1} in ascending order (any relative degree r)")
    g.add_argument("--zeta", type=float, help="damping ratio zeta [-] (with --omega-n)")
    g.add_argument("--omega-n", type=Quantity("angular_speed", "--omega-n"),
                   help=unit_help("angular_speed", "natural frequency omega_n (with --zeta)"))
    g.add_argument("--settling-time", type=Quantity("time", "--settling-time"),
                   help=unit_help("time", "design for this 2 %% step settling time"))
    g.add_argument("--overshoot", type=float, default=0.0,
                   help="step overshoot fraction for --settling-time (0.05 = 5 %%; default 0)")
    g.add_argument("--order", type=int, default=2,
                   help="order r of the error dynamics for --zeta/--settling-time/--recommend (2: "
                   "pinion PI law, 3: gear output, 4: the simulated gear law with its integrator; "
                   "default 2)")
    g.add_argument("--extra-pole-multiple", type=float, default=5.0,
                   help="r = 3, 4: the real pole(s) at -m*omega_n (default m = 5)")
    g.add_argument("--recommend", action="store_true",
                   help="use the recommended design (zeta = 1, settling-time target, mesh limits)")
    g.add_argument("--allow-unstable", action="store_true",
                   help="analyse unstable/marginal gains instead of refusing them")
    o = p.add_argument_group("operating point and report")
    o.add_argument("--speed", type=Quantity("angular_speed", "--speed"),
                   help=unit_help("angular_speed", "pinion speed omega1 for the mesh-frequency error "
                                  "gain (w_m = z1*omega1)"))
    o.add_argument("--teeth", type=int, default=None, help="pinion tooth count z1 (default: the "
                   "default pair's, 23)")
    o.add_argument("--threshold", type=float, default=0.02, help="settling band fraction (default 0.02)")
    o.add_argument("--report", metavar="DIR", help="write the report (figures, index.html, report.pdf)")
    o.add_argument("--grid", type=int, default=60, help="points per axis of the report's gain "
                   "surfaces (default 60)")
    o.add_argument("--formats", default="png,svg", help="figure formats, comma separated (png,svg,pdf)")
    o.add_argument("--no-pdf", action="store_true", help="do not write report.pdf")
    o.add_argument("--nonlinear", action="store_true",
                   help="with --report: add 'gains from the nonlinear objective' (the pinion law's "
                   "gains tuned by IPOPT on a 12 ms simulated window of the nonlinear loop, beside the "
                   "ideal-polynomial recommendation; opt-in: ~10-60 s)")
    add_common_arguments(p)
    # let values such as "-5,-20" or "-3+4j,-3-4j" follow --poles/--gains without '=' (argparse
    # otherwise takes anything starting with '-' that is not a plain number for an option)
    p._negative_number_matcher = re.compile(r"^-(\d|\.\d)[\d.eE+\-jJi,; ]*$")
    p.set_defaults(handler=run)


#: Python parameter names of gearctl.design that are flags of this command.
_FLAG_NAMES = ("kp", "ki", "poles", "gains", "zeta", "omega_n", "settling_time", "overshoot",
               "order", "extra_pole_multiple", "speed", "teeth", "threshold")


def flagged(exc: InputError, names: tuple[str, ...] = _FLAG_NAMES) -> InputError:
    """The same error with the Python parameter names replaced by the CLI flags (issue 12.6)."""
    msg = str(exc)
    for name in names:
        msg = msg.replace(f"'{name}'", f"'--{name.replace('_', '-')}'")
    return InputError(msg)


def _parse_list(text: str, flag: str, kind: type) -> list:
    parts = [s.strip() for s in text.replace(";", ",").split(",") if s.strip()]
    if not parts:
        raise InputError(f"'{flag}' must list at least one value (got {text!r})")
    out = []
    for s in parts:
        try:
            out.append(kind(s.replace(" ", "").replace("i", "j")))
        except ValueError:
            raise InputError(f"'{flag}' entries must be numbers (got {s!r} in {text!r})") from None
    return out


def _design_from_args(args: argparse.Namespace):
    from gearctl.design import ErrorDynamics, gains_from_damping, gains_from_poles, gains_from_spec
    from gearctl.design.report import THESIS_KI, THESIS_KP, recommend_gains

    ways = [name for name, given in (
        ("--kp/--ki", args.kp is not None or args.ki is not None),
        ("--poles", args.poles is not None), ("--gains", args.gains is not None),
        ("--zeta/--omega-n", args.zeta is not None or args.omega_n is not None),
        ("--settling-time", args.settling_time is not None), ("--recommend", args.recommend)) if given]
    if len(ways) > 1:
        raise InputError(f"give the design one way only (got {', '.join(ways)})")
    require = not args.allow_unstable
    if args.kp is not None or args.ki is not None:
        if args.kp is None or args.ki is None:
            raise InputError("'--kp' and '--ki' go together (got only one)")
        return ErrorDynamics.from_pi(args.kp, args.ki, require_stable=require)
    if args.poles is not None:
        poles = _parse_list(args.poles, "--poles", complex)
        return ErrorDynamics(gains_from_poles(poles, require_stable=require), require_stable=require)
    if args.gains is not None:
        return ErrorDynamics(_parse_list(args.gains, "--gains", float), require_stable=require)
    if args.zeta is not None or args.omega_n is not None:
        if args.zeta is None or args.omega_n is None:
            raise InputError("'--zeta' and '--omega-n' go together (got only one)")
        return ErrorDynamics(gains_from_damping(args.zeta, args.omega_n, args.order,
                                                args.extra_pole_multiple), require_stable=require)
    if args.settling_time is not None:
        return ErrorDynamics(gains_from_spec(args.settling_time, args.overshoot, order=args.order,
                                             threshold=args.threshold,
                                             extra_pole_multiple=args.extra_pole_multiple))
    if args.recommend:
        return recommend_gains(args.speed, args.teeth, threshold=args.threshold, order=args.order).design
    return ErrorDynamics.from_pi(THESIS_KP, THESIS_KI)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except InputError as exc:
        raise flagged(exc) from None


def _run(args: argparse.Namespace) -> int:
    from gearctl._validate import check_int, check_range
    from gearctl.catalog import default_pair
    from gearctl.design.pi import MAX_SPEED, MAX_TEETH
    from gearctl.design.report import recommend_gains

    if args.teeth is None:
        args.teeth = default_pair().pinion.teeth
    args.teeth = check_int("--teeth", args.teeth, minimum=1, maximum=MAX_TEETH)
    if args.speed is not None:
        check_range("--speed", args.speed, 0.0, MAX_SPEED, "rad/s", low_inclusive=False)
    check_range("--threshold", args.threshold, 0.0, 0.5, low_inclusive=False)
    grid = check_int("--grid", args.grid, minimum=5, maximum=1000)
    formats = tuple(f.strip().lower() for f in args.formats.split(",") if f.strip())
    for f in formats:
        if f not in ("png", "svg", "pdf"):
            raise InputError(f"'--formats' entries must be png, svg or pdf (got {f!r})")
    design = _design_from_args(args)
    summary = design.summary(args.speed, args.teeth, args.threshold)
    rec = recommend_gains(args.speed, args.teeth, threshold=args.threshold)
    summary["recommended"] = {"gains": list(rec.design.gains), "omega_n_rad_per_s": rec.omega_n,
                              "settling_time_s": rec.comparison["recommended"]["settling_time_s"],
                              "active_constraint": rec.criterion["active_constraint"]}
    if args.report:
        from gearctl.design.report import write_tune_report

        report = write_tune_report(design, args.report, speed=args.speed, teeth=args.teeth, grid=grid,
                                   threshold=args.threshold, pdf=not args.no_pdf, formats=formats,
                                   nonlinear=args.nonlinear)
        summary["report"] = str(report.html)
        if args.nonlinear:
            summary["nonlinear"] = report.summary["nonlinear"]
    elif args.nonlinear:
        raise InputError("--nonlinear adds a section to the report: give --report DIR too")
    if args.json:
        print_json(summary)
        return 0
    w = sys.stdout.write
    gains = (f"Kp = {design.kp:g}, Ki = {design.ki:g}" if design.order == 2
             else "gains " + ", ".join(f"K{i} = {g:.6g}" for i, g in enumerate(design.gains)))
    w(f"error dynamics (r = {design.order}): {gains}  ->  {design.stability}\n")
    w("poles [rad/s]: " + ", ".join(f"{a:.6g}{b:+.6g}j" if b else f"{a:.6g}" for a, b in summary["poles"])
      + "\n")
    w(f"zeta = {summary['zeta']:.4g}, omega_n = {summary['omega_n_rad_per_s']:.4g} rad/s, slowest time "
      f"constant {summary['slowest_time_constant_s']:.4g} s\n")
    if design.is_stable:
        w(f"unit impulse: peak |e| = {summary['impulse_peak']:.5g} at {summary['impulse_peak_time_s']:.4g} s,"
          f" {100 * args.threshold:g} % settling {summary['settling_time_s']:.4g} s; "
          f"ISE = {summary['ise_impulse_s']:.4g}\n")
        w(f"unit step: settling {summary['step_settling_time_s']:.4g} s, overshoot "
          f"{summary['step_overshoot_percent']:.3g} %\n")
    if args.speed is not None and design.is_stable:
        w(f"mesh frequency {summary['mesh_frequency_rad_per_s']:.6g} rad/s: error gain "
          f"{summary['mesh_frequency_error_gain']:.4g} s^2 "
          f"({summary['mesh_frequency_error_gain_vs_open_loop']:.6f} of the bare inertia), feedback "
          f"effort {100 * summary['mesh_frequency_effort_gain']:.3g} %\n")
    r = summary["recommended"]
    w(f"recommended (zeta = 1, {100 * args.threshold:g} % settling target 0.3 s): omega_n = "
      f"{r['omega_n_rad_per_s']:g} rad/s, gains {', '.join(f'{g:g}' for g in r['gains'])} "
      f"(settling {r['settling_time_s']:.3g} s)\n")
    if args.report and args.nonlinear:
        for row in summary["nonlinear"]["rows"]:
            w(f"nonlinear window: {row['label']}: Kp = {row['kp']:.5g}, Ki = {row['ki']:.5g}, "
              f"J = {row['objective']:.5g}\n")
    if args.report:
        w(f"report: {summary['report']}\n")
    return 0
