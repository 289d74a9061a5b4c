"""``gearctl stability``: Floquet stability of a law at constant pinion speeds (issue 11)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from gearctl.cli._common import (
    Quantity,
    add_common_arguments,
    add_pair_arguments,
    pair_from_args,
    print_json,
    unit_help,
)
from gearctl.errors import InputError

#: Keys printed by ``--json`` beside the bands.
JSON_KEYS = ("unstable_bands_rad_per_s", "max_growth_rate_per_s", "speed_at_max_growth_rad_per_s")


def parse_grid(text: str, name: str, kind: str, low: float, high: float | None,
               unit_word: str) -> np.ndarray:
    """``VALUE`` or ``LO:HI:N`` (N >= 2 values, HI > LO) -> values in SI, each in the valid range.

    Raises
    ------
    InputError
        Malformed text, an empty or inverted range, a value outside (low, high).
    """
    from gearctl.units import parse_quantity

    parts = [p.strip() for p in str(text).split(":")]
    rng = f"> {low:g}" if high is None else f"in ({low:g}, {high:g})"
    try:
        if len(parts) == 1:
            vals = np.array([parse_quantity(parts[0], kind, name)])
        elif len(parts) == 3:
            lo = parse_quantity(parts[0], kind, name)
            hi = parse_quantity(parts[1], kind, name)
            try:
                n = int(parts[2])
            except ValueError:
                raise InputError(f"{name}: the count in LO:HI:N must be an integer (got "
                                 f"{parts[2]!r})") from None
            if n < 2 or not hi > lo:
                raise InputError(f"{name}: the range {text!r} is empty or inverted (need HI > LO "
                                 f"and N >= 2, values {rng}{unit_word})")
            vals = np.linspace(lo, hi, n)
        else:
            raise InputError(f"{name} must be a value or LO:HI:N (got {text!r})")
    except InputError:
        raise
    except Exception as exc:  # pragma: no cover - parse_quantity raises InputError
        raise InputError(f"{name}: cannot read {text!r} ({exc})") from None
    bad = (vals <= low) | (vals >= high) if high is not None else vals <= low
    if np.any(bad) or not np.all(np.isfinite(vals)):
        raise InputError(f"{name} must be {rng}{unit_word} (got {text!r})")
    return vals


class _LawsOrShafts(tuple):
    """``choices`` of ``--controller``: the registered laws (what --help and the contract test
    list); any name passes argparse, since a train's shaft names are known only after --train
    is read -- :func:`run` and :func:`run_train` validate it with a one-line error."""

    def __contains__(self, item: object) -> bool:
        return isinstance(item, str)


def register(subparsers: argparse._SubParsersAction) -> None:
    from gearctl import defaults
    from gearctl.catalog import case_names
    from gearctl.registry import LAWS, STIFFNESS_MODELS

    p = subparsers.add_parser(
        "stability", help="Floquet stability charts of a law at constant pinion speed",
        description="Monodromy matrices over one mesh period at constant pinion speed, for a "
        "law's internal dynamics (the normal form; for the pinion law the gear riding on the mesh "
        "spring with the pinion pinned) or the whole closed loop; prints the unstable speed bands "
        "and the largest growth rate; --damping-ratio / --stiffness-scale ranges LO:HI:N give a "
        "chart (--plot FILE). See docs/stability.md.", conflict_handler="resolve")
    add_pair_arguments(p)
    p.add_argument("--design", dest="case", metavar="NAME", default=None,
                   help="built-in gear pair: " + ", ".join(case_names()))
    p.add_argument("--controller", default=None, metavar="LAW|SHAFT", choices=_LawsOrShafts(LAWS.names()),
                   help=f"control law: {', '.join(LAWS.names())} (default {defaults.CONTROLLER}; "
                   "baseline: closed loop only); with --train the shaft whose angle the exact "
                   "linearising law controls: output-shaft (default), input-shaft or a body name")
    p.add_argument("--view", choices=("internal", "closed-loop"), default="internal",
                   help="the law's internal dynamics or the whole closed loop (default internal)")
    p.add_argument("--speeds", default=None, metavar="LO:HI:N",
                   help="pinion speeds (with --train: motor speeds), a value or LO:HI:N [bare "
                   "number: rad/s] (default 300:420:121; with --train 400)")
    p.add_argument("--train", metavar="FILE", default=None,
                   help="a gear-train TOML file or shipped example (two_stage, three_stage): "
                   "stability of the train's closed loop at constant motor speed (Floquet on the "
                   "common mesh period, Lyapunov exponents along a trajectory; docs/stability.md)")
    p.add_argument("--method", choices=("floquet", "lyapunov", "both"), default="both",
                   help="with --train: exact Floquet on the common period of the meshes, the "
                   "largest Lyapunov exponent (quasi-periodic view), or both (default; Floquet is "
                   "skipped with a note when the common period is too long)")
    p.add_argument("--pole", type=float, default=40.0,
                   help="with --train: error dynamics (s + pole)^r of the law, > 0 [1/s] "
                   "(default 40, as gearctl train simulate)")
    p.add_argument("--horizon", type=int, default=200, metavar="N",
                   help="with --train: Lyapunov averaging window in periods of the fastest mesh, "
                   "in [2, 1000000] (default 200)")
    p.add_argument("--damping-ratio", default=str(defaults.DAMPING_RATIO), metavar="Z|LO:HI:N",
                   help=f"mesh damping ratio(s), each in (0, 1) [-] (default "
                   f"{defaults.DAMPING_RATIO:g})")
    p.add_argument("--stiffness-scale", default="1", metavar="S|LO:HI:N",
                   help="factor(s) on the true plant's mesh stiffness, each > 0 [-] (default 1)")
    p.add_argument("--plant-model", default=defaults.PLANT_MODEL,
                   choices=STIFFNESS_MODELS.names(),
                   help=f"stiffness model of the true plant (default {defaults.PLANT_MODEL})")
    p.add_argument("--controller-model", default=None,
                   choices=STIFFNESS_MODELS.names(),
                   help="stiffness model the controller knows (default: the plant's)")
    p.add_argument("--controller-stiffness", default="full", metavar="SPEC",
                   help="the controller's stiffness: full, harmonics:N, scale:F (default full)")
    p.add_argument("--load-knowledge", choices=("known", "nominal", "estimated"),
                   default=defaults.LOAD_KNOWLEDGE,
                   help=f"what the controller knows of the load (default {defaults.LOAD_KNOWLEDGE})")
    p.add_argument("--load", type=Quantity("torque", "--load"), default=None,
                   help=unit_help("torque", "constant load torque T2 (default: load case 1's)"))
    p.add_argument("--kp", type=float, default=None, help="Kp of the error dynamics [1/s]")
    p.add_argument("--ki", type=float, default=None, help="Ki of the error dynamics [1/s^2]")
    p.add_argument("--steps", type=int, default=None,
                   help="RK4 steps per mesh period (default: from the fastest mode)")
    p.add_argument("--plot", type=Path, metavar="FILE", default=None,
                   help="write the chart (PNG or SVG) to FILE")
    add_common_arguments(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from gearctl import defaults
    from gearctl.registry import LAWS
    from gearctl.stability import stability_chart

    if args.train is not None:
        return run_train(args)
    if args.controller is None:
        args.controller = defaults.CONTROLLER
    if args.controller not in LAWS:
        raise InputError(f"--controller must be one of {list(LAWS.names())} for a gear pair (got "
                         f"{args.controller!r}; shaft names need --train FILE)")
    speeds = parse_grid(args.speeds or "300:420:121", "--speeds", "angular_speed", 0.0, None,
                        " rad/s")
    zetas = parse_grid(args.damping_ratio, "--damping-ratio", "dimensionless", 0.0, 1.0, "")
    scales = parse_grid(args.stiffness_scale, "--stiffness-scale", "dimensionless", 0.0, None, "")
    if args.plot is not None and args.plot.suffix.lower() not in (".png", ".svg"):
        raise InputError(f"--plot must name a .png or .svg file (got {str(args.plot)!r})")
    if args.steps is not None and not 8 <= args.steps <= 200_000:
        raise InputError(f"--steps must be in [8, 200000] (got {args.steps})")
    kw: dict[str, Any] = {"pair": pair_from_args(args, helical=True), "plant_model": args.plant_model,
                          "controller_model": args.controller_model,
                          "controller_stiffness": args.controller_stiffness,
                          "load_knowledge": args.load_knowledge}
    if args.load is not None:
        kw["load"] = float(args.load)
        kw["case"] = None
    if args.kp is not None:
        kw["kp"] = args.kp
    if args.ki is not None:
        kw["ki"] = args.ki
    chart = stability_chart(args.controller, speeds, damping_ratios=zetas,
                            stiffness_scales=scales,
                            view="closed_loop" if args.view == "closed-loop" else "internal",
                            steps=args.steps, **kw)
    summary = chart.summary()
    if args.plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from gearctl._io import atomic_write_bytes

        ax = chart.plot(run_up=defaults.REFERENCE_SPEED)
        import io

        buf = io.BytesIO()
        ax.figure.savefig(buf, format=args.plot.suffix.lower().lstrip("."), dpi=120,
                          bbox_inches="tight")
        plt.close(ax.figure)
        atomic_write_bytes(args.plot, buf.getvalue())
        summary["plot"] = str(args.plot)
    if args.json:
        print_json(summary)
        return 0
    lines = [f"{chart.controller} law, {chart.view.replace('_', ' ')} view, "
             f"{summary.get('plant_model', '')} plant, zeta {summary['damping_ratio']:g}, "
             f"stiffness scale {summary['stiffness_scale']:g}, {speeds.size} speeds "
             f"{speeds[0]:g}-{speeds[-1]:g} rad/s ({summary['wall_time_s']:.2f} s)"]
    if not summary["bands"]:
        lines.append("  stable at every speed")
    for b in summary["bands"]:
        lines.append(f"  unstable {b['low_rad_per_s']:.2f}-{b['high_rad_per_s']:.2f} rad/s: "
                     f"{b['region']} region (n = {b['order']}, mode {b['mode_rad_per_s']:.4g} rad/s),"
                     f" peak growth {b['peak_growth_rate_per_s']:.4g} 1/s at "
                     f"{b['peak_speed_rad_per_s']:.2f} rad/s")
    for b, z in zip(summary["bands"], summary.get("band_closes_at_damping_ratio", [])):
        lines.append(f"  band near {b['peak_speed_rad_per_s']:.0f} rad/s closes at zeta = "
                     + (f"{z:.4g}" if z is not None else "(beyond the grid)"))
    lines.append(f"  max growth rate {summary['max_growth_rate_per_s']:.4g} 1/s at "
                 f"{summary['speed_at_max_growth_rad_per_s']:.2f} rad/s")
    if args.plot is not None:
        lines.append(f"  chart written to {args.plot}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


#: Flags of the pair analysis that mean nothing for a train (refused with --train).
_PAIR_ONLY = ("case", "module", "teeth", "mate_teeth", "face_width", "helix_angle",
              "controller_model", "load", "kp", "ki", "plot")


def run_train(args: argparse.Namespace) -> int:
    """``gearctl stability --train FILE``: Floquet / Lyapunov view of a train's closed loop."""
    from gearctl.errors import SolverError
    from gearctl.models.train_config import load_train
    from gearctl.stability.train import train_floquet, train_loop, train_lyapunov

    given = [f"--{k.replace('_', '-')}" for k in _PAIR_ONLY if getattr(args, k, None) not in (None, False)]
    if given:
        raise InputError(f"{', '.join(given)} apply to a gear pair, not to --train (with --train: "
                         f"--controller, --speeds, --method, --pole, --horizon, --steps, --json)")
    if args.steps is not None and not 8 <= args.steps <= 200_000:
        raise InputError(f"--steps must be in [8, 200000] (got {args.steps})")
    if not 2 <= args.horizon <= 1_000_000:
        raise InputError(f"--horizon must be in [2, 1000000] mesh periods (got {args.horizon})")
    train = load_train(args.train)
    controlled = args.controller or "output-shaft"
    speeds = parse_grid(args.speeds or "400", "--speeds", "angular_speed", 0.0, None, " rad/s")
    rows = []
    for w in speeds:
        try:
            loop = train_loop(train, controlled, float(w), pole=args.pole)
        except InputError as exc:
            raise InputError(str(exc).replace("'controlled'", "'--controller'")
                             .replace("'pole'", "'--pole'")) from None
        row: dict[str, Any] = {"motor_speed_rad_per_s": float(w), "controlled": loop.controlled,
                               "relative_degree": loop.relative_degree,
                               "error_pole_per_s": float(args.pole)}
        if args.method in ("floquet", "both"):
            try:
                row["floquet"] = train_floquet(loop, steps_per_mesh=args.steps).summary()
            except (InputError, SolverError) as exc:
                if args.method == "floquet":
                    raise
                row["floquet"] = {"skipped": str(exc)}
        if args.method in ("lyapunov", "both"):
            row["lyapunov"] = train_lyapunov(loop, horizon_mesh_periods=args.horizon,
                                             steps_per_mesh=args.steps).summary()
        rows.append(row)
    summary = {"train": train.name, "controlled": controlled, "method": args.method,
               "speeds": rows,
               "assumes": "the exact linearising law of one shaft (gearctl train simulate's), model "
                          "and load known exactly, constant motor speed and load, each mesh's "
                          "Fourier stiffness"}
    if args.json:
        print_json(summary)
        return 0
    lines = [f"train {train.name!r}, law on {controlled}, error dynamics (s + {args.pole:g})^r "
             f"(exact model and load; constant speed)"]
    for row in rows:
        head = f"  {row['motor_speed_rad_per_s']:g} rad/s (r = {row['relative_degree']}):"
        fl, ly = row.get("floquet"), row.get("lyapunov")
        if fl is not None and "skipped" in fl:
            lines.append(f"{head} Floquet skipped: {fl['skipped']}")
        elif fl is not None and not fl["internal_resolved"]:
            lines.append(f"{head} Floquet on {fl['common_period_s']:.4g} s does not resolve the "
                         f"internal multipliers (normal-coordinate coupling "
                         f"{fl['error_block_coupling']:.2g}: strongly contracting modes lost in "
                         f"round-off); read the Lyapunov view")
        elif fl is not None:
            lines.append(f"{head} Floquet on {fl['common_period_s']:.4g} s "
                         f"({', '.join(f'{k} {v}' for k, v in fl['mesh_periods'].items())} mesh "
                         f"periods): max exponent {fl['max_exponent_per_s']:.5g} 1/s, internal "
                         f"{fl['internal_floquet_exponents_per_s'][0]:.5g} 1/s -> "
                         f"{'stable' if fl['stable'] else 'UNSTABLE'}")
        if ly is not None:
            lines.append(f"{head} Lyapunov over {ly['horizon_s']:.4g} s: max exponent "
                         f"{ly['max_exponent_per_s']:.5g} 1/s, internal "
                         f"{ly['internal_lyapunov_exponents_per_s'][0]:.5g} 1/s (second half "
                         f"{ly['max_exponent_second_half_per_s']:.5g}) -> "
                         f"{'stable' if ly['stable'] else 'UNSTABLE'}")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0
