"""The `studio` console script: one subcommand per module in `studio.commands`.

A command module has NAME, HELP, `add_arguments(parser)` and `run(args) -> exit code`, and may name the
options that are output files in OUTPUTS (argparse dests): those are checked before the command runs, so
an unwritable path is a one-line error (exit 2) before any input is read. Such a command also takes
`--force`: an existing output file is replaced only with it, and a studio recording never, except by a
command with REPLACES_RECORDINGS (`record`) (`studio.output_files.output_problem`). A `StudioError` raised by a
command or the library below it is turned into its one-line message and exit code here, and only here.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import traceback
from types import ModuleType

import studio
import studio.commands
from studio.errors import StudioError, one_line


def _command_modules() -> list[ModuleType]:
    modules = []
    for info in sorted(pkgutil.iter_modules(studio.commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        modules.append(importlib.import_module(f"studio.commands.{info.name}"))
    return modules


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="studio",
        description="Sensor Fusion Studio: read IMU/eCompass boards, calibrate, fuse, and watch it in the browser.",
    )
    parser.add_argument("--version", action="version", version=f"studio {studio.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        if getattr(module, "OUTPUTS", ()):
            p.add_argument("--force", action="store_true",
                           help="replace an existing output file (a studio recording is never replaced)")
        p.set_defaults(_run=module.run, _outputs=tuple(getattr(module, "OUTPUTS", ())),
                       _replaces_recordings=bool(getattr(module, "REPLACES_RECORDINGS", False)))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "_run"):
        parser.print_help()
        return 2
    from studio.output_files import output_problem

    try:
        for dest in args._outputs:
            problem = output_problem(getattr(args, dest, None), force=args.force,
                                     replaces_recordings=args._replaces_recordings)
            if problem:
                return fail(problem)
        return int(args._run(args) or 0)
    except StudioError as exc:
        return fail(exc.message, code=exc.exit_code)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # the last resort: a bug is still one line for people, never a traceback
        return _unexpected(args.command, exc)


def _unexpected(command: str, exc: Exception) -> int:
    """Reports an exception no command handled: one line (exit 1), the traceback too with STUDIO_DEBUG=1."""
    if os.environ.get("STUDIO_DEBUG") == "1":
        traceback.print_exception(exc, file=sys.stderr)
        hint = ""
    else:
        hint = " (set STUDIO_DEBUG=1 for the traceback)"
    text = str(exc)
    return fail(f"{command} failed unexpectedly: {type(exc).__name__}" + (f": {text}" if text else "") + hint,
                code=1)


def fail(message: str, code: int = 2) -> int:
    """Prints a one-line error for people and returns the exit code."""
    print(f"studio: error: {one_line(message)}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
