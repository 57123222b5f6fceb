"""`studio hid-describe SOURCE [--json]`: the parsed view of a HID report descriptor.

SOURCE is a hid://VID:PID[/SERIAL] device or a file holding the descriptor (binary, or hex text:
pairs, 0x.., commas, comments, a C array). Exit 0 when a descriptor was read (parse errors are
listed in the output), 2 when there is none to read.
"""

from __future__ import annotations

import argparse
import json

NAME = "hid-describe"
HELP = "Show the sensors and fields of a HID report descriptor (device or file)."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", metavar="SOURCE", help="hid://VID:PID[/SERIAL], or a descriptor file (binary or hex)")
    p.add_argument("--json", action="store_true", help='print {"sensors": [...]} (see DESIGN.md)')


def _load(source: str) -> bytes:
    if source.startswith("hid://"):
        from studio.transports.hid import read_device_descriptor

        return read_device_descriptor(source)
    from studio.dialects.hid import read_descriptor_file

    return read_descriptor_file(source)


def _range(f) -> str:
    return f"{f.logical_min}..{f.logical_max}"


def format_view(view, source: str) -> str:
    """The table for people: one block per sensor, one line per field."""
    from firmware_protocol.hid_sensor import usage_name

    lines = [f"{source}: {view.descriptor_bytes} bytes, "
             f"{'report IDs' if view.uses_report_ids else 'no report IDs'}, {len(view.sensors)} sensor(s)"]
    if not view.sensors:
        lines.append("  no sensor collections (usage page 0x20): a vendor-defined or non-sensor device")
    header = f"    {'type':<8} {'usage':<7} {'name':<48} {'bits@offset':>11} {'count':>5}  {'logical':<24} {'unit':<10} {'exp':>4}"
    for s in view.sensors:
        rid = "-" if s.report_id is None else str(s.report_id)
        lines.append(f"  {s.kind} (usage 0x{s.usage:02X}, {s.name}), report ID {rid}")
        lines.append(header)
        for f in s.fields:
            name = usage_name(f.usage, f.usage_page) + (" (array)" if f.selectors else "")
            unit = "none" if f.unit == 0 else f"0x{f.unit:X}"
            lines.append(f"    {f.type:<8} 0x{f.usage:04X}  {name:<48} {f'{f.bit_size}@{f.bit_offset}':>11} "
                         f"{f.count:>5}  {_range(f):<24} {unit:<10} {f.unit_exponent:>4}")
    for e in view.errors:
        where = "" if e.offset is None else f" (byte {e.offset})"
        lines.append(f"  error {e.code}{where}: {e.detail}")
    for w in view.warnings:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from firmware_protocol.hid_sensor import parse_descriptor
    from studio.errors import StudioError
    from studio.transports.base import TransportError

    try:
        descriptor = _load(args.source)
    except TransportError as exc:
        raise StudioError(str(exc))
    except (OSError, ValueError) as exc:
        raise StudioError(f"cannot read {args.source}: {exc}" if isinstance(exc, OSError) else str(exc))
    view = parse_descriptor(descriptor)
    if args.json:
        print(json.dumps(view.to_json(), indent=2))
    else:
        print(format_view(view, args.source))
    return 0
