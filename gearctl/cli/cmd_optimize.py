"""``gearctl optimize``: optimal control with CasADi (issue 16). See docs/optimal.md.

``gearctl optimize gains``: the gains of a law that minimise a weighted objective of ripple,
tracking ISE and feedback torque, measured on a simulated window of the nonlinear closed loop
(IPOPT with exact gradients through the folded RK4 steps), beside a grid search over the same box;
``--robust``: over a set of plants (worst case or mean), beside the nominal optimum.
``gearctl optimize reference``: the run-up reference (rigid-body jerk/energy, or ripple/dynamic
factor with a law in the loop).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gearctl.cli._common import (
    Quantity,
    add_common_arguments,
    add_pair_arguments,
    pair_from_args,
    print_json,
    unit_help,
)
from gearctl.errors import InputError

#: Keys the issue asks ``optimize gains --json`` to print (more follow them).
GAINS_JSON_KEYS = ("gains", "objective", "objective_grid_best", "n_simulations",
                   "n_simulations_grid", "solver_status")


def _floats(text: str, flag: str) -> list[float]:
    try:
        return [float(v) for v in str(text).replace(";", ",").split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{flag} must be comma-separated numbers (got {text!r})") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    from gearctl import defaults

    p = subparsers.add_parser("optimize", help="optimal control: gains (nominal or robust) tuned on "
                              "the nonlinear simulation, optimal run-up references",
                              description="Optimal control with CasADi (docs/optimal.md). The "
                              "NMPC is 'gearctl simulate --controller nmpc'.")
    sub = p.add_subparsers(dest="optimize_command", metavar="WHAT")
    g = sub.add_parser(
        "gains", help="gains minimising ripple + tracking ISE + feedback torque on a simulated window",
        description="Tune the error-dynamics gains of a law on a simulated window of the nonlinear "
        "closed loop (true piecewise plant; steady at speed, then a load step the law does not "
        "know). Objective J = w_r R/R_ref + w_e E/E_ref + w_u U/U_ref (ripple, tracking ISE, "
        "feedback torque, each normalised at the law's default gains). IPOPT on log-gains with "
        "exact reverse-mode gradients through the folded RK4 window, every error pole at "
        "Re <= -margin; a grid over the same box beside it.")
    add_pair_arguments(g)
    g.add_argument("--controller", choices=("baseline", "pinion", "gear"), default=defaults.CONTROLLER,
                   help=f"control law (default {defaults.CONTROLLER})")
    g.add_argument("--plant-model", default=defaults.PLANT_MODEL,
                   choices=("energy", "energy-foundation", "iso6336", "fe"),
                   help=f"stiffness model of the true plant (default {defaults.PLANT_MODEL})")
    g.add_argument("--controller-stiffness", default="harmonics:10", metavar="SPEC",
                   help="the law's stiffness knowledge: full, harmonics:N, scale:F "
                   "(default harmonics:10: a short compiled window)")
    g.add_argument("--damping-ratio", type=float, default=defaults.DAMPING_RATIO,
                   help=f"mesh damping ratio [-] (default {defaults.DAMPING_RATIO:g})")
    g.add_argument("--speed", type=Quantity("angular_speed", "--speed"), default=None,
                   help=unit_help("angular_speed", f"constant pinion speed (default "
                                  f"{defaults.REFERENCE_SPEED:g})"))
    g.add_argument("--load", type=Quantity("torque", "--load"), default=None,
                   help=unit_help("torque", "nominal load T2 (default: load case 1's, 20)"))
    g.add_argument("--load-step", type=Quantity("torque", "--load-step"), default=None,
                   help=unit_help("torque", "unknown load step (default 10 %% of the nominal load)"))
    g.add_argument("--t-settle", type=Quantity("time", "--t-settle"), default=0.02,
                   help=unit_help("time", "start of the measured part (default 0.02)"))
    g.add_argument("--t-step", type=Quantity("time", "--t-step"), default=0.04,
                   help=unit_help("time", "time of the load step (default 0.04)"))
    g.add_argument("--t-end", type=Quantity("time", "--t-end"), default=0.08,
                   help=unit_help("time", "end of the window (the horizon; default 0.08)"))
    g.add_argument("--dt", type=Quantity("time", "--dt"), default=1e-5,
                   help=unit_help("time", "RK4 step of the window (default 1e-5)"))
    g.add_argument("--weights", default="1,1,1", metavar="WR,WE,WU",
                   help="weights of ripple, tracking ISE, feedback torque, each >= 0 (default 1,1,1)")
    g.add_argument("--margin", type=Quantity("angular_speed", "--margin"), default=0.05,
                   help=unit_help("angular_speed", "every error pole at Re <= -margin (default 0.05)"))
    g.add_argument("--box", type=float, default=10.0,
                   help="search box K_ref/B..K_ref*B around the default gains, B > 1 (default 10)")
    g.add_argument("--grid", type=int, default=3,
                   help="grid points per gain axis for the comparison, 0 = none (default 3)")
    g.add_argument("--max-iter", type=int, default=60, help="IPOPT iteration limit (default 60)")
    rb = g.add_argument_group("robust tuning over a set of plants (--robust; docs/optimal.md)")
    rb.add_argument("--robust", action="store_true",
                    help="tune over every combination of the plant deviations below (the law's "
                    "model stays nominal), beside the nominal optimum evaluated on the same set")
    rb.add_argument("--robust-objective", choices=("worst", "mean"), default="worst",
                    help="worst case (epigraph: min t s.t. J_i <= t) or mean over the plants "
                    "(default worst)")
    rb.add_argument("--scales", default="0.8,1,1.25", metavar="S,...",
                    help="plant stiffness scale factors (default 0.8,1,1.25)")
    rb.add_argument("--phases", default="0", metavar="PHI,...",
                    help="mesh-phase errors of the law's model [rad] (default 0)")
    rb.add_argument("--damping-ratios", default=None, metavar="Z,...",
                    help="mesh damping ratios of plant and model [-] (default: --damping-ratio)")
    rb.add_argument("--plant-models", default=None, metavar="M,...",
                    help="plant stiffness models (default: --plant-model); the law keeps "
                    "--plant-model")
    add_common_arguments(g)
    g.set_defaults(handler=run_gains)

    r = sub.add_parser(
        "reference", help="optimal run-up reference (piecewise-constant jerk, multiple shooting)",
        description="The pinion reference from rest to --speed in --duration, piecewise-constant "
        "jerk on --intervals intervals, minimising the jerk integral or int T1^2 (rigid-body "
        "torque) under |T1| and |jerk| limits; written as CSV whose first two columns are the "
        "breakpoints (t, alpha) of an AccelerationProfile (gain 1).")
    add_pair_arguments(r)
    r.add_argument("--speed", type=Quantity("angular_speed", "--speed"),
                   default=defaults.REFERENCE_SPEED,
                   help=unit_help("angular_speed", f"target pinion speed (default "
                                  f"{defaults.REFERENCE_SPEED:g})"))
    r.add_argument("--duration", type=Quantity("time", "--duration"), default=3.0,
                   help=unit_help("time", "time to reach it (default 3, the thesis' run-up)"))
    r.add_argument("--objective", choices=("jerk", "energy", "ripple", "dynamic-factor"), default="jerk",
                   help="minimise int jerk^2 or int T1^2 (rigid body, multiple shooting), or the "
                   "gear-speed ripple RMS / the dynamic factor of the run with --controller in the loop "
                   "through the nonlinear plant (Nelder-Mead over simulations; default jerk)")
    r.add_argument("--controller", choices=("baseline", "pinion", "gear"), default=defaults.CONTROLLER,
                   help="law in the loop of the ripple / dynamic-factor objectives (default "
                   f"{defaults.CONTROLLER})")
    r.add_argument("--max-evaluations", type=int, default=40,
                   help="simulations allowed for the ripple / dynamic-factor objectives (default 40)")
    r.add_argument("--settle", type=Quantity("time", "--settle"), default=0.5,
                   help=unit_help("time", "simulated time after the run-up (default 0.5)"))
    r.add_argument("--dt", type=Quantity("time", "--dt"), default=1e-5,
                   help=unit_help("time", "RK4 step of those simulations (default 1e-5)"))
    r.add_argument("--torque-limit", type=Quantity("torque", "--torque-limit"), default=None,
                   help=unit_help("torque", "|T1| limit (default none)"))
    r.add_argument("--jerk-limit", type=float, default=None,
                   help="|jerk| limit [rad/s^3] (default none)")
    r.add_argument("--load", type=Quantity("torque", "--load"), default=20.0,
                   help=unit_help("torque", "load T2 during the run-up (default 20)"))
    r.add_argument("--intervals", type=int, default=60, help="jerk intervals (default 60)")
    r.add_argument("--out", default=None, metavar="FILE.csv", help="write the reference here")
    add_common_arguments(r)
    r.set_defaults(handler=run_reference)
    p.set_defaults(handler=lambda args: (p.print_help(), 2)[1])


def run_gains(args: argparse.Namespace) -> int:
    from gearctl.optimal import GainWindow, tune_gains

    weights = _floats(args.weights, "--weights")
    if len(weights) != 3:
        raise InputError(f"--weights must be 3 values WR,WE,WU (got {args.weights!r})")
    for name, v in zip(("ripple", "tracking", "torque"), weights):
        if not v >= 0:
            raise InputError(f"--weights: the {name} weight must be >= 0 [-] (got {v!r})")
    for flag, v, zero_ok in (("--t-settle", args.t_settle, True), ("--t-step", args.t_step, False),
                             ("--t-end", args.t_end, False), ("--dt", args.dt, False)):
        if not (v >= 0 if zero_ok else v > 0):
            raise InputError(f"{flag} must be {'>= 0' if zero_ok else '> 0'} s (got {v!r})")
    if not args.t_settle < args.t_step < args.t_end:
        raise InputError(f"need --t-settle < --t-step < --t-end (got {args.t_settle!r}, "
                         f"{args.t_step!r}, {args.t_end!r} s)")
    if not args.box > 1:
        raise InputError(f"--box must be > 1 [-] (got {args.box!r})")
    if args.max_iter < 1:
        raise InputError(f"--max-iter must be >= 1 (got {args.max_iter})")
    kw: dict[str, Any] = {"pair": pair_from_args(args), "plant_model": args.plant_model,
                          "controller_stiffness": args.controller_stiffness,
                          "damping_ratio": args.damping_ratio}
    if args.load is not None:
        kw["load"] = float(args.load)
    if args.robust:
        return _run_robust(args, weights, kw)
    window = GainWindow.from_scenario(args.controller, speed=args.speed, load_step=args.load_step,
                                      t_settle=args.t_settle, t_step=args.t_step,
                                      t_end=args.t_end, dt=args.dt, **kw)
    res = tune_gains(window, weights, margin=args.margin, box=args.box, grid=args.grid,
                     max_iter=args.max_iter, allow_failure=True, quiet=args.quiet)
    summary = res.summary()
    status = 0 if res.stats.success else 1
    if not res.stats.success:
        sys.stderr.write(f"error: IPOPT reported no optimum: status {res.stats.status} after "
                         f"{res.stats.iterations} iterations; the gains below are its last "
                         "iterate, not an optimum\n")
    if args.json:
        print_json({**{k: summary[k] for k in GAINS_JSON_KEYS}, **summary})
        return status
    lines = [f"{res.law} law, {window.info['plant_model']} plant, window {window.info['t_end_s']:g} s "
             f"({window.info['n_steps']} RK4 steps), load step {window.info['load_step_N_m']:g} N*m "
             f"at {window.info['t_step_s']:g} s",
             f"  optimum  gains {', '.join(f'{k:.5g}' for k in res.gains)}  J = {res.objective:.5g} "
             f"(default gains J = {res.objective_reference:.5g})",
             f"  IPOPT {res.stats.status}, {res.stats.iterations} iterations, "
             f"{res.n_simulations} simulated windows, {res.stats.wall_time_s:.1f} s"]
    if res.grid_gains is not None:
        lines.append(f"  grid     best J = {res.objective_grid_best:.5g} from {res.n_simulations_grid} "
                     f"simulated windows ({res.n_grid_points} points, {res.wall_time_grid_s:.1f} s); "
                     f"optimiser below it after "
                     f"{res.n_simulations_to_grid_best if res.n_simulations_to_grid_best else 'never'}")
    poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-9 else f"{p.real:.4g}"
                      for p in res.poles)
    lines.append(f"  error poles {poles} rad/s; active constraints: "
                 f"{', '.join(res.active_constraints) or 'none'}")
    sys.stdout.write("\n".join(lines) + "\n")
    return status


def _run_robust(args: argparse.Namespace, weights: list[float], kw: dict[str, Any]) -> int:
    from gearctl.optimal.robust import plant_set, robust_windows, tune_gains_robust

    scales = _floats(args.scales, "--scales")
    phases = _floats(args.phases, "--phases")
    zetas: list[Any] = [None] if args.damping_ratios is None else _floats(args.damping_ratios,
                                                                           "--damping-ratios")
    models: list[Any] = [None] if args.plant_models is None else [
        m.strip() for m in args.plant_models.split(",") if m.strip()]
    try:
        variants = plant_set(scales, phases, zetas, models)
    except InputError as exc:
        msg = str(exc)
        for name, flag in (("stiffness_scale", "--scales"), ("phase", "--phases"),
                           ("damping_ratio", "--damping-ratios"), ("model", "--plant-models")):
            msg = msg.replace(f"'{name}'", f"'{flag}'")
        raise InputError(msg) from None
    # the nominal plant first (it is tuned alone for the comparison)
    nominal = [v for v in variants if v.label() == "nominal"]
    if not nominal:
        from gearctl.optimal.robust import PlantVariant

        nominal = [PlantVariant()]
        variants = nominal + variants
    else:
        variants = nominal[:1] + [v for v in variants if v is not nominal[0]]
    plant_model = kw.pop("plant_model")
    windows = robust_windows(args.controller, variants, plant_model=plant_model,
                             controller_stiffness=kw.pop("controller_stiffness"),
                             pair=kw.pop("pair"), speed=args.speed, load_step=args.load_step,
                             t_settle=args.t_settle, t_step=args.t_step, t_end=args.t_end,
                             dt=args.dt, **kw)
    res = tune_gains_robust(windows, weights, objective=args.robust_objective, margin=args.margin,
                            box=args.box, max_iter=args.max_iter, allow_failure=True,
                            variants=variants, quiet=args.quiet)
    summary = res.summary()
    status = 0 if res.stats.success else 1
    if not res.stats.success:
        sys.stderr.write(f"error: IPOPT reported no robust optimum: status {res.stats.status} after "
                         f"{res.stats.iterations} iterations; the gains below are its last iterate\n")
    if args.json:
        print_json(summary)
        return status
    lines = [f"{res.law} law, robust ({res.objective_kind}) over {len(variants)} plants "
             f"(law model: {plant_model}); IPOPT {res.stats.status}, {res.n_simulations} simulated "
             f"windows, {res.wall_time_s:.1f} s",
             f"  robust gains  {', '.join(f'{k:.5g}' for k in res.gains)}: {res.objective_kind} "
             f"J = {res.objective:.5g}",
             f"  nominal gains {', '.join(f'{k:.5g}' for k in res.gains_nominal)}: "
             f"{res.objective_kind} J = {res.objective_nominal:.5g} (default gains "
             f"{res.objective_reference:.5g} on every plant)",
             "  plant                          J robust   J nominal-optimum"]
    for v, a, b in zip(res.variants, res.per_plant, res.per_plant_nominal):
        lines.append(f"  {v.label():<30} {a:9.5g}   {b:9.5g}")
    sys.stdout.write("\n".join(lines) + "\n")
    return status


def _run_reference_loop(args: argparse.Namespace, pair: Any) -> int:
    from gearctl.optimal.runup_loop import optimal_runup_in_loop

    n = 6 if args.intervals == 60 else args.intervals  # 6 holds the thesis ramp exactly
    try:
        res = optimal_runup_in_loop(args.speed, args.duration, objective=args.objective,
                                    controller=args.controller, n_intervals=n, settle=args.settle,
                                    dt=args.dt, torque_limit=args.torque_limit,
                                    jerk_limit=args.jerk_limit, max_evaluations=args.max_evaluations,
                                    pair=pair, load=args.load, quiet=args.quiet)
    except InputError as exc:
        msg = str(exc)
        for name, flag in (("max_evaluations", "--max-evaluations"), ("n_intervals", "--intervals"),
                           ("torque_limit", "--torque-limit"), ("jerk_limit", "--jerk-limit"),
                           ("duration", "--duration"), ("settle", "--settle"), ("dt", "--dt")):
            msg = msg.replace(f"'{name}'", f"'{flag}'")
        raise InputError(msg) from None
    summary = res.summary()
    if args.out:
        summary["csv"] = str(res.to_csv(args.out))
    if args.json:
        print_json(summary)
        return 0
    lines = [f"run-up with the {args.controller} law in the loop: 0 -> {args.speed:g} rad/s in "
             f"{args.duration:g} s, {n} intervals, {args.objective} over the run",
             f"  optimised {res.objective:.6g}  vs thesis-shaped ramp {res.objective_thesis:.6g} "
             f"({100 * summary['improvement_relative']:+.2f} %), {res.n_simulations} simulations, "
             f"Nelder-Mead {res.stats.status}",
             "  nodes alpha [rad/s^2]: " + ", ".join(f"{a:.4g}" for a in res.nodes_alpha)]
    if args.out:
        lines.append(f"  written to {summary['csv']} (t_s, alpha_rad_per_s2; gearctl simulate --profile)")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def run_reference(args: argparse.Namespace) -> int:
    import numpy as np

    from gearctl.optimal.runup import optimal_runup
    from gearctl.sim.reference import default_profile

    if args.intervals < 2:
        raise InputError(f"--intervals must be >= 2 (got {args.intervals})")
    if args.duration <= 0:
        raise InputError(f"--duration must be > 0 s (got {args.duration!r})")
    if args.jerk_limit is not None and not args.jerk_limit > 0:
        raise InputError(f"--jerk-limit must be > 0 rad/s^3 (got {args.jerk_limit!r})")
    pair = pair_from_args(args)
    if args.objective in ("ripple", "dynamic-factor"):
        return _run_reference_loop(args, pair)
    res = optimal_runup(args.speed, args.duration, n_intervals=args.intervals,
                        objective=args.objective, torque_limit=args.torque_limit,
                        jerk_limit=args.jerk_limit, pair=pair, load=args.load)
    summary = res.summary()
    # the thesis' profile (400 rad/s in 3 s, 200 rad/s^3 ramps), same rigid-body measures
    thesis = default_profile()
    tt = np.linspace(0.0, 3.0, 30001)
    a = thesis.evaluate(tt, order=2)
    j = np.gradient(a, tt)
    ratio = float(pair.gear_ratio)
    J = pair.pinion.polar_moment_of_inertia + pair.gear.polar_moment_of_inertia / ratio**2
    summary["thesis_profile"] = {"duration_s": 3.0, "final_speed_rad_per_s": 400.0,
                                 "jerk_integral_rad2_per_s5": float(np.trapezoid(j**2, tt)),
                                 "peak_torque_N_m": float(np.max(np.abs(J * a + args.load / ratio)))}
    if args.out:
        summary["csv"] = str(res.to_csv(args.out))
    if args.json:
        print_json(summary)
        return 0
    th = summary["thesis_profile"]
    lines = [f"optimal run-up ({args.objective}): 0 -> {args.speed:g} rad/s in {args.duration:g} s, "
             f"{args.intervals} intervals, IPOPT {res.stats.status}",
             f"  jerk integral {summary['jerk_integral_rad2_per_s5']:.6g} rad^2/s^5, peak torque "
             f"{summary['peak_torque_N_m']:.5g} N*m, peak jerk {summary['peak_jerk_rad_per_s3']:.5g} "
             "rad/s^3",
             f"  thesis profile (400 rad/s in 3 s): jerk integral "
             f"{th['jerk_integral_rad2_per_s5']:.6g}, peak torque {th['peak_torque_N_m']:.5g} N*m"]
    if args.out:
        lines.append(f"  written to {summary['csv']} (t_s, alpha_rad_per_s2: AccelerationProfile "
                     "breakpoints, gain 1)")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
