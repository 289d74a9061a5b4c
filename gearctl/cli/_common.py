"""Flags shared by several subcommands: the gear pair, the material, JSON output."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from gearctl._io import to_jsonable
from gearctl.catalog import case_names, default_pair, gear_overrides, get_case, pair_with_overrides
from gearctl.errors import InputError
from gearctl.geometry import GearPair, SpurGear
from gearctl.materials import STEEL, Material
from gearctl.units import DEFAULT_UNITS, parse_quantity

__all__ = [
    "Quantity",
    "add_common_arguments",
    "add_pair_arguments",
    "material_from_args",
    "pair_from_args",
    "print_json",
    "to_jsonable",
]


class Quantity:
    """argparse ``type=`` that parses a quantity with units into SI."""

    def __init__(self, kind: str, flag: str):
        self.kind, self.flag = kind, flag
        self.__name__ = kind  # argparse uses it in messages

    def __call__(self, text: str) -> float:
        try:
            return parse_quantity(text, self.kind, self.flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None


class BoundedInt:
    """argparse ``type=`` for an integer flag with a valid range (the same as the config's)."""

    def __init__(self, flag: str, low: int, high: int):
        self.flag, self.low, self.high = flag, low, high
        self.__name__ = "integer"

    def __call__(self, text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{self.flag}' must be an integer (got {text!r})") from None
        if not self.low <= value <= self.high:
            raise argparse.ArgumentTypeError(f"'{self.flag}' must be in [{self.low}, {self.high}] "
                                             f"(got {value})")
        return value


def unit_help(kind: str, text: str) -> str:
    """Help text that states the unit of a bare number."""
    return f"{text} [bare number: {DEFAULT_UNITS[kind]}]"


def add_common_arguments(parser: argparse.ArgumentParser, json_flag: bool = True) -> None:
    """``--quiet`` (and ``--json``) on a subcommand."""
    parser.add_argument("-q", "--quiet", action="store_true", help="silence progress bars")
    if json_flag:
        parser.add_argument("--json", action="store_true",
                            help="print a JSON summary (SI units, unit in each key)")


def add_pair_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags that describe a gear pair (or one gear), a built-in case and the material."""
    g = parser.add_argument_group("gear pair (default: the built-in pair m 4 mm, 23/46 teeth)")
    g.add_argument("--design", dest="case", metavar="NAME",
                   help="built-in design: " + ", ".join(case_names()))
    g.add_argument("--case", dest="case", metavar="NAME", action=_DeprecatedCase,
                   help="deprecated spelling of --design")
    g.add_argument("--module", type=Quantity("length", "--module"),
                   help=unit_help("length", "module m"))
    g.add_argument("--teeth", type=BoundedInt("--teeth", 3, 1000), help="pinion tooth count z1 [3, 1000]")
    g.add_argument("--mate-teeth", type=BoundedInt("--mate-teeth", 3, 1000),
                   help="gear tooth count z2 [3, 1000]")
    g.add_argument("--face-width", type=Quantity("length", "--face-width"),
                   help=unit_help("length", "face width B"))
    g.add_argument("--pressure-angle", type=Quantity("angle", "--pressure-angle"),
                   help=unit_help("angle", "pressure angle phi (default 20deg)"))
    g.add_argument("--bore", type=Quantity("length", "--bore"),
                   help=unit_help("length", "bore diameter of the pinion (and of the gear unless "
                                  "--mate-bore)"))
    g.add_argument("--mate-bore", type=Quantity("length", "--mate-bore"),
                   help=unit_help("length", "bore diameter of the gear"))
    g.add_argument("--support", type=Quantity("length", "--support"),
                   help=unit_help("length", "diameter where the pinion body is held by its shaft or "
                                  "hub (and the gear's unless --mate-support; default: the bore)"))
    g.add_argument("--mate-support", type=Quantity("length", "--mate-support"),
                   help=unit_help("length", "support diameter of the gear"))
    g.add_argument("--helix-angle", type=Quantity("angle", "--helix-angle"),
                   help=unit_help("angle", "helix angle of the pinion (> 0 right hand; the gear gets "
                                  "the opposite hand); --module and --pressure-angle are then the "
                                  "normal values (ISO 21771). geometry, stiffness, derive and simulate"))
    g.add_argument("--profile-shift", type=float, help="pinion profile shift coefficient x1 [-]")
    g.add_argument("--mate-profile-shift", type=float,
                   help="gear profile shift coefficient x2 [-]")
    g.add_argument("--addendum", type=float, help="addendum coefficient h_a/m [-] (default 1)")
    g.add_argument("--dedendum", type=float, help="dedendum coefficient h_f/m [-] (default 1.25)")
    g.add_argument("--center-distance", type=Quantity("length", "--center-distance"),
                   help=unit_help("length", "operating centre distance (default: zero backlash)"))
    g.add_argument("--allow-undercut", action="store_true",
                   help="accept tooth counts below the undercut limit")
    m = parser.add_argument_group("material (default: structural steel, thesis Table 4.1)")
    m.add_argument("--youngs-modulus", type=Quantity("pressure", "--youngs-modulus"),
                   help=unit_help("pressure", "Young's modulus E"))
    m.add_argument("--poisson", type=float, help="Poisson's ratio nu [-]")
    m.add_argument("--density", type=Quantity("density", "--density"),
                   help=unit_help("density", "density rho"))


class _DeprecatedCase(argparse.Action):
    """``--case NAME`` (the pair) still works, with a one-line note on stderr."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        sys.stderr.write("note: --case NAME is deprecated for the gear pair; use --design NAME\n")
        setattr(namespace, self.dest, values)


def material_from_args(args: argparse.Namespace, base: Material = STEEL) -> Material:
    """The material given by ``--youngs-modulus/--poisson/--density`` over ``base``."""
    changes: dict[str, Any] = {}
    if getattr(args, "youngs_modulus", None) is not None:
        changes["youngs_modulus"] = args.youngs_modulus
    if getattr(args, "poisson", None) is not None:
        changes["poisson_ratio"] = args.poisson
    if getattr(args, "density", None) is not None:
        changes["density"] = args.density
    if changes:
        return base.evolve(name="custom", **changes)
    return base


def pair_from_args(args: argparse.Namespace, helical: bool = False) -> GearPair:
    """The pair described by the flags: ``--design`` (or the default pair) with overrides; a
    HelicalPair for ``--helix-angle`` when the command accepts one (``helical``)."""
    material = material_from_args(args)
    base = get_case(args.case, material) if args.case else default_pair(material)
    return pair_with_overrides(base, args, getattr(args, "center_distance", None), helical=helical)


def gear_from_args(args: argparse.Namespace) -> SpurGear:
    """One gear (the pinion flags) for commands that describe a single gear."""
    material = material_from_args(args)
    base = get_case(args.case, material).pinion if args.case else default_pair(material).pinion
    changes = gear_overrides(args, mate=False)  # base already carries the material
    return base.evolve(**changes) if changes else base


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON on stdout."""
    sys.stdout.write(json.dumps(to_jsonable(obj), indent=2) + "\n")
