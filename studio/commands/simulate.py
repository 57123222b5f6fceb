"""`studio simulate --pty PATH`: serve the simulated board on a pseudo-terminal, as if it were plugged in."""

from __future__ import annotations

import argparse
import signal
import sys

from studio.commands._values import positive_number
from studio.errors import StudioError

NAME = "simulate"
HELP = "Put the simulated board on a serial pty (for the studio, MotionCal, the NXP Toolbox via a bridge, ...)."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pty", required=True, metavar="PATH", help="symlink to create for the pty, e.g. /tmp/ttySIM")
    p.add_argument("--device", default="sim://", help="sim:// URL with options, e.g. sim://?dialect=nxp&profile=phone")
    p.add_argument("--duration", type=positive_number, default=None, help="seconds to run (default: until Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    import time

    from studio.simulator.pty_bridge import PtyBridge
    from studio.transports import scheme_of
    from studio.transports.base import TransportError
    from studio.transports.sim import SimTransport

    try:
        if scheme_of(args.device) != "sim":
            raise StudioError("--device must be a sim:// URL")
        bridge = PtyBridge(SimTransport(args.device), args.pty)
    except (TransportError, OSError) as exc:
        raise StudioError(str(exc))
    stop = {"now": False}

    def _stop(_signum, _frame) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"Simulated board on {args.pty} -> {bridge.slave_path} ({bridge.transport.info.description})", flush=True)
    start = time.monotonic()
    try:
        while not stop["now"] and (args.duration is None or time.monotonic() - start < args.duration):
            bridge.pump(0.01)
    finally:
        bridge.close()
    print(f"sent {bridge.bytes_out} bytes, received {bridge.bytes_in}", file=sys.stderr)
    return 0
