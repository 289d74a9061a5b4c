"""``gearctl simulate``: one closed-loop run of the thesis' case studies (chapter 7)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gearctl import defaults
from gearctl.cli._common import (
    Quantity,
    add_common_arguments,
    add_pair_arguments,
    pair_from_args,
    print_json,
    to_jsonable,
    unit_help,
)

#: Keys printed by ``--json`` (all of the summary's scalar metrics are included).
JSON_KEYS = (
    "final_pinion_speed_rad_per_s", "te_at_1s_rad", "te_at_10s_rad", "te_at_15s_rad",
    "te_steady_p2p_rad", "gear_speed_ripple_p2p_rad_per_s", "gear_speed_ripple_rms_rad_per_s",
    "peak_input_torque_N_m", "rms_input_torque_N_m", "dynamic_factor", "steps", "wall_time_s",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from gearctl.registry import LAWS, PLANTS, STIFFNESS_MODELS
    p = subparsers.add_parser(
        "simulate", help="closed-loop simulation of a load case (thesis chapter 7)",
        description="Simulate the gear pair under a controller: an adaptive compiled "
        "Dormand-Prince ('auto', the default) or RK4 (the thesis' ode4) as compiled code. Prints "
        "the headline metrics; "
        "--out DIR writes result.npz, the thesis' figures and summary.json. Here --case is the "
        "load case; --design NAME picks a built-in gear pair.", conflict_handler="resolve")
    add_pair_arguments(p)
    from gearctl.catalog import case_names

    p.add_argument("--case", dest="load_case", type=int, choices=(1, 2, 3), default=1,
                   help="load case: 1 constant 20 N*m, 2 20+sin(2 pi 1Hz t), 3 random 19-21 N*m "
                   "(default 1)")
    p.add_argument("--design", dest="case", metavar="NAME", default=None,
                   help="built-in gear pair: " + ", ".join(case_names()))
    p.add_argument("--controller", choices=LAWS.names(), default=defaults.CONTROLLER,
                   help="baseline PI speed servo, the thesis' collocated law, or the output-shaft "
                   f"law with integral action (default {defaults.CONTROLLER}; see docs/design.md)")
    p.add_argument("--controller-stiffness", default="full", metavar="SPEC",
                   help="the controller's stiffness: full, harmonics:N, scale:F, phase:PHI "
                   "(comma-combinable; default full)")
    p.add_argument("--plant", choices=PLANTS.names(), default=defaults.PLANT,
                   help=f"plant model (default {defaults.PLANT})")
    p.add_argument("--controller-dof", choices=PLANTS.names(), default=None,
                   help="model the laws are derived on (default: the plant's; 6dof only with "
                   "--plant 6dof, measures all 12 states; the 2-DOF law is unstable on the 6-DOF "
                   "plant)")
    p.add_argument("--plant-model", default=defaults.PLANT_MODEL,
                   choices=STIFFNESS_MODELS.names(),
                   help=f"stiffness model of the true plant (default {defaults.PLANT_MODEL})")
    p.add_argument("--controller-model", default=None,
                   choices=STIFFNESS_MODELS.names(),
                   help="stiffness model the controller knows (default: the plant's)")
    p.add_argument("--load-knowledge", choices=("known", "nominal", "estimated"),
                   default=defaults.LOAD_KNOWLEDGE,
                   help="what the controller knows of the load: the true T2(t), the nominal 20 N*m, or a "
                   f"disturbance-observer estimate (default {defaults.LOAD_KNOWLEDGE})")
    p.add_argument("--damping-ratio", type=float, default=defaults.DAMPING_RATIO,
                   help="mesh damping ratio zeta of plant and controller models, in [0, 1) [-] "
                   f"(default {defaults.DAMPING_RATIO:g}, an assumption)")
    p.add_argument("--integrator", choices=("rk4", "auto"), default=defaults.METHOD,
                   help="compiled adaptive DOPRI5 ('auto': steps end at the stiffness and load "
                   "jumps; more accurate and faster, docs/simulation.md) or fixed-step RK4 (the "
                   f"thesis' ode4, step --dt) (default {defaults.METHOD})")
    p.add_argument("--dt", type=Quantity("time", "--dt"), default=defaults.DT,
                   help=unit_help("time", f"RK4 step (default {defaults.DT:g} s)"))
    p.add_argument("--rtol", type=float, default=defaults.RTOL,
                   help="tolerance of --integrator auto, in [1e-12, 1e-3] [-] "
                   f"(default {defaults.RTOL:g})")
    p.add_argument("--t-end", type=Quantity("time", "--t-end"), default=defaults.T_END,
                   help=unit_help("time", f"horizon (default {defaults.T_END:g} s)"))
    rate = defaults.default_output_rate(23, defaults.REFERENCE_SPEED)
    p.add_argument("--output-rate", type=Quantity("frequency", "--output-rate"), default=None,
                   help=unit_help("frequency", "rate of the stored samples (default: at least "
                                  f"{defaults.MIN_SAMPLES_PER_MESH_PERIOD} per mesh period at "
                                  f"the top reference speed, {rate / 1e3:g} kHz for the default "
                                  f"pair, and >= {defaults.MIN_STORED_INTERVALS} intervals over "
                                  "the horizon; metrics are computed at the full integration "
                                  "rate)"))
    p.add_argument("--profile", type=Path, default=None, metavar="FILE.csv",
                   help="pinion reference acceleration from a CSV with columns t_s, "
                   "alpha_rad_per_s2 (breakpoints, linear between them, the last value held; "
                   "what 'gearctl optimize reference --out' writes) instead of the thesis' "
                   "run-up to 400 rad/s in 3 s")
    p.add_argument("--kp", type=float, default=40.0, help="Kp of s^2 + Kp s + Ki [1/s] (default 40)")
    p.add_argument("--ki", type=float, default=4.0, help="Ki [1/s^2] (default 4)")
    p.add_argument("--initial", choices=("static", "unloaded"), default="static",
                   help="initial state at rest: statically deflected by the load, or unloaded")
    p.add_argument("--seed", type=int, default=0, help="seed of the random load (case 3)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write result.npz, summary.json and the figures into DIR")
    add_common_arguments(p)
    from gearctl.drive.cli import add_drive_arguments

    add_drive_arguments(p)
    add_nmpc_arguments(p)
    p.add_argument("--train", type=Path, default=None, metavar="FILE",
                   help="simulate a gear train ([train] TOML file or a shipped example: two_stage, "
                   "three_stage) instead of a pair; --controller then names a train law: "
                   "baseline, input-shaft (pinion), an intermediate body, output-shaft (gear); "
                   "pair-only options are refused (docs/trains.md)")
    from gearctl.cli.cmd_train import extend_simulate_parser  # trains: law names, defaults

    extend_simulate_parser(p)
    p.set_defaults(handler=run)


def add_nmpc_arguments(p: argparse.ArgumentParser) -> None:
    """``--controller nmpc`` and its flags (issue 16; gearctl.optimal.nmpc, docs/optimal.md).

    The NMPC is a separate controller kind, not a registry law: it has no error-dynamics gains,
    no continuous-time Controller and no stability/margins view, so it is offered here only.
    """
    from gearctl.registry import LAWS

    p.add_argument("--controller", choices=(*LAWS.names(), "nmpc"), default=defaults.CONTROLLER,
                   help="baseline PI speed servo, the thesis' collocated law, the output-shaft "
                   f"law with integral action (default {defaults.CONTROLLER}; see docs/design.md), "
                   "or nmpc: nonlinear MPC at --sample-time (docs/optimal.md)")
    g = p.add_argument_group("nonlinear MPC (--controller nmpc; docs/optimal.md)")
    g.add_argument("--horizon", type=int, default=10, help="NMPC horizon N [samples] (default 10)")
    g.add_argument("--harmonics", type=int, default=5,
                   help="Fourier harmonics of the stiffness in the NMPC's model (default 5)")
    g.add_argument("--rti", dest="nmpc_mode", action="store_const", const="rti", default="rti",
                   help="real-time iteration: one warm-started SQP step per sample (default)")
    g.add_argument("--full", dest="nmpc_mode", action="store_const", const="full",
                   help="solve to convergence at every sample")
    g.add_argument("--solver", default=None, choices=("ipopt", "fatrop", "qrqp", "osqp", "hpipm"),
                   help="NMPC solver: ipopt/fatrop (--full) or the QP of the SQP step qrqp/osqp/hpipm "
                   "(default qrqp with --rti, ipopt with --full)")
    g.add_argument("--computation-delay", dest="nmpc_delay", default="ignored",
                   help="NMPC computation time: ignored (acts at the sample), measured (the solve "
                   "time rounded up to samples, the controller busy meanwhile) or a fixed number of "
                   "samples (default ignored)")
    g.add_argument("--jit", dest="nmpc_jit", action="store_true",
                   help="JIT-compile the NMPC's solver functions with gcc (~2x faster solves after "
                   "minutes of compilation)")
    g.add_argument("--no-delay-compensation", dest="nmpc_compensate", action="store_false",
                   help="with a computation delay: solve from the measured state instead of the state "
                   "the NMPC's model predicts at the sample its torque acts")
    g.add_argument("--t-start", type=Quantity("time", "--t-start"), default=None,
                   help=unit_help("time", "NMPC: start on the reference at this time, from the static "
                                  "operating point (default 0)"))
    g.add_argument("--nmpc-weights", default=None, metavar="WA,WS,WACC,WU,WR",
                   help="NMPC stage weights on gear angle, gear speed, gear acceleration, torque above "
                   "feed-forward, torque rate, each >= 0 (default 1e4,1,1e-6,1e-3,1e-6)")


def _run_nmpc(args: argparse.Namespace) -> int:
    """``simulate --controller nmpc`` (gearctl.optimal.nmpc.simulate_nmpc)."""
    from gearctl._io import atomic_write_json
    from gearctl.errors import InputError, Interrupted
    from gearctl.optimal.nmpc import simulate_nmpc
    from gearctl.sim.cases import scenario

    flags = {"Ts": "--sample-time", "horizon": "--horizon", "harmonics": "--harmonics",
             "solver": "--solver", "torque_limit": "--torque-limit", "delay": "--computation-delay",
             "t_start": "--t-start", "weights": "--nmpc-weights", "t_end": "--t-end", "dt": "--dt",
             "mode": "--rti/--full"}
    if args.sample_time is None:
        raise InputError("--controller nmpc needs --sample-time (e.g. 100us)")
    for flag, value in (("--encoder-counts", args.encoder_counts), ("--observer",
                        None if args.observer == "none" else args.observer),
                        ("--current-bandwidth", args.current_bandwidth), ("--torque-rate-limit",
                        args.torque_rate_limit), ("--speed-filter", args.speed_filter_bandwidth),
                        ("--delay", args.drive_delay or None)):
        if value is not None:
            raise InputError(f"{flag} is not available with --controller nmpc (it measures the "
                             "exact state; its delay is --computation-delay)")
    weights = None
    if args.nmpc_weights is not None:
        try:
            weights = [float(v) for v in args.nmpc_weights.split(",")]
        except ValueError:
            raise InputError(f"--nmpc-weights must be 5 comma-separated numbers (got "
                             f"{args.nmpc_weights!r})") from None
    profile = None
    if args.profile is not None:
        from gearctl.sim.reference import AccelerationProfile

        profile = AccelerationProfile.from_csv(args.profile)
    try:
        cfg = scenario(profile=profile, case=args.load_case, controller="gear", plant=args.plant,
                       plant_model=args.plant_model, load_knowledge=args.load_knowledge,
                       damping_ratio=args.damping_ratio, dt=args.dt, t_end=args.t_end,
                       initial=args.initial, seed=args.seed, pair=pair_from_args(args))
        torque_limit = 60.0 if args.torque_limit is None else args.torque_limit
        res = simulate_nmpc(cfg, Ts=args.sample_time, horizon=args.horizon,
                            harmonics=args.harmonics, mode=args.nmpc_mode, solver=args.solver,
                            torque_limit=torque_limit, weights=weights, delay=args.nmpc_delay,
                            t_start=0.0 if args.t_start is None else args.t_start,
                            compensate=args.nmpc_compensate, jit=args.nmpc_jit,
                            quiet=args.quiet)
    except InputError as exc:
        msg = str(exc)
        for name, flag in {**_FLAGS, **flags}.items():
            msg = msg.replace(f"'{name}'", f"'{flag}'")
        raise InputError(msg) from None
    except Interrupted as exc:
        if exc.partial is not None:  # the computed samples are kept, marked as interrupted
            summary = exc.partial.summary()
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                atomic_write_json(args.out / "partial_summary.json", to_jsonable(summary))
            sys.stderr.write(f"interrupted at t = {summary['t_reached_s']:.6g} s after "
                             f"{summary['n_samples']} samples; metrics of the computed part:\n")
            sys.stderr.write(json.dumps(to_jsonable(summary), indent=1) + "\n")
        raise
    summary = res.summary()
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.out / "summary.json", to_jsonable(summary))
    if args.json:
        print_json(summary)
        return 0
    s = summary
    sys.stdout.write("\n".join([
        f"NMPC ({s['solver']}), Ts {s['Ts_s'] * 1e6:g} us, horizon {s['horizon']}, "
        f"{s['harmonics']} harmonics, |T1| <= {s['torque_limit_N_m']:g} N*m, computation delay "
        f"{s['delay']}{' (compensated)' if s['delay_compensation'] else ''}; t = "
        f"{s['t_start_s']:g} .. {s['t_reached_s']:g} s, case {args.load_case}, "
        f"{args.plant_model} plant",
        f"  solves {s['n_solves']} ({s['n_failed_solves']} failed), solve time mean / p99 "
        f"{s['solve_time_mean_s'] * 1e3:.3g} / {s['solve_time_p99_s'] * 1e3:.3g} ms "
        f"({'real time' if s['real_time_at_this_Ts'] else 'NOT real time'} at this Ts), delay "
        f"mean {s['delay_samples_mean']:.3g} samples; CPU per solve mean / p99 "
        f"{s['solve_cpu_time_mean_s'] * 1e3:.3g} / {s['solve_cpu_time_p99_s'] * 1e3:.3g} ms",
        f"  gear speed ripple p2p/RMS {s['gear_speed_ripple_p2p_rad_per_s']:.4g} / "
        f"{s['gear_speed_ripple_rms_rad_per_s']:.4g} rad/s (window from "
        f"{s['steady_window_start_s']:g} s{', truncated' if s['steady_window_truncated'] else ''})",
        f"  gear error steady mean    {s['gear_tracking_error_steady_mean_rad']:.4g} rad, speed "
        f"{s['gear_speed_error_steady_mean_rad_per_s']:.4g} rad/s",
        f"  input torque peak / RMS   {s['peak_input_torque_N_m']:.4g} / "
        f"{s['rms_input_torque_N_m']:.4g} N*m",
        f"  dynamic factor            {s['dynamic_factor']:.4g}"]) + "\n")
    return 0


#: scenario() parameter names that are flags of this command (messages name the flags).
_FLAGS = {"t_end": "--t-end", "dt": "--dt", "rtol": "--rtol", "output_rate": "--output-rate",
          "damping_ratio": "--damping-ratio", "kp": "--kp", "ki": "--ki", "method": "--integrator",
          "controller_stiffness": "--controller-stiffness", "load_knowledge": "--load-knowledge",
          "controller_dof": "--controller-dof", "seed": "--seed", "profile": "--profile"}


def run(args: argparse.Namespace) -> int:
    from gearctl.cli.cmd_train import train_dispatch  # --train FILE (a gear train)

    code = train_dispatch(args)
    if code is not None:
        return code
    from gearctl.errors import InputError

    if args.controller == "nmpc":
        return _run_nmpc(args)
    if args.t_start is not None:
        raise InputError("--t-start is only used with --controller nmpc")
    try:
        return _run(args)
    except InputError as exc:
        msg = str(exc)
        for name, flag in _FLAGS.items():
            msg = msg.replace(f"'{name}'", f"'{flag}'")
        raise InputError(msg) from None


def _run(args: argparse.Namespace) -> int:
    from gearctl._io import atomic_write_json
    from gearctl.errors import DivergenceError
    from gearctl.sim.cases import scenario, simulate

    pair = pair_from_args(args, helical=True)  # --helix-angle: a HelicalPair (docs/symbolic.md)
    profile = None
    if args.profile is not None:
        from gearctl.sim.reference import AccelerationProfile

        profile = AccelerationProfile.from_csv(args.profile)
    cfg = scenario(profile=profile, case=args.load_case, controller=args.controller,
                   controller_stiffness=args.controller_stiffness, plant=args.plant,
                   plant_model=args.plant_model, controller_model=args.controller_model,
                   load_knowledge=args.load_knowledge, damping_ratio=args.damping_ratio,
                   method=args.integrator, dt=args.dt,
                   rtol=args.rtol, t_end=args.t_end, output_rate=args.output_rate, kp=args.kp,
                   ki=args.ki, initial=args.initial, seed=args.seed, pair=pair,
                   controller_dof=args.controller_dof or args.plant)
    if args.out is not None:  # an output directory is created (atomic_open creates no parents)
        args.out.mkdir(parents=True, exist_ok=True)
    from gearctl.drive.cli import drive_options_from_args

    drive = drive_options_from_args(args)
    try:
        if drive is None:
            result = simulate(cfg)
            summary = result.summary()
        else:  # the digital drive: sampled controller, actuator, sensors (docs/drive.md)
            from gearctl.drive.sampled import simulate_sampled

            sampled = simulate_sampled(cfg, drive)
            result, summary = sampled.result, sampled.summary()
    except DivergenceError as exc:
        if args.out is not None and exc.partial is not None and hasattr(exc.partial, "to_npz"):
            exc.partial.to_npz(args.out / "partial.npz")
        raise
    if args.out is not None:
        result.to_npz(args.out / "result.npz")
        result.save_figures(args.out)
        atomic_write_json(args.out / "summary.json", to_jsonable(summary))
    if args.json:
        print_json(summary)
    else:
        s = summary
        lines = [cfg.label,
                 f"  steps {s['steps']:,} in {s['wall_time_s']:.2f} s "
                 f"({s.get('steps_per_s', float('nan')) / 1e6:.2f} M steps/s, {s['method']})",
                 f"  final pinion speed        {s['final_pinion_speed_rad_per_s']:.4f} rad/s",
                 f"  TE at 1 / 10 / 15 s       {s['te_at_1s_rad']:.4g} / {s['te_at_10s_rad']:.4g} / "
                 f"{s['te_at_15s_rad']:.4g} rad",
                 f"  TE steady mean / p2p      {s['te_steady_mean_rad']:.4g} / "
                 f"{s['te_steady_p2p_rad']:.4g} rad",
                 f"  gear speed ripple p2p/RMS {s['gear_speed_ripple_p2p_rad_per_s']:.4g} / "
                 f"{s['gear_speed_ripple_rms_rad_per_s']:.4g} rad/s",
                 f"  input torque peak / RMS   {s['peak_input_torque_N_m']:.4g} / "
                 f"{s['rms_input_torque_N_m']:.4g} N*m",
                 f"  dynamic factor            {s['dynamic_factor']:.4g}"]
        if "gear_tracking_error_steady_mean_rad" in s:
            lines.append(f"  gear error steady mean    {s['gear_tracking_error_steady_mean_rad']:.4g} rad, "
                         f"speed {s['gear_speed_error_steady_mean_rad_per_s']:.4g} rad/s "
                         "(against the kinematic reference)")
        if args.out is not None:
            lines.append(f"  written to {args.out}")
        sys.stdout.write("\n".join(lines) + "\n")
    return 0
