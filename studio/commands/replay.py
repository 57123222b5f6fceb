"""`studio replay FILE`: the live studio over a recording (replay://FILE), at its own pace or faster.

The replay waits, paused at 0, until Play is pressed on the page; at the end it pauses (Play starts over) unless `--loop`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from studio.errors import StudioError
from studio.commands import run as run_command
from studio.transports.replay import replay_url

NAME = "replay"
OUTPUTS = ("rerun",)
HELP = "Replay a recording through the whole studio (decode, calibration, fusion, web view)."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="recording to replay (.sfr)")
    p.add_argument("--speed", default="1", help="1 = as recorded, 2 = twice as fast, max = as fast as possible")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    run_command.add_server_arguments(p)


def run(args: argparse.Namespace) -> int:
    from studio.replay_check import replay_problem

    path = Path(args.file)
    problem = replay_problem(path, None if args.dialect == "auto" else args.dialect)
    if problem:
        raise StudioError(problem)  # before anything is served: a page that would never move
    if args.speed != "max":
        try:
            if float(args.speed) <= 0:
                raise ValueError
        except ValueError:
            raise StudioError(f"--speed must be a positive number or 'max', not {args.speed!r}")
    return run_command.run_studio(args, replay_url(path, args.speed, args.loop))
