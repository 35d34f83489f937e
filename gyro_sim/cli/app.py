"""``gyro-sim`` command line: one sub-command module per concept.

Each module listed in :data:`COMMAND_MODULES` exposes ``register(subparsers)``
which adds its sub-commands. Other packages add theirs through the entry-point
group :data:`ENTRY_POINT_GROUP` (the ROS layer registers ``demo`` and
``replay`` there), so the core never names them: the dependency points one
way. ``register`` sets ``func`` on each parser it adds; ``func(args)`` returns
the process exit code. Errors meant for the user are raised as
:class:`gyro_sim.validation.UserError` (or ``ValueError``) and printed as one line
on stderr, with exit status 2, never as a traceback. ``OSError`` (a path the
system refused) and ``MemoryError`` are caught as a last resort and reported
the same way. Commands check their paths up front with
:func:`check_input_file`, :func:`check_output_file` and
:func:`check_output_dir`, before any heavy work.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
from pathlib import Path

from gyro_sim import __version__
from gyro_sim.validation import UserError, one_line, os_error_message

#: sub-command modules, in the order they appear in ``--help``
COMMAND_MODULES = [
    "gyro_sim.cli.physics",   # modes, static, sensitivity
    "gyro_sim.cli.simulate",  # simulate
    "gyro_sim.cli.analysis",  # analyze
    "gyro_sim.cli.sweep",     # sweep
    "gyro_sim.cli.design",    # design
]

#: entry-point group of sub-command modules from other packages (``name = "package.module"``)
ENTRY_POINT_GROUP = "gyro_sim.commands"


class _Parser(argparse.ArgumentParser):
    """Argument errors are one line naming the problem (no usage dump, no traceback)."""

    def error(self, message):  # noqa: D401 - argparse hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gyro-sim",
        description="MEMS cantilever-beam/rigid-body gyroscope: physics, emulation, analysis. "
        "SI units inside; Hz, deg/s and V at this edge as each option says.",
    )
    parser.add_argument("--version", action="version", version=f"gyro-sim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for module in command_plugins():
        module.register(sub)
    return parser


def command_plugins() -> list:
    """The sub-command modules registered in :data:`ENTRY_POINT_GROUP`, sorted by entry-point name."""
    from importlib.metadata import entry_points

    return [ep.load() for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name)]


def main(argv: list[str] | None = None) -> int:
    return dispatch(build_parser(), argv)


def dispatch(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen sub-command; user errors become one line and exit 2.

    ``UserError`` and ``ValueError`` carry their own message; ``OSError`` is
    reported with its path (when known: the writers name their file, see
    :func:`gyro_sim.validation.naming_path`), the system's reason and what to do
    about it (:func:`gyro_sim.validation.os_error_hint`: a full disk, the
    permissions, a read-only file system, a missing directory), ``MemoryError``
    with what could not be allocated.
    """
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError) as exc:
        message = str(exc) or type(exc).__name__
    except OSError as exc:
        message = os_error_message(exc, option=_output_option(args))
    except MemoryError as exc:
        message = f"out of memory ({str(exc) or 'allocation failed'}); ask for a shorter run or smaller sizes"
    except KeyboardInterrupt:
        print(f"gyro-sim {args.command}: interrupted", file=sys.stderr)
        return 130
    print(f"gyro-sim {args.command}: error: {one_line(message)}", file=sys.stderr)
    return 2


def _output_option(args) -> str | None:
    """The command's output option, named in the hint of a full disk (None: the command has none)."""
    for dest, option in (("out", "--out"), ("output", "--output"), ("out_dir", "--out-dir")):
        if hasattr(args, dest):
            return option
    return None


# ------------------------------------------------------------------ path checks (before any heavy work)
def check_input_file(path, option: str, what: str = "an input file") -> Path:
    """``path`` is an existing, readable regular file; else :class:`UserError` naming ``option``.

    ``what`` describes the expected file with its article, e.g. ``"an MCAP file"``."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{option} {path}: no such file; expected {what}")
    if p.is_dir():
        raise UserError(f"{option} {path}: is a directory, expected {what}")
    try:
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot read it ({exc.strerror or exc})") from None
    return p


def _make_dir(directory: Path, option: str, given) -> None:
    if directory.is_dir():
        return
    if directory.exists():
        raise UserError(f"{option} {given}: {directory} is a file, not a directory; choose another location")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {given}: cannot create directory {directory} ({exc.strerror or exc}); "
                        "choose a writable location") from None


def check_output_file(path, option: str, suffix: str = "") -> Path:
    """``path`` can be written as a file: not a directory, its directory exists (made if needed) and
    a file can be created there. An existing file is left as it is (it is replaced later).
    ``suffix`` completes the example name of the message for a directory."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{option} {path}: is a directory, expected a file name (e.g. {p / 'out'}{suffix})")
    _make_dir(p.parent, option, path)
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write the file ({exc.strerror or exc}); "
                        "choose a writable location") from None
    if not existed:
        try:
            os.unlink(p)
        except OSError:
            pass
    return p


def check_output_dir(path, option: str) -> Path:
    """``path`` is (or is made) a directory in which files can be created."""
    p = Path(path)
    _make_dir(p, option, path)
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write into the directory ({exc.strerror or exc}); "
                        "choose a writable location") from None
    return p


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
