"""The `studio` subcommands: one module each, found by `studio.cli`.

A command module defines `NAME` (the subcommand, dashes allowed), `HELP` (one line),
`add_arguments(parser)` and `run(args) -> int` (the exit code). Exit 2 means unusable input,
with a one-line error on stderr.
"""
