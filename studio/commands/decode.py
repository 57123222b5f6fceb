"""`studio decode SOURCE`: decode a recording, a raw byte file or a live device into JSONL or CSV."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Iterator

from studio.cli import fail

NAME = "decode"
HELP = "Decode a recording, a raw byte file or a device URL into JSON lines (or studio CSV samples)."


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="recording (.sfr), raw byte file, HID report hex file, or device URL")
    p.add_argument("--dialect", default="auto", choices=("auto", "native", "nxp", "motioncal", "hid"),
                   help="wire protocol (default: auto-detect; hid needs --hid-descriptor)")
    p.add_argument("--format", default="jsonl", choices=("jsonl", "csv"), help="output format (default jsonl)")
    p.add_argument("--limit", type=int, default=None, help="stop after N decoded messages")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to read from a live device (default 10)")
    p.add_argument("--hid-descriptor", metavar="DESC",
                   help="HID report descriptor file (binary or hex): SOURCE is then hex text, one input report per "
                        "line (report ID first when the descriptor uses IDs). Recordings of hid:// carry their own.")
    p.add_argument("-o", "--output", help="write here instead of stdout")


def _items_from_file(path: Path, dialect: str) -> tuple[Iterator, object]:
    from studio.device import decoder_for
    from studio.recording import is_recording, iter_file_chunks, read_header

    if dialect == "auto" and is_recording(path):
        dialect = read_header(path).get("dialect") or "auto"
    decoder = decoder_for(dialect, for_samples=False)

    def gen():
        for host_t_s, chunk in iter_file_chunks(path):
            yield from decoder.feed(chunk, host_t_s)
        if hasattr(decoder, "flush"):
            yield from decoder.flush()  # a stream shorter than the detection window is decided here

    return gen(), decoder


def _items_from_hid(path: Path, descriptor_path: str) -> tuple[Iterator, object]:
    from studio.dialects.hid import HidDecoder, parse_hex_reports, read_descriptor_file

    decoder = HidDecoder(descriptor=read_descriptor_file(descriptor_path))
    reports = parse_hex_reports(path.read_text(encoding="utf-8", errors="replace"))

    def gen():
        for report in reports:
            yield from decoder.feed_report(report, None)

    return gen(), decoder


def _items_from_device(url: str, dialect: str, duration_s: float) -> tuple[Iterator, object]:
    from studio.device import Device
    from studio.transports.base import TransportClosed

    from studio.device import decoder_for
    from studio.transports import open_transport

    transport = open_transport(url)
    device = Device(transport, decoder_for(None if dialect == "auto" else dialect, transport, for_samples=False))

    def gen():
        deadline = time.monotonic() + duration_s
        try:
            while time.monotonic() < deadline:
                try:
                    yield from device.poll(0.05)
                except TransportClosed:
                    return
        finally:
            device.close()

    return gen(), device.decoder


def run(args: argparse.Namespace) -> int:
    from firmware_protocol.errors import DecodeError
    from studio.samples import Sample
    from studio.sources import write_csv_samples
    from studio.transports import scheme_of
    from studio.transports.base import TransportError

    source = Path(args.source)
    try:
        if args.hid_descriptor:
            if args.dialect not in ("hid", "auto"):
                return fail("--hid-descriptor goes with --dialect hid")
            items, decoder = _items_from_hid(source, args.hid_descriptor)
        elif source.exists():
            items, decoder = _items_from_file(source, args.dialect)
        else:
            try:
                scheme_of(args.source)
            except TransportError:
                return fail(f"{args.source}: no such file, and not a device URL")
            items, decoder = _items_from_device(args.source, args.dialect, args.duration)
    except (OSError, ValueError, TransportError) as exc:
        return fail(str(exc))

    out = open(args.output, "w", encoding="utf-8", newline="") if args.output else sys.stdout
    count = 0
    try:
        if args.format == "csv":
            def samples():
                nonlocal count
                for item in items:
                    if args.limit is not None and count >= args.limit:
                        return
                    if isinstance(item, Sample):
                        count += 1
                        yield item
            write_csv_samples(samples(), out)
        else:
            for item in items:
                if args.limit is not None and count >= args.limit:
                    break
                if not isinstance(item, DecodeError):
                    count += 1
                out.write(json.dumps(item.to_json()) + "\n")
            stats = dict(decoder.stats())
            stats.setdefault("dialect", getattr(decoder, "dialect", args.dialect))
            out.write(json.dumps({"kind": "stats", "dialect": stats.pop("dialect"), "bytes": stats.pop("bytes", 0),
                                  "messages": stats.pop("messages", count), "errors": stats.pop("errors", 0),
                                  **stats}) + "\n")
    finally:
        if out is not sys.stdout:
            out.close()
    return 0
