"""The `studio` console script: one subcommand per module in `studio.commands`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from types import ModuleType

import studio
import studio.commands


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
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "_run"):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


def fail(message: str, code: int = 2) -> int:
    """Prints a one-line error for people and returns the exit code (the commands' usual error path)."""
    print(f"studio: error: {message}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
