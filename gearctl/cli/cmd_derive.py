"""``gearctl derive``: the normal form of a gear-pair model, its laws and internal dynamics."""

from __future__ import annotations

import argparse

import numpy as np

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
    from gearctl.drive.cli import add_drive_arguments
    from gearctl.registry import PLANTS, STIFFNESS_MODELS

    p = sub.add_parser(
        "derive", help="derive the normal form, feedback laws and internal dynamics of a gear pair",
        description="Derive, symbolically, the input-output normal form of the gear-pair model "
        "(input: pinion torque T1): the relative degree, alpha and beta (y^(r) = alpha u + beta), "
        "the internal dynamics and its linearised eigenvalues at the operating point (pinion speed "
        "--speed, load --load, static mesh deflection). --emit-c DIR --discrete --sample-time Ts "
        "writes the simulated digital law (docs/drive.md). --train FILE derives a multi-stage "
        "train's shaft instead (as 'gearctl train derive FILE', docs/trains.md).")
    p.add_argument("--train", metavar="FILE", default=None,
                   help="a gear-train TOML file or shipped example (two_stage, three_stage): derive "
                   "the normal form of the train's --output shaft (output-shaft, input-shaft, a body "
                   "name or mesh:<stage>) instead of a pair's; only --output, --speed, --load and "
                   "--json apply")
    add_pair_arguments(p)
    if "--design" not in p._option_string_actions:  # older _common: --case is the pair's flag
        p.add_argument("--design", metavar="NAME", default=None,
                       help="built-in gear pair: " + ", ".join(case_names()) + " (--case NAME is "
                       "the deprecated spelling)")
        p.set_defaults(derive_own_design=True)
    m = p.add_argument_group("model")
    m.add_argument("--model", choices=PLANTS.names(), default="2dof",
                   help="2-DOF torsional (Eqs. 5.60-5.62) or 6-DOF with bearings (Eqs. 5.49-5.54)")
    m.add_argument("--output", metavar="OUTPUT", default=None,
                   help="controlled output y of the pair: pinion (default; collocated), gear, "
                   "mesh-deflection; with --train: output-shaft (default), input-shaft, a body name "
                   "or mesh:<stage>")
    m.add_argument("--stiffness", choices=STIFFNESS_MODELS.names(),
                   default=defaults.DERIVE_STIFFNESS_MODEL,
                   help=f"mesh-stiffness model (default {defaults.DERIVE_STIFFNESS_MODEL}, the "
                   "simulated plant's: the exported law is the simulated law)")
    m.add_argument("--mesh-stiffness", type=Quantity("stiffness", "--mesh-stiffness"),
                   help=unit_help("stiffness", "use this constant mesh stiffness instead of a model"))
    m.add_argument("--harmonics", type=int, default=10,
                   help="Fourier harmonics of the mesh stiffness (default 10)")
    m.add_argument("--damping", type=Quantity("damping", "--damping"),
                   help=unit_help("damping", "mesh damping c_m (default from --damping-ratio)"))
    m.add_argument("--damping-ratio", type=float, default=defaults.DAMPING_RATIO,
                   help=f"damping ratio zeta of the mesh mode [-] (default {defaults.DAMPING_RATIO})")
    m.add_argument("--speed", type=Quantity("angular_speed", "--speed"), default=400.0,
                   help=unit_help("angular_speed", "pinion speed at the operating point (default 400)"))
    m.add_argument("--load", type=Quantity("torque", "--load"), default=None,
                   help=unit_help("torque", "resisting load torque T2 on the gear (default 20; "
                                  "with --train: the file's)"))
    p.add_argument("--latex", action="store_true", help="print the expressions as LaTeX")
    p.add_argument("--symbols", action="store_true",
                   help="keep J1, J2, r1, r2, c_m as symbols in the printed expressions (2dof)")
    p.add_argument("--emit-c", metavar="DIR",
                   help="write the derived laws (alpha, beta, linearizing_law, tracking_law, "
                   "internal_dynamics, dynamics; names prefixed by --prefix) as standalone C source "
                   "+ header into DIR; with --discrete the digital controller (init/step)")
    p.add_argument("--prefix", default=None,
                   help="prefix of every exported C symbol (default gearctl_<model>_<output>_, "
                   "with --discrete gear_)")
    p.add_argument("--discrete", action="store_true",
                   help="with --emit-c: the sampled law of --output (baseline/pinion/gear as "
                   "simulated) with its integrators, filters and observer, at --sample-time")
    p.add_argument("--float32", action="store_true", help="with --discrete: float instead of double")
    add_drive_arguments(p)
    shared = {"help", "train", "output", "speed", "load"}
    pair_only: dict[str, tuple[str, object]] = {}
    for a in p._actions:  # the first flag of a dest names it (--design before --case)
        if a.dest not in shared and a.option_strings:
            pair_only.setdefault(a.dest, (a.option_strings[0], a.default))
    add_common_arguments(p)
    p.set_defaults(handler=run, derive_pair_only=pair_only)


PAIR_OUTPUTS = ("pinion", "gear", "mesh-deflection")
PAIR_LOAD = 20.0  # [N*m] the pair's resisting load at the operating point (--load default)


def run(args: argparse.Namespace) -> int:
    import sys

    from gearctl._validate import check_int
    from gearctl.errors import InputError
    from gearctl.models import operating_point, pair2dof, pair6dof

    if args.train is not None:
        return run_train(args)
    if args.output is None:
        args.output = "pinion"
    elif args.output not in PAIR_OUTPUTS:
        raise InputError(f"'--output' of a gear pair must be one of {', '.join(PAIR_OUTPUTS)} (got "
                         f"{args.output!r}; a train's shafts need --train FILE)")
    if args.load is None:
        args.load = PAIR_LOAD
    if getattr(args, "derive_own_design", False):
        if args.case and not args.design:
            sys.stderr.write("note: --case NAME is deprecated for the gear pair; use --design NAME\n")
        args.case = args.design or args.case
    if args.discrete and not args.emit_c:
        raise InputError("--discrete needs --emit-c DIR")
    if args.float32 and not args.discrete:
        raise InputError("--float32 needs --discrete (the continuous export is double)")
    if args.prefix is not None and not __import__("re").fullmatch(r"[A-Za-z_]\w*", args.prefix):
        raise InputError(f"'--prefix' must be a C identifier such as gear_ (got {args.prefix!r})")
    pair = pair_from_args(args, helical=True)  # --helix-angle: the transverse section (docs/symbolic.md)
    n_harm = check_int("--harmonics", args.harmonics, minimum=0, maximum=200)
    if args.mesh_stiffness is not None:
        stiffness = args.mesh_stiffness
    else:
        from gearctl.stiffness import mesh_stiffness

        stiffness = mesh_stiffness(pair, model=args.stiffness)
    kwargs = {"symbolic_constants": True} if (args.symbols and args.model == "2dof") else {}
    build = pair2dof if args.model == "2dof" else pair6dof
    system = build(pair, stiffness, damping=args.damping, damping_ratio=args.damping_ratio,
                   output=args.output, n_harmonics=n_harm, load=args.load, **kwargs)
    nf = system.normal_form()
    x_op, u_op, p_op = operating_point(system, pinion_speed=args.speed, load_torque=args.load)
    stab = nf.internal_stability(x_op, p_op)
    md = system.metadata
    delta = float(md["mesh_force"](x_op, p_op)) / float(md["stiffness_function"](x_op[0], p_op))
    summary = nf.summary()
    summary.update({
        "model": args.model,
        "output": args.output,
        "stiffness": md["stiffness"],
        "k_mean_N_per_m": md["k_mean"],
        "mesh_damping_N_s_per_m": md["c_m"],
        "operating_point": {"pinion_speed_rad_per_s": float(args.speed), "load_N_m": float(args.load),
                            "static_deflection_m": delta, "x": x_op.tolist(),
                            "pinion_torque_N_m": float(u_op[0])},
        "internal_stability": stab.summary(),
        "expressions": {"text": _text_expressions(nf)},
    })
    if md.get("helical"):  # the transverse values and the static axial mesh force (6-DOF)
        helical = pair.helical_summary()
        if "axial_force" in md:
            helical["static_axial_force_N"] = float(md["axial_force"](x_op, p_op))
        summary["helical"] = helical
    if args.latex:
        summary["expressions"]["latex"] = nf.latex()
    if args.emit_c and args.discrete:
        summary["emitted_c"] = _emit_discrete(args, pair)
    elif args.emit_c:
        import casadi as ca

        from gearctl.symbolic.codegen import emit_c

        name = f"gearctl_{args.model}_{args.output.replace('-', '_')}"
        prefix = args.prefix if args.prefix is not None else name + "_"
        funcs = [nf.alpha, nf.beta, nf.linearizing_law, nf.tracking_law, nf.internal_dynamics,
                 system.dynamics]
        renamed = []
        for fn in funcs:
            xs = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()
            renamed.append(ca.Function(prefix + fn.name(), xs, fn.call(xs), fn.name_in(), fn.name_out()))
        path = emit_c(renamed, args.emit_c, name=name)
        summary["emitted_c"] = [str(path), str(path.with_suffix(".h"))]
    if args.json:
        print_json(summary)
        return 0
    lines = [
        f"{args.model} gear pair, input pinion torque T1, output {args.output}; {md['stiffness']}, "
        f"k_mean {md['k_mean']:.4g} N/m, c_m {md['c_m']:.4g} N*s/m",
        f"parameters p = [{', '.join(system.param_names)}] = {np.round(p_op, 6).tolist()}",
        f"relative degree: {nf.relative_degree}",
        f"internal coordinates eta = [{', '.join(nf.eta_names)}]",
        "",
        nf.latex() if args.latex else _text_expressions(nf),
        "",
        f"operating point: pinion {args.speed:g} rad/s, load {args.load:g} N*m, static deflection "
        f"{delta:.4g} m, T1 = {u_op[0]:.4g} N*m",
        "linearised internal dynamics eigenvalues [1/s]: "
        + (", ".join(_fmt_complex(z) for z in stab.eigenvalues) if stab.eigenvalues.size else "(none)")
        + f"  -> {stab.classification}",
    ]
    if "helical" in summary:
        h = summary["helical"]
        lines.append(f"helical: beta {np.degrees(h['helix_angle_rad']):.4g} deg (beta_b "
                     f"{np.degrees(h['base_helix_angle_rad']):.4g} deg), transverse module "
                     f"{h['transverse_module_m'] * 1e3:.4g} mm, eps_alpha "
                     f"{h['transverse_contact_ratio']:.4g}, eps_beta {h['overlap_ratio']:.4g}"
                     + (f", static axial mesh force {h['static_axial_force_N']:.4g} N"
                        if "static_axial_force_N" in h else ""))
    if nf.notes:
        lines += ["notes:"] + [f"  {n}" for n in nf.notes]
    if args.emit_c:
        lines.append(f"C code written: {', '.join(summary['emitted_c'])}")
    print("\n".join(lines))
    return 0


def run_train(args: argparse.Namespace) -> int:
    """``gearctl derive --train FILE``: the same result as ``gearctl train derive FILE``."""
    from gearctl.cli.cmd_train import print_train_derivation
    from gearctl.errors import InputError
    from gearctl.models.drivetrain import OUTPUT_ALIASES, derive_train
    from gearctl.models.train_config import load_train

    given = sorted(opt for dest, (opt, default) in getattr(args, "derive_pair_only", {}).items()
                   if getattr(args, dest, default) != default)
    if given:
        raise InputError(f"{', '.join(given)} appl{'ies' if len(given) == 1 else 'y'} to a gear "
                         "pair, not to --train (with --train only --output, --speed, --load and "
                         "--json apply)")
    train = load_train(args.train)
    output = args.output if args.output is not None else "output-shaft"
    valid = [*OUTPUT_ALIASES, *(b.name for b in train.bodies), *(f"mesh:{m.name}" for m in train.meshes)]
    if output not in valid:
        raise InputError(f"'--output' = {output!r} is not a shaft of train {train.name!r} (valid: "
                         f"{', '.join(valid)})")
    d = derive_train(train, output, args.speed, args.load)
    if args.json:
        print_json(d)
        return 0
    print_train_derivation(d)
    return 0


def _emit_discrete(args: argparse.Namespace, pair) -> list[str]:
    """The simulated digital law of --output as C (gearctl.drive.emit)."""
    from gearctl.drive.cli import drive_options_from_args
    from gearctl.drive.emit import emit_controller_c
    from gearctl.errors import InputError
    from gearctl.sim.cases import build_loop, scenario

    if args.model != "2dof" or args.output not in ("pinion", "gear"):
        raise InputError("--discrete exports the simulated 2-DOF laws: --model 2dof and --output "
                         f"pinion or gear (got --model {args.model} --output {args.output})")
    if args.mesh_stiffness is not None:
        raise InputError("--discrete uses the stiffness model of --stiffness (the simulated law); "
                         "drop --mesh-stiffness")
    if args.sample_time is None:
        raise InputError("--discrete needs --sample-time (e.g. 100us)")
    law = args.output
    options = drive_options_from_args(args, law=law)
    cfg = scenario(case=None, controller=law, load=float(args.load), plant_model=args.stiffness,
                   damping_ratio=args.damping_ratio, load_knowledge="nominal", pair=pair, t_end=1.0)
    loop = build_loop(cfg)
    paths = emit_controller_c(loop, options, args.emit_c,
                              prefix=args.prefix if args.prefix is not None else "gear_",
                              float32=args.float32,
                              parameters={"stiffness model": args.stiffness,
                                          "gear reference offset (static lag) [rad]":
                                              loop.reference.gear_offset,
                                          "damping ratio": args.damping_ratio,
                                          "nominal load T2 [N*m]": float(args.load)})
    return [str(p) for p in paths]


def _text_expressions(nf) -> str:
    return str(nf).split("\n", 1)[1] if "\n" in str(nf) else str(nf)


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.6g}j"
