"""The ``gearctl`` command line: a thin layer over the public API.

Each subcommand lives in ``gearctl/cli/cmd_<name>.py`` and exposes ``register(subparsers)``.
A user mistake prints one line ``error: ...`` on stderr and exits with status 2; an interrupted
run exits with 130 after the command has saved what it computed.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from gearctl._progress import set_quiet
from gearctl.errors import GearctlError, InputError, MissingDependencyError

__all__ = ["COMMANDS", "build_parser", "main"]

#: Subcommands in the order ``--help`` lists them (module gearctl.cli.cmd_<name>).
COMMANDS: tuple[str, ...] = ("run", "geometry", "sweep", "stiffness", "tune", "derive", "simulate",
                             "stability", "margins", "optimize", "train")


class CliParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line ``error: ...`` and exit status 2.

    A value such as ``-4mm`` or ``-3+4j`` is taken as a (negative) value, not as an option, so
    that the validation downstream can say what is wrong with it.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d)")

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def build_parser() -> CliParser:
    """Build the full argument parser with every registered subcommand."""
    from gearctl import __version__

    parser = CliParser(
        prog="gearctl",
        description="From spur-gear geometry to a servo controller that makes the output shaft "
        "run smoothly. Bare numbers take the unit shown in each flag's help.",
    )
    parser.add_argument("--version", action="version", version=f"gearctl {__version__}")
    # its own dest: a subcommand's own -q (default False) must not overwrite it (issue 12.6)
    parser.add_argument("-q", "--quiet", action="store_true", dest="global_quiet",
                        help="silence progress bars and status lines (also after the command name)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=CliParser)
    for name in COMMANDS:
        module = importlib.import_module(f"gearctl.cli.cmd_{name.replace('-', '_')}")
        module.register(sub)
    return parser


#: errno values of a path the user gave that cannot be read or written.
_PATH_ERRNOS = frozenset({errno.ENOENT, errno.EEXIST, errno.ENOTDIR, errno.EISDIR, errno.EACCES,
                          errno.EPERM, errno.EROFS, errno.ENOSPC, errno.ENAMETOOLONG})


_PACKAGE_DIR = str(Path(__file__).resolve().parents[1])


def _install_warning_format() -> None:
    """Warnings raised by gearctl itself print as one line ``warning: ...`` (no source line)."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if str(filename).startswith(_PACKAGE_DIR):
            (file or sys.stderr).write(f"warning: {message}\n")
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def _empty_argument(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str | None:
    """The flag (or positional) given as an empty string, if any (issue 13.20)."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    actions = list(parser._actions)
    if sub is not None and getattr(args, "command", None) in sub.choices:
        actions += sub.choices[args.command]._actions
    for action in actions:
        value = getattr(args, action.dest, None) if action.dest != argparse.SUPPRESS else None
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, str) and not v.strip() for v in values):
            return action.option_strings[-1] if action.option_strings else (action.metavar or action.dest)
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "global_quiet", False) or getattr(args, "quiet", False):
        set_quiet(True)
        args.quiet = True
    _install_warning_format()
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    empty = _empty_argument(parser, args)
    if empty:
        sys.stderr.write(f"error: '{empty}' must not be empty (an empty string is not 'not given')\n")
        return 2
    from gearctl._interrupt import pending, sticky_sigint

    try:
        with sticky_sigint():  # a Ctrl-C swallowed by a destructor is not lost (gearctl._interrupt)
            status = args.handler(args)
            if pending():
                raise KeyboardInterrupt
    except KeyboardInterrupt:  # Ctrl-C, errors.Interrupted included
        sys.stderr.write("error: interrupted; only finished results were kept (never a truncated run)\n")
        return 130
    except (InputError, MissingDependencyError) as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except GearctlError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 1
    except BrokenPipeError:
        return 0
    except OSError as exc:
        if exc.errno in _PATH_ERRNOS:
            # an output/input path the user gave cannot be used: a user mistake, not a bug
            where = f" '{exc.filename}'" if exc.filename else ""
            sys.stderr.write(f"error: cannot use path{where}: {exc.strerror or exc}\n")
            return 2
        raise
    return int(status or 0)
