"""The `studio` subcommands: one module each, found by `studio.cli`.

A command module defines `NAME` (the subcommand, dashes allowed), `HELP` (one line),
`add_arguments(parser)` and `run(args) -> int` (the exit code). A command is thin: it parses its
arguments, builds the library's frozen options value (`FuseOptions`, `EvaluationOptions`, `ExportOptions`,
`DecodeOptions`, ...), calls the library and prints; the argparse Namespace never leaves this package.
Unusable input is a `StudioError` (studio/errors.py), which `studio.cli` shows as one line on stderr
with exit 2.
"""
