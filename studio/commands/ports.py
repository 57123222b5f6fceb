"""`studio ports [--json]`: the devices the studio can open now, always including sim://."""

from __future__ import annotations

import argparse
import json

NAME = "ports"
HELP = "List serial ports, HID devices and the simulated board."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list (url, kind, description, vid, pid, serial_number)")


def run(args: argparse.Namespace) -> int:
    from studio.transports import list_devices

    devices = list_devices()
    if args.json:
        print(json.dumps([d.to_json() for d in devices], indent=2))
        return 0
    width = max(len(d.url) for d in devices)
    for d in devices:
        ids = f"  [{d.vid:04x}:{d.pid:04x}]" if d.vid is not None and d.pid is not None else ""
        print(f"{d.url:<{width}}  {d.kind:<10}  {d.description}{ids}")
    return 0
