"""``gearctl train``: multi-stage gear trains described in TOML (docs/trains.md).

``gearctl train show FILE`` prints the bodies, stages and ratios; ``gearctl train derive FILE
--output output-shaft`` derives the normal form of a shaft (relative degree, alpha, beta,
internal dynamics and its eigenvalues at a steady operating point). FILE is a path or the name
of a shipped example (``two_stage``, ``three_stage``).
"""

from __future__ import annotations

import argparse

from gearctl.cli._common import Quantity, add_common_arguments, print_json, unit_help


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train", help="multi-stage gear trains: show a train, derive a shaft's normal form",
        description="A parallel-axis spur gear train from a TOML [train] table (bodies, stages, "
        "shafts; see docs/trains.md). FILE: a path or a shipped example (two_stage, three_stage).")
    tsub = p.add_subparsers(dest="train_command", metavar="ACTION", parser_class=type(p))
    show = tsub.add_parser("show", help="bodies, stages, ratios, centre distances",
                           description="Print the train's bodies (inertias, speeds), stages "
                           "(teeth, ratio, module, centre distance, contact ratio) and shafts.")
    show.add_argument("file", metavar="FILE", help="train TOML file or shipped example name")
    add_common_arguments(show)
    show.set_defaults(handler=run_show)
    der = tsub.add_parser(
        "derive", help="normal form of a shaft of the train",
        description="Derive the input-output normal form (input: motor torque) for a shaft of the "
        "train: relative degree, alpha and beta (y^(r) = alpha u + beta), the internal "
        "coordinates and the eigenvalues of the linearised internal dynamics at a steady "
        "operating point (motor speed --speed, static mesh deflections).")
    der.add_argument("file", metavar="FILE", help="train TOML file or shipped example name")
    der.add_argument("--output", default="output-shaft",
                     help="output-shaft (default), input-shaft, a body name, or mesh:<stage> "
                     "(that stage's deflection)")
    der.add_argument("--speed", type=Quantity("angular_speed", "--speed"), default=400.0,
                     help=unit_help("angular_speed", "motor speed at the operating point "
                                    "(default 400)"))
    der.add_argument("--load", type=Quantity("torque", "--load"), default=None,
                     help=unit_help("torque", "load torque on the output (default: the file's)"))
    der.add_argument("--expressions", action="store_true",
                     help="also print alpha, beta and the internal dynamics (long for 3 stages)")
    add_common_arguments(der)
    der.set_defaults(handler=run_derive)
    sim = tsub.add_parser(
        "simulate", help="closed loop under the exact linearising law of one shaft",
        description="Run up the train (the thesis' motor profile, 400 rad/s at 3 s, mapped to the "
        "controlled shaft by the kinematic ratio) under the exact input-output linearising law "
        "of --law (the model, load and stiffness known exactly; error dynamics (s + pole)^r) and "
        "print the output shaft's speed-error ripple and the TE per stage in the steady window.")
    sim.add_argument("file", metavar="FILE", help="train TOML file or shipped example name")
    sim.add_argument("--law", default="output-shaft",
                     help="the shaft the law controls: output-shaft (default), input-shaft or a "
                     "body name")
    sim.add_argument("--pole", type=float, default=40.0,
                     help="error-dynamics pole p of (s + p)^r [1/s] (default 40)")
    sim.add_argument("--t-end", type=Quantity("time", "--t-end"), default=4.0,
                     help=unit_help("time", "horizon (default 4)"))
    sim.add_argument("--dt", type=Quantity("time", "--dt"), default=5e-6,
                     help=unit_help("time", "RK4 step (default 5e-6)"))
    sim.add_argument("--steady-from", type=Quantity("time", "--steady-from"), default=None,
                     help=unit_help("time", "start of the steady window (default: last third)"))
    add_common_arguments(sim)
    sim.set_defaults(handler=run_simulate)
    p.set_defaults(handler=lambda args: _usage(p))


def _usage(parser: argparse.ArgumentParser) -> int:
    from gearctl.errors import InputError

    raise InputError("'gearctl train' needs an action: show FILE or derive FILE (see "
                     "'gearctl train --help')")


def run_show(args: argparse.Namespace) -> int:
    from gearctl.models.train_config import load_train

    train = load_train(args.file)
    s = train.summary()
    if args.json:
        print_json(s)
        return 0
    lines = [f"train {s['name']!r}: motor on {s['motor']!r}, load {s['load_torque_N_m']:g} N*m on "
             f"{s['load']!r}, total ratio {s['total_ratio']:.6g}"]
    for b in s["bodies"]:
        lines.append(f"  body {b['name']:<14} J = {b['inertia_kg_m2']:.4g} kg*m^2, speed "
                     f"{b['speed_per_motor_speed']:.6g} x motor")
    for st in s["stages"]:
        lines.append(f"  stage {st['name']:<13} {st['driver']} -> {st['driven']}: z "
                     f"{st['teeth'][0]}/{st['teeth'][1]} (ratio {st['ratio']:.6g}), m "
                     f"{st['module_m'] * 1e3:g} mm, a {st['center_distance_m'] * 1e3:.6g} mm, "
                     f"contact ratio {st['contact_ratio']:.4f}")
    for sh in s["shafts"]:
        lines.append(f"  shaft {sh['name']:<13} {sh['bodies'][0]} - {sh['bodies'][1]}: "
                     f"{sh['stiffness_N_m_per_rad']:.4g} N*m/rad, {sh['damping_N_m_s_per_rad']:.4g} "
                     f"N*m*s/rad")
    print("\n".join(lines))
    return 0


def run_derive(args: argparse.Namespace) -> int:
    from gearctl.models.drivetrain import derive_train
    from gearctl.models.train_config import load_train

    train = load_train(args.file)
    d = derive_train(train, args.output, args.speed, args.load, expressions=args.expressions)
    if args.json:
        print_json(d)
        return 0
    print_train_derivation(d)
    return 0


def print_train_derivation(d: dict) -> None:
    """Print the text form of a :func:`~gearctl.models.drivetrain.derive_train` result ``d``."""
    st = d["internal_stability"]
    eig = [complex(a, b) for a, b in zip(st["eigenvalues_real_per_s"],
                                         st["eigenvalues_imag_rad_per_s"], strict=True)]
    lines = [
        f"train {d['train']!r}, input motor torque T_m, output {d['output']}",
        f"relative degree: {d['relative_degree']}",
        f"internal coordinates eta = [{', '.join(d['internal_coordinates'])}]",
        f"operating point: motor {d['operating_point']['motor_speed_rad_per_s']:g} rad/s, load "
        f"{d['operating_point']['load_N_m']:g} N*m, T_m = "
        f"{d['operating_point']['motor_torque_N_m']:.6g} N*m",
        f"alpha = {d['alpha_at_operating_point']:.6g}, beta = {d['beta_at_operating_point']:.6g} "
        "at the operating point",
        "linearised internal dynamics eigenvalues [1/s]: "
        + (", ".join(f"{z.real:.6g}{z.imag:+.6g}j" if z.imag else f"{z.real:.6g}" for z in eig)
           or "(none)") + f"  -> {st['classification']} (frozen at the operating angle)",
        "at the mean mesh stiffness: " + _eigs(d["internal_stability_mean_stiffness"])
        + f"  -> {d['internal_stability_mean_stiffness']['classification']}",
    ]
    if "expressions" in d:
        lines += ["", d["expressions"]["text"]]
    print("\n".join(lines))


def run_simulate(args: argparse.Namespace) -> int:
    from gearctl.models.train_config import load_train
    from gearctl.models.train_sim import simulate_train
    from gearctl.sim.reference import default_profile

    train = load_train(args.file)
    result = simulate_train(train, args.law, profile=default_profile(), pole=args.pole,
                            t_end=args.t_end, dt=args.dt)
    s = result.summary(args.steady_from)
    if args.json:
        print_json(s)
        return 0
    print(f"law on {s['controlled']!r} (relative degree {s['relative_degree']}), steady window "
          f"from {s['steady_from_s']:g} s: output speed error p2p "
          f"{s['output_speed_error_p2p_rad_per_s']:.4g} rad/s, RMS "
          f"{s['output_speed_error_rms_rad_per_s']:.4g} rad/s; TE p2p per stage "
          + ", ".join(f"{k} {v:.4g} rad" for k, v in s["te_p2p_rad"].items())
          + f"; max |T_m| {s['motor_torque_max_N_m']:.4g} N*m")
    return 0


def _eigs(summary: dict) -> str:
    vals = [complex(a, b) for a, b in zip(summary["eigenvalues_real_per_s"],
                                          summary["eigenvalues_imag_rad_per_s"], strict=True)]
    return ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" if z.imag else f"{z.real:.6g}"
                     for z in vals) or "(none)"


# ============================================================ gearctl simulate --train FILE
#: Options of ``gearctl simulate`` that also apply with ``--train`` (the others are the pair's).
TRAIN_SIMULATE_OPTIONS = ("train", "load_case", "controller", "controller_stiffness",
                          "load_knowledge", "damping_ratio", "integrator", "dt", "rtol", "t_end",
                          "output_rate", "kp", "ki", "seed", "out", "json", "quiet", "handler",
                          "command", "verbose", "no_progress", "_simulate_defaults")


#: TrainScenario names -> the simulate flags (error messages name the flags).
_TRAIN_FLAGS = {"t_end": "--t-end", "dt": "--dt", "rtol": "--rtol", "output_rate": "--output-rate",
                "damping_ratio": "--damping-ratio", "kp": "--kp", "ki": "--ki",
                "method": "--integrator", "load_knowledge": "--load-knowledge", "seed": "--seed",
                "stiffness_scale": "--controller-stiffness scale", "case": "--case"}


class _LawChoices(tuple):
    """The pair's law names (listed in --help), which also accept the train laws by name: the
    aliases of :data:`gearctl.run.train_loop.LAW_ALIASES` do not need this, but
    ``input-shaft``, ``output-shaft`` and body names do; :func:`train_dispatch` refuses them
    without ``--train``."""

    def __contains__(self, item: object) -> bool:
        return isinstance(item, str) and bool(item)


def extend_simulate_parser(p: argparse.ArgumentParser) -> None:
    """Let ``gearctl simulate --controller`` take train law names and remember the defaults (so
    that :func:`train_dispatch` can tell which pair-only options were given)."""
    for action in p._actions:
        if "--controller" in action.option_strings and action.choices is not None:
            action.choices = _LawChoices((*action.choices, "input-shaft", "output-shaft"))
    first: dict[str, object] = {}  # argparse fills a dest from its FIRST action's default
    for a in p._actions:
        if a.dest != "help":
            first.setdefault(a.dest, a.default)
    p.set_defaults(_simulate_defaults=first)


def _option_name(dest: str) -> str:
    return "--" + dest.replace("_", "-") if dest != "load_case" else "--case"


def train_dispatch(args: argparse.Namespace) -> int | None:
    """Run ``gearctl simulate --train FILE`` (None when ``--train`` is not given).

    Without ``--train`` a train law name in ``--controller`` is a one-line error; with it, every
    pair-only option that differs from its default is one.
    """
    from gearctl.errors import InputError
    from gearctl.registry import LAWS

    train_file = getattr(args, "train", None)
    if train_file is None:
        if args.controller not in (*LAWS.names(), "nmpc"):  # nmpc: cmd_simulate._run_nmpc
            raise InputError(f"'--controller' = {args.controller!r} is not a pair law "
                             f"({', '.join(LAWS.names())}); train laws (input-shaft, "
                             f"output-shaft, a body name) need --train FILE")
        return None
    defaults = getattr(args, "_simulate_defaults", {})
    given = [d for d, v in vars(args).items()
             if d not in TRAIN_SIMULATE_OPTIONS and d in defaults and v != defaults[d]]
    if given:
        flags = ", ".join(_option_name(d) for d in sorted(given))
        raise InputError(f"{flags}: pair option(s), not valid with --train (the train file "
                         f"gives the gears; valid with --train: --case, --controller, "
                         f"--controller-stiffness scale:F, --load-knowledge known|nominal, "
                         f"--damping-ratio, --integrator, --dt, --rtol, --t-end, --output-rate, "
                         f"--kp, --ki, --seed, --out, --json)")
    try:
        return _simulate_train(args, defaults)
    except InputError as exc:
        msg = str(exc)
        for name, flag in _TRAIN_FLAGS.items():
            msg = msg.replace(f"'{name}'", f"'{flag}'")
        raise InputError(msg) from None


def _stiffness_scale(spec: str) -> float:
    from gearctl.errors import InputError
    from gearctl.sim.controllers import parse_stiffness_spec

    sp = parse_stiffness_spec(spec)
    if sp.harmonics is not None or sp.phase != 0.0:
        raise InputError(f"'--controller-stiffness' = {spec!r}: with --train only 'full' or "
                         f"'scale:F' (the controller's mesh stiffness = F x the plant's)")
    return sp.scale


def _simulate_train(args: argparse.Namespace, defaults: dict) -> int:
    import math
    import sys

    from gearctl._io import atomic_write_json, to_jsonable
    from gearctl.models.train_config import load_train
    from gearctl.run.train_loop import TrainScenario, simulate_train_case

    train = load_train(str(args.train))
    zeta = None if args.damping_ratio == defaults.get("damping_ratio") else args.damping_ratio
    dt = None if args.dt == defaults.get("dt") else args.dt
    sc = TrainScenario(train, args.controller, case=args.load_case,
                       load_knowledge=args.load_knowledge, damping_ratio=zeta,
                       stiffness_scale=_stiffness_scale(args.controller_stiffness),
                       kp=args.kp, ki=args.ki, t_end=args.t_end, dt=dt,
                       output_rate=args.output_rate, seed=args.seed, method=args.integrator,
                       rtol=args.rtol, settling=1.0)
    m = simulate_train_case(sc)
    summary = {"train": train.name, "controller": sc.law, "case": sc.case,
               "load_knowledge": sc.load_knowledge, "damping_ratio": zeta,
               "stiffness_scale": sc.stiffness_scale, "t_end_s": sc.t_end, **m,
               "notes": ["gear_* keys are the output shaft's (load body), pinion_* the motor "
                         "body's; te_* the overall TE theta_out - theta_motor / i [rad]; "
                         "mesh force and dynamic factor of the last stage; te_per_stage from "
                         "the stored samples",
                         "steady window from the end of the run-up (3 s) + 1 s; a horizon that "
                         "ends before it gives the second half of the run"]}
    caveat = ""
    if sc.method == "rk4" and sc.law not in ("baseline", "input-shaft"):
        caveat = (f"RK4 at a fixed step is not accurate for the {sc.law} law: each stiffness jump "
                  f"excites its fast internal mode and the ripple falls with the step (two_stage, "
                  f"output-shaft law: 0.36 rad/s at 5 us, 0.011 with --integrator auto; "
                  f"docs/trains.md); use --integrator auto")
        summary["notes"].append(caveat)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.out / "summary.json", to_jsonable(summary))
    if args.json:
        print_json(summary)
        return 0
    step = (f"RK4 dt {m['dt_s']:g} s (fastest mode {m['fastest_mode_1_per_s']:.4g} 1/s)"
            if sc.method == "rk4" else f"adaptive, rtol {sc.rtol:g}")
    lines = [f"train {train.name!r}, {sc.law} law (relative degree {m['relative_degree']}), "
             f"case {sc.case}, load {sc.load_knowledge}; {m['steps']:,} steps, {step}",
             f"  output-shaft ripple p2p/RMS {m['gear_speed_ripple_p2p_rad_per_s']:.4g} / "
             f"{m['gear_speed_ripple_rms_rad_per_s']:.4g} rad/s (100 Hz high-pass, steady "
             f"window from {m['steady_start_s']:g} s)",
             f"  output tracking mean        {m['gear_tracking_error_steady_mean_rad']:.4g} rad, "
             f"speed {m['gear_speed_error_steady_mean_rad_per_s']:.4g} rad/s -> "
             f"{'tracks' if m['tracks'] else 'does NOT track'}",
             f"  motor torque peak / RMS     {m['peak_input_torque_N_m']:.4g} / "
             f"{m['rms_input_torque_N_m']:.4g} N*m",
             "  TE p2p per stage            " + ", ".join(
                 f"{k} {v['te_steady_p2p_rad']:.4g} rad" for k, v in m["te_per_stage"].items())]
    if caveat:
        lines.append(f"  note: {caveat}")
    if not math.isfinite(m["gear_speed_ripple_p2p_rad_per_s"]):
        lines.append("  (no steady window: a longer --t-end)")
    if args.out is not None:
        lines.append(f"  written to {args.out}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
